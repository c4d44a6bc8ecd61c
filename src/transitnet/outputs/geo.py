"""The city's coordinate reference system (CRS): x/y in metres ⇄ longitude/latitude (pyproj).

A city carries its CRS in its metadata (`City.crs`: the registry entry, or city.json's
"crs"); Bloomington's x/y are UTM zone 16N on WGS 84, EPSG:32616. A CRS is only trusted after
`check_crs_fits`: every node, converted, must be a finite point inside the CRS's published
area of use (for EPSG:32616: 90°W–84°W, northern hemisphere), so swapped axes, another
country's grid or a local x/y frame (Sioux Falls, Mandl, Mumford) is an error, not a feed in
the ocean. A UTM zone off by one cannot be caught this way (the points then lie in the
neighbouring zone's area), so the registry's CRS is also tested against the city's known
position: Bloomington's nodes land on Bloomington, Indiana (≈ 39.17 N, 86.53 W;
tests/test_gtfs.py).
"""

from __future__ import annotations

import numpy as np

from transitnet.errors import TransitnetError


def city_crs(city, override: str | None = None, *, option: str = "--crs") -> str:
    """The CRS to use for `city`: `override` (a `--crs` value) or the city's own; a clear error
    when there is none."""
    crs = override or getattr(city, "crs", None)
    if not crs:
        raise TransitnetError(f"city {city.name} has no coordinate reference system in its "
                              f"metadata (its x/y are not known to be map coordinates); give "
                              f"one with {option} EPSG:…, e.g. {option} EPSG:32616 for UTM "
                              f"zone 16N")
    return str(crs)


def _transformer(crs: str, *, option: str = "--crs", inverse: bool = False):
    import pyproj

    try:
        src = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError:
        raise TransitnetError(f"{option} {crs!r}: not a coordinate reference system pyproj "
                              f"knows (expected e.g. EPSG:32616)") from None
    wgs84 = pyproj.CRS.from_epsg(4326)
    a, b = (wgs84, src) if inverse else (src, wgs84)
    return pyproj.Transformer.from_crs(a, b, always_xy=True), src


def to_lonlat(xy, crs: str, *, option: str = "--crs") -> np.ndarray:
    """(n, 2) x/y in `crs` → (n, 2) longitude, latitude in degrees (WGS 84)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    tr, _ = _transformer(crs, option=option)
    lon, lat = tr.transform(xy[:, 0], xy[:, 1])
    return np.column_stack([lon, lat])


def from_lonlat(lonlat, crs: str, *, option: str = "--crs") -> np.ndarray:
    """(n, 2) longitude, latitude (WGS 84) → (n, 2) x/y in `crs`."""
    ll = np.asarray(lonlat, dtype=float).reshape(-1, 2)
    tr, _ = _transformer(crs, option=option, inverse=True)
    x, y = tr.transform(ll[:, 0], ll[:, 1])
    return np.column_stack([x, y])


def check_crs_fits(city, crs: str, *, option: str = "--crs") -> np.ndarray:
    """The city's nodes as lon/lat, after checking that `crs` fits them: every converted node
    finite and inside the CRS's area of use. Returns (n, 2) lon, lat."""
    _, src = _transformer(crs, option=option)
    ll = to_lonlat(city.xy, crs, option=option)
    if not np.isfinite(ll).all():
        k = int(np.flatnonzero(~np.isfinite(ll).all(axis=1))[0])
        raise TransitnetError(f"{option} {crs}: node {city.node_ids[k]} (x {city.xy[k, 0]:g}, "
                              f"y {city.xy[k, 1]:g}) has no position in it")
    area = src.area_of_use
    if area is not None:
        west, south, east, north = area.bounds
        if east < west:  # an area across the antimeridian
            inside_lon = (ll[:, 0] >= west) | (ll[:, 0] <= east)
        else:
            inside_lon = (ll[:, 0] >= west - 0.5) & (ll[:, 0] <= east + 0.5)
        inside = inside_lon & (ll[:, 1] >= south - 0.5) & (ll[:, 1] <= north + 0.5)
        if not inside.all():
            k = int(np.flatnonzero(~inside)[0])
            raise TransitnetError(
                f"{option} {crs} does not fit the coordinates of {city.name}: node "
                f"{city.node_ids[k]} (x {city.xy[k, 0]:g}, y {city.xy[k, 1]:g}) converts to "
                f"{ll[k, 1]:.4f} N, {ll[k, 0]:.4f} E, outside the CRS's area of use "
                f"({area.name}: {west:g}..{east:g} E, {south:g}..{north:g} N)")
    return ll
