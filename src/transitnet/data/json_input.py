"""The one JSON reader for files a user hands us (routes, existing_routes.json, city.json, run
records, policy metadata): legal but hostile JSON is one DataError naming the file and line.

Python's json module accepts what no transitnet file holds and fails on some of it with a
traceback (issue 17): nesting 100,000 deep (RecursionError), an integer of thousands of digits
(ValueError from the int-to-string limit, or later when the id is printed), a file of any size
(read whole into memory), NaN/Infinity literals, duplicate keys (the last silently wins) and
escapes of unpaired surrogates (text that cannot be printed or written as UTF-8). Each is
refused here, with the limits stated below.
"""

from __future__ import annotations

import json
import json.scanner
import os
import re
from pathlib import Path

import numpy as np

from transitnet.errors import DataError

MAX_JSON_BYTES = 64 * 2**20
"""Largest JSON file read (64 MiB; checked with os.stat before reading). A routes file of 100,000
routes of 30 stops is about 25 MiB; the other files are far smaller."""

MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays/objects (a routes file needs 3, an experiment record under 10);
well inside Python's recursion limit."""

MAX_INT_DIGITS = 100
"""Longest integer literal (digits): node ids and counts are far shorter, and Python refuses to
convert integers of over 4300 digits to text."""

MAX_DUPLICATE_SCAN_CHARS = 8 * 2**20
"""A duplicate key's line is found by a second, pure-Python parse, done for files up to this
size (larger ones are still refused, naming the key but not the line)."""

_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
_SURROGATE_ESCAPE = re.compile(r'(?<!\\)(?:\\\\)*\\u([dD][89a-fA-F][0-9a-fA-F]{2})')
_ANY_SURROGATE_ESCAPE = re.compile(r'\\u[dD][89a-fA-F]')
_CONSTANT = re.compile(r"-?(?:NaN|Infinity)")
_LONG_NUMBER = re.compile(r"[0-9]{%d,}" % (MAX_INT_DIGITS + 1))


class _Refused(Exception):
    """Raised inside a json hook; `locate(text)` finds the offending position afterwards."""

    def __init__(self, message: str, pattern: re.Pattern | None = None, key: str | None = None):
        super().__init__(message)
        self.message, self.pattern, self.key = message, pattern, key


def _line_at(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _skeleton(text: str) -> str:
    """`text` with every string literal emptied: brackets and numbers inside strings do not
    count. Valid JSON strings hold no raw newline, so line numbers are kept."""
    return _STRING.sub('""', text)


def _too_deep_line(skeleton: str, limit: int) -> int | None:
    """Line where the nesting first exceeds `limit` (None when it never does); vectorised
    over the brackets only, so a large flat file costs little."""
    raw = np.frombuffer(skeleton.encode("utf-8", "surrogatepass"), np.uint8)
    opens = (raw == ord("[")) | (raw == ord("{"))
    if np.count_nonzero(opens) <= limit:
        return None
    pos = np.flatnonzero(opens | (raw == ord("]")) | (raw == ord("}")))
    depth = np.cumsum(np.where(opens[pos], 1, -1).astype(np.int32))
    deep = np.flatnonzero(depth > limit)
    if not len(deep):
        return None
    return int(np.count_nonzero(raw[:pos[deep[0]]] == ord("\n"))) + 1


def _lone_surrogate(text: str) -> tuple[str, int] | None:
    """The first `\\uD800`-style escape in `text` that is not half of a surrogate pair, and its
    position; None when there is none."""
    if _ANY_SURROGATE_ESCAPE.search(text) is None:  # the common case, 10x faster to rule out
        return None
    ms = list(_SURROGATE_ESCAPE.finditer(text))
    k = 0
    while k < len(ms):
        code = int(ms[k].group(1), 16)
        if code <= 0xDBFF and k + 1 < len(ms) and ms[k + 1].start() == ms[k].end() \
                and len(ms[k + 1].group(0)) == 6 and int(ms[k + 1].group(1), 16) >= 0xDC00:
            k += 2  # a high surrogate followed at once by a low one: one character
            continue
        return "\\u" + ms[k].group(1), ms[k].end() - 6
    return None


def _finite_float(s: str) -> float:
    v = float(s)
    if v in (float("inf"), float("-inf")):
        raise _Refused(f"number {s[:40]} is out of range (not a finite number)",
                       re.compile(re.escape(s)))
    return v


def _constant(name: str):
    raise _Refused(f"{name} is not a number JSON allows (write a finite number or null)",
                   _CONSTANT)


def _unique_keys(pairs):
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set = set()
        dup = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise _Refused(f"duplicate key {dup!r} in one object (which value is meant?)", key=dup)
    return d


def _duplicate_key_line(text: str, key: str) -> int | None:
    """Line of the second `key` of the first object that repeats it, by a pure-Python parse
    that knows where each object starts (the C parser's hooks are not told)."""
    if len(text) > MAX_DUPLICATE_SCAN_CHARS:
        return None
    dec = json.JSONDecoder(object_pairs_hook=_unique_keys, parse_constant=lambda c: None)
    parse_object = dec.parse_object
    found: list[int] = []

    def located(s_and_end, *args):
        try:
            return parse_object(s_and_end, *args)
        except _Refused:
            if not found:
                s, start = s_and_end
                pat = re.compile(re.escape(json.dumps(key)) + r"\s*:")
                hits = [m.start() for m in pat.finditer(s, start)]
                found.append(hits[1] if len(hits) > 1 else start - 1)
            raise

    dec.parse_object = located
    dec.scan_once = json.scanner.py_make_scanner(dec)
    try:
        dec.decode(text)
    except (_Refused, ValueError, RecursionError):
        pass
    return _line_at(text, found[0]) if found else None


_TYPE_NAMES = {dict: "an object", list: "a list", str: "a string", int: "a number",
               float: "a number", bool: "true or false", type(None): "null"}
_EXPECTED = {dict: "a JSON object", list: "a JSON list"}


def parse_json_text(text: str, source: str, *, expect: type | None = None,
                    allow_nan: bool = False, own_record: bool = False):
    """Parse JSON `text` read from `source` (a file name, for messages) within the limits
    above; `expect` (dict or list): the top level's type. DataError naming source and line.

    `own_record`: a file transitnet wrote (experiment.json, a training config, policy meta),
    whose strings may hold a path the user typed with bytes that are not UTF-8: json.dumps
    writes those as lone surrogate escapes, which are then read back as they were written."""
    text = text.lstrip("\ufeff")
    lone = None if own_record else _lone_surrogate(text)
    if lone is not None:
        esc, pos = lone
        raise DataError(f"text escape {esc} is half of a surrogate pair (not a character); "
                        f"text in this file must be valid Unicode", file=source,
                        line=_line_at(text, pos), value=esc)
    skeleton = _skeleton(text)
    deep = _too_deep_line(skeleton, MAX_JSON_DEPTH)
    if deep is not None:
        raise DataError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels", file=source,
                        line=deep)
    long = _LONG_NUMBER.search(skeleton)  # a regex, not a parse_int hook: 5x faster
    if long is not None:
        digits = long.group()
        raise DataError(f"number of {len(digits)} digits (at most {MAX_INT_DIGITS}): "
                        f"{digits[:20]}…", file=source, line=_line_at(skeleton, long.start()))
    hooks = dict(parse_float=_finite_float, object_pairs_hook=_unique_keys)
    if not allow_nan:
        hooks["parse_constant"] = _constant
    try:
        data = json.loads(text, **hooks)
    except json.JSONDecodeError as exc:
        raise DataError(f"invalid JSON: {exc.msg} (column {exc.colno})", file=source,
                        line=exc.lineno) from None
    except RecursionError:  # not reached within MAX_JSON_DEPTH; kept as the last guard
        raise DataError("JSON nested too deeply", file=source) from None
    except _Refused as exc:
        if exc.key is not None:
            line = _duplicate_key_line(text, exc.key)
        else:
            m = exc.pattern.search(skeleton)
            line = _line_at(skeleton, m.start()) if m else None
        raise DataError(exc.message, file=source, line=line) from None
    if expect is not None and not isinstance(data, expect):
        raise DataError(f"expected {_EXPECTED[expect]} at the top level, found "
                        f"{_TYPE_NAMES.get(type(data), type(data).__name__)}", file=source,
                        line=1)
    return data


def read_json_file(path, *, expect: type | None = None, max_bytes: int = MAX_JSON_BYTES,
                   allow_nan: bool = False, own_record: bool = False):
    """Read and parse the JSON file `path` (UTF-8, a BOM tolerated) within the limits above.

    Returns (data, text); the text is for callers that find lines of items in it."""
    path = Path(path)
    if path.is_dir():
        raise DataError("is a folder, expected a file", file=str(path))
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise DataError("file not found", file=str(path)) from None
    except OSError as exc:
        raise DataError(f"cannot read file ({exc.strerror or exc})", file=str(path)) from None
    if size > max_bytes:
        raise DataError(f"file of {size / 2**20:.1f} MiB is larger than the {max_bytes / 2**20:g} "
                        f"MiB a JSON input may be", file=str(path))
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)  # the file may have grown since the stat
        if len(raw) > max_bytes:
            raise DataError(f"file is larger than the {max_bytes / 2**20:g} MiB a JSON input "
                            f"may be", file=str(path))
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                        file=str(path)) from None
    except OSError as exc:
        raise DataError(f"cannot read file ({exc.strerror or exc})", file=str(path)) from None
    return parse_json_text(text, str(path), expect=expect, allow_nan=allow_nan,
                           own_record=own_record), text
