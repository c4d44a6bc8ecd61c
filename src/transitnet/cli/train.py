"""`transitnet train`: the command-line side of the trainer (options → PPOConfig, Rich progress)."""

from __future__ import annotations

import typer

from transitnet.cli.errors import user_errors
from transitnet.cli.support import console

import shlex
import warnings
from pathlib import Path

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)

from transitnet.errors import DataWarning, TransitnetError
from transitnet.learn.ppo import PPOConfig


def train_command_line(cfg, out, *, rollout_steps=None) -> str:
    """The canonical command that reproduces a run (recorded in config.json and policy.pt):
    the options of `cfg` (a PPOConfig) that differ from the paper's defaults, and
    --rollout-steps when it was given."""
    paper = PPOConfig()
    args = ["transitnet", "train", "--city", cfg.city, "--alpha", f"{cfg.alpha:g}", "--init",
            cfg.init, "--episodes", str(cfg.episodes), "--model", cfg.model, "--seed",
            str(cfg.seed), "--device", cfg.device, "--envs", str(cfg.n_envs)]
    if (cfg.update_epochs, cfg.minibatch_size) != (paper.update_epochs, paper.minibatch_size):
        args += ["--update-epochs", str(cfg.update_epochs),
                 "--minibatch-size", str(cfg.minibatch_size)]
    if rollout_steps is not None:
        args += ["--rollout-steps", str(rollout_steps)]
    if (cfg.gamma, cfg.gae_lambda) != (paper.gamma, paper.gae_lambda):
        args += ["--gamma", f"{cfg.gamma:g}", "--gae-lambda", f"{cfg.gae_lambda:g}"]
    if cfg.mask_rule != paper.mask_rule:
        args += ["--mask-rule", cfg.mask_rule]
    return shlex.join(args + ["--out", out])


def train_command(console, *, city, alpha, init, episodes, model, seed, device, envs, out,
                  resume, update_epochs=PPOConfig.update_epochs,
                  minibatch_size=PPOConfig.minibatch_size, mask_rule=PPOConfig.mask_rule,
                  gamma=PPOConfig.gamma, gae_lambda=PPOConfig.gae_lambda,
                  rollout_steps=None) -> None:
    from transitnet.cli.support import check_scenario_options, load_city_arg, require_demand
    from transitnet.learn.ppo import train

    check_scenario_options(alpha=alpha, seed=seed)
    if envs < 1:
        raise TransitnetError(f"--envs must be at least 1, got {envs}")
    if episodes < 1:
        raise TransitnetError(f"--episodes must be at least 1, got {episodes}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("always", DataWarning)  # the city's own: said once (cli)
        c = load_city_arg(city)
    require_demand(c)
    out_path = Path(out)
    if out_path.exists() and not out_path.is_dir():
        raise TransitnetError(f"--out {out}: is a file, expected a run folder")
    from transitnet.run_folder import check_kind

    check_kind(out_path, "train")  # an experiment's or benchmark's folder is not touched
    if rollout_steps is None:  # the paper's update frequency, rounded to a multiple of --envs
        rollout = 128 if 128 % envs == 0 else envs * max(1, round(128 / envs))
    else:
        rollout = rollout_steps
    cfg = PPOConfig(city=city, alpha=alpha, init=init, episodes=episodes, seed=seed, model=model,
                    device=device, n_envs=envs, rollout_steps=rollout,
                    update_epochs=update_epochs, minibatch_size=minibatch_size,
                    mask_rule=mask_rule, gamma=gamma, gae_lambda=gae_lambda)
    command = train_command_line(cfg, out, rollout_steps=rollout_steps)
    progress = Progress(
        TextColumn("[bold]train[/]"), BarColumn(bar_width=20), MofNCompleteColumn(),
        TextColumn("episodes"),
        TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
        TextColumn("{task.fields[stats]}"), console=console, transient=False)

    task = progress.add_task("train", total=episodes, rate="", stats="")
    started = []

    def on_update(row, done):
        if not started:  # shown from the first update on: a refused run prints no bar
            progress.start()
            started.append(True)
        rate = row["episodes"] / row["wall_time_s"] if row["wall_time_s"] > 0 else 0.0
        stats = (f"return {row['return']:.1f} R_final {row['r_final']:.2f} "
                 f"entropy {row['entropy']:.3f}")
        progress.update(task, completed=min(row["episodes"], episodes),
                        rate=f"{rate:.2f} ep/s", stats=stats)

    try:
        res = train(cfg, out_path, resume=resume, city=c, command=command, progress=on_update)
    finally:
        if started:
            progress.stop()
    t = res.timings
    console.print(f"trained {res.episodes} episodes ({res.steps} steps, {res.updates} updates) in "
                  f"{res.wall_time_s / 60:.1f} min: simulations {t['simulation_s']:.0f} s, "
                  f"rollout forwards {t['rollout_forward_s']:.0f} s, PPO updates "
                  f"{t['update_s']:.0f} s (this session)")
    from transitnet.outputs.console_text import plain

    console.print(plain(f"policy: {res.policy_path}"))  # a path is text, not markup


@user_errors
def train_cmd(city: str = typer.Option(..., "--city", help="registry name or city folder"),
              alpha: float = typer.Option(..., "--alpha", help="modal split α of the simulations"),
              init: str = typer.Option(..., "--init", help="route start: transit_center | random"),
              episodes: int = typer.Option(2000, "--episodes", help="training episodes"),
              model: str = typer.Option("default", "--model", help="policy model: default | paper"),
              seed: int = typer.Option(0, "--seed", help="training seed"),
              device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
              envs: int = typer.Option(8, "--envs", help="environments stepped together"),
              update_epochs: int = typer.Option(8, "--update-epochs",
                                                help="PPO epochs per update (paper: 8)"),
              minibatch_size: int = typer.Option(16, "--minibatch-size",
                                                 help="PPO minibatch size (paper: 16)"),
              rollout_steps: int = typer.Option(None, "--rollout-steps",
                                                help="transitions of all envs per update "
                                                     "(paper: 128)"),
              gamma: float = typer.Option(0.99, "--gamma", help="discount γ (paper: 0.99)"),
              gae_lambda: float = typer.Option(0.95, "--gae-lambda", help="GAE λ (paper: 0.95)"),
              mask_rule: str = typer.Option("paper", "--mask-rule",
                                            help="paper | fresh_first (docs/model.md §15.5)"),
              out: str = typer.Option(..., "--out", help="run folder (config, metrics, policy.pt)"),
              resume: bool = typer.Option(False, "--resume",
                                          help="continue the run in --out from its last checkpoint")):
    """Train the GATv2 policy with PPO on the fast evaluator (paper §3.3)."""
    train_command(console, city=city, alpha=alpha, init=init, episodes=episodes, model=model,
                  seed=seed, device=device, envs=envs, out=out, resume=resume,
                  update_epochs=update_epochs, minibatch_size=minibatch_size,
                  mask_rule=mask_rule, gamma=gamma, gae_lambda=gae_lambda,
                  rollout_steps=rollout_steps)


def register(app: typer.Typer) -> None:
    """Add `train` to the main app."""
    app.command("train")(train_cmd)
