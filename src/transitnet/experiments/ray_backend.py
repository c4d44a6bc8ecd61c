"""The Ray backend of experiments and benchmarks (`--backend ray`, issue 23).

Why Ray: a study of several cities × α × budgets × designers × seeds outgrows one machine, and a
distributed engine that schedules, retries and moves data is not something to write by hand.
What it keeps from the local pool (`experiments.pool`):

- **The driver alone writes the folder.** A task designs, saves and evaluates its design in a
  temporary folder *on its worker*, and returns the row with the bytes of every file it wrote;
  the driver writes those files (atomically, the design's info first, then the design, then its
  map) and only then records the row. A cluster therefore needs no shared file system, a task
  that dies leaves nothing behind, and the files are byte for byte what a local run writes.
- **Resume.** A design file the driver already holds goes to the task with it, and the task
  evaluates it instead of designing again (the local rule).
- **Lost workers.** A task whose worker process or node dies is retried by Ray up to
  `TASK_RETRIES` times (Ray's system-failure retries, `max_retries`); an error raised by the work
  itself (bad data, a broken constraint) is not retried: it stops the run as it does locally.
- **Data sent once.** The city, the settings, the fast evaluator's car link tables and the
  policy files go into Ray's object store once per run (`ray.put`), not once per task.
- **Same code everywhere.** Before anything is written, every node of the cluster is asked which
  transitnet it runs (version and a hash of its source files); a node without transitnet, or
  with another one, is refused in one line.
"""

from __future__ import annotations

import functools
import hashlib
import socket
import tempfile
from pathlib import Path

from transitnet.errors import ExperimentInterrupted, TransitnetError, shown_text

TASK_RETRIES = 3
"""Times Ray reruns a task whose worker process or node died (system failures only)."""

CONNECT_TIMEOUT_S = 5.0
"""How long the address of `--ray-address` may take to accept a TCP connection."""

PROBE_TIMEOUT_S = 120.0
"""How long every node of the cluster has to say which transitnet it runs."""

POLL_S = 0.2

BACKENDS = ("local", "ray")

_session: dict = {}  # the cluster this process joined: {"address": …, "line": …}


def check_backend(backend: str, ray_address: str | None) -> None:
    """--backend is local or ray; --ray-address only with ray (one line each)."""
    if backend not in BACKENDS:
        raise TransitnetError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise TransitnetError("--ray-address needs --backend ray")


# ----------------------------------------------------------------------------------------------
# joining the cluster
# ----------------------------------------------------------------------------------------------
def require_ray():
    """The `ray` module, or one line saying how to install it."""
    try:
        import ray
    except ImportError:
        raise TransitnetError("--backend ray needs Ray, an optional extra: "
                              "pip install 'transitnet[ray]'") from None
    return ray


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 over the source files of this transitnet (relative path and bytes): two
    processes with the same value run the same code, whatever their version string says."""
    import transitnet

    root = Path(transitnet.__file__).parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    return h.hexdigest()


def check_address(address: str) -> None:
    """A `host:port` or `ray://host:port` address that accepts a TCP connection within
    `CONNECT_TIMEOUT_S` (else one line); `auto` is left to Ray (it reads the local cluster's
    address file)."""
    if address == "auto":
        return
    shown = shown_text(address)
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise TransitnetError(f"--ray-address {shown}: expected HOST:PORT, "
                              f"ray://HOST:PORT or auto")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except (OSError, UnicodeError, ValueError) as exc:  # a host name IDNA cannot encode too
        why = getattr(exc, "strerror", None) or str(exc).splitlines()[0][:80] or \
            type(exc).__name__
        raise TransitnetError(f"--ray-address {shown}: cannot reach a Ray cluster there "
                              f"({why}); start one with `ray start --head` or check the "
                              f"address") from None


def connect(address: str | None, num_cpus: int) -> str:
    """Join the cluster at `address` (or start a local one with `num_cpus` CPUs), once per
    process, and check that every node runs this transitnet. Returns a line describing it."""
    ray = require_ray()
    key = address or f"local:{num_cpus}"
    if _session.get("address") == key and ray.is_initialized():
        return _session["line"]
    if ray.is_initialized():  # another cluster (or one a caller started): use it as it is
        if _session.get("address") not in (None, key):
            ray.shutdown()
    if not ray.is_initialized():
        import logging

        if address:
            check_address(address)
        try:
            ctx = ray.init(address=address or None, num_cpus=None if address else num_cpus,
                           logging_level=logging.ERROR, log_to_driver=False,
                           configure_logging=True)
        except Exception as exc:  # noqa: BLE001 - Ray raises several kinds here; one line
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            what = f"join {address}" if address else "start a local cluster"
            raise TransitnetError(f"Ray: could not {what}: {first[:200]}") from None
        dashboard = getattr(ctx, "dashboard_url", "") or ""
    else:
        dashboard = ""
    try:
        check_cluster_code()
    except BaseException:
        ray.shutdown()
        raise
    cpus = int(ray.cluster_resources().get("CPU", 0))
    nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
    line = (f"Ray cluster: {nodes} node(s), {cpus} CPU(s)"
            + (f" at {address}" if address else " (local, started for this run)")
            + (f"; dashboard http://{dashboard}" if dashboard else ""))
    _session.update(address=key, line=line)
    return line


def shutdown() -> None:
    """Leave the cluster (and stop the local one this process started)."""
    if _session:
        ray = require_ray()
        ray.shutdown()
        _session.clear()


def _make_probe(module: str):
    """A probe task, pickled by value (a nested function), so that it runs on a node where
    transitnet cannot even be imported and says so."""

    def probe():
        import importlib
        import socket as _socket

        host = _socket.gethostname()
        try:
            mod = importlib.import_module(module)
            fp = importlib.import_module(module + ".experiments.ray_backend").code_fingerprint()
        except ImportError as exc:
            return {"host": host, "version": None, "code": None, "error": str(exc)}
        return {"host": host, "version": mod.__version__, "code": fp, "error": None}

    return probe


def probe_nodes(module: str = "transitnet") -> list[dict]:
    """Which transitnet every alive node runs: one probe task pinned to each node."""
    ray = require_ray()
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    probe = ray.remote(num_cpus=0, max_retries=0)(_make_probe(module))
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
        n["NodeID"], soft=False)).remote() for n in nodes]
    ready, _ = ray.wait(refs, num_returns=len(refs), timeout=PROBE_TIMEOUT_S)
    if len(ready) < len(refs):
        raise TransitnetError(f"Ray: {len(refs) - len(ready)} node(s) did not answer within "
                              f"{PROBE_TIMEOUT_S:.0f} s")
    return ray.get(refs)


def check_reports(reports: list[dict], version: str, code: str) -> None:
    """Refuse a node whose transitnet is missing or differs from the driver's (one line)."""
    for r in reports:
        if r["version"] is None:
            raise TransitnetError(f"Ray: node {r['host']} cannot import transitnet "
                                  f"({r['error']}); install the same transitnet on every node "
                                  f"(docs/cluster.md)")
        if r["version"] != version or r["code"] != code:
            raise TransitnetError(f"Ray: node {r['host']} runs transitnet {r['version']} "
                                  f"(code {r['code'][:12]}), this driver {version} (code "
                                  f"{code[:12]}); install the same transitnet on every node")


def check_cluster_code() -> None:
    from transitnet import __version__

    check_reports(probe_nodes(), __version__, code_fingerprint())


# ----------------------------------------------------------------------------------------------
# running tasks
# ----------------------------------------------------------------------------------------------
def _call(worker, shared, task):
    """The one remote function: `worker(shared, task)` on a worker (`shared` arrives resolved
    from the object store)."""
    return worker(shared, task)


def run_tasks(tasks: list, worker, *, shared: dict, record, labels: list[str],
              console=None, what: str = "designs") -> None:
    """Run `worker(shared, task)` for every task on the cluster this process joined and
    `record(*result)` each result here as it comes, with one progress bar over the grid.

    `shared` goes to the object store once. A task that raises stops the run: the queued tasks
    are cancelled and the first error is raised (a transitnet error as itself, with its one
    line); Ctrl-C cancels everything and raises `ExperimentInterrupted`."""
    ray = require_ray()
    import signal
    import threading

    from ray.exceptions import RayTaskError, TaskCancelledError, WorkerCrashedError

    shared_ref = ray.put(shared)
    remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(_call)
    interrupted = []
    main = (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN)
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True)) if main else None
    progress = _GridProgress(console, len(tasks), what)
    label_of = {}
    errors = []
    try:
        refs = []
        for t, label in zip(tasks, labels):
            ref = remote.remote(worker, shared_ref, t)
            label_of[ref] = label
            refs.append(ref)
        pending = list(refs)
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        with progress:
            while pending and not interrupted and not errors:
                progress.update(running=min(len(pending), cpus))
                done, pending = ray.wait(pending, num_returns=1, timeout=POLL_S)
                for ref in done:
                    try:
                        result = ray.get(ref)
                    except TaskCancelledError:
                        continue
                    except RayTaskError as exc:
                        cause = getattr(exc, "cause", None)
                        errors.append(cause if isinstance(cause, TransitnetError) else exc)
                        progress.update(failed=1)
                        continue
                    except WorkerCrashedError as exc:
                        errors.append(TransitnetError(
                            f"{label_of[ref]}: its Ray worker died {TASK_RETRIES + 1} times "
                            f"({str(exc).splitlines()[0][:120]}); rerun to resume"))
                        progress.update(failed=1)
                        continue
                    record(*result)
                    progress.update(done=1)
            progress.update(running=0 if not pending else None)
        if interrupted or errors:
            for ref in pending:
                ray.cancel(ref, force=True)
        if interrupted:
            raise ExperimentInterrupted()
    except KeyboardInterrupt:
        for ref in label_of:
            ray.cancel(ref, force=True)
        raise ExperimentInterrupted() from None
    finally:
        if main:
            signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
    if errors:
        raise errors[0]


class _GridProgress:
    """One Rich bar over the whole grid: done / failed / running tasks and the ETA."""

    def __init__(self, console, total: int, what: str):
        self.console, self.total, self.what = console, total, what
        self.counts = {"done": 0, "failed": 0, "running": 0}
        self._progress = None

    def __enter__(self):
        if self.console is not None and self.total:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self._progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                      MofNCompleteColumn(), TextColumn("{task.fields[state]}"),
                                      TimeElapsedColumn(), TextColumn("ETA"),
                                      TimeRemainingColumn(), console=self.console,
                                      transient=False)
            self._progress.__enter__()
            self._task = self._progress.add_task(f"{self.what} on Ray", total=self.total,
                                                 state=self._state())
        return self

    def _state(self) -> str:
        c = self.counts
        return f"{c['running']} running, {c['failed']} failed"

    def update(self, done: int = 0, failed: int = 0, running: int | None = None) -> None:
        self.counts["done"] += done
        self.counts["failed"] += failed
        if running is not None:
            self.counts["running"] = running
        if self._progress is not None:
            self._progress.update(self._task, advance=done, state=self._state())

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)
        return False


# ----------------------------------------------------------------------------------------------
# files between the worker and the driver
# ----------------------------------------------------------------------------------------------
def read_files(folder: Path, rels) -> dict[str, bytes]:
    """{relative path: bytes} of those of `rels` that exist under `folder`."""
    return {r: (folder / r).read_bytes() for r in rels if (folder / r).is_file()}


def written_files(folder: Path) -> dict[str, bytes]:
    """{relative path: bytes} of every file under `folder` (a task's temporary folder)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def place_files(folder: Path, files: dict[str, bytes]) -> None:
    """Write `files` under `folder` (each atomically), in the order given."""
    from transitnet.atomic import atomic_path

    for rel, data in files.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_file() and path.read_bytes() == data:
            continue
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(data)


def task_folder():
    """A temporary folder on the worker for one task's files."""
    return tempfile.TemporaryDirectory(prefix="transitnet-task-")


def node_policy_files(policies: dict[str, bytes]) -> dict[str, str]:
    """{driver path: path on this node} of the policy files sent with the run, written once per
    node under the temporary folder, named by their SHA-256 (the same bytes, wherever)."""
    folder = Path(tempfile.gettempdir()) / "transitnet-ray-policies"
    names = {p: f"{hashlib.sha256(data).hexdigest()}.pt" for p, data in policies.items()}
    place_files(folder, {names[p]: data for p, data in policies.items()})
    return {p: str(folder / name) for p, name in names.items()}


def one_torch_thread() -> None:
    """One torch thread per task (a task holds one CPU), as the `--jobs` workers have."""
    import torch

    torch.set_num_threads(1)
