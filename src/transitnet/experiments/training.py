"""A training run from its options: PPOConfig from a preset and overrides, the reproducing
command, the checks, and `learn.ppo.train` with a Rich progress bar.

`transitnet train` and the trainings an experiment runs for its missing policies go through
`run_training`, so both record the same command and print the same lines; `train_in_folder` is
the trainer in a run folder of its own (`experiments.run_folder`: one kind, one running run,
config.json and a resume only with the same settings and city). The PPO batch shape
comes from one table, `learn.ppo.PPO_PRESETS`: `long_rollout` (the shipped policies' shape,
which learns at K = 16) is the default; `paper` is the paper's 128-step update.
"""

from __future__ import annotations

import json
import shlex
import warnings
from pathlib import Path

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)

from transitnet.atomic import atomic_write_text
from transitnet.errors import DataWarning, TransitnetError
from transitnet.experiments.run_folder import city_fingerprint, fingerprint_changes, holds_run_folder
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
    where = ["--cities", cfg.cities] if cfg.cities else ["--city", cfg.city]
    args = ["transitnet", "train", *where, "--alpha", cfg.alphas or f"{cfg.alpha:g}", "--init",
            cfg.init, "--episodes", str(cfg.episodes), "--model", cfg.model, "--seed",
            str(cfg.seed), "--device", cfg.device, "--envs", str(cfg.n_envs), "--preset", preset]
    if cfg.cities and cfg.episodes_per_city != paper.episodes_per_city:
        args += ["--episodes-per-city", str(cfg.episodes_per_city)]
    if cfg.init_from:
        args += ["--init-from", cfg.init_from]
    for k, v in (explicit or {}).items():
        if v is not None:
            args += [f"--{k.replace('_', '-')}", str(v)]
    if (cfg.gamma, cfg.gae_lambda) != (paper.gamma, paper.gae_lambda):
        args += ["--gamma", f"{cfg.gamma:g}", "--gae-lambda", f"{cfg.gae_lambda:g}"]
    if cfg.mask_rule != paper.mask_rule:
        args += ["--mask-rule", cfg.mask_rule]
    if cfg.rollout_workers:
        args += ["--rollout-workers", str(cfg.rollout_workers), "--backend", "ray"]
    return shlex.join(args + ["--out", str(out)])


def open_training_folder(out: Path, config: dict, command: str | None, resume: bool) -> None:
    """A new run (config.json written), or the continuation of the same configuration: a
    resume with other settings or another city is refused with what changed
    (`run_folder.fingerprint_changes`, the diff of experiment and benchmark too)."""
    from transitnet.learn.model import ModelConfig
    from transitnet.learn.ppo import PPOConfig

    config_path = out / "config.json"
    if resume:
        if not config_path.exists():
            raise TransitnetError(f"{out}: nothing to resume (no config.json); run without --resume")
        from transitnet.data.json_input import read_json_file

        try:  # the one bounded reader: size, nesting, numbers, duplicate keys (issue 17)
            old, _ = read_json_file(config_path, expect=dict, allow_nan=True, own_record=True)
        except TransitnetError as exc:
            raise TransitnetError(f"{exc}; not the config.json of a transitnet training run") from None
        old_run = dict(old.get("run", {}))
        try:  # settings added since the run was started take their defaults (= its behaviour)
            old_run["model"] = ModelConfig.from_dict(old_run["model"]).to_dict()
            old_run["ppo"] = PPOConfig.from_dict(old_run["ppo"]).to_dict()
        except (KeyError, TypeError, TransitnetError):
            pass
        diff = training_changes(old_run, config)
        if diff:
            raise TransitnetError(f"{out}: --resume with a different configuration ("
                                  f"{'; '.join(diff[:4])}{'; ...' if len(diff) > 4 else ''}); "
                                  f"resume with the original options or use another --out")
    elif config_path.exists() or (out / "checkpoint.pt").exists():
        raise TransitnetError(f"{out}: already holds a training run; use --resume to continue it "
                              f"or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    if not resume or not config_path.exists():
        atomic_write_text(config_path, json.dumps({"run": config, "command": command}, indent=2) + "\n")


def training_changes(old: dict, new: dict) -> list[str]:
    """What differs between a recorded training configuration and this one: the city's data
    (its files and content, `city_data`) and every setting."""
    changes = fingerprint_changes({"city": old.get("city_data", {})},
                                  {"city": new.get("city_data", {})})
    return changes + fingerprint_changes({k: v for k, v in old.items() if k != "city_data"},
                                         json.loads(json.dumps({k: v for k, v in new.items()
                                                                if k != "city_data"})))


@holds_run_folder("train")  # one run per folder: a second `train --resume` is refused
def train_in_folder(cfg, out_dir, *, resume: bool = False, city=None, reward=None,
                    command: str | None = None, ray_address: str | None = None,
                    **train_options):
    """`learn.ppo.train` in a run folder of its own: the checks first (nothing is written when
    one fails), then config.json (every setting and the city's fingerprint) or, on --resume,
    the refusal of other settings; `train_options` go to the trainer. With rollout workers,
    the Ray cluster at `ray_address` (else a local one) is joined before training."""
    from transitnet.env.reward import RewardConfig
    from transitnet.learn.ppo import prepare_training, run_config, train

    reward = reward or RewardConfig()
    model_cfg, _, cities = prepare_training(cfg, city)
    if cfg.cities:  # the named cities' data, and the schedule of the whole run
        extra = {"city_data": {s.city: city_fingerprint(cities.named_city(s.city), s.city)
                               for s in cities.specs if not s.generated},
                 "city_schedule": cities.schedule(schedule_blocks(cfg))}
        label = f"cities:{cfg.cities}"
    else:
        extra = {"city_data": city_fingerprint(cities.the_city, cfg.city)}
        label = cfg.city
    if cfg.init_from:
        from transitnet.data.registry import sha256_file

        extra["init_from"] = {"path": cfg.init_from, "sha256": sha256_file(Path(cfg.init_from))}
    config = run_config(cfg, model_cfg, reward, label, extra)
    out = Path(out_dir)
    open_training_folder(out, config, command, resume)
    if cfg.rollout_workers:  # the cluster joined (and its nodes' transitnet checked) first
        from transitnet.experiments.ray_backend import connect

        connect(ray_address, cfg.rollout_workers)
    return train(cfg, out, resume=resume, city=cities, reward=reward, command=command,
                 **train_options)


def schedule_blocks(cfg) -> int:
    """Blocks of the city schedule config.json lists: twice the blocks of an env that runs
    its share of the episodes (envs' counts drift apart as episode lengths differ), + 2."""
    per_env = -(-cfg.episodes // cfg.n_envs)
    return 2 * (-(-per_env // cfg.episodes_per_city)) + 2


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


def parse_alpha_option(text) -> tuple[float, str]:
    """`train --alpha A` or `--alpha A1,A2[,…]` (one policy for several α,
    `learn.ppo.parse_alphas`): (the first α, the canonical list or "" for one α)."""
    from transitnet.learn.ppo import parse_alphas

    values = parse_alphas(text)
    if len(values) == 1:
        return values[0], ""
    return values[0], ",".join(f"{v:g}" for v in values)


def run_training(console, *, city, alpha, init, episodes, out, resume=False, model="default",
                 seed=0, device="cpu", envs=8, preset=DEFAULT_PRESET, update_epochs=None,
                 minibatch_size=None, rollout_steps=None, mask_rule="paper", gamma=0.99,
                 gae_lambda=0.95, cities=None, episodes_per_city=None, init_from=None,
                 rollout_workers=0, backend="local", ray_address=None):
    """One training run into the run folder `out` (resumed with `resume`), its progress and
    its summary lines on `console`; returns the `TrainResult`. `city` (one city) or `cities`
    (`--cities` specs, learn.training_cities) names what it trains on."""
    from transitnet.data import load_city
    from transitnet.data.city import require_demand
    from transitnet.sim.scenario import check_scenario_options
    from transitnet.experiments.run_folder import check_kind
    from transitnet.learn.ppo import PPOConfig

    alpha, alphas = parse_alpha_option(alpha)
    check_scenario_options(alpha=alpha, seed=seed)
    if (city is None) == (cities is None):
        raise TransitnetError("give --city CITY or --cities SPEC[,SPEC...], not both"
                              if city is not None else "give --city CITY or --cities SPEC[,...]")
    if envs < 1:
        raise TransitnetError(f"--envs must be at least 1, got {envs}")
    if episodes < 1:
        raise TransitnetError(f"--episodes must be at least 1, got {episodes}")
    explicit = {"update_epochs": update_epochs, "minibatch_size": minibatch_size,
                "rollout_steps": rollout_steps}
    shape = batch_shape(preset, envs, **explicit)
    c = None
    if city is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            warnings.simplefilter("always", DataWarning)  # the city's own: said once (cli)
            c = load_city(city)
        require_demand(c)  # one city may be any (a per-city policy, a fine-tuning); only
        # --cities, a general policy's training, refuses the evaluation set's cities
    if init_from is not None:
        from transitnet.learn.shipped import resolve_policy

        init_from = str(resolve_policy(init_from, option="--init-from"))
    out_path = Path(out)
    if out_path.exists() and not out_path.is_dir():
        raise TransitnetError(f"--out {out}: is a file, expected a run folder")
    check_kind(out_path, "train")  # an experiment's or benchmark's folder is not touched
    from transitnet.experiments.ray_backend import check_backend

    check_backend(backend, ray_address)
    if rollout_workers and backend != "ray":
        raise TransitnetError("--rollout-workers runs the envs in Ray actors: add --backend ray")
    if backend == "ray" and not rollout_workers:
        raise TransitnetError("--backend ray trains with rollout workers: add "
                              "--rollout-workers N (N >= 1)")
    if episodes_per_city is not None and cities is None:
        raise TransitnetError("--episodes-per-city is for --cities (a run on one city keeps it)")
    more = {"cities": cities} if cities is not None else {}
    if episodes_per_city is not None:
        more["episodes_per_city"] = episodes_per_city
    if init_from is not None:
        more["init_from"] = init_from
    if rollout_workers:
        more["rollout_workers"] = rollout_workers
    if alphas:
        more["alphas"] = alphas
    cfg = PPOConfig(city=city if city is not None else "", alpha=alpha, init=init,
                    episodes=episodes, seed=seed, model=model, device=device, n_envs=envs,
                    mask_rule=mask_rule, gamma=gamma, gae_lambda=gae_lambda, **shape, **more)
    command = train_command_line(cfg, out, preset=preset, explicit=explicit)
    bar, started, on_update = _progress(console, episodes)
    try:
        res = train_in_folder(cfg, out_path, resume=resume, city=c, command=command,
                              progress=on_update, ray_address=ray_address)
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
