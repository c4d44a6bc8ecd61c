"""`transitnet simulate`: one route network in the fast evaluator or UXsim; the metrics, JSON
and an optional report page."""

from __future__ import annotations

from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import ENGINES, MODES
from transitnet.cli.options import (BusQueueing, City, CostPerVehicleHour, CostPerVehicleKm,
                                    FleetBudget, LinkTimes, Routes, UxsimSteps)
from transitnet.cli.support import console


@user_errors
def simulate_cmd(city: City,
                 routes: Routes,
                 alpha: float = typer.Option(..., "--alpha", help="modal split α (share by bus)"),
                 mode: Literal[MODES] = typer.Option("fast", "--mode", help="uxsim | fast"),
                 seed: int = typer.Option(0, "--seed", help="passenger/car generation seed"),
                 json_out: Optional[str] = typer.Option(None, "--json", help="write the metrics JSON here"),
                 engine: Literal[ENGINES] = typer.Option("python", "--engine", help="UXsim engine: python | cpp"),
                 link_times: LinkTimes = "congested",
                 bus_queueing: BusQueueing = True,
                 uxsim_steps: UxsimSteps = True,
                 fleet_budget: FleetBudget = None,
                 cost_per_vehicle_hour: CostPerVehicleHour = 0.0,
                 cost_per_vehicle_km: CostPerVehicleKm = 0.0,
                 report: Optional[str] = typer.Option(
                     None, "--report", help="also write this self-contained HTML page "
                     "(metrics, routes, figures, interactive map)")):
    """Simulate a route network: the seven metrics, demand served, Ψ, ω, fleet and operating
    cost (docs/model.md §8–§13)."""
    from transitnet.cli.support import simulate_command

    settings = dict(city=city, routes=routes, alpha=alpha, mode=mode, seed=seed,
                    engine=engine, link_times=link_times, bus_queueing=bus_queueing,
                    uxsim_steps=uxsim_steps, fleet_budget=fleet_budget,
                    cost_per_vehicle_hour=cost_per_vehicle_hour,
                    cost_per_vehicle_km=cost_per_vehicle_km)
    if report:  # issue 11: checked before the run, written after it
        from transitnet.cli.outputs import check_report_path, simulation_report

        check_report_path(report, routes, json_out)
    result = simulate_command(console, json_out=json_out, **settings)
    if report:
        simulation_report(console, report, result, **settings)


def register(app: typer.Typer) -> None:
    """Add `simulate` to the main app."""
    app.command("simulate")(simulate_cmd)
