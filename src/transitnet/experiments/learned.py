"""The learned designers in an experiment: which policy each configuration uses, training the
missing ones, and what experiment.json records about them.

Policies, per configuration (α, init) of the plan (`transitnet.learn.shipped` for the names):

1. `--policy NAME|PATH`: one policy for every configuration (a shipped name, a policy.pt or a
   RUN_DIR; also a policy of another city);
2. `--policies DIR`: `DIR/<city>-a<α>-<init>/policy.pt`, one `transitnet train` run per
   configuration; a missing one is trained there when `--train-episodes N` is given;
3. otherwise the policy shipped for the city, α and init; then `OUT/policies/<city>-a<α>-<init>/
   policy.pt`, where `--train-episodes N` trains the ones that are not shipped.

Every policy file is resolved (or its training planned) before anything is written, so a
missing policy is one error at the start, not a failure after hours of other designs.

experiment.json gains a `learned` entry: the SHA-256 of each configuration's policy file and
the N of learned_best_of_n. A resume whose policy file for a recorded configuration differs
is refused; configurations (or N) not recorded yet are added, so learned columns can be added to
an experiment that was run without them.

Budget: `learned` costs K fast simulations per design (one per route end of its one episode),
`learned_best_of_n` N × K. To compare it with a genetic budget of E simulations per design
(`--ga-evaluations E`), choose N = ⌊E / K⌋; the summary states both.
"""

from __future__ import annotations

from pathlib import Path

from transitnet.errors import TransitnetError

LEARNED_DESIGNERS = ("learned", "learned_best_of_n", "mcts", "learned_genetic")
TRAINED_POLICIES_FOLDER = "policies"
"""OUT/policies: where `--train-episodes` puts the runs it trains when no --policies is given."""


def uses_learned(settings) -> bool:
    return any(d in LEARNED_DESIGNERS for d in settings.designers)


def check_learned_settings(settings) -> None:
    """The learned options, checked with every other setting (before anything is written)."""
    from transitnet.data.limits import MAX_EPISODES, MAX_SAMPLES, check_count

    if settings.learned_samples is not None:
        check_count("--learned-samples", settings.learned_samples, 1, MAX_SAMPLES)
    if settings.train_episodes is not None:
        check_count("--train-episodes", settings.train_episodes, 1, MAX_EPISODES)
    if "learned_best_of_n" in settings.designers and settings.learned_samples is None \
            and getattr(settings, "sim_budget", None) is None:
        raise TransitnetError("learned_best_of_n needs --learned-samples N (networks sampled per "
                              "design); N = ⌊E / K⌋ uses no more fast simulations than a genetic "
                              "budget of --ga-evaluations E")
    if settings.learned_samples is not None and "learned_best_of_n" not in settings.designers:
        raise TransitnetError("--learned-samples applies to the learned_best_of_n designer; add it "
                              "to --designers")
    given = [o for o, v in (("--policy", settings.policy), ("--policies", settings.policies),
                            ("--train-episodes", settings.train_episodes)) if v is not None]
    if given and not uses_learned(settings):
        raise TransitnetError(f"{', '.join(given)}: no learned designer in --designers (add "
                              f"one of {', '.join(LEARNED_DESIGNERS)})")
    if settings.policy is not None and settings.policies is not None:
        raise TransitnetError("give --policy (one policy for every configuration) or --policies "
                              "DIR (one per configuration), not both")
    if settings.policy is not None and settings.train_episodes is not None:
        raise TransitnetError("--train-episodes trains the missing policies of --policies DIR "
                              "(or of the shipped set); --policy names one that exists")
    from transitnet.env.reward import RewardConfig

    if settings.train_episodes is not None and settings.reward != RewardConfig():
        raise TransitnetError("--train-episodes trains with the default reward coefficients "
                              "(those of `transitnet train`); this experiment uses others: "
                              "train the policies yourself and pass --policies DIR")
    if settings.policies is not None:
        p = Path(settings.policies)
        if p.exists() and not p.is_dir():
            raise TransitnetError(f"--policies {p}: is a file, not a folder of training runs")


def configurations(settings) -> list[tuple[float, str]]:
    """(α, init) of every learned design of the plan."""
    return [(float(a), i) for a in settings.alphas for i in settings.inits]


def plan_policies(settings, city, out: Path) -> dict:
    """{(α, init): (policy path, needs training)} for the plan; one error for a policy that is
    missing and will not be trained."""
    from transitnet.learn.shipped import policy_for, run_dir_policy, shipped_policy

    plan = {}
    for alpha, init in configurations(settings):
        if settings.policy is not None:
            plan[(alpha, init)] = (policy_for(city.name, alpha, init, policy=settings.policy),
                                   False)
            continue
        if settings.policies is not None:
            path = run_dir_policy(settings.policies, city.name, alpha, init)
            if path.is_file() or settings.train_episodes is not None:
                plan[(alpha, init)] = (path, not path.is_file())
                continue
            policy_for(city.name, alpha, init, policies_dir=settings.policies)  # raises
        shipped = shipped_policy(city.name, alpha, init)
        if shipped is not None:
            plan[(alpha, init)] = (shipped, False)
            continue
        trained = (Path(settings.trained_policies) if settings.trained_policies is not None
                   else out / TRAINED_POLICIES_FOLDER)
        path = run_dir_policy(trained, city.name, alpha, init)
        if path.is_file() or settings.train_episodes is not None:
            plan[(alpha, init)] = (path, not path.is_file())
            continue
        policy_for(city.name, alpha, init)  # raises: not shipped, says how to get one
    return plan


def training_seed_warnings(plan: dict, sim_seeds) -> list[str]:
    """One warning per policy of `plan` that was trained on one of the evaluation `sim_seeds`
    (its PPO run's simulation seed): its numbers there are on passenger draws it learned."""
    from transitnet.learn.policy_file import PolicyError
    from transitnet.sim.scenario import training_seed_clash

    out = []
    for (alpha, init), (path, _) in plan.items():
        if not Path(path).is_file():
            continue  # trained by this run: in the training range, disjoint by construction
        try:
            from transitnet.learn.shipped import open_policy

            meta = open_policy(path).meta
        except PolicyError:
            continue  # reported where the policy is used
        clash = training_seed_clash(meta, sim_seeds)
        if clash:
            out.append(f"warning: evaluation seed {', '.join(map(str, clash))} is the simulation "
                       f"seed the policy {path} was trained on (α = {alpha:g}, init {init}); "
                       f"its scores there are on passenger draws it learned — evaluate on "
                       f"other seeds (--sim-seed 1 2 3)")
    return out


def check_policy_files(plan: dict) -> None:
    """Read every policy file of `plan` that exists (those still to be trained are checked by
    their training's options), so a damaged or foreign file is one error before the experiment
    writes anything, not after experiment.json has claimed the folder for that command."""
    from transitnet.learn.shipped import open_policy  # the door the designs go through

    for path, _ in plan.values():
        if Path(path).is_file():
            open_policy(path)


def train_missing(plan: dict, settings, city, console=None) -> None:
    """Train every policy of `plan` that does not exist yet (`transitnet.learn.ppo`), into its
    run folder, with the experiment's simulation and reward settings and seed 0."""
    from transitnet.learn.shipped import format_alpha

    for (alpha, init), (path, needs) in plan.items():
        if not needs or Path(path).is_file():
            continue
        if console is not None:
            from transitnet.outputs.console_text import plain

            console.print(plain(f"training the policy for {city.name}, α = "
                                f"{format_alpha(alpha)}, init {init}: {settings.train_episodes} "
                                f"episodes into {Path(path).parent}"), highlight=False)
        train_policy(city, settings, alpha, init, Path(path).parent, console)
        if not Path(path).is_file():
            raise TransitnetError(f"training ended without writing {path}")


TRAIN_DEFAULTS = {"model": "default", "seed": 0, "device": "cpu", "envs": 8,
                  "preset": "long_rollout"}
"""The `transitnet train` options of the trainings an experiment runs: seed 0 and the shipped
policies' PPO batch shape (`PPO_PRESETS["long_rollout"]`, which learns where the paper's shape
does not, docs/model.md §15.5): each one is exactly `transitnet train --city C --alpha A --init I
--episodes N --preset long_rollout ...`."""


def train_policy(city, settings, alpha: float, init: str, run_dir: Path, console=None) -> None:
    """One `transitnet train` run into `run_dir` (its Rich progress when there is a console);
    a run folder left by an interrupted experiment is resumed from its last checkpoint."""
    resume = (Path(run_dir) / "config.json").is_file()
    if console is None:
        from rich.console import Console

        console = Console(quiet=True)
    from transitnet.experiments.training import run_training

    run_training(console, city=str(settings.city), alpha=float(alpha), init=init,
                 episodes=int(settings.train_episodes), out=str(run_dir), resume=resume,
                 **TRAIN_DEFAULTS)


def learned_fingerprint(settings, plan: dict) -> dict:
    """The `learned` entry of experiment.json: policy SHA-256 per configuration, N."""
    from transitnet.learn.shipped import format_alpha, policy_sha256

    fp = {"policies": {f"{init} a{format_alpha(alpha)}": policy_sha256(path)
                       for (alpha, init), (path, _) in plan.items()}}
    if "learned_best_of_n" in settings.designers:
        fp["best_of_n_samples"] = int(settings.learned_samples)
    return fp


def learned_changes(old, new) -> list[str]:
    """What differs between the recorded and the current `learned` entries, for the entries
    both hold (new ones are added, see `merged_learned`)."""
    if not isinstance(new, dict):
        return []
    if old is None:
        return []
    if not isinstance(old, dict):
        return [f"learned: {old!r} (there) is not a record of policies"]
    from transitnet.experiments.run_folder import flatten

    o, n = flatten(old), flatten(new)
    out = []
    for k in n:
        if k in o and o[k] != n[k]:
            a, b = o[k], n[k]
            short = (lambda v: f"{v[:8]}…" if isinstance(v, str) and len(v) == 64 else repr(v))
            what = (f"policy file of {k.split('.', 1)[1]}" if k.startswith("policies.")
                    else "best-of-N samples" if k == "best_of_n_samples" else k)
            out.append(f"learned {what}: {short(a)} (there) → {short(b)} (now)")
    return out


def merged_learned(old, new: dict) -> dict:
    """The recorded `learned` entry with the current run's new entries added."""
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in (old or {}).items()}
    for k, v in new.items():
        if isinstance(v, dict):
            merged.setdefault(k, {})
            for k2, v2 in v.items():
                merged[k].setdefault(k2, v2)
        else:
            merged.setdefault(k, v)
    return merged


def summary_line(settings, city) -> str | None:
    """The summary's line on the learned designers (policies, N and its simulation cost)."""
    if not uses_learned(settings):
        return None
    k = city.constraints.n_routes if city is not None else None
    parts = []
    src = (f"policy {settings.policy}" if settings.policy is not None else
           f"policies {settings.policies}/<city>-a<α>-<init>" if settings.policies is not None
           else "the shipped policy per city, α and init (else OUT/policies/<city>-a<α>-<init>)")
    parts.append(f"learned: greedy decoding of {src}"
                 + (f" (missing ones trained, {settings.train_episodes} episodes)"
                    if settings.train_episodes else "")
                 + (f", {k} fast simulations per design" if k else ""))
    if "learned_best_of_n" in settings.designers:
        n = settings.learned_samples
        cost = f" = {n * k} fast simulations per design" if k else ""
        ga = (f" (genetic budget: {settings.ga_evaluations} simulations)"
              if settings.ga_evaluations else "")
        parts.append(f"learned best-of-N: N = {n} sampled networks, the best by fast R_final"
                     f"{cost}{ga}")
    if "mcts" in settings.designers:
        b = getattr(settings, "sim_budget", None)
        parts.append("policy tree search (mcts): PUCT on the policy's priors, leaves valued by "
                     "the critic mixed with the R_final of a greedy policy rollout (λ = 0.5), "
                     "one fast simulation per complete network"
                     + (f", at most {b} per design" if b else ""))
    if "learned_genetic" in settings.designers:
        parts.append("policy-guided genetic (learned_genetic): the genetic algorithm with the "
                     "policy's networks in its first population and the policy rebuilding one "
                     "route as a mutation of 30 % of the children")
    return "- " + "; ".join(parts) + " (policy SHA-256 in experiment.json)"
