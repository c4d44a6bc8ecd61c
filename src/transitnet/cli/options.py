"""Options several commands declare alike, written once (Typer `Annotated` types).

`simulate`, `experiment`, `map` and `export gtfs` take the same fast-mode switches, fleet budget
and unit costs; declaring them here keeps their names, defaults, help and checks the same in
every command. Use as `link_times: LinkTimes = "congested"` (the default stays beside the name,
where a reader of the command looks for it). Choices are `Literal` types, so a wrong word is
Click's one-line usage error (cli.parsing), before the command runs.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional

import typer

City = Annotated[str, typer.Option("--city", help="registry name or city folder")]
Routes = Annotated[str, typer.Option("--routes",
                                     help="routes JSON file, a GTFS feed, or 'existing'")]

LinkTimes = Annotated[Literal["congested", "free"], typer.Option(
    "--link-times", help="fast mode link times: congested (the time-dependent table of one "
    "cached car-only UXsim run) or free (free flow)")]
BusQueueing = Annotated[bool, typer.Option(
    "--bus-queueing/--no-bus-queueing",
    help="fast mode: buses queue behind a bus dwelling at a single-berth stop")]
UxsimSteps = Annotated[bool, typer.Option(
    "--uxsim-steps/--exact-times", help="fast mode: bus link times on UXsim's step grid, or exact")]

FleetBudget = Annotated[Optional[int], typer.Option(
    "--fleet-budget", help="most vehicles the network may run (default: no budget); above the "
    "max-load fleet it changes nothing")]
CostPerVehicleHour = Annotated[float, typer.Option(
    "--cost-per-vehicle-hour", help="operating cost of a vehicle-hour (default 0: not costed)")]
CostPerVehicleKm = Annotated[float, typer.Option(
    "--cost-per-vehicle-km", help="operating cost of a vehicle-km (default 0: not costed)")]

Backend = Annotated[str, typer.Option(
    "--backend", help="local (this machine) or ray (a Ray cluster; pip install "
    "'transitnet[ray]'; docs/cluster.md)")]
RayAddress = Annotated[Optional[str], typer.Option(
    "--ray-address", help="with --backend ray: the cluster to join (HOST:PORT, "
    "ray://HOST:10001 or auto); default: start a local one")]

FAST_MODE_DEFAULTS = {"link_times": "congested", "bus_queueing": True, "uxsim_steps": True}
"""The fast-mode switches' defaults (the settings every published number was measured with)."""

# Choices: the library's own tuples, written out so that the command line starts without
# importing them (tests/test_house.py checks that each list equals the library's).
MODES = ("fast", "uxsim")  # sim.scenario.MODES
ENGINES = ("python", "cpp")  # sim.scenario.ENGINES
INITS = ("transit_center", "random")  # env.construction.INITS
MODELS = ("default", "paper", "general", "general_alpha")  # learn.model.NAMED_MODELS
DEVICES = ("cpu", "cuda")
MASK_RULES = ("paper", "fresh_first")  # env.construction.MASK_RULES
OBJECTIVES = ("passenger", "operator", "pareto")  # experiments.benchmark.OBJECTIVES
SYNTHETIC_KINDS = ("grid", "radial", "organic")  # data.synthetic.KINDS
