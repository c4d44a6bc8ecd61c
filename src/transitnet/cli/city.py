"""`transitnet city show`: a city's summary (nodes, links, demand, routes, warnings)."""

from __future__ import annotations

import typer
from rich.table import Table

from transitnet.cli.errors import user_errors
from transitnet.cli.support import console, load_city_arg, print_json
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



def register(app: typer.Typer) -> None:
    """Add the `city` group to the main app."""
    app.add_typer(city_app, name="city")
