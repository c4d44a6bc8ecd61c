"""Building UXsim worlds of a city (docs/model.md §11): every link both ways, one lane, UXsim defaults
except the jam density, which is `SimConfig.jam_density` (default UXsim's 0.2 veh/m).

UXsim node names are the node indices as strings; UXsim link names are the *directed* link
indices of `city.directed_edges` (link l driven from link_ends[l,0] to link_ends[l,1] is "l",
the other way "l+m"), so a link table or a bus route maps to UXsim without lookups by id.
"""

from __future__ import annotations

import contextlib
import io
import warnings

import numpy as np

from transitnet.sim.config import SimConfig


def cpp_available() -> bool:
    try:
        import uxsim.uxsim_cpp  # noqa: F401
    except Exception:  # pragma: no cover - depends on the platform wheel
        return False
    return True


@contextlib.contextmanager
def quiet_uxsim():
    """Calls into UXsim without its prints and warnings, and without its one change to global
    state: its analyzer (made with the C++ World, or by the Python engine's first step) sets
    matplotlib's font family, so every figure drawn later in the process changed its font and
    an experiment's maps differed with whether a UXsim run came first in their process.
    matplotlib's settings are restored on exit (`rc_context`)."""
    import matplotlib

    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), \
            matplotlib.rc_context():
        warnings.simplefilter("ignore")
        yield


def build_world(city, config: SimConfig, *, cpp: bool, seed: int, tmax: float | None = None,
                name: str = "transitnet"):
    """A UXsim World with the city's nodes and both directions of every link.

    Made under `quiet_uxsim` (UXsim's C++ World sets matplotlib's font when it is made)."""
    import uxsim

    tmax = config.horizon_s if tmax is None else tmax
    with quiet_uxsim():
        W = uxsim.World(name=name, deltan=config.delta_n, reaction_time=config.reaction_time_s,
                        tmax=tmax, print_mode=0, save_mode=0, show_mode=0, show_progress=0,
                        vehicle_logging_timestep_interval=-1, random_seed=int(seed), cpp=cpp)
        for i in range(city.n_nodes):
            W.addNode(str(i), float(city.xy[i, 0]), float(city.xy[i, 1]))
        m = city.n_links
        speed = city.link_length / city.link_time  # honours link_time_override
        jam = float(config.jam_density)  # the fast mover's link capacities use it too
        for l in range(m):
            u, v = int(city.link_ends[l, 0]), int(city.link_ends[l, 1])
            L, s = float(city.link_length[l]), float(speed[l])
            W.addLink(str(l), str(u), str(v), L, s, jam_density=jam, number_of_lanes=1)
            W.addLink(str(l + m), str(v), str(u), L, s, jam_density=jam, number_of_lanes=1)
    return W


def add_cars(W, platoons) -> None:
    """Add each car platoon as one UXsim vehicle (route choice: UXsim's default DUO)."""
    o = platoons.origin.astype(str)
    d = platoons.dest.astype(str)
    t = np.asarray(platoons.t, dtype=float)
    for i in range(t.shape[0]):
        W.addVehicle(o[i], d[i], float(t[i]))


def link_actual_times(W, n_dir_links: int) -> np.ndarray:
    """(2m, TSIZE) actual travel time of a vehicle entering each directed link at each step."""
    rows = []
    for l in range(n_dir_links):
        link = W.get_link(str(l))
        rows.append(np.asarray(link.traveltime_actual, dtype=float))
    return np.vstack(rows)
