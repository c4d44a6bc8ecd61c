"""`transitnet design`: a trained policy designs a network for one city, α and init — alone
(greedy, best of N samples) or steering a tree search (`--search mcts --sim-budget N`); or the
genetic algorithm at a simulation budget (`--search genetic`).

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


SEARCHES = ("mcts", "genetic")


def design_command(console, *, policy: str | None, city: str, alpha: float, init: str,
                   seed: int, samples: int, out: str, mode: str = "fast", sim_seed: int = 0,
                   json_out: str | None = None, search: str | None = None,
                   sim_budget: int | None = None) -> dict:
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
    if search is not None and search not in SEARCHES:
        raise TransitnetError(f"--search: unknown search {search!r}; choose one of "
                              f"{', '.join(SEARCHES)}")
    if sim_budget is not None:
        from transitnet.data.limits import MAX_EVALUATIONS

        check_count("--sim-budget", sim_budget, 1, MAX_EVALUATIONS)
        if search is None:
            raise TransitnetError("--sim-budget is the budget of a search: give --search "
                                  "mcts|genetic (or --samples N for best-of-N)")
    if search is not None and samples != 1:
        raise TransitnetError(f"--samples is best-of-N sampling; --search {search} is another "
                              f"search: give one")
    if search == "genetic" and sim_budget is None:
        raise TransitnetError("--search genetic needs --sim-budget N (its fast simulations)")
    if policy is None and search != "genetic":
        raise TransitnetError("--policy is needed (a shipped name, a policy.pt or a RUN_DIR); "
                              "only --search genetic designs without one")
    opened = open_policy(policy) if policy is not None else None  # a bad policy fails here
    loaded, path, sha = ((opened.loaded, opened.path, opened.sha256) if opened is not None
                         else (None, None, None))
    from transitnet.sim.scenario import training_seed_clash

    if loaded is not None and training_seed_clash(loaded.meta, [sim_seed]):
        from rich.console import Console

        from transitnet.outputs.console_text import labelled

        Console(stderr=True).print(labelled(
            "warning:", "yellow", f"--sim-seed {sim_seed} is the simulation seed the policy "
            f"{path} was trained on: its metrics there are on passenger draws it learned; "
            f"evaluate on another seed (e.g. --sim-seed 1)"), highlight=False, soft_wrap=True)
    c = load_city_arg(city)
    inputs = city_input_files(c) + ([str(path)] if path is not None else [])
    check_output_file(out, option="--out", inputs=inputs)
    if json_out:
        check_output_file(json_out, option="--json", inputs=inputs + [out])
    require_demand(c)
    if init == "transit_center" and c.transit_center is None:
        raise TransitnetError(f"city {c.name} has no transit centre; use --init random")
    cfg = DesignConfig(init=init, alpha=alpha, sim_config=sim_config_from_options(),
                       progress=False, policy=None if path is None else str(path))
    if search is None:
        net, info = learned_design(c, cfg, seed, samples=samples, policy_path=path)
        how = ("greedy (argmax)" if samples == 1 else
               f"best of {samples} samples (sample {info['sample']}) by fast R_final, "
               f"simulation seed {info['sim_seed']}")
    else:
        net, info, how = _search(c, cfg, seed, search, sim_budget)
    cons = c.constraints
    net.validate(DesignConstraints(cons.n_routes, cons.min_nodes, cons.max_nodes))
    net.save_routes_json(out)
    res = evaluate(c, net, alpha=alpha, mode=mode, seed=sim_seed,
                   config=sim_config_from_options(progress=(mode == "uxsim")))
    by = f"policy {policy}" if policy is not None else f"{search}"
    t = Table(title=plain(f"{c.name}: {net.n_routes} routes by {by}, α = {alpha:g}, "
                          f"init {init}, seed {seed}; {mode} mode, simulation seed {sim_seed}"),
              show_header=False,  # names and paths are text, not markup
              caption=summary_table_caption(res))
    for label, value in summary_table_rows(res):
        t.add_row(label, value)
    console.print(t)
    parts = [f"design: {how}; R_final (fast, seed {info['sim_seed']}) {info['r_final']:.3f}"]
    if "psi" in info:
        parts.append(f"Ψ = {info['psi']:.4f}, ω = {info['omega']:.4f}")
    parts.append(f"{info['simulations']} fast simulations")
    console.print("; ".join(parts), highlight=False)
    if info.get("lengthened_routes"):
        console.print(plain(f"note: {info['lengthened_routes']} route(s) ended at a dead end "
                            f"below the city's {cons.min_nodes} nodes and were lengthened "
                            f"to it (or replaced); the R_final above is before that"),
                      highlight=False)
    console.print(plain((f"policy {path} (sha256 {sha[:12]}…); " if path is not None else "")
                        + f"wrote {out}"), highlight=False)
    result = {"city": c.name, "policy": None if path is None else str(path),
              "policy_sha256": sha, "alpha": alpha, "init": init, "seed": seed,
              "samples": samples, "search": search, "sim_budget": sim_budget,
              "routes_file": str(out),
              "design": {k: info[k] for k in ("sample", "r_final", "psi", "omega", "sigma", "tau",
                                              "episode_return", "fast_simulations",
                                              "simulations", "sim_seed", "r_finals",
                                              "lengthened_routes", "moves", "generations")
                         if k in info},
              "evaluation": res.to_json()}
    if json_out:
        write_json_atomic(json_out, result)
        console.print(plain(f"wrote {json_out}"), highlight=False)
    return result


def _search(city, cfg, seed: int, search: str, sim_budget: int | None):
    """(network, info, how) of `--search mcts|genetic` under `--sim-budget`."""
    from dataclasses import replace

    from transitnet.designers.base import GAConfig, MCTSConfig

    if search == "mcts":
        from transitnet.designers.learned import tree_search_design

        net, info = tree_search_design(city, replace(cfg, mcts=MCTSConfig(
            max_evaluations=sim_budget)), seed)
        budget = "" if sim_budget is None else f" of {sim_budget}"
        return net, info, (f"policy-guided tree search ({info['moves']} decisions, "
                           f"{info['simulations']}{budget} simulations)")
    from transitnet.designers.genetic import genetic_network

    ga = replace(cfg, ga=GAConfig(time_budget_s=float("inf"), max_evaluations=sim_budget))
    net, res = genetic_network(city, ga, seed)
    info = {"r_final": float(res.fitness), **net.design_info,
            "sim_seed": int(ga.ga.fitness_seed_offset) + int(seed)}
    return net, info, f"genetic algorithm ({res.generations} generations)"


@user_errors
def design_cmd(policy: Optional[str] = typer.Option(
                   None, "--policy", help="shipped policy name (e.g. bloomington-a0.3-random), "
                   "a policy.pt file or a training RUN_DIR (not needed by --search genetic)"),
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
                                                      help="write the metrics and provenance JSON here"),
               search: Optional[str] = typer.Option(
                   None, "--search", help="mcts (policy-guided tree search) | genetic (the "
                   "genetic algorithm); default: the policy alone (greedy or --samples N)"),
               sim_budget: Optional[int] = typer.Option(
                   None, "--sim-budget", help="fast simulations the search may use")):
    """Design a route network with a trained policy (alone, or steering a tree search), or with
    the genetic algorithm; print the metrics."""
    design_command(console, policy=policy, city=city, alpha=alpha, init=init, seed=seed,
                   samples=samples, out=out, mode=mode, sim_seed=sim_seed, json_out=json_out,
                   search=search, sim_budget=sim_budget)


def register(app: typer.Typer) -> None:
    """Add `design` to the main app."""
    app.command("design")(design_cmd)
