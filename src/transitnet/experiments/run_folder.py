"""A run folder (`--out DIR`) belongs to one kind of run, and while a run works in it, to that run.

- **One kind per folder.** `experiment`, `frontier` (experiment with several fleet budgets),
  `anytime` (with several simulation budgets), `benchmark` and `train` each keep their own
  files; a folder's kind is read from the record its run writes (experiment.json,
  frontier.csv or budget_<B>/, anytime.csv or sim_budget_<N>/, benchmark.json, config.json /
  checkpoint.pt) and, before that record exists (e.g. while an experiment trains its
  policies), from the kind noted in DIR/.lock. A run of another kind is refused with one line
  naming the folder and what it holds, before anything in it is touched.
- **One running run per folder.** `claim` holds an exclusive, non-blocking OS lock (`flock`) on
  DIR/.lock from the run's first write to its end; a second run stops at once with an error
  naming the folder and the pid of the run holding it. The kernel drops the lock when its
  holder's last descriptor closes (process end, `kill -9` included), so a lock held by no live
  process is simply taken. Forked workers close their copy (`forget_locks_in_child`): the lock
  means exactly "the run's own process is alive", never "some leftover child is".
- **A resume only against the same inputs.** Each kind records what its results depend on
  (`city_fingerprint`: SHA-256 of the city's files and content; settings; versions) and a rerun
  compares it with `fingerprint_changes`, refusing with the list of what changed
  (`refuse_changes`) — one diff for experiment, benchmark and train.
- **A refused run leaves nothing behind.** When the claimed block fails before anything but the
  lock file was written, the lock file and the folders the claim made are removed again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from transitnet.errors import TransitnetError

LOCK_NAME = ".lock"
KINDS = {
    "experiment": ("an experiment", ("experiment.json",)),
    "frontier": ("a cost–service frontier", ("frontier.csv",)),
    "anytime": ("an anytime curve", ("anytime.csv",)),
    "benchmark": ("a benchmark", ("benchmark.json",)),
    "train": ("a training run", ("config.json", "checkpoint.pt")),
}
"""kind -> (what the messages call it, the files that record it)."""
FRONTIER_PREFIX = "budget_"
"""A frontier's per-budget experiments: DIR/budget_<B>/ (`budget_folder`)."""
ANYTIME_PREFIX = "sim_budget_"
"""An anytime curve's per-budget experiments: DIR/sim_budget_<N>/ (`sim_budget_folder`)."""

_HELD: set[int] = set()
"""Descriptors of the locks this process holds (closed by `forget_locks_in_child`)."""


def _noun(kind: str) -> str:
    return KINDS[kind][0] if kind in KINDS else f"a {kind} run"


def _read_record(path: Path) -> dict:
    """The lock file's note {kind, pid, host} ({} when absent or unreadable: it is only a note)."""
    try:
        with open(path, "rb") as fh:
            obj = json.loads(fh.read(4096).decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return obj if isinstance(obj, dict) else {}


def folder_kinds(out) -> dict[str, str]:
    """{kind: the file that shows it} of what `out` holds (empty for a new or foreign folder)."""
    out = Path(out)
    if not out.is_dir():
        return {}
    found = {}
    for kind, (_, files) in KINDS.items():
        for name in files:
            if (out / name).is_file():
                found.setdefault(kind, name)
    for kind, prefix in (("frontier", FRONTIER_PREFIX), ("anytime", ANYTIME_PREFIX)):
        try:
            subs = sorted(p.name for p in out.iterdir()
                          if p.name.startswith(prefix) and p.is_dir())
        except OSError:
            subs = []
        if subs:
            found.setdefault(kind, subs[0] + "/")
    if not found:
        noted = _read_record(out / LOCK_NAME).get("kind")
        if noted in KINDS:
            found[noted] = LOCK_NAME
    return found


def check_kind(out, kind: str) -> None:
    """Refuse `out` when it holds a run of another kind than `kind` (one line, nothing touched)."""
    other = {k: f for k, f in folder_kinds(out).items() if k != kind}
    if other:
        what = " and ".join(f"{_noun(k)} ({Path(out) / f})" for k, f in other.items())
        raise TransitnetError(f"--out {out} holds {what}; {_noun(kind)} needs a folder of its "
                              f"own: use another --out folder")


def _pid_alive(pid) -> bool:
    if isinstance(pid, bool) or not isinstance(pid, int) or pid <= 0:
        return True  # unknown: do not claim it has ended
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _busy(out: Path, path: Path, kind: str) -> TransitnetError:
    rec = _read_record(path)
    noun = _noun(rec.get("kind", kind))
    pid = rec.get("pid")
    same_host = rec.get("host") == socket.gethostname()
    if same_host and not _pid_alive(pid):
        return TransitnetError(
            f"{out} is locked ({path}) by a process left over from {noun} (pid {pid}) that has "
            f"ended; end the process that still holds the lock (`fuser -v {path}` names it) "
            f"and rerun")
    who = f" (pid {pid})" if isinstance(pid, int) and not isinstance(pid, bool) else ""
    return TransitnetError(f"{out} is in use by another running {noun.split(' ', 1)[1]}{who}, "
                           f"which holds {path}; wait for it to end or use another --out folder")


def _lock(out: Path, kind: str) -> int:
    """Open and flock out/.lock; the descriptor (its file is still the one at the path)."""
    import fcntl

    path = out / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _busy(out, path, kind) from None
        except BaseException:
            os.close(fd)
            raise
        try:  # a refused run may have removed the file between open and flock: lock the new one
            st, now = os.fstat(fd), os.stat(path)
            if (st.st_dev, st.st_ino) == (now.st_dev, now.st_ino):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _made_folders(out: Path) -> list[Path]:
    """The folders `out.mkdir(parents=True)` would create, deepest first."""
    made, p = [], out
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    return made


@contextmanager
def claim(out, kind: str):
    """Make `out` (parents included) and hold it for one run of `kind` until the block ends.

    Checks the folder's kind before making anything and again under the lock; notes the kind
    and this process's pid in the lock file. A block that fails while the folder holds nothing
    but the lock file undoes the claim (lock file and the folders it made removed)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TransitnetError(f"--out {out}: is a file, not a folder")
    check_kind(out, kind)
    made = _made_folders(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    had_lock = path.exists()
    fd = _lock(out, kind)
    old = b""
    ok = False
    try:
        old = os.pread(fd, 4096, 0)
        check_kind(out, kind)  # a run of another kind may have ended just before we locked
        note = json.dumps({"kind": kind, "pid": os.getpid(), "host": socket.gethostname()})
        os.ftruncate(fd, 0)
        os.pwrite(fd, (note + "\n").encode(), 0)
        _HELD.add(fd)
        yield out
        ok = True
    finally:
        _HELD.discard(fd)
        try:
            if not ok:
                _undo(out, path, fd, had_lock, old, made)
        finally:
            os.close(fd)


def _undo(out: Path, path: Path, fd: int, had_lock: bool, old: bytes, made: list[Path]) -> None:
    """Undo a claim whose run wrote nothing (still holding the lock, so no run sees it half)."""
    try:
        if [p.name for p in out.iterdir()] != [LOCK_NAME]:
            return  # the run wrote something: it stays, and so does the lock file beside it
        if had_lock:
            os.ftruncate(fd, 0)
            os.pwrite(fd, old, 0)
            return
        path.unlink()
        for folder in made:
            folder.rmdir()
    except OSError:
        pass  # best effort: a folder that is not empty any more is someone's


def forget_locks_in_child() -> None:
    """In a forked worker: close the inherited lock descriptors (never unlock them: the lock is
    shared with the parent, which keeps holding it)."""
    for fd in list(_HELD):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD.clear()


def holds_run_folder(kind: str, arg: str = "out_dir"):
    """Decorator: run the function with its `arg` folder claimed for `kind` (see `claim`)."""
    import functools
    import inspect

    def wrap(fn):
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def run(*args, **kwargs):
            with claim(sig.bind(*args, **kwargs).arguments[arg], kind):
                return fn(*args, **kwargs)

        return run

    return wrap


# ----------------------------------------------------------------------------------------------
# the folder's layout, its inputs' fingerprints and what changed since a recorded run
# ----------------------------------------------------------------------------------------------
def design_name(key: tuple) -> str:
    """The stem of an experiment's design file: designer__init__a<α>__s<seed>."""
    designer, alpha, init, seed = key
    return f"{designer}__{init}__a{alpha}__s{seed}"


def budget_folder(out: Path, budget) -> Path:
    """The sub-experiment of one budget: DIR/budget_<B> (DIR/budget_existing)."""
    return Path(out) / f"{FRONTIER_PREFIX}{budget}"


def sim_budget_folder(out: Path, n: int) -> Path:
    """The sub-experiment of one simulation budget: DIR/sim_budget_<N>."""
    return Path(out) / f"{ANYTIME_PREFIX}{int(n)}"


def sha256_file(path) -> str:
    """SHA-256 of a file (`data.registry.sha256_file`, the one file hash)."""
    from transitnet.data.registry import sha256_file as digest

    return digest(path)


def sha256_parts(*parts) -> str:
    """SHA-256 of arrays / JSON-able values, shapes and dtypes included."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray) or (p is not None and hasattr(p, "__array__")):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\x00")
    return h.hexdigest()


def city_source_files(city, name: str) -> list[Path]:
    """The data files `city` was loaded from (city folder files or the Mumford instance's
    text files); empty when unknown (a City built in memory)."""
    folder = Path(city.source) if getattr(city, "source", "") else None
    if folder is None or not folder.is_dir():
        return []
    if (folder / "nodes.csv").is_file():
        names = ["city.json", "nodes.csv", "links.csv", "demand.csv", "existing_routes.json"]
    else:
        from transitnet.data.registry import DATASETS

        ds = DATASETS.get(str(name).lower())
        instance = getattr(ds, "instance", None)
        if not instance:
            return []
        names = [f"{instance}{part}.txt" for part in ("Coords", "TravelTimes", "Demand")]
    return [folder / n for n in names if (folder / n).is_file()]


def city_fingerprint(city, name: str) -> dict:
    """SHA-256 of every data file the city came from, and of its content (what the runs use:
    a registry's metadata or an in-memory City are covered by the content hashes)."""
    routes = [[r.name, list(map(int, r.stops)), list(map(int, r.path))]
              for r in city.existing_routes]
    cons = city.constraints
    return {
        "name": str(name),
        "source": str(getattr(city, "source", "")),
        "files": {p.name: sha256_file(p) for p in city_source_files(city, name)},
        "content": {
            "nodes": sha256_parts(list(city.node_ids), np.asarray(city.xy, dtype=float)),
            "links": sha256_parts(np.asarray(city.link_ends, dtype=np.int64),
                                   np.asarray(city.link_length, dtype=float),
                                   np.asarray(city.link_speed, dtype=float),
                                   None if city.link_time_override is None
                                   else np.asarray(city.link_time_override, dtype=float),
                                   list(city.link_names)),
            "demand": sha256_parts(np.asarray(city.demand, dtype=float)),
            "existing_routes": sha256_parts(routes),
            "metadata": sha256_parts(city.name, city.transit_center,
                                      [cons.n_routes, cons.min_nodes, cons.max_nodes]),
        },
    }


def json_safe(obj):
    """Plain JSON values: tuples as lists, non-finite floats as null, other objects as text."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    return str(obj)


def _short(v) -> str:
    return f"{v[:8]}…" if isinstance(v, str) and len(v) == 64 else json.dumps(v)


def flatten(d, prefix="") -> dict:
    """A nested dict as one level of dotted keys ({"a": {"b": 1}} -> {"a.b": 1})."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


_ABSENT = object()


def _hash_changes(old: dict, new: dict, absent: str) -> list[str]:
    """"city data changed: <part> sha256 a… → b…" for every part whose hash differs."""
    return [f"city data changed: {k} sha256 {_short(old[k]) if old.get(k) else absent} → "
            f"{_short(new[k]) if new.get(k) else absent}"
            for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def fingerprint_changes(old: dict, new: dict) -> list[str]:
    """What differs between two fingerprints, in words ("city data changed: demand.csv sha256
    ab12… → cd34…", "ga_budget.evaluations: 12 → 13")."""
    changes = []
    oc, nc = old.get("city", {}), new.get("city", {})
    if isinstance(oc, dict) and isinstance(nc, dict):
        of, nf = oc.get("files", {}) or {}, nc.get("files", {}) or {}
        ocon, ncon = oc.get("content", {}) or {}, nc.get("content", {}) or {}
        if isinstance(of, dict) and isinstance(ocon, dict):
            changes = _hash_changes(of, nf, "(no file)")
            if not changes:  # the files say nothing (or agree): report the content itself
                changes = _hash_changes(ocon, ncon, "(none)")
            old = {k: v for k, v in old.items() if k != "city"}
            new = {k: v for k, v in new.items() if k != "city"}
            old["city"] = {"name": oc.get("name")}
            new["city"] = {"name": nc.get("name")}
    fo, fn = flatten(old), flatten(new)
    for k in list(dict.fromkeys(list(fn) + list(fo))):
        a, b = fo.get(k, _ABSENT), fn.get(k, _ABSENT)
        if a != b:
            changes.append(f"{k}: {'(absent)' if a is _ABSENT else _short(a)} (there) → "
                           f"{'(absent)' if b is _ABSENT else _short(b)} (now)")
    return changes


def read_record(path: Path) -> dict:
    """A run's recorded fingerprint (experiment.json, benchmark.json); any damage is one clear
    error naming the file."""
    from transitnet.data.json_input import read_json_file
    from transitnet.errors import DataError

    try:  # the one bounded reader: size, nesting, numbers, NaN, duplicate keys (issue 17)
        obj, _ = read_json_file(path, expect=dict, own_record=True)
    except DataError as exc:
        raise TransitnetError(f"{exc}; not an experiment record of transitnet (damaged?), use "
                              f"another --out folder") from None
    return obj


def refuse_changes(out, changes: list[str], what: str) -> None:
    """The one refusal of a resume against other inputs: what changed, in words."""
    if changes:
        raise TransitnetError(f"{out} holds {what} ({'; '.join(changes)}); use another --out "
                              f"folder")


def check_out_folder(out: Path) -> None:
    """`--out` must be (or be creatable as) a folder: one clear error otherwise."""
    if out.exists() and not out.is_dir():
        raise TransitnetError(f"--out {out}: is a file, not a folder")
    p = out
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise TransitnetError(f"--out {out}: {p} is a file, so no folder can be made under it")
