"""Trips: Poisson arrivals per OD pair in the demand window and the modal split (docs/model.md §8).

All trips of a (city, seed) are drawn first, independently of the route network: per OD pair a
Poisson number of trips with mean D_ij × window / 3600, arrival times uniform in the window (a
Poisson process), plus two uniforms per trip — one decides the mode, one decides whether a car
trip is carried by a UXsim platoon. Then for a network, a trip of a connected pair goes by bus
when its mode uniform is below α; every other trip goes by car. So with one seed, every network
sees the very same trips (common random numbers), and the bus riders of a network that connects
more pairs are a superset of those of one that connects fewer.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from transitnet.errors import TransitnetError
from transitnet.sim.config import SimConfig


class DemandTooLargeError(TransitnetError, ValueError):
    """The city's demand would generate more trips than `SimConfig.max_trips` allows."""


def expected_trips(city, config: SimConfig) -> float:
    """Trips (bus passengers and car trips together) a run generates in expectation:
    Σ OD volume × window / 3600. Computed from `city.demand`, nothing per trip."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.sum(np.asarray(city.demand, dtype=float)) * (config.window_s / 3600.0))


def check_trip_volume(city, config: SimConfig) -> float:
    """Refuse, before anything is allocated, a demand whose run would exceed
    `config.max_trips` trips (a unit error such as 1e9 trips/h of one pair would otherwise
    grow the simulation until memory runs out). Returns the expected number of trips."""
    n = expected_trips(city, config)
    if not n <= config.max_trips:  # also NaN and inf
        raise DemandTooLargeError(
            f"city {city.name!r}: the demand ({float(np.sum(city.demand)):.4g} trips/h in all) "
            f"would generate {n:.4g} trips (bus passengers + car trips) in the "
            f"{config.window_s:g} s demand window, more than the limit of "
            f"{config.max_trips:,} trips per run (SimConfig.max_trips)")
    return n


@dataclass(frozen=True)
class Trips:
    """All trips generated in the demand window, sorted by time."""

    pair: np.ndarray  # (N,) int: row of city.od_pairs
    origin: np.ndarray  # (N,) int node index
    dest: np.ndarray  # (N,) int node index
    t: np.ndarray  # (N,) float seconds
    u_mode: np.ndarray  # (N,) uniform in [0, 1): bus when < alpha (connected pairs only)
    u_platoon: np.ndarray  # (N,) uniform in [0, 1): a car trip is a platoon when < 1/delta_n

    @property
    def n(self) -> int:
        return int(self.t.shape[0])


def generate_trips(city, seed: int, config: SimConfig = SimConfig()) -> Trips:
    """Poisson trips of every OD pair of `city` in the demand window (seeded)."""
    check_trip_volume(city, config)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A11]))
    pairs = city.od_pairs
    lam = city.od_volume * (config.window_s / 3600.0)
    counts = rng.poisson(lam)
    pair = np.repeat(np.arange(len(pairs), dtype=np.int64), counts)
    n = pair.shape[0]
    t = rng.uniform(config.demand_start_s, config.demand_end_s, n)
    u_mode = rng.random(n)
    u_platoon = rng.random(n)
    order = np.argsort(t, kind="stable")
    pair, t, u_mode, u_platoon = pair[order], t[order], u_mode[order], u_platoon[order]
    return Trips(pair=pair, origin=pairs[pair, 0].astype(np.int64), dest=pairs[pair, 1].astype(np.int64),
                 t=t, u_mode=u_mode, u_platoon=u_platoon)


def bus_mask(trips: Trips, reachable_by_pair: np.ndarray, alpha: float) -> np.ndarray:
    """Trips that travel by bus: connected pair and mode uniform below alpha."""
    return np.asarray(reachable_by_pair, dtype=bool)[trips.pair] & (trips.u_mode < alpha)


@dataclass(frozen=True)
class CarPlatoons:
    """Car trips carried as UXsim platoons of delta_n vehicles."""

    origin: np.ndarray
    dest: np.ndarray
    t: np.ndarray
    intended_cars: int  # car trips generated (the volume the platoons stand for)
    delta_n: int

    @property
    def n_platoons(self) -> int:
        return int(self.t.shape[0])

    @property
    def simulated_cars(self) -> int:
        return self.n_platoons * self.delta_n

    def to_json(self) -> dict:
        """The cars of a run that simulated them (UXsim mode with cars)."""
        return {"intended": int(self.intended_cars), "simulated": int(self.simulated_cars),
                "platoons": self.n_platoons, "delta_n": int(self.delta_n),
                "cars_simulated": True}


def cars_not_simulated(intended: int, delta_n: int) -> dict:
    """The cars entry of a run that did not simulate its car trips (fast mode; UXsim mode with
    `uxsim_cars=False`): the intended car trips, and 0 simulated."""
    return {"intended": int(intended), "simulated": 0, "platoons": 0, "delta_n": int(delta_n),
            "cars_simulated": False}


def car_platoons(trips: Trips, car: np.ndarray, delta_n: int) -> CarPlatoons:
    """Each car trip becomes a platoon of delta_n cars with probability 1/delta_n.

    The simulated car volume (platoons × delta_n) equals the car trips in expectation, unlike
    UXsim's `adddemand`, which drops OD flows under delta_n and floors the rest (docs/model.md §11).
    """
    car = np.asarray(car, dtype=bool)
    keep = car & (trips.u_platoon < 1.0 / delta_n)
    return CarPlatoons(origin=trips.origin[keep], dest=trips.dest[keep], t=trips.t[keep],
                       intended_cars=int(car.sum()), delta_n=int(delta_n))


_TRIPS_CACHE: OrderedDict = OrderedDict()
_TRIPS_CACHE_MAX = 16


def trips_for(city, seed: int, config: SimConfig, *, city_key: str | None = None) -> Trips:
    """Trips of (city, seed, window), memoised (the design loop evaluates many networks with
    the same trips). Keyed by the city's *content* (`City.content_key`; `city_key` when the
    caller has just computed it), not its identity, so a changed demand (`city.demand *= 3`)
    or another city at a reused address gets its own trips; the least recently used entry goes
    when the cache is full."""
    key = (city.content_key() if city_key is None else city_key, int(seed),
           float(config.demand_start_s), float(config.demand_end_s))
    hit = _TRIPS_CACHE.get(key)
    if hit is not None:
        _TRIPS_CACHE.move_to_end(key)
        return hit
    trips = generate_trips(city, seed, config)
    _TRIPS_CACHE[key] = trips
    while len(_TRIPS_CACHE) > _TRIPS_CACHE_MAX:
        _TRIPS_CACHE.popitem(last=False)
    return trips
