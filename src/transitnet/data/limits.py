"""The stated limits of every count, budget and seed a user can give, checked before anything
is allocated or started.

A number that is legal for Python can still be hostile: `--envs 100000` builds 100,000
environments, a policy file that claims 10⁶ channels asks for terabytes, `--ga-seconds 1e300`
is finite and runs for ever, and a seed of 2⁶³ passes Python but not UXsim's NumPy. Each such
value has one maximum here (README *Command line* lists them), and `check_count` /
`check_budget` give the one-line error that names the option, the value and the range.
"""

from __future__ import annotations

import math
import numbers

from transitnet.errors import TransitnetError

SEED_LIMIT = 2 ** 63
"""Seeds are whole numbers 0 <= seed < 2**63 (what every random generator of the stack takes)."""

MAX_DESIGNS = 1_000            # experiment --designs (designs per designer and configuration)
MAX_JOBS = 256                 # experiment --jobs (worker processes)
MAX_SECONDS = 7 * 24 * 3600.0  # any time budget (--ga-seconds, benchmark --budget-s): one week
MAX_EVALUATIONS = 100_000_000  # --ga-evaluations, benchmark --budget-evals
MAX_SAMPLES = 100_000          # --learned-samples, design --samples
MAX_EPISODES = 10_000_000      # train --episodes, experiment --train-episodes
MAX_ENVS = 1_024               # train --envs
MAX_ROLLOUT_STEPS = 1 << 20    # train --rollout-steps
MAX_UPDATE_EPOCHS = 1_000      # train --update-epochs
MAX_POPULATION = 100_000       # genetic / benchmark --population
MAX_BENCH_SEEDS = 1_000        # benchmark --seeds
MAX_VEHICLES = 1_000_000       # --fleet-budget
MAX_WIDTH = 4_096              # a policy's channels / hidden units per layer
MAX_HEADS = 64                 # a policy's attention heads per layer
MAX_LAYERS = 64                # a policy's GATv2 layers, MLP layers
MAX_PARAMETERS = 50_000_000    # a policy's weights (the paper's model has 655k)
MAX_ALPHAS = 16                # train --alpha A1,A2,…: modal splits one policy is trained for


def check_count(option: str, value, low: int = 1, high: int | None = None) -> int:
    """`value` is a whole number in [low, high]; returns it as int, else one clear error."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TransitnetError(f"{option} must be a whole number, got {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        bound = f"{low}..{high:,}" if high is not None else f">= {low}"
        raise TransitnetError(f"{option} must be in {bound}, got {shown(value)}")
    return value


def check_budget(option: str, value, high: float = MAX_SECONDS, allow_inf: bool = False) -> float:
    """A positive finite number <= `high` (or inf where `allow_inf`); returns it as float."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise TransitnetError(f"{option} must be a number, got {value!r}") from None
    if math.isinf(v) and v > 0 and allow_inf:
        return v
    if not (v > 0) or v > high:
        raise TransitnetError(f"{option} must be in (0, {high:,g}], got {value!r}")
    return v


def check_seed(option: str, value) -> int:
    """A seed: a whole number 0 <= seed < 2**63."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) \
            or not 0 <= value < SEED_LIMIT:
        raise TransitnetError(f"{option} must be a whole number in 0..2^63-1, got "
                              f"{shown(value)}")
    return int(value)


def shown(value) -> str:
    """A value for a message: a 4,000-digit integer is shown by its size, not spelled out
    (Python refuses to spell out integers past 4,300 digits)."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) \
            and abs(int(value)).bit_length() > 200:
        return f"a {abs(int(value)).bit_length()}-bit integer"
    return repr(value) if not isinstance(value, numbers.Integral) else str(int(value))
