"""results.csv of an experiment: its columns, the checked reading of a table a run left (every
row complete, numeric, well keyed, its design file unchanged; a damaged row reported with file
and line and recomputed, a table without its columns refused untouched), the atomic rewrite,
and a row's metric columns from a simulation's JSON.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from transitnet.atomic import atomic_write_text
from transitnet.errors import TransitnetError
from transitnet.experiments.grid import (DESIGN_HASH_COLUMN, KEY_COLUMNS, METRIC_COLUMNS,
                                         REQUIRED_COLUMNS, fmt_alpha)
from transitnet.experiments.run_folder import design_name, sha256_file

# ----------------------------------------------------------------------------------------------
# results.csv
# ----------------------------------------------------------------------------------------------
def read_rows(path: Path) -> list[dict]:
    """All rows of a CSV (no checks; see `read_results` for the checked table)."""
    if not Path(path).is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_results(path: Path, out: Path | None = None) -> tuple[list[dict], list[str]]:
    """The rows of results.csv that can be trusted, and a message per row that cannot.

    A row is bad when it is cut short or too long, has a non-numeric reward or metric, a
    malformed key, a key that appears twice (every copy is bad), or (with `out`) a design file
    that is missing or differs from the one the row was computed from. A header without a
    needed column, or a file that is not UTF-8, raises TransitnetError (the file is left as is).
    """
    path = Path(path)
    if not path.is_file():
        return [], []
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TransitnetError(f"{path}: not UTF-8 text (byte {exc.start}); move it away to "
                              f"recompute every row") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader)
    except StopIteration:
        return [], []  # an empty file holds no rows
    except csv.Error as exc:
        raise TransitnetError(f"{path}, line 1: unreadable header ({exc})") from None
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise TransitnetError(f"{path}, line 1: column {dup[0]!r} appears twice in the header; "
                              f"move the file away to recompute every row")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise TransitnetError(f"{path}, line 1: no column {', '.join(map(repr, missing))} in "
                              f"the header; move the file away to recompute every row")
    candidates, problems = [], []
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            problems.append(f"{path}, line {reader.line_num}: unreadable row ({exc})")
            continue
        line = reader.line_num
        if not fields:
            continue  # a blank line
        if len(fields) != len(header):
            problems.append(f"{path}, line {line}: {len(fields)} fields, the header has "
                            f"{len(header)} (a row cut short or run together)")
            continue
        row = dict(zip(header, fields))
        why = _row_problem(row)
        if why:
            problems.append(f"{path}, line {line}: {why}")
            continue
        candidates.append((line, row))
    lines_of: dict = {}
    for line, row in candidates:
        lines_of.setdefault(tuple(row[k] for k in KEY_COLUMNS), []).append(line)
    rows = []
    for line, row in candidates:
        key = tuple(row[k] for k in KEY_COLUMNS)
        if len(lines_of[key]) > 1:
            problems.append(f"{path}, line {line}: the row {'/'.join(key)} appears on lines "
                            f"{', '.join(map(str, lines_of[key]))}")
            continue
        if out is not None:
            dpath = Path(out) / "designs" / f"{design_name(key)}.json"
            if not dpath.is_file():
                problems.append(f"{path}, line {line}: its design file {dpath} is missing")
                continue
            if sha256_file(dpath) != row[DESIGN_HASH_COLUMN]:
                problems.append(f"{path}, line {line}: its design file {dpath} is not the one "
                                f"the row was computed from (sha256 differs)")
                continue
        rows.append(row)
    return rows, problems


def _row_problem(row: dict) -> str | None:
    designer, alpha, init, seed = (row[k] for k in KEY_COLUMNS)
    if not designer or not init:
        return "empty designer or init"
    try:
        if fmt_alpha(float(alpha)) != alpha or not 0 < float(alpha) <= 1:
            return f"alpha {alpha!r} is not a modal split in (0, 1] spelled as the runner does"
    except ValueError:
        return f"alpha {alpha!r} is not a number"
    if not (seed.isdigit() and str(int(seed)) == seed):
        return f"seed {seed!r} is not a whole number"
    for col in ("reward",) + METRIC_COLUMNS:
        try:
            v = float(row[col])
        except ValueError:
            return f"{col} {row[col]!r} is not a number"
        if col == "reward" and not math.isfinite(v):
            return f"reward {row[col]!r} is not a finite number"
    h = row[DESIGN_HASH_COLUMN]
    if len(h) != 64 or any(ch not in "0123456789abcdef" for ch in h):
        return f"{DESIGN_HASH_COLUMN} {h!r} is not a SHA-256"
    return None


def write_rows(path: Path, rows: list[dict]) -> None:
    """Rewrite the whole CSV (header = union of keys, first-seen order) atomically."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in cols})
    atomic_write_text(path, buf.getvalue())



def flatten_metrics(js: dict) -> dict:
    """`SimulationResult.to_json()` → flat scalar columns (nested dicts dotted, lists dropped).

    The simulation settings (`config`) are left out: they are the same for every row and
    recorded once, in experiment.json."""
    out: dict = {}
    for k, v in js.items():
        if k in ("alpha", "config"):
            continue
        if k == "seed":
            k = "sim_seed"
        if k == "mode":
            k = "eval_mode"
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if isinstance(v2, (int, float, str, bool)) or v2 is None:
                    out[f"{k}.{k2}"] = v2
        elif isinstance(v, (list, tuple)):
            continue
        else:
            out[k] = v
    return out


def mean_rows(rows: list[dict]) -> dict:
    if len(rows) == 1:
        return rows[0]
    out = {}
    for k in rows[0]:
        vals = [r.get(k) for r in rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out[k] = sum(vals) / len(vals)
        else:
            out[k] = " ".join(str(v) for v in vals) if len(set(map(str, vals))) > 1 else vals[0]
    return out


