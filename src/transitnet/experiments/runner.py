"""`run_experiment`: design with every designer, evaluate every design, write the results.

Layout of the output folder DIR:

- `results.csv`: one row per design × configuration: designer, alpha, init, seed, reward (the
  terminal reward R_final of the complete network, from the evaluation simulation, with the
  experiment's `RewardConfig`), then every metric key of `transitnet simulate --json` (nested
  objects flattened as `passengers.completed` etc.; lists left out; the simulation's own seed as
  `sim_seed`), then design_s / eval_s and `design_sha256` (the SHA-256 of the design file the
  row was computed from).
- `designs/<designer>__<init>__a<alpha>__s<seed>.json`: each design's routes (node ids).
- `maps/<same name>.png`, `summary.md`, `bars.png` (+ `bars_<init>.png`): see `report`.
- `experiment.json`: the fingerprint of everything a row depends on (see `fingerprint`).
- with several fleet budgets (`run_frontier`, `--fleet-budget 30 49 70 100`): one such
  experiment per budget in `DIR/budget_<B>/`, and in DIR the cost–service frontier of all of
  them: `frontier.csv` (every row with its `budget`), `frontier.md`, `frontier.png`.
- `.lock`: the lock file that makes the folder belong to one running experiment.

Guarantees (each one mechanism, checked before anything is written):

- **One folder, one running experiment.** The run holds an exclusive OS lock (`flock`) on
  `DIR/.lock` from its first write to its end; a second run on the same DIR stops at once with
  an error naming the folder. Under the lock the run removes the temporary files
  (`.<name>.<random>.tmp`) that a killed run (SIGKILL) left in DIR, designs/ and maps/.
- **A row and its design file are one design.** A design is saved (atomically) first and the row
  is computed from the routes read back from that file; a design file that exists is never
  redesigned, its routes are evaluated. Every row records the design file's SHA-256; on resume a
  row whose design file is missing or has changed is recomputed from the file.
- **Resume only against the same inputs.** `experiment.json` records the city's data (SHA-256 of
  each file it was loaded from, and of its content: nodes, links, demand, existing routes,
  metadata), the evaluation mode and seeds, the genetic budget and tuning (`GAConfig`), the
  simulation settings (`SimConfig`, fast-mode switches included), the fleet budget (and the
  vehicles it stands for at each α), the reward coefficients
  (`RewardConfig`), the SHA-256 of every policy file the learned designers use and their N
  (`experiments.learned`; configurations not recorded yet are added) and the transitnet
  version. A rerun with different inputs is refused with a message saying what
  changed; a damaged or foreign experiment.json is one clear error, and so is a results.csv
  without an experiment.json beside it (nothing says what its rows were computed from).
- **A damaged results.csv is not trusted.** On resume every row is checked (complete, numeric
  metrics, a well-formed key, no duplicated key, its design file unchanged); a bad row is
  reported as a warning with file and line and recomputed (the rewritten table drops it). A
  table whose header lacks a needed column, or that is not UTF-8 text, stops the run with one
  error and is left untouched (its rows may be someone's only copy).
- **Validate before writing.** Settings (α, seeds, mode through the one scenario rule of
  `sim.scenario`), the city and the output path are checked before DIR or any file in it is
  created; every budget is finite (`ga_seconds = inf` needs `ga_evaluations`). summary.md is
  rewritten after every recorded row, so it never describes another table than results.csv.
- **Interrupts.** Ctrl-C stops the run (workers ignore SIGINT; the parent cancels the queued
  jobs and terminates the workers), keeps every row recorded so far and raises
  `ExperimentInterrupted` ("interrupted; rerun the same command to resume"). With `jobs > 1` a
  failing job cancels the jobs not yet started and the rows of those still running are recorded
  before the error is raised. Files are written to a temporary name and renamed, so an
  interrupted run never leaves a half-written file.

Every design is evaluated with the same simulation seeds (`sim_seeds`; metrics averaged when
more than one). `real_world` is designed once per α (init "existing", seed 0). Rerunning with
the same DIR skips the rows already in results.csv. summary.md and the figures describe the rows
of this run's plan (alphas × designers × inits × designs); other rows in results.csv (from a run
with more designs, say) are kept but not summarised. A designed network that breaks the design
constraints (K, L_min, L_max) stops the run with a clear error before it is saved or evaluated.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path


from transitnet.atomic import atomic_write_text, remove_stale_temp_files
from transitnet.data.limits import MAX_VEHICLES
from transitnet.env.reward import RewardConfig
from transitnet.errors import ExperimentInterrupted, TransitnetError
from transitnet.experiments.run_folder import (budget_folder, check_kind, check_out_folder,
                                               city_fingerprint, claim, design_name,
                                               fingerprint_changes, json_safe, read_record,
                                               refuse_changes, sha256_file)
from transitnet.sim.config import SimConfig

ALL_DESIGNERS = ("real_world", "random_walk", "greedy_demand", "greedy_shortest", "genetic")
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
    trained_policies: str | None = None
    """Where `--train-episodes` trains when no --policies is given (None: OUT/policies; the
    frontier's budget folders share the top folder's)."""
    learned_policy_files: tuple = ()
    """((α, init, policy path), ...): resolved by `run_experiment` before the designs run."""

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
                **({"fleet_budget": {"spec": self.fleet_budget,
                                     "vehicles": {_fmt_alpha(a): self.budget_at(city, a)
                                                  for a in self.alphas}
                                     if city is not None else None}}
                   if self.fleet_budget is not None else {})}


@dataclass(frozen=True)
class Job:
    designer: str
    alpha: float
    init: str
    seed: int

    @property
    def key(self) -> tuple:
        return (self.designer, _fmt_alpha(self.alpha), self.init, str(self.seed))

    @property
    def name(self) -> str:
        return f"{self.designer}__{self.init}__a{_fmt_alpha(self.alpha)}__s{self.seed}"


def _fmt_alpha(a) -> str:
    """0.3 -> "0.3", 1 -> "1.0" (the spelling of the paper and of results.csv).

    The shortest spelling that reads back as the same float (`repr`), so two modal splits that
    differ anywhere (0.3 and 0.3000001) never share a row key, a design file or a resume slot."""
    return repr(float(a))


# ----------------------------------------------------------------------------------------------
# fingerprints
# ----------------------------------------------------------------------------------------------
def check_resume(meta_path: Path, fp: dict, out: Path) -> None:
    """Refuse a resume whose inputs differ from the recorded ones, saying what changed."""
    old = read_record(meta_path)
    # absent: no budget; learned: compared entry by entry below
    missing = [k for k in fp if k not in old and k not in ("fleet_budget", "learned")]
    if missing:
        raise TransitnetError(f"{meta_path}: no {', '.join(repr(k) for k in missing)} entry "
                              f"(written by another transitnet version?); cannot tell whether "
                              f"its rows match this run, use another --out folder")
    from transitnet.experiments.learned import learned_changes

    changes = fingerprint_changes({k: v for k, v in old.items() if k != "learned"},
                                  json.loads(json.dumps({k: v for k, v in fp.items()
                                                         if k != "learned"})))
    changes += learned_changes(old.get("learned"), fp.get("learned"))
    refuse_changes(out, changes, "results of a different experiment")


# ----------------------------------------------------------------------------------------------
# results.csv
# ----------------------------------------------------------------------------------------------
def read_rows(path: Path) -> list[dict]:
    """All rows of a CSV (no checks; see `read_results` for the checked table)."""
    if not Path(path).is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_results(path: Path, out: Path | None = None) -> tuple[list[dict], list[str]]:
    """The rows of results.csv that can be trusted, and a message per row that cannot.

    A row is bad when it is cut short or too long, has a non-numeric reward or metric, a
    malformed key, a key that appears twice (every copy is bad), or (with `out`) a design file
    that is missing or differs from the one the row was computed from. A header without a
    needed column, or a file that is not UTF-8, raises TransitnetError (the file is left as is).
    """
    path = Path(path)
    if not path.is_file():
        return [], []
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TransitnetError(f"{path}: not UTF-8 text (byte {exc.start}); move it away to "
                              f"recompute every row") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader)
    except StopIteration:
        return [], []  # an empty file holds no rows
    except csv.Error as exc:
        raise TransitnetError(f"{path}, line 1: unreadable header ({exc})") from None
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise TransitnetError(f"{path}, line 1: column {dup[0]!r} appears twice in the header; "
                              f"move the file away to recompute every row")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise TransitnetError(f"{path}, line 1: no column {', '.join(map(repr, missing))} in "
                              f"the header; move the file away to recompute every row")
    candidates, problems = [], []
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            problems.append(f"{path}, line {reader.line_num}: unreadable row ({exc})")
            continue
        line = reader.line_num
        if not fields:
            continue  # a blank line
        if len(fields) != len(header):
            problems.append(f"{path}, line {line}: {len(fields)} fields, the header has "
                            f"{len(header)} (a row cut short or run together)")
            continue
        row = dict(zip(header, fields))
        why = _row_problem(row)
        if why:
            problems.append(f"{path}, line {line}: {why}")
            continue
        candidates.append((line, row))
    lines_of: dict = {}
    for line, row in candidates:
        lines_of.setdefault(tuple(row[k] for k in KEY_COLUMNS), []).append(line)
    rows = []
    for line, row in candidates:
        key = tuple(row[k] for k in KEY_COLUMNS)
        if len(lines_of[key]) > 1:
            problems.append(f"{path}, line {line}: the row {'/'.join(key)} appears on lines "
                            f"{', '.join(map(str, lines_of[key]))}")
            continue
        if out is not None:
            dpath = Path(out) / "designs" / f"{design_name(key)}.json"
            if not dpath.is_file():
                problems.append(f"{path}, line {line}: its design file {dpath} is missing")
                continue
            if sha256_file(dpath) != row[DESIGN_HASH_COLUMN]:
                problems.append(f"{path}, line {line}: its design file {dpath} is not the one "
                                f"the row was computed from (sha256 differs)")
                continue
        rows.append(row)
    return rows, problems


def _row_problem(row: dict) -> str | None:
    designer, alpha, init, seed = (row[k] for k in KEY_COLUMNS)
    if not designer or not init:
        return "empty designer or init"
    try:
        if _fmt_alpha(float(alpha)) != alpha or not 0 < float(alpha) <= 1:
            return f"alpha {alpha!r} is not a modal split in (0, 1] spelled as the runner does"
    except ValueError:
        return f"alpha {alpha!r} is not a number"
    if not (seed.isdigit() and str(int(seed)) == seed):
        return f"seed {seed!r} is not a whole number"
    for col in ("reward",) + METRIC_COLUMNS:
        try:
            v = float(row[col])
        except ValueError:
            return f"{col} {row[col]!r} is not a number"
        if col == "reward" and not math.isfinite(v):
            return f"reward {row[col]!r} is not a finite number"
    h = row[DESIGN_HASH_COLUMN]
    if len(h) != 64 or any(ch not in "0123456789abcdef" for ch in h):
        return f"{DESIGN_HASH_COLUMN} {h!r} is not a SHA-256"
    return None


def write_rows(path: Path, rows: list[dict]) -> None:
    """Rewrite the whole CSV (header = union of keys, first-seen order) atomically."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in cols})
    atomic_write_text(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------
# one job: design + evaluation
# ----------------------------------------------------------------------------------------------
def flatten_metrics(js: dict) -> dict:
    """`SimulationResult.to_json()` → flat scalar columns (nested dicts dotted, lists dropped).

    The simulation settings (`config`) are left out: they are the same for every row and
    recorded once, in experiment.json."""
    out: dict = {}
    for k, v in js.items():
        if k in ("alpha", "config"):
            continue
        if k == "seed":
            k = "sim_seed"
        if k == "mode":
            k = "eval_mode"
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if isinstance(v2, (int, float, str, bool)) or v2 is None:
                    out[f"{k}.{k2}"] = v2
        elif isinstance(v, (list, tuple)):
            continue
        else:
            out[k] = v
    return out


def _mean_rows(rows: list[dict]) -> dict:
    if len(rows) == 1:
        return rows[0]
    out = {}
    for k in rows[0]:
        vals = [r.get(k) for r in rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out[k] = sum(vals) / len(vals)
        else:
            out[k] = " ".join(str(v) for v in vals) if len(set(map(str, vals))) > 1 else vals[0]
    return out


def design_config_for(settings: ExperimentSettings, job: Job):
    from transitnet.designers import DesignConfig

    init = "transit_center" if job.init == REAL_WORLD_INIT else job.init
    return DesignConfig(init=init, alpha=float(job.alpha), sim_mode="fast",
                        sim_config=settings.sim, reward=settings.reward,
                        ga=settings.genetic_config(),
                        progress=settings.progress and settings.jobs == 1,
                        **_learned_design_options(settings, job))


def _learned_design_options(settings: ExperimentSettings, job: Job) -> dict:
    """The policy file (and N) of a learned design: the one resolved for its configuration."""
    from transitnet.experiments.learned import LEARNED_DESIGNERS

    if job.designer not in LEARNED_DESIGNERS:
        return {}
    for alpha, init, path in settings.learned_policy_files:
        if float(alpha) == float(job.alpha) and init == job.init:
            return {"policy": str(path), "samples": settings.learned_samples}
    raise TransitnetError(f"no policy resolved for {job.name} (run it through run_experiment)")


def run_job(city, settings: ExperimentSettings, job: Job, out: Path) -> dict:
    """Design (or reload) and evaluate one design; returns its results row.

    The row is always computed from the routes in the design file (saved first when the
    design is new), so the two cannot disagree; the row records the file's SHA-256."""
    from transitnet.data.city import DesignConstraints
    from transitnet.designers import design
    from transitnet.env.reward import sigma_tau
    from transitnet.network.routes import load_routes_json
    from transitnet.sim import evaluate

    path = out / "designs" / f"{job.name}.json"
    sim = settings.sim_at(city, job.alpha)  # the fleet budget of this α, if any
    cfg_d = design_config_for(settings, job)
    if sim is not settings.sim:
        cfg_d = replace(cfg_d, sim_config=sim)
    check = job.designer != "real_world"
    t0 = time.perf_counter()
    design_s = math.nan
    if not path.is_file():
        net = design(job.designer, city, cfg_d, job.seed)
        design_s = time.perf_counter() - t0
        if check:  # designed networks obey K, L_min, L_max (never silently)
            r = cfg_d.resolved(city)
            net.validate(DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes))
        net.save_routes_json(path)
    design_sha = sha256_file(path)
    net = load_routes_json(path, city, check=check)  # evaluate what was saved
    if check:
        r = cfg_d.resolved(city)
        net.validate(DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes))
    per_seed, rewards = [], []
    t1 = time.perf_counter()
    for s in settings.sim_seeds:
        res = evaluate(city, net, alpha=float(job.alpha), mode=settings.eval_mode, seed=int(s),
                       config=sim)
        sigma, tau = sigma_tau(res)
        rewards.append(settings.reward.final(res.psi, sigma, tau, res.omega))
        per_seed.append(flatten_metrics(res.to_json()))
    eval_s = time.perf_counter() - t1
    row = {"designer": job.designer, "alpha": _fmt_alpha(job.alpha), "init": job.init,
           "seed": job.seed, "reward": sum(rewards) / len(rewards)}
    row.update(_mean_rows(per_seed))
    if len(rewards) > 1:  # the spread over simulation seeds, not only its mean
        for s, r in zip(settings.sim_seeds, rewards):
            row[f"reward.sim_seed_{int(s)}"] = r
    row["design_s"] = design_s
    row["eval_s"] = eval_s
    row[DESIGN_HASH_COLUMN] = design_sha
    if settings.maps:
        from transitnet.outputs.figures import plot_map

        title = (f"{job.designer} · init {job.init} · α = {_fmt_alpha(job.alpha)} · seed {job.seed}"
                 f" · R_final {row['reward']:.2f}")
        plot_map(city, net, out / "maps" / f"{job.name}.png", title=title)
    return row


def _init_worker(parent_pid: int) -> None:
    """Workers leave Ctrl-C to the parent, which stops them; they die with the parent and do not
    hold the folder lock.

    A worker orphaned by a parent killed outright (`kill -9`) would finish its design alone and
    then wait for ever on the pool's queue; it shared the parent's lock on DIR/.lock (one open
    file description), so every rerun was refused. Now the kernel kills it when the parent goes
    (`die_with_parent`), and it closes its copy of the lock, so DIR/.lock is held exactly while
    the run's own process lives. A design file it may still be writing is written atomically,
    and only the parent records rows."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from transitnet.experiments.run_folder import forget_locks_in_child

    forget_locks_in_child()
    die_with_parent(parent_pid)


PARENT_POLL_S = 0.5
"""How often a worker's parent-watch checks that its parent still lives (where no
PR_SET_PDEATHSIG exists)."""


def die_with_parent(parent_pid: int) -> None:
    """End this (forked) process as soon as `parent_pid` is no longer its parent.

    Linux: prctl(PR_SET_PDEATHSIG, SIGKILL), the kernel's own signal at the parent's death;
    everywhere: a daemon thread that polls os.getppid() (the fallback, and a second guard)."""
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError, TypeError):
        pass  # not Linux: the watch below does it
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="transitnet-parent-watch", daemon=True).start()


def _worker(args):
    settings, job, out = args
    from transitnet.env.design_env import resolve_city

    return job, run_job(resolve_city(settings.city), settings, job, Path(out))


# ----------------------------------------------------------------------------------------------
# the experiment
# ----------------------------------------------------------------------------------------------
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


def _check_settings(settings: ExperimentSettings) -> None:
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
        _scenario_check("--alpha", lambda: validate_alpha(a))
    _scenario_check("--eval-mode", lambda: validate_mode(settings.eval_mode))
    _scenario_check("SimConfig.uxsim_engine", lambda: validate_engine(settings.sim.uxsim_engine))
    from transitnet.data.limits import (MAX_DESIGNS, MAX_EVALUATIONS, MAX_JOBS, MAX_POPULATION,
                                   check_budget, check_count)

    check_count("--designs", settings.n_designs, 1, MAX_DESIGNS)
    if not settings.sim_seeds:
        raise TransitnetError("need at least one simulation seed")
    for seed in settings.sim_seeds:
        _scenario_check("--sim-seed", lambda: validate_evaluation_seed(seed))
    check_count("--jobs", settings.jobs, 1, MAX_JOBS)
    # every genetic budget is finite and stated: at most a week, at most 10^8 simulations
    gs = check_budget("--ga-seconds", settings.ga_seconds, allow_inf=True)
    if settings.ga_evaluations is not None:
        check_count("--ga-evaluations", settings.ga_evaluations, 1, MAX_EVALUATIONS)
    if math.isinf(gs) and settings.ga_evaluations is None:
        raise TransitnetError("--ga-seconds inf needs --ga-evaluations N: every genetic budget "
                              "must be finite")
    check_count("the genetic population", settings.ga_population, 2, MAX_POPULATION)
    if not isinstance(settings.reward, RewardConfig):
        raise TransitnetError(f"reward settings must be a RewardConfig, got "
                              f"{type(settings.reward).__name__}")
    for k, v in asdict(settings.reward).items():
        if not math.isfinite(float(v)):
            raise TransitnetError(f"RewardConfig.{k} must be a finite number, got {v}")
    from transitnet.experiments.learned import check_learned_settings

    check_learned_settings(settings)


def _check_budget(settings: ExperimentSettings, city) -> None:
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
                                      f"{_fmt_alpha(a)} is below the {k} routes of {what} "
                                      f"(every route needs a vehicle)")


def _scenario_check(option: str, check) -> None:
    from transitnet.network.service import ScenarioError

    try:
        check()
    except ScenarioError as exc:
        raise TransitnetError(f"{option}: {exc}") from None


def run_experiment(out_dir, settings: ExperimentSettings | None = None, *, console=None,
                   **overrides) -> list[dict]:
    """Run (or resume) the experiment into `out_dir`; returns the rows of this run's plan.

    `overrides` replace fields of `settings` (e.g. `run_experiment("out", city="mandl",
    eval_mode="fast", n_designs=2)`).
    """
    from transitnet.env.design_env import resolve_city

    settings = replace(settings or ExperimentSettings(), **overrides)
    settings = replace(settings, alphas=tuple(float(a) for a in settings.alphas),
                       inits=tuple(settings.inits), designers=tuple(settings.designers),
                       sim_seeds=tuple(settings.sim_seeds))
    # everything is checked before DIR or any file in it is made
    _check_settings(settings)
    settings = replace(settings, sim_seeds=tuple(int(s) for s in settings.sim_seeds))
    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "experiment")  # a benchmark's or training run's folder is not touched
    city = resolve_city(settings.city)
    if "real_world" in settings.designers and not city.existing_routes:
        raise TransitnetError(f"{city.name} has no existing routes; drop real_world from --designers")
    if "transit_center" in settings.inits and city.transit_center is None:
        raise TransitnetError(f"{city.name} has no transit centre; use --init random")
    _check_budget(settings, city)
    fp = settings.fingerprint(city)
    from transitnet.experiments import learned

    policy_plan = learned.plan_policies(settings, city, out) if learned.uses_learned(settings) \
        else {}
    learned.check_policy_files(policy_plan)  # a damaged policy file: refused before any write
    if policy_plan and (out / "experiment.json").is_file():  # refused before any training
        check_resume(out / "experiment.json", fp, out)
    for line in learned.training_seed_warnings(policy_plan, settings.sim_seeds):
        if console is not None:
            from transitnet.outputs.console_text import labelled

            console.print(labelled("warning:", "yellow", line.removeprefix("warning: ")),
                          highlight=False, soft_wrap=True)

    with claim(out, "experiment"):
        try:
            if policy_plan:
                learned.train_missing(policy_plan, settings, city, console)
                fp["learned"] = learned.learned_fingerprint(settings, policy_plan)
                settings = replace(settings, learned_policy_files=tuple(
                    (a, i, str(p)) for (a, i), (p, _) in policy_plan.items()))
            return _run_locked(out, settings, city, fp, console)
        except KeyboardInterrupt:  # e.g. while the figures are drawn: every row is recorded
            raise ExperimentInterrupted() from None


def _record_new_learned_entries(meta_path: Path, fp: dict) -> None:
    """Add the policies of configurations (and an N) not recorded yet to experiment.json."""
    from transitnet.experiments.learned import merged_learned

    if "learned" not in fp:
        return
    old = read_record(meta_path)
    merged = merged_learned(old.get("learned"), fp["learned"])
    if merged != old.get("learned"):
        atomic_write_text(meta_path, json.dumps({**old, "learned": merged}, indent=1,
                                                allow_nan=False) + "\n")


def _run_locked(out: Path, settings: ExperimentSettings, city, fp: dict, console) -> list[dict]:
    from transitnet.atomic import atomic_write_text as write_text
    from transitnet.experiments.reports import summary_markdown, write_reports

    from transitnet.outputs.console_text import labelled, plain

    def say(msg: str, **kw) -> None:  # paths and names are text, not markup (issue 17)
        if console is not None:
            console.print(plain(msg), **kw)

    def warn(msg: str) -> None:
        if console is not None:
            console.print(labelled("warning:", "yellow", msg), highlight=False, soft_wrap=True)
        else:
            import warnings

            warnings.warn(msg, stacklevel=3)

    for folder in (out, out / "designs", out / "maps"):
        if folder.is_dir():
            for p in remove_stale_temp_files(folder):
                say(f"removed {p} (left by an interrupted run)", highlight=False)
    meta_path = out / "experiment.json"
    csv_path = out / "results.csv"
    if meta_path.exists():
        check_resume(meta_path, fp, out)
        _record_new_learned_entries(meta_path, fp)
    elif csv_path.is_file() and csv_path.stat().st_size > 0:
        raise TransitnetError(f"{csv_path} has no {meta_path.name} beside it, so nothing says "
                              f"what its rows were computed from; use another --out folder")
    rows, problems = read_results(csv_path, out)  # read-only: a bad header changes nothing
    if not meta_path.exists():
        try:
            text = json.dumps(fp, indent=1, allow_nan=False) + "\n"
        except ValueError:
            raise TransitnetError(f"the experiment's settings hold a non-finite number: "
                                  f"{fp}") from None
        atomic_write_text(meta_path, text)
    for msg in problems:
        warn(f"{msg}; not counted as done: dropped from the table, recomputed if this run "
             f"plans it")
    if problems:  # the table on disk holds only trusted rows from here on
        write_rows(csv_path, rows)
    done = {tuple(r[k] for k in KEY_COLUMNS) for r in rows}
    plan = plan_jobs(settings)
    todo = [j for j in plan if j.key not in done]
    planned = {j.key for j in plan}

    def plan_rows() -> list[dict]:
        return [r for r in rows if tuple(str(r[k]) for k in KEY_COLUMNS) in planned]

    t_start = time.perf_counter()
    say(f"{len(todo)} design(s) to run, {len(plan) - len(todo)} already in {csv_path}",
        highlight=False)

    def record(job: Job, row: dict):
        rows.append({k: str(v) if k in KEY_COLUMNS else v for k, v in row.items()})
        write_rows(csv_path, rows)
        # summary.md always describes the table as it is on disk (figures: at the end)
        write_text(out / "summary.md", summary_markdown(plan_rows(), settings))
        say(f"  {job.name}: R_final {row['reward']:.3f}  service {row.get('service_rate', 0):.1f}%"
            f"  ({row['design_s']:.1f} s design, {row['eval_s']:.1f} s eval)")

    if settings.jobs == 1 or len(todo) <= 1:
        try:
            for job in todo:
                record(job, run_job(city, settings, job, out))
        except KeyboardInterrupt:
            raise ExperimentInterrupted() from None
    else:
        _run_pool(out, settings, todo, record)
    elapsed = time.perf_counter() - t_start
    mine = plan_rows()
    if len(mine) < len(rows):
        say(f"{len(rows) - len(mine)} row(s) of results.csv lie outside this run's plan: "
            f"kept, not summarised", highlight=False)
    write_reports(out, mine, settings, elapsed_s=elapsed)
    from transitnet.experiments.reports import write_experiment_report  # issue 11: report.html

    write_experiment_report(out, mine, settings, city)
    return mine


def _run_pool(out: Path, settings: ExperimentSettings, todo: list[Job], record) -> None:
    """Run `todo` in worker processes; Ctrl-C cancels the queue and terminates the workers.

    While the pool runs, SIGINT only sets a flag that the loop polls: a KeyboardInterrupt raised
    at an arbitrary point landed inside the pool's or threading's own lock handling ("release
    unlocked lock" tracebacks), inside `record`, or (a second Ctrl-C) inside the cleanup and
    the interpreter's exit joins. The cleanup is bounded: workers terminated, then killed."""
    import multiprocessing as mp
    import signal
    import threading
    from concurrent.futures import FIRST_COMPLETED, wait

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    interrupted = []
    # a run whose SIGINT is ignored (started in the background) keeps ignoring it
    main = (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN)
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True)) if main else None
    errors = []
    try:
        pool = ProcessPoolExecutor(max_workers=settings.jobs, mp_context=ctx,
                                   initializer=_init_worker, initargs=(os.getpid(),))
        pending = set()
        try:
            pending = {pool.submit(_worker, (settings, j, str(out))) for j in todo}
            while pending and not interrupted:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:  # finished rows are recorded even when Ctrl-C came meanwhile
                    if f.cancelled():
                        continue
                    try:
                        job, row = f.result()
                    except Exception as exc:  # stop queued jobs, keep what running ones finish
                        if not errors:
                            for g in pending:
                                g.cancel()
                        errors.append(exc)
                        continue
                    record(job, row)
        except BaseException:
            _stop_pool(pool, pending)
            raise
        if interrupted:
            _stop_pool(pool, pending)
            raise ExperimentInterrupted()
        pool.shutdown(wait=True)
    finally:
        if main:
            signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
    if errors:
        raise errors[0]


def _stop_pool(pool: ProcessPoolExecutor, pending) -> None:
    """Cancel the queue, end the workers (SIGTERM, then SIGKILL) and the pool's manager thread,
    each wait bounded, so nothing is left for the interpreter's exit to join."""
    for g in pending:
        g.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(5.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        manager.join(5.0)
        # the pool is gone: the interpreter's exit hook must not wake its (closed) pipe, which
        # raced into an "Exception ignored … Bad file descriptor" traceback after Ctrl-C
        try:
            from concurrent.futures import process as _cfp

            _cfp._threads_wakeups.pop(manager, None)
        except (ImportError, AttributeError, TypeError):
            pass


# ----------------------------------------------------------------------------------------------
# the cost–service frontier: one experiment per fleet budget
# ----------------------------------------------------------------------------------------------
def run_frontier(out_dir, settings: ExperimentSettings, budgets, *, console=None) -> list[dict]:
    """Run (or resume) one experiment per fleet budget, each in `budget_folder(out, B)` with
    every guarantee of `run_experiment`, then write the frontier of all of them into DIR:
    frontier.csv (every row, with its `budget` spec), frontier.md and frontier.png (demand
    served and mean travel time against fleet per designer, the real network at its own
    fleet as a marked point). When `real_world` is a designer and "existing" is not one of
    the budgets, the real network's own point comes from budget_existing, run with the
    real-world designer alone (one evaluation per α)."""
    from transitnet.atomic import atomic_write_text as write_text
    from transitnet.experiments.reports import frontier_markdown, plot_frontier

    budgets = list(dict.fromkeys(budgets))
    if len(budgets) < 1:
        raise TransitnetError("--fleet-budget: give at least one budget")
    base = replace(settings, fleet_budget=None)
    _check_settings(base)
    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "frontier")
    from transitnet.env.design_env import resolve_city

    city = resolve_city(settings.city)
    if settings.trained_policies is None:  # one training per configuration, not per budget
        settings = replace(settings, trained_policies=str(out / "policies"))
    runs = [(b, replace(settings, fleet_budget=b)) for b in budgets]
    if "real_world" in settings.designers and EXISTING_BUDGET not in budgets:
        runs.append((EXISTING_BUDGET, replace(settings, fleet_budget=EXISTING_BUDGET,
                                              designers=("real_world",))))
    from transitnet.experiments import learned

    for b, st in runs:  # every budget checked before the first folder is written
        _check_budget(st, city)
        sub = budget_folder(out, b)
        check_kind(sub, "experiment")
        if (sub / "experiment.json").is_file():  # a changed setting: refused before budget 1 runs
            check_resume(sub / "experiment.json", st.fingerprint(city), sub)
        if learned.uses_learned(st):
            learned.check_policy_files(learned.plan_policies(st, city, sub))
    with claim(out, "frontier"):  # the top folder too: one frontier at a time writes its files
        all_rows = []
        for b, st in runs:
            if console is not None:
                console.print(f"[bold]fleet budget {b}[/]", highlight=False)
            rows = run_experiment(budget_folder(out, b), st, console=console)
            all_rows += [{"budget": str(b), **r} for r in rows]
        write_rows(out / "frontier.csv", all_rows)
        write_text(out / "frontier.md", frontier_markdown(all_rows, settings, budgets))
        plot_frontier(all_rows, out / "frontier.png", city=settings.city)
        from transitnet.experiments.reports import write_frontier_report  # issue 11

        write_frontier_report(out, [b for b, _ in runs])
    return all_rows
