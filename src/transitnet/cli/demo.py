"""`transitnet demo` (what `make demo` runs): the main job on the home city, end to end.

Load Bloomington, check its existing routes, print the network summary, simulate the existing
network (fast mode, both modal splits), design with a shipped policy when the package has one
for the city (`transitnet.learn.shipped`), and run a small design experiment (with the learned
designer when every configuration has a shipped policy) — each step the same code the
individual commands use.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from transitnet.cli.errors import user_errors
from transitnet.cli.support import console, require_demand
from transitnet.errors import TransitnetError
from transitnet.outputs.console_text import labelled, plain

METRIC_KEYS = ("service_rate", "demand_served", "wait_time_min", "transfer_rate",
               "travel_time_min", "route_efficiency", "fleet_size", "bus_utilization", "psi",
               "omega", "elapsed_s")
"""The rows of the demo's metric table (labels and formats: `sim.metrics.METRIC_LABELS`)."""

DEMO_SEED = 1
"""The demo's simulation seed: not 0, the seed the shipped policies were trained on, so the
learned designer is scored on passenger draws it never saw (docs/model.md §15)."""


def metrics_table(title: str, columns: dict[str, dict]) -> Table:
    """A Rich table of simulation metrics, one column per labelled result JSON."""
    t = Table(title=plain(title))  # the city's name is text, not markup
    t.add_column("metric")
    for label in columns:
        t.add_column(label, justify="right")
    from transitnet.sim.metrics import METRIC_LABELS

    for key in METRIC_KEYS:
        m = METRIC_LABELS[key]
        t.add_row(m.label, *(m.fmt.format(res[key]) for res in columns.values()))
    return t


def run_demo(console: Console, city_name: str = "bloomington", out: Path | None = None,
             designs: int = 1, ga_seconds: float = 20.0) -> None:
    from transitnet.network import RouteNetwork, max_load_frequencies, fleet_size
    from transitnet.sim import evaluate

    import warnings

    from transitnet.errors import DataWarning

    with warnings.catch_warnings():  # the city's warnings are shown in its section below, once
        warnings.simplefilter("ignore", DataWarning)
        from transitnet.data import load_city

        city = load_city(city_name)
    if not city.existing_routes:  # checked before anything is printed or written
        raise TransitnetError(f"city {city.name} has no existing routes (no "
                              f"existing_routes.json): the demo starts from them; use a city "
                              f"that has them, e.g. bloomington")
    require_demand(city)
    s = city.summary()
    console.rule(plain(f"1. city {s['name']}", style="bold"))
    console.print(plain(f"{s['nodes']} nodes, {s['links']} links, {s['od_pairs']:,} OD pairs, "
                        f"{s['total_demand']:,.0f} trips/h; max origin node "
                        f"{s['max_origin']['node']} ({s['max_origin']['demand']:,.0f}), max "
                        f"destination node {s['max_destination']['node']} "
                        f"({s['max_destination']['demand']:,.0f}); {s['routes']} existing "
                        f"routes; transit centre {s['transit_center']}"))
    for w in s["warnings"]:
        console.print(labelled("warning:", "yellow", w))
    from transitnet.cli.errors import data_warnings_shown

    data_warnings_shown(s["warnings"])  # not a second time when the experiment loads the city

    console.rule("[bold]2. existing routes: rules")
    net = RouteNetwork.existing(city)
    net.validate(None)
    t = Table(title="existing network")
    t.add_column("α")
    t.add_column("Ψ", justify="right")
    t.add_column("ω", justify="right")
    t.add_column("frequencies (buses/h/direction)")
    t.add_column("fleet", justify="right")
    from transitnet.network import coverage_potential, overlap

    psi, om = coverage_potential(city, net.routes), overlap(city, net.routes)
    for alpha in (0.3, 1.0):
        fr = max_load_frequencies(city, net, alpha)
        t.add_row(f"{alpha}", f"{psi:.4f}", f"{om:.4f}", " ".join(str(int(f)) for f in fr.freq),
                  str(fleet_size(city, net, fr.freq)))
    console.print(t)

    console.rule("[bold]3. existing routes: fast-mode simulation")
    cols = {f"α = {a}": evaluate(city, net, alpha=a, mode="fast", seed=DEMO_SEED).to_json()
            for a in (0.3, 1.0)}
    console.print(metrics_table(f"existing network, fast mode, seed {DEMO_SEED}", cols))

    learned = learned_design_step(console, city, cols)

    if out is None:
        return
    console.rule("[bold]5. design experiment (fast mode)")
    from transitnet.experiments import ALL_DESIGNERS, ExperimentSettings, run_experiment

    settings = ExperimentSettings(city=city_name, alphas=(0.3, 1.0),
                                  inits=("transit_center", "random"), n_designs=designs,
                                  eval_mode="fast", ga_seconds=ga_seconds, sim_seeds=(DEMO_SEED,),
                                  designers=ALL_DESIGNERS + (("learned",) if learned else ()))
    run_experiment(out, settings, console=console)
    console.print(plain(f"results: {out / 'results.csv'}, figures: {out / 'bars.png'}, "
                        f"{out / 'maps'}/, designs: {out / 'designs'}/"))
    import sys

    sys.stdout.write((Path(out) / "summary.md").read_text())
    console.print(plain(f"the whole experiment on one page (open it in a browser): "
                        f"{(Path(out) / 'report.html').resolve()}"), soft_wrap=True)


def learned_design_step(console: Console, city, existing: dict) -> bool:
    """Step 4: a shipped policy designs for the city (α = 0.3, random start, greedy), shown
    beside the existing network. Returns whether every configuration of the demo's experiment
    has a shipped policy (then the experiment includes the learned designer)."""
    from transitnet.designers import DesignConfig
    from transitnet.designers.learned import learned_design
    from transitnet.learn.shipped import how_to_train, policy_name, shipped_policy
    from transitnet.sim import evaluate

    configs = [(a, i) for a in (0.3, 1.0) for i in ("transit_center", "random")]
    have = {c: shipped_policy(city.name, *c) for c in configs}
    console.rule("[bold]4. learned design (shipped policy)")
    alpha, init = 0.3, "random"
    path = have[(alpha, init)] or next((p for p in have.values() if p is not None), None)
    if path is None:
        console.print(plain(f"no shipped policy for {city.name} in this installation; train one "
                            f"with `{how_to_train(city.name, 0.3, 'random')}` and design with "
                            f"`transitnet design --policy RUN_DIR ...`"))
        return False
    alpha, init = next(c for c, p in have.items() if p == path)
    net, info = learned_design(city, DesignConfig(init=init, alpha=alpha, progress=False), 0,
                               policy_path=path)
    res = evaluate(city, net, alpha=alpha, mode="fast", seed=DEMO_SEED).to_json()
    console.print(plain(f"policy {policy_name(city.name, alpha, init)}: greedy design, R_final "
                        f"{info['r_final']:.2f} (fast)"))
    console.print(metrics_table(f"{city.name}, α = {alpha}, fast mode, seed {DEMO_SEED}",
                                {"existing": existing[f"α = {alpha}"],
                                 f"learned ({init} start)": res}))
    return all(p is not None for p in have.values())


@user_errors
def demo_cmd(city: str = typer.Option("bloomington", "--city", help="registry name or city folder"),
             out: str = typer.Option("runs/demo", "--out", help="folder for the demo experiment"),
             designs: int = typer.Option(1, "--designs", help="designs per designer in the demo experiment"),
             ga_seconds: float = typer.Option(20.0, "--ga-seconds", help="genetic-algorithm budget per design")):
    """The main job on the home city: data, rules, simulation, a small design experiment."""
    from pathlib import Path

    run_demo(console, city, Path(out), designs=designs, ga_seconds=ga_seconds)


def register(app: typer.Typer) -> None:
    """Add `demo` to the main app."""
    app.command("demo")(demo_cmd)
