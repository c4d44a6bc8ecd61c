"""`transitnet network check` and `transitnet static-eval`: a route network against the rules
(Ψ, ω, frequencies, fleet) and the literature's static objective."""

from __future__ import annotations

from typing import Optional

import typer
from rich.table import Table

from transitnet.cli.errors import user_errors
from transitnet.cli.support import (check_scenario_options, console, design_constraints,
                                    load_city_arg, load_network_arg, print_json, require_demand)
from transitnet.outputs.console_text import plain

network_app = typer.Typer(no_args_is_help=True, help="Check route networks (Ψ, ω, frequencies, fleet).")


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
    from transitnet.cli.support import service_settings_from_options
    from transitnet.network import bus_trips, coverage_potential, overlap
    from transitnet.network.frequencies import budget_frequencies

    check_scenario_options(alpha=alpha)
    service = service_settings_from_options(fleet_budget=fleet_budget)
    c = load_city_arg(city)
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


@user_errors
def static_eval_cmd(city: str = typer.Option(..., "--city", help="registry name or city folder"),
                    routes: str = typer.Option(..., "--routes", help="routes JSON file, or 'existing'"),
                    as_json: bool = typer.Option(False, "--json", help="print a JSON object instead")):
    """Mumford-convention static evaluation: ATT, d0/d1/d2/d_un (%), total route time."""
    from transitnet.network import static_evaluate

    c = load_city_arg(city)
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



def register(app: typer.Typer) -> None:
    """Add the `network` group and `static-eval` to the main app."""
    app.add_typer(network_app, name="network")
    app.command("static-eval")(static_eval_cmd)
