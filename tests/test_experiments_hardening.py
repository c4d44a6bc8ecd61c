"""`transitnet experiment` hardening (issue 7): one run per folder, rows that match their design
files, resume only against the same inputs, damaged tables, validation before writing, finite
budgets, Ctrl-C, stale temporary files, and the settings a row depends on (issue 8 §1).

Small and fast: the Mandl network (or a copy of Sioux Falls where a city folder must change),
free-flow fast-mode evaluation, no maps.
"""

from __future__ import annotations

import csv
import hashlib
import json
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

runner = CliRunner()
MANDL = ["experiment", "--city", "mandl", "--alpha", "0.3", "--init", "random",
         "--designers", "random_walk", "--eval-mode", "fast", "--link-times", "free",
         "--no-maps"]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _cli_process(args, **kw):
    """`python -m transitnet.cli ARGS` as a real process."""
    return subprocess.Popen([sys.executable, "-m", "transitnet.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ), preexec_fn=foreground_signals, **kw)


def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ----------------------------------------------------------------------------------------------
# 1. one --out, one running experiment (two real processes)
# ----------------------------------------------------------------------------------------------
HOLDER = r"""
import sys, time
from pathlib import Path
from transitnet.designers import DESIGNERS, design
from transitnet.experiments import ExperimentSettings, run_experiment
from transitnet.sim.config import SimConfig

out, go = Path(sys.argv[1]), Path(sys.argv[2])

def waiting(city, config, seed):  # seed 1 waits until the test says go
    while seed == 1 and not go.exists():
        time.sleep(0.05)
    return design("random_walk", city, config, seed)

DESIGNERS["waiting"] = waiting
run_experiment(out, ExperimentSettings(city="mandl", alphas=(0.3,), inits=("random",),
               n_designs=2, designers=("waiting",), eval_mode="fast", maps=False,
               progress=False, sim=SimConfig(link_times="free")))
print("holder done")
"""


def test_second_run_on_a_busy_out_folder_is_refused(tmp_path, data_dir):
    out, go = tmp_path / "exp", tmp_path / "go"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out), str(go)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=dict(os.environ))
    try:
        # the holder has recorded seed 0 and waits inside seed 1, holding the lock
        wait_for(lambda: (out / "results.csv").is_file() or holder.poll() is not None,
                  what="the first run's first row")
        assert holder.poll() is None, holder.communicate()
        before = (out / "results.csv").read_text()
        second = _cli_process(MANDL + ["--alpha", "1.0", "--designs", "1", "--out", str(out)])
        _, err = second.communicate(timeout=120)
        assert second.returncode == 2, err
        assert "in use by another running experiment" in err and str(out) in err
        assert len(err.strip().splitlines()) == 1
        assert (out / "results.csv").read_text() == before
    finally:
        go.touch()
        stdout, stderr = holder.communicate(timeout=120)
    assert holder.returncode == 0, stderr
    first = {(r["designer"], r["alpha"], r["seed"]) for r in _rows(out / "results.csv")}
    assert first == {("waiting", "0.3", "0"), ("waiting", "0.3", "1")}
    # once the first run has ended the folder is free; the first run's rows survive
    res = runner.invoke(app, MANDL + ["--alpha", "1.0", "--designs", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    keys = {(r["designer"], r["alpha"], r["seed"]) for r in _rows(out / "results.csv")}
    assert keys == first | {("random_walk", "0.3", "0"), ("random_walk", "1.0", "0")}


# ----------------------------------------------------------------------------------------------
# 2. a row and its design file are one design
# ----------------------------------------------------------------------------------------------
def test_row_is_computed_from_its_design_file(tmp_path, data_dir):
    from transitnet.env.design_env import resolve_city
    from transitnet.env.reward import terminal_reward
    from transitnet.network.routes import load_routes_json
    from transitnet.sim.config import SimConfig

    out = tmp_path / "exp"
    res = runner.invoke(app, MANDL + ["--designs", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    city = resolve_city("mandl")
    d0 = out / "designs" / "random_walk__random__a0.3__s0.json"
    d1 = out / "designs" / "random_walk__random__a0.3__s1.json"

    def want(path):
        return terminal_reward(city, load_routes_json(path, city), alpha=0.3, mode="fast",
                               seed=0, sim_config=SimConfig(link_times="free"))[0]

    for r in _rows(out / "results.csv"):
        d = out / "designs" / f"random_walk__random__a0.3__s{r['seed']}.json"
        assert r["design_sha256"] == _sha(d)
        assert float(r["reward"]) == pytest.approx(want(d), rel=1e-12)
    assert want(d0) != want(d1)
    # the design file of seed 0 is replaced (by seed 1's routes): its row no longer describes it
    shutil.copy(d1, d0)
    res = runner.invoke(app, MANDL + ["--designs", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "not the one the row was computed from" in res.output
    assert "1 design(s) to run" in res.output
    rows = {r["seed"]: r for r in _rows(out / "results.csv")}
    assert len(rows) == 2 and rows["0"]["design_sha256"] == _sha(d0)
    assert float(rows["0"]["reward"]) == pytest.approx(want(d0), rel=1e-12)  # from the file
    # a row whose design file is gone is recomputed too (the design made again)
    d1.unlink()
    res = runner.invoke(app, MANDL + ["--designs", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "is missing" in res.output and "1 design(s) to run" in res.output
    rows = {r["seed"]: r for r in _rows(out / "results.csv")}
    assert d1.is_file() and rows["1"]["design_sha256"] == _sha(d1)


# ----------------------------------------------------------------------------------------------
# 3. resume notices changed inputs
# ----------------------------------------------------------------------------------------------
def test_resume_refuses_changed_city_data_and_settings(tmp_path, data_dir):
    folder = tmp_path / "sf"
    shutil.copytree(data_dir / "sioux_falls", folder)
    out = tmp_path / "exp"
    args = ["experiment", "--city", str(folder), "--alpha", "0.3", "--init", "random",
            "--designers", "random_walk", "--designs", "1", "--eval-mode", "fast",
            "--link-times", "free", "--no-maps", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "experiment.json").read_text())
    assert meta["city"]["files"]["demand.csv"] == _sha(folder / "demand.csv")
    assert meta["sim_config"]["link_times"] == "free"
    before = (out / "results.csv").read_text()

    # another switch of the fast mode
    res = runner.invoke(app, [a if a != "free" else "congested" for a in args])
    assert res.exit_code == 2
    assert "different experiment" in res.output and "sim_config.link_times" in res.output
    res = runner.invoke(app, args + ["--no-bus-queueing"])
    assert res.exit_code == 2 and "sim_config.fast_bus_queueing" in res.output

    # the city's demand changes: refused, and the message names the file and both hashes
    old_sha = _sha(folder / "demand.csv")
    text = (folder / "demand.csv").read_text().replace("1,2,10.0", "1,2,30.0", 1)
    (folder / "demand.csv").write_text(text)
    # a new process: the city is loaded again from its folder
    proc = _cli_process(args)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert f"city data changed: demand.csv sha256 {old_sha[:8]}… → {_sha(folder / 'demand.csv')[:8]}…" \
        in err
    assert (out / "results.csv").read_text() == before

    # the reward settings are part of it (API)
    from transitnet.env.reward import RewardConfig
    from transitnet.errors import TransitnetError
    from transitnet.experiments import ExperimentSettings, run_experiment

    shutil.copy(data_dir / "sioux_falls" / "demand.csv", folder / "demand.csv")
    from transitnet.sim.config import SimConfig

    s = ExperimentSettings(city=str(folder), alphas=(0.3,), inits=("random",), n_designs=1,
                           designers=("random_walk",), eval_mode="fast", maps=False,
                           progress=False, sim=SimConfig(link_times="free"))
    assert run_experiment(out, s)  # the restored data match again
    with pytest.raises(TransitnetError, match=r"reward\.beta4: 15\.0 \(there\) → 30\.0"):
        run_experiment(out, s, reward=RewardConfig(beta4=30.0))

    # a record without an entry: one clear error, no KeyError
    meta = json.loads((out / "experiment.json").read_text())
    del meta["reward"]
    (out / "experiment.json").write_text(json.dumps(meta))
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "no 'reward' entry" in res.output


def test_city_fingerprint_of_an_in_memory_city_hashes_its_content(bloomington):
    """A City that knows no source files is fingerprinted by content."""
    import copy

    from transitnet.experiments.run_folder import city_fingerprint, fingerprint_changes

    city = copy.copy(bloomington)
    city.source = ""
    a = city_fingerprint(city, "mine")
    assert a["files"] == {}
    city.demand = city.demand * 3
    b = city_fingerprint(city, "mine")
    changes = fingerprint_changes({"city": a}, {"city": b})
    assert len(changes) == 1 and changes[0].startswith("city data changed: demand sha256 ")
    assert fingerprint_changes({"city": a}, {"city": a}) == []


# ----------------------------------------------------------------------------------------------
# 4. a damaged results.csv
# ----------------------------------------------------------------------------------------------
def test_damaged_rows_are_reported_and_recomputed(tmp_path, data_dir):
    out = tmp_path / "exp"
    res = runner.invoke(app, MANDL + ["--designs", "4", "--out", str(out)])
    assert res.exit_code == 0, res.output
    path = out / "results.csv"
    good = {r["seed"]: r["reward"] for r in _rows(path)}
    lines = path.read_text().splitlines(keepends=True)  # header + seeds 0..3 (in order)
    header = lines[0].rstrip("\n").split(",")
    i_reward = header.index("reward")
    bad_cell = lines[2].rstrip("\n").split(",")
    bad_cell[i_reward] = "lots"
    damaged = [lines[0], lines[1], ",".join(bad_cell) + "\n", lines[3], lines[3],
               lines[4][: len(lines[4]) // 2] + "\n"]
    path.write_text("".join(damaged))
    res = runner.invoke(app, MANDL + ["--designs", "4", "--out", str(out)])
    assert res.exit_code == 0, res.output
    out_text = " ".join(res.output.split())
    assert f"{path}, line 3: reward 'lots' is not a number" in out_text
    assert f"{path}, line 4: the row random_walk/0.3/random/2 appears on lines 4, 5" in out_text
    assert f"{path}, line 6: " in out_text and "a row cut short" in out_text
    assert "3 design(s) to run, 1 already in" in out_text
    rows = _rows(path)
    assert sorted(r["seed"] for r in rows) == ["0", "1", "2", "3"]
    for r in rows:  # recomputed from the same design files: the same rewards
        assert float(r["reward"]) == pytest.approx(float(good[r["seed"]]), rel=1e-12)


@pytest.mark.parametrize("damage, message", [
    (lambda t: t.replace("reward,", "", 1), "no column 'reward'"),
    (lambda t: t.replace("random_walk", "random_w\udcffalk", 1), "not UTF-8"),
])
def test_a_table_that_cannot_be_read_is_one_error_and_left_alone(tmp_path, data_dir, damage,
                                                                 message):
    out = tmp_path / "exp"
    assert runner.invoke(app, MANDL + ["--designs", "1", "--out", str(out)]).exit_code == 0
    path = out / "results.csv"
    path.write_bytes(damage(path.read_text()).encode("utf-8", "surrogateescape"))
    before = path.read_bytes()
    res = runner.invoke(app, MANDL + ["--designs", "1", "--out", str(out)])
    assert res.exit_code == 2 and message in res.output and str(path) in " ".join(res.output.split())
    assert path.read_bytes() == before


# ----------------------------------------------------------------------------------------------
# 5–7. validation before writing; bad --out and experiment.json; finite budgets
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("extra, message", [
    (["--city", "mandll"], "unknown city"),
    (["--sim-seed", "-1"], "--sim-seed: seed must be a whole number in 0..2^63-1"),
    (["--designers", "genetic", "--sim-seed", "-1"], "--sim-seed: seed must be"),  # before designing
    (["--designers", "bogus"], "unknown designer"),
    (["--alpha", "1.5"], "alpha must lie in (0, 1]"),
    (["--link-times", "jammed"], "'--link-times': 'jammed' is not one of 'congested', 'free'"),
    (["--designers", "genetic", "--ga-seconds", "inf"], "every genetic budget must be finite"),
    (["--designers", "genetic", "--ga-seconds", "nan"], "--ga-seconds must be in (0, 604,800]"),
    (["--designers", "genetic", "--ga-seconds", "nan", "--ga-evaluations", "5"],
     "--ga-seconds must be in (0, 604,800]"),
])
def test_a_failed_first_run_writes_nothing(tmp_path, data_dir, extra, message):
    out = tmp_path / "new" / "exp"
    res = runner.invoke(app, MANDL + extra + ["--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert not (tmp_path / "new").exists()


def test_out_that_is_a_file_and_broken_experiment_json(tmp_path, data_dir):
    f = tmp_path / "file.txt"
    f.write_text("x")
    for out, message in ((f, "is a file, not a folder"),
                         (f / "sub", f"{f} is a file, so no folder can be made under it")):
        res = runner.invoke(app, MANDL + ["--out", str(out)])
        assert res.exit_code == 2 and message in " ".join(res.output.split()), res.output
        assert len(res.output.strip().splitlines()) <= 2  # one line (a long path may wrap)
    out = tmp_path / "exp"
    out.mkdir()
    meta = out / "experiment.json"
    for content, message in ((b'{"city": {"na', "invalid JSON"), (b"\xff\xfe{}", "not UTF-8"),
                             (b"[1, 2]", "expected a JSON object")):
        meta.write_bytes(content)
        res = runner.invoke(app, MANDL + ["--out", str(out)])
        assert res.exit_code == 2, res.output
        assert message in res.output and str(meta) in " ".join(res.output.split())
        assert not (out / "results.csv").exists()
    # a table whose record of settings is gone: its rows cannot be trusted
    meta.unlink()
    (out / "results.csv").write_text("designer,alpha\nx,0.3\n")
    res = runner.invoke(app, MANDL + ["--out", str(out)])
    assert res.exit_code == 2 and "has no experiment.json beside it" in res.output
    assert not meta.exists()


# ----------------------------------------------------------------------------------------------
# 8. Ctrl-C
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("jobs", [2, 1])
def test_ctrl_c_is_one_line_and_the_rerun_resumes(tmp_path, data_dir, jobs):
    out = tmp_path / "exp"
    args = ["experiment", "--city", "mandl", "--alpha", "0.3", "--init", "random",
            "--designers", "genetic", "--designs", "4", "--ga-evaluations", "150",
            "--eval-mode", "fast", "--link-times", "free", "--no-maps", "--jobs", str(jobs),
            "--out", str(out)]
    proc = _cli_process(args, start_new_session=True)  # its own process group, like a terminal
    try:
        wait_for(lambda: (out / "results.csv").is_file() or proc.poll() is not None,
                  what="the first recorded row")
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the parent and its workers
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err  # the shell's code for SIGINT (transitnet.cli.errors)
    assert "interrupted; rerun the same command to resume" in err
    assert len(err.strip().splitlines()) <= 2, err
    assert "Traceback" not in err

    wait_for_group_gone(proc.pid)  # no worker outlives the interrupted run
    kept = _rows(out / "results.csv")
    assert 1 <= len(kept) < 4
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert f"{4 - len(kept)} design(s) to run, {len(kept)} already in" in " ".join(res.output.split())
    rows = _rows(out / "results.csv")
    assert sorted(r["seed"] for r in rows) == [str(s) for s in range(4)]
    assert {r["seed"]: r["reward"] for r in rows if r["seed"] in {k["seed"] for k in kept}} == \
        {r["seed"]: r["reward"] for r in kept}


# ----------------------------------------------------------------------------------------------
# 10. temporary files left by a killed run
# ----------------------------------------------------------------------------------------------
def test_stale_temp_files_are_removed_at_start(tmp_path, data_dir):
    out = tmp_path / "exp"
    assert runner.invoke(app, MANDL + ["--designs", "1", "--out", str(out)]).exit_code == 0
    stale = [out / ".results.csv.a1b2c3.tmp", out / "designs" / ".x.json.q9.tmp",
             out / "maps" / ".m.png.z.tmp"]
    keep = out / "my.tmp"
    for p in stale + [keep]:
        p.parent.mkdir(exist_ok=True)
        p.write_text("half")
    res = runner.invoke(app, MANDL + ["--designs", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert not any(p.exists() for p in stale) and keep.exists()


# ----------------------------------------------------------------------------------------------
# 11–12. the settings a row depends on travel with the experiment
# ----------------------------------------------------------------------------------------------
def test_reward_and_simulation_settings_are_used_and_recorded(tmp_path, data_dir):
    from transitnet.env.design_env import resolve_city
    from transitnet.env.reward import RewardConfig, terminal_reward
    from transitnet.experiments import ExperimentSettings, run_experiment
    from transitnet.network.routes import load_routes_json
    from transitnet.sim.config import SimConfig

    out = tmp_path / "exp"
    res = runner.invoke(app, MANDL + ["--designs", "1", "--no-bus-queueing", "--exact-times",
                                      "--out", str(out)])
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "experiment.json").read_text())
    assert (meta["sim_config"]["link_times"], meta["sim_config"]["fast_bus_queueing"],
            meta["sim_config"]["fast_uxsim_steps"]) == ("free", False, False)
    assert meta["reward"] == RewardConfig().to_dict()
    assert "fast-mode link times free, bus queueing off, bus link times exact" in \
        (out / "summary.md").read_text()
    city = resolve_city("mandl")
    net = load_routes_json(out / "designs" / "random_walk__random__a0.3__s0.json", city)
    sim = SimConfig(link_times="free", fast_bus_queueing=False, fast_uxsim_steps=False)
    want = terminal_reward(city, net, alpha=0.3, mode="fast", seed=0, sim_config=sim)[0]
    assert float(_rows(out / "results.csv")[0]["reward"]) == pytest.approx(want, rel=1e-12)

    reward = RewardConfig(beta3=10.0, beta4=50.0)
    rows = run_experiment(tmp_path / "exp2", ExperimentSettings(
        city="mandl", alphas=(0.3,), inits=("random",), n_designs=1, designers=("random_walk",),
        eval_mode="fast", maps=False, progress=False, sim=sim, reward=reward))
    net = load_routes_json(tmp_path / "exp2" / "designs" / "random_walk__random__a0.3__s0.json",
                           city)
    want2 = terminal_reward(city, net, alpha=0.3, mode="fast", seed=0, sim_config=sim,
                            reward=reward)[0]
    assert float(rows[0]["reward"]) == pytest.approx(want2, rel=1e-12) and want2 != want
    assert json.loads((tmp_path / "exp2" / "experiment.json").read_text())["reward"]["beta4"] == 50.0


def test_summary_describes_the_rows_of_this_runs_plan(tmp_path, data_dir):
    out = tmp_path / "exp"
    assert runner.invoke(app, MANDL + ["--designs", "3", "--out", str(out)]).exit_code == 0
    res = runner.invoke(app, MANDL + ["--designs", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 row(s) of results.csv lie outside this run's plan" in " ".join(res.output.split())
    assert len(_rows(out / "results.csv")) == 3  # kept
    assert "- rows: 1;" in (out / "summary.md").read_text()


def test_stopping_a_pool_joins_its_manager_thread_and_unhooks_it():
    """After Ctrl-C the pool's manager thread is joined (bounded) and taken out of the
    interpreter's exit hook: left running, it closed its wake-up pipe while the exit hook wrote
    to it ("Exception ignored … Bad file descriptor" under the one-line interrupt message)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import process as cfp

    from transitnet.experiments.pool import _stop_pool

    pool = ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("fork"))
    pending = {pool.submit(time.sleep, 60) for _ in range(3)}
    manager = pool._executor_manager_thread
    workers = list(pool._processes.values())
    assert manager is not None and manager in cfp._threads_wakeups
    started = time.monotonic()
    _stop_pool(pool, pending)
    assert time.monotonic() - started < 10
    assert not manager.is_alive()
    assert manager not in cfp._threads_wakeups
    assert not any(p.is_alive() for p in workers)
