"""Policy-guided Monte Carlo tree search over the design MDP (AlphaTransit-style, issue 22).

The tree's nodes are construction states (`RouteDesignEnv.clone`, no route-end simulations
inside the tree); an edge is one node appended to the route under construction. Per decision,
`simulations_per_move` tree simulations each run:

1. **selection** from the root by PUCT: argmax_a Q̄(s, a) + c · P(s, a) · √N(s) / (1 + N(s, a)),
   P the policy's probabilities over the admissible nodes, Q̄ the mean value of the child scaled
   to [0, 1] by the tree's lowest and highest values so far (MuZero's normalisation; a child
   not yet visited has its parent's mean: "first-play urgency" = the parent);
2. **expansion** of the leaf reached: its state is its parent's, cloned, plus the action; one
   forward of the policy-value network gives the priors of its children and the critic's value;
3. **evaluation**: a complete network (K routes) is scored exactly, R_final from one fast
   simulation (cached per network; these are the search's *simulations*, counted against
   `max_evaluations`); any other leaf gets the critic's value turned into R_final units (below);
   with `rollout_mix` λ > 0, AlphaGo's mixed evaluation: (1 − λ) · that + λ · the R_final of
   the policy's greedy completion of the leaf (one more counted simulation). The leaves of one
   decision's simulations are rolled out together (one batched forward per step) after the
   round, and their correction added along their paths;
4. **backup** of that value along the path (visit counts and value sums).

The decision is the root's most visited child (ties: the higher prior); the tree below it is
kept (tree reuse) and the rest dropped. Optional Dirichlet noise on the root's priors
(`dirichlet_alpha`; off by default, so a design is a pure function of the policy and the seed).

**The critic in R_final units.** The critic predicts the PPO return-to-go (normalised rewards,
every route end included), not the R_final of the finished network that the tree compares. So
the search calibrates it: before the tree, `warmup_samples` whole episodes are decoded from the
policy (the first greedy, the rest sampled) and simulated; every state on their paths gives a
pair (critic value, progress) → the R_final its episode reached, and a ridge regression on
[1, V, p, V·p] (p = steps taken / steps of the episode) maps a critic value to an expected
R_final. Each complete network the tree evaluates adds its path's pairs and the map is refit.
The warm-up episodes are ordinary candidates (and counted simulations): the search returns the
best network it evaluated, so it is never worse than the policy's greedy design.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from transitnet.env.design_env import RouteDesignEnv
from transitnet.env.reward import RewardConfig, terminal_reward
from transitnet.errors import TransitnetError
from transitnet.learn.model import ActorCritic
from transitnet.learn.policy_value import PolicyValue
from transitnet.learn.ppo_math import gumbel_argmax


@dataclass
class _Node:
    prior: float
    env: RouteDesignEnv | None = None
    children: dict[int, "_Node"] = field(default_factory=dict)
    visits: int = 0
    value_sum: float = 0.0
    terminal: bool = False
    exact: float | None = None  # R_final of a complete, evaluated network
    estimate: float = 0.0  # the value this node was first given (critic or exact)
    step: int = 0  # actions taken from the episode's start
    trie: "_Greedy | None" = None  # this state in the greedy-completion trie
    pending: bool = False  # selected this round, its forward not yet done (virtual loss on)
    blocked: int = -1  # the round in which every child below it was found pending

    @property
    def mean(self) -> float:
        return self.value_sum / self.visits if self.visits else self.estimate


class _Calibration:
    """Ridge regression of R_final on [1, V, p, V·p] over the states of evaluated episodes,
    kept as its normal equations (XᵀX, Xᵀy, n): adding an episode costs its own rows only."""

    def __init__(self, ridge: float = 1e-3):
        self.xtx = np.zeros((4, 4))
        self.xty = np.zeros(4)
        self.n = 0
        self.ridge = ridge
        self.coef = np.zeros(4)

    def add(self, states: list[tuple[float, float]], r_final: float) -> None:
        if not states:
            return
        x = self._design(np.asarray(states, dtype=float))
        self.xtx += x.T @ x
        self.xty += x.sum(axis=0) * float(r_final)
        self.n += len(x)
        a = self.xtx + self.ridge * self.n * np.diag([0.0, 1.0, 1.0, 1.0])
        self.coef = np.linalg.lstsq(a, self.xty, rcond=None)[0]

    @staticmethod
    def _design(vp: np.ndarray) -> np.ndarray:
        v, p = vp[:, 0], vp[:, 1]
        return np.stack([np.ones_like(v), v, p, v * p], axis=1)

    def __call__(self, value: float, progress: float) -> float:
        c = self.coef
        return float(c[0] + c[1] * value + c[2] * progress + c[3] * value * progress)


_BLOCKED = object()  # `_select`: every path from the root ends at a pending leaf


class _Greedy:
    """A state in the trie of action sequences from the tree's first state, with what the
    policy's greedy completion of it is known to reach: `result` = (network key, steps left).
    Greedy decoding is deterministic, so a rollout that reaches a state on an earlier
    rollout's path stops there and takes that rollout's network (no forwards, no simulation)."""

    __slots__ = ("next", "result")

    def __init__(self):
        self.next: dict[int, _Greedy] = {}
        self.result: tuple[tuple, int] | None = None

    def child(self, action: int) -> "_Greedy":
        t = self.next.get(action)
        if t is None:
            t = self.next[action] = _Greedy()
        return t


class TreeSearch:
    """One design by policy-guided tree search (see the module docstring); `run()` returns
    (RouteNetwork, info)."""

    def __init__(self, model: ActorCritic, city, *, alpha: float, init: str, seed: int,
                 sim_seed: int, config, sim_config=None, reward: RewardConfig | None = None,
                 mask_rule: str = "paper", n_routes=None, max_nodes=None, min_nodes=None):
        self.model, self.cfg = model, config
        self.reward = reward or RewardConfig()
        self.alpha, self.sim_seed, self.sim_config = float(alpha), int(sim_seed), sim_config
        self.seed = int(seed)
        self.env = RouteDesignEnv(city, init=init, alpha=alpha, sim_mode="fast",
                                  sim_seed=sim_seed, sim_config=sim_config, reward=self.reward,
                                  mask_rule=mask_rule, feature_set=model.cfg.features,
                                  simulate=False, n_routes=n_routes, max_nodes=max_nodes,
                                  min_nodes=min_nodes)
        self.city = self.env.city
        self.pv = PolicyValue(model, self.env)
        self.gen = torch.Generator().manual_seed(self.seed)
        self.rng = np.random.default_rng([self.seed, 0x7EE])
        self.evaluated: dict[tuple, float] = {}
        self.simulations = 0
        self.calibration = _Calibration()
        self.best: tuple | None = None  # (valid, r_final, -order) , routes
        self.lo, self.hi = math.inf, -math.inf
        self._steps_total = None
        self._trie = _Greedy()  # greedy completions, from the state after reset
        self._round_id = 0
        self.root_seed = self.seed  # the env seed the tree is rooted at (`start_draws`)

    # ----- the network ------------------------------------------------------------------------
    def _evaluate(self, env: RouteDesignEnv) -> float | None:
        """R_final of the complete network of `env` (one counted fast simulation, cached);
        None when the budget is spent."""
        key = tuple(tuple(r) for r in env.builder.routes)
        if key in self.evaluated:
            return self.evaluated[key]
        cap = self.cfg.max_evaluations
        if cap is not None and self.simulations >= cap:
            return None
        value, _, _ = terminal_reward(self.city, env.network(), alpha=self.alpha, mode="fast",
                                      seed=self.sim_seed, reward=self.reward,
                                      sim_config=self.sim_config)
        r = float(value)
        self.simulations += 1
        self.evaluated[key] = r
        valid = not any(env.builder.short_of_min(rt) for rt in env.builder.routes)
        cand = ((valid, r, -len(self.evaluated)), key)
        if self.best is None or cand[0] > self.best[0]:
            self.best = cand
        return r

    # ----- warm-up: the policy's own episodes calibrate the critic ------------------------------
    def _episode(self, greedy: bool) -> float | None:
        env = self.env.clone()
        states, trail = [], [self._trie]
        while not env.builder.done:
            logp, values, _ = self.pv([env])
            states.append(float(values[0]))
            a = (int(np.argmax(logp[0])) if greedy
                 else int(gumbel_argmax(torch.from_numpy(logp), self.gen)[0]))
            env.step(a)
            trail.append(trail[-1].child(a))
        r = self._evaluate(env)
        if greedy:  # the greedy episode is every one of its states' greedy completion
            self._record(trail, env)
        if r is not None:
            total = len(states)
            self._steps_total = total
            self.calibration.add([(v, i / total) for i, v in enumerate(states)], r)
        return r

    def _choose_start_draw(self) -> None:
        """Reset the root environment at the design seed — or, with `start_draws` D > 1 and
        random starts, at the best of D start draws by their greedy networks' R_final — and
        decode the root's greedy episode (the first warm-up; its path fills the trie)."""
        draws = max(int(self.cfg.start_draws), 1)
        if draws == 1 or self.env.init != "random":
            self.env.reset(seed=self.seed)
            self._episode(greedy=True)
            return
        more = np.random.SeedSequence([self.seed, 0xD1A7]).generate_state(draws - 1)
        best, cap = None, self.cfg.max_evaluations
        for s in [self.seed] + [int(x) for x in more]:
            if cap is not None and self.simulations >= cap:
                break
            self.env.reset(seed=s)
            self._trie = _Greedy()
            r = self._episode(greedy=True)
            r = -math.inf if r is None else r
            if best is None or r > best[0]:
                best = (r, s, self._trie)
        _, seed, trie = best
        self.env.reset(seed=seed)
        self._trie = trie
        self.root_seed = seed

    @staticmethod
    def _record(trail: list[_Greedy], env: RouteDesignEnv) -> None:
        key = tuple(tuple(r) for r in env.builder.routes)
        for i, t in enumerate(trail):
            t.result = (key, len(trail) - 1 - i)

    # ----- the tree -----------------------------------------------------------------------------
    def _progress(self, node: _Node) -> float:
        return min(node.step / max(self._steps_total or 1, 1), 1.0)

    def _expand_terminal(self, node: _Node) -> float:
        node.terminal = True
        r = self._evaluate(node.env)
        node.exact = r
        node.estimate = r if r is not None else node.estimate
        return node.estimate

    def _expand(self, nodes: list[_Node]) -> list[float]:
        """Give non-terminal `nodes` (their env set) their children's priors and their values,
        one batched forward for all; returns the values (critic, in R_final units)."""
        if not nodes:
            return []
        logp, values, masks = self.pv([n.env for n in nodes])
        out = []
        for node, lp, value, mask in zip(nodes, logp, values, masks):
            probs = np.exp(lp)
            probs[~mask] = 0.0
            node.children = {int(a): _Node(prior=float(probs[a]), step=node.step + 1)
                             for a in np.flatnonzero(probs > 0)}
            if not node.children:  # every admissible prior underflowed: keep the mask, uniform
                cand = np.flatnonzero(mask)
                node.children = {int(a): _Node(prior=1.0 / len(cand), step=node.step + 1)
                                 for a in cand}
            node.estimate = self.calibration(float(value), self._progress(node))
            out.append(node.estimate)
        return out

    def _rollouts(self, leaves: list[_Node]) -> list[float | None]:
        """R_final of the policy's greedy completion of each leaf's state (copies, stepped in
        lockstep with batched forwards; a copy that reaches a state of an earlier rollout
        stops and takes its network), None once the budget is spent; the new states join the
        critic's calibration."""
        n = len(leaves)
        sims: list[RouteDesignEnv | None] = [None] * n
        trails = [[leaf.trie] for leaf in leaves]
        states: list[list[float]] = [[] for _ in leaves]
        joined: list[tuple[tuple, int] | None] = [leaf.trie.result for leaf in leaves]
        live = [i for i in range(n) if joined[i] is None]
        for i in live:
            sims[i] = leaves[i].env.clone()
        while live:
            logp, values, _ = self.pv([sims[i] for i in live])
            for i, a, v in zip(live, logp.argmax(axis=1), values):
                a = int(a)
                states[i].append(float(v))
                sims[i].step(a)
                t = trails[i][-1].child(a)
                trails[i].append(t)
                if t.result is not None:
                    joined[i] = t.result
            live = [i for i in live if joined[i] is None and not sims[i].builder.done]
        out = []
        for i, leaf in enumerate(leaves):
            if joined[i] is None:  # completed here
                self._record(trails[i], sims[i])
                key, left = tuple(tuple(r) for r in sims[i].builder.routes), 0
                r = self._evaluate(sims[i])
            else:
                key, left = joined[i]
                for k, t in enumerate(trails[i][:-1]):
                    t.result = (key, left + len(trails[i]) - 1 - k)
                r = self.evaluated.get(key)
            st = states[i]
            if r is not None and st:
                total = leaf.step + len(st) + left
                self.calibration.add([(v, (leaf.step + k) / total) for k, v in enumerate(st)],
                                     r)
            out.append(r)
        return out

    def _mix_rollouts(self, pending: list[tuple[list[_Node], _Node]]) -> None:
        """AlphaGo's leaf value for the leaves expanded this round: (1 − λ) · the critic's
        estimate (already backed up) + λ · the rollout's R_final; the difference is added
        along each leaf's path."""
        lam = float(self.cfg.rollout_mix)
        cap = self.cfg.max_evaluations
        if lam <= 0 or not pending or (cap is not None and self.simulations >= cap):
            return
        for (path, leaf), r in zip(pending, self._rollouts([lf for _, lf in pending])):
            if r is None:
                continue
            mixed = (1 - lam) * leaf.estimate + lam * r
            delta = mixed - leaf.estimate
            leaf.estimate = mixed
            self.lo, self.hi = min(self.lo, mixed), max(self.hi, mixed)
            for n in path:
                n.value_sum += delta

    def _score(self, parent: _Node, child: _Node) -> float:
        q = child.mean if child.visits else parent.mean
        span = self.hi - self.lo
        qn = (q - self.lo) / span if span > 1e-12 else 0.5
        return qn + self.cfg.c_puct * child.prior * math.sqrt(max(parent.visits, 1)) \
            / (1 + child.visits)

    def _select(self, root: _Node):
        """One tree simulation's descent. A new leaf is stepped and, if it completes the
        network, scored exactly and backed up; otherwise it gets a virtual loss (one visit at
        the tree's lowest value along its path, so the round's next descents look elsewhere)
        and is returned as (path, leaf) for the round's batched forward; a leaf already pending
        is passed over (its siblings compete), and a node with nothing left below it this
        round too (the descent restarts). None when the descent ended on a terminal state,
        `_BLOCKED` (no simulation) when nothing is left to pick until the pending are expanded."""
        path = [root]
        node = root
        while node.children and not node.terminal:
            free = [k for k, c in node.children.items()
                    if not c.pending and c.blocked != self._round_id]
            if not free:  # nothing left to pick below this node this round: try again above
                if node is root:
                    return _BLOCKED
                node.blocked = self._round_id
                path, node = [root], root
                continue
            a = max(free, key=lambda k: (self._score(node, node.children[k]), -k))
            child = node.children[a]
            if child.env is None:
                child.env = node.env.clone()
                child.env.step(a)
                child.trie = node.trie.child(a)
                child.estimate = node.mean
                path.append(child)
                if child.env.builder.done:
                    self._backup(path, self._expand_terminal(child))
                    return None
                child.pending = True
                self._virtual(path, +1)
                return path, child
            path.append(child)
            node = child
        value = node.exact if node.terminal and node.exact is not None else node.mean
        self._backup(path, value)
        return None

    def _virtual(self, path: list[_Node], sign: int) -> None:
        loss = self.lo if math.isfinite(self.lo) else 0.0
        for n in path:
            n.visits += sign
            n.value_sum += sign * loss

    def _round(self, root: _Node, n: int) -> None:
        """`n` tree simulations in waves: descents under virtual loss until nothing is left to
        pick, one forward for the wave's new leaves, their backups; then the round's leaves'
        rollouts (AlphaGo's mix)."""
        self._round_id += 1
        done, picked = 0, []
        while done < n:
            wave = []
            while done < n:
                got = self._select(root)
                if got is _BLOCKED:
                    break
                done += 1
                if got is not None:
                    wave.append(got)
            if not wave:  # the tree below the root is exhausted (the episode's end is near)
                break
            for path, _ in wave:
                self._virtual(path, -1)
            for (path, leaf), value in zip(wave, self._expand([lf for _, lf in wave])):
                leaf.pending = False
                self._backup(path, value)
            picked += wave
            self._round_id += 1  # the wave's leaves are expanded: nothing is blocked now
        self._mix_rollouts(picked)

    def _backup(self, path: list[_Node], value: float) -> None:
        self.lo, self.hi = min(self.lo, value), max(self.hi, value)
        for n in path:
            n.visits += 1
            n.value_sum += value

    def _root_noise(self, root: _Node) -> None:
        a = self.cfg.dirichlet_alpha
        if a is None or len(root.children) < 2:
            return
        keys = sorted(root.children)
        noise = self.rng.dirichlet([a] * len(keys))
        eps = self.cfg.dirichlet_share
        for k, z in zip(keys, noise):
            c = root.children[k]
            c.prior = (1 - eps) * c.prior + eps * float(z)

    def run(self):
        from transitnet.network.routes import RouteNetwork

        t0 = time.perf_counter()
        was_training = self.model.training
        self.model.eval()
        try:
            self._choose_start_draw()
            for i in range(1, max(int(self.cfg.warmup_samples), 1)):
                self._episode(greedy=False)
            warm = self.simulations
            per_move = self.cfg.moves_for(self.env.n_routes, self.env.max_nodes)
            root = _Node(prior=1.0, env=self.env.clone(), trie=self._trie)
            self._expand([root])
            moves = 0
            while not root.terminal:
                self._root_noise(root)
                self._round(root, per_move)
                a = max(root.children, key=lambda k: (root.children[k].visits,
                                                      root.children[k].prior, -k))
                child = root.children[a]
                if child.env is None:  # never visited (a tiny S): step it now
                    child.env = root.env.clone()
                    child.env.step(a)
                    child.trie = root.trie.child(a)
                    if child.env.builder.done:
                        self._expand_terminal(child)
                    else:
                        self._expand([child])
                root.children = {}  # drop the siblings' subtrees
                root = child
                moves += 1
                if root.terminal and root.exact is None:
                    self._evaluate(root.env)
        finally:
            self.model.train(was_training)
        if self.best is None:
            raise TransitnetError("tree search evaluated no network (max_evaluations must be "
                                  "at least 1)")
        (valid, r_final, _), routes = self.best
        net = RouteNetwork(self.city, [list(r) for r in routes])
        path_key = tuple(tuple(r) for r in root.env.builder.routes) if root.env else None
        return net, {"r_final": r_final, "simulations": self.simulations,
                     "warmup_simulations": warm, "moves": moves, "forwards": self.pv.forwards,
                     "simulations_per_move": per_move, "root_seed": int(self.root_seed),
                     "tree_path_r_final": self.evaluated.get(path_key),
                     "valid": bool(valid), "design_s": time.perf_counter() - t0}
