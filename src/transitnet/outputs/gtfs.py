"""GTFS export of a route network with its frequencies, and the checked reading of a feed.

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

**Import** as a route network: `outputs.gtfs_import`.

**Reading a feed**: `data.gtfs_feed` (stated limits, streams, errors with member and line).
"""

from __future__ import annotations

import datetime as dt
import io
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.atomic import atomic_path
from transitnet.data.gtfs_feed import validate_feed
from transitnet.errors import TransitnetError

DEFAULT_SERVICE_START = "07:00:00"
"""Clock time of the simulation's t = 0 in the feed (the peak the demand describes)."""
DEFAULT_AGENCY_URL = "https://pypi.org/project/transitnet/"
GTFS_PREFIX = "gtfs:"

DATE_RANGE = (dt.date(1900, 1, 1), dt.date(2099, 12, 31))
"""Service dates a feed may carry: the first and the last day of the calendar must lie here."""


# ----------------------------------------------------------------------------------------------
# export
# ----------------------------------------------------------------------------------------------
def parse_clock(text: str, *, option: str = "--service-start") -> int:
    """'HH:MM:SS' → seconds after midnight."""
    m_ = re.fullmatch(r"([0-9]{1,2}):([0-9]{2}):([0-9]{2})", str(text))
    h, m, s = (int(p) for p in m_.groups()) if m_ else (-1, -1, -1)
    if not (0 <= h < 48 and 0 <= m < 60 and 0 <= s < 60):
        raise TransitnetError(f"{option} must be a time HH:MM:SS from 00:00:00 to 47:59:59, "
                              f"got {text!r}")
    return h * 3600 + m * 60 + s


def clock(seconds: float) -> str:
    """Seconds after midnight → GTFS time 'HH:MM:SS' (hours may pass 24)."""
    t = int(round(float(seconds)))
    return f"{t // 3600:02d}:{t % 3600 // 60:02d}:{t % 60:02d}"


def parse_date(text: str, *, option: str = "--start-date", days: int = 365) -> dt.date:
    """'YYYYMMDD' → a date such that the `days`-day calendar from it stays in `DATE_RANGE`
    (checked once here: past year 9999 `date` overflows, before 1900 gtfs-kit rejects it)."""
    lo, hi = DATE_RANGE
    last_start = hi - dt.timedelta(days=int(days) - 1)
    rule = (f"a real calendar date YYYYMMDD from {lo:%Y%m%d} to {last_start:%Y%m%d} (the "
            f"{days}-day calendar must end by {hi:%Y%m%d})")
    try:
        if not re.fullmatch(r"[0-9]{8}", str(text)):
            raise ValueError
        d = dt.date(int(text[:4]), int(text[4:6]), int(text[6:]))
    except ValueError:
        raise TransitnetError(f"{option} must be {rule}; got {text!r}") from None
    if not lo <= d <= last_start:
        raise TransitnetError(f"{option} must be {rule}; got {text!r}")
    return d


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
    first = parse_date(start_date, days=days) if start_date else \
        dt.datetime.now(dt.timezone.utc).date()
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
