"""Peak-hour OD demand from where people live and work: the doubly-constrained gravity model.

The textbook trip-distribution model (Ortúzar & Willumsen, *Modelling Transport*, 4th ed.,
§5.4–5.5): T_ij = A_i O_i B_j D_j f(c_ij) with exponential deterrence f(c) = exp(−β c), where
the trips leaving zone i sum to its productions O_i and the trips reaching j to its attractions
D_j. The balancing factors A, B come from Furness's iterative proportional fitting; β is
calibrated (bisection on the mean, the idea of Hyman's method) so that the mean trip cost
Σ T_ij c_ij / Σ T_ij equals a stated mean trip time. Here productions are proportional to
population and attractions to jobs (population when there are no jobs), scaled to the
peak-hour total; c_ij is the free-flow car travel time on the road graph; intra-zonal trips
(i = j) are left out (the design problem has no use for them).

What it leaves out: trip purposes and time-of-day profiles (one peak-hour matrix), mode choice
(α splits it later, docs/model.md §8), income or car ownership, and congestion feeding back into
the costs (free-flow times). A planner with a survey or a model's OD matrix should give that
instead (`--od`).
"""

from __future__ import annotations

import numpy as np

from transitnet.errors import DataError

DEFAULT_MEAN_TRIP_S = 900.0
"""Mean car trip time the deterrence is calibrated to (15 min: a typical urban commute by car in
the peak; a stated assumption, overridable)."""
PEAK_SHARE_OF_POPULATION = 0.05
"""Peak-hour trips per inhabitant when no total is given (5 %: of the order of the share of a
day's ~2.5 trips per person made in the busiest hour, ~10 % of them, less walking and cycling;
a stated assumption, overridable with --peak-trips)."""


def default_mean_trip_s(cost_s: np.ndarray) -> float:
    """The mean car trip the deterrence is calibrated to when none is given: 15 minutes, or
    three quarters of the mean free-flow time between all pairs when the area is smaller (a
    city-centre extract or a small synthetic city: trips there are shorter than a commute, and
    without the cap β would be 0 — no deterrence at all)."""
    c = np.asarray(cost_s, dtype=float)
    finite = c[np.isfinite(c) & (c > 0)]
    return min(DEFAULT_MEAN_TRIP_S, 0.75 * float(finite.mean())) if finite.size else \
        DEFAULT_MEAN_TRIP_S


def furness(productions: np.ndarray, attractions: np.ndarray, deterrence: np.ndarray, *,
            iterations: int = 200, tol: float = 1e-9) -> np.ndarray:
    """T = diag(a) F diag(b) with row sums `productions` and column sums `attractions`
    (which must have the same total), by alternating scaling of rows and columns."""
    o = np.asarray(productions, dtype=float)
    d = np.asarray(attractions, dtype=float)
    f = np.asarray(deterrence, dtype=float)
    b = np.ones_like(d)
    a = np.ones_like(o)
    for _ in range(iterations):
        fb = f @ b
        a = np.divide(o, fb, out=np.zeros_like(o), where=fb > 0)
        fa = f.T @ a
        b_new = np.divide(d, fa, out=np.zeros_like(d), where=fa > 0)
        if np.allclose(b_new, b, rtol=tol, atol=0.0):
            b = b_new
            break
        b = b_new
    return a[:, None] * f * b[None, :]


def mean_cost(trips: np.ndarray, cost: np.ndarray) -> float:
    total = trips.sum()
    return float((trips * cost).sum() / total) if total > 0 else float("nan")


def gravity_demand(productions, attractions, cost_s, *, total: float,
                   mean_trip_s: float = DEFAULT_MEAN_TRIP_S) -> tuple[np.ndarray, float]:
    """(n, n) trips per hour and the calibrated β (1/s). `productions` / `attractions`: any
    non-negative weights (scaled to `total`); `cost_s`: (n, n) travel times, inf where no road
    joins two nodes (no trips there). The mean trip time is met as closely as the network
    allows (a city too small for it gets its largest mean, β → 0)."""
    o = np.asarray(productions, dtype=float)
    d = np.asarray(attractions, dtype=float)
    c = np.asarray(cost_s, dtype=float)
    if o.sum() <= 0 or d.sum() <= 0:
        raise DataError("gravity demand: no population (productions) or no jobs (attractions) "
                        "on the road graph")
    if not np.isfinite(total) or total <= 0:
        raise DataError(f"gravity demand: the total trips must be positive, got {total!r}")
    o = o / o.sum() * total
    d = d / d.sum() * total
    reachable = np.isfinite(c) & ~np.eye(len(o), dtype=bool)
    cc = np.where(reachable, c, 0.0)

    def trips(beta: float) -> np.ndarray:
        return furness(o, d, np.where(reachable, np.exp(-beta * cc), 0.0))

    lo, hi = 0.0, 50.0 / max(float(mean_trip_s), 1.0)  # β·c̄ up to 50: all trips next door
    if mean_cost(trips(lo), cc) <= mean_trip_s:  # even β = 0 is shorter than asked
        return trips(lo), lo
    for _ in range(40):  # the mean cost falls with β
        mid = 0.5 * (lo + hi)
        if mean_cost(trips(mid), cc) > mean_trip_s:
            lo = mid
        else:
            hi = mid
    beta = 0.5 * (lo + hi)
    return trips(beta), beta
