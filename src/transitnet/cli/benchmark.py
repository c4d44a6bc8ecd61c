"""`transitnet benchmark`: our designers on the Mandl/Mumford scoreboard (issue 12).

The work is `experiments.benchmark.run_benchmark`; this module parses and checks the options
(every check before anything is written) and prints the per-instance table at the end.
"""

from __future__ import annotations

from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import OBJECTIVES, Backend, RayAddress


@user_errors
def benchmark_cmd(
        instances: str = typer.Option("mandl,mumford0,mumford1,mumford2,mumford3", "--instances",
                                      help="comma-separated: mandl, mumford0 … mumford3"),
        designers: str = typer.Option("genetic", "--designers",
                                      help="comma-separated; genetic (GA on the static "
                                           "objective; NSGA-II with --objective pareto), "
                                           "learned (GATv2 route chooser trained on the "
                                           "instance within the budget; greedy + best-of-N)"),
        objective: Literal[OBJECTIVES] = typer.Option("passenger", "--objective",
                                      help="passenger (w = 1) | operator (w = 0) | pareto"),
        seeds: int = typer.Option(5, "--seeds", help="runs per instance, seeds 0..N-1"),
        budget_s: Optional[float] = typer.Option(
            None, "--budget-s",
            help="search time per instance and seed (s); 60 when no budget is given"),
        budget_evals: Optional[int] = typer.Option(None, "--budget-evals",
                                                   help="route sets scored per instance and seed"),
        population: Optional[int] = typer.Option(None, "--population",
                                                 help="population (default 16 GA, 60 NSGA-II)"),
        jobs: int = typer.Option(1, "--jobs", help="runs in parallel processes (with --backend "
                                 "ray and no --ray-address: the local cluster's CPUs)"),
        backend: Backend = "local",
        ray_address: RayAddress = None,
        out: str = typer.Option(..., "--out", help="output folder (rerun to resume)")):
    """Design on Mandl/Mumford0–3 with the literature's static objective; tables beside the
    best published values, route sets (JSON + Mumford text), fronts (CSV + figure)."""
    from rich.console import Console

    from transitnet.outputs.console_text import plain
    from transitnet.experiments.benchmark import BenchmarkSettings, run_benchmark

    def split(s: str) -> tuple:
        return tuple(x.strip().lower() for x in s.split(",") if x.strip())

    if budget_s is None and budget_evals is None:
        budget_s = 60.0
    settings = BenchmarkSettings(instances=split(instances), designers=split(designers),
                                 objective=objective, seeds=seeds, budget_s=budget_s,
                                 budget_evals=budget_evals, population=population)
    if any(d.startswith("learned") for d in settings.designers):
        import torch

        torch.set_num_threads(1)  # the route chooser trains: one thread, the results repeat
    console = Console(stderr=True)
    run_benchmark(out, settings, log=lambda m: console.print(plain(m), highlight=False),
                  jobs=jobs, backend=backend, ray_address=ray_address, console=console)
    from pathlib import Path

    typer.echo((Path(out) / "summary.md").read_text())


def register(app: typer.Typer) -> None:
    """Add `benchmark` to the main app."""
    app.command("benchmark")(benchmark_cmd)
