"""`transitnet benchmark`: our designers on the Mandl/Mumford scoreboard (issue 12).

One folder, one benchmark, resumable like `experiment` (runner.py's rules): an OS lock on
DIR/.lock; DIR/benchmark.json records the settings and every instance's data (sha256), and a
rerun against anything else is refused with what changed; each run (instance × designer ×
seed) is written whole — route files first, then `runs/<key>.json` atomically — so a killed
benchmark loses at most the run in progress, and a rerun skips every finished run whose route
files still re-evaluate to its recorded numbers (a damaged or edited one is reported and run
again). The tables are rebuilt from the run records after every run, and every route set in
them is re-evaluated with `static_evaluate` (the evaluator `transitnet static-eval` uses) and
checked against every constraint before it is written: a set that breaks one is never reported.

Layout of DIR:
- `benchmark.json`: settings + data fingerprints; `runs/<key>.json`: one run's result;
- `routes/<key>.json` (our routes JSON, `transitnet static-eval --routes`) and `routes/<key>.txt`
  (Mumford's text format: `routeset(k).route = [ids];`, 1-based ids, readable by
  `network.mumford_routes.parse_mumford_routes`); for the Pareto objective the front's best-C_p
  and best-C_o sets as `<key>__passenger.*` / `<key>__operator.*`;
- `results.csv` (one row per run), `summary.md` (per-instance tables beside the published bests);
- Pareto: `fronts/<key>.csv` and `fronts/<instance>.png` (our fronts, Mumford's 2013 Pareto
  points, the published best points);
- learned designers: `learning_curves.png` (each run's training curve; the numbers are in its
  run record's `curve`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from transitnet import __version__
from transitnet.atomic import atomic_write_text, remove_stale_temp_files
from transitnet.errors import DataWarning, TransitnetError
from transitnet.experiments.run_folder import (check_kind, check_out_folder, city_fingerprint,
                                               claim, fingerprint_changes, json_safe,
                                               read_record, refuse_changes)

INSTANCES = ("mandl", "mumford0", "mumford1", "mumford2", "mumford3")
OBJECTIVES = {"passenger": 1.0, "operator": 0.0, "pareto": None}
BENCH_DESIGNERS = ("genetic", "learned", "learned_genetic")
"""`genetic` is `static_search.static_genetic` for passenger/operator and NSGA-II
(`nsga.nsga_front`) for pareto; `learned` is `designers.static_learned.learned_static` (a GATv2 route
chooser trained with REINFORCE on the instance within the budget, then its greedy set and the
best of its sampled sets; passenger/operator only)."""

# Best published values (docs/published_results.md has the sources and the older bests).
PUBLISHED_PASSENGER = {  # best C_p (min), source
    "mandl": (10.18, "Ahmed, Mumford & Kheiri 2019 (10.1798 proven optimal: Vermeir et al. 2021)"),
    "mumford0": (13.95, "Wens & Vansteenwegen 2025, C&OR 183:107191, best of 5 runs"),
    "mumford1": (21.50, "Wens & Vansteenwegen 2025"),
    "mumford2": (24.22, "Wens & Vansteenwegen 2025"),
    "mumford3": (26.92, "Wens & Vansteenwegen 2025"),
}
PUBLISHED_OPERATOR = {  # best C_o (min), source
    "mandl": (63, "lower bound LB_op, reached by many (Mumford 2013, John 2014/2016, Ahmed 2019)"),
    "mumford0": (94, "lower bound LB_op, reached by Ahmed et al. 2019 and John 2016"),
    "mumford1": (408, "Ahmed, Mumford & Kheiri 2019 (SS-GD)"),
    "mumford2": (1330, "Ahmed, Mumford & Kheiri 2019 (SS-GD)"),
    "mumford3": (1663, "Holliday, El-Geneidy & Dudek 2025 (NEA)"),
}
PUBLISHED_POINTS = {  # (C_p, C_o, label) with both values known (RESULTS.md §3, §4)
    "mandl": [(10.18, 212, "Ahmed 2019"), (14.28, 63, "Ahmed 2019"),
              (10.192, 217, "John 2016"), (13.48, 63, "John 2016")],
    "mumford0": [(14.09, 722, "Ahmed 2019"), (26.32, 94, "Ahmed 2019"),
                 (14.96, 668, "John 2016"), (30.33, 94, "John 2016")],
    "mumford1": [(21.69, 1956, "Ahmed 2019"), (39.45, 408, "Ahmed 2019"),
                 (23.04, 1897, "John 2016"), (47.53, 445, "John 2016")],
    "mumford2": [(25.19, 5257, "Ahmed 2019"), (46.86, 1330, "Ahmed 2019"),
                 (26.20, 5360, "John 2016"), (39.14, 1699, "John 2016"),
                 (24.92, 5655, "Holliday 2025")],
    "mumford3": [(28.05, 6119, "Ahmed 2019"), (46.05, 1746, "Ahmed 2019"),
                 (28.79, 6519, "John 2016"), (47.38, 1879, "John 2016"),
                 (27.60, 6896, "Holliday 2025")],
}
METRICS = ("att_min", "route_time_min", "d0", "d1", "d2", "d_un")
LABEL = {"att_min": "C_p (min)", "route_time_min": "C_o (min)", "d0": "d0 (%)", "d1": "d1 (%)",
         "d2": "d2 (%)", "d_un": "d_un (%)"}
META_NAME = "benchmark.json"


@dataclass(frozen=True)
class BenchmarkSettings:
    instances: tuple = ("mandl", "mumford0")
    designers: tuple = ("genetic",)
    objective: str = "passenger"
    seeds: int = 5
    budget_s: float | None = None
    budget_evals: int | None = None
    population: int | None = None  # default: 16 (GA), 60 (NSGA-II)

    def __post_init__(self):
        bad = [i for i in self.instances if i not in INSTANCES]
        if bad or not self.instances:
            raise TransitnetError(f"--instances: unknown instance {bad[0] if bad else '(none)'!r}"
                                  f"; choose from {', '.join(INSTANCES)}")
        if len(set(self.instances)) != len(self.instances):
            raise TransitnetError("--instances: an instance is named twice")
        badd = [d for d in self.designers if d not in BENCH_DESIGNERS]
        if badd or not self.designers:
            raise TransitnetError(f"--designers: unknown designer {badd[0] if badd else '(none)'!r}"
                                  f"; the benchmark runs {', '.join(BENCH_DESIGNERS)}")
        learned = [d for d in self.designers if d.startswith("learned")]
        if learned and self.objective == "pareto":
            raise TransitnetError(f"--designers {learned[0]}: the learned designers optimise one "
                                  "weighted objective; use --objective passenger or operator "
                                  "(pareto runs genetic = NSGA-II)")
        if self.objective not in OBJECTIVES:
            raise TransitnetError(f"--objective must be one of {', '.join(OBJECTIVES)}, got "
                                  f"{self.objective!r}")
        from transitnet.data.limits import (MAX_BENCH_SEEDS, MAX_EVALUATIONS, MAX_POPULATION,
                                       check_budget, check_count)

        check_count("--seeds", self.seeds, 1, MAX_BENCH_SEEDS)
        if (self.budget_s is None) == (self.budget_evals is None):
            raise TransitnetError("give exactly one budget: --budget-s S or --budget-evals N")
        if self.budget_s is not None:  # finite and at most a week
            check_budget("--budget-s", self.budget_s)
        if self.budget_evals is not None:
            check_count("--budget-evals", self.budget_evals, 1, MAX_EVALUATIONS)
        if self.population is not None:
            check_count("--population", self.population, 2, MAX_POPULATION)

    def search_config(self, objective: str):
        from transitnet.designers.static_search import StaticSearchConfig

        w = OBJECTIVES[objective]
        kw = {} if self.population is None or objective == "pareto" else {
            "population": self.population, "elites": min(2, self.population - 1)}
        return StaticSearchConfig(weight=1.0 if w is None else w, time_budget_s=self.budget_s,
                                  max_evaluations=self.budget_evals, **kw)

    def plan(self) -> list[tuple[str, str, int]]:
        return [(i, d, s) for i in self.instances for d in self.designers
                for s in range(self.seeds)]

    def key(self, instance: str, designer: str, seed: int) -> str:
        return f"{instance}__{designer}__{self.objective}__s{seed}"


def _load(name: str):
    import warnings

    from transitnet.data import load_city

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("always", DataWarning)  # the city's own: said once (cli)
        return load_city(name)


def fingerprint(settings: BenchmarkSettings, cities: dict) -> dict:
    fp = {"kind": "transitnet benchmark", "version": __version__,
          "settings": json_safe(asdict(settings)),
          "search": json_safe(asdict(settings.search_config(settings.objective))),
          "data": {n: city_fingerprint(c, n) for n, c in cities.items()}}
    if any(d.startswith("learned") for d in settings.designers):
        from transitnet.learn.static_policy import StaticPolicyConfig

        fp["learned"] = json_safe(asdict(StaticPolicyConfig()))
    return fp


def check_fingerprint(meta: Path, fp: dict, out: Path) -> None:
    old = read_record(meta)
    if old.get("kind") != fp["kind"]:
        raise TransitnetError(f"{meta}: not a transitnet benchmark record; use another --out "
                              f"folder")
    changes = []
    for n in sorted(set(old.get("data", {})) | set(fp["data"])):
        changes += fingerprint_changes({"city": old.get("data", {}).get(n, {})},
                                       {"city": fp["data"].get(n, {})})
    changes += fingerprint_changes({k: v for k, v in old.items() if k != "data"},
                                   json.loads(json.dumps({k: v for k, v in fp.items()
                                                          if k != "data"})))
    refuse_changes(out, changes, "a different benchmark")


# ----------------------------------------------------------------------------------------------
# route files
# ----------------------------------------------------------------------------------------------
def mumford_text(city, instance: str, routes, perspective: str, note: str = "") -> str:
    """Mumford's route-set text (MATLAB syntax, 1-based ids = our Mumford node ids)."""
    head = "Mandl 6 routes" if instance == "mandl" else f"{instance.capitalize()} routes"
    lines = [f"transitnet {__version__}: {note}".rstrip(), head,
             f"%Best for {perspective} {head}"]
    for k, r in enumerate(routes, start=1):
        lines.append(f"routeset({k}).route = [{' '.join(city.node_ids[v] for v in r)}]; ")
    return "\n".join(lines) + "\n"


def routes_json(city, routes) -> str:
    return json.dumps([{"name": f"route {k + 1}", "nodes": [city.node_ids[v] for v in r]}
                       for k, r in enumerate(routes)], indent=1) + "\n"


def write_route_files(out: Path, stem: str, city, instance: str, routes, perspective: str,
                      note: str) -> dict:
    rdir = out / "routes"
    rdir.mkdir(parents=True, exist_ok=True)
    js, txt = routes_json(city, routes), mumford_text(city, instance, routes, perspective, note)
    atomic_write_text(rdir / f"{stem}.json", js)
    atomic_write_text(rdir / f"{stem}.txt", txt)
    return {"json": f"routes/{stem}.json", "txt": f"routes/{stem}.txt"}


def reported_set(out: Path, key: str, stem: str, city, instance: str, routes,
                 perspective: str, note: str) -> dict:
    """Check a set a designer returned against every constraint (a broken one cannot happen
    by construction; such a set is never reported), write its route files and return them
    with the reference evaluator's numbers: the `sets` entry of a run record."""
    from transitnet.network.static_eval import constraint_violations

    probs = constraint_violations(city, routes, city.constraints)
    if probs:
        raise TransitnetError(f"{key}: internal error, a constraint is broken: {probs[0]}")
    files = write_route_files(out, stem, city, instance, routes, perspective, note)
    return {**files, "cost": reevaluate(city, routes)}


def reevaluate(city, routes) -> dict:
    """The reference evaluator's numbers (what `transitnet static-eval` prints)."""
    from transitnet.network import RouteNetwork, static_evaluate

    return static_evaluate(city, RouteNetwork(city, [list(r) for r in routes]))


def checked_set(out: Path, city, rel: str, recorded: dict) -> list[str]:
    """Problems of a recorded route file: missing, unreadable, a broken constraint, or numbers
    that differ from the record (empty: it re-evaluates to what is reported)."""
    from transitnet.network.routes import load_routes_json
    from transitnet.network.static_eval import constraint_violations

    path = out / rel
    if not path.is_file():
        return [f"{path} is missing"]
    try:
        net = load_routes_json(path, city)
    except TransitnetError as exc:
        return [str(exc)]
    routes = [list(r.nodes) for r in net.routes]
    probs = constraint_violations(city, routes, city.constraints)
    got = reevaluate(city, routes)
    for k in METRICS:
        if not math.isclose(got[k], recorded.get(k, math.nan), abs_tol=1e-6):
            probs.append(f"{path}: {k} re-evaluates to {got[k]:.6g}, recorded "
                         f"{recorded.get(k)!r}")
    return probs


# ----------------------------------------------------------------------------------------------
# one run
# ----------------------------------------------------------------------------------------------
def run_one(out: Path, settings: BenchmarkSettings, city, instance: str, designer: str,
            seed: int, pool=None) -> dict:
    from transitnet.designers.nsga import nsga_front
    from transitnet.designers.static_search import static_genetic

    key = settings.key(instance, designer, seed)
    cfg = settings.search_config(settings.objective)
    t0 = time.perf_counter()
    rec = {"key": key, "instance": instance, "designer": designer,
           "objective": settings.objective, "seed": seed}
    if settings.objective == "pareto":
        pop = settings.population or 60
        res = nsga_front(city, city.constraints, cfg, seed, population=pop, pool=pool)
        if not res.front:
            raise TransitnetError(f"{instance}: NSGA-II found no feasible route set")
        front = []
        for p in res.front:
            front.append({"routes": [city.ids(r) for r in p.routes],
                          "cost": reevaluate(city, p.routes)})
        best_p = min(res.front, key=lambda p: (p.cost.att_min, p.cost.route_time_min))
        best_o = min(res.front, key=lambda p: (p.cost.route_time_min, p.cost.att_min))
        files = {persp: reported_set(out, key, f"{key}__{persp}", city, instance, p.routes,
                                     persp, f"{key} (NSGA-II front, best {persp})")
                 for persp, p in (("passenger", best_p), ("operator", best_o))}
        rec.update(front=front, sets=files, evaluations=res.evaluations,
                   search_s=res.wall_s)
        fdir = out / "fronts"
        fdir.mkdir(exist_ok=True)
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["C_p", "C_o", "d0", "d1", "d2", "d_un"])
        for p in front:
            c = p["cost"]
            w.writerow([f"{c['att_min']:.6f}", f"{c['route_time_min']:.6g}",
                        *(f"{c[k]:.4f}" for k in ("d0", "d1", "d2", "d_un"))])
        atomic_write_text(fdir / f"{key}.csv", buf.getvalue())
    elif designer == "learned":
        from transitnet.designers.static_learned import learned_static

        res = learned_static(city, city.constraints, cfg, seed, pool=pool)
        sets = {}
        for name, routes, f in ((settings.objective, res.routes, res.objective),
                                ("greedy", res.greedy_routes, res.greedy_objective)):
            if routes is None:  # greedy set that repair could not make feasible: not reported
                continue
            stem = key if name == settings.objective else f"{key}__greedy"
            note = key if name == settings.objective else f"{key} (greedy)"
            sets[name] = {**reported_set(out, key, stem, city, instance, routes,
                                         settings.objective, note), "objective_value": f}
        rec.update(sets=sets, objective_value=res.objective, evaluations=res.evaluations,
                   search_s=res.wall_s, train_episodes=res.train_episodes,
                   samples=res.samples,
                   history=[[round(t, 3), e, f] for t, e, f in res.history],
                   curve=[[e, round(f, 6)] for e, f in res.curve])
    else:
        if designer == "learned_genetic":
            from transitnet.designers.static_learned import learned_genetic

            res = learned_genetic(city, city.constraints, cfg, seed, pool=pool)
        else:
            res = static_genetic(city, city.constraints, cfg, seed, pool=pool)
        rec.update(sets={settings.objective: reported_set(out, key, key, city, instance,
                                                          res.routes, settings.objective, key)},
                   objective_value=res.objective, evaluations=res.evaluations,
                   search_s=res.wall_s,
                   history=[[round(t, 3), e, f] for t, e, f in res.history])
    rec["wall_s"] = time.perf_counter() - t0
    (out / "runs").mkdir(exist_ok=True)
    atomic_write_text(out / "runs" / f"{key}.json", json.dumps(json_safe(rec), indent=1) + "\n")
    return rec


def finished_run(out: Path, key: str, city) -> tuple[dict | None, list[str]]:
    """The record of a finished run whose route sets still re-evaluate (else None + why)."""
    path = out / "runs" / f"{key}.json"
    if not path.is_file():
        return None, []
    from transitnet.data.json_input import read_json_file
    from transitnet.errors import DataError

    try:
        rec, _ = read_json_file(path, expect=dict, own_record=True)  # bounded (issue 17)
        sets = rec["sets"]
        probs = []
        for s in sets.values():
            probs += checked_set(out, city, s["json"], s["cost"])
    except (DataError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        return None, [f"{path}: damaged record ({exc}); run again"]
    if probs:
        return None, [f"{key}: {p}; run again" for p in probs]
    return rec, []


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
def _mean_std(xs) -> str:
    if len(xs) == 1:
        return f"{xs[0]:.2f}"
    return f"{statistics.mean(xs):.2f} ± {statistics.stdev(xs):.2f}"


def gap_pct(ours: float, best: float) -> float:
    return 100.0 * (ours - best) / best


def result_rows(records: list[dict]) -> list[dict]:
    rows = []
    for r in records:
        for persp, s in sorted(r["sets"].items()):
            c = s["cost"]
            rows.append({"instance": r["instance"], "designer": r["designer"],
                         "objective": r["objective"], "seed": r["seed"], "set": persp,
                         **{k: c[k] for k in METRICS}, "evaluations": r["evaluations"],
                         "wall_s": round(r["wall_s"], 2), "routes_json": s["json"],
                         "routes_txt": s["txt"],
                         "front_size": len(r["front"]) if "front" in r else ""})
    return rows


def summary_markdown(settings: BenchmarkSettings, records: list[dict]) -> str:
    budget = (f"{settings.budget_s:g} s" if settings.budget_s is not None
              else f"{settings.budget_evals} evaluations")
    lines = [f"# transitnet benchmark: {settings.objective} objective", "",
             f"Designers: {', '.join(settings.designers)}; seeds 0..{settings.seeds - 1}; "
             f"budget {budget} per instance and seed. Cells: best over seeds (by the "
             f"perspective's cost) and mean ± std over seeds. Every route set re-evaluates to "
             f"these numbers with `transitnet static-eval --city INSTANCE --routes "
             f"DIR/routes/<key>.json`. `genetic` is the memetic GA of "
             f"`designers.static_search` (passenger, operator) or NSGA-II via pymoo on the same "
             f"route operators (pareto); `learned` is a GATv2 route chooser trained with "
             f"REINFORCE on the instance for 60 % of the budget, then the best of its sampled "
             f"sets (training episodes included) and, as `learned greedy`, its argmax set; "
             f"evaluations = route sets scored (full or incremental; one per learned episode); "
             f"wall s includes building the route pool and, for the learned designers, "
             f"training. `learned_genetic` is the GA with the chooser (trained for 25 % of the "
             f"budget) as a mutation operator for 30 % of its route replacements.", ""]
    persps = ["passenger", "operator"] if settings.objective == "pareto" else [settings.objective]
    for persp in persps:
        pub = PUBLISHED_PASSENGER if persp == "passenger" else PUBLISHED_OPERATOR
        main = "att_min" if persp == "passenger" else "route_time_min"
        other = "route_time_min" if persp == "passenger" else "att_min"
        if settings.objective == "pareto":
            lines += [f"## Front's best for {persp}", ""]
        lines += ["| instance | designer | seeds | " + " | ".join(
            f"{LABEL[k]} best" for k in METRICS) + f" | {LABEL[main]} mean ± std | "
            f"{LABEL[other]} mean ± std | d_un mean ± std | published best {LABEL[main]} | "
            f"gap (%) | evaluations (mean) | wall s (mean) |",
            "|" + "---|" * (len(METRICS) + 10)]
        rows = [(d, d, persp) for d in settings.designers]
        if "learned" in settings.designers:  # its greedy set as a row of its own
            rows.insert(settings.designers.index("learned") + 1, ("learned", "learned greedy",
                                                                  "greedy"))
        for inst in settings.instances:
            for d, label, setkey in rows:
                rs = [r for r in records if r["instance"] == inst and r["designer"] == d
                      and setkey in r["sets"]]
                if not rs:
                    continue
                cs = [r["sets"][setkey]["cost"] for r in rs]
                best = min(cs, key=lambda c: (c[main], c[other]))
                pb = pub[inst][0]
                fmt = {k: (f"{best[k]:.0f}" if k == "route_time_min" else f"{best[k]:.2f}")
                       for k in METRICS}
                lines.append(
                    f"| {inst} | {label} | {len(rs)} | " + " | ".join(fmt[k] for k in METRICS)
                    + f" | {_mean_std([c[main] for c in cs])} | "
                      f"{_mean_std([c[other] for c in cs])} | {_mean_std([c['d_un'] for c in cs])}"
                      f" | {pb:g} | {gap_pct(best[main], pb):+.2f} | "
                      f"{statistics.mean(r['evaluations'] for r in rs):.0f} | "
                      f"{statistics.mean(r['wall_s'] for r in rs):.1f} |")
        lines += ["", "Published bests and their sources: docs/published_results.md.", ""]
    if settings.objective == "pareto":
        lines += ["## Fronts", "", "| instance | seed | points | hypervolume (ref: Mumford 2013's "
                  "worst C_p and C_o × 1.1) |", "|---|---|---|---|"]
        for r in records:
            ref = pareto_reference(r["instance"])
            lines.append(f"| {r['instance']} | {r['seed']} | {len(r['front'])} | "
                         f"{hypervolume(r['front'], ref):.1f} |" if ref else
                         f"| {r['instance']} | {r['seed']} | {len(r['front'])} | — |")
        lines.append("")
    return "\n".join(lines)


def mumford_pareto(instance: str) -> np.ndarray | None:
    """Mumford 2013's pooled Pareto points (C_p, C_o) from the dataset folder, if present."""
    import os

    name = "Mandl" if instance == "mandl" else instance.capitalize()
    base = Path(os.environ.get("TRANSITNET_DATA", "")) / "mumford" / "published" / \
        "mumford2013_cec2013supp" / f"Pareto{name}.txt"
    if not base.is_file():
        return None
    try:
        a = np.loadtxt(base, ndmin=2)
    except ValueError:
        return None
    return a[:, :2] if a.shape[1] >= 2 else None


def pareto_reference(instance: str):
    a = mumford_pareto(instance)
    return None if a is None else (1.1 * a[:, 0].max(), 1.1 * a[:, 1].max())


def hypervolume(front: list[dict], ref) -> float:
    """`designers.nsga.hypervolume` (pymoo's) of a front as the records hold it."""
    from transitnet.designers.nsga import hypervolume as points_hypervolume

    return points_hypervolume([(p["cost"]["att_min"], p["cost"]["route_time_min"])
                               for p in front], ref)


def front_figure(out: Path, instance: str, records: list[dict]) -> None:
    from transitnet.outputs.figures import new_figure, save_png

    fig, ax = new_figure(figsize=(6.4, 4.6))
    for r in records:
        pts = sorted((p["cost"]["att_min"], p["cost"]["route_time_min"]) for p in r["front"])
        ax.plot([p[0] for p in pts], [p[1] for p in pts], ".-", ms=3, lw=0.8,
                label=f"transitnet NSGA-II, seed {r['seed']}")
    m = mumford_pareto(instance)
    if m is not None:
        ax.plot(m[:, 0], m[:, 1], "x", color="grey", ms=4, label="Mumford 2013 (SEAMO2) Pareto")
    markers = {"Ahmed 2019": "s", "John 2016": "^", "Holliday 2025": "D"}
    for lab, mk in markers.items():
        pts = [(a, b) for a, b, x in PUBLISHED_POINTS.get(instance, []) if x == lab]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], mk, mfc="none", ms=6, label=lab)
    cp, _ = PUBLISHED_PASSENGER[instance]
    co, _ = PUBLISHED_OPERATOR[instance]
    ax.axvline(cp, color="tab:red", ls="--", lw=0.8, label=f"best published C_p {cp:g}")
    ax.axhline(co, color="tab:green", ls="--", lw=0.8, label=f"best published C_o {co:g}")
    ax.set_xlabel("C_p: mean journey time (min, 5 min per transfer)")
    ax.set_ylabel("C_o: total route time (min)")
    ax.set_title(f"{instance}: (C_p, C_o) fronts")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "fronts" / f"{instance}.png"
    path.parent.mkdir(exist_ok=True)
    save_png(fig, path, dpi=120, tight=False)


def learning_curve_figure(out: Path, records: list[dict]) -> None:
    """`DIR/learning_curves.png`: the learned designers' training curves (mean objective of
    each update's batch of episodes against episodes), one line per instance and seed."""
    from transitnet.outputs.figures import new_figure, save_png

    rs = [r for r in records if r.get("curve")]
    if not rs:
        return
    fig, ax = new_figure(figsize=(6.4, 4.2))
    for r in rs:
        e = [p[0] for p in r["curve"]]
        f = np.asarray([p[1] for p in r["curve"]])
        k = max(1, len(f) // 40)  # a running mean over ≈ 2.5 % of the updates
        sm = np.convolve(f, np.ones(k) / k, mode="valid")
        ax.plot(e[k - 1:], sm, lw=1, label=f"{r['instance']} {r['designer']} s{r['seed']}")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("objective (w·C_p/C_p,ref + (1−w)·C_o/C_o,ref), batch mean")
    ax.set_title("learned route chooser: REINFORCE on the instance")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    save_png(fig, out / "learning_curves.png", dpi=120, tight=False)


def write_tables(out: Path, settings: BenchmarkSettings, records: list[dict]) -> None:
    rows = result_rows(records)
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(out / "results.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", summary_markdown(settings, records))
    if settings.objective == "pareto":
        for inst in settings.instances:
            rs = [r for r in records if r["instance"] == inst]
            if rs:
                front_figure(out, inst, rs)
    learning_curve_figure(out, records)


# ----------------------------------------------------------------------------------------------
# the command
# ----------------------------------------------------------------------------------------------
def run_benchmark(out_dir, settings: BenchmarkSettings, *, log=print, jobs: int = 1,
                  backend: str = "local", ray_address: str | None = None,
                  console=None) -> list[dict]:
    """Run (or resume) the benchmark into `out_dir`; returns the run records in plan order.

    `jobs` > 1 runs the runs in a process pool; `backend="ray"` runs each (instance, designer,
    seed) as a Ray task (`ray_backend`: the driver alone writes DIR), on the cluster at
    `ray_address` or on a local one of `jobs` CPUs."""
    from transitnet.data.limits import MAX_JOBS, check_count
    from transitnet.experiments.ray_backend import check_backend

    check_count("--jobs", jobs, 1, MAX_JOBS)
    check_backend(backend, ray_address)
    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "benchmark")  # an experiment's or training run's folder is not touched
    cities = {i: _load(i) for i in settings.instances}
    for c in cities.values():
        if c.total_demand <= 0:
            raise TransitnetError(f"{c.name}: no demand, nothing to benchmark")
    fp = fingerprint(settings, cities)
    if backend == "ray":  # joined and checked before anything is written
        from transitnet.experiments.ray_backend import connect

        log(connect(ray_address, jobs))
    with claim(out, "benchmark"):
        remove_stale_temp_files(out)
        for sub in ("runs", "routes", "fronts"):
            if (out / sub).is_dir():
                remove_stale_temp_files(out / sub)
        meta = out / META_NAME
        if meta.exists():
            check_fingerprint(meta, fp, out)
        else:
            atomic_write_text(meta, json.dumps(fp, indent=1) + "\n")
        plan = settings.plan()
        done: dict[str, dict] = {}
        todo = []
        for inst, designer, seed in plan:
            key = settings.key(inst, designer, seed)
            rec, probs = finished_run(out, key, cities[inst])
            for p in probs:
                log(p)
            if rec is None:
                todo.append((inst, designer, seed))
            else:
                log(f"{key}: done before, re-evaluated, kept")
                done[key] = rec

        def record(key: str, rec: dict) -> None:
            s = next(iter(rec["sets"].values()))["cost"]
            log(f"{key}: C_p {s['att_min']:.3f}, C_o {s['route_time_min']:.0f}, "
                f"{rec['evaluations']} evaluations, {rec['wall_s']:.1f} s")
            done[key] = rec
            write_tables(out, settings, [done[settings.key(*t)] for t in plan
                                         if settings.key(*t) in done])

        if not todo and done:
            write_tables(out, settings, [done[settings.key(*t)] for t in plan])
        if backend == "ray":
            from transitnet.experiments import ray_backend as rb

            def placed(key: str, rec: dict, files: dict) -> None:
                rb.place_files(out, files)  # the run record last: it marks the run finished
                record(key, rec)

            rb.run_tasks(todo, _ray_run, shared={"settings": settings, "cities": cities},
                         record=placed, labels=[settings.key(*t) for t in todo],
                         console=console, what="runs")
        elif jobs > 1 and len(todo) > 1:
            from transitnet.experiments.pool import run_pool

            run_pool([(str(out), settings, t) for t in todo], _pool_run, jobs=jobs,
                     record=record)
        else:
            for inst, designer, seed in todo:
                key = settings.key(inst, designer, seed)
                log(f"{key}: running ({settings.objective}, budget "
                    f"{settings.budget_s or settings.budget_evals}"
                    f"{' s' if settings.budget_s else ' evaluations'})")
                record(key, run_one(out, settings, cities[inst], inst, designer, seed))
        return [done[settings.key(*t)] for t in plan]


def _pool_run(args):
    """One run in a `--jobs` worker process (it writes its files; the parent records it)."""
    out, settings, (inst, designer, seed) = args
    if designer.startswith("learned"):
        from transitnet.experiments.ray_backend import one_torch_thread

        one_torch_thread()
    rec = run_one(Path(out), settings, _load(inst), inst, designer, seed)
    return settings.key(inst, designer, seed), rec


def _ray_run(shared: dict, task):
    """One run as a Ray task: made in a temporary folder on the worker; returns its record and
    the bytes of its files, the run record last."""
    from transitnet.experiments import ray_backend as rb

    inst, designer, seed = task
    settings = shared["settings"]
    if designer.startswith("learned"):
        rb.one_torch_thread()
    with rb.task_folder() as d:
        folder = Path(d)
        rec = run_one(folder, settings, shared["cities"][inst], inst, designer, seed)
        files = rb.written_files(folder)
    order = sorted(files, key=lambda rel: rel.startswith("runs/"))
    return settings.key(inst, designer, seed), rec, {k: files[k] for k in order}
