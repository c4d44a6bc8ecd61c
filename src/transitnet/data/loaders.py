"""Loaders for the two city formats (docs/model.md §2), with validation that names file, line and value.

* City folder (the paper's format): nodes.csv, links.csv, demand.csv, optional
  existing_routes.json and city.json.
* Mumford/Mandl text instances: <I>Coords.txt, <I>TravelTimes.txt, <I>Demand.txt.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings as _warnings
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import csgraph

from transitnet.data.city import (DEFAULT_SPEED_MPS, MAX_COORD_M, MAX_LINK_LENGTH_M,
                                  MAX_OD_VOLUME, MAX_SPEED_MPS, MIN_LINK_LENGTH_M, MIN_SPEED_MPS,
                                  City, DesignConstraints, ExistingRoute)
from transitnet.data.json_input import read_json_file
from transitnet.errors import DataError, DataWarning

MUMFORD_NOMINAL_SPEED_MPS = DEFAULT_SPEED_MPS
"""Mumford instances give link times only; lengths are time × this nominal speed."""


# ----------------------------------------------------------------------------------------------
# small helpers
# ----------------------------------------------------------------------------------------------
def require_file(path: Path) -> None:
    """DataError unless `path` is a readable file: a folder is not "file not found"."""
    if path.is_dir():
        raise DataError("is a folder, expected a file", file=str(path))
    if not path.is_file():
        raise DataError("file not found", file=str(path))


def read_csv_table(path: Path, required: list[list[str]]) -> tuple[pd.DataFrame, dict[str, str]]:
    """Read a CSV as strings. `required` lists alternatives per logical column.

    Returns the frame and a mapping logical name -> actual column name. Row i of the frame is
    line i + 2 of the file (header on line 1; blank lines are kept so numbering stays exact).
    """
    require_file(path)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False,
                         skipinitialspace=True, encoding="utf-8-sig")
    except pd.errors.EmptyDataError:
        raise DataError("file is empty", file=str(path)) from None
    except pd.errors.ParserError as exc:
        text = str(exc).strip()
        m = re.search(r"line (\d+)", text)
        raise DataError(f"cannot parse CSV: {text.splitlines()[-1] if text else exc!r}",
                        file=str(path), line=int(m.group(1)) if m else None) from None
    except UnicodeDecodeError as exc:
        raise DataError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                        file=str(path)) from None
    except OSError as exc:
        raise DataError(f"cannot read file ({exc.strerror or exc})", file=str(path)) from None
    df.columns = [c.strip() for c in df.columns]
    mapping: dict[str, str] = {}
    for alts in required:
        for a in alts:
            if a in df.columns:
                mapping[alts[0]] = a
                break
        else:
            raise DataError(f"missing column {' or '.join(repr(a) for a in alts)} "
                            f"(found {list(df.columns)})", file=str(path), line=1)
    # drop fully blank rows (but keep numbering)
    blank = (df.astype(str).apply(lambda c: c.str.strip()) == "").all(axis=1)
    return df[~blank], mapping


def numeric_column(df: pd.DataFrame, col: str, path: Path, what: str) -> np.ndarray:
    """Column as floats; first non-numeric or NaN/inf cell -> DataError naming line and value."""
    raw = df[col].astype(str).str.strip()
    vals = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(vals)
    if bad.any():
        k = int(np.argmax(bad))
        msg = (f"missing {what}" if raw.iloc[k] == "" else
               f"{what} is not a finite number: {raw.iloc[k]!r}")
        raise DataError(msg, file=str(path), line=int(df.index[k]) + 2, value=raw.iloc[k])
    return vals


def _read_text(path: Path) -> str:
    """A text file's contents (UTF-8, BOM tolerated); unreadable files -> DataError."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                        file=str(path)) from None
    except OSError as exc:
        raise DataError(f"cannot read file ({exc.strerror or exc})", file=str(path)) from None


def _read_json(path: Path):
    """Parse a JSON file through the one bounded reader (`data.json_input`: size, nesting,
    number length, NaN, duplicate keys, lone surrogates); errors name the file and line.
    Returns (data, text)."""
    return read_json_file(path)


def _line_of(df: pd.DataFrame, k: int) -> int:
    return int(df.index[k]) + 2


def _check_connected(n: int, ends: np.ndarray, node_ids: list[str], path: Path,
                     allow_disconnected: bool, warnings: list[str]) -> None:
    from scipy import sparse

    if n == 0:
        raise DataError("no nodes", file=str(path))
    adj = sparse.coo_matrix((np.ones(len(ends)), (ends[:, 0], ends[:, 1])), shape=(n, n))
    ncomp, labels = csgraph.connected_components(adj, directed=False)
    if ncomp > 1:
        sizes = np.bincount(labels)
        main = int(np.argmax(sizes))
        stray = [node_ids[i] for i in np.flatnonzero(labels != main)[:10]]
        msg = (f"road graph is disconnected: {ncomp} components; nodes outside the largest "
               f"component include {stray}")
        if not allow_disconnected:
            raise DataError(msg + "; connect them with links, or remove them and their demand "
                            "(`transitnet city show --allow-disconnected` shows such a city; "
                            "in Python: load_city(..., allow_disconnected=True))",
                            file=str(path))
        warnings.append(msg)


def _check_range(values: np.ndarray, raw: list[str], lo: float, hi: float, what: str,
                 unit: str, path: Path, line_of) -> None:
    """DataError naming the first value outside the plausible range [lo, hi] (file, line)."""
    bad = (values < lo) | (values > hi)
    if bad.any():
        k = int(np.argmax(bad))
        raise DataError(f"implausible {what} {raw[k]!r}: outside {lo:g}..{hi:g} {unit}",
                        file=str(path), line=line_of(k), value=raw[k])


# ----------------------------------------------------------------------------------------------
# city folder
# ----------------------------------------------------------------------------------------------
def load_city_folder(folder: str | Path, name: str | None = None, *,
                     transit_center: str | None = None,
                     constraints: DesignConstraints | None = None,
                     allow_disconnected: bool = False) -> City:
    """Load a city folder (nodes.csv, links.csv, demand.csv[, existing_routes.json, city.json]).

    `transit_center` / `constraints` override the folder's city.json (the registry passes its
    metadata this way). Each file is read by its own step; the steps share only the node index.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError("is a file, expected a city folder" if folder.exists()
                        else "city folder not found", file=str(folder))
    warnings: list[str] = []
    meta_path = folder / "city.json"
    meta = _read_metadata(meta_path)
    node_ids, xy = _read_nodes(folder / "nodes.csv")
    index = {nid: i for i, nid in enumerate(node_ids)}
    link_names, ends, length, speed = _read_links(folder / "links.csv", index, warnings)
    _check_connected(len(node_ids), ends, node_ids, folder / "links.csv", allow_disconnected,
                     warnings)
    demand = _read_demand(folder / "demand.csv", index, warnings)
    tc_index = _transit_center(transit_center, meta, index, folder, meta_path)
    if constraints is None:  # city.json's, the size rule for what it leaves out
        constraints = _constraints_from_metadata(meta, meta_path, n_nodes=len(index))

    city = City(name=name or _meta_text(meta, "name", meta_path) or _folder_name(folder),
                node_ids=node_ids, xy=xy,
                link_ends=ends, link_length=length, link_speed=speed, demand=demand,
                link_names=link_names, transit_center=tc_index, constraints=constraints,
                warnings=warnings, source=str(folder), crs=_meta_text(meta, "crs", meta_path),
                timezone=_meta_text(meta, "timezone", meta_path),
                source_files=[str(folder / f) for f in ("nodes.csv", "links.csv", "demand.csv")]
                + ([str(meta_path)] if meta_path.exists() else []))
    rpath = folder / "existing_routes.json"
    if rpath.exists():  # a folder of that name is an error, not "no routes"
        city.existing_routes = load_existing_routes(rpath, city)
        city.source_files.append(str(rpath))
    emit_data_warnings(city)
    return city


def emit_data_warnings(city, stacklevel: int = 3) -> None:
    """Say a loaded city's repaired flaws (`city.warnings`) as DataWarnings — only once it has
    loaded: a city that is refused says only why (issue 18)."""
    for msg in city.warnings:
        _warnings.warn(msg, DataWarning, stacklevel=stacklevel)


def _folder_name(folder: Path) -> str:
    """The folder's name as text: bytes that are not UTF-8 (Python's surrogateescape) are shown
    as \\xNN, so the city's name can be printed and written to every file."""
    name = Path(os.path.abspath(folder)).name or "city"  # `.` names the folder it is
    return os.fsencode(name).decode("utf-8", "backslashreplace")


def _meta_text(meta: dict, key: str, meta_path: Path) -> str | None:
    """An optional text field of city.json ("crs", "timezone"): a non-empty string or absent."""
    v = meta.get(key)
    if v is None:
        return None
    if not isinstance(v, str) or not v.strip():
        raise DataError(f"{key} must be a non-empty string, got {v!r}", file=str(meta_path),
                        value=v)
    return v.strip()


def _read_metadata(meta_path: Path) -> dict:
    """city.json as a dict ({} when the folder has none)."""
    if not meta_path.exists():
        return {}
    require_file(meta_path)
    meta, _ = _read_json(meta_path)
    if not isinstance(meta, dict):
        raise DataError("expected a JSON object", file=str(meta_path), line=1)
    return meta


def _read_nodes(npath: Path) -> tuple[list[str], np.ndarray]:
    """nodes.csv: unique non-empty names and finite x, y (metres)."""
    nodes, _ = read_csv_table(npath, [["name"], ["x"], ["y"]])
    node_ids = nodes["name"].astype(str).str.strip().tolist()
    seen: dict[str, int] = {}
    for k, nid in enumerate(node_ids):
        if nid == "":
            raise DataError("empty node name", file=str(npath), line=_line_of(nodes, k))
        if nid in seen:
            raise DataError(f"duplicate node id {nid!r} (first on line {seen[nid]})",
                            file=str(npath), line=_line_of(nodes, k), value=nid)
        seen[nid] = _line_of(nodes, k)
    xy = np.stack([numeric_column(nodes, "x", npath, "x"), numeric_column(nodes, "y", npath, "y")], axis=1)
    for col in (0, 1):
        name = "xy"[col]
        _check_range(xy[:, col], nodes[name].astype(str).str.strip().tolist(), -MAX_COORD_M,
                     MAX_COORD_M, name, "m", npath, lambda k: _line_of(nodes, k))
    return node_ids, xy


def _read_links(lpath: Path, index: dict[str, int], warnings: list[str]
                ) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """links.csv: undirected links between known nodes with plausible lengths and speeds.

    A directed file lists each road twice (Sioux Falls): the reverse row is merged into the
    first, and only if it is the same road. Returns names, ends (m, 2), lengths, speeds.
    """
    links, _ = read_csv_table(lpath, [["name"], ["start"], ["end"], ["length"]])
    link_names = links["name"].astype(str).str.strip().tolist()
    starts = links["start"].astype(str).str.strip().tolist()
    ends_ = links["end"].astype(str).str.strip().tolist()
    length = numeric_column(links, "length", lpath, "length")
    raw_length = links["length"].astype(str).str.strip().tolist()
    if "free_flow_speed" in links.columns:
        speed = numeric_column(links, "free_flow_speed", lpath, "free_flow_speed")
        raw_speed = links["free_flow_speed"].astype(str).str.strip().tolist()
    else:
        speed = np.full(len(links), DEFAULT_SPEED_MPS)
        raw_speed = [str(DEFAULT_SPEED_MPS)] * len(links)
    ends = np.zeros((len(links), 2), dtype=np.int64)
    seen_names: dict[str, int] = {}
    seen_pairs: dict[tuple[int, int], int] = {}
    row_of_pair: dict[tuple[int, int], int] = {}
    merged_reverse: list[int] = []
    for k in range(len(links)):
        line = _line_of(links, k)
        for col, v in (("start", starts[k]), ("end", ends_[k])):
            if v not in index:
                raise DataError(f"unknown node id {v!r} in column {col!r}", file=str(lpath),
                                line=line, value=v)
        u, v = index[starts[k]], index[ends_[k]]
        if u == v:
            raise DataError(f"self-loop: link {link_names[k]!r} starts and ends at {starts[k]!r}",
                            file=str(lpath), line=line, value=starts[k])
        if link_names[k] in seen_names:
            raise DataError(f"duplicate link name {link_names[k]!r} (first on line "
                            f"{seen_names[link_names[k]]})", file=str(lpath), line=line,
                            value=link_names[k])
        seen_names[link_names[k]] = line
        if (u, v) in seen_pairs:
            raise DataError(f"duplicate link {link_names[k]!r} ({starts[k]!r} -> {ends_[k]!r}; "
                            f"first on line {seen_pairs[(u, v)]})", file=str(lpath), line=line,
                            value=link_names[k])
        seen_pairs[(u, v)] = line
        row_of_pair[(u, v)] = k
        if length[k] <= 0:
            raise DataError(f"non-positive length {raw_length[k]!r}", file=str(lpath),
                            line=line, value=raw_length[k])
        if speed[k] <= 0:
            raise DataError(f"non-positive free_flow_speed {raw_speed[k]!r}", file=str(lpath),
                            line=line, value=raw_speed[k])
        if (v, u) in seen_pairs:
            r = row_of_pair[(v, u)]
            if (not np.isclose(length[r], length[k])
                    or not np.isclose(speed[r], speed[k])):
                raise DataError(f"duplicate link {link_names[k]!r} ({starts[k]!r} -> "
                                f"{ends_[k]!r}) repeats the opposite-direction link on line "
                                f"{seen_pairs[(v, u)]} with a different length or speed "
                                f"(links are undirected)",
                                file=str(lpath), line=line, value=link_names[k])
            merged_reverse.append(k)
        ends[k] = (u, v)

    def line_of(k):
        return _line_of(links, k)

    _check_range(length, raw_length, MIN_LINK_LENGTH_M, MAX_LINK_LENGTH_M, "length", "m", lpath,
                 line_of)
    _check_range(speed, raw_speed, MIN_SPEED_MPS, MAX_SPEED_MPS, "free_flow_speed", "m/s",
                 lpath, line_of)
    if merged_reverse:
        keep = np.setdiff1d(np.arange(len(links)), merged_reverse)
        warnings.append(f"{lpath.name}: {len(merged_reverse)} links repeat an opposite-direction "
                        f"link and were merged into it (links are undirected)")
        ends, length, speed = ends[keep], length[keep], speed[keep]
        link_names = [link_names[k] for k in keep]
    return link_names, ends, length, speed


def _read_demand(dpath: Path, index: dict[str, int], warnings: list[str]) -> np.ndarray:
    """demand.csv: (n, n) trips per hour between known nodes; orig == dest rows are dropped."""
    dem, dcols = read_csv_table(dpath, [["orig", "orig_node"], ["dest", "dest_node"], ["volume"]])
    origs = dem[dcols["orig"]].astype(str).str.strip().tolist()
    dests = dem[dcols["dest"]].astype(str).str.strip().tolist()
    vol = numeric_column(dem, "volume", dpath, "volume")
    raw_vol = dem["volume"].astype(str).str.strip().tolist()
    n = len(index)
    demand = np.zeros((n, n))
    seen_od: dict[tuple[int, int], int] = {}
    n_diag = 0
    for k in range(len(dem)):
        line = _line_of(dem, k)
        for col, v in ((dcols["orig"], origs[k]), (dcols["dest"], dests[k])):
            if v not in index:
                raise DataError(f"unknown node id {v!r} in column {col!r}", file=str(dpath),
                                line=line, value=v)
        if vol[k] < 0:  # the file's text: a numpy scalar's repr is np.float64(-3.0)
            raise DataError(f"negative demand {raw_vol[k]!r}", file=str(dpath), line=line,
                            value=raw_vol[k])
        if vol[k] > MAX_OD_VOLUME:
            raise DataError(f"implausible demand {vol[k]:g} trips/h for one OD pair (limit "
                            f"{MAX_OD_VOLUME:g})", file=str(dpath), line=line, value=vol[k])
        i, j = index[origs[k]], index[dests[k]]
        if (i, j) in seen_od:
            raise DataError(f"duplicate OD pair {origs[k]!r} -> {dests[k]!r} (first on line "
                            f"{seen_od[(i, j)]})", file=str(dpath), line=line,
                            value=f"{origs[k]},{dests[k]}")
        seen_od[(i, j)] = line
        if i == j:
            n_diag += 1
            continue
        demand[i, j] = vol[k]
    if n_diag:
        warnings.append(f"{dpath.name}: ignored {n_diag} intra-node OD rows (orig == dest)")
    if not (demand > 0).any():
        warnings.append(f"{dpath.name}: no OD pair has positive demand (a simulation would "
                        f"generate no passengers)")
    return demand


def _transit_center(override: str | None, meta: dict, index: dict[str, int], folder: Path,
                    meta_path: Path) -> int | None:
    """The transit centre's node index: the override, else city.json's, else None."""
    tc = override if override is not None else meta.get("transit_center")
    if tc is None:
        return None
    if isinstance(tc, (dict, list, bool)):
        raise DataError(f"transit_center must be a node id, got {tc!r}", file=str(meta_path),
                        value=tc)
    tc = str(tc)
    if tc not in index:
        raise DataError(f"transit centre {tc!r} is not a node",
                        file=str(folder) if override is not None else str(meta_path), value=tc)
    return index[tc]


def _constraints_from_metadata(meta: dict, meta_path: Path, *, n_nodes: int) -> DesignConstraints:
    """city.json's "constraints" object: whole numbers >= 1 for n_routes, min_nodes, max_nodes
    (any left out, or no city.json, take the size rule `DesignConstraints.for_size`),
    min_nodes <= max_nodes."""
    c = meta.get("constraints", {})
    if not isinstance(c, dict):
        raise DataError(f"\"constraints\" must be an object like {{\"n_routes\": 16, "
                        f"\"min_nodes\": 2, \"max_nodes\": 14}}, got {c!r}", file=str(meta_path),
                        value=c)
    allowed = [f.name for f in fields(DesignConstraints)]
    values = {}
    for key, v in c.items():
        if key not in allowed:
            raise DataError(f"unknown key constraints.{key} (allowed: {', '.join(allowed)})",
                            file=str(meta_path), value=key)
        whole = (isinstance(v, int) and not isinstance(v, bool)) or (
            isinstance(v, float) and math.isfinite(v) and v == int(v))
        if not whole or v < 1:
            raise DataError(f"constraints.{key} must be a whole number >= 1, got {v!r}",
                            file=str(meta_path), value=v)
        values[key] = int(v)
    try:
        return replace(DesignConstraints.for_size(n_nodes), **values)
    except ValueError as exc:
        raise DataError(f"constraints: {exc}", file=str(meta_path), value=c) from None


_LIST_GAP = re.compile(r"[\s,]*")
_NODES_KEY = re.compile(r'"nodes"\s*:')


def _json_list_item_lines(text: str) -> list[int]:
    """Line (1-based) of each item of a top-level JSON list: the line of its "nodes" key when
    the item is an object that has one, else the line where the item starts.

    One pass over the text: newlines are counted only between consecutive items, so the cost is
    linear in the file size (counting from the start for every item made 100k routes take a
    minute).
    """
    dec = json.JSONDecoder()
    text = text.lstrip("\ufeff")
    pos = text.index("[") + 1
    lines: list[int] = []
    line, counted_to = 1, 0  # `line` is the line of text[counted_to]
    while True:
        pos = _LIST_GAP.match(text, pos).end()
        if pos >= len(text) or text[pos] == "]":
            return lines
        _, end = dec.raw_decode(text, pos)
        m = _NODES_KEY.search(text, pos, end) if text[pos] == "{" else None
        at = m.start() if m else pos
        line += text.count("\n", counted_to, at)
        counted_to = at
        lines.append(line)
        pos = end


def read_route_file(path: str | Path, city: City) -> list[tuple[str, list[int], int | None]]:
    """Parse a routes JSON file `[{"name":..., "nodes":[ids...]}]` (ids str or int).

    Returns (name, node indices, line) per route; errors name the file, the route's line and
    the value. Shared by existing-route files and designed-route files.
    """
    path = Path(path)
    require_file(path)
    data, text = _read_json(path)
    if not isinstance(data, list):
        raise DataError("expected a JSON list of routes [{\"name\": ..., \"nodes\": [...]}]",
                        file=str(path), line=1)
    if not data:
        raise DataError("no routes: the file holds an empty list", file=str(path), line=1)
    item_lines = _json_list_item_lines(text)
    out = []
    for k, item in enumerate(data):
        line = item_lines[k] if k < len(item_lines) else None
        if not isinstance(item, dict) or "nodes" not in item:
            raise DataError(f"route #{k + 1} must be an object with 'name' and 'nodes'",
                            file=str(path), line=line)
        rname = str(item.get("name", f"route {k + 1}"))
        raw = item["nodes"]
        if not isinstance(raw, list):
            raise DataError(f"route {rname!r}: 'nodes' must be a list", file=str(path), line=line)
        idx = []
        for v in raw:
            if isinstance(v, bool) or not isinstance(v, (str, int)):
                raise DataError(f"route {rname!r}: node id {v!r} must be a string or integer",
                                file=str(path), line=line, value=v)
            sid = str(v).strip()
            if sid not in city.index_of:
                raise DataError(f"route {rname!r}: unknown node id {sid!r}", file=str(path),
                                line=line, value=sid)
            idx.append(city.index_of[sid])
        out.append((rname, idx, line))
    return out


def expand_stop_sequence(city: City, stops) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """A stop sequence as a road walk: non-adjacent consecutive stops joined by the free-flow
    shortest road path (docs/model.md §2; the inserted nodes are driven through, not stops).

    Returns (walk, stop mask); ValueError when two consecutive stops have no road between them.
    """
    walk = [int(stops[0])] if len(stops) else []
    mask = [True] if len(stops) else []
    for a, b in zip(stops[:-1], stops[1:]):
        seg = [int(b)] if city.are_adjacent(a, b) else \
            [int(v) for v in city.shortest_path(int(a), int(b))[1:]]
        walk.extend(seg)
        mask.extend([False] * (len(seg) - 1) + [True])
    return tuple(walk), tuple(mask)


def check_stop_sequence(city: City, rname: str, stops: list[int], path, line) -> None:
    """The rules of a stop sequence read from a file: at least 2 stops, none repeated
    (DataError naming the file and the route's line)."""
    if len(stops) < 2:
        raise DataError(f"route {rname!r}: needs at least 2 stops, has {len(stops)}",
                        file=str(path), line=line)
    if len(set(stops)) != len(stops):
        seen: set[int] = set()
        dup = next(city.node_ids[v] for v in stops if v in seen or seen.add(v))
        raise DataError(f"route {rname!r}: stop {dup!r} appears more than once",
                        file=str(path), line=line, value=dup)


def load_existing_routes(path: str | Path, city: City) -> list[ExistingRoute]:
    """Parse a routes JSON file (`[{"name":..., "nodes":[...]}]`) as stop sequences.

    Stops must be known nodes without repeats; gaps between non-adjacent consecutive stops are
    filled with the shortest road path and reported in `city.warnings`.
    """
    routes, gaps = [], []
    for rname, stops, line in read_route_file(path, city):
        check_stop_sequence(city, rname, stops, path, line)
        where = f"{Path(path).name}, line {line}: " if line else f"{Path(path).name}: "
        for a, b in zip(stops[:-1], stops[1:]):
            if city.are_adjacent(a, b):
                continue
            try:
                gap = city.shortest_path(a, b)
            except ValueError:
                raise DataError(f"route {rname!r}: no road between consecutive stops "
                                f"{city.node_ids[a]!r} and {city.node_ids[b]!r}",
                                file=str(path), line=line) from None
            gaps.append((rname, f"{where}route {rname!r}: stops {city.node_ids[a]} -> "
                                f"{city.node_ids[b]} are not adjacent; expanded along the "
                                f"shortest road path {' -> '.join(city.ids(gap))}"))
        walk, _ = expand_stop_sequence(city, stops)
        if len(set(walk)) != len(walk):
            msg = (f"{where}route {rname!r}: the road path between its stops passes a node more "
                   f"than once")
            city.warnings.append(msg)  # said when the whole city has loaded (emit_data_warnings)
        routes.append(ExistingRoute(name=rname, stops=tuple(stops), path=tuple(walk),
                                    source=str(path) + (f", line {line}" if line else "")))
    # said when the whole city has loaded (emit_data_warnings): each gap while they are few,
    # one line for many (a feed's stops ~ 300 m apart: gaps are the rule, not news)
    if len(gaps) <= MAX_GAP_LINES:
        city.warnings.extend(msg for _, msg in gaps)
    else:
        city.warnings.append(f"{Path(path).name}: {len(gaps)} gaps between consecutive stops in "
                             f"{len({r for r, _ in gaps})} routes expanded along the shortest "
                             f"road path (the buses drive through those nodes), e.g. "
                             f"{gaps[0][1].split(': ', 1)[1]}")
    return routes


MAX_GAP_LINES = 3
"""Gaps listed one per line up to this many; more are said in one line."""


# ----------------------------------------------------------------------------------------------
# Mumford / Mandl instances
# ----------------------------------------------------------------------------------------------
def _read_lines(path: Path) -> list[tuple[int, list[str]]]:
    """Non-blank lines of a whitespace-separated text file as (1-based line number, tokens)."""
    require_file(path)
    text = _read_text(path)
    return [(i, ln.split()) for i, ln in enumerate(text.splitlines(), start=1) if ln.split()]


def _read_matrix(path: Path, n: int | None) -> tuple[np.ndarray, list[int]]:
    """An n×n whitespace-separated matrix (`Inf` allowed). Returns it and each row's line."""
    rows = _read_lines(path)
    if n is None:
        n = len(rows)
    if len(rows) > n:
        raise DataError(f"expected {n} matrix rows, found {len(rows)} (row {n + 1} is extra)",
                        file=str(path), line=rows[n][0], value=" ".join(rows[n][1])[:40])
    if len(rows) < n:
        last = rows[-1][0] if rows else 0
        raise DataError(f"expected {n} matrix rows, found {len(rows)} (file ends after line "
                        f"{last})", file=str(path), line=last + 1 if rows else None)
    mat = np.zeros((n, n))
    for r, (lineno, toks) in enumerate(rows):
        if len(toks) != n:
            raise DataError(f"expected {n} values, found {len(toks)}", file=str(path),
                            line=lineno, value=len(toks))
        for c, t in enumerate(toks):
            try:
                v = math.inf if t.lower() in ("inf", "+inf") else float(t)
            except ValueError:
                raise DataError(f"not a number: {t!r} (column {c + 1})", file=str(path),
                                line=lineno, value=t) from None
            if not math.isfinite(v) and not math.isinf(v):
                raise DataError(f"NaN value {t!r} (column {c + 1})", file=str(path),
                                line=lineno, value=t)
            if v == -math.inf:
                raise DataError(f"negative infinite value {t!r} (column {c + 1})",
                                file=str(path), line=lineno, value=t)
            mat[r, c] = v
    return mat, [ln for ln, _ in rows]


def load_mumford(folder: str | Path, instance: str, *, name: str | None = None,
                 constraints: DesignConstraints | None = None,
                 allow_disconnected: bool = False) -> City:
    """Load a Mumford/Mandl instance (`instance` is the file prefix, e.g. 'Mandl', 'Mumford3').

    Node ids are "1".."n". Link times are taken as given (minutes -> seconds); lengths are
    time × a nominal speed. Demand is the instance's (daily) trip matrix.
    """
    folder = Path(folder)
    cpath = folder / f"{instance}Coords.txt"
    tpath = folder / f"{instance}TravelTimes.txt"
    dpath = folder / f"{instance}Demand.txt"
    lines = _read_lines(cpath)
    if not lines or len(lines[0][1]) != 1:
        raise DataError("first line must be the node count",
                        file=str(cpath), line=lines[0][0] if lines else 1,
                        value=" ".join(lines[0][1]) if lines else None)
    try:
        n = int(lines[0][1][0])
        if n <= 0:
            raise ValueError
    except ValueError:
        raise DataError(f"node count must be a positive integer, found {lines[0][1][0]!r}",
                        file=str(cpath), line=lines[0][0], value=lines[0][1][0]) from None
    if len(lines) - 1 > n:
        raise DataError(f"expected {n} coordinate lines, found {len(lines) - 1}",
                        file=str(cpath), line=lines[n + 1][0], value=" ".join(lines[n + 1][1]))
    if len(lines) - 1 < n:
        raise DataError(f"expected {n} coordinate lines, found {len(lines) - 1}",
                        file=str(cpath), line=lines[-1][0] + 1)
    xy = np.zeros((n, 2))
    for r, (lineno, toks) in enumerate(lines[1:]):
        try:
            if len(toks) != 2:
                raise ValueError
            xy[r] = [float(toks[0]), float(toks[1])]
            if not np.isfinite(xy[r]).all():
                raise ValueError
            if (np.abs(xy[r]) > MAX_COORD_M).any():
                raise DataError(f"implausible coordinates {' '.join(toks)!r}: outside "
                                f"-{MAX_COORD_M:g}..{MAX_COORD_M:g}", file=str(cpath),
                                line=lineno, value=" ".join(toks))
        except ValueError:
            raise DataError(f"expected 'x y', found {' '.join(toks)!r}", file=str(cpath),
                            line=lineno, value=" ".join(toks)) from None
    times, tlines = _read_matrix(tpath, n)
    demand, dlines = _read_matrix(dpath, n)
    if not np.isfinite(demand).all():
        i, j = np.argwhere(~np.isfinite(demand))[0]
        raise DataError(f"infinite demand at row {i + 1}, column {j + 1}", file=str(dpath),
                        line=dlines[i], value=demand[i, j])
    if (demand < 0).any():
        i, j = np.argwhere(demand < 0)[0]
        raise DataError(f"negative demand {demand[i, j]:g} at row {i + 1}, column {j + 1}",
                        file=str(dpath), line=dlines[i], value=demand[i, j])
    big = demand > MAX_OD_VOLUME
    if big.any():
        i, j = np.argwhere(big)[0]
        raise DataError(f"implausible demand {demand[i, j]:g} at row {i + 1}, column {j + 1} "
                        f"(limit {MAX_OD_VOLUME:g} trips for one OD pair)", file=str(dpath),
                        line=dlines[i], value=demand[i, j])
    offdiag = ~np.eye(n, dtype=bool)
    if ((times <= 0) & offdiag).any():
        i, j = np.argwhere((times <= 0) & offdiag)[0]
        raise DataError(f"non-positive travel time {times[i, j]:g} at row {i + 1}, column "
                        f"{j + 1} (use Inf for no link)", file=str(tpath), line=tlines[i],
                        value=times[i, j])
    asym = (times != times.T) & ~(np.isclose(times, times.T))
    if asym.any():
        i, j = np.argwhere(asym)[0]
        raise DataError(f"travel-time matrix is not symmetric: row {i + 1}, column {j + 1} is "
                        f"{times[i, j]:g} but row {j + 1}, column {i + 1} is {times[j, i]:g}",
                        file=str(tpath), line=tlines[i], value=times[i, j])
    lo_min = MIN_LINK_LENGTH_M / MUMFORD_NOMINAL_SPEED_MPS / 60.0
    hi_min = MAX_LINK_LENGTH_M / MUMFORD_NOMINAL_SPEED_MPS / 60.0
    odd = offdiag & np.isfinite(times) & ((times < lo_min) | (times > hi_min))
    if odd.any():
        i, j = np.argwhere(odd)[0]
        raise DataError(f"implausible travel time {times[i, j]:g} min at row {i + 1}, column "
                        f"{j + 1}: outside {lo_min:.2g}..{hi_min:g} min (link lengths "
                        f"{MIN_LINK_LENGTH_M:g} m .. {MAX_LINK_LENGTH_M / 1000:g} km at the "
                        f"nominal {MUMFORD_NOMINAL_SPEED_MPS} m/s)", file=str(tpath),
                        line=tlines[i], value=times[i, j])
    iu, ju = np.nonzero(np.triu(np.isfinite(times), k=1))
    ends = np.stack([iu, ju], axis=1).astype(np.int64)
    t_sec = times[iu, ju] * 60.0
    node_ids = [str(i + 1) for i in range(n)]
    warnings: list[str] = []
    _check_connected(n, ends, node_ids, tpath, allow_disconnected, warnings)
    if not (demand[offdiag] > 0).any():
        warnings.append(f"{dpath.name}: no OD pair has positive demand (a simulation would "
                        f"generate no passengers)")
    city = City(name=name or instance.lower(), node_ids=node_ids, xy=xy, link_ends=ends,
                link_length=t_sec * MUMFORD_NOMINAL_SPEED_MPS,
                link_speed=np.full(len(ends), MUMFORD_NOMINAL_SPEED_MPS), demand=demand,
                link_names=[f"{a + 1}-{b + 1}" for a, b in ends], link_time_override=t_sec,
                constraints=constraints or DesignConstraints(), warnings=warnings,
                source=str(folder), source_files=[str(cpath), str(tpath), str(dpath)])
    emit_data_warnings(city)
    return city
