"""Where a policy comes from: the policies shipped in the package, a RUN_DIR, or a file.

Every command that takes a policy (`design --policy`, `experiment --policy/--policies`, the
`learned` designers) resolves it here, so a name means the same file everywhere.

**The one door** is `open_policy`: a name or path (or a city, α and init, by the precedence of
`policy_for`) in, an `OpenedPolicy` out — the file resolved, hashed (SHA-256), loaded (cached
per file content) and, given a city, checked against it and fitted to the design constraints.

**Shipped policies** live in the package, one folder per policy::

    transitnet/learn/policies/<name>/policy.pt     the trained policy (learn.policy_file format)
    transitnet/learn/policies/<name>/config.json   the training run's config.json
    transitnet/learn/policies/<name>/command.txt   the exact `transitnet train ...` command

with `<name> = <city>-a<α>-<init>`, e.g. `bloomington-a0.3-random` (α spelled as in
results.csv: 0.3, 1.0). A folder counts as shipped once it holds a policy.pt; until the lead adds
them there are none, and every lookup says so instead of failing later.

**Trained runs** (`--policies DIR`) use the same names: `DIR/<city>-a<α>-<init>/policy.pt`,
i.e. DIR holds one `transitnet train --out DIR/<name>` run per configuration.

**A path** names a policy.pt file, or a RUN_DIR that holds one (`RUN_DIR/policy.pt`).
"""

from __future__ import annotations

import copy
import os
import re
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from transitnet.errors import TransitnetError

SHIPPED_DIR = Path(__file__).resolve().parent / "policies"
"""The package folder of the shipped policies."""
POLICY_FILE = "policy.pt"
SHIPPED_NAME = re.compile(r"^(?P<city>[a-z0-9_]+)-a(?P<alpha>[0-9.]+)-(?P<init>transit_center|random)$")
"""`<city>-a<α>-<init>`: the name of a shipped policy and of a run folder under --policies."""


def format_alpha(alpha) -> str:
    """0.3 -> "0.3", 1 -> "1.0" (the spelling of results.csv and of the policy names)."""
    s = f"{float(alpha):g}"
    return s if any(ch in s for ch in ".e") else s + ".0"


def policy_name(city: str, alpha, init: str) -> str:
    """The name of the policy for a configuration: `bloomington-a0.3-random`. It names a folder,
    so in a city name from a city.json (`[/]`, `../x`) every character but letters, digits,
    `.`, `-` and `_` becomes `_` (registry names are unchanged)."""
    safe = re.sub(r"[^\w.-]", "_", str(city).lower()) or "city"
    return f"{safe}-a{format_alpha(alpha)}-{init}"


def shipped_names() -> list[str]:
    """Names of the policies shipped in the package (folders that hold a policy.pt)."""
    if not SHIPPED_DIR.is_dir():
        return []
    return sorted(p.name for p in SHIPPED_DIR.iterdir()
                  if SHIPPED_NAME.match(p.name) and (p / POLICY_FILE).is_file())


def shipped_policy(city: str, alpha, init: str) -> Path | None:
    """The shipped policy.pt for this city, α and init, or None when none is shipped."""
    path = SHIPPED_DIR / policy_name(city, alpha, init) / POLICY_FILE
    return path if path.is_file() else None


def _shipped_list() -> str:
    names = shipped_names()
    return (f"shipped policies: {', '.join(names)}" if names
            else "no policies are shipped in this installation yet")


SHIPPED_PRESET = "long_rollout"
"""The row of `learn.ppo.PPO_PRESETS` (the batch shape) the shipped policies were trained with."""


def how_to_train(city: str, alpha, init: str) -> str:
    """The command that trains the missing policy (for error messages), with the shipped
    policies' batch shape."""
    return (f"transitnet train --city {city} --alpha {format_alpha(alpha)} --init {init} "
            f"--preset {SHIPPED_PRESET} --out RUN_DIR")


def resolve_policy(name_or_path, *, option: str = "--policy") -> Path:
    """The policy.pt a `--policy` word names: a shipped name, a policy file or a RUN_DIR.

    A word without a path separator that matches a shipped policy is that policy (write
    `./NAME` for a local folder of the same name). Anything else is a path; a folder must hold
    a policy.pt. Every failure is one TransitnetError naming the word."""
    word = os.fspath(name_or_path)
    if not word:
        raise TransitnetError(f"{option}: empty policy name")
    if os.sep not in word and "/" not in word and word in shipped_names():
        return SHIPPED_DIR / word / POLICY_FILE
    path = Path(word)
    if path.is_dir():
        inner = path / POLICY_FILE
        if not inner.is_file():
            raise TransitnetError(f"{option} {word}: folder has no {POLICY_FILE} (a run of "
                                  f"`transitnet train --out RUN_DIR` writes RUN_DIR/{POLICY_FILE} "
                                  f"when it ends)")
        return inner
    if path.is_file():
        return path
    looks_like_path = os.sep in word or "/" in word or word.endswith(".pt")
    if looks_like_path and not SHIPPED_NAME.match(word):
        raise TransitnetError(f"{option} {word}: no such policy file or folder")
    raise TransitnetError(f"{option} {word}: unknown policy name and no such file or folder; "
                          f"{_shipped_list()}")


def run_dir_policy(policies_dir, city: str, alpha, init: str) -> Path:
    """`DIR/<city>-a<α>-<init>/policy.pt` (may not exist yet: the caller trains or refuses)."""
    return Path(policies_dir) / policy_name(city, alpha, init) / POLICY_FILE


def policy_for(city: str, alpha, init: str, *, policy=None, policies_dir=None) -> Path:
    """The policy a learned design of (city, α, init) uses, by the documented precedence:

    1. `policy` (`--policy NAME|PATH`): one policy for every configuration;
    2. `policies_dir` (`--policies DIR`): `DIR/<city>-a<α>-<init>/policy.pt`;
    3. the shipped policy for the city, α and init.

    A missing policy is one error that says how to get one."""
    if policy is not None:
        return resolve_policy(policy)
    if policies_dir is not None:
        path = run_dir_policy(policies_dir, city, alpha, init)
        if not path.is_file():
            raise TransitnetError(
                f"--policies {policies_dir}: no {path.relative_to(Path(policies_dir))} for "
                f"{city}, α = {format_alpha(alpha)}, init {init}; train it with "
                f"`{how_to_train(city, alpha, init).replace('RUN_DIR', str(path.parent))}` "
                f"(or give --train-episodes N to `transitnet experiment`)")
        return path
    path = shipped_policy(city, alpha, init)
    if path is None:
        general = policy_name("general", alpha, init)
        hint = (f"--policy {general} designs cities it was not trained on; "
                if shipped_policy("general", alpha, init) is not None else "")
        raise TransitnetError(
            f"no shipped policy {policy_name(city, alpha, init)} ({_shipped_list()}); {hint}train one "
            f"with `{how_to_train(city, alpha, init)}` and pass --policy RUN_DIR, point "
            f"--policies at a folder of trained runs, pass --policy with another policy, or "
            f"let `transitnet experiment --train-episodes N` train it")
    return path


def policy_sha256(path) -> str:
    """SHA-256 of a policy file (what an experiment records, so a resume with another policy
    is refused)."""
    from transitnet.data.registry import sha256_file

    return sha256_file(path)


@lru_cache(maxsize=8)
def _load(path: str, sha256: str):
    from transitnet.learn.policy_file import load_policy

    return load_policy(path)


def read_policy(path):
    """(LoadedPolicy, SHA-256) of the policy file at `path`, loaded once per file content;
    a missing, foreign or damaged file is one `PolicyError` naming it."""
    from transitnet.learn.policy_file import PolicyError

    try:
        sha = policy_sha256(path)
    except FileNotFoundError:
        raise PolicyError(f"{path}: policy file not found") from None
    except IsADirectoryError:
        raise PolicyError(f"{path}: is a folder, not a policy file") from None
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive with its index at the end
        size = Path(path).stat().st_size
        raise PolicyError(f"{path}: not a policy file ({'empty' if size == 0 else f'{size} bytes'}"
                          f", not the archive torch.save writes: damaged, cut short or another "
                          f"kind of file)")
    return _load(str(path), sha), sha


@dataclass(frozen=True)
class OpenedPolicy:
    """A policy ready to design with: what `open_policy` returns."""

    loaded: object  # learn.policy_file.LoadedPolicy (model in eval mode, config, meta)
    path: Path  # the policy.pt it was read from
    sha256: str
    city: object = None  # the City it was checked against, with the constraints asked for

    @property
    def meta(self) -> dict:
        return self.loaded.meta


def check_city_readable(city) -> None:
    """A city the policy can read: nodes with road links (the graph the GNN walks)."""
    if city.n_nodes < 2 or city.n_links < 1:
        raise TransitnetError(f"city {city.name}: a policy needs a road graph with links, got "
                              f"{city.n_nodes} node(s) and {city.n_links} link(s)")


def open_policy(policy=None, *, city=None, alpha=None, init=None, policies_dir=None,
                constraints=None) -> OpenedPolicy:
    """The one door to a policy: resolve, hash, load, check the city, fit the constraints.

    `policy` is a `--policy` word (shipped name, policy.pt or RUN_DIR; `resolve_policy`). Without
    it the policy of (`city`, `alpha`, `init`) is looked up by `policy_for`'s precedence
    (`policies_dir`, then the shipped set). `city` (a City) is checked to be readable by a
    policy; `constraints` ((K, L_min, L_max) or a DesignConstraints) then give
    `OpenedPolicy.city`, the city with those design constraints (the city itself when they are
    its own; the environment reads K, L_min, L_max from the city). Errors come in that order:
    an unknown name, an unreadable file, a city without a road graph."""
    if policy is not None:
        path = resolve_policy(policy)
    else:
        path = policy_for(city.name, alpha, init, policies_dir=policies_dir)
    loaded, sha = read_policy(path)
    fitted = None
    if city is not None:
        check_city_readable(city)
        fitted = city if constraints is None else _with_constraints(city, constraints)
    return OpenedPolicy(loaded, Path(path), sha, fitted)


def _with_constraints(city, constraints):
    from transitnet.data.city import DesignConstraints

    cons = (constraints if isinstance(constraints, DesignConstraints)
            else DesignConstraints(*constraints))
    if cons == city.constraints:
        return city
    c = copy.copy(city)
    c.constraints = cons
    return c


SHIPPED_FILES = (POLICY_FILE, "config.json", "command.txt")
"""What a shipped policy folder holds (and what pyproject's package-data puts in the wheel)."""


def ship_policy(run_dir, *, dest=None) -> Path:
    """Copy a finished `transitnet train` run into the shipped set: `dest/<name>/` with its
    policy.pt, config.json and command.txt (the exact command, from config.json), the name from
    the run's city, α and init. Returns the folder. The lead's one step per shipped policy:
    `python -m transitnet.learn.shipped RUN_DIR ...`."""
    import shutil

    from transitnet.atomic import atomic_path, atomic_write_text
    from transitnet.data.json_input import read_json_file
    from transitnet.learn.policy_file import load_policy

    run = Path(run_dir)
    policy = run / POLICY_FILE
    load_policy(policy)  # a policy this transitnet reads (PolicyError otherwise)
    try:  # the one bounded JSON reader (issue 17)
        config, _ = read_json_file(run / "config.json", expect=dict, allow_nan=True,
                                   own_record=True)
        ppo, command = config["run"]["ppo"], config["command"]
        # a run on many cities (`train --cities`) ships as general-a<α>-<init>
        name = policy_name("general" if ppo.get("cities") else ppo["city"], ppo["alpha"],
                           ppo["init"])
    except (TransitnetError, OSError, ValueError, KeyError, TypeError) as exc:
        raise TransitnetError(f"{run / 'config.json'}: not the config.json of a finished "
                              f"`transitnet train` run ({exc})") from None
    if not command or not SHIPPED_NAME.match(name):
        raise TransitnetError(f"{run}: a shipped policy needs a registry city and the command "
                              f"that trained it; got name {name!r}, command {command!r}")
    folder = Path(dest if dest is not None else SHIPPED_DIR) / name
    folder.mkdir(parents=True, exist_ok=True)
    for f in (POLICY_FILE, "config.json"):
        with atomic_path(folder / f) as tmp:
            shutil.copyfile(run / f, tmp)
    atomic_write_text(folder / "command.txt", command + "\n")
    return folder


if __name__ == "__main__":  # pragma: no cover - the lead's shipping step
    import sys

    for arg in sys.argv[1:]:
        out = ship_policy(arg)
        print(f"{arg} -> {out} ({(out / POLICY_FILE).stat().st_size / 1e6:.2f} MB policy.pt)")
