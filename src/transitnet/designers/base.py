"""One interface for every designer: `design(city, config, seed) -> RouteNetwork`.

Designers are registered by name (`DESIGNERS`); `get_designer(name)` returns the callable and
`design(name, city, config, seed)` runs it. `DesignConfig` carries the constraints (K, L_max,
init), the scenario the objective-driven designers optimise for (α, simulation mode and seed,
reward coefficients) and the genetic algorithm's budget.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Callable

from transitnet.data.city import City
from transitnet.env.construction import INITS
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.sim.scenario import validate_scenario


@dataclass(frozen=True)
class MCTSConfig:
    """Settings of the policy-guided tree search (`learn.tree_search`, designer `mcts`)."""

    simulations_per_move: int | None = None
    """Tree simulations (one policy-value forward each) before every decision; None: 16, or
    with a budget and rollouts the number that spends it over the episode's K · L_max
    decisions at most, round(max_evaluations / (K · L_max)) within 4..32 (`moves_for`)."""
    c_puct: float = 1.5
    """Weight of the prior term in PUCT against the [0, 1]-scaled mean value."""
    warmup_samples: int = 4
    """Whole policy episodes (the first greedy) simulated before the tree: they calibrate the
    critic to R_final and are candidates themselves."""
    max_evaluations: int | None = None
    """Fast simulations of complete networks the search may use (warm-up included); None:
    unbounded (every complete network the tree reaches is simulated once)."""
    rollout_mix: float = 0.5
    """λ of AlphaGo's leaf evaluation: a new leaf's value is (1 − λ) · the calibrated critic
    + λ · the R_final of a greedy policy rollout from it to a complete network (one counted
    fast simulation, while the budget lasts). 0: the critic alone (AlphaTransit's choice: the
    search then simulates only the complete networks its tree reaches, few of the budget)."""
    start_draws: int = 1
    """With random starts (`init="random"`), the environment draws the K routes' start nodes,
    so the tree searches the node choices of one draw. With D > 1, D draws (the design seed's
    and D − 1 derived env seeds) are each decoded greedily and simulated (counted), and the
    tree is rooted at the draw whose greedy network scored best. 1: the design seed's draw
    alone. No effect from the transit centre (nothing is drawn)."""
    dirichlet_alpha: float | None = None
    """Dirichlet noise on the root's priors (AlphaZero uses 0.3); None: no noise."""
    dirichlet_share: float = 0.25
    """Weight of the noise in the root's priors when it is on."""

    def moves_for(self, n_routes: int, max_nodes: int) -> int:
        """The tree simulations per decision (see `simulations_per_move`)."""
        if self.simulations_per_move is not None:
            return int(self.simulations_per_move)
        if self.max_evaluations is None or self.rollout_mix <= 0:
            return 16
        return int(min(32, max(4, round(self.max_evaluations / (n_routes * max_nodes)))))


@dataclass(frozen=True)
class LearnedGAConfig:
    """How the policy takes part in the genetic algorithm (designer `learned_genetic`,
    `learn.policy_operator`); the GA itself is `DesignConfig.ga`."""

    policy_networks: int = 8
    """Networks the policy decodes into the first population (the first greedy), before the
    construction rules' and the random ones."""
    rebuild_rate: float = 0.3
    """Share of the children whose mutation is the policy rebuilding one route (chosen at
    random) given the others; the rest mutate as in the plain GA."""


@dataclass(frozen=True)
class GAConfig:
    """Budget, operators and every tuning value of the genetic designer (`designers.genetic`).

    The defaults are the values the designs in README/BENCHMARKS were made with. Rates are
    probabilities in [0, 1]; "attempts" and "rounds" bound loops that may fail to produce a
    feasible network, so the search always ends.
    """

    # ----- budget ---------------------------------------------------------------------------
    time_budget_s: float = 60.0
    """Stop after this many seconds (checked before each child; the initial population is
    always evaluated whole)."""
    max_evaluations: int | None = None
    """Stop after this many simulations (fitness evaluations); None = time budget only."""
    fitness_seed_offset: int = 1000
    """Fitness simulations use seed `fitness_seed_offset + design seed`, not the seeds the
    experiments evaluate with, so the search cannot tune itself to one draw of the passengers."""

    # ----- population and selection --------------------------------------------------------
    population: int = 24
    """Networks per generation."""
    elites: int = 2
    """Best networks copied unchanged into the next generation."""
    tournament: int = 3
    """Networks drawn (without replacement) per tournament; the fittest is a parent."""

    # ----- initial population --------------------------------------------------------------
    seeding_rounds: int = 2
    """Networks each construction rule (greedy demand, greedy shortest, random walk) is asked
    for, before repair, at the start."""
    fill_attempts_per_slot: int = 50
    """Random networks tried per population slot to fill the first generation."""
    fill_demand_bias_min: float = 0.3
    fill_demand_bias_max: float = 1.0
    """Each route of a random network is grown with a demand bias drawn uniformly from
    [min, max] (see `demand_weight_floor`)."""

    # ----- breeding -------------------------------------------------------------------------
    child_attempts_per_slot: int = 20
    """Children tried per population slot in one generation (duplicates and unrepairable
    children are discarded)."""
    crossover_rate: float = 0.9
    """Probability that a child is a crossover of two parents (else a copy of the first)."""
    mutation_rate: float = 0.9
    """Probability that a child gets at least one mutation."""
    repeat_mutation_rate: float = 0.5
    """After each mutation, the probability of one more."""
    extend_weight: float = 0.3
    """Share of mutations that extend a terminal by one node."""
    trim_weight: float = 0.2
    """Share of mutations that drop a terminal node."""
    replace_weight: float = 0.25
    """Share of mutations that replace a route by a newly grown one."""
    reroute_weight: float = 0.25
    """Share of mutations that re-route a segment of a route (the four shares sum to 1)."""

    # ----- route generators and repair ------------------------------------------------------
    min_grown_nodes: int = 4
    """A grown route's target length is drawn from max(L_min, min(L_max, this))..L_max."""
    demand_weight_floor: float = 1.0
    """A route grown with demand bias b draws, per step with probability b, the next node
    ∝ (demand to the route so far + this floor), else uniformly; the floor keeps a node
    without demand possible."""
    extend_demand_rate: float = 0.5
    """Probability that an extension draws the new terminal ∝ demand (else uniformly)."""
    route_attempts: int = 20
    """Tries to grow one new route before giving up."""
    covered_start_rate: float = 0.8
    """init="random": probability that a new route starts on a node the network already
    covers (keeps the network connected); else anywhere on the road graph."""
    repair_rounds_per_route: int = 4
    repair_rounds_extra: int = 10
    """Repair replaces one bad route per round, for at most per_route × K + extra rounds."""
    reroute_jitter_min: float = 0.5
    reroute_jitter_max: float = 2.0
    """A re-routed segment is a shortest path on link lengths × U(min, max) (randomised)."""
    reroute_avoid_interior_rate: float = 0.7
    """Probability that the new segment must avoid the old one's interior nodes."""

    def __post_init__(self):
        def bad(field: str, why: str):
            raise TransitnetError(f"GAConfig.{field} {why}, got {getattr(self, field)!r}")

        def whole(field: str, lo: int):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
                bad(field, f"must be a whole number >= {lo}")

        def number(field: str, lo: float, hi: float = math.inf, lo_open: bool = False):
            v = getattr(self, field)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and not math.isnan(v)
            if not ok or v > hi or v < lo or (lo_open and v == lo):
                bad(field, f"must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")

        number("time_budget_s", 0.0)
        if self.max_evaluations is not None:
            whole("max_evaluations", 1)
        elif math.isinf(self.time_budget_s):
            bad("time_budget_s", "must be finite when max_evaluations is None (else no end)")
        whole("fitness_seed_offset", 0)
        whole("population", 2)
        whole("elites", 0)
        if self.elites >= self.population:
            bad("elites", f"must be < population ({self.population})")
        whole("tournament", 1)
        whole("seeding_rounds", 0)
        for f in ("fill_attempts_per_slot", "child_attempts_per_slot", "route_attempts",
                  "repair_rounds_per_route", "repair_rounds_extra"):
            whole(f, 1)
        whole("min_grown_nodes", 2)
        for f in ("fill_demand_bias_min", "fill_demand_bias_max", "crossover_rate",
                  "mutation_rate", "repeat_mutation_rate", "extend_weight", "trim_weight",
                  "replace_weight", "reroute_weight", "extend_demand_rate", "covered_start_rate",
                  "reroute_avoid_interior_rate"):
            number(f, 0.0, 1.0)
        if self.fill_demand_bias_max < self.fill_demand_bias_min:
            bad("fill_demand_bias_max", f"must be >= fill_demand_bias_min "
                                        f"({self.fill_demand_bias_min})")
        if self.repeat_mutation_rate == 1.0:
            bad("repeat_mutation_rate", "must be < 1 (else mutation never stops)")
        if abs(sum(self.mutation_weights) - 1.0) > 1e-9:
            raise TransitnetError("GAConfig mutation weights (extend, trim, replace, reroute) "
                                  f"must sum to 1, got {self.mutation_weights}")
        number("demand_weight_floor", 0.0, lo_open=True)
        number("reroute_jitter_min", 0.0, lo_open=True)
        number("reroute_jitter_max", self.reroute_jitter_min)

    @property
    def mutation_weights(self) -> tuple[float, float, float, float]:
        """(extend, trim, replace, reroute) probabilities."""
        return (self.extend_weight, self.trim_weight, self.replace_weight, self.reroute_weight)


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
    mcts: MCTSConfig = field(default_factory=MCTSConfig)
    learned_ga: LearnedGAConfig = field(default_factory=LearnedGAConfig)
    progress: bool = True
    # ----- the learned designers (`designers.learned`) ---------------------------------------
    policy: str | None = None
    """`--policy NAME|PATH`: one policy for every configuration (shipped name, policy.pt or
    RUN_DIR); None = `policies` or the shipped policy for the city, α and init."""
    policies: str | None = None
    """`--policies DIR`: trained runs laid out as DIR/<city>-a<α>-<init>/policy.pt."""
    samples: int | None = None
    """N of `learned_best_of_n` (networks sampled, the best by the fast evaluator's R_final);
    `learned` always decodes greedily."""

    def __post_init__(self):
        if self.init not in INITS:
            raise TransitnetError(f"unknown init {self.init!r}; choose one of {', '.join(INITS)}")
        if self.samples is not None and (isinstance(self.samples, bool) or
                                         not isinstance(self.samples, numbers.Integral)
                                         or self.samples < 1):
            raise TransitnetError(f"DesignConfig.samples must be a whole number >= 1, got "
                                  f"{self.samples!r}")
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
