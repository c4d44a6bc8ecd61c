"""The seven simulation metrics and the rest of docs/model.md §13, taken at t = H."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from transitnet.sim.transit import COMPLETED, ON_BOARD, WAITING, TransitState


@dataclass
class SimulationResult:
    """Metrics of one simulation. Rates are fractions here and 0–100 in `to_json()`."""

    mode: str
    alpha: float
    seed: int
    service_rate_frac: float  # boarded / N_want
    demand_served_frac: float  # boarded / (α × all trips generated in the window)
    wait_time_s: float  # Σ waits (incl. current) / N_total
    transfer_rate_frac: float  # completed with ≥ 1 transfer / completed
    travel_time_s: float  # mean over completed + ongoing of wait + in-vehicle so far
    route_efficiency: float  # completed / Σ one-way route km
    fleet_size: int
    bus_utilization_frac: float  # Σ passenger-seconds / Σ (capacity × bus-seconds)
    psi: float
    omega: float
    nodes_covered: int
    edges_used: int
    edges_shared: int
    bus_trips: int
    n_routes: int
    route_length_km: float
    generated: int  # bus passengers generated (N_want = N_total)
    completed: int
    ongoing: int
    waiting: int
    boarded: int
    trips_total: int  # all trips (bus + car) generated in the window
    max_load: int
    boarded_travel_time_s: float = 0.0  # mean over all who boarded (τ of the reward, docs/model.md §15.3)
    # what the service costs and what the passengers spend, per hour (see `cost_metrics`)
    vehicle_hours_per_h: float = 0.0
    vehicle_km_per_h: float = 0.0
    operating_cost_per_h: float = 0.0
    wait_pax_hours_per_h: float = 0.0
    in_vehicle_pax_hours_per_h: float = 0.0
    fleet_budget: int | None = None  # B of the run (None: no budget)
    budget_bound: bool = False  # the budget took vehicles away from the max-load fleet
    frequencies: list = field(default_factory=list)
    vehicles: list = field(default_factory=list)
    cars: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    extras: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    """The SimConfig the run used (`SimConfig.to_json()`): every setting a result depends on,
    the fast mode's switches (link_times, fast_bus_queueing, fast_uxsim_steps …), the UXsim
    engine and whether cars were simulated, so that a result never hides how it was made."""

    # convenient aliases in the units of the paper's tables
    @property
    def service_rate(self) -> float:
        return 100.0 * self.service_rate_frac

    @property
    def wait_time_min(self) -> float:
        return self.wait_time_s / 60.0

    @property
    def travel_time_min(self) -> float:
        return self.travel_time_s / 60.0

    @property
    def transfer_rate(self) -> float:
        return 100.0 * self.transfer_rate_frac

    @property
    def bus_utilization(self) -> float:
        return 100.0 * self.bus_utilization_frac

    @property
    def demand_served(self) -> float:
        return 100.0 * self.demand_served_frac

    def to_json(self) -> dict:
        return {
            "service_rate": self.service_rate,
            "wait_time_min": self.wait_time_min,
            "transfer_rate": self.transfer_rate,
            "travel_time_min": self.travel_time_min,
            "route_efficiency": self.route_efficiency,
            "fleet_size": int(self.fleet_size),
            "bus_utilization": self.bus_utilization,
            "demand_served": self.demand_served,
            "psi": self.psi,
            "omega": self.omega,
            "passengers": {"generated": self.generated, "completed": self.completed,
                           "ongoing": self.ongoing, "waiting": self.waiting,
                           "boarded": self.boarded},
            "elapsed_s": self.elapsed_s,
            "nodes_covered": self.nodes_covered,
            "edges_used": self.edges_used,
            "edges_shared": self.edges_shared,
            "boarded_travel_time_min": self.boarded_travel_time_s / 60.0,  # behind τ (docs/model.md §15.3)
            "bus_trips": self.bus_trips,
            "n_routes": self.n_routes,
            "route_length_km": self.route_length_km,
            "max_load": self.max_load,
            "trips_total": self.trips_total,
            "vehicle_hours_per_h": self.vehicle_hours_per_h,
            "vehicle_km_per_h": self.vehicle_km_per_h,
            "operating_cost_per_h": self.operating_cost_per_h,
            "wait_pax_hours_per_h": self.wait_pax_hours_per_h,
            "in_vehicle_pax_hours_per_h": self.in_vehicle_pax_hours_per_h,
            "fleet_budget": self.fleet_budget,
            "budget_bound": bool(self.budget_bound),
            # whole numbers from the max-load rule; vehicles × 3600 / cycle under a budget
            "frequencies": [int(f) if float(f).is_integer() else float(f)
                            for f in self.frequencies],
            "vehicles": [int(v) for v in self.vehicles],
            "cars": dict(self.cars),
            "mode": self.mode,
            "alpha": self.alpha,
            "seed": self.seed,
            **({"extras": self.extras} if self.extras else {}),
            "config": dict(self.config),
        }

    def asdict(self) -> dict:
        return asdict(self)


def passenger_metrics(state: TransitState, *, alpha: float, trips_total: int, horizon: float,
                      n_buses: int) -> dict:
    """Passenger and utilisation metrics from the transit state at t = H (docs/model.md §13)."""
    st = state.p_state
    n_total = int(st.shape[0])
    completed = st == COMPLETED
    ongoing = st == ON_BOARD
    waiting = st == WAITING
    boarded = state.p_nboard > 0
    n_comp, n_on, n_wait, n_board = (int(x.sum()) for x in (completed, ongoing, waiting, boarded))
    served = completed | ongoing
    wait_sum = float(state.p_wait.sum())
    ivt_sum = float(state.p_ivt.sum())
    # a transfer is a change of vehicle: p_nboard counts the vehicles a passenger boarded (a
    # passenger who rides two legs of their plan on one bus stays on it and boards once)
    transfers = int((completed & (state.p_nboard >= 2)).sum())
    travel = float((state.p_wait[served] + state.p_ivt[served]).sum())
    bus_seconds = float(n_buses) * horizon
    return {
        "service_rate_frac": n_board / n_total if n_total else 0.0,
        "demand_served_frac": n_board / (alpha * trips_total) if alpha > 0 and trips_total else 0.0,
        "wait_time_s": wait_sum / n_total if n_total else 0.0,
        "transfer_rate_frac": transfers / n_comp if n_comp else 0.0,
        "travel_time_s": travel / int(served.sum()) if served.any() else 0.0,
        "boarded_travel_time_s": float((state.p_wait[boarded] + state.p_ivt[boarded]).sum())
        / n_board if n_board else 0.0,
        "bus_utilization_frac": ivt_sum / (state.capacity * bus_seconds) if bus_seconds else 0.0,
        "generated": n_total, "completed": n_comp, "ongoing": n_on, "waiting": n_wait,
        "boarded": n_board, "max_load": state.max_load,
    }


def cost_metrics(*, vehicles, cycle_s, route_length_m, wait_s_total: float,
                 in_vehicle_s_total: float, window_s: float, cost_per_vehicle_hour: float,
                 cost_per_vehicle_km: float) -> dict:
    """Operating cost and passenger time, each per hour, so a cost–benefit ratio is one row.

    Supply, per hour of service: every vehicle runs all the time (vehicle-hours/h = the fleet)
    and covers its route out and back once per cycle at the schedule the fleet is built on
    (vehicle-km/h = Σ_k n_k · 2 L_k / cycle_k · 3.6, free-flow; buses slowed by traffic cover
    fewer). Operating cost/h = vehicle-hours/h × cost per vehicle-hour + vehicle-km/h × cost
    per vehicle-km (0 unless unit costs are set: there is no sourced default). Demand, per hour
    of the demand window: passenger-hours of wait (waits still running at H included) and of
    in-vehicle time (rides so far), Σ seconds / window.
    """
    n = np.asarray(vehicles, dtype=float)
    cyc = np.asarray(cycle_s, dtype=float)
    km_h = float(np.sum(np.divide(n * 2.0 * np.asarray(route_length_m, dtype=float) * 3.6, cyc,
                                  out=np.zeros_like(n), where=cyc > 0)))
    veh_h = float(n.sum())
    return {
        "vehicle_hours_per_h": veh_h,
        "vehicle_km_per_h": km_h,
        "operating_cost_per_h": veh_h * float(cost_per_vehicle_hour)
        + km_h * float(cost_per_vehicle_km),
        "wait_pax_hours_per_h": wait_s_total / window_s if window_s > 0 else 0.0,
        "in_vehicle_pax_hours_per_h": in_vehicle_s_total / window_s if window_s > 0 else 0.0,
    }


@dataclass(frozen=True)
class MetricLabel:
    """How one metric is named and shown: the one table of labels (CLI tables, the demo,
    experiment reports and figures all read it)."""

    key: str
    """Field of `SimulationResult.to_json()` / column of results.csv."""
    label: str
    """Short label of the command-line tables."""
    title: str
    """Label of summary.md and the figures."""
    better: str
    """"↑" when larger is better, "↓" when smaller is."""
    fmt: str = "{:.2f}"


METRIC_LABELS: dict[str, MetricLabel] = {m.key: m for m in (
    MetricLabel("service_rate", "service rate (%)", "Service Rate (%)", "↑"),
    MetricLabel("wait_time_min", "wait time (min)", "Wait Time (min)", "↓"),
    MetricLabel("transfer_rate", "transfer rate (%)", "Transfer Rate (%)", "↓"),
    MetricLabel("travel_time_min", "travel time (min)", "Travel Time (min)", "↓"),
    MetricLabel("route_efficiency", "route efficiency (pax/km)", "Route Efficiency (pax/km)", "↑"),
    MetricLabel("fleet_size", "fleet size", "Fleet Size", "↓", "{:d}"),
    MetricLabel("bus_utilization", "bus utilization (%)", "Bus Utilization (%)", "↑"),
    MetricLabel("demand_served", "demand served (%)", "Demand served (%)", "↑"),
    MetricLabel("psi", "Ψ", "Coverage potential Ψ", "↑", "{:.4f}"),
    MetricLabel("omega", "ω", "Overlap ω", "↓", "{:.4f}"),
    MetricLabel("reward", "terminal reward", "Terminal reward R_final", "↑", "{:.4f}"),
    MetricLabel("elapsed_s", "elapsed (s)", "Elapsed (s)", "↓", "{:.3f}"),
    MetricLabel("vehicle_hours_per_h", "vehicle-hours per h", "Vehicle-hours per h", "↓",
                "{:.1f}"),
    MetricLabel("vehicle_km_per_h", "vehicle-km per h", "Vehicle-km per h", "↓", "{:.1f}"),
    MetricLabel("operating_cost_per_h", "operating cost per h", "Operating cost per h", "↓"),
    MetricLabel("wait_pax_hours_per_h", "wait passenger-hours per h",
                "Wait passenger-hours per h", "↓", "{:.1f}"),
    MetricLabel("in_vehicle_pax_hours_per_h", "in-vehicle passenger-hours per h",
                "In-vehicle passenger-hours per h", "↓", "{:.1f}"),
)}
PAPER_METRICS = ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min",
                 "route_efficiency", "fleet_size", "bus_utilization")
"""The seven metrics of the paper (Table 1 / Figure 3), in its order."""


NO_COST_NOTE = ("operating cost not shown: no unit costs were set "
                "(--cost-per-vehicle-hour C, --cost-per-vehicle-km C)")
"""Said once under a table that leaves the operating cost out (issue 18: no rows of zeros)."""
NO_COST_SENTENCE = NO_COST_NOTE[0].upper() + NO_COST_NOTE[1:] + "."
"""The same note as a sentence (under summary.md's, frontier.md's and report.html's tables)."""


def has_unit_costs(sim_config) -> bool:
    """Whether an operating cost was asked for (either unit cost set)."""
    return bool(sim_config is not None and (getattr(sim_config, "cost_per_vehicle_hour", 0)
                                            or getattr(sim_config, "cost_per_vehicle_km", 0)))


def summary_table_caption(result: SimulationResult) -> str | None:
    """The note under `summary_table_rows`' table (None when nothing was left out)."""
    return None if result.operating_cost_per_h else NO_COST_NOTE


def summary_table_rows(result: SimulationResult) -> list[tuple[str, str]]:
    """(label, value) rows for a Rich table."""
    r = result
    return [
        *((METRIC_LABELS[k].label, METRIC_LABELS[k].fmt.format(getattr(r, k)))
          for k in (*PAPER_METRICS, "demand_served")),
        ("Ψ / ω", f"{r.psi:.3f} / {r.omega:.3f}"),
        ("nodes covered / edges used / shared", f"{r.nodes_covered} / {r.edges_used} / {r.edges_shared}"),
        ("bus trips", f"{r.bus_trips}"),
        *((("fleet budget", f"{r.fleet_budget} ("
            + ("binding: vehicles taken away" if r.budget_bound else "not binding") + ")"),)
          if r.fleet_budget is not None else ()),
        ("vehicle-hours / vehicle-km per h", f"{r.vehicle_hours_per_h:,.1f} / "
                                             f"{r.vehicle_km_per_h:,.1f}"),
        *((("operating cost per h", f"{r.operating_cost_per_h:,.2f}"),)
          if r.operating_cost_per_h else ()),  # no unit costs: a row of zeros says nothing
        ("passenger-hours per h: wait / in vehicle", f"{r.wait_pax_hours_per_h:,.1f} / "
                                                    f"{r.in_vehicle_pax_hours_per_h:,.1f}"),
        ("passengers generated", f"{r.generated:,}"),
        ("completed / ongoing / waiting", f"{r.completed:,} / {r.ongoing:,} / {r.waiting:,}"),
        ("cars (intended / simulated)", _cars_cell(r)),
        ("elapsed (s)", f"{r.elapsed_s:.3f}"),
    ]


def _cars_cell(r: SimulationResult) -> str:
    """Intended / simulated car trips; says why when the run did not simulate them."""
    if not r.cars:
        return "-"
    intended = f"{r.cars.get('intended', 0):,}"
    if r.cars.get("cars_simulated", r.mode == "uxsim"):
        return f"{intended} / {r.cars.get('simulated', 0):,}"
    why = "fast mode" if r.mode == "fast" else "uxsim_cars off"
    return f"{intended} / not simulated ({why})"
