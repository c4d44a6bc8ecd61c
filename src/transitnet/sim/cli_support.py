"""`transitnet simulate`: argument checks, the run, the Rich table and the atomic JSON write."""

from __future__ import annotations

import json
from pathlib import Path

from transitnet.atomic import atomic_path
from transitnet.errors import TransitnetError


def write_json_atomic(path, obj) -> None:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise TransitnetError(f"--json: folder {parent} does not exist")
    with atomic_path(path, make_parents=False) as tmp:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")


def simulate_command(console, load_city, load_network, *, city, routes, alpha, mode, seed,
                     json_out, engine) -> dict:
    from rich.table import Table

    from transitnet.sim import SimConfig, evaluate
    from transitnet.sim.evaluate import MODES
    from transitnet.sim.metrics import summary_table_rows

    if mode not in MODES:
        raise TransitnetError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
    if engine not in ("python", "cpp"):
        raise TransitnetError(f"--engine must be python or cpp, got {engine!r}")
    if not 0.0 <= alpha <= 1.0:
        raise TransitnetError(f"--alpha must be in [0, 1], got {alpha}")
    if seed < 0:
        raise TransitnetError(f"--seed must be >= 0, got {seed}")
    c = load_city(city)
    net = load_network(c, routes, design_rules=False)
    if net.n_routes == 0:
        raise TransitnetError(f"{routes}: no routes")
    cfg = SimConfig(uxsim_engine=engine, progress=(mode == "uxsim"))
    from transitnet.sim.evaluate import warmup

    warmup()
    if mode == "fast" and cfg.link_times == "uxsim":  # the cached car-only table is start-up
        from transitnet.sim.linktable import car_link_table

        car_link_table(c, alpha, seed, cfg)
    res = evaluate(c, net, alpha=alpha, mode=mode, seed=seed, config=cfg)
    out = {"city": c.name, "routes_source": routes, **res.to_json()}
    t = Table(title=f"{c.name}: {net.n_routes} routes from {routes}, α = {alpha:g}, {mode} mode, "
                    f"seed {seed}", show_header=False)
    for label, value in summary_table_rows(res):
        t.add_row(label, value)
    console.print(t)
    if json_out:
        write_json_atomic(json_out, out)
        console.print(f"wrote {json_out}", highlight=False)
    return out
