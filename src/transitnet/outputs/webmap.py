"""The interactive map of a route network (folium / Leaflet): `transitnet map`.

Each route is a coloured line (the tab20 colours of the PNG maps and the GTFS feed) with a
popup: name, stops, length, frequency, vehicles and riders (boardings in a fast simulation of
the network at the map's α and seed; `route_table`). Layers, each toggleable: the road
network, the routes, the stops, the transit centre, the OD demand by origin (a circle per node,
area ∝ trips/h starting there; hidden at first) and, with `compare`, a second network (dashed).

Where the city has a CRS (`City.crs`, `transitnet.outputs.geo`) the map is in longitude /
latitude on an OpenStreetMap basemap; otherwise it is plain x/y on Leaflet's simple CRS
(no tiles), scaled so that the city spans 256 map units (one tile at zoom 0: Leaflet's simple
CRS has no zoom below 0 without a tile layer, so the city must fit at zoom ≥ 0).

**Offline**: folium pages load Leaflet from a CDN. `page_html` inlines Leaflet's script and
style sheet and jQuery (folium's popups call `$`) from a local copy, looked for in this order:
`$TRANSITNET_LEAFLET_DIR` / `$TRANSITNET_JQUERY_DIR` (an override), the `XStatic-Leaflet` /
`XStatic-jQuery` packages (ordinary dependencies of transitnet, so every pip install has them),
Debian's `libjs-leaflet` / `libjs-jquery`. The page then needs no network except for the basemap
tiles (without them the vector layers are still drawn). Only these two are used (circle
markers, no icon fonts, no Bootstrap). Where no copy is found at all (a stripped install),
`missing_scripts` says so: report.html then shows the static PNG map instead of an empty box,
and `transitnet map` says in one line that its page needs the internet.
Leaflet is BSD-2-Clause (© Volodymyr Agafonkin, CloudMade), jQuery MIT (© OpenJS Foundation);
report.html's footer credits them.

**Escaping**: names come from data files (route, stop, city and file names). folium puts a
tooltip's or popup's text raw into a JavaScript template literal, so `</script>`, `${…}` or
`<img onerror=…>` in a name would run; here every tooltip and popup is our own element
(`SafeTooltip`, `SafePopup`) whose HTML is built with `html_text` and handed to Leaflet as a
`js_string` literal, and layer names (shown by Leaflet's layer list as HTML) are escaped too
(`transitnet.outputs.escape`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from transitnet.outputs.escape import html_text, js_string

LOCAL_JS = {  # folium's name → (environment variable, XStatic module, Debian folder, script,
    #                              style sheet)
    "leaflet": ("TRANSITNET_LEAFLET_DIR", "xstatic.pkg.leaflet", "/usr/share/javascript/leaflet",
                "leaflet.js", "leaflet.css"),
    "jquery": ("TRANSITNET_JQUERY_DIR", "xstatic.pkg.jquery", "/usr/share/javascript/jquery",
               "jquery.min.js", None),
}
"""Where local copies of the two scripts a map needs are looked for (module doc)."""
LIBRARY_NAMES = {"leaflet": "Leaflet", "jquery": "jQuery"}
"""How messages name the two scripts."""


def _xstatic_dir(module: str) -> Path | None:
    """The data folder of an installed XStatic package (None when it is not installed)."""
    import importlib

    try:
        return Path(importlib.import_module(module).BASE_DIR)
    except (ImportError, AttributeError, TypeError):
        return None


def _candidates(name: str) -> list[Path]:
    var, module, debian, _, _ = LOCAL_JS[name]
    out = []
    env = os.environ.get(var)
    if env:
        out.append(Path(env))
    xs = _xstatic_dir(module)
    if xs is not None:
        out.append(xs)
    out.append(Path(debian))
    return out


@dataclass
class RouteInfo:
    """What a route's popup says."""

    name: str
    stops: int
    nodes: int
    length_km: float
    one_way_min: float
    frequency: float
    vehicles: int
    riders: int | None
    first: str
    last: str


def route_table(city, network, *, alpha: float, service=None, seed: int = 0,
                riders: bool = True, sim_config=None) -> list[RouteInfo]:
    """Per route: stops, length, frequency and vehicles (the frequency rule with the fleet
    budget of `service`) and, with `riders`, its boardings in one fast simulation (`sim_config`
    or the default `SimConfig` with `service`'s budget)."""
    from transitnet.network.frequencies import budget_frequencies
    from transitnet.sim import SimConfig, evaluate

    if sim_config is None:
        budget = getattr(service, "fleet_budget", None)
        sim_config = SimConfig(fleet_budget=budget)
    service = sim_config
    fr = budget_frequencies(city, network, alpha, service=service)
    counts = None
    if riders:
        _, _, state = evaluate(city, network, alpha=alpha, mode="fast", seed=seed,
                               config=sim_config, record=True, return_state=True)
        counts = np.bincount(state.boardings()["route"].astype(np.int64),
                             minlength=network.n_routes)
    lengths = network.route_lengths_m()
    times = network.route_times(service.dwell_s)
    out = []
    for k, r in enumerate(network.routes):
        out.append(RouteInfo(name=r.name or f"route {k + 1}", stops=r.n_stops, nodes=len(r.nodes),
                             length_km=float(lengths[k]) / 1000.0,
                             one_way_min=float(times[k]) / 60.0, frequency=float(fr.freq[k]),
                             vehicles=int(fr.vehicles[k]),
                             riders=None if counts is None else int(counts[k]),
                             first=city.node_ids[r.stop_nodes[0]],
                             last=city.node_ids[r.stop_nodes[-1]]))
    return out


def map_coords(city, crs: str | None):
    """(n, 2) [lat, lon] of every node with a CRS (checked), else scaled [y, x] for Leaflet's
    simple CRS; and whether there is a basemap."""
    if crs:
        from transitnet.outputs.geo import check_crs_fits

        ll = check_crs_fits(city, crs)
        return ll[:, ::-1].copy(), True
    xy = np.asarray(city.xy, dtype=float)
    lo = xy.min(axis=0)
    span = float(np.max(xy.max(axis=0) - lo)) or 1.0
    p = (xy - lo) * (256.0 / span)
    return p[:, ::-1].copy(), False


def _popup_html(info: RouteInfo, label: str, alpha: float, seed: int) -> str:
    rows = [("network", label), ("stops", f"{info.stops}" + (
        f" (+{info.nodes - info.stops} driven through)" if info.nodes > info.stops else "")),
            ("from – to", f"node {info.first} – node {info.last}"),
            ("length", f"{info.length_km:.2f} km"), ("one-way time", f"{info.one_way_min:.1f} min"),
            ("frequency", f"{info.frequency:g} buses/h per direction"),
            ("vehicles", str(info.vehicles))]
    if info.riders is not None:
        rows.append(("riders", f"{info.riders:,} boardings (fast simulation, α = {alpha:g}, "
                               f"seed {seed})"))
    body = "".join(f"<tr><th style='text-align:left;padding-right:6px'>{html_text(k)}</th>"
                   f"<td>{html_text(v)}</td></tr>" for k, v in rows)
    return f"<b>{html_text(info.name)}</b><table style='font-size:12px'>{body}</table>"


def _bound_class(kind: str):
    """A folium element class that binds escaped HTML to its parent layer as a tooltip or
    popup, the HTML passed as a safe JavaScript string literal (module doc)."""
    from branca.element import MacroElement
    from jinja2 import Template

    class Bound(MacroElement):
        _template = Template("{% macro script(this, kwargs) %}\n"
                             "{{ this._parent.get_name() }}.bind" + kind
                             + "({{ this.content }}, {{ this.options }});\n{% endmacro %}")

        def __init__(self, content_html: str, options: dict):
            super().__init__()
            self._name = f"Safe{kind}"
            self.content = js_string(content_html)
            self.options = json.dumps(options)

    return Bound


_BOUND: dict = {}


def _bound(kind: str, content_html: str, options: dict):
    if kind not in _BOUND:
        _BOUND[kind] = _bound_class(kind)
    return _BOUND[kind](content_html, options)


def SafeTooltip(text: str, **options):
    """A tooltip showing `text` as text (never as HTML or script)."""
    return _bound("Tooltip", f"<div>{html_text(text)}</div>", {"sticky": True, **options})


def SafePopup(content_html: str, **options):
    """A popup of `content_html`, HTML whose data strings were escaped with `html_text`."""
    return _bound("Popup", content_html, options)


def _layer(name: str, show: bool):
    """A toggleable layer; its name is shown by Leaflet's layer list as HTML: escaped."""
    import folium

    return folium.FeatureGroup(name=html_text(name), show=show)


def _add_network(fg, city, network, pts, infos, *, label, alpha, seed, dashed=False,
                 colours=None):
    import folium

    from transitnet.outputs.gtfs import route_colours

    colours = colours or ["#" + c for c, _ in route_colours(network.n_routes)]
    for k, (r, info) in enumerate(zip(network.routes, infos)):
        line = folium.PolyLine(pts[list(r.nodes)].tolist(), color=colours[k],
                               weight=5 if not dashed else 4, opacity=0.85,
                               dash_array="8 6" if dashed else None)
        line.add_child(SafeTooltip(f"{label}: {info.name}"))
        line.add_child(SafePopup(_popup_html(info, label, alpha, seed), maxWidth=360))
        line.add_to(fg)


def build_map(city, network, *, alpha: float, crs: str | None = None, compare=None,
              label: str = "routes", compare_label: str = "compare", seed: int = 0,
              riders: bool = True, sim_config=None, title: str | None = None,
              collapsed_layers: bool = False):
    """The folium Map of `network` (and `compare`) on `city`; see the module doc."""
    import folium

    pts, basemap = map_coords(city, crs)
    infos = route_table(city, network, alpha=alpha, seed=seed, riders=riders,
                        sim_config=sim_config)
    if basemap:
        m = folium.Map(tiles="OpenStreetMap", control_scale=True, prefer_canvas=False)
    else:
        m = folium.Map(crs="Simple", tiles=None, zoom_start=1, control_scale=False)
    # only Leaflet and jQuery: no Bootstrap or icon fonts (see the module doc: inlined offline)
    m.default_js = [js for js in m.default_js if js[0] in LOCAL_JS]
    m.default_css = [css for css in m.default_css if css[0] == "leaflet_css"]

    roads = _layer("road network", show=True)
    segs = [pts[list(e)].tolist() for e in np.asarray(city.link_ends)]
    folium.PolyLine(segs, color="#9a9a9a", weight=1.5, opacity=0.7).add_to(roads)
    roads.add_to(m)

    demand = _layer("OD demand by origin (trips/h)", show=False)
    tot = np.asarray(city.origin_totals, dtype=float)
    top = float(tot.max()) if tot.size and tot.max() > 0 else 1.0
    for v in np.flatnonzero(tot > 0):
        folium.CircleMarker(pts[v].tolist(), radius=float(3 + 17 * np.sqrt(tot[v] / top)),
                            color="#d62728", weight=1, fill=True, fill_opacity=0.35).add_child(
            SafeTooltip(f"node {city.node_ids[v]}: {tot[v]:,.0f} trips/h start here")
        ).add_to(demand)
    demand.add_to(m)

    fg = _layer(f"{label} ({network.n_routes} routes)", show=True)
    _add_network(fg, city, network, pts, infos, label=label, alpha=alpha, seed=seed)
    fg.add_to(m)
    if compare is not None:
        cinfos = route_table(city, compare, alpha=alpha, seed=seed, riders=riders,
                             sim_config=sim_config)
        cg = _layer(f"{compare_label} ({compare.n_routes} routes, dashed)", show=True)
        _add_network(cg, city, compare, pts, cinfos, label=compare_label, alpha=alpha,
                     seed=seed, dashed=True,
                     colours=["#333333" if k % 2 else "#7f3fbf" for k in range(compare.n_routes)])
        cg.add_to(m)

    stops = _layer("stops", show=True)
    served: dict[int, list[str]] = {}
    for info, r in zip(infos, network.routes):
        for v in r.stop_nodes:
            served.setdefault(int(v), []).append(info.name)
    for v, names in sorted(served.items()):
        folium.CircleMarker(pts[v].tolist(), radius=3, color="#222222", weight=1, fill=True,
                            fill_color="#ffffff", fill_opacity=1.0).add_child(
            SafeTooltip(f"stop {city.node_ids[v]}: {', '.join(names)}")).add_to(stops)
    stops.add_to(m)
    if city.transit_center is not None:
        tc = _layer("transit centre", show=True)
        v = int(city.transit_center)
        folium.CircleMarker(pts[v].tolist(), radius=10, color="#000000", weight=3, fill=True,
                            fill_color="#ffd700", fill_opacity=1.0).add_child(
            SafeTooltip(f"transit centre (node {city.node_ids[v]})")).add_to(tc)
        tc.add_to(m)
    folium.LayerControl(collapsed=collapsed_layers).add_to(m)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    m.fit_bounds([lo.tolist(), hi.tolist()])
    head = title or f"{city.name}: {label}"
    sub = (f"{network.n_routes} routes, α = {alpha:g}"
           + (f"; compare: {compare_label}" if compare is not None else "")
           + ("" if basemap else "; plain x/y (the city has no CRS)"))
    m.get_root().html.add_child(folium.Element(
        f"<div id='transitnet-title' style='position:fixed;bottom:44px;left:10px;z-index:1000;"
        f"background:rgba(255,255,255,0.9);padding:4px 8px;border-radius:4px;"
        f"font:13px sans-serif'><b>{html_text(head)}</b><br>{html_text(sub)}</div>"))
    return m


def local_dir(name: str) -> Path | None:
    """The first folder (module doc: override, XStatic, Debian) that holds `name`'s script and
    style sheet, or None."""
    _, _, _, js, css = LOCAL_JS[name]
    for d in _candidates(name):
        if (d / js).is_file() and (css is None or (d / css).is_file()):
            return d
    return None


def local_script(name: str) -> tuple[str, str | None] | None:
    """(script, style sheet or None) of a local copy of folium's `name` script, or None."""
    d = local_dir(name)
    if d is None:
        return None
    _, _, _, js, css = LOCAL_JS[name]
    return _read_copy(d / js), None if css is None else _read_copy(d / css)


def _read_copy(path: Path) -> str:
    """A local copy's text; one error naming the file when it is not UTF-8 (an override
    folder that holds something else)."""
    from transitnet.errors import TransitnetError

    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise TransitnetError(f"{path}: not UTF-8 text (byte {exc.start}), not a copy of "
                              f"{path.name}") from None


def missing_scripts() -> list[str]:
    """The scripts a map needs of which no local copy exists (empty: pages draw offline)."""
    return [name for name in LOCAL_JS if local_dir(name) is None]


MISSING_NOTE = ("no local copy of {names} was found (pip install XStatic-Leaflet XStatic-jQuery, "
                "or set $TRANSITNET_LEAFLET_DIR / $TRANSITNET_JQUERY_DIR)")


def missing_note() -> str | None:
    """One line saying which scripts are missing and how to get them (None: none missing)."""
    miss = missing_scripts()
    return MISSING_NOTE.format(names=" and ".join(LIBRARY_NAMES[m] for m in miss)) if miss else None


def _inline_images(css: str, folder: Path | None) -> str:
    """Leaflet's style sheet names its images (the layer-control icon, markers) relative to
    itself: inline them as data URIs so that the page stays self-contained."""
    import base64
    import re

    if folder is None:
        return css

    def data_uri(m):
        p = folder / m.group(1)
        if not p.is_file():
            return m.group(0)
        mime = "image/svg+xml" if p.suffix == ".svg" else f"image/{p.suffix[1:]}"
        return f"url(data:{mime};base64,{base64.b64encode(p.read_bytes()).decode()})"

    return re.sub(r"url\((images/[A-Za-z0-9_.-]+)\)", data_uri, css)


def page_html(m) -> str:
    """The map as one HTML page; Leaflet and jQuery inlined where local copies exist (module
    doc), else loaded from folium's CDN addresses."""
    text = m.get_root().render()
    urls = dict(m.default_js)
    css_urls = dict(m.default_css)
    for name in LOCAL_JS:
        local = local_script(name)
        if local is None or name not in urls:
            continue
        js, css = local
        text = text.replace(f'<script src="{urls[name]}"></script>',
                            "<script>" + js.replace("</script", "<\\/script") + "</script>")
        if css is not None and f"{name}_css" in css_urls:
            css = _inline_images(css, local_dir(name))
            text = text.replace(f'<link rel="stylesheet" href="{css_urls[name + "_css"]}"/>',
                                f"<style>{css}</style>")
    return text


def write_map_html(m, path) -> None:
    from transitnet.atomic import atomic_write_text

    atomic_write_text(Path(path), page_html(m))
