"""GTFS import: a feed's trip patterns as a route network (`--routes feed.zip`, `gtfs:PATH`).

`read_gtfs_network`: every distinct
trip pattern (a route's stop sequence; a pattern and its reverse are one bidirectional route)
becomes a route; each stop is matched to the nearest road node in the city's CRS, the
distances are reported, and a stop farther than `max_stop_distance_m` is an error naming it.
Stops matched to the same node one after the other are one stop; consecutive stops on
non-adjacent nodes are joined by the shortest road path (driven through, as for an existing
route file). With design rules (`network check`) the routes are held to K, L_min, L_max like a
routes JSON file of the same network (`design_constraints`).
The feed is read by `outputs.gtfs.read_feed` (stated limits, streams, errors with member and
line).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.errors import DataError, RouteError, TransitnetError
from transitnet.outputs.gtfs import (DEFAULT_MAX_STOP_DISTANCE_M, GTFS_PREFIX, FeedSource,
                                     read_feed)

def is_gtfs_source(routes: str) -> bool:
    """A `--routes` value that names a GTFS feed: `gtfs:PATH` or a `.zip` file."""
    s = str(routes)
    return s.startswith(GTFS_PREFIX) or s.lower().endswith(".zip")


def gtfs_path(routes: str) -> Path:
    s = str(routes)
    return Path(s[len(GTFS_PREFIX):] if s.startswith(GTFS_PREFIX) else s)


@dataclass
class TripPattern:
    """One distinct stop sequence of a feed's route, with the trips that run it."""

    route_id: str
    name: str
    stop_ids: tuple[str, ...]
    trip_ids: list[str]
    headways_s: list[int]
    both_directions: bool = False


REQUIRED = {"stops": ("stop_id", "stop_lat", "stop_lon"), "routes": ("route_id",),
            "trips": ("route_id", "trip_id"), "stop_times": ("trip_id", "stop_id", "stop_sequence")}
"""The tables and columns an import reads (frequencies.txt is optional)."""


def _source(feed) -> FeedSource:
    return getattr(feed, "transitnet_source", None) or FeedSource("GTFS feed")


def check_import_tables(feed) -> None:
    """Every table an import needs is there with rows and its columns, else one line saying
    which file is missing, empty or lacks what."""
    src = _source(feed)
    absent = [f"{t}.txt" for t in REQUIRED if t not in src.rows and t not in src.empty
              and getattr(feed, t) is None]
    if absent:
        raise DataError(f"the feed lacks {', '.join(absent)} (an import needs stops.txt, "
                        f"routes.txt, trips.txt and stop_times.txt)", file=src.path)
    for t, cols in REQUIRED.items():
        df = getattr(feed, t)
        if df is None:
            what = "is an empty file" if t in src.empty else "has a header but no rows"
            count = {"trips": "0 trips", "stop_times": "0 stop times", "stops": "0 stops",
                     "routes": "0 routes"}[t]
            raise DataError(f"{what} ({count}): nothing to import", file=src.place(t))
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise DataError(f"lacks the column {missing[0]} (header: "
                            f"{', '.join(map(str, df.columns))})", file=src.place(t), line=1)
        for c in cols:
            if c in ("stop_lat", "stop_lon"):  # needed of the stops routes use only (below)
                continue
            empty = df[c].isna() | (df[c].astype("string").str.strip() == "")
            if empty.any():
                raise DataError(f"{c} is empty", file=src.place(t),
                                line=int(empty[empty].index[0]) + 2)


def _line(df, i) -> int:
    return int(df.index[i]) + 2


def trip_patterns(feed) -> list[TripPattern]:
    """Every distinct (route, stop sequence) of the feed, a pattern and its reverse merged into
    one bidirectional pattern (the direction listed first), in the feed's route order. A trip
    naming a route routes.txt lacks, a stop time naming a trip trips.txt lacks, a stop_id
    listed twice and a trip with two stops at one stop_sequence are errors naming the line."""
    check_import_tables(feed)
    src = _source(feed)
    routes_t, trips_t, st = feed.routes, feed.trips, feed.stop_times
    for df, col, table in ((routes_t, "route_id", "routes"), (trips_t, "trip_id", "trips"),
                           (feed.stops, "stop_id", "stops")):
        ids = df[col].astype(str)
        dup = ids.duplicated()
        if dup.any():
            j = int(np.flatnonzero(dup.to_numpy())[0])
            first = int(np.flatnonzero((ids == ids.iloc[j]).to_numpy())[0])
            raise DataError(f"{col} {ids.iloc[j]!r} appears twice (also line "
                            f"{_line(df, first)})", file=src.place(table), line=_line(df, j),
                            value=ids.iloc[j])
    route_ids = set(routes_t["route_id"].astype(str))
    unknown = ~trips_t["route_id"].astype(str).isin(route_ids)
    if unknown.any():
        j = int(np.flatnonzero(unknown.to_numpy())[0])
        rid = str(trips_t["route_id"].iloc[j])
        raise DataError(f"trip {str(trips_t['trip_id'].iloc[j])!r} names route_id {rid!r}, which "
                        f"routes.txt lacks", file=src.place("trips"), line=_line(trips_t, j),
                        value=rid)
    trip_ids = set(trips_t["trip_id"].astype(str))
    unknown = ~st["trip_id"].astype(str).isin(trip_ids)
    if unknown.any():
        j = int(np.flatnonzero(unknown.to_numpy())[0])
        tid = str(st["trip_id"].iloc[j])
        raise DataError(f"names trip_id {tid!r}, which trips.txt lacks",
                        file=src.place("stop_times"), line=_line(st, j), value=tid)
    twice = st.assign(_t=st["trip_id"].astype(str)).duplicated(["_t", "stop_sequence"])
    if twice.any():
        j = int(np.flatnonzero(twice.to_numpy())[0])
        raise DataError(f"trip {str(st['trip_id'].iloc[j])!r} has two stops at stop_sequence "
                        f"{st['stop_sequence'].iloc[j]}", file=src.place("stop_times"),
                        line=_line(st, j))
    st = st.assign(stop_sequence=pd.to_numeric(st["stop_sequence"])).sort_values(
        ["trip_id", "stop_sequence"], kind="stable")
    seqs = st.groupby("trip_id", sort=False)["stop_id"].agg(lambda s: tuple(map(str, s)))
    heads: dict[str, list[int]] = {}
    fq = feed.frequencies
    if fq is not None and len(fq):
        for col in ("trip_id", "headway_secs"):
            if col not in fq.columns:
                raise DataError(f"lacks the column {col}", file=src.place("frequencies"), line=1)
        for j, (tid, h) in enumerate(zip(fq["trip_id"], fq["headway_secs"])):
            if pd.isna(h) or int(h) <= 0:
                raise DataError(f"headway_secs must be a whole number of seconds >= 1, got "
                                f"{'nothing' if pd.isna(h) else int(h)}",
                                file=src.place("frequencies"), line=_line(fq, j))
            heads.setdefault(str(tid), []).append(int(h))
    names = {}
    for _, r in routes_t.iterrows():
        short, long_ = r.get("route_short_name"), r.get("route_long_name")
        names[str(r["route_id"])] = str(short) if isinstance(short, str) and short.strip() \
            else str(long_) if isinstance(long_, str) and long_.strip() else str(r["route_id"])
    out: list[TripPattern] = []
    index: dict[tuple, TripPattern] = {}
    order = {rid: i for i, rid in enumerate(names)}
    trips = trips_t.assign(_o=trips_t["route_id"].astype(str).map(order)).sort_values(
        "_o", kind="stable")
    for _, t in trips.iterrows():
        tid, rid = str(t["trip_id"]), str(t["route_id"])
        seq = seqs.get(tid)
        if seq is None:
            continue  # a trip without stop times serves nobody
        key, rkey = (rid, seq), (rid, seq[::-1])
        if key in index or rkey in index:
            p = index.get(key) or index[rkey]
            p.trip_ids.append(tid)
            p.headways_s += heads.get(tid, [])
            if key not in index:  # the reverse of a pattern seen before
                p.both_directions = True
            continue
        p = TripPattern(rid, names.get(rid, rid), seq, [tid], list(heads.get(tid, [])))
        index[key] = p
        out.append(p)
    by_route: dict[str, list[TripPattern]] = {}
    for p in out:
        by_route.setdefault(p.route_id, []).append(p)
    for ps in by_route.values():  # several patterns of one route: number them
        if len(ps) > 1:
            for j, p in enumerate(ps):
                p.name = f"{p.name} ({j + 1})"
    return out


@dataclass
class StopMatch:
    """The road node a feed's stop was matched to, and how far it is."""

    stop_id: str
    node: int
    distance_m: float


@dataclass
class ImportReport:
    path: str
    patterns: int
    matches: dict[str, StopMatch]

    def line(self, city) -> str:
        d = np.array([m.distance_m for m in self.matches.values()])
        far = max(self.matches.values(), key=lambda m: m.distance_m)
        return (f"GTFS {self.path}: {self.patterns} trip pattern(s) → routes; "
                f"{len(self.matches)} stops matched to the nearest road node (distance mean "
                f"{d.mean():.1f} m, max {far.distance_m:.1f} m at stop {far.stop_id} → node "
                f"{city.node_ids[far.node]})")


def read_gtfs_network(path, city, *, crs: str | None = None,
                      max_stop_distance_m: float = DEFAULT_MAX_STOP_DISTANCE_M,
                      constraints=None):
    """A GTFS feed as a `RouteNetwork` on `city` (stop sequences, like an existing-routes
    file) and its `ImportReport`. With `constraints` (DesignConstraints) the network is held to
    K, L_min, L_max as a routes JSON file is. Errors name the feed, the member, the line, the
    stop or the route."""
    from scipy.spatial import cKDTree

    from transitnet.data.loaders import check_stop_sequence, expand_stop_sequence
    from transitnet.network.routes import Route, RouteNetwork
    from transitnet.outputs.geo import city_crs, from_lonlat

    path = Path(path)
    crs = city_crs(city, crs)
    feed = read_feed(path)
    src = feed.transitnet_source
    patterns = trip_patterns(feed)
    if not patterns:
        raise DataError("no trip of trips.txt has stop times in stop_times.txt: nothing to "
                        "import", file=str(path))
    st = feed.stop_times
    stops = feed.stops.assign(stop_id=feed.stops["stop_id"].astype(str),
                              _line=feed.stops.index + 2).set_index("stop_id")
    used = sorted({s for p in patterns for s in p.stop_ids})
    missing = [s for s in used if s not in stops.index]
    if missing:
        j = int(np.flatnonzero((st["stop_id"].astype(str) == missing[0]).to_numpy())[0])
        raise DataError(f"names stop_id {missing[0]!r}, which stops.txt lacks",
                        file=src.place("stop_times"), line=_line(st, j), value=missing[0])
    lat = pd.to_numeric(stops.loc[used, "stop_lat"], errors="coerce").to_numpy(float)
    lon = pd.to_numeric(stops.loc[used, "stop_lon"], errors="coerce").to_numpy(float)
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    if bad.any():
        s = used[int(np.flatnonzero(bad)[0])]
        row = stops.loc[s]
        shown = ["empty" if pd.isna(row[k]) else f"{row[k]:g}" for k in ("stop_lat", "stop_lon")]
        raise DataError(f"stop {s!r} has no valid position (stop_lat {shown[0]}, stop_lon "
                        f"{shown[1]}; latitude -90..90, longitude -180..180)",
                        file=src.place("stops"), line=int(row["_line"]), value=s)
    xy = from_lonlat(np.column_stack([lon, lat]), crs)
    dist, node = cKDTree(np.asarray(city.xy, dtype=float)).query(xy)
    matches = {s: StopMatch(s, int(n), float(d)) for s, n, d in zip(used, node, dist)}
    far = [m for m in matches.values() if m.distance_m > max_stop_distance_m]
    if far:
        m = max(far, key=lambda m: m.distance_m)
        raise DataError(f"stop {m.stop_id!r} is {m.distance_m:.0f} m from the nearest road node "
                        f"of {city.name} (node {city.node_ids[m.node]}); the limit is "
                        f"{max_stop_distance_m:g} m (wrong city or CRS?)", file=str(path),
                        value=m.stop_id)
    routes, lines = [], []
    route_line = {str(r): _line(feed.routes, j) for j, r in enumerate(feed.routes["route_id"])}
    for p in patterns:
        nodes = [matches[s].node for s in p.stop_ids]
        nodes = [v for j, v in enumerate(nodes) if j == 0 or v != nodes[j - 1]]
        where = f"{src.place('routes')}, line {route_line[p.route_id]}"
        check_stop_sequence(city, p.name, nodes, where, None)
        try:
            walk, mask = expand_stop_sequence(city, nodes)
        except ValueError as exc:
            raise DataError(f"route {p.name!r}: {exc}", file=where) from None
        routes.append(Route(walk, p.name, stops=mask))
        lines.append(where)
    net = RouteNetwork(city, routes)
    try:
        net.validate(constraints)
    except RouteError as exc:  # as for a routes file: the route's line, else the feed
        where = lines[exc.route] if exc.route is not None else str(path)
        raise RouteError(f"{where}: {exc}", route=exc.route) from None
    except TransitnetError as exc:
        raise DataError(str(exc), file=str(path)) from None
    return net, ImportReport(str(path), len(patterns), matches)
