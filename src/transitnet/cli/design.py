"""`transitnet design`: a trained policy designs a network for one city, α and init.

Every check comes before the work: the policy (`learn.shipped.resolve_policy`, then the file
itself: missing, corrupt, other feature or edge dimensions), the scenario, the city, the output
path (never one of the inputs). Then the design (greedy, or the best of N samples by the fast
evaluator's R_final), the routes file (atomic), one evaluation of the design (the simulate
command's table) and, with --json, the metrics and the design's provenance.
"""

from __future__ import annotations

from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import INITS, MODES
from transitnet.cli.io_guard import city_input_files
from transitnet.cli.support import (check_output_file, check_scenario_options, console,
                                    load_city_arg, require_demand, sim_config_from_options,
                                    write_json_atomic)
from transitnet.data.limits import MAX_SAMPLES, check_count
from transitnet.errors import TransitnetError
from transitnet.outputs.console_text import plain


def design_command(console, *, policy: str, city: str, alpha: float, init: str, seed: int,
                   samples: int, out: str, mode: str = "fast", sim_seed: int = 0,
                   json_out: str | None = None) -> dict:
    from rich.table import Table

    from transitnet.data.city import DesignConstraints
    from transitnet.designers import DesignConfig
    from transitnet.designers.learned import learned_design
    from transitnet.learn.shipped import open_policy
    from transitnet.sim import evaluate
    from transitnet.sim.metrics import summary_table_caption, summary_table_rows

    check_scenario_options(alpha=alpha, seed=seed, mode=mode, evaluation=False)
    check_scenario_options(alpha=alpha, seed=sim_seed, seed_option="--sim-seed")
    check_count("--samples", samples, 1, MAX_SAMPLES)
    opened = open_policy(policy)  # a bad name or file fails here, before the city is read
    loaded, path, sha = opened.loaded, opened.path, opened.sha256
    from transitnet.sim.scenario import training_seed_clash

    if training_seed_clash(loaded.meta, [sim_seed]):
        from rich.console import Console

        from transitnet.outputs.console_text import labelled

        Console(stderr=True).print(labelled(
            "warning:", "yellow", f"--sim-seed {sim_seed} is the simulation seed the policy "
            f"{path} was trained on: its metrics there are on passenger draws it learned; "
            f"evaluate on another seed (e.g. --sim-seed 1)"), highlight=False, soft_wrap=True)
    c = load_city_arg(city)
    inputs = city_input_files(c) + [str(path)]
    check_output_file(out, option="--out", inputs=inputs)
    if json_out:
        check_output_file(json_out, option="--json", inputs=inputs + [out])
    require_demand(c)
    if init == "transit_center" and c.transit_center is None:
        raise TransitnetError(f"city {c.name} has no transit centre; use --init random")
    cfg = DesignConfig(init=init, alpha=alpha, sim_config=sim_config_from_options(),
                       progress=False)
    net, info = learned_design(c, cfg, seed, samples=samples, policy_path=path)
    cons = c.constraints
    if info["short_routes"]:
        raise TransitnetError(
            f"the policy's network has {info['short_routes']} route(s) shorter than the city's "
            f"{cons.min_nodes} nodes (dead ends); nothing written; try --samples N (networks "
            f"with every route long enough are preferred) or another policy")
    net.validate(DesignConstraints(cons.n_routes, cons.min_nodes, cons.max_nodes))
    net.save_routes_json(out)
    res = evaluate(c, net, alpha=alpha, mode=mode, seed=sim_seed,
                   config=sim_config_from_options(progress=(mode == "uxsim")))
    how = ("greedy (argmax)" if samples == 1 else
           f"best of {samples} samples (sample {info['sample']}) by fast R_final, "
           f"simulation seed {info['sim_seed']}")
    t = Table(title=plain(f"{c.name}: {net.n_routes} routes by policy {policy}, α = {alpha:g}, "
                          f"init {init}, seed {seed}; {mode} mode, simulation seed {sim_seed}"),
              show_header=False,  # names and paths are text, not markup
              caption=summary_table_caption(res))
    for label, value in summary_table_rows(res):
        t.add_row(label, value)
    console.print(t)
    console.print(f"design: {how}; R_final (fast, seed {info['sim_seed']}) "
                  f"{info['r_final']:.3f}; Ψ = {info['psi']:.4f}, ω = {info['omega']:.4f}; "
                  f"{info['fast_simulations']} fast simulations", highlight=False)
    console.print(plain(f"policy {path} (sha256 {sha[:12]}…); wrote {out}"), highlight=False)
    result = {"city": c.name, "policy": str(path), "policy_sha256": sha, "alpha": alpha,
              "init": init, "seed": seed, "samples": samples, "routes_file": str(out),
              "design": {k: info[k] for k in ("sample", "r_final", "psi", "omega", "sigma", "tau",
                                              "episode_return", "fast_simulations", "sim_seed",
                                              "r_finals") if k in info},
              "evaluation": res.to_json()}
    if json_out:
        write_json_atomic(json_out, result)
        console.print(plain(f"wrote {json_out}"), highlight=False)
    return result


@user_errors
def design_cmd(policy: str = typer.Option(..., "--policy",
                                          help="shipped policy name (e.g. bloomington-a0.3-random), "
                                               "a policy.pt file or a training RUN_DIR"),
               city: str = typer.Option(..., "--city", help="registry name or city folder"),
               alpha: float = typer.Option(..., "--alpha", help="modal split α (share by bus)"),
               init: Literal[INITS] = typer.Option("transit_center", "--init",
                                        help="route start: transit_center | random"),
               seed: int = typer.Option(0, "--seed", help="design seed (random starts, samples)"),
               samples: int = typer.Option(1, "--samples",
                                           help="1: greedy (argmax); N > 1: best of N sampled "
                                                "networks by the fast evaluator's R_final"),
               out: str = typer.Option(..., "--out", help="routes JSON file to write"),
               mode: Literal[MODES] = typer.Option("fast", "--mode",
                                        help="evaluation of the design: fast | uxsim"),
               sim_seed: int = typer.Option(0, "--sim-seed", help="evaluation simulation seed"),
               json_out: Optional[str] = typer.Option(None, "--json",
                                                      help="write the metrics and provenance JSON here")):
    """Design a route network with a trained policy; print Ψ, ω and the metrics."""
    design_command(console, policy=policy, city=city, alpha=alpha, init=init, seed=seed,
                   samples=samples, out=out, mode=mode, sim_seed=sim_seed, json_out=json_out)


def register(app: typer.Typer) -> None:
    """Add `design` to the main app."""
    app.command("design")(design_cmd)
