"""The anytime curve (issue 22): one experiment per simulation budget, and what every searching
designer reaches at each — R_final, demand served, fleet and design time against the budget.

`experiment --sim-budget 500 2000 8000` runs `run_anytime`: the searching designers
(`grid.SEARCH_DESIGNERS`) once per budget in DIR/sim_budget_<N>/, the others (real network,
construction baselines, which use no budget) once in DIR/without_budget/; each sub-folder is an
ordinary experiment with every guarantee of `run_experiment` (resume included). In DIR:
anytime.csv (every row, with its `sim_budget`, empty for the designers without one),
anytime.md (per configuration, mean ± sample std over the designs) and anytime.png.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import replace
from pathlib import Path

from transitnet.errors import TransitnetError
from transitnet.experiments.grid import SEARCH_DESIGNERS, ExperimentSettings, check_settings
from transitnet.experiments.run_folder import (check_kind, check_out_folder, claim,
                                               sim_budget_folder)

FIXED_FOLDER = "without_budget"
"""DIR/without_budget/: the designers that use no simulation budget, run once."""


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def plan_anytime(out: Path, settings: ExperimentSettings,
                 budgets) -> list[tuple[int | None, Path, ExperimentSettings]]:
    """[(budget or None, folder, settings)] of the sub-experiments, checked before any is run."""
    budgets = sorted({int(b) for b in budgets})
    if len(budgets) < 2:
        raise TransitnetError("--sim-budget: an anytime curve needs at least two budgets")
    if settings.trained_policies is None:  # one training per configuration, not per budget
        settings = replace(settings, trained_policies=str(Path(out) / "policies"))
    search = tuple(d for d in settings.designers if d in SEARCH_DESIGNERS)
    fixed = tuple(d for d in settings.designers if d not in SEARCH_DESIGNERS)
    if not search:
        raise TransitnetError(f"--sim-budget: no searching designer among --designers (one of "
                              f"{', '.join(SEARCH_DESIGNERS)})")
    runs = [(n, sim_budget_folder(out, n), replace(settings, designers=search, sim_budget=n))
            for n in budgets]
    if fixed:
        runs.append((None, Path(out) / FIXED_FOLDER, settings.only(fixed)))
    for _, _, st in runs:
        check_settings(st)
    return runs


def run_anytime(out_dir, settings: ExperimentSettings, budgets, *, console=None) -> list[dict]:
    """Run (or resume) the sub-experiments of `plan_anytime`, then write anytime.csv/.md/.png."""
    from transitnet.env.design_env import resolve_city
    from transitnet.experiments.runner import check_sub_experiment, run_experiment

    out = Path(out_dir)
    check_out_folder(out)
    check_kind(out, "anytime")
    runs = plan_anytime(out, settings, budgets)
    city = resolve_city(settings.city)
    for _, sub, st in runs:  # every sub-experiment checked before the first folder is written
        check_sub_experiment(sub, st, city)
    with claim(out, "anytime"):
        rows = []
        for n, sub, st in runs:
            if console is not None:
                what = f"simulation budget {n}" if n is not None else "designers without a budget"
                console.print(f"[bold]{what}[/]", highlight=False)
            rows += [{"sim_budget": "" if n is None else n, **r}
                     for r in run_experiment(sub, st, console=console)]
        write_anytime(out, rows, city=settings.city)
    return rows


def anytime_points(rows: list[dict]) -> dict[tuple, dict]:
    """{(alpha, init, designer, budget or None): {n, reward, reward_sd, demand_served,
    travel_time_min, fleet_size, simulations, design_s}} — means over the designs (the real
    network's init "existing" stands for every start)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        b = r.get("sim_budget")
        key = (str(r["alpha"]), str(r["init"]), str(r["designer"]),
               None if b in ("", None) else int(float(b)))
        groups.setdefault(key, []).append(r)
    pts = {}
    for key, rs in groups.items():
        p = {"n": len(rs)}
        for col in ("reward", "demand_served", "travel_time_min", "fleet_size", "simulations",
                    "design_s"):
            vals = [v for v in (_f(r.get(col)) for r in rs) if v == v]
            p[col] = statistics.fmean(vals) if vals else math.nan
            if col == "reward":
                p["reward_sd"] = statistics.stdev(vals) if len(vals) > 1 else 0.0
        pts[key] = p
    return pts


def anytime_markdown(rows: list[dict], *, city: str = "") -> str:
    """Per configuration: one line per designer and budget (mean ± sample std over designs)."""
    from transitnet.experiments.reports import DESIGNER_LABELS, INIT_LABELS

    pts = anytime_points(rows)
    lines = [f"# Anytime curve{': ' + city if city else ''}", "",
             "R_final of the evaluation (mean ± sample std over the designs), demand served, "
             "mean travel time, fleet, fast simulations used and design wall time per design, "
             "against the simulation budget N of every searching designer.", ""]
    configs = sorted({(k[0], k[1]) for k in pts if k[1] != "existing"},
                     key=lambda c: (float(c[0]), c[1]))
    for a, init in configs:
        lines += [f"## α = {a}, {INIT_LABELS.get(init, init)}", "",
                  "| designer | budget N | designs | R_final | demand served (%) | "
                  "travel time (min) | fleet | simulations | design (s) |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        keys = [k for k in pts if k[0] == a and k[1] in (init, "existing")]
        keys.sort(key=lambda k: (k[3] is not None, k[2], k[3] or 0))
        for k in keys:
            p = pts[k]
            lines.append(
                f"| {DESIGNER_LABELS.get(k[2], k[2])} | {'—' if k[3] is None else k[3]} | "
                f"{p['n']} | {p['reward']:.2f} ± {p['reward_sd']:.2f} | "
                f"{p['demand_served']:.1f} | {p['travel_time_min']:.2f} | "
                f"{p['fleet_size']:.1f} | {p['simulations']:.0f} | {p['design_s']:.0f} |")
        lines.append("")
    return "\n".join(lines)


def plot_anytime(rows: list[dict], path, *, city: str = "") -> bool:
    """Per configuration: R_final (± sample std) and design time against the budget (log
    axes), one line per searching designer; the designers without a budget as flat lines."""
    from transitnet.experiments.reports import DESIGNER_LABELS, INIT_LABELS
    from matplotlib.ticker import NullFormatter, NullLocator, ScalarFormatter

    from transitnet.outputs.figures import colormap, new_figure, save_png

    pts = anytime_points(rows)
    configs = sorted({(k[0], k[1]) for k in pts if k[3] is not None},
                     key=lambda c: (float(c[0]), c[1]))
    if not configs:
        return False
    fig, axes = new_figure(len(configs), 2, figsize=(12, 4.0 * len(configs)), squeeze=False)
    cmap = colormap("tab10")
    order = list(SEARCH_DESIGNERS)
    for i, (a, init) in enumerate(configs):
        ax_r, ax_t = axes[i, 0], axes[i, 1]
        budgets = sorted({k[3] for k in pts if k[3] is not None})
        for d in order:
            ks = sorted((k for k in pts if k[:3] == (a, init, d) and k[3] is not None),
                        key=lambda k: k[3])
            if not ks:
                continue
            c = cmap(order.index(d) % 10)
            nudge = 1.0 + 0.04 * (order.index(d) - (len(order) - 1) / 2)  # bars side by side
            x = [k[3] * nudge for k in ks]
            ax_r.errorbar(x, [pts[k]["reward"] for k in ks], yerr=[pts[k]["reward_sd"] for k in ks],
                          marker="o", ms=4, capsize=3, color=c, label=DESIGNER_LABELS.get(d, d))
            ax_t.plot(x, [pts[k]["design_s"] for k in ks], marker="o", ms=4, color=c,
                      label=DESIGNER_LABELS.get(d, d))
        flat = [k for k in pts if k[0] == a and k[1] in (init, "existing") and k[3] is None]
        for j, k in enumerate(sorted(flat, key=lambda k: k[2])):
            ax_r.axhline(pts[k]["reward"], ls="--", lw=1, color="grey" if k[2] == "real_world"
                         else cmap((len(order) + j) % 10), label=DESIGNER_LABELS.get(k[2], k[2]))
        for ax in (ax_r, ax_t):
            ax.set_xscale("log")
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_xticks(budgets, [str(b) for b in budgets])
            ax.set_xlim(min(budgets) / 1.5, max(budgets) * 1.5)
            ax.set_xlabel("simulation budget N (fast simulations per design)")
            ax.grid(alpha=0.3)
        ax_t.set_yscale("log")
        ax_t.yaxis.set_major_formatter(ScalarFormatter())
        ax_t.yaxis.set_minor_formatter(NullFormatter())
        ax_r.set_title(f"R_final ↑ · α = {a}, {INIT_LABELS.get(init, init)}", fontsize=10)
        ax_t.set_title(f"design wall time (s) · α = {a}, {INIT_LABELS.get(init, init)}",
                       fontsize=10)
        ax_r.legend(fontsize=7, loc="best")
    fig.suptitle(f"Anytime curve{': ' + city if city else ''}")
    fig.tight_layout()
    save_png(fig, path)
    return True


def write_anytime(out, rows: list[dict], *, city: str = "") -> None:
    """anytime.csv, anytime.md and anytime.png of `rows` (each with its `sim_budget`) in `out`."""
    from transitnet.atomic import atomic_write_text
    from transitnet.experiments.results_table import write_rows

    out = Path(out)
    write_rows(out / "anytime.csv", rows)
    atomic_write_text(out / "anytime.md", anytime_markdown(rows, city=city))
    plot_anytime(rows, out / "anytime.png", city=city)
