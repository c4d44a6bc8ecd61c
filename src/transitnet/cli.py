"""The `transitnet` command line (Typer + Rich): city show, network check, static-eval,
simulate, design, demo, experiment.

Every command runs inside `user_errors` (transitnet.cli_errors), the one place that turns an
expected failure into one line on stderr (exit code 2; Ctrl-C: exit code 130) — no traceback
reaches the user. What several commands share (loading a city and routes, the fast-mode
settings, the JSON output) is in transitnet.cli_support.
"""

from __future__ import annotations

import json
import sys
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from transitnet.cli_errors import user_errors
from transitnet.cli_parsing import ListOptionsCommand, OneLineUsageErrors
from transitnet.cli_support import (check_scenario_options, design_constraints, load_city_arg,
                                    load_network_arg, require_demand)
from transitnet.display import plain
from transitnet.errors import TransitnetError

app = typer.Typer(add_completion=False, no_args_is_help=True, cls=OneLineUsageErrors,
                  help="Design city bus route networks and prove them in simulation.")
city_app = typer.Typer(no_args_is_help=True, help="Inspect city datasets.")
app.add_typer(city_app, name="city")

console = Console()


def print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


def _load(city: str, allow_disconnected: bool = False):
    return load_city_arg(city, allow_disconnected=allow_disconnected)


@city_app.command("show")
@user_errors
def city_show(city: str = typer.Argument(..., help="registry name (bloomington, mandl, ...) or a city folder"),
              as_json: bool = typer.Option(False, "--json", help="print a JSON object instead"),
              allow_disconnected: bool = typer.Option(
                  False, "--allow-disconnected",
                  help="load a road graph in several pieces (reported as a warning) to inspect it")):
    """Summary of a city: nodes, links, OD pairs, demand, routes, warnings."""
    import warnings

    from transitnet.errors import DataWarning

    with warnings.catch_warnings():  # shown in the table (and the JSON), not twice
        warnings.simplefilter("ignore", DataWarning)
        c = _load(city, allow_disconnected)
    s = c.summary()
    if as_json:
        print_json(s)
        return
    t = Table(title=plain(f"city {s['name']}"), show_header=False)  # names are text, not markup
    t.add_row("nodes", str(s["nodes"]))
    t.add_row("links", str(s["links"]))
    t.add_row("OD pairs", str(s["od_pairs"]))
    t.add_row("total demand (trips/h)", f"{s['total_demand']:,.0f}")
    t.add_row("max origin",
              plain(f"node {s['max_origin']['node']}: {s['max_origin']['demand']:,.0f}"))
    t.add_row("max destination",
              plain(f"node {s['max_destination']['node']}: {s['max_destination']['demand']:,.0f}"))
    t.add_row("existing routes", str(s["routes"]))
    t.add_row("transit centre", plain(s["transit_center"]))
    cons = s["constraints"]
    t.add_row("design constraints",
              f"K={cons['n_routes']}, {cons['min_nodes']}..{cons['max_nodes']} nodes per route")
    for w in s["warnings"]:
        t.add_row("warning", plain(w))
    console.print(t)


# ----- network rules (owner: network helper) ------------------------------------------------
network_app = typer.Typer(no_args_is_help=True, help="Check route networks (Ψ, ω, frequencies, fleet).")
app.add_typer(network_app, name="network")


@network_app.command("check")
@user_errors
def network_check(city: str = typer.Option(..., "--city", help="registry name or city folder"),
                  routes: str = typer.Option(..., "--routes", help="routes JSON file, or 'existing'"),
                  alpha: float = typer.Option(1.0, "--alpha", help="modal split α (share by bus)"),
                  as_json: bool = typer.Option(False, "--json", help="print a JSON object instead"),
                  n_routes: Optional[int] = typer.Option(None, "--n-routes",
                                                         help="routes K (default: the city's)"),
                  min_nodes: Optional[int] = typer.Option(None, "--min-nodes",
                                                          help="min nodes per route (default: the city's)"),
                  max_nodes: Optional[int] = typer.Option(None, "--max-nodes",
                                                          help="max nodes per route (default: the city's)"),
                  fleet_budget: Optional[int] = typer.Option(
                      None, "--fleet-budget", help="most vehicles the network may run "
                      "(default: no budget)")):
    """Validate a route network and print Ψ, ω, per-route frequency, fleet size, route lengths.

    A routes file is held to the design constraints K, L_min, L_max (the city's metadata unless
    given here); `existing` routes are checked as stop sequences only. With --fleet-budget the
    frequencies are the budgeted ones (vehicles × 3600 / cycle when the budget binds)."""
    from transitnet.cli_support import service_settings_from_options
    from transitnet.network import bus_trips, coverage_potential, overlap
    from transitnet.network.frequencies import budget_frequencies

    check_scenario_options(alpha=alpha)
    service = service_settings_from_options(fleet_budget=fleet_budget)
    c = _load(city)
    net = load_network_arg(c, routes, design_rules=True,
                           constraints=design_constraints(c, n_routes, min_nodes, max_nodes))
    fr = budget_frequencies(c, net, alpha, service=service)
    veh = fr.vehicles
    lengths, times = net.route_lengths_m(), net.route_times(fr.service.dwell_s)
    out = {
        "city": c.name, "routes_source": routes, "valid": True, "alpha": alpha,
        "psi": coverage_potential(c, net), "omega": overlap(c, net),
        "fleet_size": int(veh.sum()), "bus_trips": bus_trips(c, net, fr.freq, service=fr.service),
        "nodes_covered": net.nodes_covered, "edges_used": net.edges_used,
        "edges_shared": net.edges_shared,
        "routes": [{"name": r.name or f"route {k + 1}", "nodes": c.ids(r.nodes),
                    "n_nodes": len(r.nodes), "stops": c.ids(r.stop_nodes),
                    "n_stops": r.n_stops, "length_m": float(lengths[k]),
                    "one_way_time_s": float(times[k]), "frequency": _freq_value(fr.freq[k]),
                    "q_max": float(fr.q_max[k]), "vehicles": int(veh[k])}
                   for k, r in enumerate(net.routes)],
        **({"fleet_budget": fleet_budget, "budget_bound": fr.budget_bound,
            "max_load_fleet_size": int(vehicles_per_route_of(c, net, fr))}
           if fleet_budget is not None else {}),
    }
    if as_json:
        print_json(out)
        return
    t = Table(title=plain(f"{c.name}: {len(net)} routes from {routes} (α = {alpha:g})"))
    for col in ("route", "nodes", "stops", "length km", "one-way min", "max load/h", "buses/h",
                "vehicles"):
        t.add_column(col, justify="left" if col == "route" else "right",
                     overflow="fold" if col == "route" else "ellipsis")  # a name shown whole
    for r in out["routes"]:
        t.add_row(plain(r["name"]), str(r["n_nodes"]), str(r["n_stops"]),
                  f"{r['length_m'] / 1000:.2f}",
                  f"{r['one_way_time_s'] / 60:.1f}", f"{r['q_max']:.1f}",
                  f"{r['frequency']:.2f}" if isinstance(r["frequency"], float)
                  else str(r["frequency"]), str(r["vehicles"]))
    console.print(t)
    console.print(f"valid; Ψ = {out['psi']:.4f}, ω = {out['omega']:.4f}, fleet = {out['fleet_size']} "
                  f"vehicles, bus trips over H = {out['bus_trips']}, nodes covered "
                  f"{out['nodes_covered']}, edges used {out['edges_used']} "
                  f"(shared {out['edges_shared']})", highlight=False)
    if fleet_budget is not None:
        console.print(f"fleet budget {fleet_budget}: " + (
            f"binding, the max-load fleet of {out['max_load_fleet_size']} vehicles cut to "
            f"{out['fleet_size']}" if fr.budget_bound else
            f"not binding (max-load fleet {out['max_load_fleet_size']})"), highlight=False)


def _freq_value(f):
    """A frequency for JSON: whole numbers as int (max-load rule), budgeted ones as float."""
    return int(f) if float(f).is_integer() else float(f)


def vehicles_per_route_of(c, net, fr) -> int:
    """The max-load fleet behind a budgeted frequency result."""
    from transitnet.network import vehicles_per_route

    ml = fr.max_load_freq if fr.budget_bound else fr.freq
    return int(vehicles_per_route(c, net, ml, service=fr.service).sum())


@app.command("static-eval")
@user_errors
def static_eval_cmd(city: str = typer.Option(..., "--city", help="registry name or city folder"),
                    routes: str = typer.Option(..., "--routes", help="routes JSON file, or 'existing'"),
                    as_json: bool = typer.Option(False, "--json", help="print a JSON object instead")):
    """Mumford-convention static evaluation: ATT, d0/d1/d2/d_un (%), total route time."""
    from transitnet.network import static_evaluate

    c = _load(city)
    require_demand(c)
    net = load_network_arg(c, routes, design_rules=False)
    res = static_evaluate(c, net)
    if as_json:  # no served demand -> ATT is NaN, which JSON spells null
        print_json({k: (None if v != v else v) for k, v in res.items()})
        return
    t = Table(title=plain(f"static evaluation: {c.name}, {len(net)} routes"), show_header=False)
    t.add_row("ATT C_p (min)", f"{res['att_min']:.2f}")
    for k in ("d0", "d1", "d2", "d_un"):
        t.add_row(f"{k} (%)", f"{res[k]:.2f}")
    t.add_row("route time C_o (min)", f"{res['route_time_min']:.2f}")
    console.print(t)


@app.command("simulate")
@user_errors
def simulate_cmd(city: str = typer.Option(..., "--city", help="registry name or city folder"),
                 routes: str = typer.Option(..., "--routes", help="routes JSON file, or 'existing'"),
                 alpha: float = typer.Option(..., "--alpha", help="modal split α (share by bus)"),
                 mode: str = typer.Option("fast", "--mode", help="uxsim | fast"),
                 seed: int = typer.Option(0, "--seed", help="passenger/car generation seed"),
                 json_out: Optional[str] = typer.Option(None, "--json", help="write the metrics JSON here"),
                 engine: str = typer.Option("python", "--engine", help="UXsim engine: python | cpp"),
                 link_times: str = typer.Option(
                     "congested", "--link-times",
                     help="fast mode link times: congested (time-dependent, from one cached "
                          "car-only UXsim run) or free (free flow)"),
                 bus_queueing: bool = typer.Option(
                     True, "--bus-queueing/--no-bus-queueing",
                     help="fast mode: buses queue behind a bus dwelling at a single-berth stop"),
                 uxsim_steps: bool = typer.Option(
                     True, "--uxsim-steps/--exact-times",
                     help="fast mode: bus link times on UXsim's step grid, or exact"),
                 fleet_budget: Optional[int] = typer.Option(
                     None, "--fleet-budget",
                     help="most vehicles the network may run (default: no budget); above the "
                          "max-load fleet it changes nothing"),
                 cost_per_vehicle_hour: float = typer.Option(
                     0.0, "--cost-per-vehicle-hour", help="operating cost of a vehicle-hour "
                     "(default 0: not costed)"),
                 cost_per_vehicle_km: float = typer.Option(
                     0.0, "--cost-per-vehicle-km", help="operating cost of a vehicle-km "
                     "(default 0: not costed)"),
                 report: Optional[str] = typer.Option(
                     None, "--report", help="also write this self-contained HTML page "
                     "(metrics, routes, figures, interactive map)")):
    """Simulate a route network: the seven metrics, demand served, Ψ, ω, fleet and operating
    cost (docs/model.md §8–§13)."""
    from transitnet.cli_support import simulate_command

    settings = dict(city=city, routes=routes, alpha=alpha, mode=mode, seed=seed,
                    engine=engine, link_times=link_times, bus_queueing=bus_queueing,
                    uxsim_steps=uxsim_steps, fleet_budget=fleet_budget,
                    cost_per_vehicle_hour=cost_per_vehicle_hour,
                    cost_per_vehicle_km=cost_per_vehicle_km)
    if report:  # issue 11: checked before the run, written after it
        from transitnet.cli_outputs import check_report_path, simulation_report

        check_report_path(report, routes, json_out)
    result = simulate_command(console, json_out=json_out, **settings)
    if report:
        simulation_report(console, report, result, **settings)


@app.command("design")
@user_errors
def design_cmd(policy: str = typer.Option(..., "--policy",
                                          help="shipped policy name (e.g. bloomington-a0.3-random), "
                                               "a policy.pt file or a training RUN_DIR"),
               city: str = typer.Option(..., "--city", help="registry name or city folder"),
               alpha: float = typer.Option(..., "--alpha", help="modal split α (share by bus)"),
               init: str = typer.Option("transit_center", "--init",
                                        help="route start: transit_center | random"),
               seed: int = typer.Option(0, "--seed", help="design seed (random starts, samples)"),
               samples: int = typer.Option(1, "--samples",
                                           help="1: greedy (argmax); N > 1: best of N sampled "
                                                "networks by the fast evaluator's R_final"),
               out: str = typer.Option(..., "--out", help="routes JSON file to write"),
               mode: str = typer.Option("fast", "--mode",
                                        help="evaluation of the design: fast | uxsim"),
               sim_seed: int = typer.Option(0, "--sim-seed", help="evaluation simulation seed"),
               json_out: Optional[str] = typer.Option(None, "--json",
                                                      help="write the metrics and provenance JSON here")):
    """Design a route network with a trained policy; print Ψ, ω and the metrics."""
    from transitnet.cli_design import design_command

    design_command(console, policy=policy, city=city, alpha=alpha, init=init, seed=seed,
                   samples=samples, out=out, mode=mode, sim_seed=sim_seed, json_out=json_out)


@app.command("demo")
@user_errors
def demo_cmd(city: str = typer.Option("bloomington", "--city", help="registry name or city folder"),
             out: str = typer.Option("runs/demo", "--out", help="folder for the demo experiment"),
             designs: int = typer.Option(1, "--designs", help="designs per designer in the demo experiment"),
             ga_seconds: float = typer.Option(20.0, "--ga-seconds", help="genetic-algorithm budget per design")):
    """The main job on the home city: data, rules, simulation, a small design experiment."""
    from pathlib import Path

    from transitnet.demo import run_demo

    run_demo(console, city, Path(out), designs=designs, ga_seconds=ga_seconds)


@app.command("experiment", cls=ListOptionsCommand)
@user_errors
def experiment_cmd(
        city: str = typer.Option("bloomington", "--city", help="registry name or city folder"),
        alpha: list[str] = typer.Option(["0.3", "1.0"], "--alpha", help="modal split(s): --alpha 0.3 1.0 or --alpha 0.3 --alpha 1.0"),
        init: list[str] = typer.Option(["transit_center", "random"], "--init",
                                       help="route start(s): --init transit_center random (or repeated: "
                                            "--init transit_center --init random)"),
        designs: int = typer.Option(5, "--designs", help="designs per designer and configuration (seeds 0..N-1)"),
        designers: str = typer.Option("real_world,random_walk,greedy_demand,greedy_shortest,genetic",
                                      "--designers", help="comma-separated designer names"),
        eval_mode: str = typer.Option("uxsim", "--eval-mode", help="evaluation simulation: uxsim or fast"),
        sim_seed: list[str] = typer.Option(["0"], "--sim-seed", help="simulation seed(s), the same for every design: --sim-seed 1 2 3 or "
            "--sim-seed 1 --sim-seed 2 --sim-seed 3"),
        ga_seconds: Optional[float] = typer.Option(
            None, "--ga-seconds", help="genetic-algorithm time budget per design (s); default 60, "
            "or no time limit when --ga-evaluations is given (designs that repeat exactly)"),
        ga_evaluations: Optional[int] = typer.Option(None, "--ga-evaluations",
                                                     help="genetic-algorithm simulation budget per design"),
        jobs: int = typer.Option(1, "--jobs", help="designs run in parallel processes"),
        maps: bool = typer.Option(True, "--maps/--no-maps", help="draw a map of every design"),
        link_times: str = typer.Option(
            "congested", "--link-times", help="fast mode link times: congested (the cached "
            "car-only UXsim run's time-dependent table) or free (free flow)"),
        bus_queueing: bool = typer.Option(
            True, "--bus-queueing/--no-bus-queueing",
            help="fast mode: buses queue behind a bus dwelling at a single-berth stop"),
        uxsim_steps: bool = typer.Option(
            True, "--uxsim-steps/--exact-times",
            help="fast mode: bus link times on UXsim's step grid, or exact"),
        fleet_budget: Optional[list[str]] = typer.Option(
            None, "--fleet-budget", help="fleet budget(s) of every design and evaluation: N "
            "vehicles or 'existing' (the real network's fleet at each α); several "
            "(--fleet-budget 30 49 70 100) run one experiment each in OUT/budget_<B>/ and "
            "draw the cost–service frontier (OUT/frontier.md, frontier.png)"),
        cost_per_vehicle_hour: float = typer.Option(
            0.0, "--cost-per-vehicle-hour", help="operating cost of a vehicle-hour (default 0)"),
        cost_per_vehicle_km: float = typer.Option(
            0.0, "--cost-per-vehicle-km", help="operating cost of a vehicle-km (default 0)"),
        policy: Optional[str] = typer.Option(
            None, "--policy", help="learned designers: one policy for every configuration (a "
            "shipped name such as bloomington-a0.3-random, a policy.pt or a RUN_DIR)"),
        policies: Optional[str] = typer.Option(
            None, "--policies", help="learned designers: a folder of training runs, "
            "DIR/<city>-a<α>-<init>/policy.pt (default: the shipped policies)"),
        train_episodes: Optional[int] = typer.Option(
            None, "--train-episodes", help="train each missing policy for N episodes first "
            "(into --policies DIR, or OUT/policies)"),
        learned_samples: Optional[int] = typer.Option(
            None, "--learned-samples", help="N of learned_best_of_n (N × K fast simulations per "
            "design; N = ⌊E / K⌋ matches a genetic budget of --ga-evaluations E)"),
        out: str = typer.Option(..., "--out", help="output folder (rerun to resume)")):
    """Design with every designer, evaluate every design, write results.csv, summary.md, figures.

    List options (--alpha, --init, --sim-seed, --fleet-budget) take several values after the
    flag or the flag repeated; every value belongs to the option written before it.

    The fast-mode switches apply to the evaluation and to the genetic designer's objective; like
    every setting a row depends on they are recorded in experiment.json, and a resume with other
    values is refused. So does the fleet budget: the designers optimise under it."""
    from transitnet.errors import TransitnetError
    from transitnet.experiments import ExperimentSettings, run_experiment
    from transitnet.cli_support import parse_fleet_budget, sim_config_from_options

    sim = sim_config_from_options(link_times=link_times, bus_queueing=bus_queueing,
                                  uxsim_steps=uxsim_steps,
                                  cost_per_vehicle_hour=cost_per_vehicle_hour,
                                  cost_per_vehicle_km=cost_per_vehicle_km)

    # list options arrive whole (cli_parsing.ListOptionsCommand reads `--alpha 0.3 1.0` by
    # position); --init and --fleet-budget also take comma-separated values
    alphas = [_list_value("--alpha", a, float) for a in alpha]
    seeds = [_list_value("--sim-seed", x, int) for x in sim_seed]
    inits = [i for v in init for i in v.split(",") if i]
    budgets = [b for v in (fleet_budget or []) for b in v.split(",") if b]
    if ga_seconds is None:  # an evaluation budget alone must not be cut short by the clock
        ga_seconds = 60.0 if ga_evaluations is None else float("inf")
    settings = ExperimentSettings(
        city=city, alphas=tuple(dict.fromkeys(alphas)), inits=tuple(dict.fromkeys(inits)),
        n_designs=designs, designers=tuple(d.strip() for d in designers.split(",") if d.strip()),
        eval_mode=eval_mode, sim_seeds=tuple(seeds), ga_seconds=ga_seconds,
        ga_evaluations=ga_evaluations, maps=maps, jobs=jobs, sim=sim,
        policy=policy, policies=policies, train_episodes=train_episodes,
        learned_samples=learned_samples)
    budgets = [parse_fleet_budget(b) for b in dict.fromkeys(budgets)]
    from pathlib import Path

    if len(budgets) > 1:  # the cost–service frontier
        from transitnet.experiments.runner import run_frontier

        run_frontier(out, settings, budgets, console=console)
        sys.stdout.write((Path(out) / "frontier.md").read_text())
        return
    if budgets:
        from dataclasses import replace

        settings = replace(settings, fleet_budget=budgets[0])
    run_experiment(out, settings, console=console)
    sys.stdout.write((Path(out) / "summary.md").read_text())


def _list_value(option: str, text: str, kind):
    """One value of a list option as `kind` (float or int), or one line naming it."""
    try:
        return kind(text.strip()) if kind is float else int(text.strip(), 10)
    except ValueError:
        what = "a number" if kind is float else "a whole number"
        raise TransitnetError(f"{option}: {text[:40]!r} is not {what}") from None


@app.command("train")
@user_errors
def train_cmd(city: str = typer.Option(..., "--city", help="registry name or city folder"),
              alpha: float = typer.Option(..., "--alpha", help="modal split α of the simulations"),
              init: str = typer.Option(..., "--init", help="route start: transit_center | random"),
              episodes: int = typer.Option(2000, "--episodes", help="training episodes"),
              model: str = typer.Option("default", "--model", help="policy model: default | paper"),
              seed: int = typer.Option(0, "--seed", help="training seed"),
              device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
              envs: int = typer.Option(8, "--envs", help="environments stepped together"),
              update_epochs: int = typer.Option(8, "--update-epochs",
                                                help="PPO epochs per update (paper: 8)"),
              minibatch_size: int = typer.Option(16, "--minibatch-size",
                                                 help="PPO minibatch size (paper: 16)"),
              rollout_steps: int = typer.Option(None, "--rollout-steps",
                                                help="transitions of all envs per update "
                                                     "(paper: 128)"),
              gamma: float = typer.Option(0.99, "--gamma", help="discount γ (paper: 0.99)"),
              gae_lambda: float = typer.Option(0.95, "--gae-lambda", help="GAE λ (paper: 0.95)"),
              mask_rule: str = typer.Option("paper", "--mask-rule",
                                            help="paper | fresh_first (docs/model.md §15.5)"),
              out: str = typer.Option(..., "--out", help="run folder (config, metrics, policy.pt)"),
              resume: bool = typer.Option(False, "--resume",
                                          help="continue the run in --out from its last checkpoint")):
    """Train the GATv2 policy with PPO on the fast evaluator (paper §3.3)."""
    from transitnet.learn.train_command import train_command

    train_command(console, city=city, alpha=alpha, init=init, episodes=episodes, model=model,
                  seed=seed, device=device, envs=envs, out=out, resume=resume,
                  update_epochs=update_epochs, minibatch_size=minibatch_size,
                  mask_rule=mask_rule, gamma=gamma, gae_lambda=gae_lambda,
                  rollout_steps=rollout_steps)


from transitnet.cli_outputs import register as _register_output_commands  # noqa: E402

_register_output_commands(app)  # export gtfs, map (issue 11)

from transitnet.cli_benchmark import register as _register_benchmark  # noqa: E402

_register_benchmark(app)  # benchmark: Mandl/Mumford scoreboard (issue 12)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
