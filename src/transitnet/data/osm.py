"""A design road graph from an OpenStreetMap extract (`transitnet city build --osm`).

Libraries: **pyosmium** reads the file (PBF or XML, the C++ libosmium underneath: fast, streamed,
the OSM project's own reader) and **osmnx** does the graph work a planner trusts — topology
simplification (`simplify_graph`), the largest strongly connected component, projection to
UTM, and intersection consolidation (`consolidate_intersections`). pyrosm was the alternative
for PBF; pyosmium also reads XML, is maintained by the OSM project and has no pinned-NumPy build.

Steps: the drivable ways (highway classes in `DRIVABLE`, not `access=no/private`, no areas, no
ferries or footways) → a directed graph with one-way streets one way (`oneway=yes/1/true/-1`,
roundabouts, motorways) → clipped to the bbox (default: the extent of the data) → the largest
strongly connected part kept (a car can go from every node to every other; what was dropped is
reported) → simplified → projected (UTM zone of the centroid, or `crs`) → intersections within
`node_spacing / 2` consolidated into one design node → the design's undirected links (transitnet's
road graph is undirected, docs/model.md §2): per pair of design nodes the shortest OSM edge,
its length in metres and its free-flow speed from `maxspeed` or the class default
(`SPEED_KMH`).

`DEFAULT_NODE_SPACING_M` = 300 m: Bloomington's 143 design nodes over its ≈ 40 km² centre are
≈ 300–500 m apart (the median link is ≈ 400 m); consolidating street intersections within
150 m of each other gives a city centre that granularity.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from transitnet.errors import DataError

DRIVABLE = ("motorway", "motorway_link", "trunk", "trunk_link", "primary", "primary_link",
            "secondary", "secondary_link", "tertiary", "tertiary_link", "unclassified",
            "residential", "living_street")
"""Highway classes a bus may drive (osmnx's 'drive' network less `service` roads: parking
aisles and driveways are not bus streets)."""
SPEED_KMH = {"motorway": 100, "motorway_link": 60, "trunk": 80, "trunk_link": 50,
             "primary": 60, "primary_link": 40, "secondary": 50, "secondary_link": 40,
             "tertiary": 40, "tertiary_link": 30, "unclassified": 30, "residential": 30,
             "living_street": 10}
"""Free-flow speed by class where a way has no usable `maxspeed` (typical urban limits)."""
DEFAULT_NODE_SPACING_M = 300.0
NOT_DRIVABLE_ACCESS = {"no", "private"}


@dataclass
class RoadGraph:
    """The design road graph of an OSM extract, and what was left out on the way."""

    xy: np.ndarray  # (n, 2) metres in `crs`
    lonlat: np.ndarray  # (n, 2)
    link_ends: np.ndarray  # (m, 2) undirected
    link_length: np.ndarray  # (m,) metres
    link_speed: np.ndarray  # (m,) m/s
    crs: str
    report: dict = field(default_factory=dict)


def parse_maxspeed(value) -> float | None:
    """km/h of an OSM maxspeed ("50", "30 mph", "50;40" → the first), None when unusable
    ("signals", "none", "BR:urban", …)."""
    if value is None:
        return None
    m = re.match(r"\s*(\d+(?:\.\d+)?)\s*(mph|km/h|kmh)?", str(value).split(";")[0])
    if not m:
        return None
    v = float(m.group(1)) * (1.609344 if m.group(2) == "mph" else 1.0)
    return v if 5 <= v <= 150 else None


def _oneway(tags) -> int:
    """+1 forward only, -1 backward only, 0 both ways."""
    ow = (tags.get("oneway") or "").lower()
    if ow in ("yes", "true", "1"):
        return 1
    if ow == "-1" or ow == "reverse":
        return -1
    if ow in ("no", "false", "0"):
        return 0
    if tags.get("junction") in ("roundabout", "circular") or tags.get("highway") == "motorway":
        return 1
    return 0


def _drivable(tags) -> bool:
    if tags.get("highway") not in DRIVABLE or tags.get("area") == "yes":
        return False
    if tags.get("route") == "ferry" or tags.get("ferry"):
        return False
    for key in ("access", "motor_vehicle", "vehicle"):
        if (tags.get(key) or "").lower() in NOT_DRIVABLE_ACCESS:
            return False
    return True


def read_ways(path):
    """(ways, extent): every drivable way as (node ids, node lon/lat, highway, maxspeed,
    oneway) and the lon/lat extent of all nodes read. One clear error for a file that is not
    OSM."""
    import osmium

    path = Path(path)
    if not path.is_file():
        raise DataError("OSM file not found", file=str(path))
    ways, lons, lats = [], [], []
    try:
        fp = (osmium.FileProcessor(str(path)).with_filter(osmium.filter.KeyFilter("highway"))
              .with_locations())
        for obj in fp:
            if not obj.is_way():
                continue
            tags = {t.k: t.v for t in obj.tags}
            pts = [(n.ref, n.lon, n.lat) for n in obj.nodes if n.location.valid()]
            lons += [p[1] for p in pts]
            lats += [p[2] for p in pts]
            if _drivable(tags) and len(pts) >= 2:
                ways.append(([p[0] for p in pts], [(p[1], p[2]) for p in pts],
                             tags["highway"], tags.get("maxspeed"), _oneway(tags)))
    except (RuntimeError, ValueError, OSError) as exc:
        raise DataError(f"not an OpenStreetMap file (PBF or XML) that libosmium reads: "
                        f"{str(exc).splitlines()[0][:200]}", file=str(path)) from None
    if not lons:
        raise DataError("no OSM way with a highway tag (not an OSM extract of a road network?)",
                        file=str(path))
    return ways, (min(lons), min(lats), max(lons), max(lats))


def _haversine_m(a, b) -> float:
    lon1, lat1, lon2, lat2 = map(math.radians, (*a, *b))
    h = (math.sin((lat2 - lat1) / 2) ** 2
         + math.cos(lat1) * math.cos(lat2) * math.sin((lon2 - lon1) / 2) ** 2)
    return 2 * 6371008.8 * math.asin(math.sqrt(h))


def check_metric_crs(crs: str, lonlat=None) -> str:
    """`crs` when it is a projected CRS in metres (x/y of a city folder are metres) whose area
    of use holds the point `lonlat` (the city's centroid), else one clear error."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        c = CRS.from_user_input(crs)
    except CRSError:
        raise DataError(f"--crs {crs!r}: not a coordinate reference system pyproj knows") from None
    units = {a.unit_name for a in c.axis_info}
    if not c.is_projected or not units <= {"metre", "meter"}:
        raise DataError(f"--crs {crs}: not a projected CRS in metres (a city's x/y are metres; "
                        f"e.g. the UTM zone of the city, the default)")
    area = c.area_of_use
    if lonlat is not None and area is not None:
        lon, lat = lonlat
        if not (area.west <= lon <= area.east and area.south <= lat <= area.north):
            raise DataError(f"--crs {crs} does not fit this city: its area of use "
                            f"({area.name}) does not hold the city's centre ({lon:.4f}, "
                            f"{lat:.4f})")
    return crs


def utm_crs(lon: float, lat: float) -> str:
    zone = int((lon + 180) // 6) + 1
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"


def road_graph(path, *, bbox=None, node_spacing_m: float = DEFAULT_NODE_SPACING_M,
               crs: str | None = None, progress=None) -> RoadGraph:
    """The design road graph of an OSM file (see the module docstring). `bbox` = (W, S, E, N)
    in degrees; `progress(stage)` is told each stage."""
    import networkx as nx
    import osmnx as ox

    say = progress or (lambda stage: None)
    say("reading OSM")
    ways, extent = read_ways(path)
    if not ways:
        raise DataError("no drivable road (highway classes " + ", ".join(DRIVABLE[:6]) + " …)",
                        file=str(path))
    if bbox is not None:
        w, s, e, n = bbox
        if w >= extent[2] or e <= extent[0] or s >= extent[3] or n <= extent[1]:
            raise DataError(f"--bbox {w},{s},{e},{n} lies outside the data's extent "
                            f"{extent[0]:.5f},{extent[1]:.5f},{extent[2]:.5f},{extent[3]:.5f}",
                            file=str(path))
    else:
        bbox = extent
    w, s, e, n = bbox
    say("building the graph")
    g = nx.MultiDiGraph(crs="EPSG:4326")
    inside = set()
    for ids, pts, highway, maxspeed, oneway in ways:
        for nid, (lon, lat) in zip(ids, pts):
            if w <= lon <= e and s <= lat <= n:
                inside.add(nid)
                g.add_node(nid, x=lon, y=lat)
        kmh = parse_maxspeed(maxspeed) or SPEED_KMH[highway]
        for (a, pa), (b, pb) in zip(zip(ids, pts), zip(ids[1:], pts[1:])):
            if a == b or a not in inside or b not in inside:
                continue
            attrs = dict(length=_haversine_m(pa, pb), highway=highway, speed_kph=kmh,
                         oneway=oneway != 0, reversed=False)
            if oneway >= 0:
                g.add_edge(a, b, **attrs)
            if oneway <= 0:
                g.add_edge(b, a, **attrs)
    if g.number_of_edges() == 0:
        raise DataError("no drivable road inside the bbox", file=str(path))
    n_all = g.number_of_nodes()
    say("largest strongly connected part")
    keep = max(nx.strongly_connected_components(g), key=len)
    dropped = n_all - len(keep)
    g = g.subgraph(keep).copy()
    g.graph["crs"] = "EPSG:4326"
    say("simplifying")
    g = ox.simplify_graph(g, edge_attr_aggs={"length": sum, "speed_kph": min})
    lon0, lat0 = np.mean([d["x"] for _, d in g.nodes(data=True)]), np.mean(
        [d["y"] for _, d in g.nodes(data=True)])
    crs = check_metric_crs(crs, (float(lon0), float(lat0))) if crs else utm_crs(float(lon0),
                                                                               float(lat0))
    gp = ox.project_graph(g, to_crs=crs)
    pos = np.array([(d["x"], d["y"]) for _, d in gp.nodes(data=True)], dtype=float)
    if not np.isfinite(pos).all() or np.abs(pos).max() > 1e8:
        raise DataError(f"--crs {crs} does not fit this city: its nodes project to "
                        f"{'infinite' if not np.isfinite(pos).all() else 'implausible'} "
                        f"coordinates (outside the CRS's area of use?)", file=str(path))
    say("design nodes")
    xy, ends, length, speed = _design_graph(gp, node_spacing_m)
    from pyproj import Transformer

    back = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = back.transform(xy[:, 0], xy[:, 1])
    report = {"osm_ways": len(ways), "osm_nodes_in_bbox": n_all,
              "dropped_not_strongly_connected": dropped, "bbox": list(bbox), "extent":
              list(extent), "design_nodes": len(xy), "design_links": len(ends),
              "node_spacing_m": node_spacing_m}
    return RoadGraph(xy=xy, lonlat=np.column_stack([lon, lat]), link_ends=ends,
                     link_length=length, link_speed=speed, crs=crs, report=report)


def _design_graph(g, spacing: float):
    """Design nodes about `spacing` apart from a projected, strongly connected street graph:
    the street nodes are binned into square cells of `spacing`; each cell's design node is its
    street node nearest the cell's node centroid; two design nodes are linked when a street
    runs between their cells, with the length of the shortest drive between them (the shorter
    direction: the design graph is undirected) and its free-flow speed (that drive's length
    over its time). Contracting cells keeps the graph connected."""
    from scipy import sparse
    from scipy.sparse import csgraph

    nodes = list(g.nodes)
    index = {v: i for i, v in enumerate(nodes)}
    pos = np.array([(g.nodes[v]["x"], g.nodes[v]["y"]) for v in nodes], dtype=float)
    cell_of = [tuple(c) for c in np.floor(pos / spacing).astype(np.int64).tolist()]
    cells = sorted(set(cell_of))
    cell_index = {c: k for k, c in enumerate(cells)}
    members: dict = {}
    for i, c in enumerate(cell_of):
        members.setdefault(c, []).append(i)
    rep = np.empty(len(cells), dtype=np.int64)
    for c, ms in members.items():
        ms = np.array(ms)
        centre = pos[ms].mean(axis=0)
        rep[cell_index[c]] = ms[np.argmin(np.hypot(*(pos[ms] - centre).T))]
    u, v, w_len, w_time = [], [], [], []
    pairs = set()
    for a, b, d in g.edges(data=True):
        i, j = index[a], index[b]
        if i == j:
            continue
        length = float(d.get("length", 1.0))
        kph = d.get("speed_kph", 30.0)
        kph = float(min(kph) if isinstance(kph, list) else kph)
        u.append(i)
        v.append(j)
        w_len.append(max(length, 0.1))
        w_time.append(max(length, 0.1) / (kph / 3.6))
        ci, cj = cell_index[cell_of[i]], cell_index[cell_of[j]]
        if ci != cj:
            pairs.add((min(ci, cj), max(ci, cj)))
    n = len(nodes)
    shortest: dict = {}  # per directed street pair, its shortest edge (a COO matrix would sum)
    for a, b, length, time_s in zip(u, v, w_len, w_time):
        if (a, b) not in shortest or length < shortest[(a, b)][0]:
            shortest[(a, b)] = (length, time_s)
    uu, vv = zip(*shortest)
    by_len = sparse.csr_matrix(([shortest[k][0] for k in shortest], (uu, vv)), shape=(n, n))
    dist, pred = csgraph.dijkstra(by_len, directed=True, indices=rep, limit=8.0 * spacing,
                                  return_predecessors=True)

    def drive(ci: int, cj: int):
        """(length, time) of the shortest drive from rep[ci] to rep[cj], None if beyond."""
        target = rep[cj]
        if not np.isfinite(dist[ci, target]):
            return None
        time_s, node = 0.0, target
        while node != rep[ci]:
            prev = pred[ci, node]
            time_s += shortest[(prev, node)][1]
            node = prev
        return float(dist[ci, target]), time_s

    ends, lengths, speeds = [], [], []
    for ci, cj in sorted(pairs):
        options = [d for d in (drive(ci, cj), drive(cj, ci)) if d is not None]
        if options:
            length, time_s = min(options)
        else:  # a long street without intersections: its chord at a town speed
            length = float(np.hypot(*(pos[rep[ci]] - pos[rep[cj]])))
            time_s = length / (30 / 3.6)
        ends.append((ci, cj))
        lengths.append(max(float(length), 1.0))
        speeds.append(float(np.clip(length / max(time_s, 1e-6), 1.0, 70.0)))
    return (pos[rep], np.array(ends, dtype=np.int64).reshape(-1, 2), np.array(lengths),
            np.array(speeds))
