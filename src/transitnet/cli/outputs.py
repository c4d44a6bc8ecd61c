"""The commands of what a planner takes home (issue 11): `export gtfs` and `map`, and the
`--report` page of `simulate`.

Registered on the main app by `register(app)` (transitnet.cli); the work is in
`transitnet.outputs`. Every check (options, city, routes, output path) runs before anything
is written; errors are one line (through `user_errors`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from transitnet.cli.errors import user_errors
from transitnet.cli.support import console
from transitnet.cli.options import BusQueueing, City, FleetBudget, LinkTimes, Routes, UxsimSteps
from transitnet.outputs.console_text import plain

export_app = typer.Typer(no_args_is_help=True, help="Export a route network to standard files.")


def routes_label(routes: str) -> str:
    """A network's name in maps and reports: 'existing' or the file's name."""
    from transitnet.outputs.gtfs_import import gtfs_path, is_gtfs_source

    if routes == "existing":
        return "existing"
    return (gtfs_path(routes) if is_gtfs_source(routes) else Path(routes)).name


def _inputs(c, *routes) -> list[str]:
    from transitnet.cli.io_guard import city_input_files
    from transitnet.outputs.gtfs_import import gtfs_path, is_gtfs_source

    out = city_input_files(c)
    for r in routes:
        if r and r != "existing":
            out.append(str(gtfs_path(r)) if is_gtfs_source(r) else r)
    return out


@export_app.command("gtfs")
@user_errors
def export_gtfs_cmd(city: City,
                    routes: Routes,
                    alpha: float = typer.Option(..., "--alpha",
                                                help="modal split α of the frequencies"),
                    fleet_budget: FleetBudget = None,
                    crs: Optional[str] = typer.Option(
                        None, "--crs", help="CRS of the city's x/y, e.g. EPSG:32616 (default: "
                        "the city's metadata)"),
                    service_start: str = typer.Option(
                        "07:00:00", "--service-start",
                        help="clock time of the simulation's t = 0 (HH:MM:SS)"),
                    start_date: Optional[str] = typer.Option(
                        None, "--start-date", help="first service day YYYYMMDD (default: "
                        "today); the calendar runs 365 days"),
                    out: str = typer.Option(..., "--out", help="the feed to write (.zip)")):
    """Write a GTFS feed of a route network: stops, routes, one template trip per route and
    direction, stop times from link times and dwell, headways from the frequency rule the
    simulation uses, shapes along the road; checked with gtfs-kit."""
    from transitnet.cli.support import (check_output_file, check_scenario_options, load_city_arg,
                                        load_network_arg, service_settings_from_options)
    from transitnet.outputs.geo import check_crs_fits, city_crs
    from transitnet.outputs.gtfs import export_gtfs, parse_clock, parse_date

    check_scenario_options(alpha=alpha)
    service = service_settings_from_options(fleet_budget=fleet_budget)
    parse_clock(service_start)
    if start_date is not None:
        parse_date(start_date)
    c = load_city_arg(city)
    crs = city_crs(c, crs)
    check_crs_fits(c, crs)  # before the routes: a wrong CRS is the first thing to say
    check_output_file(out, option="--out", inputs=_inputs(c, routes))
    net = load_network_arg(c, routes, design_rules=False)
    s = export_gtfs(c, net, out, alpha=alpha, service=service, crs=crs,
                    service_start=service_start, start_date=start_date)
    t = Table(title=plain(f"{c.name}: GTFS feed of {len(net)} routes from {routes} (α = "
                          f"{alpha:g}" + (f", fleet budget {fleet_budget}"
                                          if fleet_budget is not None else "") + ")"))
    for col in ("route", "stops", "headway (s)", "vehicles"):
        t.add_column(col, justify="left" if col == "route" else "right",
                     overflow="fold" if col == "route" else "ellipsis")  # a name shown whole
    for r, h, v in zip(net.routes, s.headways_s, s.vehicles):
        t.add_row(plain(r.name), str(r.n_stops), str(h), str(v))  # names: text, not markup
    console.print(t)
    console.print(plain(f"wrote {out}: {s.routes} routes, {s.stops} stops, {s.trips} template "
                        f"trips, service {s.service_window[0]}–{s.service_window[1]}, fleet "
                        f"{s.fleet_size}; CRS {crs}"), highlight=False, soft_wrap=True)
    if len(s.errors):
        from transitnet.errors import TransitnetError

        first = s.errors.iloc[0]
        raise TransitnetError(f"{out}: gtfs-kit finds {len(s.errors)} error(s) in the feed, "
                              f"first: {first['message']} ({first['table']})")
    console.print(f"gtfs-kit validate: no errors, {len(s.warnings)} warning(s)", highlight=False,
                  soft_wrap=True)
    for _, w in s.warnings.iterrows():
        console.print(plain(f"  warning: {w['message']} ({w['table']})"), soft_wrap=True)


@user_errors
def map_cmd(city: City,
            routes: Routes,
            compare: Optional[str] = typer.Option(
                None, "--compare", help="a second network (file, feed or 'existing'), drawn "
                "as a toggleable layer"),
            alpha: float = typer.Option(0.3, "--alpha", help="modal split α of the frequencies "
                                                             "and the riders' simulation"),
            seed: int = typer.Option(0, "--seed", help="seed of the riders' fast simulation"),
            fleet_budget: FleetBudget = None,
            link_times: LinkTimes = "congested",
            bus_queueing: BusQueueing = True,
            uxsim_steps: UxsimSteps = True,
            crs: Optional[str] = typer.Option(None, "--crs", help="CRS of the city's x/y "
                                              "(default: the city's; none: plain x/y)"),
            riders: bool = typer.Option(True, "--riders/--no-riders",
                                        help="simulate (fast mode) for the riders per route"),
            out: str = typer.Option(..., "--out", help="the HTML page to write")):
    """An interactive map (Leaflet): routes with popups (stops, length, frequency, vehicles,
    riders), stops, transit centre, OD demand by origin, and --compare as a second layer."""
    from transitnet.cli.support import (check_output_file, check_scenario_options, load_city_arg,
                                        load_network_arg, require_demand,
                                        sim_config_from_options)
    from transitnet.outputs.webmap import build_map, missing_note, write_map_html

    check_scenario_options(alpha=alpha, seed=seed)
    sim = sim_config_from_options(fleet_budget=fleet_budget, link_times=link_times,
                                  bus_queueing=bus_queueing, uxsim_steps=uxsim_steps)
    c = load_city_arg(city)
    if riders:
        require_demand(c)
    check_output_file(out, option="--out", inputs=_inputs(c, routes, compare))
    net = load_network_arg(c, routes, design_rules=False)
    other = load_network_arg(c, compare, design_rules=False) if compare else None
    use_crs = crs or c.crs
    m = build_map(c, net, alpha=alpha, crs=use_crs, compare=other, label=routes_label(routes),
                  compare_label=routes_label(compare) if compare else "compare", seed=seed,
                  riders=riders, sim_config=sim)
    write_map_html(m, out)
    console.print(plain(f"wrote {out} ({os.path.getsize(out) / 1e6:.1f} MB; "
                        + ("basemap in " + use_crs if use_crs else
                           "plain x/y: the city has no CRS") + ")"), soft_wrap=True)
    note = missing_note()
    if note is not None:  # a stripped install: the page loads them from folium's CDN
        console.print(plain(f"note: {note}; the page loads them from the internet"),
                      soft_wrap=True)


def check_report_path(report: str, routes: str, json_out: str | None = None) -> None:
    """`simulate --report`: a file in an existing folder, neither the routes nor --json."""
    from transitnet.cli.support import check_output_file
    from transitnet.errors import TransitnetError

    check_output_file(report, option="--report", inputs=_inputs(_NoCity, routes))
    if json_out and os.path.abspath(json_out) == os.path.abspath(report):
        raise TransitnetError(f"--report {report}: is the --json file too; choose another")


class _NoCity:  # `_inputs` before the city is loaded: the routes only
    name = ""
    source_files: list = []


def simulation_report(console, report: str, result: dict, *, city, routes, alpha, mode, seed,
                      engine, link_times, bus_queueing, uxsim_steps, fleet_budget,
                      cost_per_vehicle_hour, cost_per_vehicle_km) -> None:
    """Write `simulate --report`'s page (riders per route: a fast simulation with the same
    settings and seed)."""
    from transitnet.cli.support import load_city_arg, load_network_arg, sim_config_from_options
    from transitnet.outputs.html_page import write_simulation_report

    sim = sim_config_from_options(link_times=link_times, bus_queueing=bus_queueing,
                                  uxsim_steps=uxsim_steps, fleet_budget=fleet_budget,
                                  cost_per_vehicle_hour=cost_per_vehicle_hour,
                                  cost_per_vehicle_km=cost_per_vehicle_km)
    c = load_city_arg(city)
    net = load_network_arg(c, routes, design_rules=False)
    write_simulation_report(report, c, net, result, label=routes_label(routes), alpha=alpha,
                            mode=mode, seed=seed, sim_config=sim)
    console.print(plain(f"wrote {report}"), soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add `export gtfs` and `map` to the main app."""
    app.add_typer(export_app, name="export")
    app.command("map")(map_cmd)
