"""`transitnet city show`: a city's summary (nodes, links, demand, routes, warnings)."""

from __future__ import annotations

from typing import Literal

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


def register(app: typer.Typer) -> None:
    """Add the `city` group to the main app."""
    app.add_typer(city_app, name="city")
