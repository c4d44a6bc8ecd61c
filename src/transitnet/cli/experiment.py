"""`transitnet experiment`: every designer × configuration × seed, evaluated, with the summary,
figures and report of one experiment folder (or a cost–service frontier over fleet budgets)."""

from __future__ import annotations

import sys
from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import MODES
from transitnet.cli.parsing import ListOptionsCommand
from transitnet.cli.options import (Backend, BusQueueing, CostPerVehicleHour, CostPerVehicleKm, LinkTimes,
                                    RayAddress, UxsimSteps)
from transitnet.cli.support import console
from transitnet.errors import TransitnetError


@user_errors
def experiment_cmd(
        city: str = typer.Option("bloomington", "--city", help="registry name or city folder"),
        alpha: list[str] = typer.Option(["0.3", "1.0"], "--alpha", help="modal split(s): --alpha 0.3 1.0 or --alpha 0.3 --alpha 1.0"),
        init: list[str] = typer.Option(["transit_center", "random"], "--init",
                                       help="route start(s): --init transit_center random (or repeated: "
                                            "--init transit_center --init random)"),
        designs: int = typer.Option(5, "--designs", help="designs per designer and configuration (seeds 0..N-1)"),
        designers: str = typer.Option("real_world,random_walk,greedy_demand,greedy_shortest,genetic",
                                      "--designers", help="comma-separated designer names"),
        eval_mode: Literal[MODES] = typer.Option("uxsim", "--eval-mode", help="evaluation simulation: uxsim or fast"),
        sim_seed: list[str] = typer.Option(["0"], "--sim-seed", help="simulation seed(s), the same for every design: --sim-seed 1 2 3 or "
            "--sim-seed 1 --sim-seed 2 --sim-seed 3"),
        ga_seconds: Optional[float] = typer.Option(
            None, "--ga-seconds", help="genetic-algorithm time budget per design (s); default 60, "
            "or no time limit when --ga-evaluations is given (designs that repeat exactly)"),
        ga_evaluations: Optional[int] = typer.Option(None, "--ga-evaluations",
                                                     help="genetic-algorithm simulation budget per design"),
        jobs: int = typer.Option(1, "--jobs", help="designs run in parallel processes (with "
                                 "--backend ray and no --ray-address: the local cluster's CPUs)"),
        backend: Backend = "local",
        ray_address: RayAddress = None,
        maps: bool = typer.Option(True, "--maps/--no-maps", help="draw a map of every design"),
        link_times: LinkTimes = "congested",
        bus_queueing: BusQueueing = True,
        uxsim_steps: UxsimSteps = True,
        fleet_budget: Optional[list[str]] = typer.Option(
            None, "--fleet-budget", help="fleet budget(s) of every design and evaluation: N "
            "vehicles or 'existing' (the real network's fleet at each α); several "
            "(--fleet-budget 30 49 70 100) run one experiment each in OUT/budget_<B>/ and "
            "draw the cost–service frontier (OUT/frontier.md, frontier.png)"),
        cost_per_vehicle_hour: CostPerVehicleHour = 0.0,
        cost_per_vehicle_km: CostPerVehicleKm = 0.0,
        policy: Optional[str] = typer.Option(
            None, "--policy", help="learned designers: one policy for every configuration (a "
            "shipped name such as bloomington-a0.3-random, a policy.pt or a RUN_DIR)"),
        policies: Optional[str] = typer.Option(
            None, "--policies", help="learned designers: a folder of training runs, "
            "DIR/<city>-a<α>-<init>/policy.pt (default: the shipped policies)"),
        train_episodes: Optional[int] = typer.Option(
            None, "--train-episodes", help="train each missing policy for N episodes first "
            "(into --policies DIR, or OUT/policies)"),
        learned_samples: Optional[int] = typer.Option(
            None, "--learned-samples", help="N of learned_best_of_n (N × K fast simulations per "
            "design; N = ⌊E / K⌋ matches a genetic budget of --ga-evaluations E)"),
        sim_budget: Optional[list[str]] = typer.Option(
            None, "--sim-budget", help="fast simulations one design of a searching designer "
            "(genetic, learned_best_of_n, mcts, learned_genetic) may use, counted the same way "
            "for all; sets --ga-evaluations N and --learned-samples ⌊N / K⌋; several "
            "(--sim-budget 500 2000 8000) run one experiment each in OUT/sim_budget_<N>/ and "
            "draw the anytime curve (OUT/anytime.md, anytime.png)"),
        max_travel_time: Optional[float] = typer.Option(
            None, "--max-travel-time", help="a travel-time standard (minutes) in every "
            "search's objective and the reward column: R_final loses 5 per minute that the "
            "boarded riders' mean travel time (the reward's τ) lies above it; rows gain "
            "travel_time_excess_min"),
        mcts_start_draws: int = typer.Option(
            1, "--mcts-start-draws", help="mcts with random starts: root the tree at the best "
            "of D start draws by their greedy networks (D counted simulations; 1: the design "
            "seed's draw)"),
        out: str = typer.Option(..., "--out", help="output folder (rerun to resume)")):
    """Design with every designer, evaluate every design, write results.csv, summary.md, figures.

    List options (--alpha, --init, --sim-seed, --fleet-budget) take several values after the
    flag or the flag repeated; every value belongs to the option written before it.

    The fast-mode switches apply to the evaluation and to the genetic designer's objective; like
    every setting a row depends on they are recorded in experiment.json, and a resume with other
    values is refused. So does the fleet budget: the designers optimise under it."""
    from transitnet.cli.support import parse_fleet_budget, sim_config_from_options
    from transitnet.env.reward import RewardConfig
    from transitnet.experiments import ExperimentSettings, run_experiment

    if train_episodes is not None:  # it trains policies: one torch thread, as `train` does
        import torch

        torch.set_num_threads(1)
    sim = sim_config_from_options(link_times=link_times, bus_queueing=bus_queueing,
                                  uxsim_steps=uxsim_steps,
                                  cost_per_vehicle_hour=cost_per_vehicle_hour,
                                  cost_per_vehicle_km=cost_per_vehicle_km)

    # list options arrive whole (cli_parsing.ListOptionsCommand reads `--alpha 0.3 1.0` by
    # position); --init and --fleet-budget also take comma-separated values
    alphas = [_list_value("--alpha", a, float) for a in alpha]
    seeds = [_list_value("--sim-seed", x, int) for x in sim_seed]
    inits = [i for v in init for i in v.split(",") if i]
    budgets = [b for v in (fleet_budget or []) for b in v.split(",") if b]
    sim_budgets = list(dict.fromkeys(_list_value("--sim-budget", b, int)
                                     for v in (sim_budget or []) for b in v.split(",") if b))
    if len(sim_budgets) > 1 and len(dict.fromkeys(budgets)) > 1:
        raise TransitnetError("give several --sim-budget values or several --fleet-budget "
                              "values, not both (an anytime curve or a frontier per folder)")
    if ga_seconds is None:  # an evaluation budget alone must not be cut short by the clock
        ga_seconds = 60.0 if ga_evaluations is None and not sim_budgets else float("inf")
    settings = ExperimentSettings(
        city=city, alphas=tuple(dict.fromkeys(alphas)), inits=tuple(dict.fromkeys(inits)),
        n_designs=designs, designers=tuple(d.strip() for d in designers.split(",") if d.strip()),
        eval_mode=eval_mode, sim_seeds=tuple(seeds), ga_seconds=ga_seconds,
        ga_evaluations=ga_evaluations, maps=maps, jobs=jobs, sim=sim,
        backend=backend, ray_address=ray_address,
        policy=policy, policies=policies, train_episodes=train_episodes,
        learned_samples=learned_samples, mcts_start_draws=mcts_start_draws,
        sim_budget=sim_budgets[0] if len(sim_budgets) == 1 else None,
        reward=RewardConfig(max_travel_time_min=max_travel_time))  # None: the paper's reward
    budgets = [parse_fleet_budget(b) for b in dict.fromkeys(budgets)]
    from pathlib import Path

    if len(budgets) == 1:  # one budget: a plain experiment (or anytime curve) under it
        from dataclasses import replace

        settings = replace(settings, fleet_budget=budgets[0])
    if len(sim_budgets) > 1:  # the anytime curve
        from transitnet.experiments.anytime import run_anytime

        run_anytime(out, settings, sim_budgets, console=console)
        sys.stdout.write((Path(out) / "anytime.md").read_text())
        return
    if len(budgets) > 1:  # the cost–service frontier
        from transitnet.experiments.runner import run_frontier

        run_frontier(out, settings, budgets, console=console)
        sys.stdout.write((Path(out) / "frontier.md").read_text())
        return
    run_experiment(out, settings, console=console)
    sys.stdout.write((Path(out) / "summary.md").read_text())


def _list_value(option: str, text: str, kind):
    """One value of a list option as `kind` (float or int), or one line naming it."""
    try:
        return kind(text.strip()) if kind is float else int(text.strip(), 10)
    except ValueError:
        what = "a number" if kind is float else "a whole number"
        raise TransitnetError(f"{option}: {text[:40]!r} is not {what}") from None


def register(app: typer.Typer) -> None:
    """Add `experiment` to the main app (list options read by position: cli.parsing)."""
    app.command("experiment", cls=ListOptionsCommand)(experiment_cmd)
