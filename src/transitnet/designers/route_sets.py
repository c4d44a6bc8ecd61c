"""What both genetic algorithms (`genetic` on R_final, `static_genetic`/NSGA-II on the static
objective) share about route sets: one orientation per route, road paths, transit components
and the stopping rule. Kept here so that the two searches cannot drift apart on them.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from transitnet.data.city import City
from transitnet.network.coverage import transit_components

Route = tuple  # node indices


def canon(r) -> Route:
    """One orientation per route (routes run both ways): the one with the smaller first node."""
    r = tuple(int(v) for v in r)
    return r if r[0] <= r[-1] else r[::-1]


def road_path(city: City, i: int, j: int) -> list[int]:
    """`City.shortest_path` i .. j, or [] where no road joins them: a search then just skips
    the move instead of failing."""
    try:
        return city.shortest_path(i, j)
    except ValueError:
        return []


def components(city: City, routes) -> tuple[np.ndarray, np.ndarray]:
    """(covered mask, component label per node; −1 = uncovered) of the route graph.

    A label is the lowest node of its component, whatever scipy numbers it: seeded tie-breaks
    between equal components (the repairs' choice of the main part) then fall to the one with
    the lowest node, explicitly, not to an accident of the labelling."""
    label = transit_components(city, [list(r) for r in routes])
    covered = label >= 0
    if covered.any():
        nodes = np.flatnonzero(covered)
        low = np.full(int(label.max()) + 1, city.n_nodes, dtype=np.int64)
        np.minimum.at(low, label[nodes], nodes)
        label = np.where(covered, low[np.maximum(label, 0)], -1)
    return covered, label


def route_components(city: City, routes) -> list[int]:
    """Component of each route (routes sharing a node are connected), named by the index of its
    first route: ties between equal components fall to the one met first."""
    label = transit_components(city, [list(r) for r in routes])
    first: dict[int, int] = {}
    return [first.setdefault(int(label[r[0]]), k) for k, r in enumerate(routes)]


class Budget:
    """The stopping rule of every search: `time_budget_s` seconds or `max_evaluations`
    evaluations (counted by `count`, from when the budget starts), whichever comes first; None
    leaves that limit out."""

    def __init__(self, time_budget_s: float | None, max_evaluations: int | None,
                 count: Callable[[], int]):
        self.time_budget_s, self.max_evaluations = time_budget_s, max_evaluations
        self._count = count
        self.t0 = time.perf_counter()
        self.e0 = count()

    @classmethod
    def of(cls, cfg, evaluator) -> "Budget":
        """The budget of a static search config, counting the evaluator's scored sets."""
        return cls(cfg.time_budget_s, cfg.max_evaluations, lambda: evaluator.evaluations)

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def evaluations(self) -> int:
        return self._count() - self.e0

    def spent(self, share: float = 1.0) -> bool:
        """Whether `share` of the budget (seconds and/or evaluations) is used up."""
        return ((self.time_budget_s is not None and self.elapsed_s >= share * self.time_budget_s)
                or (self.max_evaluations is not None
                    and self.evaluations >= share * self.max_evaluations))

    def exhausted(self) -> bool:
        return self.spent()
