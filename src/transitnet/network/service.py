"""The service settings of the network rules, declared once (docs/model.md §1).

Path choice, max-load frequencies, cycle times, fleet and bus trips all read the same few
numbers: the horizon H, the dwell at a stop, the transfer penalty of the path choice, the bus
capacity C, the load factor δ, the frequency bounds, and the fleet budget B with the unit
operating costs that price the fleet. They live here, in the earliest pipeline
step that uses them, as one frozen `ServiceSettings`; every network function takes it as the
keyword `service` (default `DEFAULT_SERVICE`), and the simulator's `SimConfig` is a subclass, so
`SimConfig(dwell_s=30)` changes the plans, the frequencies, the fleet and the simulation
together and a config can be passed wherever a `ServiceSettings` is expected.

The modal split α is not a service setting (it is part of the scenario), but its one validity
rule lives here too, beside the frequency rule that needs it: `validate_alpha`.

Not a service setting either: the Mandl/Mumford benchmark convention of the static evaluator
(5 min per transfer, no dwell, no wait), which is the literature's fixed yardstick and is kept in
`static_eval.MUMFORD_TRANSFER_PENALTY_S`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import ClassVar

from transitnet.errors import TransitnetError, plain_value


class SettingsError(TransitnetError, ValueError):
    """A setting outside its valid range (the message names the setting and the value)."""


@dataclass(frozen=True)
class ServiceSettings:
    """Bus service parameters shared by the network rules and the simulator."""

    horizon_s: float = 10_000.0
    """H: the simulation ends (and the metrics are taken) at this time; `bus_trips` counts the
    departures before H."""
    dwell_s: float = 60.0
    """Fixed dwell at every stop, terminals included (in-vehicle times, cycle times, movers)."""
    transfer_penalty_s: float = 300.0
    """Added to a journey's cost per transfer by the passengers' path choice."""
    capacity: int = 40
    """C: passengers a bus carries (max-load rule and boarding)."""
    load_factor: float = 1.0
    """δ of the max-load frequency rule f = ceil(Q / (δ·C))."""
    f_min: int = 1
    """Lowest frequency of a route (buses/h per direction); ≥ 1, so every route is served."""
    f_max: int = 30
    """Highest frequency of a route (buses/h per direction)."""
    fleet_budget: int | None = None
    """B: the most vehicles the network may run (None: no budget). When the max-load fleet
    exceeds it, `frequencies.budget_frequencies` takes vehicles away one at a time; at or above
    the max-load fleet it changes nothing. A budget below the number of routes is an error there
    (every route keeps a vehicle)."""
    cost_per_vehicle_hour: float = 0.0
    """Operating cost of one vehicle-hour (any currency; 0: not costed). No default figure: we
    have no source at hand to quote, so the operating cost is 0 unless a unit cost is given."""
    cost_per_vehicle_km: float = 0.0
    """Operating cost of one vehicle-km (same currency; 0: not costed)."""

    error_type: ClassVar[type[SettingsError]] = SettingsError

    def __post_init__(self):
        self._check_positive("horizon_s", "load_factor")
        self._check_non_negative("dwell_s", "transfer_penalty_s")
        self._check_whole("capacity", 1)
        self._check_whole("f_min", 1)
        self._check_whole("f_max", 1)
        if self.f_max < self.f_min:
            self._bad("f_max", f"must be >= f_min ({self.f_min})")
        if self.fleet_budget is not None:
            from transitnet.data.limits import MAX_VEHICLES

            self._check_whole("fleet_budget", 1, MAX_VEHICLES)
        self._check_non_negative("cost_per_vehicle_hour", "cost_per_vehicle_km")

    # the checks subclasses (SimConfig) reuse for their own fields
    def _bad(self, field: str, why: str):
        from transitnet.data.limits import shown

        raise self.error_type(f"{type(self).__name__}.{field} {why}, got "
                              f"{shown(getattr(self, field))}")

    def _number(self, field: str) -> float:
        v = getattr(self, field)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or math.isnan(v):
            self._bad(field, "must be a number")
        return float(v)

    def _check_positive(self, *fields: str):
        for f in fields:
            if not 0 < self._number(f) < math.inf:
                self._bad(f, "must be a finite number > 0")

    def _check_non_negative(self, *fields: str):
        for f in fields:
            if not 0 <= self._number(f) < math.inf:
                self._bad(f, "must be a finite number >= 0")

    def _check_whole(self, field: str, lo: int, hi: int | None = None):
        v = getattr(self, field)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) \
                or int(v) != v or v < lo or (hi is not None and v > hi):
            self._bad(field, f"must be a whole number >= {lo}" if hi is None
                      else f"must be a whole number in {lo}..{hi:,}")


DEFAULT_SERVICE = ServiceSettings()
"""The defaults of every network function (docs/model.md §1)."""


class ScenarioError(TransitnetError, ValueError):
    """A scenario value (α, seed, simulation mode or engine) outside its valid set."""


class AlphaError(ScenarioError):
    """A modal split α outside (0, 1]."""


def validate_alpha(alpha) -> float:
    """The one rule for the modal split: α ∈ (0, 1]; returns it as a float.

    α is the bus share of the connected OD pairs' trips. At α = 0 nobody rides a bus: every
    frequency is f_min whatever the network, the service rate σ = boarded / bus passengers
    is 0/0, and the design reward cannot tell two networks apart, so α = 0 is not a scenario.
    """
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise AlphaError(f"alpha must be a number in (0, 1], got {plain_value(alpha)}") from None
    if isinstance(alpha, bool) or not 0.0 < a <= 1.0:  # NaN fails the comparison
        raise AlphaError(f"alpha must lie in (0, 1] (α = 0: no bus passengers), got "
                         f"{plain_value(alpha)}")
    return a
