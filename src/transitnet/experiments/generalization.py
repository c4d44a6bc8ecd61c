"""How well one policy designs cities it never saw (issue 21): every city of the evaluation set
(`data.heldout`) and Bloomington, designed by the baselines, the genetic algorithm and the
learned designers of a general policy and of a one-city policy, at equal simulations.

Per city five ordinary experiments (`run_experiment`, so each city's folder resumes, is
checked and holds its designs): `baselines/` — random walk, greedy demand and greedy
shortest, `designs` seeds each; `genetic/` — the genetic algorithm with `sim_budget` fast
evaluations, `search_designs` seeds (the expensive one: fewer seeds); `learned/` — the general
policy's greedy design, `designs` seeds; `search/` — its best-of-N with N = ⌈sim_budget / K⌉
(N samples × K route-end simulations = the genetic budget), `search_designs` seeds;
`baseline/` — the one-city policy's greedy design. The first two need no policy: with
`policies=False` only they run (e.g. while the policies train), and a later full run resumes
them. The simulation seed is the
evaluation's (training draws its own from 2^62 up, `sim.scenario.TRAINING_SEED_BASE`). Then
one table (`generalization.csv`, `generalization.md`: R_final and demand served, mean ± sample
std over the design seeds, and the design wall time) and one figure (the R_final gap to the
genetic algorithm against city size). Mandl and Mumford1–3 are their instances with the
demand at the generated cities' density (`data.instance_city`), written once into OUT/cities/
like the generated cities.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from transitnet.atomic import atomic_write_text
from transitnet.errors import TransitnetError

SIM_BUDGET = 2000
BASELINES = ("random_walk", "greedy_demand", "greedy_shortest")
TABLE_FIELDS = ("city", "nodes", "n_routes", "designer", "designs", "r_final", "r_final_sd",
                "demand_served", "demand_served_sd", "design_s")


@dataclass(frozen=True)
class EvalCity:
    name: str
    spec: str  # registry name or city folder
    nodes: int
    n_routes: int


def evaluation_cities(out: Path, *, sao_paulo: str | None = None, only=None) -> list[EvalCity]:
    """The evaluation set (its generated cities written once into OUT/cities/) and
    Bloomington, in order of size; `only` keeps the named ones."""
    from transitnet.data import load_city
    from transitnet.data.city_folder import write_city_folder
    from transitnet.data.heldout import (HELDOUT_REGISTRY, generated_name, heldout_cities,
                                         heldout_generated, road_graph_hash)
    from transitnet.data.synthetic import generate_city

    wanted = None if only is None else set(only)
    keep = (lambda name: wanted is None or name in wanted)
    from transitnet.data.instance_city import INSTANCES, evaluation_trips_per_node, instance_city

    (out / "cities").mkdir(parents=True, exist_ok=True)
    specs: list[tuple[str, str]] = []
    for n in HELDOUT_REGISTRY:
        if not keep(n):
            continue
        if n in INSTANCES:  # daily trips: at the generated cities' density, as a city folder
            folder = out / "cities" / n
            if not folder.exists():
                write_city_folder(instance_city(
                    n, trips_per_node=evaluation_trips_per_node()), folder)
            specs.append((n, str(folder)))
        else:
            specs.append((n, n))
    if sao_paulo is not None and keep("sao_paulo"):
        want = {r["name"]: r for r in heldout_cities()}["sao_paulo"]
        if road_graph_hash(load_city(sao_paulo)) != want["road_hash"]:
            raise TransitnetError(f"--sao-paulo {sao_paulo}: not the São Paulo city of the "
                                  f"evaluation set; build it with: {want['made_by']}")
        specs.append(("sao_paulo", str(sao_paulo)))
    for n, kind, seed in heldout_generated():
        name = generated_name(n, kind, seed)
        if not keep(name):
            continue
        folder = out / "cities" / name
        if not folder.exists():
            write_city_folder(generate_city(n, seed, kind, name=name), folder)
        specs.append((name, str(folder)))
    if keep("bloomington"):  # a training city of the general policies, for comparison
        specs.append(("bloomington", "bloomington"))
    if wanted is not None and len(specs) < len(wanted):
        known = {s[0] for s in specs}
        raise TransitnetError(f"--only: unknown city {sorted(wanted - known)[0]!r} (the "
                              f"evaluation set's names are in data/heldout_cities.json)")
    rows = []
    for name, spec in specs:
        c = load_city(spec)
        rows.append(EvalCity(name, spec, c.n_nodes, c.constraints.n_routes))
    return sorted(rows, key=lambda r: (r.nodes, r.name))


def run_generalization(out, *, policy: str, baseline_policy: str | None, alpha: float,
                       init: str, designs: int = 3, search_designs: int = 1, sim_seed: int = 1,
                       sim_budget: int = SIM_BUDGET, jobs: int = 1, sao_paulo: str | None = None,
                       only=None, labels=("general", "bloomington"), console=None,
                       policies: bool = True, report_only: bool = False,
                       search: bool = True) -> Path | None:
    """Run (or resume) every city's experiments into OUT/<city>/ and write the table and the
    figure; returns OUT/generalization.md (None with `policies=False`: the policy-free
    experiments only, no table). `report_only`: no experiment is run; the table is made of
    the cities whose experiments are all finished. `search=False` leaves out the policy's
    best-of-N (a greedy comparison of two policies, e.g. one reading α against one per α);
    `labels` name the policy and the baseline policy in the table."""
    from transitnet.experiments.grid import ExperimentSettings
    from transitnet.experiments.runner import run_experiment
    from transitnet.sim.scenario import check_scenario_options

    check_scenario_options(alpha=alpha, seed=sim_seed)  # before OUT/cities is written
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cities = evaluation_cities(out, sao_paulo=sao_paulo, only=only)
    rows = []
    for c in cities:
        samples = math.ceil(sim_budget / c.n_routes)
        common = dict(city=c.spec, alphas=(float(alpha),), inits=(init,), eval_mode="fast",
                      sim_seeds=(int(sim_seed),), maps=False, jobs=jobs, progress=False)
        # (folder, its settings, the label of its learned designers); policy-free ones first
        parts = [("baselines", dict(designers=BASELINES, n_designs=designs), labels[0]),
                 ("genetic", dict(designers=("genetic",), n_designs=search_designs,
                                  ga_seconds=float("inf"), ga_evaluations=sim_budget), labels[0])]
        if policies:
            parts.append(("learned", dict(designers=("learned",), n_designs=designs,
                                          policy=policy), labels[0]))
            if search:
                parts.append(("search", dict(designers=("learned_best_of_n",),
                                             n_designs=search_designs, policy=policy,
                                             learned_samples=samples), labels[0]))
            if baseline_policy is not None:
                parts.append(("baseline", dict(designers=("learned",), n_designs=designs,
                                               policy=baseline_policy), labels[1]))
        if report_only:  # only cities whose experiments are all finished
            if not all((out / c.name / p / "results.csv").is_file() for p, _, _ in parts):
                continue
        elif console is not None:
            console.print(f"{c.name}: {c.nodes} nodes, K = {c.n_routes}, best-of-{samples}")
        for part, settings, label in parts:
            if not report_only:
                run_experiment(out / c.name / part, ExperimentSettings(**settings, **common))
            rows += _rows(out / c.name / part / "results.csv", c, label)
    if not policies:
        return None
    table = summarise(rows)
    _write_csv(out / "generalization.csv", table)
    write_gap_figure(out / "generalization_gap.png", table)
    md = out / "generalization.md"
    atomic_write_text(md, markdown(table, labels=labels, alpha=alpha, init=init,
                                   sim_budget=sim_budget, sim_seed=sim_seed))
    return md


def _rows(path: Path, c: EvalCity, label: str) -> list[dict]:
    """The design rows of one experiment, the learned designers named by their policy."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            d = r["designer"]
            if d == "learned":
                d = f"{label} greedy"
            elif d == "learned_best_of_n":
                d = f"{label} best-of-N"
            out.append({"city": c.name, "nodes": c.nodes, "n_routes": c.n_routes,
                        "designer": d, "r_final": float(r["reward"]),
                        "demand_served": float(r["demand_served"]),
                        "design_s": float(r["design_s"])})
    return out


def summarise(rows: list[dict]) -> list[dict]:
    """Mean ± sample std per (city, designer)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["city"], r["designer"]), []).append(r)
    table = []
    for (city, designer), rs in groups.items():
        r_final = np.array([r["r_final"] for r in rs])
        served = np.array([r["demand_served"] for r in rs])
        sd = (lambda a: float(a.std(ddof=1)) if len(a) > 1 else float("nan"))
        table.append({"city": city, "nodes": rs[0]["nodes"], "n_routes": rs[0]["n_routes"],
                      "designer": designer, "designs": len(rs),
                      "r_final": float(r_final.mean()), "r_final_sd": sd(r_final),
                      "demand_served": float(served.mean()), "demand_served_sd": sd(served),
                      "design_s": float(np.mean([r["design_s"] for r in rs]))})
    return sorted(table, key=lambda r: (r["nodes"], r["city"], r["designer"]))


def _write_csv(path: Path, table: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=TABLE_FIELDS, lineterminator="\n")
    w.writeheader()
    w.writerows(table)
    atomic_write_text(path, buf.getvalue())


def _by_city(table):
    cities: dict = {}
    for r in table:
        cities.setdefault(r["city"], {})[r["designer"]] = r
    return cities


def goals(table: list[dict], labels=("general", "bloomington")) -> list[str]:
    """The issue's goals, each as one line with the measured numbers."""
    g, b = labels
    cities = _by_city(table)
    unseen = {c: d for c, d in cities.items() if c != "bloomington"}
    lines = []
    beats = [c for c, d in unseen.items()
             if f"{g} greedy" in d and all(
                 d[f"{g} greedy"]["r_final"] > d[x]["r_final"]
                 and d[f"{g} greedy"]["demand_served"] > d[x]["demand_served"]
                 for x in ("random_walk", "greedy_demand", "greedy_shortest") if x in d)]
    lines.append(f"- {g} greedy beats random walk and both greedy baselines on R_final and "
                 f"demand served: {len(beats)} of {len(unseen)} unseen cities"
                 + ("" if len(beats) == len(unseen) else
                    f" (not: {', '.join(sorted(set(unseen) - set(beats)))})"))
    key = f"{g} best-of-N"
    pairs = [(d[key]["r_final"], d["genetic"]["r_final"]) for d in unseen.values()
             if key in d and "genetic" in d]
    if pairs:
        wins = sum(a > b_ for a, b_ in pairs)
        mean_gap = float(np.mean([a - b_ for a, b_ in pairs]))
        lines.append(f"- {key} beats the genetic algorithm at equal simulations on {wins} of "
                     f"{len(pairs)} unseen cities; mean R_final gap {mean_gap:+.2f}")
    bl = cities.get("bloomington", {})
    if f"{g} greedy" in bl and f"{b} greedy" in bl:
        a, c = bl[f"{g} greedy"]["r_final"], bl[f"{b} greedy"]["r_final"]
        goal = "; goal ≥ 95 %" if b == "bloomington" else ""
        lines.append(f"- on Bloomington the {g} greedy design reaches {100 * a / c:.1f} % of "
                     f"the {b} policy's R_final ({a:.2f} vs {c:.2f}{goal})")
    big = [d[f"{g} greedy"] for d in unseen.values()
           if f"{g} greedy" in d and 400 <= d[f"{g} greedy"]["nodes"] <= 600]
    if big:
        lines.append("- greedy design time on unseen 400–600-node cities: " + ", ".join(
            f"{r['city']} {r['design_s']:.1f} s" for r in big) + " (goal < 60 s at 500 nodes)")
    return lines


def markdown(table, *, labels, alpha, init, sim_budget, sim_seed) -> str:
    cities = _by_city(table)
    designers = list(BASELINES) + ["genetic", f"{labels[0]} greedy", f"{labels[0]} best-of-N",
                                   f"{labels[1]} greedy"]
    designers = [d for d in designers if any(d in v for v in cities.values())]
    head = ("| city | nodes | K | " + " | ".join(designers) + " |\n|---|---:|---:|"
            + "---:|" * len(designers) + "\n")
    body = []
    for city, d in sorted(cities.items(), key=lambda kv: next(iter(kv[1].values()))["nodes"]):
        first = next(iter(d.values()))
        cells = []
        for k in designers:
            r = d.get(k)
            cells.append("–" if r is None else
                         f"{r['r_final']:.2f}{_pm(r['r_final_sd'])} ({r['demand_served']:.0f} %)")
        body.append(f"| {city} | {first['nodes']} | {first['n_routes']} | " + " | ".join(cells)
                    + " |")
    return (f"# One policy, many cities: α = {alpha:g}, init {init}\n\n"
            f"R_final (mean ± sample std over the design seeds; one value: one seed) and, in "
            f"brackets, demand served; fast evaluation, simulation seed {sim_seed}; the genetic "
            f"algorithm and best-of-N both use {sim_budget:,} fast simulations per design.\n\n" + head + "\n".join(body)
            + "\n\n## Goals\n\n" + "\n".join(goals(table, labels)) + "\n")


def _pm(sd: float) -> str:
    return "" if not math.isfinite(sd) else f" ± {sd:.2f}"


def write_gap_figure(path: Path, table: list[dict]) -> None:
    """R_final − the genetic algorithm's, per designer, against city size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cities = _by_city(table)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    designers = sorted({d for v in cities.values() for d in v} - {"genetic"})
    for k in designers:
        pts = sorted((v[k]["nodes"], v[k]["r_final"] - v["genetic"]["r_final"])
                     for v in cities.values() if k in v and "genetic" in v)
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, marker="o", ms=4, lw=1, label=k)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("city size (nodes)")
    ax.set_ylabel("R_final − genetic algorithm")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    from transitnet.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
