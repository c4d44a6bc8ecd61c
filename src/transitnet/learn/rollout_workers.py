"""PPO rollouts in Ray actors (`train --rollout-workers N --backend ray`, issue 23).

Why: on a large city an update's time is the environments' simulations, which are independent
per env. Each of N actors steps a contiguous block of the run's env slots with its own copy of
the policy (the driver's weights and input statistics, sent with every rollout) and its own
sampling generator; the driver gathers the blocks into the one rollout buffer, normalises the
rewards, computes GAE and takes the gradient steps. With N = 0 the trainer is the single
process one (`learn.rollout`).

What stays as it was:

- every env slot keeps its index, so its episodes have the same reset seeds;
- the reward normaliser runs in the driver, step by step over the whole (T, B) batch, in the
  single-process order (the actors return raw rewards);
- exact resume: the checkpoint holds every slot's unfinished episode (replayed by its actor)
  and every actor's sampling generator.

What changes: each actor's forwards batch only its own envs, and actor w samples with a
generator seeded from (seed, w), so a run with N workers is reproducible for the same seed and
N (tested), not equal to the single-process run.
"""

from __future__ import annotations

import weakref

import numpy as np
import torch

from transitnet.errors import TransitnetError


def worker_seed(seed: int, worker: int) -> int:
    """The sampling seed of rollout worker `worker` (independent streams, not the driver's)."""
    return int(np.random.SeedSequence([int(seed), 23, int(worker)]).generate_state(1)[0])


def slot_blocks(n_envs: int, workers: int) -> list[list[int]]:
    """The env slots of each worker: contiguous, as even as they go."""
    return [list(map(int, b)) for b in np.array_split(np.arange(n_envs), workers)]


class _RawRewards:
    """The reward 'normaliser' of an actor's rollout: it keeps the raw rewards (float64, as the
    environment gives them) for the driver, which normalises them."""

    def __init__(self):
        self.rows: list = []

    def __call__(self, rewards, dones):
        self.rows.append(np.array(rewards, dtype=np.float64))
        return np.asarray(rewards, dtype=np.float32)


class RolloutActor:
    """One rollout worker: its env slots, its policy copy, its generator (a Ray actor class:
    `ray.remote(RolloutActor)`)."""

    def __init__(self, cfg, reward, cities, slots: list[int], worker: int):
        """`cfg`: the run's PPOConfig, `reward` its RewardConfig (as objects: this module does
        not import the trainer that imports it)."""
        torch.set_num_threads(1)  # one CPU per actor; the rollout repeats exactly
        from transitnet.env.design_env import RouteDesignEnv
        from transitnet.learn.model import ActorCritic, ModelConfig
        from transitnet.learn.rollout import CityGraphs, EnvSlot

        self.cfg, self.reward = cfg, reward
        model_cfg = ModelConfig.named(cfg.model)
        self.device = torch.device("cpu")
        self.model = ActorCritic(model_cfg)
        self.gen = torch.Generator().manual_seed(worker_seed(cfg.seed, worker))

        def make_env(city_obj):
            return RouteDesignEnv(city_obj, init=cfg.init, alpha=cfg.alpha, sim_mode="fast",
                                  sim_seed=cfg.sim_seed, reward=self.reward,
                                  mask_rule=cfg.mask_rule, feature_set=model_cfg.features)

        self.slots = [EnvSlot(cities, make_env, i, cfg.seed, cfg.alpha_choices) for i in slots]
        self.graphs = CityGraphs(self.device)

    def reset(self) -> list:
        """Start every slot's first episode; its first observation's node features."""
        for s in self.slots:
            s.reset()
        return [s.obs["x"] for s in self.slots]

    def rollout(self, weights: dict, steps: int) -> dict:
        """`steps` steps of every slot with the driver's `weights`: the block's buffers (raw
        rewards), its finished episodes and the bootstrap values of its last observations."""
        import time

        from transitnet.learn.rollout import Rollout, bootstrap_value, collect_rollout

        self.model.load_state_dict(weights)
        buf = Rollout(steps, len(self.slots))
        timings = {"rollout_forward_s": 0.0, "env_step_s": 0.0}
        ended: list = []
        recent: list = []
        sim_before = sum(s.simulation_s for s in self.slots)
        t0 = time.perf_counter()
        raw = _RawRewards()
        finished, static_emb = collect_rollout(self.model, self.graphs, self.slots, self.gen,
                                               raw, self.reward, recent, buf,
                                               self.device, timings, ended)
        next_value = bootstrap_value(self.model, self.graphs, self.slots, static_emb,
                                     self.device)
        self.graphs.keep({s.key for s in self.slots})
        x, mask = buf.x, buf.mask
        if len({k for row in buf.key for k in row}) == 1:  # one city: two arrays, which Ray
            x = torch.stack([torch.stack(row) for row in x]).numpy()  # sends without pickling
            mask = torch.stack([torch.stack(row) for row in mask]).numpy()  # every tensor
        return {"x": x, "mask": mask, "key": buf.key, "prog": buf.prog,
                "act": buf.act, "logp": buf.logp, "val": buf.val, "rew": np.stack(raw.rows),
                "done": buf.done, "finished": finished, "recent": recent, "ended": ended,
                "next_value": next_value, "keys": [s.key for s in self.slots],
                "timings": timings, "wall_s": time.perf_counter() - t0,
                "simulation_s": sum(s.simulation_s for s in self.slots) - sim_before}

    def state(self) -> dict:
        """What a checkpoint keeps of this worker: its slots' unfinished episodes, its
        generator."""
        return {"envs": [s.state() for s in self.slots], "generator": self.gen.get_state()}

    def restore(self, state: dict) -> None:
        """Continue from a checkpoint: every slot's episode replayed, the generator set."""
        for slot, s in zip(self.slots, state["envs"]):
            slot.replay(s["episode"], s["actions"], s["ep_return"])
        self.gen.set_state(state["generator"])

    def simulation_s(self) -> float:
        return float(sum(s.simulation_s for s in self.slots))


class RayRollouts:
    """The driver's side: N actors, one rollout buffer gathered from their blocks."""

    def __init__(self, cfg, reward, cities):
        """On the cluster this process joined (`experiments.ray_backend.connect`, which
        `train_in_folder` calls), else on a local one of N CPUs started here."""
        try:
            import ray
        except ImportError:
            raise TransitnetError("--rollout-workers needs Ray, an optional extra: "
                                  "pip install 'transitnet[ray]'") from None
        n = cfg.rollout_workers  # 1..n_envs (PPOConfig checks it)
        if not ray.is_initialized():
            import logging

            ray.init(num_cpus=n, logging_level=logging.ERROR, log_to_driver=False)
        self.ray = ray
        self.blocks = slot_blocks(cfg.n_envs, n)
        actor = ray.remote(num_cpus=1, max_restarts=0)(RolloutActor)
        cities_ref = ray.put(cities)
        self.actors = [actor.remote(cfg, reward, cities_ref, block, w)
                       for w, block in enumerate(self.blocks)]
        # the actors hold a CPU each: they end with this object, also when training raises
        self._finalizer = weakref.finalize(self, _kill_actors, ray, list(self.actors))

    def _get(self, refs):
        from ray.exceptions import RayActorError, RayTaskError

        try:
            return self.ray.get(refs)
        except RayActorError as exc:
            raise TransitnetError(f"a rollout worker died ({str(exc).splitlines()[0][:120]}); "
                                  f"rerun with --resume to continue from the last "
                                  f"checkpoint") from None
        except RayTaskError as exc:  # an error of the work (a damaged checkpoint's replay):
            cause = getattr(exc, "cause", None)  # its own one line, not the remote traceback
            if isinstance(cause, TransitnetError):
                raise cause from None
            raise

    def reset(self) -> list:
        return [x for xs in self._get([a.reset.remote() for a in self.actors]) for x in xs]

    def collect(self, model, buf, normalizer, recent, timings, ended) -> tuple[int, torch.Tensor,
                                                                                 list]:
        """Fill the driver's `buf` (T, B) from the actors' blocks; rewards normalised here, in
        the single-process order. Returns (episodes finished, bootstrap values (B,), the keys
        every slot holds now)."""
        weights = {k: v.detach().cpu() for k, v in model.state_dict().items()}
        wref = self.ray.put(weights)
        parts = self._get([a.rollout.remote(wref, buf.T) for a in self.actors])
        raw = np.zeros((buf.T, buf.B))
        next_value = torch.zeros(buf.B)
        finished = 0
        keys: list = [None] * buf.B
        for block, part in zip(self.blocks, parts):
            cols = torch.as_tensor(block)
            if isinstance(part["x"], np.ndarray):  # one city: (T, b, n, F) and (T, b, n)
                part["x"] = torch.from_numpy(np.array(part["x"]))
                part["mask"] = torch.from_numpy(np.array(part["mask"]))
            for t in range(buf.T):
                for j, b in enumerate(block):
                    buf.x[t][b], buf.mask[t][b] = part["x"][t][j], part["mask"][t][j]
                    buf.key[t][b] = part["key"][t][j]
            buf.prog[:, cols] = part["prog"]
            buf.act[:, cols] = part["act"]
            buf.logp[:, cols] = part["logp"]
            buf.val[:, cols] = part["val"]
            buf.done[:, cols] = part["done"]
            raw[:, block] = part["rew"]
            next_value[cols] = part["next_value"]
            finished += part["finished"]
            recent.extend(part["recent"])
            ended.extend(part["ended"])
            for j, b in enumerate(block):
                keys[b] = part["keys"][j]
            for k, v in part["timings"].items():  # summed over the workers (CPU seconds)
                timings[k] = timings.get(k, 0.0) + v
        for t in range(buf.T):
            buf.rew[t] = torch.from_numpy(normalizer(raw[t], buf.done[t].numpy().astype(bool)))
        return finished, next_value, keys

    def state(self) -> dict:
        states = self._get([a.state.remote() for a in self.actors])
        return {"envs": [e for s in states for e in s["envs"]],
                "workers": [s["generator"] for s in states]}

    def restore(self, envs: list, generators: list) -> None:
        refs, at = [], 0
        for a, block, g in zip(self.actors, self.blocks, generators):
            refs.append(a.restore.remote({"envs": envs[at:at + len(block)], "generator": g}))
            at += len(block)
        self._get(refs)

    def simulation_s(self) -> float:
        return float(sum(self._get([a.simulation_s.remote() for a in self.actors])))

    def close(self) -> None:
        self._finalizer()


def _kill_actors(ray, actors) -> None:
    if ray.is_initialized():  # at the interpreter's exit Ray may have gone first
        for a in actors:
            ray.kill(a)
