"""Simulation of buses and passengers (docs/model.md §8–§13): one transit logic, two movers.

`evaluate(city, network, alpha=..., mode="fast"|"uxsim")` computes the max-load frequencies,
plans every OD pair's journey with the resulting headways, generates the passengers, moves the
buses (fast: event-driven on a link travel-time table; uxsim: UXsim vehicles in traffic), runs
the shared transit logic and returns a `SimulationResult`.
"""

from __future__ import annotations

from transitnet.sim.config import SimConfig
from transitnet.sim.metrics import SimulationResult
from transitnet.sim.evaluate import Scenario, evaluate, prepare

__all__ = ["SimConfig", "SimulationResult", "Scenario", "evaluate", "prepare"]
