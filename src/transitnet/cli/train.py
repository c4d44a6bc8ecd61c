"""`transitnet train`: the options of a training run (the work and its progress bar are
`experiments.training.run_training`)."""

from __future__ import annotations

from typing import Literal, Optional

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.options import DEVICES, INITS, MASK_RULES, MODELS, Backend, RayAddress
from transitnet.cli.support import console
from transitnet.experiments.training import DEFAULT_PRESET, PRESET_NAMES, run_training


@user_errors
def train_cmd(city: Optional[str] = typer.Option(None, "--city", help="registry name or city folder"),
              cities: Optional[str] = typer.Option(
                  None, "--cities", help="train one policy on many cities: comma-separated "
                  "registry names, city folders and generated:N1-N2[:kind] (fresh synthetic "
                  "cities); not with --city"),
              episodes_per_city: Optional[int] = typer.Option(
                  None, "--episodes-per-city", help="with --cities: episodes of each env on "
                  "one city before the next (default 4)"),
              init_from: Optional[str] = typer.Option(
                  None, "--init-from", help="start from this policy's weights (fine-tuning): a "
                  "shipped name, policy.pt or RUN_DIR; --model must be its model"),
              alpha: str = typer.Option(
                  ..., "--alpha", help="modal split α of the simulations; A1,A2 trains one "
                  "policy for both (each env's episodes take them in turn; --model general_alpha)"),
              init: Literal[INITS] = typer.Option(..., "--init", help="route start: transit_center | random"),
              episodes: int = typer.Option(2000, "--episodes", help="training episodes"),
              model: Literal[MODELS] = typer.Option("default", "--model", help="policy model: default | paper | general (size-free features, for --cities) | general_alpha (and α as an input)"),
              seed: int = typer.Option(0, "--seed", help="training seed"),
              device: Literal[DEVICES] = typer.Option("cpu", "--device", help="cpu | cuda"),
              envs: int = typer.Option(8, "--envs", help="environments stepped together"),
              preset: Literal[PRESET_NAMES] = typer.Option(
                  DEFAULT_PRESET, "--preset",
                  help="PPO batch shape: long_rollout (rollout 1024, minibatch 64, 4 epochs: "
                       "the shipped policies') | paper (128, 16, 8); the three options below "
                       "override it"),
              update_epochs: Optional[int] = typer.Option(None, "--update-epochs",
                                                          help="PPO epochs per update"),
              minibatch_size: Optional[int] = typer.Option(None, "--minibatch-size",
                                                           help="PPO minibatch size"),
              rollout_steps: Optional[int] = typer.Option(
                  None, "--rollout-steps", help="transitions of all envs per update (a preset's "
                  "is rounded to a multiple of --envs)"),
              gamma: float = typer.Option(0.99, "--gamma", help="discount γ (paper: 0.99)"),
              gae_lambda: float = typer.Option(0.95, "--gae-lambda", help="GAE λ (paper: 0.95)"),
              mask_rule: Literal[MASK_RULES] = typer.Option("paper", "--mask-rule",
                                            help="paper | fresh_first (docs/model.md §15.5)"),
              rollout_workers: int = typer.Option(
                  0, "--rollout-workers", help="step the envs in N Ray actors (with --backend "
                  "ray; 0: in this process); a seeded run repeats for the same N"),
              backend: Backend = "local",
              ray_address: RayAddress = None,
              out: str = typer.Option(..., "--out", help="run folder (config, metrics, policy.pt)"),
              resume: bool = typer.Option(False, "--resume",
                                          help="continue the run in --out from its last checkpoint")):
    """Train the GATv2 policy with PPO on the fast evaluator (paper §3.3)."""
    import torch

    torch.set_num_threads(1)  # one thread per process: the resume is exact and 2 cores suffice
    run_training(console, city=city, alpha=alpha, init=init, episodes=episodes, model=model,
                 seed=seed, device=device, envs=envs, out=out, resume=resume, preset=preset,
                 update_epochs=update_epochs, minibatch_size=minibatch_size,
                 rollout_steps=rollout_steps, mask_rule=mask_rule, gamma=gamma,
                 gae_lambda=gae_lambda, cities=cities, episodes_per_city=episodes_per_city,
                 init_from=init_from, rollout_workers=rollout_workers, backend=backend,
                 ray_address=ray_address)


@user_errors
def curves_cmd(runs: list[str] = typer.Argument(..., help="RUN_DIRs of `transitnet train`"),
               out: str = typer.Option(..., "--out", help="PNG to write"),
               title: str = typer.Option("", "--title", help="figure title")):
    """Learning curves of several training runs in one figure (return and R_final against
    episodes, smoothed)."""
    from transitnet.learn.curves import plot_runs
    from transitnet.outputs.console_text import plain

    console.print(plain(f"wrote {plot_runs(runs, out, title=title)}"))


def register(app: typer.Typer) -> None:
    """Add `train` and `curves` to the main app."""
    app.command("train")(train_cmd)
    app.command("curves")(curves_cmd)
