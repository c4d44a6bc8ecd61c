"""Every report of an experiment folder: summary.md (paper Table 1 / Figure 3 layout), bars.png,
the frontier's frontier.md/png, and report.html (the page of an experiment or a frontier, built
from `outputs.html_page`'s blocks). Per-design maps are `outputs.figures.plot_map`.

Figures: matplotlib's object API (`outputs.figures`), written atomically.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from transitnet.experiments.run_folder import budget_folder, design_name
from transitnet.outputs.escape import html_text
from transitnet.outputs.figures import colormap, new_figure, save_png
from transitnet.outputs.html_page import (invocation, markdown_html, network_map, png_tag,
                                          write_page)
from transitnet.sim.metrics import METRIC_LABELS, NO_COST_SENTENCE, PAPER_METRICS, has_unit_costs

# (column, label, direction) of the seven metrics of the paper (Table 1 / Figure 3) and the
# extra rows, from the one table of metric labels
METRICS = [(k, METRIC_LABELS[k].title, METRIC_LABELS[k].better) for k in PAPER_METRICS]
EXTRA = [(k, METRIC_LABELS[k].title, METRIC_LABELS[k].better)
         for k in ("reward", "psi", "omega", "demand_served")]
COST = [(k, METRIC_LABELS[k].title, METRIC_LABELS[k].better)
        for k in ("vehicle_km_per_h", "operating_cost_per_h", "wait_pax_hours_per_h",
                  "in_vehicle_pax_hours_per_h")]
"""What the service costs and what the passengers spend, per hour (rows after EXTRA)."""
DESIGNER_LABELS = {"real_world": "Real-world", "random_walk": "Random walk",
                   "greedy_demand": "Greedy demand", "greedy_shortest": "Greedy shortest",
                   "genetic": "Genetic", "learned": "Learned",
                   "learned_best_of_n": "Learned best-of-N", "mcts": "Policy tree search",
                   "learned_genetic": "Policy-guided genetic"}
INIT_LABELS = {"transit_center": "transit centre start", "random": "random start"}


# ----------------------------------------------------------------------------------------------
# aggregation
# ----------------------------------------------------------------------------------------------
def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def aggregate(rows: list[dict]) -> dict:
    """{(init, alpha, designer): {metric: (mean, std, n)}}; real_world joins every init."""
    groups: dict = defaultdict(list)
    inits = sorted({r["init"] for r in rows if r["designer"] != "real_world"})
    for r in rows:
        targets = inits if r["designer"] == "real_world" else [r["init"]]
        for init in targets or [r["init"]]:
            groups[(init, str(r["alpha"]), r["designer"])].append(r)
    out = {}
    for key, rs in groups.items():
        stats = {}
        for col, _, _ in METRICS + EXTRA + COST:
            vals = np.array([_f(r.get(col)) for r in rs], dtype=float)
            vals = vals[np.isfinite(vals)]
            if vals.size:
                sd = float(vals.std(ddof=1)) if vals.size > 1 else 0.0
                stats[col] = (float(vals.mean()), sd, int(vals.size))
        per_seed = _per_seed_rewards(rs)
        if per_seed.size > len(rs):  # several simulation seeds: the spread over both
            stats[SEED_SPREAD] = (float(per_seed.mean()), float(per_seed.std(ddof=1)),
                                  int(per_seed.size))
        out[key] = stats
    return out


SEED_SPREAD = "reward.designs_x_seeds"
"""aggregate's key of R_final over every (design, simulation seed) pair: with several seeds a
row's `reward` is its mean over the seeds, so the spread over designs alone hides the seeds'."""


def _per_seed_rewards(rows: list[dict]) -> np.ndarray:
    """R_final of every (row, simulation seed) pair, from the rows' `reward.sim_seed_S`."""
    arr = np.array([_f(v) for r in rows for k, v in r.items()
                    if k.startswith("reward.sim_seed_")], dtype=float)
    return arr[np.isfinite(arr)]


def _order(designers) -> list[str]:
    known = [d for d in DESIGNER_LABELS if d in designers]
    return known + sorted(d for d in designers if d not in DESIGNER_LABELS)


def _cell(stat, col) -> str:
    if stat is None:
        return "–"
    m, s, n = stat
    fmt = "{:.0f}" if col == "fleet_size" and n == 1 else "{:.2f}"
    if n == 1:
        return fmt.format(m)
    return f"{m:.2f} ± {s:.2f}"


def _sim_line(settings) -> str:
    """The simulation and reward settings the rows were computed with."""
    sim = getattr(settings, "sim", None)
    parts = []
    if sim is not None:
        parts.append(f"fast-mode link times {'congested' if sim.link_times == 'uxsim' else 'free'}, "
                     f"bus queueing {'on' if sim.fast_bus_queueing else 'off'}, "
                     f"bus link times {'on UXsim steps' if sim.fast_uxsim_steps else 'exact'}")
        if sim.cost_per_vehicle_hour or sim.cost_per_vehicle_km:
            parts.append(f"unit costs {sim.cost_per_vehicle_hour:g} per vehicle-hour, "
                         f"{sim.cost_per_vehicle_km:g} per vehicle-km")
        else:
            parts.append("no unit costs (operating cost not shown)")
    budget = getattr(settings, "fleet_budget", None)
    if budget is None and sim is not None:
        budget = sim.fleet_budget
    if budget is not None:
        parts.append(f"fleet budget {budget} vehicles" if budget != "existing" else
                     "fleet budget: the real network's fleet at each α")
    reward = getattr(settings, "reward", None)
    if reward is not None:
        parts.append("reward β3..β6 = " + ", ".join(
            f"{getattr(reward, f'beta{i}'):g}" for i in (3, 4, 5, 6)))
    return "- settings: " + "; ".join(parts) + " (all recorded in experiment.json)"


def _label(designer: str, settings) -> str:
    """A designer's column label; learned best-of-N states its N."""
    n = getattr(settings, "learned_samples", None)
    if designer == "learned_best_of_n" and n:
        return f"Learned best-of-{n}"
    return DESIGNER_LABELS.get(designer, designer)


def _learned_lines(settings) -> list[str]:
    """The learned designers' policies, N and simulation cost (none without them)."""
    from transitnet.experiments.learned import summary_line

    try:
        from transitnet.env.design_env import _load_named_city

        city = _load_named_city(settings.city) if isinstance(settings.city, str) else None
    except Exception:  # noqa: BLE001 - the line then omits K; the city was checked before
        city = None
    line = summary_line(settings, city)
    return [line] if line else []


def summary_markdown(rows: list[dict], settings, *, elapsed_s: float | None = None) -> str:
    agg = aggregate(rows)
    costed = has_unit_costs(getattr(settings, "sim", None))
    inits = [i for i in ("transit_center", "random") if any(k[0] == i for k in agg)]
    inits += sorted({k[0] for k in agg} - set(inits))
    alphas = sorted({k[1] for k in agg}, key=float)
    lines = [f"# Experiment: {settings.city}", ""]
    n_designs = settings.n_designs
    total_s = sum(_f(r.get("design_s")) for r in rows if math.isfinite(_f(r.get("design_s"))))
    total_e = sum(_f(r.get("eval_s")) for r in rows if math.isfinite(_f(r.get("eval_s"))))
    designers = set(settings.designers)
    lines += [
        f"- evaluation: `{settings.eval_mode}` mode, simulation seed(s) "
        f"{', '.join(str(s) for s in settings.sim_seeds)} (the same for every design)",
        f"- {n_designs} design(s) per designer and configuration (seeds 0..{n_designs - 1})"
        + ("; real-world: the existing routes, once per α" if "real_world" in designers else ""),
        *(["- genetic budget: "
           + " or ".join(([f"{settings.ga_seconds:g} s"] if math.isfinite(settings.ga_seconds)
                          else [])
                         + ([f"{settings.ga_evaluations} simulations"] if settings.ga_evaluations
                            else []))
           + " per design (objective: R_final on the fast evaluator, its own simulation seed)"]
          if "genetic" in designers else []),
        _sim_line(settings),
        *_learned_lines(settings),
        f"- rows: {len(rows)}; time spent designing {total_s:.0f} s, evaluating {total_e:.0f} s"
        + (f"; wall time of the last run {elapsed_s:.0f} s" if elapsed_s is not None else ""),
        "- cells: mean ± sample std over designs (single designs: the value); with several "
        "simulation seeds a row's metrics are its means over the seeds, and the row *designs × "
        "seeds* is R_final's mean ± sample std over every (design, seed) pair", "",
    ]
    for init in inits:
        lines += [f"## {INIT_LABELS.get(init, init).capitalize()}", ""]
        for a in alphas:
            ds = _order({k[2] for k in agg if k[0] == init and k[1] == a})
            if not ds:
                continue
            lines += [f"### α = {a}", ""]
            lines.append("| Metric | " + " | ".join(_label(d, settings) for d in ds) + " |")
            lines.append("|---|" + "---:|" * len(ds))
            for col, label, arrow in METRICS + EXTRA + COST:
                if col == "operating_cost_per_h" and not costed:
                    continue
                cells = [_cell(agg[(init, a, d)].get(col), col) for d in ds]
                lines.append(f"| {label} {arrow} | " + " | ".join(cells) + " |")
                if col == "reward" and any(SEED_SPREAD in agg[(init, a, d)] for d in ds):
                    cells = [_cell(agg[(init, a, d)].get(SEED_SPREAD), col) for d in ds]
                    lines.append(f"| {label}, designs × seeds {arrow} | " + " | ".join(cells)
                                 + " |")
            lines.append("")
    if not costed and rows:
        lines += [f"*{NO_COST_SENTENCE}*", ""]
    return "\n".join(lines) + "\n"


def plot_bars(rows: list[dict], path, *, init: str) -> bool:
    """Seven panels (paper Figure 3): per metric, bars per designer grouped by α (± std)."""
    agg = aggregate(rows)
    keys = [k for k in agg if k[0] == init]
    if not keys:
        return False
    alphas = sorted({k[1] for k in keys}, key=float)
    ds = _order({k[2] for k in keys})
    fig, axes = new_figure(2, 4, figsize=(16, 7))
    cmap = colormap("tab10")
    width = 0.8 / max(len(ds), 1)
    for ax, (col, label, arrow) in zip(axes.flat, METRICS + [EXTRA[0]]):
        for j, d in enumerate(ds):
            means, sds = [], []
            for a in alphas:
                st = agg.get((init, a, d), {}).get(col)
                means.append(st[0] if st else np.nan)
                sds.append(st[1] if st else 0.0)
            x = np.arange(len(alphas)) + (j - (len(ds) - 1) / 2) * width
            ax.bar(x, means, width, yerr=sds, capsize=2, color=cmap(j % 10),
                   label=DESIGNER_LABELS.get(d, d))
        ax.set_xticks(np.arange(len(alphas)))
        ax.set_xticklabels([f"α = {a}" for a in alphas])
        ax.set_title(f"{label} {arrow}", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes.flat[0].legend(fontsize=8, loc="lower left")
    fig.suptitle(f"Designs with {INIT_LABELS.get(init, init)} (mean ± std over designs)")
    fig.tight_layout()
    save_png(fig, path)
    return True


def write_reports(out: Path, rows: list[dict], settings, *, elapsed_s: float | None = None) -> None:
    from transitnet.atomic import atomic_write_text

    out = Path(out)
    atomic_write_text(out / "summary.md", summary_markdown(rows, settings, elapsed_s=elapsed_s))
    inits = sorted({r["init"] for r in rows if r["designer"] != "real_world"})
    for init in inits:
        plot_bars(rows, out / f"bars_{init}.png", init=init)
    main = "random" if "random" in inits else (inits[0] if inits else None)
    if main is not None:
        plot_bars(rows, out / "bars.png", init=main)
    elif rows:  # only real-world rows
        plot_bars(rows, out / "bars.png", init=rows[0]["init"])


# ----------------------------------------------------------------------------------------------
# the cost–service frontier (runner.run_frontier)
# ----------------------------------------------------------------------------------------------
FRONTIER_COLUMNS = ("fleet_size", "demand_served", "travel_time_min", "vehicle_km_per_h",
                    "operating_cost_per_h", "wait_pax_hours_per_h", "in_vehicle_pax_hours_per_h")


def frontier_points(rows: list[dict]) -> dict:
    """{(alpha, designer, init, budget): {column: mean}} over the designs of each budget."""
    groups: dict = defaultdict(list)
    for r in rows:
        groups[(str(r["alpha"]), r["designer"], r["init"], str(r["budget"]))].append(r)
    out = {}
    for key, rs in groups.items():
        stats = {}
        for col in FRONTIER_COLUMNS:
            vals = np.array([_f(r.get(col)) for r in rs], dtype=float)
            vals = vals[np.isfinite(vals)]
            if vals.size:
                stats[col] = float(vals.mean())
        stats["n"] = len(rs)
        out[key] = stats
    return out


def _budget_order(b: str):
    return (1, 0) if b == "existing" else (0, int(b))


def frontier_markdown(rows: list[dict], settings, budgets) -> str:
    """One table per α: every designer, start and budget, fleet against service and cost."""
    pts = frontier_points(rows)
    costed = has_unit_costs(getattr(settings, "sim", None))
    columns = [c for c in FRONTIER_COLUMNS if costed or c != "operating_cost_per_h"]
    alphas = sorted({k[0] for k in pts}, key=float)
    lines = [f"# Cost–service frontier: {settings.city}", "",
             f"- fleet budgets: {', '.join(str(b) for b in budgets)} (existing = the real "
             f"network's fleet at that α); one experiment per budget in budget_<B>/",
             f"- evaluation: `{settings.eval_mode}` mode; cells: mean over the designs of a "
             f"budget", _sim_line(settings),
             "- ★ the real network at its own fleet (budget existing: unchanged)", ""]
    head = ("Designer", "Start", "Budget", "Fleet", "Demand served (%)", "Travel time (min)",
            "Vehicle-km/h", *(("Operating cost/h",) if costed else ()), "Wait pax-h/h",
            "In-vehicle pax-h/h")
    for a in alphas:
        lines += [f"## α = {a}", "", "| " + " | ".join(head) + " |",
                  "|---|---|---:" + "|---:" * (len(head) - 3) + "|"]
        keys = sorted((k for k in pts if k[0] == a),
                      key=lambda k: (list(DESIGNER_LABELS).index(k[1])
                                     if k[1] in DESIGNER_LABELS else 99, k[1], k[2],
                                     _budget_order(k[3])))
        for k in keys:
            p = pts[k]
            star = " ★" if k[1] == "real_world" and k[3] == "existing" else ""
            cells = [DESIGNER_LABELS.get(k[1], k[1]) + star, INIT_LABELS.get(k[2], k[2]), k[3]]
            cells += [("{:.0f}" if c == "fleet_size" else "{:.2f}").format(p[c]) if c in p
                      else "–" for c in columns]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if not costed and pts:
        lines += [f"*{NO_COST_SENTENCE}*", ""]
    return "\n".join(lines) + "\n"


def plot_frontier(rows: list[dict], path, *, city: str = "") -> bool:
    """Per α: demand served and mean travel time against fleet, one line per designer and
    start through its budgets, the real network at its own fleet as a star."""
    pts = frontier_points(rows)
    if not pts:
        return False
    alphas = sorted({k[0] for k in pts}, key=float)
    fig, axes = new_figure(len(alphas), 2, figsize=(12, 4.2 * len(alphas)), squeeze=False)
    cmap = colormap("tab10")
    designers = _order({k[1] for k in pts})
    styles = {"transit_center": "-", "random": "--"}
    for i, a in enumerate(alphas):
        for j, (col, label) in enumerate((("demand_served", "Demand served (%) ↑"),
                                          ("travel_time_min", "Mean travel time (min) ↓"))):
            ax = axes[i, j]
            for di, d in enumerate(designers):
                for init in sorted({k[2] for k in pts if k[0] == a and k[1] == d}):
                    ks = [k for k in pts if k[:3] == (a, d, init) and col in pts[k]]
                    if d == "real_world":
                        own = [k for k in ks if k[3] == "existing"]
                        for k in own:
                            ax.scatter([pts[k]["fleet_size"]], [pts[k][col]], marker="*",
                                       s=260, color="black", zorder=5,
                                       label="Real-world (its own fleet)")
                        ks = [k for k in ks if k[3] != "existing"]
                        if not ks:
                            continue
                    xy = sorted((pts[k]["fleet_size"], pts[k][col]) for k in ks)
                    if not xy:
                        continue
                    ax.plot([p[0] for p in xy], [p[1] for p in xy], styles.get(init, ":"),
                            marker="o", ms=4, color="grey" if d == "real_world" else cmap(di % 10),
                            label=f"{DESIGNER_LABELS.get(d, d)}"
                                  + ("" if d == "real_world" else
                                     f" ({INIT_LABELS.get(init, init)})")
                                  + (" under the budgets" if d == "real_world" else ""))
            ax.set_xlabel("fleet (vehicles)")
            ax.set_title(f"{label} · α = {a}", fontsize=10)
            ax.grid(alpha=0.3)
        axes[i, 0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Cost–service frontier{': ' + city if city else ''}")
    fig.tight_layout()
    save_png(fig, path)
    return True


# ----------------------------------------------------------------------------------------------
# report.html of an experiment and of a frontier
# ----------------------------------------------------------------------------------------------
def best_designs(rows: list[dict]) -> list[dict]:
    """The row of the highest R_final of every designer, in the report's designer order."""
    best: dict[str, dict] = {}
    for r in rows:
        v = _f(r.get("reward"))
        if v == v and (r["designer"] not in best or v > _f(best[r["designer"]]["reward"])):
            best[r["designer"]] = r
    return [best[d] for d in _order(best)]


def learning_curves(settings) -> list[Path]:
    """curve.png of every training run behind the experiment's learned designers."""
    out = []
    for _, _, path in getattr(settings, "learned_policy_files", ()) or ():
        p = Path(path)
        curve = (p if p.is_dir() else p.parent) / "curve.png"
        if curve.is_file() and curve not in out:
            out.append(curve)
    return out


def summary_section(md: Path) -> list[str]:
    """A summary .md as the page's Summary section (its own top heading dropped); [] if absent."""
    if not md.is_file():
        return []
    text = md.read_text(encoding="utf-8")
    return ["<h2>Summary</h2>",
            markdown_html(text.split("\n", 1)[1] if text.startswith("# ") else text)]


def experiment_sections(out: Path, rows: list[dict], settings, city) -> list[str]:
    from transitnet.network.routes import RouteNetwork, load_routes_json

    out = Path(out)
    secs = []
    secs += summary_section(out / "summary.md")
    figs = [(out / "bars.png", "bar charts of the seven metrics")]
    figs += [(p, f"bar charts, {INIT_LABELS.get(p.stem[5:], p.stem[5:])}")
             for p in sorted(out.glob("bars_*.png"))]
    seen: set[bytes] = set()  # bars.png is one of the bars_<init>.png: show it once
    unique = []
    for p, alt in figs:
        data = p.read_bytes() if p.is_file() else None
        if data is not None and data not in seen:
            seen.add(data)
            unique.append((p, alt))
    figs = unique
    if figs:
        secs.append("<h2>Figures</h2>")
        secs += [f"<h3>{html_text(alt)}</h3>{png_tag(p, alt)}" for p, alt in figs]
    curves = learning_curves(settings)
    if curves:
        secs.append("<h2>Learning curves</h2>")
        secs += [f"<h3>{html_text(p.parent.name)}</h3>{png_tag(p, 'learning curve')}"
                 for p in curves]
    crs = getattr(city, "crs", None)
    maps = []
    sim_for = settings.sim_at
    if not getattr(settings, "maps", True):  # --no-maps: no maps here either
        return secs
    if city.existing_routes:
        a = float(settings.alphas[0])
        maps.append(network_map(city, RouteNetwork.existing(city),
                                f"the real network (α = {a:g})", alpha=a, crs=crs,
                                label="existing", sim_config=sim_for(city, a),
                                collapsed_layers=True))
    for r in best_designs(rows):
        if r["designer"] == "real_world":
            continue
        a = float(r["alpha"])
        path = out / "designs" / f"{design_name((r['designer'], r['alpha'], r['init'], r['seed']))}.json"
        if not path.is_file():
            continue
        net = load_routes_json(path, city, check=False)
        label = DESIGNER_LABELS.get(r["designer"], r["designer"])
        cap = (f"best {label}: {INIT_LABELS.get(r['init'], r['init'])}, α = {a:g}, seed "
               f"{r['seed']}, R_final {_f(r['reward']):.2f}")
        maps.append(network_map(city, net, cap, alpha=a, crs=crs, label=label,
                                sim_config=sim_for(city, a), collapsed_layers=True))
    if maps:
        secs += ["<h2>Maps: the best design of every designer beside the real network</h2>"
                 "<p class='muted'>Best = highest R_final of the designer's rows; riders from a "
                 "fast simulation (seed 0) at the design's α. Click a route for its popup.</p>",
                 f"<div class='maps'>{''.join(maps)}</div>"]
    return secs


def write_experiment_report(out, rows: list[dict], settings, city, *,
                            command: str | None = None) -> Path:
    """DIR/report.html of an experiment (called by the runner at the end of a run)."""
    path = Path(out) / "report.html"
    write_page(path, f"transitnet experiment: {settings.city}",
               experiment_sections(Path(out), rows, settings, city), command or invocation())
    return path


def write_frontier_report(out, budgets, command: str | None = None) -> Path:
    """DIR/report.html of a frontier run: frontier.md, frontier.png and links to the budget
    experiments' own reports."""
    out = Path(out)
    secs = []
    secs += summary_section(out / "frontier.md")
    if (out / "frontier.png").is_file():
        secs += ["<h2>Cost–service frontier</h2>",
                 png_tag(out / "frontier.png", "cost–service frontier")]
    links = []
    for b in budgets:
        rep = budget_folder(out, b) / "report.html"
        if rep.is_file():
            rel = rep.relative_to(out).as_posix()
            links.append(f"<li><a href='{html_text(rel)}'>fleet budget {html_text(b)}"
                         f"</a></li>")
    if links:
        secs += ["<h2>The experiment of every budget</h2><ul>" + "".join(links) + "</ul>"]
    path = out / "report.html"
    write_page(path, "transitnet cost–service frontier", secs, command or invocation())
    return path
