"""`transitnet generalization`: a general policy on every city of the evaluation set against
the baselines, the genetic algorithm and a one-city policy (the work is
`experiments.generalization`)."""

from __future__ import annotations

import re
from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import INITS
from transitnet.cli.support import console
from transitnet.errors import TransitnetError, shown_text

LABEL = re.compile(r"[\w.+()-][\w .+()-]{0,39}")
"""A policy's name in the table (`--label`, `--baseline-label`)."""


@user_errors
def generalization_cmd(
        policy: Optional[str] = typer.Option(None, "--policy", help="the general policy (name, policy.pt or RUN_DIR)"),
        baselines_only: bool = typer.Option(
            False, "--baselines-only", help="only the experiments that need no policy (random "
            "walk, greedy, genetic), e.g. while the policy trains; a later run resumes them"),
        baseline_policy: Optional[str] = typer.Option(
            None, "--baseline-policy", help="a one-city policy to compare (e.g. bloomington-a0.3-random)"),
        label: str = typer.Option("general", "--label", help="the policy's name in the table"),
        baseline_label: str = typer.Option("bloomington", "--baseline-label",
                                           help="the baseline policy's name in the table"),
        no_search: bool = typer.Option(False, "--no-search",
                                       help="leave out the policy's best-of-N (greedy designs only)"),
        alpha: float = typer.Option(..., "--alpha", help="modal split α"),
        init: Literal[INITS] = typer.Option("random", "--init", help="route start"),
        designs: int = typer.Option(3, "--designs", help="design seeds of the quick designers (baselines, greedy policies)"),
        search_designs: int = typer.Option(1, "--search-designs",
                                           help="design seeds of the genetic algorithm and best-of-N"),
        sim_seed: int = typer.Option(1, "--sim-seed", help="the evaluations' simulation seed"),
        sim_budget: int = typer.Option(2000, "--sim-budget",
                                       help="fast simulations of the genetic algorithm and of best-of-N"),
        jobs: int = typer.Option(1, "--jobs", help="designs run in parallel"),
        sao_paulo: Optional[str] = typer.Option(
            None, "--sao-paulo", help="the São Paulo folder `city build` wrote (README); left out without it"),
        only: Optional[str] = typer.Option(None, "--only", help="comma-separated city names of the set"),
        report_only: bool = typer.Option(False, "--report-only",
                                         help="run nothing: the table of the cities already finished"),
        out: str = typer.Option(..., "--out", help="folder: one experiment per city, the table and figure")):
    """Design every city of the general policies' evaluation set (never trained on) and
    Bloomington; write generalization.md/.csv and generalization_gap.png."""
    import sys

    import torch

    from transitnet.data.limits import check_count
    from transitnet.experiments.generalization import run_generalization

    torch.set_num_threads(1)
    check_count("--designs", designs, 1, 1000)
    check_count("--search-designs", search_designs, 1, 1000)
    check_count("--sim-budget", sim_budget, 1, 10 ** 7)
    names = None if only is None else tuple(t.strip() for t in only.split(",") if t.strip())
    if names == ():
        raise TransitnetError(f"--only {shown_text(only)}: name at least one city of the evaluation "
                              f"set")
    for opt, text in (("--label", label), ("--baseline-label", baseline_label)):
        if not LABEL.fullmatch(text):  # a table cell and a legend entry: no markup, no '|'
            raise TransitnetError(f"{opt} {shown_text(text)}: give a short name (1-40 characters: "
                                  f"letters, digits, space, . _ + - ( ))")
    if label == baseline_label:
        raise TransitnetError(f"--label and --baseline-label are both {label!r}: name them apart")
    if policy is None and not baselines_only:
        raise TransitnetError("--policy is needed (or --baselines-only)")
    md = run_generalization(out, policy=policy, baseline_policy=baseline_policy, alpha=alpha,
                            init=init, designs=designs, search_designs=search_designs,
                            sim_seed=sim_seed, sim_budget=sim_budget,
                            jobs=jobs, sao_paulo=sao_paulo, only=names, console=console,
                            policies=not baselines_only, report_only=report_only,
                            labels=(label, baseline_label), search=not no_search)
    if md is not None:
        sys.stdout.write(md.read_text())


def register(app: typer.Typer) -> None:
    """Add `generalization` to the main app."""
    app.command("generalization")(generalization_cmd)
