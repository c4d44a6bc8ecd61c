"""`transitnet city show|generate|from-instance|build`: inspect a city, or write a city folder
(synthetic, from a benchmark instance, from open data)."""

from __future__ import annotations

from typing import Literal, Optional

import typer
from rich.table import Table

from transitnet.cli.errors import user_errors
from transitnet.cli.options import SYNTHETIC_KINDS
from transitnet.cli.support import console, load_city_arg, print_json
from transitnet.errors import TransitnetError
from transitnet.outputs.console_text import plain

city_app = typer.Typer(no_args_is_help=True, help="Inspect city datasets.")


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
        c = load_city_arg(city, allow_disconnected=allow_disconnected)
    s = c.summary()
    if as_json:
        print_json(s)
        return
    console.print(summary_table(s))


def summary_table(s: dict) -> Table:
    """The table of `City.summary()` (city show, city generate)."""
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
    return t


@city_app.command("generate")
@user_errors
def city_generate(nodes: int = typer.Option(..., "--nodes", help="nodes of the city (20..2,000)"),
                  seed: int = typer.Option(0, "--seed", help="generator seed"),
                  kind: Literal[SYNTHETIC_KINDS] = typer.Option(
                      "organic", "--kind", help="grid (perturbed grid) | radial (ring and "
                      "spoke) | organic (clustered points, relative-neighbourhood graph)"),
                  out: str = typer.Option(..., "--out", help="the city folder to write (new)")):
    """A synthetic city folder: road-like graph, population and jobs, gravity demand, transit
    centre and size-rule constraints; the same (nodes, seed, kind) give the same city."""
    from transitnet.data.city_folder import write_city_folder
    from transitnet.data.synthetic import generate_city
    from transitnet.sim.scenario import validate_seed

    try:
        validate_seed(seed)
    except TransitnetError as exc:
        raise TransitnetError(f"--seed: {exc}") from None
    c = generate_city(nodes, seed, kind)
    write_city_folder(c, out)
    console.print(summary_table(c.summary()))
    console.print(plain(f"wrote {out}; use it as --city {out}"), soft_wrap=True)


@city_app.command("from-instance")
@user_errors
def city_from_instance(
        instance: str = typer.Argument(..., help="mandl, mumford0, mumford1, mumford2 or mumford3"),
        peak_share: Optional[float] = typer.Option(
            None, "--peak-share", help="share of the instance's daily trips made in the peak "
            "hour (default 0.10)"),
        trips_per_node: Optional[float] = typer.Option(
            None, "--trips-per-node", help="instead: scale the demand to this many trips per "
            "node and peak hour (the evaluation set uses 50, the generated cities' density)"),
        out: str = typer.Option(..., "--out", help="the city folder to write (new)")):
    """A Mandl/Mumford benchmark instance as a city folder for the simulation: its road graph,
    link times and constraints; demand = the daily trips × --peak-share, or scaled to
    --trips-per-node (trips per peak hour)."""
    from transitnet.data.city_folder import write_city_folder
    from transitnet.data.instance_city import instance_city

    c = instance_city(instance, peak_share=peak_share, trips_per_node=trips_per_node)
    write_city_folder(c, out)
    console.print(summary_table(c.summary()))
    console.print(plain(f"wrote {out}; use it as --city {out}"), soft_wrap=True)


@city_app.command("build")
@user_errors
def city_build(osm: str = typer.Option(..., "--osm", help="OpenStreetMap extract: .osm.pbf or .osm"),
               out: str = typer.Option(..., "--out", help="the city folder to write (new)"),
               bbox: Optional[str] = typer.Option(
                   None, "--bbox", help="W,S,E,N in degrees (default: the data's extent)"),
               gtfs: Optional[str] = typer.Option(None, "--gtfs", help="the agency's GTFS feed "
                                                  "(.zip): existing routes, transit centre"),
               modes: str = typer.Option("bus", "--modes", help="comma-separated GTFS modes to "
                                         "keep: bus, trolleybus, tram, metro, rail, ferry"),
               zones: Optional[str] = typer.Option(
                   None, "--zones", help="zones with population (and jobs): CSV with lon/lat, "
                   "GeoPackage, GeoJSON, Shapefile"),
               od: Optional[str] = typer.Option(
                   None, "--od", help="OD trips CSV: orig_lon,orig_lat,dest_lon,dest_lat,trips "
                   "or orig,dest,trips with --zones ids (instead of the gravity model)"),
               peak_trips: Optional[float] = typer.Option(
                   None, "--peak-trips", help="peak-hour trips in all (default: 5 % of the "
                   "population)"),
               node_spacing: float = typer.Option(300.0, "--node-spacing",
                                                  help="metres between design nodes"),
               n_routes: Optional[int] = typer.Option(None, "--n-routes", help="routes K"),
               min_nodes: Optional[int] = typer.Option(None, "--min-nodes"),
               max_nodes: Optional[int] = typer.Option(None, "--max-nodes"),
               crs: Optional[str] = typer.Option(None, "--crs", help="metric CRS of x/y "
                                                 "(default: the UTM zone of the centroid)"),
               name: Optional[str] = typer.Option(None, "--name", help="city name (default: "
                                                  "the folder's)")):
    """A city folder from open data: the OSM road graph, GTFS routes, zone demand (gravity)."""
    import json
    from pathlib import Path

    from rich.status import Status

    from transitnet.data.city_build import MODES, build_city
    from transitnet.data.city_folder import write_city_folder

    box = None
    if bbox is not None:
        try:
            box = tuple(float(v) for v in bbox.split(","))
        except ValueError:
            box = ()
        if len(box) != 4 or not (-180 <= box[0] < box[2] <= 180 and -90 <= box[1] < box[3] <= 90):
            raise TransitnetError(f"--bbox must be W,S,E,N in degrees (W < E, S < N), got "
                                  f"{bbox!r}")
    mode_list = tuple(m.strip() for m in modes.split(",") if m.strip())
    unknown = [m for m in mode_list if m not in MODES]
    if unknown or not mode_list:
        raise TransitnetError(f"--modes: unknown mode {(unknown or [modes])[0]!r}; choose from "
                              f"{', '.join(MODES)}")
    if not 20 <= node_spacing <= 5000:
        raise TransitnetError(f"--node-spacing must be in 20..5000 m, got {node_spacing:g}")
    if Path(out).exists():
        raise TransitnetError(f"--out {out}: already exists; choose a new folder")
    with Status("reading OSM", console=console) as status:
        c, report = build_city(osm=osm, name=name or Path(out).name, bbox=box, gtfs=gtfs,
                               modes=mode_list, zones=zones, od=od, peak_trips=peak_trips,
                               node_spacing_m=node_spacing, crs=crs, n_routes=n_routes,
                               min_nodes=min_nodes, max_nodes=max_nodes,
                               progress=lambda stage: status.update(stage))
    write_city_folder(c, out, extra_files={
        "build_report.json": json.dumps(report.to_json(), indent=1, default=str) + "\n"})
    console.print(summary_table(c.summary()))
    r = report.road
    lines = [f"road graph: {r['design_nodes']} design nodes ~{r['node_spacing_m']:g} m apart, "
             f"{r['design_links']} links, from {r['osm_ways']} drivable OSM ways; "
             f"{r['dropped_not_strongly_connected']} of {r['osm_nodes_in_bbox']} street nodes "
             f"dropped (not strongly connected); CRS {c.crs}"]
    if gtfs:
        cut = sum(1 for k in report.routes_kept if k[2])
        lines.append(f"GTFS: {len(report.routes_kept)} route patterns matched ({cut} cut to the "
                     f"study area), {len(report.routes_dropped)} dropped, "
                     f"{report.routes_other_modes} routes of other modes left out")
        lines += [f"  dropped {n}: {why}" for n, why in report.routes_dropped]
    if od:
        lines.append(f"demand: {report.peak_trips:,.0f} trips/h from {report.zones_used} OD "
                     f"rows of {od} ({report.zones_dropped} off the road graph)")
    elif zones:
        lines.append(f"demand: {report.peak_trips:,.0f} trips/h from {report.zones_used} zones "
                     f"({report.zones_dropped} off the road graph), population "
                     f"{report.population:,.0f}, jobs {report.jobs:,.0f}")
    for line in lines:
        console.print(plain(line), soft_wrap=True)
    console.print(plain(f"wrote {out}; use it as --city {out}"), soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add the `city` group to the main app."""
    app.add_typer(city_app, name="city")
