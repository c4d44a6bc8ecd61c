"""One validation of a simulation scenario: α, seed, mode and engine (docs/model.md §1).

A scenario is checked once, where it is made, by `validate_scenario`; `evaluate`, the design
environment, the designers, the CLI and the experiment runner all call it, so they accept and
reject the same values with the same message. The rules:

- α (modal split) ∈ (0, 1] — `transitnet.network.validate_alpha`, the rule the frequencies use;
  at α = 0 no passenger rides and the service rate σ is undefined;
- seed: a whole number in 0..2^63−1 (NumPy's seeding rejects negative seeds, a float seed would
  be silently truncated, and UXsim fails on 2^63 and above);
- mode: "fast" (event-driven buses on a link-time table) or "uxsim" (UXsim co-simulation);
- engine (UXsim mode): "python" or "cpp".
"""

from __future__ import annotations

import numbers

from transitnet.data.limits import SEED_LIMIT, shown
from transitnet.errors import TransitnetError
from transitnet.network.service import ScenarioError, validate_alpha

__all__ = ["MODES", "ENGINES", "ScenarioError", "validate_scenario", "validate_alpha",
           "validate_seed", "validate_mode", "validate_engine", "TRAINING_SEED_BASE",
           "validate_evaluation_seed", "training_seed_clash", "check_scenario_options"]  # validate_alpha: network's rule
MODES = ("fast", "uxsim")
"""Simulation modes of `evaluate`."""
ENGINES = ("python", "cpp")
"""UXsim engines (`SimConfig.uxsim_engine`)."""


def validate_seed(seed) -> int:
    """A seed is a whole number 0 <= seed < 2**63 (`transitnet.data.limits.SEED_LIMIT`: NumPy and
    UXsim take it; 2**63 passes Python and fails deep inside UXsim); returns it as an int."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) \
            or not 0 <= seed < SEED_LIMIT:
        raise ScenarioError(f"seed must be a whole number in 0..2^63-1, got {shown(seed)}")
    return int(seed)


TRAINING_SEED_BASE = 2 ** 62
"""Simulation seeds from 2^62 to 2^63 − 1 belong to training (`PPOConfig.sim_seed`, docs/model.md
§15): a policy never learns the passenger draws it is scored on, because evaluation seeds
(`validate_evaluation_seed`: simulate, experiment, design, map) lie below 2^62."""


def validate_evaluation_seed(seed) -> int:
    """The seed of an evaluation: 0 <= seed < 2^62 (the training range lies above it)."""
    seed = validate_seed(seed)
    if seed >= TRAINING_SEED_BASE:
        raise ScenarioError(f"seeds from 2^62 on are reserved for training simulations; an "
                            f"evaluation seed must be in 0..2^62-1, got {seed}")
    return seed


def training_seed_clash(policy_meta: dict, seeds) -> list[int]:
    """The evaluation `seeds` that the policy of `policy_meta` was trained on (its PPO run's
    simulation seed, recorded in the policy file): evaluating there scores the policy on the
    passenger draws it learned. Policies trained since the training range exists never clash."""
    ppo = policy_meta.get("ppo") if isinstance(policy_meta, dict) else None
    trained = ppo.get("sim_seed") if isinstance(ppo, dict) else None
    if isinstance(trained, bool) or not isinstance(trained, int):
        return []
    return sorted({int(s) for s in seeds if int(s) == trained})


def validate_mode(mode) -> str:
    if mode not in MODES:
        raise ScenarioError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def validate_engine(engine) -> str:
    if engine not in ENGINES:
        raise ScenarioError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    return engine


def validate_scenario(alpha, seed=0, mode: str = "fast", engine: str = "python"
                      ) -> tuple[float, int, str, str]:
    """Check a scenario and return it normalised: (float α, int seed, mode, engine).

    Raises `ScenarioError` (a `TransitnetError` and a `ValueError`; `AlphaError` for α) with a
    one-line message naming the value.
    """
    return validate_alpha(alpha), validate_seed(seed), validate_mode(mode), validate_engine(engine)


def check_scenario_options(*, alpha, seed=0, mode="fast", engine="python",
                           seed_option: str = "--seed", evaluation: bool = True) -> None:
    """The one scenario rule, its messages prefixed with the option that
    carried the value (`seed_option`: the name the command gives its seed). `evaluation`: the
    seed is a simulation seed of an evaluation, so the training range (2^62..) is refused; a
    design seed (random starts, samples) only has to be a seed."""
    for option, check, value in (("--alpha", validate_alpha, alpha),
                                 (seed_option, validate_evaluation_seed if evaluation
                                  else validate_seed, seed),
                                 ("--mode", validate_mode, mode),
                                 ("--engine", validate_engine, engine)):
        try:
            check(value)
        except TransitnetError as exc:
            raise TransitnetError(f"{option}: {exc}") from None
