"""Writing a `City` as a city folder (README *Data formats*), the way every command reads one.

The folder is built in a temporary sibling and moved into place at the end, so a failed or
interrupted write never leaves a half-built city behind; an existing folder is refused (a city
someone may have edited is not overwritten).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.data.city import City
from transitnet.errors import TransitnetError


def city_tables(city: City) -> dict[str, pd.DataFrame]:
    """nodes, links and demand (positive OD pairs) as the loaders read them."""
    ids = list(city.node_ids)
    nodes = pd.DataFrame({"name": ids, "x": city.xy[:, 0], "y": city.xy[:, 1]})
    ends = np.asarray(city.link_ends)
    names = city.link_names or [f"l{k + 1}" for k in range(len(ends))]
    links = pd.DataFrame({"name": names, "start": [ids[i] for i in ends[:, 0]],
                          "end": [ids[j] for j in ends[:, 1]], "length": city.link_length,
                          "free_flow_speed": city.link_speed})
    pairs = city.od_pairs
    demand = pd.DataFrame({"orig": [ids[i] for i in pairs[:, 0]],
                           "dest": [ids[j] for j in pairs[:, 1]], "volume": city.od_volume})
    return {"nodes": nodes, "links": links, "demand": demand}


def city_metadata(city: City) -> dict:
    c = city.constraints
    meta = {"name": city.name,
            "transit_center": (None if city.transit_center is None
                               else city.node_ids[int(city.transit_center)]),
            "constraints": {"n_routes": c.n_routes, "min_nodes": c.min_nodes,
                            "max_nodes": c.max_nodes}}
    if city.crs:
        meta["crs"] = city.crs
    if city.timezone:
        meta["timezone"] = city.timezone
    return {k: v for k, v in meta.items() if v is not None}


def write_city_folder(city: City, out, *, extra_files: dict[str, str] | None = None) -> Path:
    """Write `city` into the new folder `out` (and `extra_files`, name -> text, e.g. a build
    report); returns it."""
    out = Path(out)
    if out.exists():
        raise TransitnetError(f"--out {out}: already exists; choose a new folder (a city folder "
                              f"is never overwritten)")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise TransitnetError(f"--out {out}: its folder {parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        for name, df in city_tables(city).items():
            df.to_csv(tmp / f"{name}.csv", index=False, float_format="%.10g")
        if city.existing_routes:
            routes = [{"name": r.name, "nodes": city.ids(r.stops)} for r in city.existing_routes]
            (tmp / "existing_routes.json").write_text(json.dumps(routes, indent=1) + "\n")
        (tmp / "city.json").write_text(json.dumps(city_metadata(city), indent=2) + "\n")
        for name, text in (extra_files or {}).items():
            (tmp / name).write_text(text)
        os.chmod(tmp, 0o777 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
