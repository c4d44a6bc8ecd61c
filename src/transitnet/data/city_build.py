"""A city folder from what a planner has: an OSM extract, the agency's GTFS feed, zone data
(`transitnet city build`).

- **Road graph**: `data.osm.road_graph` (design nodes ≈ `--node-spacing` apart, metres in UTM).
- **Existing routes** (`--gtfs`): the feed's routes of the chosen modes (bus: route_type 3 and
  the extended 7xx types; rail and metro are counted and left out), per route and direction the
  stop pattern with the most departures in the peak (07:00–09:00; then the most trips; one
  pattern when it runs both ways), its stops matched to the nearest design node within
  `max_stop_distance_m` (stops outside the study area or farther are cut: a route is kept as its
  part inside, consecutive repeats merged; with fewer than two stops inside it is dropped, with
  the reason); the peak headway from frequencies.txt (07:00–09:00) or from the departures in
  stop_times.txt. The transit centre is the node with the most departures.
- **Demand** (`--od`): an OD file of points or zone ids with trips; else (`--zones`): points or
  polygons with `population` (and `jobs`) in any file GeoPandas reads, or a CSV with lon/lat
  columns; points go to the nearest design node (dropped, with a count, when farther than 2 ×
  the node spacing), polygons are shared by the nodes inside them; then the gravity model
  (`data.gravity`) on free-flow car times, scaled to `--peak-trips` (default:
  `PEAK_SHARE_OF_POPULATION` of the population), rounded to whole trips by the largest-remainder
  rule (deterministic).
- **Constraints**: from the matched bus routes (their number, the range of their road paths'
  lengths in nodes: a designed route is such a path) when there are any, else the size rule; the
  options override.

`build_city` returns the `City` and a report; the command writes it with `write_city_folder` (a
temporary folder moved into place: a failed build leaves nothing behind).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from transitnet.data.city import City, DesignConstraints, ExistingRoute
from transitnet.data.gravity import PEAK_SHARE_OF_POPULATION, default_mean_trip_s, gravity_demand
from transitnet.data.gtfs_feed import DEFAULT_MAX_STOP_DISTANCE_M
from transitnet.data.loaders import numeric_column, read_csv_table, require_file
from transitnet.data.osm import DEFAULT_NODE_SPACING_M, road_graph
from transitnet.errors import DataError, TransitnetError

BUS_TYPES = {3} | set(range(700, 800))
MODES = {"bus": BUS_TYPES, "tram": {0, 900}, "metro": {1, 401, 402}, "rail": {2, 100, 101, 102,
                                                                               106, 109},
         "ferry": {4, 1200}, "trolleybus": {11, 800}}
PEAK = (7 * 3600, 9 * 3600)


@dataclass
class BuildReport:
    road: dict = field(default_factory=dict)
    routes_kept: list = field(default_factory=list)  # (name, stops inside, stops cut, headway)
    routes_dropped: list = field(default_factory=list)  # (name, reason)
    routes_other_modes: int = 0
    zones_used: int = 0
    zones_dropped: int = 0
    population: float = 0.0
    jobs: float = 0.0
    peak_trips: float = 0.0
    beta_per_s: float = 0.0
    timezone: str | None = None  # the feed's agency_timezone

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _largest_remainder(expected: np.ndarray, total: int) -> np.ndarray:
    flat = expected.ravel()
    floor = np.floor(flat)
    rest = int(total - floor.sum())
    if rest > 0:
        order = np.argsort(-(flat - floor), kind="stable")[:rest]
        floor[order] += 1
    return floor.reshape(expected.shape)


def _columns(df) -> dict[str, str]:
    """Lower-case name -> the file's column name (zone and OD columns are matched in any case)."""
    return {str(c).strip().lower(): c for c in df.columns}


def _lonlat_to(crs: str, lon, lat):
    from pyproj import Transformer

    return Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)


def read_zones(path, crs: str):
    """(x, y, population, jobs or None, polygons or None, ids or None) of a zones file, in `crs`.

    A CSV is read by the loaders' checked reader (an empty, unparsable or non-UTF-8 file, and a
    cell that is not a finite number, are one error naming the file and line); any other format
    by GeoPandas (a bad population value names the feature)."""
    path = Path(path)
    require_file(path)
    polygons = None
    if path.suffix.lower() == ".csv":
        df, _ = read_csv_table(path, [])
        cols = _columns(df)

        def number(key):
            return numeric_column(df, cols[key], path, key)

        if "lon" in cols and "lat" in cols:
            x, y = _lonlat_to(crs, number("lon"), number("lat"))
        elif "x" in cols and "y" in cols:
            x, y = number("x"), number("y")
        else:
            raise DataError("a zones CSV needs lon/lat (or x/y) columns", file=str(path))
    else:
        import geopandas as gpd

        try:
            gdf = gpd.read_file(path)
        except Exception as exc:  # noqa: BLE001 - GDAL's errors are of many kinds
            raise DataError(f"not a file GeoPandas reads: {str(exc)[:160]}", file=str(path)) \
                from None
        if gdf.crs is None:
            gdf = gdf.set_crs("EPSG:4326")
        df = gdf.to_crs(crs)
        cols = _columns(df)
        pts = df.geometry.representative_point()
        x, y = pts.x.to_numpy(), pts.y.to_numpy()
        if not (df.geometry.geom_type == "Point").all():
            polygons = df.geometry

        def number(key):
            import pandas as pd

            vals = pd.to_numeric(df[cols[key]], errors="coerce").to_numpy(float)
            bad = ~np.isfinite(vals)
            if bad.any():
                k = int(np.argmax(bad))
                raise DataError(f"feature {k + 1}: {key} is not a finite number: "
                                f"{str(df[cols[key]].iloc[k])[:40]!r}", file=str(path))
            return vals

    if "population" not in cols:
        raise DataError("zones need a population column", file=str(path))
    pop = number("population")
    jobs = number("jobs") if "jobs" in cols else None
    if (pop < 0).any() or (jobs is not None and (jobs < 0).any()):
        raise DataError("population and jobs must not be negative", file=str(path))
    ids = [str(v).strip() for v in df[cols["id"]]] if "id" in cols else None
    return np.asarray(x), np.asarray(y), pop, jobs, polygons, ids


def zone_nodes_of(xy_nodes, zones) -> dict:
    """Zone id -> the design node nearest the zone's (representative) point."""
    from scipy.spatial import cKDTree

    x, y, *_rest, ids = zones
    if ids is None:
        return {}
    _, i = cKDTree(xy_nodes).query(np.column_stack([x, y]))
    return {z: int(j) for z, j in zip(ids, i)}


def zone_weights(xy_nodes: np.ndarray, zones, spacing: float, report: BuildReport):
    """Population and jobs per design node."""
    from scipy.spatial import cKDTree

    x, y, pop, jobs, polygons, _ids = zones
    n = len(xy_nodes)
    p_node, j_node = np.zeros(n), np.zeros(n)
    tree = cKDTree(xy_nodes)
    if polygons is not None:
        from shapely import points

        node_pts = points(xy_nodes)
    used = 0
    for k in range(len(x)):
        inside = None
        if polygons is not None and polygons.iloc[k].geom_type != "Point":
            inside = np.flatnonzero(polygons.iloc[k].contains(node_pts))
        if inside is None or len(inside) == 0:
            d, i = tree.query((x[k], y[k]))
            if d > 2 * spacing:
                continue
            inside = np.array([i])
        used += 1
        p_node[inside] += pop[k] / len(inside)
        if jobs is not None:
            j_node[inside] += jobs[k] / len(inside)
    report.zones_used, report.zones_dropped = used, len(x) - used
    if used == 0 or p_node.sum() <= 0:
        raise DataError("no zone with population lies on the road graph (all farther than "
                        f"{2 * spacing:.0f} m from a design node)")
    return p_node, (j_node if jobs is not None and j_node.sum() > 0 else p_node.copy())


def od_demand(path, xy_nodes, crs, spacing: float, zone_nodes: dict | None,
              report: BuildReport) -> np.ndarray:
    """(n, n) trips per hour from an OD file: a CSV with `orig_lon, orig_lat, dest_lon,
    dest_lat, trips` (points to their nearest nodes; farther than 2 × the spacing: dropped,
    counted) or `orig, dest, trips` naming zone ids of the `--zones` file (its `id` column)."""
    from scipy.spatial import cKDTree

    path = Path(path)
    df, _ = read_csv_table(path, [])  # one error for a missing, empty or unparsable file
    cols = _columns(df)
    if "trips" not in cols:
        raise DataError("an OD file needs a trips column", file=str(path))
    trips = numeric_column(df, cols["trips"], path, "trips")
    if (trips < 0).any():
        j = int(np.argmax(trips < 0))
        raise DataError(f"trips must be a number >= 0, got {trips[j]:g}", file=str(path),
                        line=int(df.index[j]) + 2)
    n = len(xy_nodes)
    demand = np.zeros((n, n))
    if {"orig_lon", "orig_lat", "dest_lon", "dest_lat"} <= set(cols):
        tree = cKDTree(xy_nodes)
        ends = []
        for a in ("orig", "dest"):
            x, y = _lonlat_to(crs, numeric_column(df, cols[f"{a}_lon"], path, f"{a}_lon"),
                              numeric_column(df, cols[f"{a}_lat"], path, f"{a}_lat"))
            d, i = tree.query(np.column_stack([x, y]))
            ends.append((d, i))
        ok = (ends[0][0] <= 2 * spacing) & (ends[1][0] <= 2 * spacing)
        np.add.at(demand, (ends[0][1][ok], ends[1][1][ok]), trips[ok])
        report.zones_used, report.zones_dropped = int(ok.sum()), int((~ok).sum())
    elif {"orig", "dest"} <= set(cols):
        if zone_nodes is None:
            raise DataError("an OD file of zone ids (orig, dest) needs --zones with an id column",
                            file=str(path))
        for j, (o, d, t) in enumerate(zip(df[cols["orig"]], df[cols["dest"]], trips)):
            o, d = str(o).strip(), str(d).strip()
            for z in (o, d):
                if z not in zone_nodes:
                    raise DataError(f"unknown zone {z[:40]!r} (not in the --zones file's ids)",
                                    file=str(path), line=int(df.index[j]) + 2, value=z)
            demand[zone_nodes[o], zone_nodes[d]] += t
        report.zones_used = len(df)
    else:
        raise DataError("an OD file needs orig_lon, orig_lat, dest_lon, dest_lat or orig, dest "
                        "columns", file=str(path))
    np.fill_diagonal(demand, 0.0)
    if demand.sum() <= 0:
        raise DataError("no OD trip lies on the road graph", file=str(path))
    return demand


def gtfs_routes(path, xy_nodes, crs, *, modes=("bus",), max_stop_distance_m=None,
                report: BuildReport):
    """(ExistingRoute-like tuples (name, node stops, headway_s), departures per node)."""
    from pyproj import Transformer
    from scipy.spatial import cKDTree

    from transitnet.data.gtfs_feed import read_feed, trip_patterns

    limit = DEFAULT_MAX_STOP_DISTANCE_M if max_stop_distance_m is None else max_stop_distance_m
    feed = read_feed(path)
    agency = feed.agency
    report.timezone = (str(agency["agency_timezone"].iloc[0]) if agency is not None and
                       "agency_timezone" in agency.columns and len(agency) else None)
    patterns = trip_patterns(feed)
    wanted = set().union(*(MODES[m] for m in modes))
    rtype = {str(r): int(t) for r, t in zip(feed.routes["route_id"], feed.routes["route_type"])}
    direction = {}
    if "direction_id" in feed.trips.columns:
        direction = {str(t): d for t, d in zip(feed.trips["trip_id"], feed.trips["direction_id"])}
    stops = feed.stops.set_index(feed.stops["stop_id"].astype(str))
    sx, sy = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(
        stops["stop_lon"].to_numpy(float), stops["stop_lat"].to_numpy(float))
    dist, nearest = cKDTree(xy_nodes).query(np.column_stack([sx, sy]))
    stop_node = {sid: (int(j), float(d)) for sid, j, d in zip(stops.index, nearest, dist)}
    by_route: dict = {}
    other_routes = set()
    for p in patterns:
        if rtype.get(p.route_id) not in wanted:
            other_routes.add(p.route_id)
            continue
        by_route.setdefault(p.route_id, []).append(p)
    report.routes_other_modes = len(other_routes)
    out, departures = [], np.zeros(len(xy_nodes))
    for rid, ps in by_route.items():
        best: dict = {}
        score = {id(p): (_peak_departures(feed, p), len(p.trip_ids)) for p in ps}
        for p in ps:  # the pattern that carries the most trips in the peak (then in the day)
            d = direction.get(p.trip_ids[0], 0)
            if d not in best or score[id(p)] > score[id(best[d])]:
                best[d] = p
        chosen = [best[d] for d in sorted(best, key=str)]
        if len(chosen) > 1 and chosen[0].both_directions:
            chosen = chosen[:1]
        for p in chosen:
            nodes, cut = [], 0
            for sid in p.stop_ids:
                j, d = stop_node.get(sid, (None, np.inf))
                if j is None or d > limit:
                    cut += 1
                    continue
                if not nodes or nodes[-1] != j:
                    nodes.append(j)
            name = p.name
            if len(set(nodes)) < 2:
                report.routes_dropped.append((name, f"{len(set(nodes))} stop(s) within "
                                              f"{limit:.0f} m of the road graph"))
                continue
            head = _peak_headway(feed, p)
            out.append((name, nodes, head))
            report.routes_kept.append((name, len(nodes), cut, head))
            per_h = 3600.0 / head if head else len(p.trip_ids)
            for j in set(nodes):
                departures[j] += per_h
    if not out:
        why = ("no route of the modes " + ", ".join(modes) if not by_route
               else "no route with two stops inside the road graph")
        raise DataError(f"GTFS feed: {why}", file=str(path))
    return out, departures


def _frequency_rows(feed, pattern):
    """(start s, end s, headway s) of the pattern's frequencies.txt rows; None without any."""
    fq = feed.frequencies
    if fq is not None and len(fq):
        rows = fq[fq["trip_id"].astype(str).isin(pattern.trip_ids)]
        if len(rows):
            return [(_secs(s), _secs(e), int(h)) for s, e, h in
                    zip(rows["start_time"], rows["end_time"], rows["headway_secs"])]
    return None


def _first_departures_in_peak(feed, pattern) -> list[float]:
    """Departure times (s) in 07:00–09:00 of the pattern's trips at their first stop."""
    st = feed.stop_times
    first = st[st["trip_id"].astype(str).isin(pattern.trip_ids)].sort_values("stop_sequence") \
        .groupby("trip_id").head(1)
    return sorted(t for t in map(_secs, first["departure_time"]) if PEAK[0] <= t < PEAK[1])


def _peak_departures(feed, pattern) -> float:
    """Departures of the pattern in 07:00–09:00: frequencies.txt rows (overlap / headway),
    else its trips whose first stop departs then."""
    rows = _frequency_rows(feed, pattern)
    if rows is not None:
        return float(sum(max(0.0, min(e, PEAK[1]) - max(s, PEAK[0])) / h for s, e, h in rows))
    return float(len(_first_departures_in_peak(feed, pattern)))


def _peak_headway(feed, pattern) -> float | None:
    """Seconds between departures of the pattern in 07:00–09:00 (frequencies.txt, else the
    first stops' departure times); None when it does not run then."""
    hs = [h for s, e, h in _frequency_rows(feed, pattern) or () if s < PEAK[1] and e > PEAK[0]]
    if hs:
        return float(np.median(hs))
    times = _first_departures_in_peak(feed, pattern)
    return (PEAK[1] - PEAK[0]) / len(times) if times else None


def simple_route(city: City, stops: list[int]) -> tuple[list[int], list[int]]:
    """(stops, road path) of a matched stop sequence made a simple path, as routes must be
    (docs/model.md §3): consecutive stops joined by the shortest road path, and wherever the
    path comes back to a node it passed, the loop between the two visits cut out (with the
    stops on it: a bus route that loops in the feed is the loop-free part of it here)."""
    stops = list(stops)
    while len(stops) >= 2:
        path, at = [stops[0]], [0]
        for a, b in zip(stops, stops[1:]):
            path += city.shortest_path(a, b)[1:]
            at.append(len(path) - 1)
        first: dict = {}
        loop = None
        for k, node in enumerate(path):
            if node in first:
                loop = (first[node], k)
                break
            first[node] = k
        if loop is None:
            return stops, path
        i, k = loop  # path[i] == path[k]: the route is back where it was
        keep = [(p, s) for s, p in zip(stops, at) if not i < p <= k]
        if path[i] not in {s for _, s in keep}:  # where the loop closes: a stop, the route goes on
            keep.append((i, path[i]))
        # the path from path[i] on is the old one from path[k]: each pass is strictly shorter
        stops = [s for _, s in sorted(keep)]
    return stops, stops[:1]


def _secs(v) -> float:
    """Seconds of a GTFS time (H:MM:SS, hours may pass 24); NaN for a blank or malformed one
    (such a departure is not counted)."""
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    try:
        h, m, s = (int(x) for x in str(v).split(":"))
    except ValueError:
        return float("nan")
    return h * 3600.0 + m * 60.0 + s


def build_city(*, osm, name: str, bbox=None, gtfs=None, modes=("bus",), zones=None, od=None,
               peak_trips=None, node_spacing_m=DEFAULT_NODE_SPACING_M, crs=None,
               n_routes=None, min_nodes=None, max_nodes=None, progress=None):
    """(City, BuildReport) from the inputs (see the module docstring)."""
    say = progress or (lambda stage: None)
    report = BuildReport()
    g = road_graph(osm, bbox=bbox, node_spacing_m=node_spacing_m, crs=crs, progress=say)
    report.road = g.report
    n = len(g.xy)
    ids = [str(i + 1) for i in range(n)]
    road = dict(name=name, node_ids=ids, xy=g.xy, link_ends=g.link_ends,
                link_length=g.link_length, link_speed=g.link_speed,
                link_names=[f"l{k + 1}" for k in range(len(g.link_ends))], crs=g.crs)
    base = City(**road, demand=np.zeros((n, n)))
    routes, departures, timezone = [], None, None
    if gtfs is not None:
        say("matching GTFS routes")
        routes, departures = gtfs_routes(gtfs, g.xy, g.crs, modes=modes, report=report)
        timezone = report.timezone
    demand = np.zeros((n, n))
    jobs = None
    zone_data = read_zones(zones, g.crs) if zones is not None else None
    if od is not None:
        say("demand (OD file)")
        demand = od_demand(od, g.xy, g.crs, node_spacing_m,
                           zone_nodes_of(g.xy, zone_data) if zone_data else None, report)
        if peak_trips is not None:
            demand = _largest_remainder(demand / demand.sum() * float(peak_trips),
                                        int(round(float(peak_trips))))
        report.peak_trips = float(demand.sum())
    elif zones is not None:
        say("demand (gravity model)")
        pop, jobs = zone_weights(g.xy, zone_data, node_spacing_m, report)
        total = float(peak_trips) if peak_trips is not None else PEAK_SHARE_OF_POPULATION * pop.sum()
        if not np.isfinite(total) or total <= 0:
            raise TransitnetError(f"--peak-trips must be positive, got {peak_trips!r}")
        cost = base.shortest_time
        expected, beta = gravity_demand(pop, jobs, cost, total=total,
                                        mean_trip_s=default_mean_trip_s(cost))
        demand = _largest_remainder(expected, int(round(total)))
        report.population, report.jobs = float(pop.sum()), float(jobs.sum())
        report.peak_trips, report.beta_per_s = float(demand.sum()), float(beta)
    existing, kept = [], []
    for rname, nodes, head in routes:
        stops, path = simple_route(base, nodes)
        if len(stops) < 2:
            report.routes_dropped.append((rname, "fewer than two stops once its loops are cut"))
            report.routes_kept = [k for k in report.routes_kept if k[0] != rname]
            continue
        existing.append(ExistingRoute(rname, tuple(stops), tuple(path), source="gtfs"))
        kept.append((rname, stops, head))
    routes = kept
    if existing:  # a designed route is a road path: held to the existing routes' road paths
        lengths = [len(r.path) for r in existing]
        cons = DesignConstraints(len(existing), max(2, min(lengths)), max(lengths))
    else:
        cons = DesignConstraints.for_size(n)
    over = {k: v for k, v in (("n_routes", n_routes), ("min_nodes", min_nodes),
                              ("max_nodes", max_nodes)) if v is not None}
    try:
        from dataclasses import replace

        cons = replace(cons, **over)
    except ValueError as exc:
        raise TransitnetError(f"design constraints: {exc}") from None
    if departures is not None and departures.max() > 0:
        center = int(np.argmax(departures))
    elif jobs is not None:
        center = int(np.argmax(jobs))
    else:
        center = None
    city = City(**road, demand=demand, existing_routes=existing, transit_center=center,
                constraints=cons, timezone=timezone, source=str(osm))
    return city, report
