"""Reading a GTFS feed, checked: the feed's tables as DataFrames and its trip patterns.

Input data like a city folder, so it lives on the data floor: `transitnet city build` reads a
feed's bus routes with it, `outputs.gtfs_import` a feed as a route network, and
`outputs.gtfs` checks the feeds it writes.

**Reading a feed** (`read_feed`): a zip is read member by member as streams, nothing extracted
to disk. Before a byte is decompressed the archive is checked against stated limits — at most
`MAX_FEED_MEMBERS` members, `MAX_MEMBER_BYTES` per member and `MAX_FEED_BYTES` in all
(uncompressed, as the archive declares; zipfile never inflates past a declared size), and no
member over 1 MiB inflating more than `MAX_COMPRESSION_RATIO`-fold (a zip bomb) — and refused
if a member is encrypted, has an absolute path or a `..` component (zip slip) or appears twice.
Tables are UTF-8 (a BOM is dropped); every value of a numeric column is checked. Errors name
the feed, the member and the line.
"""

from __future__ import annotations

import io
import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.errors import DataError

DEFAULT_MAX_STOP_DISTANCE_M = 400.0
"""How far a feed's stop may lie from the road node it is matched to (import and city build)."""
MAX_FEED_MEMBERS = 200
"""A feed zip with more members is refused (GTFS defines about 30 files)."""
MAX_MEMBER_BYTES = 256 * 2**20
"""Largest uncompressed member (256 MiB): a stop_times.txt of several million rows."""
MAX_FEED_BYTES = 512 * 2**20
"""Largest uncompressed feed, all members together (512 MiB)."""
MAX_COMPRESSION_RATIO = 100
"""A member over `RATIO_CHECK_BYTES` that inflates more than this is refused (CSV text
deflates 5–20-fold; a zip bomb thousands-fold)."""
RATIO_CHECK_BYTES = 2**20

@dataclass
class FeedSource:
    """Where a feed's tables came from, for messages: `where[table]` is 'feed.zip, member
    stops.txt' (or the file of a folder feed); `rows[table]` its data rows (0: a header
    only), absent for a member the feed lacks; `empty`: tables whose file is empty."""

    path: str
    where: dict[str, str] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)
    empty: set[str] = field(default_factory=set)

    def place(self, table: str) -> str:
        return self.where.get(table, f"{self.path}, {table}.txt")


def _mib(n: int) -> str:
    return f"{n / 2**20:,.1f} MiB" if n >= 2**20 else f"{n / 1024:,.1f} KiB"


def _unsafe_name(name: str) -> bool:
    """An absolute path, a drive letter or a '..' component: a member that would land outside
    the folder it is extracted to (zip slip)."""
    parts = re.split(r"[\\/]", name)
    return (name.startswith(("/", "\\")) or bool(re.match(r"^[A-Za-z]:", name))
            or ".." in parts)


def check_archive(path, infos) -> None:
    """The member count, names, encryption and sizes of a feed zip against the stated limits
    (module doc), before anything is decompressed."""
    path = str(path)
    if len(infos) > MAX_FEED_MEMBERS:
        raise DataError(f"not a GTFS feed: the archive holds {len(infos)} members; the limit is "
                        f"{MAX_FEED_MEMBERS}", file=path)
    seen, total = set(), 0
    for info in infos:
        name = info.filename
        where = f"{path}, member {name!r}"
        if _unsafe_name(name):
            raise DataError("refused: an absolute path or a '..' component (it would land "
                            "outside the feed's folder)", file=where)
        if name in seen:
            raise DataError("appears twice in the archive", file=where)
        seen.add(name)
        if info.flag_bits & 0x1:
            raise DataError("is encrypted; a GTFS feed's members must be plain", file=where)
        if info.file_size > MAX_MEMBER_BYTES:
            raise DataError(f"expands to {_mib(info.file_size)}; the limit is "
                            f"{_mib(MAX_MEMBER_BYTES)} per member", file=where)
        if info.file_size > RATIO_CHECK_BYTES and \
                info.file_size > MAX_COMPRESSION_RATIO * max(info.compress_size, 1):
            raise DataError(f"expands {info.file_size / max(info.compress_size, 1):,.0f}-fold "
                            f"({_mib(info.compress_size)} to {_mib(info.file_size)}); the limit "
                            f"is {MAX_COMPRESSION_RATIO}-fold (a zip bomb?)", file=where)
        total += info.file_size
    if total > MAX_FEED_BYTES:
        raise DataError(f"not a GTFS feed: the members expand to {_mib(total)} in all; the limit "
                        f"is {_mib(MAX_FEED_BYTES)}", file=path)


_NUMERIC = {"float": float, "Int8": np.int8, "Int16": np.int16, "Int32": np.int32}


def _first_bad_line(opener, where: str) -> None:
    """Name the first line of a member that is not UTF-8 (after a UnicodeDecodeError)."""
    with opener() as raw:
        for n, line in enumerate(raw, 1):
            try:
                line.decode("utf-8-sig" if n == 1 else "utf-8")
            except UnicodeDecodeError as exc:
                raise DataError(f"not UTF-8 text (byte {line[exc.start:exc.start + 1]!r} at "
                                f"column {exc.start + 1}); save the file as UTF-8",
                                file=where, line=n) from None
    raise DataError("not UTF-8 text; save the file as UTF-8", file=where)


def _read_table(opener, where: str, table: str) -> pd.DataFrame | None:
    """One GTFS table from a binary stream: every column read as text, then the numeric columns
    (gtfs-kit's types) checked value by value. None for an empty file. The DataFrame's index is
    the 0-based data row, so that line = index + 2 (blank lines are kept out of the rows but
    counted)."""
    import gtfs_kit.constants as cs

    try:
        with opener() as raw:
            text = io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")
            df = pd.read_csv(text, dtype=str, skip_blank_lines=False)
    except pd.errors.EmptyDataError:
        return None
    except UnicodeDecodeError:
        _first_bad_line(opener, where)
    except pd.errors.ParserError as exc:
        msg = " ".join(str(exc).split())
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", msg)
        if m:
            raise DataError(f"expected {m.group(1)} fields (as in the header), saw {m.group(3)}",
                            file=where, line=int(m.group(2))) from None
        raise DataError(f"not a readable CSV table ({msg})", file=where) from None
    df.columns = [str(c).strip() for c in df.columns]
    df = df.dropna(how="all")  # blank lines (their index keeps the line numbers)
    for col in df.columns:
        typ = str(cs.DTYPE.get(col, "string"))
        if typ not in _NUMERIC:
            df[col] = df[col].astype("string")
            continue
        raw_col = df[col].str.strip()
        num = pd.to_numeric(raw_col, errors="coerce")
        bad = num.isna() & raw_col.notna() & (raw_col != "")
        kind = "a number"
        if typ != "float":
            info = np.iinfo(_NUMERIC[typ])
            kind = f"a whole number in {info.min}..{info.max}"
            bad |= num.notna() & ((num % 1 != 0) | (num < info.min) | (num > info.max))
        elif num.notna().any():
            bad |= num.notna() & ~np.isfinite(num)
        if bad.any():
            i = bad[bad].index[0]
            raise DataError(f"{col} must be {kind}, got {df.at[i, col]!r}", file=where,
                            line=int(i) + 2, value=df.at[i, col])
        df[col] = num.astype(typ)
    return df


def _feed_files(path: Path):
    """(member name, table, size, opener) of a feed's GTFS tables, a zip checked first; for a
    zip, also the open ZipFile to close."""
    import gtfs_kit.constants as cs

    known = set(cs.GTFS_REF["table"])
    if path.is_dir():
        files = [p for p in sorted(path.iterdir()) if p.is_file() and p.suffix == ".txt"
                 and p.stem in known]
        total = 0
        for p in files:
            size = p.stat().st_size
            total += size
            if size > MAX_MEMBER_BYTES:
                raise DataError(f"is {_mib(size)}; the limit is {_mib(MAX_MEMBER_BYTES)} per "
                                f"table", file=str(p))
        if total > MAX_FEED_BYTES:
            raise DataError(f"the tables hold {_mib(total)} in all; the limit is "
                            f"{_mib(MAX_FEED_BYTES)}", file=str(path))
        return None, [(str(p), p.stem, p.stat().st_size, (lambda p=p: open(p, "rb")))
                      for p in files]
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError) as exc:
        raise DataError(f"not a readable GTFS feed (not a zip archive, or a truncated or damaged "
                        f"one: {' '.join(str(exc).split()) or type(exc).__name__})",
                        file=str(path)) from None
    try:
        infos = zf.infolist()
        check_archive(path, infos)
    except BaseException:
        zf.close()
        raise
    out = []
    for info in infos:  # tables at the top of the archive, as gtfs-kit reads them
        name = info.filename
        if "/" in name or not name.endswith(".txt") or name[:-4] not in known:
            continue
        out.append((f"{path}, member {name}", name[:-4], info.file_size,
                    (lambda info=info: zf.open(info))))
    return zf, out


def read_tables(path) -> tuple[dict[str, pd.DataFrame], FeedSource]:
    """The GTFS tables of the feed at `path` (zip or folder) as gtfs-kit reads them (column
    names stripped, gtfs-kit's dtypes), read as streams within the module's limits."""
    path = Path(path)
    if not path.exists():
        raise DataError("GTFS feed not found", file=str(path))
    src = FeedSource(str(path))
    zf, files = _feed_files(path)
    tables: dict[str, pd.DataFrame] = {}
    try:
        for where, table, _, opener in files:
            src.where[table] = where
            try:
                df = _read_table(opener, where, table)
            except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError,
                    OSError) as exc:
                if zf is None and isinstance(exc, OSError):  # a folder's file: as it is
                    raise
                raise DataError(f"a damaged member ({' '.join(str(exc).split()) or type(exc).__name__})",
                                file=where) from None
            if df is None:
                src.empty.add(table)
                continue
            src.rows[table] = len(df)
            if len(df):
                tables[table] = df
    finally:
        if zf is not None:
            zf.close()
    return tables, src


def read_feed(path):
    """The feed at `path` (a zip or a folder) as a gtfs-kit Feed, read by `read_tables` (module
    doc: limits, streams); a file that is no feed is a one-line error naming it. The Feed's
    `transitnet_source` says where each table came from."""
    import gtfs_kit

    tables, src = read_tables(path)
    feed = gtfs_kit.Feed(dist_units="m", **tables)
    feed.transitnet_source = src
    return feed


def validate_feed(path) -> pd.DataFrame:
    """gtfs-kit's validator on the feed at `path`: a DataFrame of problems (type 'error' or
    'warning', message, table, rows); empty when the feed is clean."""
    import gtfs_kit

    return gtfs_kit.validate(read_feed(path), as_df=True, include_warnings=True)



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


def table_line(df, i) -> int:
    """The file line of row i of a table read from a feed (header = line 1)."""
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
                            f"{table_line(df, first)})", file=src.place(table), line=table_line(df, j),
                            value=ids.iloc[j])
    route_ids = set(routes_t["route_id"].astype(str))
    unknown = ~trips_t["route_id"].astype(str).isin(route_ids)
    if unknown.any():
        j = int(np.flatnonzero(unknown.to_numpy())[0])
        rid = str(trips_t["route_id"].iloc[j])
        raise DataError(f"trip {str(trips_t['trip_id'].iloc[j])!r} names route_id {rid!r}, which "
                        f"routes.txt lacks", file=src.place("trips"), line=table_line(trips_t, j),
                        value=rid)
    trip_ids = set(trips_t["trip_id"].astype(str))
    unknown = ~st["trip_id"].astype(str).isin(trip_ids)
    if unknown.any():
        j = int(np.flatnonzero(unknown.to_numpy())[0])
        tid = str(st["trip_id"].iloc[j])
        raise DataError(f"names trip_id {tid!r}, which trips.txt lacks",
                        file=src.place("stop_times"), line=table_line(st, j), value=tid)
    twice = st.assign(_t=st["trip_id"].astype(str)).duplicated(["_t", "stop_sequence"])
    if twice.any():
        j = int(np.flatnonzero(twice.to_numpy())[0])
        raise DataError(f"trip {str(st['trip_id'].iloc[j])!r} has two stops at stop_sequence "
                        f"{st['stop_sequence'].iloc[j]}", file=src.place("stop_times"),
                        line=table_line(st, j))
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
                                file=src.place("frequencies"), line=table_line(fq, j))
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


