"""Simulation settings (docs/model.md §1). Every constant is a default a user can change.

The service settings the network rules use as well (horizon, dwell, transfer penalty, capacity,
load factor, frequency bounds) are inherited from `transitnet.network.ServiceSettings` and
declared only there; a `SimConfig` is passed to the network functions as their `service`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from transitnet.network.service import ServiceSettings, SettingsError
from transitnet.sim.scenario import ENGINES


class SimConfigError(SettingsError):
    """A simulation setting outside its valid range (named in the message)."""


@dataclass(frozen=True)
class SimConfig(ServiceSettings):
    """Parameters of one simulation run (both movers): the `ServiceSettings` fields (horizon_s,
    dwell_s, transfer_penalty_s, capacity, load_factor, f_min, f_max) and the ones below."""

    demand_start_s: float = 1_500.0
    demand_end_s: float = 8_500.0
    """Passengers and cars are generated in [demand_start_s, demand_end_s)."""
    delta_n: int = 5
    """UXsim platoon size; each car trip becomes a platoon with probability 1/delta_n."""
    jam_density: float = 0.2
    """UXsim jam density (veh/m per lane, its default); a platoon takes delta_n / jam_density m."""
    reaction_time_s: float = 1.0
    """UXsim reaction time; the UXsim step is delta_n × reaction_time_s."""
    link_times: str = "uxsim"
    """Fast mode link travel times: "uxsim" (time-dependent table from one cached car-only UXsim
    run of the scenario) or "free" (free-flow)."""
    table_bin_s: float = 300.0
    """Time bin of the time-dependent link table."""
    link_table_cars: str = "connected"
    """Car trips of the car-only UXsim run behind the link table: "connected" (the 1 − α car
    share of every pair, as if every pair were connected; no cars at α = 1) or "existing"
    (also every trip of the pairs the city's own routes leave unconnected; see linktable.py)."""
    fast_bus_queueing: bool = True
    """Fast mode: buses queue on one-lane links (no overtaking; a bus waits behind a bus
    dwelling at the stop ahead), as UXsim's buses do."""
    fast_uxsim_steps: bool = True
    """Fast mode: bus link times on UXsim's step grid (see fast.bus_link_times)."""
    fast_queue_gap_s: float = 0.0
    """Fast mode: time between a bus leaving a stop and the queued bus behind reaching it."""
    uxsim_engine: str = "python"
    """UXsim mode engine: "python" (buses held on the road by per-step hooks) or "cpp"
    (C++ engine stepped in chunks; see transitnet.sim.uxsim_mode)."""
    uxsim_random_seed: int | None = None
    """UXsim's own random seed (node merges, car route choice); None: the simulation seed."""
    uxsim_cars: bool = True
    """UXsim mode: simulate the car trips (False: buses alone; a diagnostic)."""
    progress: bool = False
    """Show a Rich progress bar in UXsim mode."""
    max_trips: int = 5_000_000
    """Most trips (bus passengers + car trips) one run may generate, Σ volume × window / 3600
    in expectation; a larger demand is refused before anything is allocated (Bloomington
    generates ~18,000 per run)."""

    error_type = SimConfigError

    def __post_init__(self):
        super().__post_init__()  # the service fields
        self._check_positive("jam_density", "reaction_time_s", "table_bin_s")
        self._check_non_negative("demand_start_s", "fast_queue_gap_s")
        # passengers generated after H would be counted but never released (docs/model.md §8: the
        # window lies inside the horizon)
        if not self.demand_start_s <= self.demand_end_s:
            self._bad("demand_start_s", f"must be <= demand_end_s ({self.demand_end_s})")
        if not self.demand_end_s <= self.horizon_s:
            self._bad("demand_end_s", f"must be <= horizon_s ({self.horizon_s})")
        self._check_whole("delta_n", 1)
        self._check_whole("max_trips", 1)
        if self.link_times not in ("uxsim", "free"):
            self._bad("link_times", "must be 'uxsim' or 'free'")
        if self.link_table_cars not in ("connected", "existing"):
            self._bad("link_table_cars", "must be 'connected' or 'existing'")
        if self.uxsim_engine not in ENGINES:
            self._bad("uxsim_engine", f"must be one of {', '.join(ENGINES)}")

    @property
    def window_s(self) -> float:
        return self.demand_end_s - self.demand_start_s

    def to_json(self) -> dict:
        return asdict(self)
