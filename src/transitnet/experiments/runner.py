"""`run_experiment`: design with every designer, evaluate every design, write the results.

Layout of the output folder DIR:

- `results.csv`: one row per design × configuration: designer, alpha, init, seed, reward (the
  terminal reward R_final of the complete network, from the evaluation simulation), then every
  metric key of `transitnet simulate --json` (nested objects flattened as `passengers.completed`
  etc.; lists left out; the simulation's own seed as `sim_seed`), then design_s / eval_s.
- `designs/<designer>__<init>__a<alpha>__s<seed>.json`: each design's routes (node ids).
- `maps/<same name>.png`, `summary.md`, `bars.png` (+ `bars_<init>.png`): see `report`.
- `experiment.json`: the settings that must not change between resumed runs.

Every design is evaluated with the same simulation seeds (`sim_seeds`; metrics averaged when
more than one). `real_world` is designed once per α (init "existing", seed 0). Rerunning with
the same DIR skips rows already in results.csv; a design whose routes file exists is reloaded
rather than redesigned. Files are written to a temporary name and renamed, so an interrupted run
never leaves a half-written file; with `jobs > 1` a failing job cancels the jobs not yet started
and the rows of those still running are recorded before the error is raised. A designed network that breaks the design constraints (K,
L_min, L_max) stops the run with a clear error before it is saved or evaluated.
"""

from __future__ import annotations

import csv
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

from transitnet.atomic import atomic_write_text
from transitnet.errors import TransitnetError

ALL_DESIGNERS = ("real_world", "random_walk", "greedy_demand", "greedy_shortest", "genetic")
KEY_COLUMNS = ("designer", "alpha", "init", "seed")
REAL_WORLD_INIT = "existing"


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

    def fingerprint(self) -> dict:
        """Settings that fix what a row means (a resumed run must match them)."""
        return {"city": self.city, "eval_mode": self.eval_mode,
                "sim_seeds": [int(s) for s in self.sim_seeds],
                # the genetic designs depend on its budget: never mix budgets in one table
                "ga_budget": {"seconds": self.ga_seconds, "evaluations": self.ga_evaluations,
                              "population": self.ga_population}}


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
    """0.3 -> "0.3", 1 -> "1.0" (the spelling of the paper and of results.csv)."""
    s = f"{float(a):g}"
    return s if any(ch in s for ch in ".e") else s + ".0"


def read_rows(path: Path) -> list[dict]:
    if not Path(path).is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def write_rows(path: Path, rows: list[dict]) -> None:
    """Rewrite the whole CSV (header = union of keys, first-seen order) atomically."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    import io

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
    """`SimulationResult.to_json()` → flat scalar columns (nested dicts dotted, lists dropped)."""
    out: dict = {}
    for k, v in js.items():
        if k == "alpha":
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
    from transitnet.designers import DesignConfig, GAConfig

    init = "transit_center" if job.init == REAL_WORLD_INIT else job.init
    return DesignConfig(init=init, alpha=float(job.alpha), sim_mode="fast",
                        ga=GAConfig(time_budget_s=float(settings.ga_seconds),
                                    max_evaluations=settings.ga_evaluations,
                                    population=int(settings.ga_population)),
                        progress=settings.progress and settings.jobs == 1)


def run_job(city, settings: ExperimentSettings, job: Job, out: Path) -> dict:
    """Design (or reload) and evaluate one design; returns its results row."""
    from transitnet.designers import design
    from transitnet.env.reward import RewardConfig, sigma_tau
    from transitnet.network.routes import load_routes_json
    from transitnet.sim import evaluate

    from transitnet.data.city import DesignConstraints

    path = out / "designs" / f"{job.name}.json"
    cfg_d = design_config_for(settings, job)
    t0 = time.perf_counter()
    if path.is_file():
        net = load_routes_json(path, city, check=job.designer != "real_world")
        design_s = math.nan
    else:
        net = design(job.designer, city, cfg_d, job.seed)
        design_s = time.perf_counter() - t0
    if job.designer != "real_world":  # designed networks obey K, L_min, L_max (never silently)
        r = cfg_d.resolved(city)
        net.validate(DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes))
    if not path.is_file():
        net.save_routes_json(path)
    cfg = RewardConfig()
    per_seed, rewards = [], []
    t1 = time.perf_counter()
    for s in settings.sim_seeds:
        res = evaluate(city, net, alpha=float(job.alpha), mode=settings.eval_mode, seed=int(s))
        sigma, tau = sigma_tau(res)
        rewards.append(cfg.final(res.psi, sigma, tau, res.omega))
        per_seed.append(flatten_metrics(res.to_json()))
    eval_s = time.perf_counter() - t1
    row = {"designer": job.designer, "alpha": _fmt_alpha(job.alpha), "init": job.init,
           "seed": job.seed, "reward": sum(rewards) / len(rewards)}
    row.update(_mean_rows(per_seed))
    row["design_s"] = design_s
    row["eval_s"] = eval_s
    if settings.maps:
        from transitnet.experiments.report import plot_map

        title = (f"{job.designer} · init {job.init} · α = {_fmt_alpha(job.alpha)} · seed {job.seed}"
                 f" · R_final {row['reward']:.2f}")
        plot_map(city, net, out / "maps" / f"{job.name}.png", title=title)
    return row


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
    for a in settings.alphas:
        if not 0.0 < float(a) <= 1.0:
            raise TransitnetError(f"alpha must lie in (0, 1], got {a}")
    if settings.eval_mode not in ("fast", "uxsim"):
        raise TransitnetError(f"eval mode must be fast or uxsim, got {settings.eval_mode!r}")
    if settings.n_designs < 1:
        raise TransitnetError("--designs must be at least 1")
    if not settings.sim_seeds:
        raise TransitnetError("need at least one simulation seed")
    if settings.jobs < 1:
        raise TransitnetError("--jobs must be at least 1")
    if not float(settings.ga_seconds) > 0:
        raise TransitnetError(f"--ga-seconds must be positive, got {settings.ga_seconds}")
    if settings.ga_evaluations is not None and int(settings.ga_evaluations) < 1:
        raise TransitnetError(f"--ga-evaluations must be at least 1, got {settings.ga_evaluations}")


def run_experiment(out_dir, settings: ExperimentSettings | None = None, *, console=None,
                   **overrides) -> list[dict]:
    """Run (or resume) the experiment into `out_dir`; returns all result rows.

    `overrides` replace fields of `settings` (e.g. `run_experiment("out", city="mandl",
    eval_mode="fast", n_designs=2)`).
    """
    from transitnet.env.design_env import resolve_city
    from transitnet.experiments.report import write_reports

    settings = replace(settings or ExperimentSettings(), **overrides)
    settings = replace(settings, alphas=tuple(float(a) for a in settings.alphas),
                       inits=tuple(settings.inits), designers=tuple(settings.designers),
                       sim_seeds=tuple(int(s) for s in settings.sim_seeds))
    _check_settings(settings)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "experiment.json"
    fp = settings.fingerprint()
    if meta_path.is_file():
        old = json.loads(meta_path.read_text())
        diff = {k: (old.get(k), v) for k, v in fp.items() if old.get(k) != v}
        if diff:
            what = "; ".join(f"{k}: {a} (there) vs {b} (now)" for k, (a, b) in diff.items())
            raise TransitnetError(f"{out} holds results of a different experiment ({what}); "
                                  f"use another --out folder")
    else:
        atomic_write_text(meta_path, json.dumps(fp, indent=1) + "\n")

    city = resolve_city(settings.city)
    if "real_world" in settings.designers and not city.existing_routes:
        raise TransitnetError(f"{city.name} has no existing routes; drop real_world from --designers")
    if "transit_center" in settings.inits and city.transit_center is None:
        raise TransitnetError(f"{city.name} has no transit centre; use --init random")

    csv_path = out / "results.csv"
    rows = read_rows(csv_path)
    done = {tuple(r[k] for k in KEY_COLUMNS) for r in rows}
    todo = [j for j in plan_jobs(settings) if j.key not in done]
    t_start = time.perf_counter()
    say = console.print if console is not None else (lambda *a, **k: None)
    say(f"{len(todo)} design(s) to run, {len(done)} already in {csv_path}")

    def record(job: Job, row: dict):
        rows.append({k: str(v) if k in KEY_COLUMNS else v for k, v in row.items()})
        write_rows(csv_path, rows)
        say(f"  {job.name}: R_final {row['reward']:.3f}  service {row.get('service_rate', 0):.1f}%"
            f"  ({row['design_s']:.1f} s design, {row['eval_s']:.1f} s eval)")

    if settings.jobs == 1 or len(todo) <= 1:
        for job in todo:
            record(job, run_job(city, settings, job, out))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        errors = []
        with ProcessPoolExecutor(max_workers=settings.jobs, mp_context=ctx) as pool:
            futs = [pool.submit(_worker, (settings, j, str(out))) for j in todo]
            for f in as_completed(futs):
                if f.cancelled():
                    continue
                try:
                    job, row = f.result()
                except Exception as exc:  # stop queued jobs, keep what the running ones finish
                    if not errors:
                        for g in futs:
                            g.cancel()
                    errors.append(exc)
                    continue
                record(job, row)
        if errors:
            raise errors[0]
    elapsed = time.perf_counter() - t_start
    write_reports(out, rows, settings, elapsed_s=elapsed)
    return rows
