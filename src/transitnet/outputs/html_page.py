"""Self-contained HTML pages: the building blocks of every report.html, and the page of a
simulation (`transitnet simulate --report`); an experiment's page is `experiments.reports`.

Self-contained: the figures are PNGs embedded as base64 data, the interactive maps are
folium pages embedded as `<iframe srcdoc>` (Leaflet inlined where a local copy exists, see
`transitnet.outputs.webmap`), the tables are HTML. The page can be mailed or opened from disk;
only a map's basemap tiles need the network.

Every page ends with the command that produced it.

Names from data (city, route, file names) are escaped for where they land
(`transitnet.outputs.escape`); a map runs in `<iframe sandbox="allow-scripts">`: its script
has no access to the report page, its cookies or storage, and cannot navigate it.
"""

from __future__ import annotations

import base64
import html
import os
import shlex
import sys
from pathlib import Path

import numpy as np

from transitnet.atomic import atomic_write_text
from transitnet.outputs.escape import html_text

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;margin:24px auto;
max-width:1280px;padding:0 16px;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:4px}h2{margin-top:32px;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:8px 0 16px;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 8px}th{background:#f3f3f3}
td{text-align:right}td:first-child,th:first-child{text-align:left}
img.figure{max-width:100%;border:1px solid #eee;margin:8px 0}
.maps{display:grid;grid-template-columns:repeat(auto-fill,minmax(560px,1fr));gap:16px}
.maps figure{margin:0}.maps figcaption{font-size:13px;margin:4px 0}
iframe.map{width:100%;height:460px;border:1px solid #ccc}
pre.command{background:#f6f6f6;padding:8px;white-space:pre-wrap;word-break:break-all}
.muted{color:#666;font-size:13px}
"""


# ----------------------------------------------------------------------------------------------
# building blocks
# ----------------------------------------------------------------------------------------------
def invocation(argv=None) -> str:
    """The command line of this process as the user typed it (`transitnet …`); from Python (a
    test, a notebook) the program and its arguments as they are."""
    argv = list(sys.argv if argv is None else argv) or ["python"]
    if os.path.basename(argv[0]) == "transitnet":
        return shlex.join(["transitnet", *argv[1:]])
    return shlex.join(["python", *argv])


def png_tag(source, alt: str) -> str:
    """An <img> with the PNG embedded (`source`: a path or the bytes)."""
    data = Path(source).read_bytes() if not isinstance(source, (bytes, bytearray)) else source
    return (f'<img class="figure" alt="{html_text(alt)}" '
            f'src="data:image/png;base64,{base64.b64encode(data).decode()}">')


def fig_png(fig) -> bytes:
    """A figure as the PNG bytes of a page (`outputs.figures.png_bytes`)."""
    from transitnet.outputs.figures import png_bytes

    return png_bytes(fig)


def map_iframe(folium_map, caption: str) -> str:
    """A folium map as a self-contained <iframe srcdoc> with a caption."""
    from transitnet.outputs.webmap import page_html

    doc = html.escape(page_html(folium_map), quote=True)
    return (f'<figure><figcaption>{html_text(caption)}</figcaption>'
            f'<iframe class="map" sandbox="allow-scripts" title="{html_text(caption)}" '
            f'srcdoc="{doc}"></iframe></figure>')


def network_map(city, network, caption: str, **build) -> str:
    """The interactive map of `network` where Leaflet and jQuery can be inlined; else (a
    stripped install: `webmap.missing_scripts`) the static PNG map of the same network with one
    line saying why, never an empty box that would wait for a CDN."""
    from transitnet.outputs.webmap import build_map, missing_note

    note = missing_note()
    if note is None:
        return map_iframe(build_map(city, network, **build), caption)
    from transitnet.outputs.figures import map_figure

    png = fig_png(map_figure(city, network, title=caption))
    return (f"<figure class='static-map'><figcaption>{html_text(caption)}</figcaption>"
            f"{png_tag(png, 'map: ' + caption)}<p class='muted'>static map: the interactive "
            f"one is not drawn because {html_text(note)}</p></figure>")


def table_html(header, rows) -> str:
    head = "".join(f"<th>{html_text(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html_text(c)}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def markdown_html(text: str) -> str:
    """A summary.md / frontier.md as HTML (python-markdown with its tables extension; raw HTML
    in the text, e.g. from a city name, stays text)."""
    from transitnet.outputs.escape import markdown_html as safe

    return safe(text)


def page(title: str, sections: list[str], command: str) -> str:
    from transitnet import __version__

    import re

    heads = re.findall(r"<h2>(.*?)</h2>", "".join(sections))
    ids = [f"s{k}" for k in range(len(heads))]
    k = iter(ids)
    sections = [re.sub(r"<h2>", lambda _: f"<h2 id='{next(k)}'>", sec) for sec in sections]
    nav = " · ".join(f"<a href='#{i}'>{h.split(':')[0]}</a>" for i, h in zip(ids, heads))
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html_text(title)}</title><style>{CSS}</style></head><body>"
            f"<h1>{html_text(title)}</h1>"
            + (f"<p class='muted'>{nav} · <a href='#command'>Command</a></p>" if heads else "")
            + "\n".join(sections)
            + "<h2>Command</h2><p class='muted'>This page was produced by:</p>"
            f"<pre class='command' id='command'>{html_text(command)}</pre>"
            f"<p class='muted'>transitnet {html_text(__version__)}"
            + (" · interactive maps drawn with Leaflet (BSD-2-Clause) and jQuery (MIT), inlined"
               if "<iframe class=\"map\"" in "".join(sections) else "")
            + "</p></body></html>\n")


def write_page(path, title: str, sections: list[str], command: str) -> None:
    atomic_write_text(Path(path), page(title, sections, command))


# ----------------------------------------------------------------------------------------------
# a simulation
# ----------------------------------------------------------------------------------------------
SIM_ROWS = ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min",
            "route_efficiency", "fleet_size", "bus_utilization", "demand_served", "psi", "omega",
            "vehicle_hours_per_h", "vehicle_km_per_h", "operating_cost_per_h",
            "wait_pax_hours_per_h", "in_vehicle_pax_hours_per_h")


def route_figure(infos, title: str) -> bytes:
    """Riders and vehicles per route, two bar panels."""
    from transitnet.outputs.figures import colormap, new_figure

    names = [i.name for i in infos]
    fig, axes = new_figure(1, 2, figsize=(12, 3.6))
    x = np.arange(len(infos))
    cmap = colormap("tab20")
    colours = [cmap(k % 20) for k in range(len(infos))]
    axes[0].bar(x, [i.riders or 0 for i in infos], color=colours)
    axes[0].set_title("riders per route (boardings in the simulation)", fontsize=10)
    axes[1].bar(x, [i.vehicles for i in infos], color=colours)
    axes[1].set_title("vehicles per route", fontsize=10)
    for ax in axes:
        ax.set_xticks(x)
        # parse_math off: a '$' in a route name is text, not a (possibly broken) formula
        ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7, parse_math=False)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=11, parse_math=False)
    fig.tight_layout()
    return fig_png(fig)


def simulation_sections(city, network, result: dict, *, label: str, alpha: float, mode: str,
                        seed: int, sim_config) -> list[str]:
    """Metrics, per-route table and figure, the map (and the real network's beside it)."""
    from transitnet.network.routes import RouteNetwork
    from transitnet.outputs.webmap import route_table
    from transitnet.sim.metrics import METRIC_LABELS, NO_COST_SENTENCE, has_unit_costs

    crs = getattr(city, "crs", None)
    rows = []
    costed = has_unit_costs(sim_config)
    for k in SIM_ROWS:
        if k == "operating_cost_per_h" and not costed:
            continue  # no unit costs: a row of zeros says nothing (the note below says so)
        m = METRIC_LABELS[k]
        v = result.get(k)
        rows.append((f"{m.title} {m.better}", "–" if v is None else m.fmt.format(v)))
    p = result.get("passengers", {})
    rows.append(("Passengers generated / completed / boarded",
                 f"{p.get('generated', 0):,} / {p.get('completed', 0):,} / "
                 f"{p.get('boarded', 0):,}"))
    secs = [f"<p>{html_text(city.name)}: {network.n_routes} routes from "
            f"<b>{html_text(label)}</b>, α = {alpha:g}, {html_text(mode)} mode, seed {seed}"
            + (f", fleet budget {sim_config.fleet_budget}" if sim_config.fleet_budget else "")
            + "</p>", "<h2>Metrics</h2>", table_html(("metric", "value"), rows)]
    if not costed:
        secs.append(f"<p class='muted'>{html_text(NO_COST_SENTENCE)}</p>")
    infos = route_table(city, network, alpha=alpha, seed=seed, sim_config=sim_config)
    secs += ["<h2>Routes</h2>",
             table_html(("route", "stops", "length (km)", "one-way (min)",
                         "buses/h per direction", "vehicles", "riders (fast simulation)"),
                        [(i.name, i.stops, f"{i.length_km:.2f}", f"{i.one_way_min:.1f}",
                          f"{i.frequency:g}", i.vehicles, f"{i.riders:,}") for i in infos]),
             png_tag(route_figure(infos, f"{label}: riders and vehicles per route"),
                     "riders and vehicles per route")]
    maps = [network_map(city, network, f"{label} (α = {alpha:g})", alpha=alpha, crs=crs,
                        label=label, seed=seed, sim_config=sim_config, collapsed_layers=True)]
    if label != "existing" and city.existing_routes:
        real = RouteNetwork.existing(city)
        maps.append(network_map(city, real, f"the real network (α = {alpha:g})", alpha=alpha,
                                crs=crs, label="existing", seed=seed, sim_config=sim_config,
                                collapsed_layers=True))
    secs += ["<h2>Map</h2><p class='muted'>Click a route for its popup; the layer list "
             "toggles roads, stops, the transit centre and the OD demand by origin.</p>",
             f"<div class='maps'>{''.join(maps)}</div>"]
    return secs


def write_simulation_report(path, city, network, result: dict, *, label: str, alpha: float,
                            mode: str, seed: int, sim_config, command: str | None = None) -> None:
    secs = simulation_sections(city, network, result, label=label, alpha=alpha, mode=mode,
                               seed=seed, sim_config=sim_config)
    write_page(path, f"transitnet simulation: {city.name}, {label}", secs,
               command or invocation())
