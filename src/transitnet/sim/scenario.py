"""One validation of a simulation scenario: α, seed, mode and engine (docs/model.md §1).

A scenario is checked once, where it is made, by `validate_scenario`; `evaluate`, the design
environment, the designers, the CLI and the experiment runner all call it, so they accept and
reject the same values with the same message. The rules:

- α (modal split) ∈ (0, 1] — `transitnet.network.validate_alpha`, the rule the frequencies use;
  at α = 0 no passenger rides and the service rate σ is undefined;
- seed: a whole number ≥ 0 (NumPy's seeding rejects negative seeds, and a float seed would be
  silently truncated);
- mode: "fast" (event-driven buses on a link-time table) or "uxsim" (UXsim co-simulation);
- engine (UXsim mode): "python" or "cpp".
"""

from __future__ import annotations

import numbers

from transitnet.network.service import ScenarioError, validate_alpha

__all__ = ["MODES", "ENGINES", "ScenarioError", "validate_scenario", "validate_alpha",
           "validate_seed", "validate_mode", "validate_engine"]  # validate_alpha: network's rule
MODES = ("fast", "uxsim")
"""Simulation modes of `evaluate`."""
ENGINES = ("python", "cpp")
"""UXsim engines (`SimConfig.uxsim_engine`)."""


def validate_seed(seed) -> int:
    """A seed is a whole number >= 0; returns it as an int."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ScenarioError(f"seed must be a whole number >= 0, got {seed!r}")
    return int(seed)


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
