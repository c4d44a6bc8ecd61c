"""The scenario grid of an experiment: its settings (`ExperimentSettings`: city, α, inits,
designers, designs, evaluation, budgets), its jobs (designer × α × init × seed) and the checks of
both, made before anything is written (`check_settings`, `check_budget`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from transitnet.data.limits import MAX_VEHICLES
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.experiments.run_folder import city_fingerprint, json_safe
from transitnet.sim.config import SimConfig

ALL_DESIGNERS = ("real_world", "random_walk", "greedy_demand", "greedy_shortest", "genetic")
SEARCH_DESIGNERS = ("genetic", "learned_best_of_n", "mcts", "learned_genetic")
"""The designers that spend fast simulations searching: `--sim-budget` binds them all."""
KEY_COLUMNS = ("designer", "alpha", "init", "seed")
REAL_WORLD_INIT = "existing"
METRIC_COLUMNS = ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min",
                  "route_efficiency", "fleet_size", "bus_utilization", "demand_served", "psi",
                  "omega")
"""Metric columns every row must carry as numbers (the summary's table)."""
DESIGN_HASH_COLUMN = "design_sha256"
REQUIRED_COLUMNS = KEY_COLUMNS + ("reward",) + METRIC_COLUMNS + (DESIGN_HASH_COLUMN,)
EXISTING_BUDGET = "existing"
"""`--fleet-budget existing`: the real network's fleet at the row's α."""


def existing_fleet(city, alpha: float, sim: SimConfig) -> int:
    """The max-load fleet of the city's existing routes at `alpha` (no budget)."""
    from transitnet.network.frequencies import budget_frequencies
    from transitnet.network.routes import RouteNetwork

    if not city.existing_routes:
        raise TransitnetError(f"--fleet-budget existing: {city.name} has no existing routes "
                              f"to take the fleet from; give a number of vehicles")
    net = RouteNetwork.existing(city).validate(None)
    fr = budget_frequencies(city, net, float(alpha), service=replace(sim, fleet_budget=None))
    return int(fr.vehicles.sum())


@dataclass(frozen=True)
class ExperimentSettings:
    city: str = "bloomington"
    alphas: tuple = (0.3, 1.0)
    inits: tuple = ("transit_center", "random")
    n_designs: int = 5
    designers: tuple = ALL_DESIGNERS
    eval_mode: str = "uxsim"
    sim_seeds: tuple = (0,)
    ga_seconds: float = 60.0
    ga_evaluations: int | None = None
    ga_population: int = 24
    maps: bool = True
    jobs: int = 1
    progress: bool = True
    backend: str = "local"
    """`--backend local|ray`: where the designs run (`pool` or `ray_backend`); not part of the
    fingerprint, because a row does not depend on it."""
    ray_address: str | None = None
    """`--ray-address ADDR`: the Ray cluster to join (None: start a local one with `jobs` CPUs)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Simulation settings of the evaluation (and of the genetic designer's objective)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward coefficients of the `reward` column (and of the genetic designer's objective)."""
    fleet_budget: int | str | None = None
    """The fleet budget B of every design and evaluation: a number of vehicles, "existing"
    (the real network's max-load fleet at each α: 49 / 134 on Bloomington) or None (no budget;
    `sim.fleet_budget` stands). A list of budgets is `run_frontier`."""
    # ----- the learned designers (see `experiments.learned`) --------------------------------
    policy: str | None = None
    """`--policy NAME|PATH`: one policy for every configuration."""
    policies: str | None = None
    """`--policies DIR`: DIR/<city>-a<α>-<init>/policy.pt per configuration."""
    train_episodes: int | None = None
    """`--train-episodes N`: train the missing policies (N episodes each)."""
    learned_samples: int | None = None
    """`--learned-samples N`: the N of learned_best_of_n."""
    sim_budget: int | None = None
    """`--sim-budget N`: the fast simulations one design of a searching designer may use
    (`SEARCH_DESIGNERS`), counted the same way for all: genetic's evaluations, best-of-N's
    ⌊N / K⌋ networks × K route ends, mcts's complete networks (`with_sim_budget`)."""
    mcts_start_draws: int = 1
    """`--mcts-start-draws D`: `MCTSConfig.start_draws` of the mcts designs."""
    trained_policies: str | None = None
    """Where `--train-episodes` trains when no --policies is given (None: OUT/policies; the
    frontier's budget folders share the top folder's)."""
    learned_policy_files: tuple = ()
    """((α, init, policy path), ...): resolved by `run_experiment` before the designs run."""

    def only(self, designers) -> "ExperimentSettings":
        """These settings for a sub-experiment of `designers` alone (a frontier's real-network
        run, an anytime curve's designers without a budget): the simulation budget and the
        tree search's settings dropped when none of them searches, the policy options when
        none is learned — settings they do not use must not refuse them."""
        from transitnet.experiments.learned import LEARNED_DESIGNERS

        designers = tuple(designers)
        st = replace(self, designers=designers)
        if not any(d in SEARCH_DESIGNERS for d in designers):
            ga_seconds = (60.0 if math.isinf(float(self.ga_seconds))
                          and self.ga_evaluations is None else self.ga_seconds)
            st = replace(st, sim_budget=None, mcts_start_draws=1, ga_seconds=ga_seconds)
        if not any(d in LEARNED_DESIGNERS for d in designers):
            st = replace(st, policy=None, policies=None, train_episodes=None)
        return st

    def with_sim_budget(self, city) -> "ExperimentSettings":
        """These settings with `sim_budget` turned into each searching designer's own form:
        `ga_evaluations` = N, `learned_samples` = ⌊N / K⌋ (K = the city's routes; mcts reads
        `sim_budget` itself)."""
        n = self.sim_budget
        if n is None:
            return self
        k = int(city.constraints.n_routes)
        if "learned_best_of_n" in self.designers and n < k:
            raise TransitnetError(f"--sim-budget {n}: below the {k} fast simulations of one "
                                  f"network of learned_best_of_n (K = {k} route ends)")
        return replace(self, ga_evaluations=int(n),
                       learned_samples=(max(1, n // k) if "learned_best_of_n" in self.designers
                                        else self.learned_samples))

    def budget_at(self, city, alpha: float) -> int | None:
        """B at modal split `alpha` (resolves "existing" on `city`)."""
        b = self.fleet_budget
        if b is None:
            return self.sim.fleet_budget
        if b == EXISTING_BUDGET:
            return existing_fleet(city, alpha, self.sim)
        return int(b)

    def sim_at(self, city, alpha: float) -> SimConfig:
        """The simulation settings of the designs and evaluations at `alpha` (budget set)."""
        b = self.budget_at(city, alpha)
        return self.sim if b == self.sim.fleet_budget else replace(self.sim, fleet_budget=b)

    def genetic_config(self):
        """The `GAConfig` of the genetic designs (budget from these settings)."""
        from transitnet.designers import GAConfig

        return GAConfig(time_budget_s=float(self.ga_seconds), max_evaluations=self.ga_evaluations,
                        population=int(self.ga_population))

    def mcts_config(self):
        """The `MCTSConfig` of the mcts designs (budget from these settings)."""
        from transitnet.designers.base import MCTSConfig

        return MCTSConfig(max_evaluations=self.sim_budget,
                          start_draws=int(self.mcts_start_draws))

    def _mcts_settings(self) -> dict:
        """The mcts settings that differ from `MCTSConfig`'s defaults (budget aside)."""
        return non_default_mcts(asdict(self.mcts_config()))

    def fingerprint(self, city=None) -> dict:
        """Everything that fixes what a row means (a resumed run must match it exactly).

        With `city` (the loaded City), the city's data are part of it (`city_fingerprint`)."""
        from transitnet import __version__

        sim = self.sim.to_json()
        sim.pop("progress", None)  # display only
        # settings added after experiments were first recorded: absent at their defaults, so
        # a folder written before them resumes
        for k, default in (("fleet_budget", None), ("cost_per_vehicle_hour", 0.0),
                           ("cost_per_vehicle_km", 0.0)):
            if k in sim and sim[k] == default:
                sim.pop(k)
        mcts = self._mcts_settings() if "mcts" in self.designers else {}
        return {"transitnet_version": __version__,
                "city": (city_fingerprint(city, self.city) if city is not None
                         else {"name": self.city}),
                "eval_mode": self.eval_mode,
                "sim_seeds": [int(s) for s in self.sim_seeds],
                # the genetic designs depend on its budget: never mix budgets in one table
                # null: no time limit (strict JSON has no Infinity)
                "ga_budget": {"seconds": (None if math.isinf(float(self.ga_seconds))
                                          else float(self.ga_seconds)),
                              "evaluations": self.ga_evaluations,
                              "population": self.ga_population},
                # and on every other tuning value of the genetic algorithm
                "ga_config": json_safe({k: v for k, v in asdict(self.genetic_config()).items()
                                         if k not in ("time_budget_s", "max_evaluations",
                                                      "population")}),
                "sim_config": sim,
                "reward": self.reward.to_dict(),
                **({"sim_budget": int(self.sim_budget)} if self.sim_budget is not None else {}),
                # the tree search's settings (its budget is sim_budget's); absent at their
                # defaults, so a folder written before they were recorded resumes
                **({"mcts_config": mcts} if mcts else {}),
                **({"fleet_budget": {"spec": self.fleet_budget,
                                     "vehicles": {fmt_alpha(a): self.budget_at(city, a)
                                                  for a in self.alphas}
                                     if city is not None else None}}
                   if self.fleet_budget is not None else {})}


def non_default_mcts(values: dict) -> dict:
    """Of the tree search's settings `values` (`MCTSConfig` as a dict, or as an experiment.json
    recorded it), those that differ from the defaults, JSON-safe; the budget (sim_budget's) is
    never among them. The fingerprint records these, and a record that holds every setting is
    read through this too, so both spell one configuration alike."""
    from transitnet.designers.base import MCTSConfig

    default = json_safe(asdict(MCTSConfig()))
    return {k: v for k, v in json_safe(values).items()
            if k != "max_evaluations" and (k not in default or v != default[k])}


@dataclass(frozen=True)
class Job:
    designer: str
    alpha: float
    init: str
    seed: int

    @property
    def key(self) -> tuple:
        return (self.designer, fmt_alpha(self.alpha), self.init, str(self.seed))

    @property
    def name(self) -> str:
        return f"{self.designer}__{self.init}__a{fmt_alpha(self.alpha)}__s{self.seed}"


def fmt_alpha(a) -> str:
    """0.3 -> "0.3", 1 -> "1.0" (the spelling of the paper and of results.csv).

    The shortest spelling that reads back as the same float (`repr`), so two modal splits that
    differ anywhere (0.3 and 0.3000001) never share a row key, a design file or a resume slot."""
    return repr(float(a))




def plan_jobs(settings: ExperimentSettings) -> list[Job]:
    jobs = []
    for alpha in settings.alphas:
        for d in settings.designers:
            if d == "real_world":
                jobs.append(Job(d, float(alpha), REAL_WORLD_INIT, 0))
                continue
            for init in settings.inits:
                for s in range(settings.n_designs):
                    jobs.append(Job(d, float(alpha), init, s))
    return jobs


def check_settings(settings: ExperimentSettings) -> None:
    from transitnet.designers import DESIGNERS
    from transitnet.env.construction import INITS
    from transitnet.network.service import validate_alpha
    from transitnet.sim.scenario import validate_engine, validate_evaluation_seed, validate_mode

    if not settings.designers:
        raise TransitnetError("--designers: name at least one designer")
    if not settings.alphas:
        raise TransitnetError("--alpha: give at least one modal split")
    if not settings.inits and any(d != "real_world" for d in settings.designers):
        raise TransitnetError("--init: give at least one route start (transit_center, random)")
    for d in settings.designers:
        if d not in DESIGNERS:
            raise TransitnetError(f"unknown designer {d!r}; choose from {', '.join(DESIGNERS)}")
    for i in settings.inits:
        if i not in INITS:
            raise TransitnetError(f"unknown init {i!r}; choose from {', '.join(INITS)}")
    if not isinstance(settings.sim, SimConfig):
        raise TransitnetError(f"sim settings must be a SimConfig, got {type(settings.sim).__name__}")
    # the one scenario rule (sim.scenario), named after the option that gave the value
    for a in settings.alphas:
        scenario_check("--alpha", lambda: validate_alpha(a))
    scenario_check("--eval-mode", lambda: validate_mode(settings.eval_mode))
    scenario_check("SimConfig.uxsim_engine", lambda: validate_engine(settings.sim.uxsim_engine))
    from transitnet.data.limits import (MAX_DESIGNS, MAX_EVALUATIONS, MAX_JOBS, MAX_POPULATION,
                                   check_budget, check_count)

    check_count("--designs", settings.n_designs, 1, MAX_DESIGNS)
    if not settings.sim_seeds:
        raise TransitnetError("need at least one simulation seed")
    for seed in settings.sim_seeds:
        scenario_check("--sim-seed", lambda: validate_evaluation_seed(seed))
    check_count("--jobs", settings.jobs, 1, MAX_JOBS)
    from transitnet.experiments.ray_backend import check_backend

    check_backend(settings.backend, settings.ray_address)
    # every genetic budget is finite and stated: at most a week, at most 10^8 simulations
    gs = check_budget("--ga-seconds", settings.ga_seconds, allow_inf=True)
    if settings.ga_evaluations is not None:
        check_count("--ga-evaluations", settings.ga_evaluations, 1, MAX_EVALUATIONS)
    if settings.sim_budget is not None:
        check_count("--sim-budget", settings.sim_budget, 1, MAX_EVALUATIONS)
        given = [o for o, v in (("--ga-evaluations", settings.ga_evaluations),
                                ("--learned-samples", settings.learned_samples)) if v is not None]
        if given:
            raise TransitnetError(f"--sim-budget sets the budget of every searching designer; "
                                  f"give it or {' / '.join(given)}, not both")
        if not any(d in SEARCH_DESIGNERS for d in settings.designers):
            raise TransitnetError(f"--sim-budget: no searching designer in --designers (one of "
                                  f"{', '.join(SEARCH_DESIGNERS)})")
        ga = [d for d in ("genetic", "learned_genetic") if d in settings.designers]
        if ga and settings.sim_budget < settings.ga_population:
            raise TransitnetError(f"--sim-budget {settings.sim_budget}: below the genetic "
                                  f"population of {settings.ga_population} ({ga[0]} evaluates "
                                  f"its first generation whole)")
    if math.isinf(gs) and settings.ga_evaluations is None and settings.sim_budget is None:
        raise TransitnetError("--ga-seconds inf needs --ga-evaluations N (or --sim-budget N): "
                              "every genetic budget must be finite")
    check_count("the genetic population", settings.ga_population, 2, MAX_POPULATION)
    check_count("--mcts-start-draws", settings.mcts_start_draws, 1, 1000)
    if settings.mcts_start_draws != 1 and "mcts" not in settings.designers:
        raise TransitnetError("--mcts-start-draws: no mcts in --designers")
    if not isinstance(settings.reward, RewardConfig):
        raise TransitnetError(f"reward settings must be a RewardConfig, got "
                              f"{type(settings.reward).__name__}")
    check_reward(settings.reward)
    from transitnet.experiments.learned import check_learned_settings

    check_learned_settings(settings)


def check_reward(reward: RewardConfig) -> None:
    """Finite coefficients; a travel-time standard in (0, 60] minutes (τ saturates at an
    hour, so a larger one could never bind) with a non-negative penalty."""
    for k, v in reward.to_dict().items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TransitnetError(f"RewardConfig.{k} must be a finite number, got {v!r}")
    cap = reward.max_travel_time_min
    if cap is not None and not 0 < cap <= 60:
        raise TransitnetError(f"--max-travel-time must be in (0, 60] minutes (the reward's τ "
                              f"saturates at 60), got {cap:g}")
    if cap is not None and reward.beta_travel_cap < 0:
        raise TransitnetError(f"RewardConfig.beta_travel_cap must be ≥ 0 (a penalty), got "
                              f"{reward.beta_travel_cap:g}")


def check_budget(settings: ExperimentSettings, city) -> None:
    """Every budget is "existing" or a whole number of vehicles ≥ the routes of every design."""
    b = settings.fleet_budget
    if b is None:
        return
    if b != EXISTING_BUDGET and (isinstance(b, bool) or not isinstance(b, int) or b < 1
                                 or b > MAX_VEHICLES):
        raise TransitnetError(f"--fleet-budget must be a whole number of vehicles in "
                              f"1..{MAX_VEHICLES:,} or 'existing', got {b!r}")
    routes = []
    if any(d != "real_world" for d in settings.designers):
        routes.append(("designs", city.constraints.n_routes))
    if "real_world" in settings.designers and city.existing_routes:
        routes.append(("the existing network", len(city.existing_routes)))
    for a in settings.alphas:
        vehicles = settings.budget_at(city, a)
        for what, k in routes:
            if vehicles < k:
                raise TransitnetError(f"--fleet-budget {b}: {vehicles} vehicles at α = "
                                      f"{fmt_alpha(a)} is below the {k} routes of {what} "
                                      f"(every route needs a vehicle)")


def scenario_check(option: str, check) -> None:
    from transitnet.network.service import ScenarioError

    try:
        check()
    except ScenarioError as exc:
        raise TransitnetError(f"{option}: {exc}") from None


