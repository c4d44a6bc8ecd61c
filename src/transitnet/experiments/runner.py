"""`run_experiment`: design with every designer, evaluate every design, write the results.

Layout of the output folder DIR:

- `results.csv`: one row per design × configuration: designer, alpha, init, seed, reward (the
  terminal reward R_final of the complete network, from the evaluation simulation, with the
  experiment's `RewardConfig`), then every metric key of `transitnet simulate --json` (nested
  objects flattened as `passengers.completed` etc.; lists left out; the simulation's own seed as
  `sim_seed`), then design_s / eval_s and `design_sha256` (the SHA-256 of the design file the
  row was computed from) and `simulations`.
- `designs/<designer>__<init>__a<alpha>__s<seed>.json`: each design's routes (node ids);
  `design_info/<same name>.json`: what its designer reported, `simulations` (the fast
  simulations it ran: the row's `simulations` column) first.
- `maps/<same name>.png`, `summary.md`, `bars.png` (+ `bars_<init>.png`): see `reports`.
- `experiment.json`: the fingerprint of everything a row depends on (`grid.ExperimentSettings.fingerprint`).

The modules: `grid` (settings, jobs, checks), `results_table` (results.csv), `pool` (worker
processes), `run_folder` (lock, layout, fingerprints, resume refusal), `reports`; this one runs
a job (design, save, evaluate) and the experiment.
- with several fleet budgets (`run_frontier`, `--fleet-budget 30 49 70 100`): one such
  experiment per budget in `DIR/budget_<B>/`, and in DIR the cost–service frontier of all of
  them: `frontier.csv` (every row with its `budget`), `frontier.md`, `frontier.png`.
- `.lock`: the lock file that makes the folder belong to one running experiment.

Guarantees (each one mechanism, checked before anything is written):

- **One folder, one running experiment.** The run holds an exclusive OS lock (`flock`) on
  `DIR/.lock` from its first write to its end; a second run on the same DIR stops at once with
  an error naming the folder. Under the lock the run removes the temporary files
  (`.<name>.<random>.tmp`) that a killed run (SIGKILL) left in DIR, designs/, design_info/
  and maps/.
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

import json
import math
import time
from dataclasses import replace
from pathlib import Path

from transitnet.atomic import atomic_write_text, remove_stale_temp_files
from transitnet.errors import ExperimentInterrupted, TransitnetError
from transitnet.experiments.grid import (DESIGN_HASH_COLUMN,
                                         EXISTING_BUDGET, KEY_COLUMNS, REAL_WORLD_INIT,
                                         ExperimentSettings, Job, check_budget, check_settings,
                                         fmt_alpha, plan_jobs)
from transitnet.experiments.pool import run_pool
from transitnet.experiments.results_table import (flatten_metrics, mean_rows, read_results,
                                                  write_rows)
from transitnet.experiments.run_folder import (budget_folder, check_kind, check_out_folder,
                                               claim, fingerprint_changes, json_safe,
                                               read_record, refuse_changes, sha256_file)

DESIGN_INFO_FOLDER = "design_info"
"""DIR/design_info/<design name>.json: what the designer reported (`simulations`, …)."""

# ----------------------------------------------------------------------------------------------
# fingerprints
# ----------------------------------------------------------------------------------------------
def check_resume(meta_path: Path, fp: dict, out: Path) -> None:
    """Refuse a resume whose inputs differ from the recorded ones, saying what changed."""
    old = read_record(meta_path)
    # absent: no budget; learned: compared entry by entry below
    missing = [k for k in fp if k not in old
               and k not in ("fleet_budget", "learned", "sim_budget")]
    if missing:
        raise TransitnetError(f"{meta_path}: no {', '.join(repr(k) for k in missing)} entry "
                              f"(written by another transitnet version?); cannot tell whether "
                              f"its rows match this run, use another --out folder")
    from transitnet.experiments.learned import learned_changes

    old = _at_defaults_absent(old)
    changes = fingerprint_changes({k: v for k, v in old.items() if k != "learned"},
                                  json.loads(json.dumps({k: v for k, v in fp.items()
                                                         if k != "learned"})))
    changes += learned_changes(old.get("learned"), fp.get("learned"))
    refuse_changes(out, changes, "results of a different experiment")


def _at_defaults_absent(old: dict) -> dict:
    """A record as this version writes it: the tree search's settings at their defaults are
    absent (a folder written when every setting was recorded resumes; any other value still
    differs)."""
    if not isinstance(old.get("mcts_config"), dict):
        return old
    from transitnet.experiments.grid import non_default_mcts

    kept = non_default_mcts(old["mcts_config"])
    rest = {k: v for k, v in old.items() if k != "mcts_config"}
    return {**rest, "mcts_config": kept} if kept else rest


# ----------------------------------------------------------------------------------------------
# one job: design + evaluation
# ----------------------------------------------------------------------------------------------
def design_config_for(settings: ExperimentSettings, job: Job):
    from transitnet.designers import DesignConfig

    init = "transit_center" if job.init == REAL_WORLD_INIT else job.init
    return DesignConfig(init=init, alpha=float(job.alpha), sim_mode="fast",
                        sim_config=settings.sim, reward=settings.reward,
                        ga=settings.genetic_config(),
                        progress=(settings.progress and settings.jobs == 1
                                  and settings.backend == "local"),
                        **_learned_design_options(settings, job))


def _learned_design_options(settings: ExperimentSettings, job: Job) -> dict:
    """The policy file (and N) of a learned design: the one resolved for its configuration."""
    from transitnet.experiments.learned import LEARNED_DESIGNERS

    if job.designer not in LEARNED_DESIGNERS:
        return {}
    for alpha, init, path in settings.learned_policy_files:
        if float(alpha) == float(job.alpha) and init == job.init:
            options = {"policy": str(path), "samples": settings.learned_samples}
            if job.designer == "mcts":
                options["mcts"] = settings.mcts_config()
            return options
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
    info_path = out / DESIGN_INFO_FOLDER / f"{job.name}.json"
    if not path.is_file():
        net = design(job.designer, city, cfg_d, job.seed)
        design_s = time.perf_counter() - t0
        if check:  # designed networks obey K, L_min, L_max (never silently)
            r = cfg_d.resolved(city)
            net.validate(DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes))
        info_path.parent.mkdir(parents=True, exist_ok=True)  # before the design: a resume
        atomic_write_text(info_path, json.dumps(  # finds it whenever it finds the design
            {"simulations": int(net.design_info.get("simulations", 0)),
             **json_safe(net.design_info)}, sort_keys=True) + "\n")
        net.save_routes_json(path)
    design_sha = sha256_file(path)
    net = load_routes_json(path, city, check=check)  # evaluate what was saved
    if check:
        r = cfg_d.resolved(city)
        net.validate(DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes))
    per_seed, rewards, excess = [], [], []
    t1 = time.perf_counter()
    for s in settings.sim_seeds:
        res = evaluate(city, net, alpha=float(job.alpha), mode=settings.eval_mode, seed=int(s),
                       config=sim)
        sigma, tau = sigma_tau(res)
        rewards.append(settings.reward.final(res.psi, sigma, tau, res.omega))
        excess.append(settings.reward.travel_excess_min(tau))
        per_seed.append(flatten_metrics(res.to_json()))
    eval_s = time.perf_counter() - t1
    row = {"designer": job.designer, "alpha": fmt_alpha(job.alpha), "init": job.init,
           "seed": job.seed, "reward": sum(rewards) / len(rewards)}
    row.update(mean_rows(per_seed))
    if len(rewards) > 1:  # the spread over simulation seeds, not only its mean
        for s, r in zip(settings.sim_seeds, rewards):
            row[f"reward.sim_seed_{int(s)}"] = r
    if settings.reward.max_travel_time_min is not None:  # the standard's share of `reward`
        row["travel_time_excess_min"] = sum(excess) / len(excess)
    row["design_s"] = design_s
    row["simulations"] = _design_simulations(info_path)
    row["eval_s"] = eval_s
    row[DESIGN_HASH_COLUMN] = design_sha
    if settings.maps:
        from transitnet.outputs.figures import plot_map

        title = (f"{job.designer} · init {job.init} · α = {fmt_alpha(job.alpha)} · seed {job.seed}"
                 f" · R_final {row['reward']:.2f}")
        plot_map(city, net, out / "maps" / f"{job.name}.png", title=title)
    return row


def _design_simulations(info_path: Path):
    """The fast simulations the design used (its designer's report, saved beside it); NaN for
    a design made before they were recorded."""
    try:
        n = json.loads(info_path.read_text()).get("simulations")
    except (OSError, ValueError, AttributeError):
        return math.nan
    return int(n) if isinstance(n, int) and not isinstance(n, bool) else math.nan


def _worker(args):
    settings, job, out = args
    from transitnet.env.design_env import resolve_city

    return job, run_job(resolve_city(settings.city), settings, job, Path(out))


def _job_files(job: Job) -> list[str]:
    """The files of a design a resumed task takes with it (its info, then its design)."""
    return [f"{DESIGN_INFO_FOLDER}/{job.name}.json", f"designs/{job.name}.json"]


def _file_order(rel: str) -> int:
    """The driver writes a task's design info, then its design, then anything else (its map),
    so that a design file found on resume always has its info beside it."""
    return 0 if rel.startswith(DESIGN_INFO_FOLDER + "/") else 1 if rel.startswith("designs/") else 2


def _eval_link_tables(city, settings: ExperimentSettings) -> dict:
    """The fast evaluation's car link tables of the grid (α × simulation seed), computed here
    once and sent to the cluster with the city (the searches' own tables are cached per node)."""
    from transitnet.sim.linktable import table_entry

    if settings.eval_mode != "fast" or settings.sim.link_times != "uxsim":
        return {}
    return dict(table_entry(city, a, s, settings.sim_at(city, a))
                for a in settings.alphas for s in settings.sim_seeds)


def _run_on_ray(todo: list, city, settings: ExperimentSettings, out: Path, record,
                console) -> None:
    """The jobs as Ray tasks (`ray_backend`): each designs and evaluates on a worker, the
    driver writes what it returns and records its row."""
    from transitnet.experiments import ray_backend as rb

    shared = {"city": city, "settings": settings, "tables": _eval_link_tables(city, settings),
              "policies": {str(p): Path(p).read_bytes()
                           for _, _, p in settings.learned_policy_files}}
    tasks = [(job, rb.read_files(out, _job_files(job))) for job in todo]

    def on_result(job: Job, row: dict, files: dict) -> None:
        rb.place_files(out, files)
        record(job, row)

    rb.run_tasks(tasks, _ray_task, shared=shared, record=on_result,
                 labels=[j.name for j in todo], console=console)


def _ray_task(shared: dict, task):
    """One job on a Ray worker: its design made (or the one sent re-read) and evaluated in a
    temporary folder; returns the row and the bytes of the files the driver does not hold."""
    from transitnet.experiments import ray_backend as rb
    from transitnet.experiments.learned import LEARNED_DESIGNERS
    from transitnet.sim.linktable import preload

    job, existing = task
    settings, city = shared["settings"], shared["city"]
    if shared["policies"]:
        here = rb.node_policy_files(shared["policies"])
        settings = replace(settings, learned_policy_files=tuple(
            (a, i, here[str(p)]) for a, i, p in settings.learned_policy_files))
    if job.designer in LEARNED_DESIGNERS:
        rb.one_torch_thread()
    preload(shared["tables"])
    with rb.task_folder() as d:
        folder = Path(d)
        rb.place_files(folder, existing)
        row = run_job(city, settings, job, folder)
        files = rb.written_files(folder)
    new = {k: files[k] for k in sorted(files, key=_file_order) if existing.get(k) != files[k]}
    return job, row, new


# ----------------------------------------------------------------------------------------------
# the experiment
# ----------------------------------------------------------------------------------------------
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
    check_settings(settings)
    settings = replace(settings, sim_seeds=tuple(int(s) for s in settings.sim_seeds))
    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "experiment")  # a benchmark's or training run's folder is not touched
    city = resolve_city(settings.city)
    if "real_world" in settings.designers and not city.existing_routes:
        raise TransitnetError(f"{city.name} has no existing routes; drop real_world from --designers")
    if "transit_center" in settings.inits and city.transit_center is None:
        raise TransitnetError(f"{city.name} has no transit centre; use --init random")
    check_budget(settings, city)
    settings = settings.with_sim_budget(city)
    fp = settings.fingerprint(city)
    if settings.backend == "ray":  # joined (and every node's transitnet checked) before any write
        from transitnet.experiments.ray_backend import connect

        line = connect(settings.ray_address, settings.jobs)
        if console is not None:
            from transitnet.outputs.console_text import plain

            console.print(plain(line), highlight=False)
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

    for folder in (out, out / "designs", out / DESIGN_INFO_FOLDER, out / "maps"):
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

    if settings.backend == "ray":
        _run_on_ray(todo, city, settings, out, record, console)
    elif settings.jobs == 1 or len(todo) <= 1:
        try:
            for job in todo:
                record(job, run_job(city, settings, job, out))
        except KeyboardInterrupt:
            raise ExperimentInterrupted() from None
    else:
        run_pool([(settings, j, str(out)) for j in todo], _worker, jobs=settings.jobs,
                 record=record)
    elapsed = time.perf_counter() - t_start
    mine = plan_rows()
    if len(mine) < len(rows):
        say(f"{len(rows) - len(mine)} row(s) of results.csv lie outside this run's plan: "
            f"kept, not summarised", highlight=False)
    write_reports(out, mine, settings, elapsed_s=elapsed)
    from transitnet.experiments.reports import write_experiment_report  # issue 11: report.html

    write_experiment_report(out, mine, settings, city)
    return mine


# ----------------------------------------------------------------------------------------------
# the cost–service frontier: one experiment per fleet budget
# ----------------------------------------------------------------------------------------------
def check_sub_experiment(sub: Path, settings: ExperimentSettings, city) -> None:
    """What `run_experiment(sub, settings)` would refuse, refused before a frontier or an
    anytime curve writes its first sub-folder: a bad fleet budget, a folder of another kind, a
    resume with changed settings (fingerprinted as the run will be, its budget applied), a
    damaged policy file."""
    from transitnet.experiments import learned

    check_budget(settings, city)
    check_kind(sub, "experiment")
    if (sub / "experiment.json").is_file():
        check_resume(sub / "experiment.json", settings.with_sim_budget(city).fingerprint(city),
                     sub)
    if learned.uses_learned(settings):
        learned.check_policy_files(learned.plan_policies(settings, city, sub))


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
    check_settings(base)
    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "frontier")
    from transitnet.env.design_env import resolve_city

    city = resolve_city(settings.city)
    if settings.trained_policies is None:  # one training per configuration, not per budget
        settings = replace(settings, trained_policies=str(out / "policies"))
    runs = [(b, replace(settings, fleet_budget=b)) for b in budgets]
    if "real_world" in settings.designers and EXISTING_BUDGET not in budgets:
        runs.append((EXISTING_BUDGET, replace(settings.only(("real_world",)),
                                              fleet_budget=EXISTING_BUDGET)))
    for b, st in runs:  # every budget checked before the first folder is written
        check_sub_experiment(budget_folder(out, b), st, city)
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
