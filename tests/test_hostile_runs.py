"""Run folders under hostile use (issue 17, "run folders"): real commands, real processes.

1. A folder belongs to one kind of run: a benchmark, experiment, frontier or training run on
   another kind's folder is refused with one line, and not one byte of the folder changes.
2. One running run per folder: a second `train --resume` (or a second experiment) while the
   first one works in DIR is refused with one line naming DIR; the first one's table has no
   duplicated rows afterwards.
3. Stale locks: `kill -9` of an experiment's parent takes its workers with it (they die with
   the parent) and the rerun on the same folder is not refused; a lock file whose note names a
   process that has ended is taken over.
4. Ctrl-C (SIGINT to the whole process group, as a terminal sends it) ends an experiment with
   `--jobs 2` with exit code 130 and one line, no traceback, at any moment of the run; the rerun
   resumes.
5. A bad `--policy` is one line and leaves --out as it was (not created, or still empty), so the
   corrected command then runs there.

Small: Mandl (the benchmark city), fast-mode evaluation with free-flow link times, no maps.
Linux only where processes are watched (/proc).
"""

from __future__ import annotations

import csv
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from process_helpers import foreground_signals, wait_for, wait_for_group_gone
from transitnet.cli import app
from transitnet.experiments.run_folder import LOCK_NAME

runner = CliRunner()
FAST = ["--city", "mandl", "--alpha", "0.3", "--init", "random", "--eval-mode", "fast",
        "--link-times", "free", "--no-maps"]
RANDOM_WALK = ["experiment", *FAST, "--designers", "random_walk", "--designs", "1"]
TRAIN = ["train", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--envs", "1"]
BENCHMARK = ["benchmark", "--instances", "mandl", "--seeds", "1", "--budget-evals", "20"]


def genetic(designs: int, jobs: int, evaluations: int = 150) -> list[str]:
    """An experiment whose designs take seconds each (long enough to act on while it runs)."""
    return ["experiment", *FAST, "--designers", "genetic", "--designs", str(designs),
            "--ga-evaluations", str(evaluations), "--jobs", str(jobs)]


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="watches processes through /proc (Linux)")


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _one_error(res, *needles) -> str:
    """The command was refused: exit 2 and exactly one line `error: ...` holding `needles`."""
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _ok(res):
    assert res.exit_code == 0, res.output
    return res


def _snapshot(folder: Path) -> dict[str, str | None]:
    """{relative path: SHA-256 of the file, None for a folder} of everything under `folder`."""
    snap = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        snap[rel] = None if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return snap


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _n_rows(path: Path) -> int:
    try:
        return len(_rows(path))
    except (OSError, csv.Error):
        return 0


def _keys(path: Path) -> list[tuple]:
    return [(r["designer"], r["init"], r["alpha"], r["seed"]) for r in _rows(path)]


def _start(args, **kw) -> subprocess.Popen:
    """`python -m transitnet.cli ARGS` as a real process in its own session and process group,
    like a command a terminal starts."""
    return subprocess.Popen([sys.executable, "-m", "transitnet.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ), preexec_fn=foreground_signals,
                            start_new_session=True, **kw)


def _finish(proc: subprocess.Popen, timeout: float = 180.0) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        out, err = proc.communicate(timeout=30)
        pytest.fail(f"the run did not end within {timeout:.0f} s:\n{out}\n{err}")


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@pytest.fixture
def started():
    """The processes a test starts; whatever is left of them is killed at its end."""
    procs: list[subprocess.Popen] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            _kill_group(p)
            p.communicate(timeout=30)


def _children(pid: int) -> list[int]:
    """The child processes of `pid` (/proc/PID/task/*/children)."""
    kids = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(x) for x in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids


def _start_time(pid: int):
    """(state, start time) of a process from /proc/PID/stat; None when it does not exist."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return fields[0], fields[19]


def _alive(pid: int, started_at: str) -> bool:
    """The process (the same one: its start time matches) exists and is not a zombie."""
    st = _start_time(pid)
    return st is not None and st[1] == started_at and st[0] not in ("Z", "X")


def _exited_on_sigint(proc: subprocess.Popen) -> bool:
    """Exit code 130 (cli.errors.EXIT_INTERRUPTED), or ended by SIGINT itself, which a shell
    reports as the same 130 (the interpreter does that when Ctrl-C comes in its own exit)."""
    from transitnet.cli.errors import EXIT_INTERRUPTED

    return proc.returncode in (EXIT_INTERRUPTED, -signal.SIGINT)


def _dead_pid() -> int:
    """The pid of a process that has ended."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(timeout=30)
    return p.pid


# ----------------------------------------------------------------------------------------------
# finished run folders of every kind, made once
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def finished(tmp_path_factory, data_dir):
    """{kind: a finished folder of that kind}: an experiment, a benchmark, a training run."""
    base = tmp_path_factory.mktemp("finished")
    folders = {k: base / k for k in ("experiment", "benchmark", "train")}
    _ok(runner.invoke(app, RANDOM_WALK + ["--out", str(folders["experiment"])]))
    _ok(runner.invoke(app, BENCHMARK + ["--out", str(folders["benchmark"])]))
    _ok(runner.invoke(app, TRAIN + ["--episodes", "2", "--out", str(folders["train"])]))
    assert (folders["experiment"] / "experiment.json").is_file()
    assert (folders["benchmark"] / "benchmark.json").is_file()
    assert (folders["train"] / "policy.pt").is_file()
    return folders


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


# ----------------------------------------------------------------------------------------------
# 1. one kind of run per folder
# ----------------------------------------------------------------------------------------------
REFUSALS = {
    "benchmark on an experiment": ("experiment", BENCHMARK, "holds an experiment"),
    "frontier on an experiment": ("experiment", genetic(1, 1) + ["--fleet-budget", "40", "60"],
                                  "holds an experiment"),
    "experiment on a benchmark": ("benchmark", RANDOM_WALK, "holds a benchmark"),
    "train on a benchmark": ("benchmark", TRAIN + ["--episodes", "2"], "holds a benchmark"),
    "train on an experiment": ("experiment", TRAIN + ["--episodes", "2"], "holds an experiment"),
    "train --resume on an experiment": ("experiment", TRAIN + ["--episodes", "2", "--resume"],
                                        "holds an experiment"),
    "experiment on a training run": ("train", RANDOM_WALK, "holds a training run"),
    "benchmark on a training run": ("train", BENCHMARK, "holds a training run"),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_a_folder_of_another_kind_is_refused_and_left_byte_identical(finished, tmp_path, case):
    kind, args, says = REFUSALS[case]
    out = _copy(finished[kind], tmp_path)
    before = _snapshot(out)
    res = runner.invoke(app, args + ["--out", str(out)])
    _one_error(res, str(out), says, "use another --out folder")
    assert _snapshot(out) == before  # the same files, byte for byte (the lock file included)


def test_results_and_summary_of_an_experiment_survive_a_benchmark(finished, tmp_path):
    out = _copy(finished["experiment"], tmp_path)
    files = {n: (out / n).read_bytes() for n in ("results.csv", "summary.md", "experiment.json")}
    for _ in range(2):  # a retry is refused the same way
        _one_error(runner.invoke(app, BENCHMARK + ["--out", str(out)]), "holds an experiment")
    assert {n: (out / n).read_bytes() for n in files} == files
    # the experiment itself still resumes there: nothing to do, its rows kept
    res = _ok(runner.invoke(app, RANDOM_WALK + ["--out", str(out)]))
    assert "0 design(s) to run, 1 already in" in " ".join(res.output.split())
    assert (out / "results.csv").read_bytes() == files["results.csv"]


def test_the_kind_noted_by_a_running_claim_is_respected(tmp_path, data_dir):
    """Before its record exists (an experiment still training its policies) a folder's kind is
    the one its lock notes: a benchmark or a training run stays out of it."""
    from transitnet.experiments.run_folder import claim

    out = tmp_path / "exp"
    with claim(out, "experiment"):
        (out / "policies").mkdir()  # what an experiment that trains its policies writes first
        before = _snapshot(out)
        _one_error(runner.invoke(app, BENCHMARK + ["--out", str(out)]), "holds an experiment")
        _one_error(runner.invoke(app, TRAIN + ["--episodes", "2", "--out", str(out)]),
                   "holds an experiment")
        assert _snapshot(out) == before


# ----------------------------------------------------------------------------------------------
# 2. one running run per folder
# ----------------------------------------------------------------------------------------------
def _updates(metrics: Path) -> list[int]:
    return [int(r["update"]) for r in _rows(metrics)]


def test_a_second_train_while_one_runs_is_refused(tmp_path, data_dir, started):
    out = tmp_path / "run"
    args = TRAIN + ["--episodes", "30", "--out", str(out)]
    first = _start(args)
    started.append(first)
    # the first run holds the lock and has recorded its first update
    wait_for(lambda: (out / LOCK_NAME).is_file() and len(_updates_or_none(out)) >= 1,
              timeout=120, what="the first training update", proc=first)
    before = (out / "metrics.csv").read_text()
    for extra in (["--resume"], []):  # a resume and a fresh start are both refused
        msg = _one_error(runner.invoke(app, args + extra), str(out),
                         "in use by another running training run", f"pid {first.pid}")
        assert str(out / LOCK_NAME) in msg
    assert first.poll() is None, "the first run ended before the second was tried"
    assert (out / "metrics.csv").read_text().startswith(before.splitlines()[0])
    out_text, err = _finish(first)
    assert first.returncode == 0, err
    ups = _updates(out / "metrics.csv")
    assert ups == list(range(1, len(ups) + 1))  # one row per update, none twice
    # the folder is free again once the run has ended: its resume is taken (nothing to add)
    _ok(runner.invoke(app, args + ["--resume"]))
    assert _updates(out / "metrics.csv") == ups


def _updates_or_none(out: Path) -> list[int]:
    try:
        return _updates(out / "metrics.csv")
    except (OSError, KeyError, ValueError, csv.Error):
        return []


def test_a_second_experiment_while_one_runs_is_refused(tmp_path, data_dir, started):
    out = tmp_path / "exp"
    args = genetic(2, 1) + ["--out", str(out)]
    first = _start(args)
    started.append(first)
    wait_for(lambda: _n_rows(out / "results.csv") >= 1, timeout=120,
              what="the first recorded row", proc=first)
    before_rows = _rows(out / "results.csv")[:1]
    for second in (args, RANDOM_WALK + ["--alpha", "1.0", "--out", str(out)]):
        _one_error(runner.invoke(app, second), str(out), "in use by another running experiment",
                   f"pid {first.pid}")
    # the refused runs changed nothing: the lock still notes the first run, its rows are kept
    assert f'"pid": {first.pid}' in (out / LOCK_NAME).read_text()
    assert _rows(out / "results.csv")[:1] == before_rows
    _, err = _finish(first)
    assert first.returncode == 0, err
    keys = _keys(out / "results.csv")
    assert sorted(keys) == [("genetic", "random", "0.3", "0"), ("genetic", "random", "0.3", "1")]


# ----------------------------------------------------------------------------------------------
# 3. stale locks: a killed run's folder is not locked for ever
# ----------------------------------------------------------------------------------------------
def _workers(proc: subprocess.Popen, n: int) -> dict[int, str]:
    """{pid: start time} of the parent's worker processes, once there are `n` of them."""
    found: dict[int, str] = {}

    def enough():
        found.clear()
        for pid in _children(proc.pid):
            st = _start_time(pid)
            if st is not None:
                found[pid] = st[1]
        return len(found) >= n

    wait_for(enough, timeout=120, what=f"{n} worker processes", proc=proc)
    return dict(found)


def _kill_9_and_check_workers_end(proc: subprocess.Popen, workers: dict[int, str]) -> None:
    os.kill(proc.pid, signal.SIGKILL)  # the parent only: its workers get no signal from us
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    t0 = time.monotonic()
    while any(_alive(p, s) for p, s in workers.items()):
        left = [p for p, s in workers.items() if _alive(p, s)]
        assert time.monotonic() - t0 < 5.0, f"workers {left} outlived their parent"
        time.sleep(0.05)


@needs_proc
def test_kill_9_of_the_parent_ends_its_workers_and_the_rerun_resumes(tmp_path, data_dir,
                                                                      started):
    out = tmp_path / "exp"
    args = genetic(3, 2, evaluations=100) + ["--out", str(out)]
    proc = _start(args)
    started.append(proc)
    workers = _workers(proc, 2)
    _kill_9_and_check_workers_end(proc, workers)
    assert (out / LOCK_NAME).is_file()  # left behind, with the killed parent's note
    res = _ok(runner.invoke(app, args))  # not refused: nobody holds the lock
    assert "is in use" not in res.output and "locked" not in res.output
    assert sorted(k[3] for k in _keys(out / "results.csv")) == ["0", "1", "2"]
    assert (out / "summary.md").is_file()


@needs_proc
@pytest.mark.slow
def test_kill_9_after_rows_were_recorded_keeps_them(tmp_path, data_dir, started):
    out = tmp_path / "exp"
    args = genetic(4, 2) + ["--out", str(out)]
    for attempt in range(2):  # killed twice; the second time with rows of the first kill kept
        proc = _start(args)
        started.append(proc)
        workers = _workers(proc, 2)
        wait_for(lambda: _n_rows(out / "results.csv") >= attempt + 1, timeout=120,
                  what="a recorded row", proc=proc)
        workers.update(_workers(proc, 2))  # a pool may replace a worker
        kept = _rows(out / "results.csv")
        _kill_9_and_check_workers_end(proc, workers)
        assert _rows(out / "results.csv")[:len(kept)] == kept
    res = _ok(runner.invoke(app, args))
    n_kept = len(kept)
    assert f"{4 - n_kept} design(s) to run, {n_kept} already in" in " ".join(res.output.split())
    rows = _rows(out / "results.csv")
    assert sorted(r["seed"] for r in rows) == ["0", "1", "2", "3"]
    assert {r["seed"]: r["reward"] for r in rows if r["seed"] in {k["seed"] for k in kept}} == \
        {r["seed"]: r["reward"] for r in kept}


def _lock_note(pid: int, kind: str) -> str:
    import json
    import socket

    return json.dumps({"kind": kind, "pid": pid, "host": socket.gethostname()}) + "\n"


def test_a_lock_note_of_an_ended_process_is_taken_over(tmp_path, data_dir):
    dead = _dead_pid()
    # an empty folder with nothing but the lock of an experiment that was killed at its start
    out = tmp_path / "exp"
    out.mkdir()
    (out / LOCK_NAME).write_text(_lock_note(dead, "experiment"))
    _ok(runner.invoke(app, RANDOM_WALK + ["--out", str(out)]))
    assert len(_rows(out / "results.csv")) == 1
    assert f'"pid": {os.getpid()}' in (out / LOCK_NAME).read_text()  # the new run's note
    # a finished experiment whose lock note names an ended process: resumed, not refused
    (out / LOCK_NAME).write_text(_lock_note(dead, "experiment"))
    res = _ok(runner.invoke(app, RANDOM_WALK + ["--alpha", "1.0", "--out", str(out)]))
    assert "1 design(s) to run, 1 already in" in " ".join(res.output.split())
    # a training run killed after its config: `train --resume` takes its lock over
    run = tmp_path / "run"
    _ok(runner.invoke(app, TRAIN + ["--episodes", "2", "--out", str(run)]))
    (run / LOCK_NAME).write_text(_lock_note(dead, "train"))
    _ok(runner.invoke(app, TRAIN + ["--episodes", "2", "--out", str(run), "--resume"]))
    # and a benchmark's
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / LOCK_NAME).write_text(_lock_note(dead, "benchmark"))
    _ok(runner.invoke(app, BENCHMARK + ["--out", str(bench)]))
    assert (bench / "benchmark.json").is_file()


# ----------------------------------------------------------------------------------------------
# 4. Ctrl-C
# ----------------------------------------------------------------------------------------------
def _ctrl_c(proc: subprocess.Popen, times: int = 1, gap: float = 0.1) -> str:
    """SIGINT to the whole process group (a terminal's Ctrl-C); the run's stderr."""
    for i in range(times):
        if i:
            time.sleep(gap)
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            break
    _, err = _finish(proc, timeout=60)
    return err


def _check_interrupted(proc: subprocess.Popen, err: str) -> None:
    assert _exited_on_sigint(proc), (proc.returncode, err)
    assert "Traceback" not in err and "release unlocked lock" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("error: interrupted") for ln in lines), err
    assert len(lines) == 1, err

    wait_for_group_gone(proc.pid)  # no worker outlives the interrupted run


def _resumes(args, out: Path, designs: int) -> None:
    kept = _rows(out / "results.csv") if (out / "results.csv").is_file() else []
    res = _ok(runner.invoke(app, args))
    said = " ".join(res.output.split())
    assert f"{designs - len(kept)} design(s) to run, {len(kept)} already in" in said or \
        (not kept and f"{designs} design(s) to run, 0 already in" in said), res.output
    rows = _rows(out / "results.csv")
    assert sorted(r["seed"] for r in rows) == [str(s) for s in range(designs)]
    assert {r["seed"]: r["reward"] for r in kept} == \
        {r["seed"]: r["reward"] for r in rows if r["seed"] in {k["seed"] for k in kept}}
    assert (out / "summary.md").is_file() and (out / "report.html").is_file()


@needs_proc
def test_ctrl_c_while_the_workers_design_is_one_line_and_the_rerun_resumes(tmp_path, data_dir,
                                                                           started):
    out = tmp_path / "exp"
    args = genetic(3, 2, evaluations=100) + ["--out", str(out)]
    proc = _start(args)
    started.append(proc)
    _workers(proc, 2)  # both workers are designing; no row recorded yet
    _check_interrupted(proc, _ctrl_c(proc))
    _resumes(args, out, 3)


def _rows_at_least(n):
    return lambda out: _n_rows(out / "results.csv") >= n


MOMENTS = {
    # the folder is claimed, the pool not started yet
    "lock made": lambda out: (out / LOCK_NAME).is_file(),
    "experiment.json written": lambda out: (out / "experiment.json").is_file(),
    "first row recorded": _rows_at_least(1),
    # every row recorded: figures, summary and report.html being written
    "all rows recorded": _rows_at_least(4),
}


@needs_proc
@pytest.mark.slow
@pytest.mark.parametrize("moment", list(MOMENTS))
@pytest.mark.parametrize("presses", [1, 3])
def test_ctrl_c_at_any_moment_is_one_line_and_the_rerun_resumes(tmp_path, data_dir, started,
                                                                moment, presses):
    out = tmp_path / "exp"
    args = genetic(4, 2) + ["--out", str(out)]
    proc = _start(args)
    started.append(proc)
    # 5 ms polling: the moment is caught soon after it comes
    t0 = time.monotonic()
    while not MOMENTS[moment](out) and proc.poll() is None:
        assert time.monotonic() - t0 < 120, f"timed out waiting for: {moment}"
        time.sleep(0.005)
    if proc.poll() is not None:  # finished before the moment could be caught: nothing to test
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        pytest.skip(f"the run ended before '{moment}' was caught")
    err = _ctrl_c(proc, times=presses, gap=0.3)
    if proc.returncode == 0:  # Ctrl-C came after the last write: a finished run
        assert not err.strip() or "Traceback" not in err, err
    else:
        _check_interrupted(proc, err)
    _resumes(args, out, 4)


@needs_proc
@pytest.mark.slow
def test_ctrl_c_three_times_in_a_row_then_resume(tmp_path, data_dir, started):
    """Three runs on one folder, each interrupted a little later than the one before."""
    out = tmp_path / "exp"
    args = genetic(4, 2) + ["--out", str(out)]
    for delay in (0.0, 1.0, 2.5):
        proc = _start(args)
        started.append(proc)
        _workers(proc, 2)
        time.sleep(delay)
        _check_interrupted(proc, _ctrl_c(proc))
    _resumes(args, out, 4)


# ----------------------------------------------------------------------------------------------
# 5. a bad --policy writes nothing
# ----------------------------------------------------------------------------------------------
def _bad_policies(tmp_path: Path, finished) -> dict[str, tuple[Path, str]]:
    text = tmp_path / "notes.pt"
    text.write_text("not a policy\n")
    foreign = tmp_path / "foreign.pt"
    import torch

    torch.save({"weights": [1, 2, 3]}, foreign)
    empty_run = tmp_path / "empty_run"
    empty_run.mkdir()
    return {
        "missing file": (tmp_path / "missing" / "policy.pt", "no such policy file or folder"),
        "text file": (text, "not a policy file"),
        "foreign torch file": (foreign, "not a transitnet policy file"),
        "a training checkpoint": (finished["train"] / "checkpoint.pt",
                                  "not a transitnet policy file"),
        "folder without policy.pt": (empty_run, "folder has no policy.pt"),
    }


BAD_POLICY_CASES = ["missing file", "text file", "foreign torch file", "a training checkpoint",
                    "folder without policy.pt"]


@pytest.mark.parametrize("case", BAD_POLICY_CASES)
@pytest.mark.parametrize("out_exists", [False, True])
def test_a_bad_policy_leaves_out_untouched_and_the_fix_runs_there(tmp_path, finished, case,
                                                                  out_exists):
    policy, says = _bad_policies(tmp_path, finished)[case]
    out = tmp_path / "exp"
    if out_exists:  # a folder the user made for it
        out.mkdir()
    args = ["experiment", *FAST, "--designers", "learned", "--designs", "1", "--out", str(out)]
    _one_error(runner.invoke(app, args + ["--policy", str(policy)]), says)
    if out_exists:
        assert list(out.iterdir()) == []
    else:
        assert not out.exists()
    if case != "missing file" or out_exists:
        return  # the corrected command is run once (below); the refusals above are the test
    good = finished["train"] / "policy.pt"  # a mandl policy trained by the fixture
    _ok(runner.invoke(app, args + ["--policy", str(good)]))
    assert (out / "experiment.json").is_file()
    assert [k[0] for k in _keys(out / "results.csv")] == ["learned"]
