"""GTFS export of a route network with its frequencies, and GTFS import as a route network.

**Export** (`export_gtfs`, `transitnet export gtfs`): one feed with `agency.txt`, `stops.txt`
(every stop node, lat/lon from the city's CRS, `transitnet.outputs.geo`), `routes.txt`
(route_type 3, bus; colours as six hex digits without '#', which some consumers require),
`trips.txt` (one template trip per route and direction), `stop_times.txt` (offsets from the
template's start: the free-flow link times of the road walk plus the dwell at every stop — the
one-way time `RouteNetwork.route_times` and the fleet's cycle use), `frequencies.txt` (one
row per trip over the simulated service window [start, start + H): headway_secs =
3600 / f of the frequency rule the simulation uses, `network.frequencies.budget_frequencies`:
the max-load rule, then the fleet budget when one is given; `exact_times` 0),
`calendar.txt` (weekdays), `shapes.txt` (the road walk the bus drives, the gap nodes of an
existing route included, with shape_dist_traveled in metres) and `feed_info.txt`.

Why not `make-gtfs`: it builds trips from a service window's frequency by expanding them into
one trip per departure and times them from one average speed along the shape; it cannot write
`frequencies.txt` nor per-link times with a dwell. The tables here are a few DataFrames; the
feed is written as a zip by hand (deterministic bytes, atomic) and read and checked with
**gtfs-kit** (`gtfs_kit.read_feed`, `gtfs_kit.validate`; version 9, the last with a
validator).

**Import** (`read_gtfs_network`, `--routes feed.zip` or `--routes gtfs:PATH`): every distinct
trip pattern (a route's stop sequence; a pattern and its reverse are one bidirectional route)
becomes a route; each stop is matched to the nearest road node in the city's CRS, the
distances are reported, and a stop farther than `max_stop_distance_m` is an error naming it.
Stops matched to the same node one after the other are one stop; consecutive stops on
non-adjacent nodes are joined by the shortest road path (driven through, as for an existing
route file).
"""

from __future__ import annotations

import datetime as dt
import io
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.atomic import atomic_path
from transitnet.errors import DataError, TransitnetError

DEFAULT_SERVICE_START = "07:00:00"
"""Clock time of the simulation's t = 0 in the feed (the peak the demand describes)."""
DEFAULT_AGENCY_URL = "https://pypi.org/project/transitnet/"
DEFAULT_MAX_STOP_DISTANCE_M = 400.0
"""Import: a stop farther than this from every road node is an error (a quarter mile, the
usual walking catchment of a bus stop, rounded up)."""
GTFS_PREFIX = "gtfs:"


# ----------------------------------------------------------------------------------------------
# export
# ----------------------------------------------------------------------------------------------
def parse_clock(text: str, *, option: str = "--service-start") -> int:
    """'HH:MM:SS' → seconds after midnight."""
    parts = str(text).split(":")
    try:
        h, m, s = (int(p) for p in parts)
    except ValueError:
        h = m = s = -1
    if len(parts) != 3 or not (0 <= h < 48 and 0 <= m < 60 and 0 <= s < 60):
        raise TransitnetError(f"{option} must be a time HH:MM:SS, got {text!r}")
    return h * 3600 + m * 60 + s


def clock(seconds: float) -> str:
    """Seconds after midnight → GTFS time 'HH:MM:SS' (hours may pass 24)."""
    t = int(round(float(seconds)))
    return f"{t // 3600:02d}:{t % 3600 // 60:02d}:{t % 60:02d}"


def parse_date(text: str, *, option: str = "--start-date") -> dt.date:
    try:
        return dt.datetime.strptime(str(text), "%Y%m%d").date()
    except ValueError:
        raise TransitnetError(f"{option} must be a date YYYYMMDD, got {text!r}") from None


def route_colours(n: int) -> list[tuple[str, str]]:
    """(route_color, route_text_color) per route: matplotlib's tab20, as the PNG maps use, in
    six hex digits without '#'; black text on light colours, white on dark ones."""
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    out = []
    for k in range(n):
        r, g, b, _ = cmap(k % 20)
        lum = 0.299 * r + 0.587 * g + 0.114 * b
        out.append((f"{round(r * 255):02X}{round(g * 255):02X}{round(b * 255):02X}",
                    "000000" if lum > 0.6 else "FFFFFF"))
    return out


@dataclass
class FeedSummary:
    """What `export_gtfs` wrote, for the command's report and the tests."""

    path: str
    routes: int
    stops: int
    trips: int
    headways_s: list[int]
    vehicles: list[int]
    fleet_size: int
    budget_bound: bool
    service_window: tuple[str, str]
    problems: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def errors(self) -> pd.DataFrame:
        p = self.problems
        return p[p["type"] == "error"] if len(p) else p

    @property
    def warnings(self) -> pd.DataFrame:
        p = self.problems
        return p[p["type"] == "warning"] if len(p) else p


def feed_tables(city, network, *, alpha: float, service=None, crs: str | None = None,
                service_start: str = DEFAULT_SERVICE_START, start_date: str | None = None,
                days: int = 365, agency_name: str | None = None,
                agency_url: str = DEFAULT_AGENCY_URL, timezone: str | None = None,
                freq_result=None) -> dict[str, pd.DataFrame]:
    """The GTFS tables of `network` on `city` at modal split `alpha` (see the module doc).

    `service` is the `ServiceSettings` (a `SimConfig` works) whose frequency rule, dwell,
    horizon and fleet budget the feed describes; `crs` overrides the city's."""
    from transitnet.network.frequencies import budget_frequencies
    from transitnet.network.service import DEFAULT_SERVICE
    from transitnet.outputs.geo import check_crs_fits, city_crs

    service = service or DEFAULT_SERVICE
    crs = city_crs(city, crs)
    lonlat = check_crs_fits(city, crs)
    t0 = parse_clock(service_start)
    first = parse_date(start_date) if start_date else dt.datetime.now(dt.timezone.utc).date()
    last = first + dt.timedelta(days=int(days) - 1)
    fr = freq_result or budget_frequencies(city, network, alpha, service=service)
    ids = city.node_ids
    tz = timezone or getattr(city, "timezone", None) or "Etc/UTC"

    agency = pd.DataFrame([{"agency_id": "transitnet", "agency_name":
                            agency_name or f"transitnet design for {city.name}",
                            "agency_url": agency_url, "agency_timezone": tz,
                            "agency_lang": "en"}])
    stop_nodes = sorted({v for r in network.routes for v in r.stop_nodes})
    stops = pd.DataFrame({"stop_id": [ids[v] for v in stop_nodes],
                          "stop_name": [f"node {ids[v]}" for v in stop_nodes],
                          "stop_lat": [round(float(lonlat[v, 1]), 7) for v in stop_nodes],
                          "stop_lon": [round(float(lonlat[v, 0]), 7) for v in stop_nodes],
                          "location_type": 0})
    colours = route_colours(network.n_routes)
    lengths = network.route_lengths_m()
    routes, trips, stop_times, shapes, freqs = [], [], [], [], []
    end = clock(t0 + service.horizon_s)
    lt, ll = city.link_time, city.link_length
    for k, r in enumerate(network.routes):
        rid = f"route_{k + 1}"
        name = r.name or f"route {k + 1}"
        f = float(fr.freq[k])
        headway = max(int(round(3600.0 / f)), 1)
        routes.append({"route_id": rid, "agency_id": "transitnet", "route_short_name": name,
                       "route_long_name": f"{ids[r.stop_nodes[0]]} – {ids[r.stop_nodes[-1]]}",
                       "route_desc": f"{r.n_stops} stops, {lengths[k] / 1000:.2f} km; "
                                     f"{f:g} buses/h per direction, {int(fr.vehicles[k])} "
                                     f"vehicles (α = {alpha:g})",
                       "route_type": 3, "route_color": colours[k][0],
                       "route_text_color": colours[k][1]})
        links = network.route_links[k]
        for d in (0, 1):
            nodes = list(r.nodes) if d == 0 else list(r.nodes)[::-1]
            mask = list(r.stop_mask) if d == 0 else list(r.stop_mask)[::-1]
            seg = links if d == 0 else links[::-1]
            tid = f"{rid}_{d}"
            trips.append({"route_id": rid, "service_id": "weekday", "trip_id": tid,
                          "trip_headsign": f"node {ids[nodes[-1]]}", "direction_id": d,
                          "shape_id": tid})
            # cumulative free-flow time and distance at every position of the walk
            cum_t = np.concatenate([[0.0], np.cumsum(lt[seg])])
            cum_d = np.concatenate([[0.0], np.cumsum(ll[seg])])
            dwell, seq = 0.0, 0
            for p, (v, is_stop) in enumerate(zip(nodes, mask)):
                shapes.append({"shape_id": tid, "shape_pt_lat": round(float(lonlat[v, 1]), 7),
                               "shape_pt_lon": round(float(lonlat[v, 0]), 7),
                               "shape_pt_sequence": p + 1,
                               "shape_dist_traveled": round(float(cum_d[p]), 1)})
                if not is_stop:
                    continue
                arrive = cum_t[p] + dwell
                if seq > 0:  # the dwell at the first stop is the layover before departure
                    dwell += service.dwell_s
                seq += 1
                stop_times.append({"trip_id": tid, "arrival_time": clock(t0 + arrive),
                                   "departure_time": clock(t0 + cum_t[p] + dwell),
                                   "stop_id": ids[v], "stop_sequence": seq,
                                   "shape_dist_traveled": round(float(cum_d[p]), 1)})
            freqs.append({"trip_id": tid, "start_time": clock(t0), "end_time": end,
                          "headway_secs": headway, "exact_times": 0})
    day = dict(monday=1, tuesday=1, wednesday=1, thursday=1, friday=1, saturday=0, sunday=0)
    calendar = pd.DataFrame([{"service_id": "weekday", **day,
                              "start_date": first.strftime("%Y%m%d"),
                              "end_date": last.strftime("%Y%m%d")}])
    from transitnet import __version__

    feed_info = pd.DataFrame([{"feed_publisher_name": "transitnet",
                               "feed_publisher_url": agency_url, "feed_lang": "en",
                               "feed_start_date": first.strftime("%Y%m%d"),
                               "feed_end_date": last.strftime("%Y%m%d"),
                               "feed_version": f"transitnet {__version__}, {city.name}, "
                                               f"alpha {alpha:g}"
                                               + (f", fleet budget {service.fleet_budget}"
                                                  if service.fleet_budget else "")}])
    return {"agency": agency, "stops": stops, "routes": pd.DataFrame(routes),
            "trips": pd.DataFrame(trips), "stop_times": pd.DataFrame(stop_times),
            "frequencies": pd.DataFrame(freqs), "calendar": calendar,
            "shapes": pd.DataFrame(shapes), "feed_info": feed_info}


def write_feed_zip(tables: dict[str, pd.DataFrame], path) -> None:
    """The tables as `<name>.txt` CSV members of a zip, atomically, with fixed timestamps (the
    same network gives the same bytes)."""
    path = Path(path)
    with atomic_path(path, make_parents=False) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, df in tables.items():
                info = zipfile.ZipInfo(f"{name}.txt", date_time=(2020, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                buf = io.StringIO()
                df.to_csv(buf, index=False, lineterminator="\n")
                zf.writestr(info, buf.getvalue())


def read_feed(path):
    """The feed at `path` (a zip or a folder) as a gtfs-kit Feed; a file that is no feed is a
    one-line error naming it."""
    import gtfs_kit

    path = Path(path)
    if not path.exists():
        raise DataError("GTFS feed not found", file=str(path))
    try:
        return gtfs_kit.read_feed(path, dist_units="m")
    except (zipfile.BadZipFile, shutil.ReadError, ValueError, KeyError,
            pd.errors.ParserError) as exc:
        raise DataError(f"not a readable GTFS feed ({' '.join(str(exc).split()) or type(exc).__name__})",
                        file=str(path)) from None


def validate_feed(path) -> pd.DataFrame:
    """gtfs-kit's validator on the feed at `path`: a DataFrame of problems (type 'error' or
    'warning', message, table, rows); empty when the feed is clean."""
    import gtfs_kit

    return gtfs_kit.validate(read_feed(path), as_df=True, include_warnings=True)


def export_gtfs(city, network, path, *, alpha: float, service=None, crs: str | None = None,
                **options) -> FeedSummary:
    """Write the feed of `network` to `path` (zip) and check it with gtfs-kit."""
    from transitnet.network.frequencies import budget_frequencies
    from transitnet.network.service import DEFAULT_SERVICE

    service = service or DEFAULT_SERVICE
    fr = budget_frequencies(city, network, alpha, service=service)
    tables = feed_tables(city, network, alpha=alpha, service=service, crs=crs, freq_result=fr,
                         **options)
    write_feed_zip(tables, path)
    f = tables["frequencies"]
    return FeedSummary(path=str(path), routes=len(tables["routes"]), stops=len(tables["stops"]),
                       trips=len(tables["trips"]),
                       headways_s=[int(h) for h in f["headway_secs"].iloc[::2]],
                       vehicles=[int(v) for v in fr.vehicles],
                       fleet_size=int(np.sum(fr.vehicles)), budget_bound=fr.budget_bound,
                       service_window=(str(f["start_time"].iloc[0]), str(f["end_time"].iloc[0])),
                       problems=validate_feed(path))


# ----------------------------------------------------------------------------------------------
# import
# ----------------------------------------------------------------------------------------------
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


def trip_patterns(feed) -> list[TripPattern]:
    """Every distinct (route, stop sequence) of the feed, a pattern and its reverse merged into
    one bidirectional pattern (the direction listed first), in the feed's route order."""
    st = feed.stop_times
    if st is None or feed.trips is None or feed.routes is None or feed.stops is None:
        raise DataError("the feed needs stops.txt, routes.txt, trips.txt and stop_times.txt")
    st = st.assign(stop_sequence=pd.to_numeric(st["stop_sequence"])).sort_values(
        ["trip_id", "stop_sequence"], kind="stable")
    seqs = st.groupby("trip_id", sort=False)["stop_id"].agg(lambda s: tuple(map(str, s)))
    heads: dict[str, list[int]] = {}
    if feed.frequencies is not None and len(feed.frequencies):
        for tid, h in zip(feed.frequencies["trip_id"], feed.frequencies["headway_secs"]):
            heads.setdefault(str(tid), []).append(int(h))
    names = {}
    for _, r in feed.routes.iterrows():
        short, long_ = r.get("route_short_name"), r.get("route_long_name")
        names[str(r["route_id"])] = str(short) if isinstance(short, str) and short.strip() \
            else str(long_)
    out: list[TripPattern] = []
    index: dict[tuple, TripPattern] = {}
    order = {rid: i for i, rid in enumerate(names)}
    trips = feed.trips.assign(_o=feed.trips["route_id"].astype(str).map(order)).sort_values(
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
                      max_stop_distance_m: float = DEFAULT_MAX_STOP_DISTANCE_M):
    """A GTFS feed as a `RouteNetwork` on `city` (stop sequences, like an existing-routes
    file) and its `ImportReport`. Errors name the feed, the stop or the route."""
    from scipy.spatial import cKDTree

    from transitnet.data.loaders import check_stop_sequence, expand_stop_sequence
    from transitnet.network.routes import Route, RouteNetwork
    from transitnet.outputs.geo import city_crs, from_lonlat

    path = Path(path)
    crs = city_crs(city, crs)
    feed = read_feed(path)
    patterns = trip_patterns(feed)
    if not patterns:
        raise DataError("no trips with stop times: nothing to import", file=str(path))
    stops = feed.stops.assign(stop_id=feed.stops["stop_id"].astype(str)).set_index("stop_id")
    used = sorted({s for p in patterns for s in p.stop_ids})
    missing = [s for s in used if s not in stops.index]
    if missing:
        raise DataError(f"stop_times.txt names stop {missing[0]!r}, which stops.txt lacks",
                        file=str(path), value=missing[0])
    lat = pd.to_numeric(stops.loc[used, "stop_lat"], errors="coerce").to_numpy(float)
    lon = pd.to_numeric(stops.loc[used, "stop_lon"], errors="coerce").to_numpy(float)
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    if bad.any():
        s = used[int(np.flatnonzero(bad)[0])]
        raise DataError(f"stop {s!r} has no valid stop_lat/stop_lon", file=str(path), value=s)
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
    routes = []
    for p in patterns:
        nodes = [matches[s].node for s in p.stop_ids]
        nodes = [v for j, v in enumerate(nodes) if j == 0 or v != nodes[j - 1]]
        check_stop_sequence(city, p.name, nodes, path, None)
        try:
            walk, mask = expand_stop_sequence(city, nodes)
        except ValueError as exc:
            raise DataError(f"route {p.name!r}: {exc}", file=str(path)) from None
        routes.append(Route(walk, p.name, stops=mask))
    net = RouteNetwork(city, routes)
    try:
        net.validate(None)
    except TransitnetError as exc:
        raise DataError(str(exc), file=str(path)) from None
    return net, ImportReport(str(path), len(patterns), matches)
