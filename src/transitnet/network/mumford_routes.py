"""Parser for Mumford's published route-set files (CEC 2013 supplement, MATLAB syntax).

The files list blocks of `routeset(k).route = [ids ...];` under a `%Best ... passenger/operator`
comment, below a heading naming the instance ("Mandl 6 routes", "Mumford0 routes", ...). Ids are
1-based, which are exactly our node ids "1".."n" for these instances.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from transitnet.errors import DataError

_ROUTE = re.compile(r"^\s*routeset\((\d+)\)\.route\s*=\s*\[([^\]]*)\]\s*;?\s*$")
_INSTANCE = re.compile(r"\b(mandl|mumford\s*[0-3])\b", re.IGNORECASE)


@dataclass
class PublishedRouteSet:
    instance: str  # registry name: mandl, mumford0..3
    perspective: str  # "passenger" | "operator"
    routes: list[list[str]] = field(default_factory=list)  # node ids
    line: int = 0  # line of the block's comment

    @property
    def key(self) -> str:
        return f"{self.instance}-{len(self.routes)}-{self.perspective}"


def parse_mumford_routes(path) -> list[PublishedRouteSet]:
    """All route sets in one file, in file order."""
    path = Path(path)
    if not path.is_file():
        raise DataError("file not found", file=str(path))
    sets: list[PublishedRouteSet] = []
    instance: str | None = None
    cur: PublishedRouteSet | None = None
    for lineno, raw in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        m = _ROUTE.match(line)
        if m:
            if cur is None:
                raise DataError("route outside a '%Best ...' block", file=str(path), line=lineno)
            ids = m.group(2).split()
            if not ids or not all(t.isdigit() for t in ids):
                raise DataError(f"bad route {m.group(2)!r}", file=str(path), line=lineno)
            if int(m.group(1)) != len(cur.routes) + 1:
                raise DataError(f"route number {m.group(1)} out of order", file=str(path),
                                line=lineno)
            cur.routes.append(ids)
            continue
        im = _INSTANCE.search(line)
        if line.startswith("%"):
            low = line.lower()
            persp = "passenger" if "passenger" in low else "operator" if "operator" in low else None
            if persp is None:
                raise DataError(f"block comment names no perspective: {line!r}", file=str(path),
                                line=lineno)
            inst = im.group(1).lower().replace(" ", "") if im else instance
            if inst is None:
                raise DataError("route block before any instance heading", file=str(path),
                                line=lineno)
            cur = PublishedRouteSet(inst, persp, line=lineno)
            sets.append(cur)
        elif im:
            instance = im.group(1).lower().replace(" ", "")
    return [s for s in sets if s.routes]
