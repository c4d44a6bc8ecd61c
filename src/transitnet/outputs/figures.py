"""Figures without pyplot: matplotlib's object API (`Figure`), so that no library call switches
the process's backend or keeps a figure alive in pyplot's global registry.

Every PNG of transitnet is drawn here or with these helpers: the static route map (paper
Figure 2 style; also report.html's map where no Leaflet copy exists), and the saving of a
figure (atomic file, or bytes for a page).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from transitnet.atomic import atomic_path


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize, squeeze: bool = True):
    """(figure, axes) like `pyplot.subplots`, without pyplot."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=squeeze)


def colormap(name: str):
    """A registered matplotlib colormap by name ("tab10", "tab20")."""
    import matplotlib

    return matplotlib.colormaps[name]


def save_png(fig, path, *, dpi: int = 110, tight: bool = True) -> None:
    """Write `fig` as a PNG, atomically (a reader never sees half a file); `tight` crops it to
    what is drawn."""
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", **({"bbox_inches": "tight"} if tight else {}))


def png_bytes(fig, *, dpi: int = 100) -> bytes:
    """`fig` as PNG bytes (embedded in a page)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, bbox_inches="tight", format="png")
    return buf.getvalue()


def plot_map(city, network, path, *, title: str = "") -> None:
    """Base network in grey, each route in its own colour, the transit centre marked."""
    save_png(map_figure(city, network, title=title), path)


def map_figure(city, network, *, title: str = ""):
    """The figure of `plot_map`."""
    from matplotlib.collections import LineCollection

    xy = np.asarray(city.xy, dtype=float) / 1000.0
    fig, ax = new_figure(figsize=(7, 7))
    segs = xy[np.asarray(city.link_ends)]
    ax.add_collection(LineCollection(segs, colors="#c8c8c8", linewidths=1.0, zorder=1))
    ax.scatter(xy[:, 0], xy[:, 1], s=8, color="#a0a0a0", zorder=2)
    cmap = colormap("tab20")
    routes = list(network.routes)
    for k, r in enumerate(routes):
        p = xy[list(r.nodes)]
        ax.plot(p[:, 0], p[:, 1], color=cmap(k % 20), linewidth=2.2, alpha=0.85, zorder=3,
                solid_capstyle="round", label=r.name or f"route {k + 1}")
        ax.scatter(p[[0, -1], 0], p[[0, -1], 1], s=18, color=cmap(k % 20), zorder=4)
    if city.transit_center is not None:
        c = xy[city.transit_center]
        ax.scatter([c[0]], [c[1]], marker="*", s=320, color="black", edgecolor="white",
                   linewidth=1.2, zorder=5, label="transit centre")
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    sub = (f"{len(routes)} routes · {network.nodes_covered} nodes · {network.edges_used} edges"
           f" ({network.edges_shared} shared)")
    ax.set_title(f"{title}\n{sub}" if title else sub, fontsize=9)
    if len(routes) <= 20:
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig
