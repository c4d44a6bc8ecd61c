"""`--backend ray` (issue 23): the same files and metrics as a local run, resume after the driver
is killed, a lost worker's task retried, errors and bad cluster input in one line.

Every test that needs a cluster runs it in a real process (a local cluster of 2 CPUs that the
process starts and stops), so that no Ray threads live in the test process, which forks pools in
other tests. The Mandl network keeps each grid to seconds.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from process_helpers import foreground_signals, wait_for
from transitnet.cli import app
from transitnet.errors import TransitnetError

pytest.importorskip("ray")

runner = CliRunner()
TIMING = {"design_s", "eval_s", "elapsed_s"}
GRID = ["experiment", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--designs", "2",
        "--designers", "random_walk,greedy_demand,genetic,learned", "--policy",
        "general-a0.3-random", "--ga-evaluations", "60", "--eval-mode", "fast",
        "--sim-seed", "1", "2"]


def _cli(args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "transitnet.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def _rows(path) -> dict:
    with open(path, newline="") as fh:
        return {(r["designer"], r["alpha"], r["init"], r["seed"]):
                {k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)}


def _files(folder: Path, subs) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for s in subs for p in sorted((folder / s).rglob("*")) if p.is_file()}


def test_ray_run_gives_the_local_runs_files_and_metrics(tmp_path, data_dir):
    local, ray = tmp_path / "local", tmp_path / "ray"
    res = runner.invoke(app, [*GRID, "--out", str(local)])
    assert res.exit_code == 0, res.output
    proc = _cli([*GRID, "--backend", "ray", "--jobs", "2", "--out", str(ray)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Ray cluster: 1 node(s), 2 CPU(s)" in proc.stdout + proc.stderr
    assert "designs on Ray" in proc.stdout + proc.stderr  # the one bar over the grid
    a = _files(local, ("designs", "design_info", "maps"))
    b = _files(ray, ("designs", "design_info", "maps"))
    assert len(a) == 8 * 3  # 4 designers × 2 seeds: design, info, map
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []  # byte for byte, maps included
    ra, rb = _rows(local / "results.csv"), _rows(ray / "results.csv")
    assert len(ra) == 8 and ra == rb
    assert not list(ray.rglob("*.tmp"))


def test_driver_killed_then_resumed_on_ray_loses_nothing(tmp_path, data_dir):
    grid = ["experiment", "--city", "mandl", "--alpha", "0.3", "--init", "random",
            "--designers", "genetic", "--designs", "5", "--ga-evaluations", "400",
            "--eval-mode", "fast", "--link-times", "free", "--no-maps"]
    out, ref = tmp_path / "ray", tmp_path / "local"
    args = [*grid, "--backend", "ray", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "transitnet.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ), preexec_fn=foreground_signals,
                            start_new_session=True)
    try:
        def some_rows():
            p = out / "results.csv"
            return p.is_file() and len(p.read_text().splitlines()) >= 2
        wait_for(some_rows, timeout=240, what="the first recorded row", proc=proc)
        os.kill(proc.pid, signal.SIGKILL)  # the driver, outright
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    kept = _rows(out / "results.csv")
    assert 1 <= len(kept) < 5
    again = _cli(args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "already in" in again.stdout + again.stderr
    res = runner.invoke(app, [*grid, "--out", str(ref)])
    assert res.exit_code == 0, res.output
    assert _rows(out / "results.csv") == _rows(ref / "results.csv")
    assert _files(out, ("designs", "design_info")) == _files(ref, ("designs", "design_info"))


TASKS = r"""
import json, os, sys
from pathlib import Path
import ray
from transitnet.errors import TransitnetError
from transitnet.experiments import ray_backend as rb

marks = Path(sys.argv[1])
out = {"connect": rb.connect(None, 2)}

def flaky(shared, task):  # pickled by value: defined in __main__
    m = Path(shared["marks"]) / f"{task}.{len(list(Path(shared['marks']).glob(f'{task}.*')))}"
    m.write_text(str(os.getpid()))
    if task % 2 == 0 and m.name.endswith(".0"):
        os._exit(1)  # the worker process dies in the middle of its task, once
    return task, task * shared["k"]

got = {}
rb.run_tasks(list(range(6)), flaky, shared={"marks": str(marks), "k": 10},
             record=lambda t, v: got.__setitem__(t, v), labels=[str(t) for t in range(6)])
out["results"] = got
out["attempts"] = sorted(p.name for p in marks.iterdir())

def failing(shared, task):
    if task == 3:
        raise TransitnetError(f"demand.csv, line {task}: bad value")
    return task, task

seen = []
try:
    rb.run_tasks([3], failing, shared={}, record=lambda *r: seen.append(r), labels=["3"])
except TransitnetError as exc:
    out["error"] = [type(exc).__name__, str(exc)]

def bug(shared, task):
    raise ZeroDivisionError("a bug")

try:
    rb.run_tasks([1], bug, shared={}, record=lambda *r: None, labels=["1"])
except Exception as exc:
    out["bug"] = [isinstance(exc, ZeroDivisionError), "a bug" in str(exc)]

out["probe"] = rb.probe_nodes()
missing = ray.remote(num_cpus=0)(rb._make_probe("transitnet_not_installed_here"))
out["missing"] = ray.get(missing.remote())
print(json.dumps(out))
"""


def test_a_lost_worker_is_retried_and_task_errors_come_back_as_themselves(tmp_path):
    from transitnet import __version__
    from transitnet.experiments import ray_backend as rb

    marks = tmp_path / "marks"
    marks.mkdir()
    proc = subprocess.run([sys.executable, "-c", TASKS, str(marks)], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr[-3000:]
    # Ray's own notices (a task retried) may share stdout: the result is the JSON line
    out = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith('{"connect"')))
    assert out["results"] == {str(t): 10 * t for t in range(6)}  # nothing lost
    # the even tasks ran twice (their first worker died), the odd ones once
    assert out["attempts"] == sorted([f"{t}.0" for t in range(6)] + ["0.1", "2.1", "4.1"])
    assert out["error"] == ["TransitnetError", "demand.csv, line 3: bad value"]
    assert out["bug"] == [True, True]  # a bug keeps its type and message (and traceback)
    assert [(p["version"], p["code"]) for p in out["probe"]] == [(__version__,
                                                                   rb.code_fingerprint())]
    assert out["missing"]["version"] is None and "transitnet_not_installed_here" in \
        out["missing"]["error"]
    with pytest.raises(TransitnetError, match="cannot import transitnet"):
        rb.check_reports([out["probe"][0], out["missing"]], __version__, rb.code_fingerprint())


def test_a_node_with_another_transitnet_is_refused():
    from transitnet.experiments.ray_backend import check_reports

    me = {"host": "head", "version": "0.1.0", "code": "a" * 64, "error": None}
    check_reports([me, dict(me, host="w1")], "0.1.0", "a" * 64)  # the same: accepted
    with pytest.raises(TransitnetError, match=r"node w2 runs transitnet 0\.2\.0"):
        check_reports([me, dict(me, host="w2", version="0.2.0")], "0.1.0", "a" * 64)
    with pytest.raises(TransitnetError, match=r"node w3 runs transitnet 0\.1\.0 \(code bbbb"):
        check_reports([me, dict(me, host="w3", code="b" * 64)], "0.1.0", "a" * 64)


@pytest.mark.parametrize("extra, message", [
    (["--backend", "ray", "--ray-address", "127.0.0.1:1"], "cannot reach a Ray cluster there"),
    (["--backend", "ray", "--ray-address", "head-without-port"], "expected HOST:PORT"),
    (["--backend", "ray", "--ray-address", "ray://127.0.0.1:99999"], "expected HOST:PORT"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --backend ray"),
    (["--backend", "spark"], "--backend must be one of local, ray"),
])
def test_bad_cluster_input_is_one_line_and_writes_nothing(tmp_path, data_dir, extra, message):
    out = tmp_path / "exp"
    res = runner.invoke(app, ["experiment", "--city", "mandl", "--alpha", "0.3", "--init",
                              "random", "--designers", "random_walk", "--eval-mode", "fast",
                              *extra, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output
    assert not out.exists()


def test_benchmark_on_ray_gives_the_local_route_sets(tmp_path, data_dir):
    args = ["benchmark", "--instances", "mandl", "--seeds", "3", "--budget-evals", "150"]
    local, ray = tmp_path / "local", tmp_path / "ray"
    res = runner.invoke(app, [*args, "--out", str(local)])
    assert res.exit_code == 0, res.output
    proc = _cli([*args, "--backend", "ray", "--jobs", "2", "--out", str(ray)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = _files(local, ("routes",)), _files(ray, ("routes",))
    assert len(a) == 6 and a == b

    def record(folder, seed):
        rec = json.loads((folder / "runs" / f"mandl__genetic__passenger__s{seed}.json")
                         .read_text())
        return {k: v for k, v in rec.items() if k not in ("wall_s", "search_s", "history")}
    assert all(record(local, s) == record(ray, s) for s in range(3))
    # and with --jobs 2 on the local pool
    pool = tmp_path / "pool"
    res = runner.invoke(app, [*args, "--jobs", "2", "--out", str(pool)])
    assert res.exit_code == 0, res.output
    assert _files(pool, ("routes",)) == a


# ----------------------------------------------------------------------------------------------
# training with rollout workers
# ----------------------------------------------------------------------------------------------
TRAIN = r"""
import json, sys
from pathlib import Path
import torch
torch.set_num_threads(1)
from transitnet.experiments.ray_backend import connect
from transitnet.learn.ppo import PPOConfig, train

connect(None, 2)  # as `train_in_folder` does (a bare `train` would start a local one itself)
root = Path(sys.argv[1])
cfg = PPOConfig(city="mandl", alpha=0.3, init="random", episodes=6, n_envs=4,
                rollout_steps=32, minibatch_size=16, update_epochs=2, rollout_workers=2,
                checkpoint_every=1)
whole = train(cfg, root / "whole", tensorboard=False)
train(cfg, root / "cut", tensorboard=False, stop_after_updates=2)  # as if killed there
resumed = train(cfg, root / "cut", resume=True, tensorboard=False)
a, b = whole.model.state_dict(), resumed.model.state_dict()
from transitnet.learn.policy_file import load_policy
print(json.dumps({"workers": load_policy(whole.policy_path).meta["ppo"]["rollout_workers"],
                  "updates": [whole.updates, resumed.updates],
                  "same": all(torch.equal(a[k], b[k]) for k in a),
                  "changed": any(not torch.equal(a[k], torch.zeros_like(a[k])) for k in a),
                  "episodes": [whole.episodes, resumed.episodes]}))
"""


def test_training_with_rollout_workers_repeats_and_resumes_exactly(tmp_path, data_dir):
    """Two runs with 2 rollout workers and one seed: one whole, one stopped after 2 updates
    (its checkpoint) and resumed with fresh actors: the same parameters, bit for bit."""
    proc = subprocess.run([sys.executable, "-c", TRAIN, str(tmp_path)], capture_output=True,
                          text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith('{"workers"')))
    assert out["updates"][0] == out["updates"][1] > 2
    assert out["episodes"][0] == out["episodes"][1] >= 6
    assert out["same"] and out["changed"]

    def rows(run):
        with open(tmp_path / run / "metrics.csv", newline="") as fh:
            return [{k: v for k, v in r.items() if k != "wall_time_s"}
                    for r in csv.DictReader(fh)]
    assert rows("whole") == rows("cut")
    assert out["workers"] == 2  # recorded with the policy


@pytest.mark.parametrize("extra, message", [
    (["--rollout-workers", "2"], "add --backend ray"),
    (["--backend", "ray"], "add --rollout-workers N"),
    (["--rollout-workers", "5", "--backend", "ray", "--envs", "4"], "--rollout-workers"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --backend ray"),
])
def test_bad_rollout_worker_options_are_one_line(tmp_path, data_dir, extra, message):
    out = tmp_path / "run"
    res = runner.invoke(app, ["train", "--city", "mandl", "--alpha", "0.3", "--init", "random",
                              "--episodes", "4", *extra, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not (out / "config.json").exists()


def test_a_resume_with_another_worker_count_is_refused(tmp_path, data_dir):
    out = tmp_path / "run"
    base = ["train", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--episodes", "2",
            "--envs", "2", "--rollout-steps", "16", "--minibatch-size", "8", "--out", str(out)]
    res = runner.invoke(app, base)
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, [*base, "--resume", "--rollout-workers", "2", "--backend", "ray"])
    assert res.exit_code == 2, res.output
    assert "rollout_workers" in res.output and "different configuration" in res.output


@pytest.mark.parametrize("address", ["a" * 300 + ":6379", "a..b:6379", "x" * 5000 + ":1",
                                     "bad\x00host:6379"])
def test_a_host_name_that_cannot_be_looked_up_is_one_line(tmp_path, data_dir, address):
    """Host names that the resolver refuses before any lookup (a label over 63 characters, an
    empty label, a NUL) are one line too, and a long address is shown cut."""
    out = tmp_path / "exp"
    res = runner.invoke(app, ["experiment", "--city", "mandl", "--alpha", "0.3", "--init",
                              "random", "--designers", "random_walk", "--eval-mode", "fast",
                              "--backend", "ray", "--ray-address", address, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "cannot reach a Ray cluster there" in res.output
    assert len(res.output.strip().splitlines()) == 1 and len(res.output) < 400, res.output
    assert not out.exists()
