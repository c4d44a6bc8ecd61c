"""What the commands share: loading a city and a route network from the command line's words,
the simulation settings of the fast-mode switches, the atomic JSON write, and `simulate`.

Lives in the command-line package (not in `sim/`): the simulator knows nothing of the command line.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from rich.console import Console

from transitnet.atomic import atomic_path
from transitnet.errors import RouteError, TransitnetError
from transitnet.cli.io_guard import city_input_files, refuse_overwriting_inputs

console = Console()
"""The commands' console (stdout); errors and warnings go to cli.errors' stderr console."""


def print_json(obj) -> None:
    """A JSON object on stdout (the --json form of a command's table)."""
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


LINK_TIMES_CHOICES = {"congested": "uxsim", "free": "free"}
"""`--link-times` → `SimConfig.link_times`: congested = the time-dependent table of one cached
car-only UXsim run of the scenario, free = free-flow link times."""


def load_city_arg(city: str, *, allow_disconnected: bool = False):
    """The city named on the command line (registry name or folder)."""
    from transitnet.data import load_city

    if allow_disconnected:
        return load_city(city, allow_disconnected=True)
    return load_city(city)


def require_demand(c) -> None:
    """`data.city.require_demand` (imported when used: the command line starts fast)."""
    from transitnet.data.city import require_demand as check

    check(c)


def check_scenario_options(**options) -> None:
    """`sim.scenario.check_scenario_options` (imported when used)."""
    from transitnet.sim.scenario import check_scenario_options as check

    check(**options)


def design_constraints(c, n_routes=None, min_nodes=None, max_nodes=None):
    """The city's design constraints (K, L_min, L_max) with any command-line overrides."""
    over = {k: v for k, v in (("n_routes", n_routes), ("min_nodes", min_nodes),
                              ("max_nodes", max_nodes)) if v is not None}
    for k, v in over.items():
        if v < 1:
            raise TransitnetError(f"--{k.replace('_', '-')} must be at least 1, got {v}")
    try:
        cons = replace(c.constraints, **over)
    except ValueError:
        cons = None
    if cons is None or cons.min_nodes > cons.max_nodes:
        lo = over.get("min_nodes", c.constraints.min_nodes)
        hi = over.get("max_nodes", c.constraints.max_nodes)
        raise TransitnetError(f"min nodes {lo} exceeds max nodes {hi}")
    return cons


def load_network_arg(c, routes: str, *, design_rules: bool, constraints=None):
    """The network of `--routes`, with one rule check for every source. With `design_rules`,
    a routes file and a GTFS feed are held to the design constraints (the city's unless
    given): the same network gives the same verdict and message from either. `existing` -> the
    city's published routes (stop sequences), held to constraints only where the command line
    changed them from the city's (the city's own L_max is a rule for new designs, which its
    published routes need not meet)."""
    from transitnet.network import RouteNetwork, load_routes_json

    if design_rules and constraints is None:
        constraints = c.constraints
    if routes == "existing":
        if not c.existing_routes:
            raise RouteError(f"city {c.name} has no existing routes (its folder has no "
                             f"existing_routes.json); give a routes file with --routes")
        net = RouteNetwork.existing(c).validate(None)
        if design_rules and constraints != c.constraints:
            try:
                net.validate(constraints)
            except RouteError as exc:
                raise RouteError(f"existing routes of {c.name}: {exc}", route=exc.route) from None
        return net
    from transitnet.outputs.gtfs_import import is_gtfs_source

    if is_gtfs_source(routes):  # a GTFS feed: its trip patterns as stop sequences, like existing
        return load_gtfs_arg(c, routes, constraints=constraints if design_rules else None)
    return load_routes_json(routes, c, constraints=constraints if design_rules else None)


def load_gtfs_arg(c, routes: str, constraints=None):
    """`--routes feed.zip` / `gtfs:PATH`: the feed's trip patterns as routes (stops matched to
    the nearest road node; the distances are reported on stderr, so --json output stays
    clean), held to `constraints` (DesignConstraints) where given."""
    from rich.console import Console

    from transitnet.outputs.gtfs_import import gtfs_path, read_gtfs_network

    from transitnet.outputs.console_text import plain

    net, report = read_gtfs_network(gtfs_path(routes), c, constraints=constraints)
    Console(stderr=True).print(plain(report.line(c)), highlight=False, soft_wrap=True)
    return net


BUDGET_OPTIONS = {"fleet_budget": "--fleet-budget",
                  "cost_per_vehicle_hour": "--cost-per-vehicle-hour",
                  "cost_per_vehicle_km": "--cost-per-vehicle-km"}
"""Command-line options of the fleet budget and the unit operating costs."""


def _with_option_names(make, settings: dict):
    """Build settings; a bad budget or unit cost is one line naming its option."""
    from transitnet.network.service import SettingsError

    try:
        return make()
    except SettingsError as exc:
        for field_name, option in BUDGET_OPTIONS.items():
            if f".{field_name} " in str(exc):
                raise TransitnetError(f"{option} must be "
                                      + ("a whole number of vehicles >= 1"
                                         if field_name == "fleet_budget"
                                         else "a finite number >= 0")
                                      + f", got {settings.get(field_name)!r}") from None
        raise


def parse_fleet_budget(text: str):
    """One `--fleet-budget` value: 'existing' or a whole number of vehicles >= 1."""
    t = str(text).strip()
    if t == "existing":
        return t
    from transitnet.data.limits import MAX_VEHICLES

    if t.isascii() and t.isdigit() and len(t) <= 12 and 1 <= int(t) <= MAX_VEHICLES:
        return int(t)
    raise TransitnetError(f"--fleet-budget must be a whole number of vehicles in "
                          f"1..{MAX_VEHICLES:,} or 'existing', got {t[:40]!r}"
                          + ("…" if len(t) > 40 else ""))


def service_settings_from_options(**settings):
    """The network rules' ServiceSettings with the command line's budget/unit costs."""
    from transitnet.network.service import ServiceSettings

    return _with_option_names(lambda: ServiceSettings(**settings), settings)


def sim_config_from_options(*, link_times: str = "congested", bus_queueing: bool = True,
                            uxsim_steps: bool = True, **settings):
    """A SimConfig from the fast-mode switches of `simulate`/`experiment` (defaults: the
    SimConfig defaults); other SimConfig fields (the fleet budget and unit costs among them)
    pass through `settings`."""
    from transitnet.sim import SimConfig

    if link_times not in LINK_TIMES_CHOICES:
        raise TransitnetError(f"--link-times must be one of {', '.join(LINK_TIMES_CHOICES)}, "
                              f"got {link_times!r}")
    return _with_option_names(
        lambda: SimConfig(link_times=LINK_TIMES_CHOICES[link_times],
                          fast_bus_queueing=bus_queueing, fast_uxsim_steps=uxsim_steps,
                          **settings), settings)


def write_json_atomic(path, obj, *, option: str = "--json") -> None:
    """Write `obj` as indented JSON, atomically; a missing folder or a folder at `path` is a
    one-line error before anything is computed or written."""
    path = Path(path)
    check_output_file(path, option=option)
    with atomic_path(path, make_parents=False) as tmp:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")


def check_output_file(path, *, option: str, inputs=()) -> None:
    """An output file path a command can write: its folder exists, it is not a folder, and it
    is none of the command's `inputs`."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise TransitnetError(f"{option} {path}: is a folder, expected a file")
    if parent.exists() and not parent.is_dir():
        raise TransitnetError(f"{option} {path}: {parent} is a file, not a folder")
    if not parent.is_dir():
        raise TransitnetError(f"{option}: folder {parent} does not exist")
    refuse_overwriting_inputs(path, inputs, option=option)


def simulate_command(console, *, city, routes, alpha, mode, seed, json_out, engine,
                     link_times="congested", bus_queueing=True, uxsim_steps=True,
                     allow_disconnected=False, fleet_budget=None, cost_per_vehicle_hour=0.0,
                     cost_per_vehicle_km=0.0) -> dict:
    """`transitnet simulate`: every check before the run, the run, the table, the JSON."""
    from rich.table import Table

    from transitnet.sim import evaluate
    from transitnet.sim.evaluate import warmup
    from transitnet.sim.metrics import summary_table_caption, summary_table_rows

    check_scenario_options(alpha=alpha, seed=seed, mode=mode, engine=engine)
    cfg = sim_config_from_options(link_times=link_times, bus_queueing=bus_queueing,
                                  uxsim_steps=uxsim_steps, uxsim_engine=engine,
                                  progress=(mode == "uxsim"), fleet_budget=fleet_budget,
                                  cost_per_vehicle_hour=cost_per_vehicle_hour,
                                  cost_per_vehicle_km=cost_per_vehicle_km)
    c = load_city_arg(city, allow_disconnected=allow_disconnected)
    if json_out:  # before the run: a wrong output path must not cost a simulation
        check_output_file(json_out, option="--json",
                          inputs=city_input_files(c) + ([] if routes == "existing" else [routes]))
    require_demand(c)
    net = load_network_arg(c, routes, design_rules=False)
    if fleet_budget is not None and fleet_budget < net.n_routes:  # before any simulation
        raise TransitnetError(f"--fleet-budget {fleet_budget} is below the {net.n_routes} "
                              f"routes of {routes} (every route needs a vehicle)")
    warmup()
    if mode == "fast" and cfg.link_times == "uxsim":  # the cached car-only table is start-up
        from transitnet.sim.linktable import car_link_table

        car_link_table(c, alpha, seed, cfg)
    res = evaluate(c, net, alpha=alpha, mode=mode, seed=seed, config=cfg)
    out = {"city": c.name, "routes_source": routes, **res.to_json()}
    from transitnet.outputs.console_text import plain

    t = Table(title=plain(f"{c.name}: {net.n_routes} routes from {routes}, α = {alpha:g}, {mode} "
                          f"mode, seed {seed}" + (f", fleet budget {fleet_budget}"
                                                  if fleet_budget is not None else "")),
              show_header=False, caption=summary_table_caption(res))
    for label, value in summary_table_rows(res):
        t.add_row(label, value)
    console.print(t)
    if json_out:
        write_json_atomic(json_out, out)
        console.print(plain(f"wrote {json_out}"), highlight=False)
    return out
