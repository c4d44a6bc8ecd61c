"""Route-network designers: one interface, `design(city, config, seed) -> RouteNetwork`.

Registered names: real_world, random_walk, greedy_demand, greedy_shortest (paper §4.2 baselines)
genetic (a genetic algorithm over route sets; objective = terminal reward R_final), learned and
learned_best_of_n (a trained policy of `transitnet.learn`, greedy or best of N samples),
static_genetic (the genetic designer on the Mandl/Mumford static objective, `static_search`;
its Pareto mode is `nsga.nsga_front`).
"""

from transitnet.designers.base import (DESIGNERS, DesignConfig, GAConfig, design, get_designer,
                                       register)
from transitnet.designers import heuristics as _heuristics  # noqa: F401  (registers)
from transitnet.designers import genetic as _genetic  # noqa: F401  (registers)
from transitnet.designers import learned as _learned  # noqa: F401  (registers)
from transitnet.designers import static_search as _static  # noqa: F401  (registers)
from transitnet.designers.genetic import (CandidateNetwork, GAResult, GenerationStats,
                                          genetic_search)

__all__ = ["DESIGNERS", "DesignConfig", "GAConfig", "design", "get_designer", "register",
           "genetic_search", "GAResult", "GenerationStats", "CandidateNetwork"]
