"""The cities of a training run on many cities (`transitnet train --cities SPEC[,SPEC…]`).

A SPEC is a registry name (`mandl`), a city folder (`runs/cities/spo`) or
`generated:N1-N2[:kind]`: a fresh synthetic city (`data.synthetic.generate_city`) of a size
drawn uniformly in N1..N2, of one kind or (no kind) of a kind drawn too.

The run is cut into blocks of `episodes_per_city` episodes: env i's episode e lies in block
e // episodes_per_city, and block b's city is drawn from (training seed, b) alone. So the
envs, whose episode counts stay close, hold one or two cities at a time (few to keep built);
the schedule is a pure function of the seed (an exact resume replays it); and config.json
can list the cities of the whole run before it starts. Generated cities take generator seeds
from GENERATED_SEED_RANGE, disjoint from the seeds of the evaluation set's generated cities.
Every city is checked against the evaluation set (`data.heldout`) before it is trained on.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from transitnet.errors import TransitnetError

GENERATED_SEED_RANGE = (1_000_000, 2_000_000_000)
"""Generator seeds of training cities; the evaluation set's generated cities use seeds below
1,000,000 (data/heldout_cities.json)."""
DEFAULT_EPISODES_PER_CITY = 4
KEEP_BUILT = 4  # cities (and their link tables) kept in memory at once
_GENERATED = re.compile(r"^generated:(\d+)-(\d+)(?::(\w+))?$")


@dataclass(frozen=True)
class CitySpec:
    """One item of --cities: a named/folder city, or a range of generated ones."""

    text: str
    city: str = ""  # registry name or folder (named)
    low: int = 0  # generated: size range and kind ("" = any)
    high: int = 0
    kind: str = ""

    @property
    def generated(self) -> bool:
        return not self.city


def parse_city_specs(text: str) -> tuple[CitySpec, ...]:
    """`--cities` into specs; a malformed item is one error naming it."""
    from transitnet.data.synthetic import KINDS, MAX_NODES, MIN_NODES

    items = [t.strip() for t in str(text).split(",")]
    if not items or any(not t for t in items):
        raise TransitnetError(f"--cities {text!r}: give comma-separated cities, e.g. "
                              f"'generated:50-300,mandl'")
    specs = []
    for t in items:
        if t.startswith("generated"):
            m = _GENERATED.match(t)
            if not m:
                raise TransitnetError(f"--cities: {t!r} is not generated:N1-N2[:kind] "
                                      f"(e.g. generated:50-300:organic)")
            lo, hi, kind = int(m.group(1)), int(m.group(2)), m.group(3) or ""
            if not MIN_NODES <= lo <= hi <= MAX_NODES:
                raise TransitnetError(f"--cities: {t!r}: sizes must satisfy {MIN_NODES} <= N1 <= "
                                      f"N2 <= {MAX_NODES}")
            if kind and kind not in KINDS:
                raise TransitnetError(f"--cities: {t!r}: unknown kind {kind!r}; choose one of "
                                      f"{', '.join(KINDS)}")
            specs.append(CitySpec(t, low=lo, high=hi, kind=kind))
        else:
            specs.append(CitySpec(t, city=t))
    return tuple(specs)


class TrainingCities:
    """The city schedule of a run and the cities it has built (see the module docstring)."""

    def __init__(self, specs, seed: int, episodes_per_city: int = DEFAULT_EPISODES_PER_CITY):
        self.specs = parse_city_specs(specs) if isinstance(specs, str) else tuple(specs)
        if not self.specs:
            raise TransitnetError("--cities: no city given")
        if int(episodes_per_city) < 1:
            raise TransitnetError(f"episodes per city must be at least 1, got {episodes_per_city}")
        self.seed = int(seed)
        self.episodes_per_city = int(episodes_per_city)
        self._built: OrderedDict = OrderedDict()
        self._named: dict[str, object] = {}

    # ----- the schedule ----------------------------------------------------------------------
    def block(self, episode: int) -> int:
        return int(episode) // self.episodes_per_city

    def key(self, block: int) -> tuple:
        """What block `block` trains on: ("city", spec text) or ("generated", n, kind, seed)."""
        from transitnet.data.synthetic import KINDS

        rng = np.random.default_rng([self.seed, int(block), 21])
        spec = self.specs[int(rng.integers(len(self.specs)))]
        if not spec.generated:
            return ("city", spec.city)
        n = int(rng.integers(spec.low, spec.high + 1))
        kind = spec.kind or KINDS[int(rng.integers(len(KINDS)))]
        gseed = int(rng.integers(*GENERATED_SEED_RANGE))
        return ("generated", n, kind, gseed)

    def key_for(self, episode: int) -> tuple:
        return self.key(self.block(episode))

    @staticmethod
    def label(key: tuple) -> str:
        """A short name of a city of the schedule (metrics, config.json)."""
        if key[0] == "city":
            return str(key[1])
        _, n, kind, gseed = key
        return f"generated-{kind}-{n}-s{gseed}"

    def schedule(self, blocks: int) -> list[dict]:
        """The first `blocks` blocks as JSON rows (recorded in config.json)."""
        rows = []
        for b in range(int(blocks)):
            k = self.key(b)
            row = {"block": b, "city": self.label(k)}
            if k[0] == "generated":
                row.update(nodes=k[1], kind=k[2], seed=k[3])
            rows.append(row)
        return rows

    # ----- the cities ------------------------------------------------------------------------
    def named_city(self, name: str):
        """A registry or folder city of the specs (loaded once, checked against the
        evaluation set)."""
        if name not in self._named:
            from transitnet.data import load_city
            from transitnet.data.city import require_demand
            from transitnet.data.heldout import check_not_heldout

            c = load_city(name)
            require_demand(c)
            check_not_heldout(c, f"--cities {name}")
            self._named[name] = c
        return self._named[name]

    def city(self, key: tuple):
        """The City of a schedule key (generated cities built on first use, a few kept)."""
        if key[0] == "city":
            return self.named_city(key[1])
        if key in self._built:
            self._built.move_to_end(key)
            return self._built[key]
        from transitnet.data.heldout import check_not_heldout
        from transitnet.data.synthetic import generate_city

        _, n, kind, gseed = key
        c = generate_city(n, gseed, kind)
        check_not_heldout(c, f"--cities generated city {self.label(key)}")
        self._built[key] = c
        while len(self._built) > KEEP_BUILT:
            self._built.popitem(last=False)
        return c

    def check_named(self) -> None:
        """Load every named city now (a bad name or a held-out city fails before training)."""
        for spec in self.specs:
            if not spec.generated:
                self.named_city(spec.city)

    def largest_nodes(self) -> int:
        """The most nodes a city of the specs can have (for the rollout-memory check)."""
        sizes = [s.high for s in self.specs if s.generated]
        sizes += [self.named_city(s.city).n_nodes for s in self.specs if not s.generated]
        return max(sizes)


class OneCity:
    """The schedule of a run on one city (`train --city`): every episode on `the_city`."""

    KEY = ("one",)

    def __init__(self, city, name: str):
        self.the_city, self.name = city, str(name)

    def key_for(self, episode: int) -> tuple:
        return self.KEY

    def city(self, key: tuple):
        return self.the_city

    def label(self, key: tuple) -> str:
        return self.name
