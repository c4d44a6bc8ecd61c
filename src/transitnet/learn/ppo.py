"""PPO for the route-design policy, CleanRL style: one config dataclass, one loop, top to bottom.

The loop (`train`):

1. `n_envs` environments of one city run together; every step their observations are stacked
   into one batch (the graph structure is fixed, only features and masks change: see `graphs`)
   and one policy forward gives every env its action (sampled from the masked per-graph
   softmax with a seeded generator). A masked action is an error (asserted).
2. Rewards are normalised online, in this one place (`ppo_math.RewardNormalizer`: divided by
   the running std of the discounted return, in the order of Stable-Baselines3's
   `VecNormalize`; the environment gives raw rewards). An env whose episode ends is reset at
   once with the next seed of its own sequence.
3. Every `rollout_steps` transitions (all envs together): GAE(γ, λ) advantages
   (`ppo_math.compute_gae`), then `update_epochs` passes of clipped-surrogate PPO over shuffled
   minibatches (`ppo_math.ppo_loss`), with per-minibatch advantage normalisation, value loss,
   entropy bonus and gradient clipping.
4. One metrics row per update (CSV + TensorBoard), an atomic checkpoint every
   `checkpoint_every` updates, `policy.pt` and `curve.png` at the end.

Exact resume: a checkpoint is taken at an update boundary and holds the model, the optimiser,
the reward normaliser, the sampling generator, torch's global RNG (dropout) and, for every env,
the seed and the actions of its unfinished episode. On resume each env is reset with that seed
and the actions are replayed (the environment is deterministic given both), so the resumed run
continues bit for bit like the uninterrupted one (CPU, one torch thread: the commands call
`torch.set_num_threads(1)`; the library leaves the thread count to its caller).

The arithmetic (normaliser, GAE, losses, sampler) lives in `ppo_math`; `train` below wires it
to the environments, the model and the run folder.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from transitnet.atomic import atomic_path, atomic_write_text
from transitnet.env.construction import INITS, MASK_RULES
from transitnet.env.design_env import RouteDesignEnv, resolve_city
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError, shown_text
from transitnet.learn.curves import write_curve
from transitnet.learn.model import ActorCritic, ModelConfig
from transitnet.learn.policy_file import save_policy
from transitnet.learn.ppo_math import (RewardNormalizer, compute_gae, explained_variance,
                                       policy_terms, ppo_loss)
from transitnet.data.limits import (MAX_ENVS, MAX_EPISODES, MAX_ROLLOUT_STEPS, MAX_UPDATE_EPOCHS,
                               check_count, check_seed)
from transitnet.learn.rollout import (CityGraphs, EnvSlot, Rollout, bootstrap_value,
                                     collect_rollout, groups, masked_log_softmax_dense,
                                     minibatch)
from transitnet.learn.training_cities import (DEFAULT_EPISODES_PER_CITY, OneCity, TrainingCities,
                                              parse_city_specs)
from transitnet.sim.scenario import TRAINING_SEED_BASE


@dataclass(frozen=True)
class PPOConfig:
    """Every setting of a training run (saved as RUN_DIR/config.json).

    Defaults: the paper's PPO settings (appendix "Training and Hyperparameters"); `rollout_steps`
    is the paper's "update frequency" (transitions of all envs together per update). Measured
    on Bloomington (see the module docstring of benchmarks/bench_learn.py and BENCHMARKS.md):
    with the paper's batch shape (128 transitions, 8 epochs of minibatch 16: 64 Adam steps per
    128 samples) the approx. KL per update is 0.03-0.1 and the clip fraction 0.2-0.4; 4 epochs
    of minibatch 32 or 1,024 transitions with 4 epochs of minibatch 256 are calmer and 3-4x
    cheaper per episode. The shipped policies were trained with `PPO_PRESETS["long_rollout"]`;
    the defaults stay the paper's (they are recorded in every run's config.json).
    """

    city: str = "bloomington"
    alpha: float = 0.3
    init: str = "transit_center"
    episodes: int = 2000
    seed: int = 0
    model: str = "default"
    device: str = "cpu"
    n_envs: int = 8
    learning_rate: float = 5e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    update_epochs: int = 8
    minibatch_size: int = 16
    rollout_steps: int = 128
    clip_coef: float = 0.2
    ent_coef: float = 0.02
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    norm_reward: bool = True
    norm_adv: bool = True
    sim_seed: int = TRAINING_SEED_BASE  # in the training range 2^62.., disjoint from evaluations
    checkpoint_every: int = 20  # updates
    metrics_window: int = 20  # episodes averaged in each metrics row
    mask_rule: str = "paper"  # env.construction.MASK_RULES; the designs use the policy's rule
    # many cities (issue 21): `--cities` specs (learn.training_cities; "" = the one `city`), a
    # new city every `episodes_per_city` episodes of each env
    cities: str = ""
    episodes_per_city: int = DEFAULT_EPISODES_PER_CITY
    init_from: str = ""  # a policy file whose weights the run starts from (fine-tuning)
    # rollouts in N Ray actors (learn.rollout_workers; 0: in this process). Part of the run's
    # identity: a seeded run repeats for the same N, not across N
    rollout_workers: int = 0
    # one policy for several modal splits (`train --alpha 0.3,1.0`, issue 21): the α of every
    # episode in turn (`rollout.episode_alpha`; "" = every episode at `alpha`, which is then
    # the first of them); the model must read α (`--model general_alpha`)
    alphas: str = ""

    @property
    def alpha_choices(self) -> tuple[float, ...]:
        """The α of a run that mixes them (() for a run at one α)."""
        return parse_alphas(self.alphas) if self.alphas else ()

    def __post_init__(self):
        if self.init not in INITS:
            raise TransitnetError(f"unknown init {self.init!r}; choose one of {', '.join(INITS)}")
        if self.mask_rule not in MASK_RULES:
            raise TransitnetError(f"unknown mask rule {self.mask_rule!r}; choose one of "
                                  f"{', '.join(MASK_RULES)}")
        # every count has a stated maximum (transitnet.data.limits), checked before anything is built
        for name, high in (("episodes", MAX_EPISODES), ("n_envs", MAX_ENVS),
                           ("update_epochs", MAX_UPDATE_EPOCHS),
                           ("minibatch_size", MAX_ROLLOUT_STEPS),
                           ("rollout_steps", MAX_ROLLOUT_STEPS),
                           ("checkpoint_every", MAX_EPISODES), ("metrics_window", MAX_EPISODES),
                           ("episodes_per_city", MAX_EPISODES)):
            option = "--envs" if name == "n_envs" else "--" + name.replace("_", "-")
            check_count(option, getattr(self, name), 1, high)
        check_seed("--seed", self.seed)
        check_seed("sim_seed", self.sim_seed)
        if self.rollout_steps % self.n_envs:
            raise TransitnetError(f"rollout_steps {self.rollout_steps} is not a multiple of "
                                  f"--envs {self.n_envs}")
        if self.minibatch_size > self.rollout_steps:
            raise TransitnetError(f"minibatch_size {self.minibatch_size} exceeds rollout_steps "
                                  f"{self.rollout_steps}")
        if self.device not in ("cpu", "cuda"):
            raise TransitnetError(f"device must be 'cpu' or 'cuda', got {self.device!r}")
        ModelConfig.named(self.model)  # validates the name
        if not (0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1):
            raise TransitnetError("gamma must be in (0, 1] and gae_lambda in [0, 1]")
        if not self.learning_rate > 0:
            raise TransitnetError(f"learning rate must be positive, got {self.learning_rate}")
        if self.cities:
            parse_city_specs(self.cities)  # a malformed spec is refused before anything runs
        check_count("--rollout-workers", self.rollout_workers, 0, self.n_envs)
        self._check_alphas()

    def _check_alphas(self) -> None:
        from transitnet.env.features import reads_alpha

        if not self.alphas:
            return
        choices = parse_alphas(self.alphas)
        if len(choices) < 2:
            raise TransitnetError(f"--alpha {shown_text(self.alphas)}: give two or more different "
                                  f"values to mix, or one α")
        if self.alpha != choices[0]:
            raise TransitnetError(f"alpha {self.alpha:g} must be the first of alphas "
                                  f"{shown_text(self.alphas)}")
        if not reads_alpha(ModelConfig.named(self.model).features):
            raise TransitnetError(f"--alpha {shown_text(self.alphas)} trains one policy for several "
                                  f"α: its model must see α (--model general_alpha, not "
                                  f"{self.model})")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    @classmethod
    def preset(cls, name: str, **overrides) -> "PPOConfig":
        """A batch shape of `PPO_PRESETS` with any other fields given."""
        if name not in PPO_PRESETS:
            raise TransitnetError(f"unknown PPO preset {name!r}; choose one of "
                                  f"{', '.join(PPO_PRESETS)}")
        return cls(**{**PPO_PRESETS[name], **overrides})


def parse_alphas(text) -> tuple[float, ...]:
    """`--alpha A` or `A1,A2,…` as the α it names, each checked by the one α rule, at most
    `MAX_ALPHAS`, none twice; every error is one line that shows the option cut to 100
    characters."""
    from transitnet.data.limits import MAX_ALPHAS
    from transitnet.sim.scenario import validate_alpha

    items = str(text).split(",")
    if len(items) > MAX_ALPHAS:
        raise TransitnetError(f"--alpha {shown_text(text)}: at most {MAX_ALPHAS} values, got "
                              f"{len(items):,}")
    try:
        values = tuple(validate_alpha(t.strip()) for t in items)
    except TransitnetError as exc:
        raise TransitnetError(f"--alpha {shown_text(text)}: {exc}") from None
    if len(set(values)) != len(values):
        raise TransitnetError(f"--alpha {shown_text(text)}: give two or more different values to "
                              f"mix, or one α")
    return values


PPO_PRESETS = {  # the one table of batch shapes: commands, messages and experiments read it
    "paper": {"rollout_steps": 128, "minibatch_size": 16, "update_epochs": 8},  # the defaults
    "fast": {"rollout_steps": 128, "minibatch_size": 32, "update_epochs": 4},
    "large_batch": {"rollout_steps": 1024, "minibatch_size": 256, "update_epochs": 4},
    # the shipped policies' shape: 128 steps per env before each update, so GAE sees most of an
    # episode (~200 steps) instead of bootstrapping from the critic every 16 steps (paper shape,
    # 8 envs), where the critic explained ~0 % of the return and the policy did not improve
    "long_rollout": {"rollout_steps": 1024, "minibatch_size": 64, "update_epochs": 4},
}


def policy_outputs(model, graph, device, x, mask, prog, act):
    """(log π(act), entropy, value) of k states of one city under the current model."""
    k, n, n_feat = x.shape
    mask_mb = mask.to(device)
    logits, new_value = graph.forward(model, x.view(k * n, n_feat).to(device), k,
                                      mask=mask_mb.view(k * n), progress=prog.to(device))
    logp_all = masked_log_softmax_dense(logits.view(k, n), mask_mb)
    new_logp, entropy = policy_terms(logp_all, mask_mb, act.to(device))
    return new_logp, entropy, new_value


def ppo_losses(model, graph, cfg: "PPOConfig", device, x, mask, prog, act, old_logp, adv, ret):
    """The clipped PPO loss of one minibatch (k states) under the current model: a
    `ppo_math.PPOLoss` (loss, policy loss, value loss, entropy, ratio, log ratio). Before any
    gradient step the ratio is exactly 1: the rollout and the update run the same (eval-mode)
    model. `graph` is one `CityGraph` (x: (k, n, F)), or, for a minibatch of several cities,
    a list of (graph, positions, x, mask) groups whose outputs are put back in minibatch
    order."""
    if isinstance(graph, list):
        parts = [policy_outputs(model, g, device, xg, mg, prog[pos], act[pos])
                 for g, pos, xg, mg in graph]
        order = torch.cat([pos for _, pos, _, _ in graph])
        inv = torch.empty_like(order)
        inv[order] = torch.arange(len(order))
        new_logp, entropy, new_value = (torch.cat([p[i] for p in parts])[inv.to(device)]
                                        for i in range(3))
    else:
        new_logp, entropy, new_value = policy_outputs(model, graph, device, x, mask, prog, act)
    return ppo_loss(new_logp, old_logp.to(device), entropy, new_value, adv.to(device),
                    ret.to(device), clip_coef=cfg.clip_coef, ent_coef=cfg.ent_coef,
                    vf_coef=cfg.vf_coef, norm_adv=cfg.norm_adv)


ROLLOUT_MEMORY_LIMIT = 8 << 30
"""Bytes the rollout buffers of one update may take (observations of every transition)."""


def _check_rollout_memory(cfg: "PPOConfig", n_nodes: int) -> None:
    """Refuse a batch shape whose rollout buffers would not fit, before anything is allocated:
    they hold rollout_steps × nodes × (features + mask) numbers (float32 + bool)."""
    columns = ModelConfig.named(cfg.model).node_features
    need = int(cfg.rollout_steps) * int(n_nodes) * (4 * columns + 1)
    if need > ROLLOUT_MEMORY_LIMIT:
        raise TransitnetError(
            f"--rollout-steps {cfg.rollout_steps} on {n_nodes} nodes needs "
            f"{need / 2 ** 30:.1f} GiB of rollout buffers (limit "
            f"{ROLLOUT_MEMORY_LIMIT / 2 ** 30:.0f} GiB); use fewer --rollout-steps")


METRIC_FIELDS = ("update", "episodes", "steps", "return", "r_final", "psi", "omega", "sigma",
                 "tau", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction",
                 "explained_variance", "wall_time_s")


@dataclass
class TrainResult:
    out_dir: Path
    policy_path: Path
    updates: int
    episodes: int
    steps: int
    wall_time_s: float
    timings: dict
    model: ActorCritic


def run_config(cfg: PPOConfig, model_cfg: ModelConfig, reward: RewardConfig, city_label: str,
               extra: dict | None = None) -> dict:
    """The configuration a run is identified by (config.json; compared on --resume)."""
    d = {"ppo": cfg.to_dict(), "model": model_cfg.to_dict(), "reward": reward.to_dict(),
         "city": city_label}
    if extra:
        d.update(extra)
    return d


def prepare_training(cfg: PPOConfig, city=None):
    """The checks before a run touches anything: the device, the model (the `init_from`
    policy's when given), the city or cities (`city` overrides `cfg.city`; `cfg.cities`: every
    named one loaded and checked against the evaluation set; or the cities an earlier call
    returned) and the rollout buffers' memory. Returns (model config, device, cities: a `OneCity` or `TrainingCities`)."""
    model_cfg = ModelConfig.named(cfg.model)
    if cfg.init_from:
        from transitnet.learn.policy_file import load_policy

        start = load_policy(cfg.init_from)
        if start.model_config.to_dict() != model_cfg.to_dict():
            raise TransitnetError(f"--init-from {cfg.init_from}: its model is "
                                  f"{start.model_config.name!r}, not the run's --model "
                                  f"{cfg.model!r}; pass --model {start.model_config.name}")
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise TransitnetError("--device cuda: no CUDA device is available here")
    if isinstance(city, (OneCity, TrainingCities)):  # prepared already (train_in_folder)
        cities = city
        _check_rollout_memory(cfg, cities.largest_nodes() if cfg.cities
                              else cities.the_city.n_nodes)
    elif cfg.cities:
        cities = TrainingCities(cfg.cities, cfg.seed, cfg.episodes_per_city)
        cities.check_named()
        _check_rollout_memory(cfg, cities.largest_nodes())
    else:
        cities = OneCity(resolve_city(city if city is not None else cfg.city), cfg.city)
        _check_rollout_memory(cfg, cities.the_city.n_nodes)
    return model_cfg, torch.device(cfg.device), cities


def train(cfg: PPOConfig, out_dir, *, resume: bool = False, city=None, reward: RewardConfig | None = None,
          command: str | None = None, progress=None, stop_after_updates: int | None = None,
          tensorboard: bool = True, observer=None) -> TrainResult:
    """Train a policy; see the module docstring. `city` overrides `cfg.city` (a City object,
    e.g. a synthetic test city; `cfg.city` then only labels the run). `progress(row, done)` is
    called after every update. `stop_after_updates` ends the run early after that many updates
    in total, as if it had been killed right after its last checkpoint (for the resume test).
    `observer(model, row)` too is called after every update (e.g. to keep snapshots).
    With `cfg.rollout_workers` N > 0 the envs step in N Ray actors (`learn.rollout_workers`),
    on the cluster this process joined, else on a local one of N CPUs.
    Exact resume needs one torch thread, which the caller sets (`torch.set_num_threads(1)`).

    The run folder's own rules (one kind, one running run, config.json and the refusal of a
    resume with other settings) are `experiments.training.train_in_folder`, which the commands
    call; this is the trainer itself, which reads and writes its checkpoint, metrics.csv,
    TensorBoard events, policy.pt and curve.png in `out_dir`."""
    out = Path(out_dir)
    reward = reward or RewardConfig()
    model_cfg, device, cities = prepare_training(cfg, city)
    ckpt_path = out / "checkpoint.pt"
    out.mkdir(parents=True, exist_ok=True)

    # ----- seeding, model, optimiser, envs ---------------------------------------------------
    torch.manual_seed(cfg.seed)
    model = ActorCritic(model_cfg).to(device)
    if cfg.init_from:  # fine-tuning: the weights and input statistics of a trained policy
        from transitnet.learn.policy_file import load_policy

        model.load_state_dict(load_policy(cfg.init_from).model.state_dict())
    optimizer = _adam(model, cfg.learning_rate)
    gen = torch.Generator().manual_seed(cfg.seed)  # action sampling and minibatch shuffles

    def make_env(city_obj):
        return RouteDesignEnv(city_obj, init=cfg.init, alpha=cfg.alpha, sim_mode="fast",
                              sim_seed=cfg.sim_seed, reward=reward, mask_rule=cfg.mask_rule,
                              feature_set=model_cfg.features)

    workers = None  # rollouts in Ray actors: the envs live there, not in `slots`
    if cfg.rollout_workers:
        from transitnet.learn.rollout_workers import RayRollouts

        workers = RayRollouts(cfg, reward, cities)
        slots = []
    else:
        slots = [EnvSlot(cities, make_env, i, cfg.seed, cfg.alpha_choices)
                 for i in range(cfg.n_envs)]
    graphs = CityGraphs(device)
    multi = isinstance(cities, TrainingCities)
    normalizer = RewardNormalizer(cfg.n_envs, cfg.gamma, cfg.norm_reward)
    recent: deque = deque(maxlen=cfg.metrics_window)  # finished episodes' stats
    if resume and ckpt_path.exists():
        update, global_step, episodes_done, wall_offset = _load_checkpoint(
            ckpt_path, model, optimizer, gen, normalizer, slots, recent, workers)
        rows = _read_metrics(out / "metrics.csv", update)
    else:
        update, global_step, episodes_done, wall_offset = 0, 0, 0, 0.0
        rows: list[dict] = []
        for slot in slots:
            slot.reset()
        first = workers.reset() if workers is not None else [s.obs["x"] for s in slots]
        # input statistics start from the first states (then: every rollout, after its update,
        # so a rollout and its update see the same normalisation)
        model.update_input_stats(torch.from_numpy(np.concatenate(first)))
    _write_metrics(out / "metrics.csv", rows)
    if multi:
        _keep_city_metrics(out / CITY_METRICS, update)
    writer = _tensorboard(out, update + 1) if tensorboard else None

    buf = Rollout(cfg.rollout_steps // cfg.n_envs, cfg.n_envs)
    timings = {"rollout_forward_s": 0.0, "env_step_s": 0.0, "simulation_s": 0.0,
               "update_s": 0.0}
    def simulation_s() -> float:
        return workers.simulation_s() if workers is not None else sum(s.simulation_s
                                                                      for s in slots)

    sim_before = simulation_s()  # not the replays of a resume
    t_start = time.perf_counter()

    while episodes_done < cfg.episodes:
        if stop_after_updates is not None and update >= stop_after_updates:
            break
        # 1. rollout: n_envs × steps_per_env transitions; 2. GAE advantages (bootstrapped from
        # the value of the next observation); 3. the PPO update; 4. metrics, checkpoint
        ended: list[dict] = []
        if workers is not None:
            finished, next_value, held = workers.collect(model, buf, normalizer, recent,
                                                         timings, ended)
            graphs.add_missing(buf.key, lambda key: make_env(cities.city(key)))
        else:
            finished, static_emb = collect_rollout(model, graphs, slots, gen, normalizer,
                                                   reward, recent, buf, device, timings, ended)
            next_value = bootstrap_value(model, graphs, slots, static_emb, device)
            held = [s.key for s in slots]
        episodes_done += finished
        global_step += buf.T * buf.B
        advantages = compute_gae(buf.rew, buf.val, buf.done, next_value, cfg.gamma,
                                 cfg.gae_lambda)
        t0 = time.perf_counter()
        stats, b_ret, b_val = _ppo_update(model, optimizer, graphs, cfg, device, gen, buf,
                                          advantages, advantages + buf.val)
        timings["update_s"] += time.perf_counter() - t0
        update += 1
        graphs.keep(set(held))
        if multi:
            _append_city_metrics(out / CITY_METRICS, update, ended)

        row = metrics_row(update, episodes_done, global_step, recent, stats,
                          explained_variance(b_val, b_ret),
                          wall_offset + time.perf_counter() - t_start)
        rows.append(row)
        _append_metric(out / "metrics.csv", row)
        if writer is not None:
            for key in METRIC_FIELDS[3:]:
                if not math.isnan(row[key]):
                    writer.add_scalar(f"train/{key}", row[key], update)
        done = episodes_done >= cfg.episodes
        if update % cfg.checkpoint_every == 0 or done:
            _save_checkpoint(ckpt_path, model, optimizer, gen, normalizer, slots, recent, update,
                             global_step, episodes_done, row["wall_time_s"], workers)
        if progress is not None:
            progress(row, done)
        if observer is not None:
            observer(model, row)

    if writer is not None:
        writer.close()
    timings["simulation_s"] = simulation_s() - sim_before
    if workers is not None:
        workers.close()
    timings["env_step_s"] -= timings["simulation_s"]  # env steps without their simulations
    policy_path = out / "policy.pt"
    if episodes_done >= cfg.episodes:
        meta = {"city": cfg.city if not multi else f"cities:{cfg.cities}",
                "alpha": cfg.alphas or cfg.alpha,
                "init": cfg.init, "episodes": episodes_done,
                "updates": update, "steps": global_step, "seed": cfg.seed, "model": cfg.model,
                "command": command, "ppo": cfg.to_dict(), "reward": reward.to_dict()}
        save_policy(policy_path, model, model_cfg, meta)
        write_curve(out / "curve.png", rows, title=f"{meta['city']} α={meta['alpha']} {cfg.init}")
    return TrainResult(out, policy_path, update, episodes_done, global_step,
                       wall_offset + time.perf_counter() - t_start, timings, model)


# ----- the steps of `train` (the rollout's are in `learn.rollout`) -----------------------------
def _adam(model: nn.Module, learning_rate: float):
    """Adam, fused where torch has it (one kernel for all parameters: measured 6x cheaper per
    step than the loop here)."""
    try:
        return torch.optim.Adam(model.parameters(), lr=learning_rate, eps=1e-5, fused=True)
    except (RuntimeError, TypeError):  # a torch without fused Adam on this device
        return torch.optim.Adam(model.parameters(), lr=learning_rate, eps=1e-5)


def _load_checkpoint(path: Path, model, optimizer, gen, normalizer, slots, recent,
                     workers=None):
    """Restore a checkpoint into the run's objects (envs replayed, in the rollout workers when
    the run has them); returns (update, global_step, episodes_done, wall_time_s)."""
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable checkpoint is one message
        raise TransitnetError(f"{path}: unreadable checkpoint ({type(exc).__name__}); "
                              f"delete it to train this run from the start") from None
    model.load_state_dict(ck["model"])
    optimizer.load_state_dict(ck["optimizer"])
    gen.set_state(ck["generator"])
    torch.set_rng_state(ck["torch_rng"])
    normalizer.load(ck["normalizer"])
    if workers is not None:
        if len(ck.get("workers", [])) != len(workers.actors):
            raise TransitnetError(f"{path}: a checkpoint of another number of rollout workers")
        workers.restore(ck["envs"], ck["workers"])
    for slot, s in zip(slots, ck["envs"]):
        slot.replay(s["episode"], s["actions"], s["ep_return"])
    recent.extend(ck["recent"])
    return ck["update"], ck["global_step"], ck["episodes_done"], ck["wall_time_s"]


def _ppo_update(model, optimizer, graphs: CityGraphs, cfg: PPOConfig, device, gen, buf: Rollout,
                advantages, returns):
    """`update_epochs` passes over shuffled minibatches of the rollout, then the model's input
    statistics take in the rollout's states. Returns (the per-minibatch stats, the flat
    returns, the flat values)."""
    # the update runs the model in eval mode, as the rollout did: with dropout on here (the
    # paper config) the old and new log-probabilities came from different functions and the
    # ratio was not 1 before the first step (mean |r - 1| ≈ 0.03), so the clip acted on
    # dropout noise; the default model has no dropout, so nothing changes for it
    model.eval()
    N = buf.T * buf.B
    for t in range(buf.T):  # the graphs of every city in the rollout (envs may have moved on)
        for b in range(buf.B):
            if buf.key[t][b] not in graphs:
                raise TransitnetError("internal: a rollout city's graph was dropped")
    b_prog = buf.prog.view(N, -1)
    b_act, b_logp = buf.act.view(N), buf.logp.view(N)
    b_adv, b_ret, b_val = advantages.view(N), returns.view(N), buf.val.view(N)
    stats = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [],
             "clip_fraction": []}
    mb = cfg.minibatch_size
    for _epoch in range(cfg.update_epochs):
        perm = torch.randperm(N, generator=gen)
        for start in range(0, N, mb):
            idx = perm[start:start + mb]
            graph, x, mask = minibatch(buf, graphs, idx)
            loss, pg_loss, v_loss, ent, ratio, log_ratio = ppo_losses(
                model, graph, cfg, device, x, mask, b_prog[idx], b_act[idx],
                b_logp[idx], b_adv[idx], b_ret[idx])
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
            optimizer.step()
            with torch.no_grad():
                stats["approx_kl"].append(float(((ratio - 1) - log_ratio).mean()))
                stats["clip_fraction"].append(float(((ratio - 1).abs() > cfg.clip_coef)
                                                    .float().mean()))
            stats["policy_loss"].append(pg_loss.item())
            stats["value_loss"].append(v_loss.item())
            stats["entropy"].append(ent.item())
    model.update_input_stats(torch.cat([buf.x[t][b] for t in range(buf.T)
                                        for b in range(buf.B)]))
    return stats, b_ret, b_val


def metrics_row(update: int, episodes: int, steps: int, recent, stats: dict,
                explained_var: float, wall_time_s: float) -> dict:
    """One row of metrics.csv: the means of the last finished episodes (`recent`; NaN before
    the first) and of the update's per-minibatch stats."""
    row = {"update": update, "episodes": episodes, "steps": steps}
    for key in ("return", "r_final", "psi", "omega", "sigma", "tau"):
        row[key] = float(np.mean([e[key] for e in recent])) if recent else float("nan")
    for key, vals in stats.items():
        row[key] = float(np.mean(vals))
    row["explained_variance"] = explained_var
    row["wall_time_s"] = wall_time_s
    return row


# ----- helpers -------------------------------------------------------------------------------
def _save_checkpoint(path, model, optimizer, gen, normalizer, slots, recent, update, global_step,
                     episodes_done, wall_time_s, workers=None) -> None:
    held = workers.state() if workers is not None else {"envs": [s.state() for s in slots]}
    payload = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
               "generator": gen.get_state(), "torch_rng": torch.get_rng_state(),
               "normalizer": normalizer.state(), "envs": held["envs"],
               **({"workers": held["workers"]} if workers is not None else {}),
               "recent": list(recent), "update": update, "global_step": global_step,
               "episodes_done": episodes_done, "wall_time_s": wall_time_s}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def _tensorboard(out: Path, first_step: int):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # pragma: no cover - tensorboard is a dependency
        return None
    return SummaryWriter(log_dir=str(out / "tb"), purge_step=first_step)


def _write_metrics(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=METRIC_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write_text(path, buf.getvalue())


def _append_metric(path: Path, row: dict) -> None:
    """One row appended (a partial last line after a kill is dropped on resume)."""
    buf = io.StringIO()
    csv.DictWriter(buf, fieldnames=METRIC_FIELDS, lineterminator="\n").writerow(row)
    with open(path, "a", newline="") as fh:
        fh.write(buf.getvalue())


CITY_METRICS = "city_metrics.csv"
CITY_METRIC_FIELDS = ("update", "city", "episodes", "return", "r_final", "psi", "omega",
                      "sigma", "tau")


def _append_city_metrics(path: Path, update: int, ended: list[dict]) -> None:
    """A run on many cities: one row per city and update, the means of the episodes that
    ended on it during the update (metrics.csv averages over all cities)."""
    new = not path.exists()
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CITY_METRIC_FIELDS, lineterminator="\n")
    if new:
        w.writeheader()
    for city, rows in groups([e["city"] for e in ended]).items():
        w.writerow({"update": update, "city": city, "episodes": len(rows),
                    **{k: float(np.mean([ended[i][k] for i in rows]))
                       for k in CITY_METRIC_FIELDS[3:]}})
    with open(path, "a", newline="") as fh:
        fh.write(buf.getvalue())


def _keep_city_metrics(path: Path, up_to_update: int) -> None:
    """On resume: the rows of updates 1..up_to_update (later ones, and a partial last line
    after a kill, are dropped)."""
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if (r.get("update") or "").isdigit()
                and int(r["update"]) <= up_to_update and r.get("tau") not in (None, "")]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CITY_METRIC_FIELDS, lineterminator="\n",
                       extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _read_metrics(path: Path, up_to_update: int) -> list[dict]:
    """The metrics rows of updates 1..up_to_update (rows after the checkpoint are dropped)."""
    if not path.exists():
        return []
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            try:
                row = {k: (int(r[k]) if k in ("update", "episodes", "steps") else float(r[k]))
                       for k in METRIC_FIELDS}
            except (TypeError, ValueError, KeyError):
                continue
            if row["update"] <= up_to_update:
                rows.append(row)
    return rows
