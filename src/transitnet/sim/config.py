"""Simulation settings (spec §3). Every constant is a default a user can change."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from transitnet.errors import TransitnetError


class SimConfigError(TransitnetError, ValueError):
    """A simulation setting outside its valid range (named in the message)."""


@dataclass(frozen=True)
class SimConfig:
    """Parameters of one simulation run (both movers)."""

    horizon_s: float = 10_000.0
    """H: the simulation ends (and the metrics are taken) at this time."""
    demand_start_s: float = 1_500.0
    demand_end_s: float = 8_500.0
    """Passengers and cars are generated in [demand_start_s, demand_end_s)."""
    capacity: int = 40
    dwell_s: float = 60.0
    """Fixed dwell at every stop, terminals included."""
    transfer_penalty_s: float = 300.0
    delta_n: int = 5
    """UXsim platoon size; each car trip becomes a platoon with probability 1/delta_n."""
    jam_density: float = 0.2
    """UXsim jam density (veh/m per lane, its default); a platoon takes delta_n / jam_density m."""
    reaction_time_s: float = 1.0
    """UXsim reaction time; the UXsim step is delta_n × reaction_time_s."""
    load_factor: float = 1.0
    """δ of the max-load frequency rule."""
    f_min: int = 1
    f_max: int = 30
    link_times: str = "uxsim"
    """Fast mode link travel times: "uxsim" (time-dependent table from one cached car-only UXsim
    run of the scenario) or "free" (free-flow)."""
    table_bin_s: float = 300.0
    """Time bin of the time-dependent link table."""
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

    def __post_init__(self):
        def bad(field: str, why: str):
            raise SimConfigError(f"SimConfig.{field} {why}, got {getattr(self, field)!r}")

        def positive(*fields):
            for f in fields:
                if not float(getattr(self, f)) > 0:
                    bad(f, "must be > 0")

        def non_negative(*fields):
            for f in fields:
                if not float(getattr(self, f)) >= 0:
                    bad(f, "must be >= 0")

        def whole(field: str, lo: int):
            v = getattr(self, field)
            if isinstance(v, bool) or int(v) != v or v < lo:
                bad(field, f"must be a whole number >= {lo}")

        positive("horizon_s", "jam_density", "reaction_time_s", "load_factor", "table_bin_s")
        non_negative("demand_start_s", "dwell_s", "transfer_penalty_s", "fast_queue_gap_s")
        # passengers generated after H would be counted but never released (spec §3: the
        # window lies inside the horizon)
        if not self.demand_start_s <= self.demand_end_s:
            bad("demand_start_s", f"must be <= demand_end_s ({self.demand_end_s})")
        if not self.demand_end_s <= self.horizon_s:
            bad("demand_end_s", f"must be <= horizon_s ({self.horizon_s})")
        whole("capacity", 1)
        whole("delta_n", 1)
        whole("f_min", 1)
        whole("f_max", 1)
        if self.f_max < self.f_min:
            bad("f_max", f"must be >= f_min ({self.f_min})")
        if self.link_times not in ("uxsim", "free"):
            bad("link_times", "must be 'uxsim' or 'free'")
        if self.uxsim_engine not in ("python", "cpp"):
            bad("uxsim_engine", "must be 'python' or 'cpp'")

    @property
    def window_s(self) -> float:
        return self.demand_end_s - self.demand_start_s

    def to_json(self) -> dict:
        return asdict(self)
