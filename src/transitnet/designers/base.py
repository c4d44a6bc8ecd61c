"""One interface for every designer: `design(city, config, seed) -> RouteNetwork`.

Designers are registered by name (`DESIGNERS`); `get_designer(name)` returns the callable and
`design(name, city, config, seed)` runs it. `DesignConfig` carries the constraints (K, L_max,
init), the scenario the objective-driven designers optimise for (α, simulation mode and seed,
reward coefficients) and the genetic algorithm's budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from transitnet.data.city import City
from transitnet.env.construction import INITS
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.sim.scenario import validate_scenario


@dataclass(frozen=True)
class GAConfig:
    """Budget and operators of the genetic designer (see `designers.genetic`)."""

    time_budget_s: float = 60.0
    """Stop after this many seconds (the generation in progress is finished first)."""
    max_evaluations: int | None = None
    """Stop after this many simulations (fitness evaluations); None = time budget only."""
    population: int = 24
    elites: int = 2
    tournament: int = 3
    crossover_rate: float = 0.9
    mutation_rate: float = 0.9
    """Probability that a child gets at least one mutation (more follow with probability 1/2)."""
    fitness_seed_offset: int = 1000
    """Fitness simulations use seed `fitness_seed_offset + design seed`, not the seeds the
    experiments evaluate with, so the search cannot tune itself to one draw of the passengers."""


@dataclass(frozen=True)
class DesignConfig:
    """What a designer needs besides the city and the seed."""

    n_routes: int | None = None  # K; default city.constraints.n_routes
    max_nodes: int | None = None  # L_max; default city.constraints.max_nodes
    min_nodes: int | None = None  # default city.constraints.min_nodes
    init: str = "transit_center"  # "transit_center" | "random"
    alpha: float = 0.3
    sim_mode: str = "fast"  # objective simulations of the genetic designer
    sim_config: object = None  # transitnet.sim.SimConfig or None (defaults)
    reward: RewardConfig = field(default_factory=RewardConfig)
    ga: GAConfig = field(default_factory=GAConfig)
    progress: bool = True

    def __post_init__(self):
        if self.init not in INITS:
            raise TransitnetError(f"unknown init {self.init!r}; choose one of {', '.join(INITS)}")
        # the scenario the objective-driven designers simulate: the one rule (sim.scenario)
        validate_scenario(self.alpha, 0, self.sim_mode,
                          getattr(self.sim_config, "uxsim_engine", "python"))

    def resolved(self, city: City) -> "DesignConfig":
        """The config with K, L_max and L_min filled in from the city's constraints."""
        c = city.constraints
        return replace(self,
                       n_routes=c.n_routes if self.n_routes is None else int(self.n_routes),
                       max_nodes=c.max_nodes if self.max_nodes is None else int(self.max_nodes),
                       min_nodes=c.min_nodes if self.min_nodes is None else int(self.min_nodes))


Designer = Callable[[City, DesignConfig, int], "RouteNetwork"]  # noqa: F821
DESIGNERS: dict[str, Designer] = {}


def register(name: str):
    """Decorator: register a designer under `name`."""

    def deco(fn: Designer) -> Designer:
        DESIGNERS[name] = fn
        fn.designer_name = name
        return fn

    return deco


def get_designer(name: str) -> Designer:
    try:
        return DESIGNERS[name]
    except KeyError:
        raise TransitnetError(f"unknown designer {name!r}; choose from "
                              f"{', '.join(DESIGNERS)}") from None


def design(name: str, city: City, config: DesignConfig | None = None, seed: int = 0):
    """Run designer `name` on `city` and return its RouteNetwork."""
    config = config or DesignConfig()
    _, seed, _, _ = validate_scenario(config.alpha, seed, config.sim_mode)
    return get_designer(name)(city, config, seed)
