"""The `transitnet` command line (Typer + Rich).

Every command reports bad input as one clear line on stderr and exits with code 2; no
traceback reaches the user. Sub-commands live in small `_cmd_*` functions so that later
pipeline steps (simulate, experiment, train) add themselves here without touching the others.
"""

from __future__ import annotations

import functools
import json
import sys
import warnings
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from transitnet.errors import TransitnetError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Design city bus route networks and prove them in simulation.")
city_app = typer.Typer(no_args_is_help=True, help="Inspect city datasets.")
app.add_typer(city_app, name="city")

console = Console()
err_console = Console(stderr=True)


def user_errors(fn):
    """Turn TransitnetError (bad input) into a one-line message and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # reported through city.warnings
                return fn(*args, **kwargs)
        except TransitnetError as exc:
            err_console.print(f"[bold red]error:[/] {exc}", highlight=False)
            raise typer.Exit(code=2) from None
        except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
            err_console.print(f"[bold red]error:[/] {exc}", highlight=False)
            raise typer.Exit(code=2) from None

    return wrapper


def print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


def _load(city: str):
    from transitnet.data import load_city

    return load_city(city)


@city_app.command("show")
@user_errors
def city_show(city: str = typer.Argument(..., help="registry name (bloomington, mandl, ...) or a city folder"),
              as_json: bool = typer.Option(False, "--json", help="print a JSON object instead")):
    """Summary of a city: nodes, links, OD pairs, demand, routes, warnings."""
    c = _load(city)
    s = c.summary()
    if as_json:
        print_json(s)
        return
    t = Table(title=f"city {s['name']}", show_header=False)
    t.add_row("nodes", str(s["nodes"]))
    t.add_row("links", str(s["links"]))
    t.add_row("OD pairs", str(s["od_pairs"]))
    t.add_row("total demand (trips/h)", f"{s['total_demand']:,.0f}")
    t.add_row("max origin", f"node {s['max_origin']['node']}: {s['max_origin']['demand']:,.0f}")
    t.add_row("max destination",
              f"node {s['max_destination']['node']}: {s['max_destination']['demand']:,.0f}")
    t.add_row("existing routes", str(s["routes"]))
    t.add_row("transit centre", str(s["transit_center"]))
    cons = s["constraints"]
    t.add_row("design constraints",
              f"K={cons['n_routes']}, {cons['min_nodes']}..{cons['max_nodes']} nodes per route")
    for w in s["warnings"]:
        t.add_row("warning", w)
    console.print(t)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
