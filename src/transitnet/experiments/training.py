"""A training run from its options: PPOConfig from a preset and overrides, the reproducing
command, the checks, and `learn.ppo.train` with a Rich progress bar.

`transitnet train` and the trainings an experiment runs for its missing policies go through
`run_training`, so both record the same command and print the same lines. The PPO batch shape
comes from one table, `learn.ppo.PPO_PRESETS`: `long_rollout` (the shipped policies' shape,
which learns at K = 16) is the default; `paper` is the paper's 128-step update.
"""

from __future__ import annotations

import shlex
import warnings
from pathlib import Path

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)

from transitnet.errors import DataWarning, TransitnetError
from transitnet.outputs.console_text import plain

DEFAULT_PRESET = "long_rollout"
"""The batch shape of `transitnet train` without PPO options (docs/model.md §15.5)."""
PRESET_NAMES = ("long_rollout", "paper")
"""The presets the command line offers (the other rows of PPO_PRESETS are for benchmarks)."""
BATCH_FIELDS = ("update_epochs", "minibatch_size", "rollout_steps")


def batch_shape(preset: str, envs: int, *, update_epochs=None, minibatch_size=None,
                rollout_steps=None) -> dict:
    """The PPO batch shape of a preset with the options given on top. A preset's rollout is
    rounded to a multiple of `envs` (the paper's 128 steps with 3 envs: 129)."""
    from transitnet.learn.ppo import PPO_PRESETS

    if preset not in PPO_PRESETS:
        raise TransitnetError(f"--preset: unknown preset {preset!r}; choose one of "
                              f"{', '.join(PRESET_NAMES)}")
    shape = dict(PPO_PRESETS[preset])
    steps = shape["rollout_steps"]
    shape["rollout_steps"] = steps if steps % envs == 0 else envs * max(1, round(steps / envs))
    for k, v in (("update_epochs", update_epochs), ("minibatch_size", minibatch_size),
                 ("rollout_steps", rollout_steps)):
        if v is not None:
            shape[k] = v
    return shape


def train_command_line(cfg, out, *, preset: str = DEFAULT_PRESET,
                       explicit: dict | None = None) -> str:
    """The canonical command that reproduces a run (recorded in config.json and policy.pt): the
    preset, the batch options given beside it (`explicit`), and the options of `cfg` that
    differ from the defaults."""
    from transitnet.learn.ppo import PPOConfig

    paper = PPOConfig()
    args = ["transitnet", "train", "--city", cfg.city, "--alpha", f"{cfg.alpha:g}", "--init",
            cfg.init, "--episodes", str(cfg.episodes), "--model", cfg.model, "--seed",
            str(cfg.seed), "--device", cfg.device, "--envs", str(cfg.n_envs), "--preset", preset]
    for k, v in (explicit or {}).items():
        if v is not None:
            args += [f"--{k.replace('_', '-')}", str(v)]
    if (cfg.gamma, cfg.gae_lambda) != (paper.gamma, paper.gae_lambda):
        args += ["--gamma", f"{cfg.gamma:g}", "--gae-lambda", f"{cfg.gae_lambda:g}"]
    if cfg.mask_rule != paper.mask_rule:
        args += ["--mask-rule", cfg.mask_rule]
    return shlex.join(args + ["--out", str(out)])


def _progress(console, episodes: int):
    """A Rich bar over the episodes and the `progress(row, done)` callback that drives it; the
    bar appears with the first update (a refused run prints none)."""
    bar = Progress(
        TextColumn("[bold]train[/]"), BarColumn(bar_width=20), MofNCompleteColumn(),
        TextColumn("episodes"),
        TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
        TextColumn("{task.fields[stats]}"), console=console, transient=False)
    task = bar.add_task("train", total=episodes, rate="", stats="")
    started = []

    def on_update(row, done):
        if not started:
            bar.start()
            started.append(True)
        rate = row["episodes"] / row["wall_time_s"] if row["wall_time_s"] > 0 else 0.0
        stats = (f"return {row['return']:.1f} R_final {row['r_final']:.2f} "
                 f"entropy {row['entropy']:.3f}")
        bar.update(task, completed=min(row["episodes"], episodes),
                   rate=f"{rate:.2f} ep/s", stats=stats)

    return bar, started, on_update


def run_training(console, *, city, alpha, init, episodes, out, resume=False, model="default",
                 seed=0, device="cpu", envs=8, preset=DEFAULT_PRESET, update_epochs=None,
                 minibatch_size=None, rollout_steps=None, mask_rule="paper", gamma=0.99,
                 gae_lambda=0.95):
    """One training run into the run folder `out` (resumed with `resume`), its progress and
    its summary lines on `console`; returns the `TrainResult`."""
    from transitnet.data import load_city
    from transitnet.data.city import require_demand
    from transitnet.sim.scenario import check_scenario_options
    from transitnet.experiments.run_folder import check_kind
    from transitnet.learn.ppo import PPOConfig, train

    check_scenario_options(alpha=alpha, seed=seed)
    if envs < 1:
        raise TransitnetError(f"--envs must be at least 1, got {envs}")
    if episodes < 1:
        raise TransitnetError(f"--episodes must be at least 1, got {episodes}")
    explicit = {"update_epochs": update_epochs, "minibatch_size": minibatch_size,
                "rollout_steps": rollout_steps}
    shape = batch_shape(preset, envs, **explicit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("always", DataWarning)  # the city's own: said once (cli)
        c = load_city(city)
    require_demand(c)
    out_path = Path(out)
    if out_path.exists() and not out_path.is_dir():
        raise TransitnetError(f"--out {out}: is a file, expected a run folder")
    check_kind(out_path, "train")  # an experiment's or benchmark's folder is not touched
    cfg = PPOConfig(city=city, alpha=alpha, init=init, episodes=episodes, seed=seed, model=model,
                    device=device, n_envs=envs, mask_rule=mask_rule, gamma=gamma,
                    gae_lambda=gae_lambda, **shape)
    command = train_command_line(cfg, out, preset=preset, explicit=explicit)
    bar, started, on_update = _progress(console, episodes)
    try:
        res = train(cfg, out_path, resume=resume, city=c, command=command, progress=on_update)
    finally:
        if started:
            bar.stop()
    t = res.timings
    console.print(f"trained {res.episodes} episodes ({res.steps} steps, {res.updates} updates) in "
                  f"{res.wall_time_s / 60:.1f} min: simulations {t['simulation_s']:.0f} s, "
                  f"rollout forwards {t['rollout_forward_s']:.0f} s, PPO updates "
                  f"{t['update_s']:.0f} s (this session)")
    console.print(plain(f"policy: {res.policy_path}"))  # a path is text, not markup
    return res
