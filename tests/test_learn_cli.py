"""`transitnet train` end to end on a real dataset (a few episodes) and its one-line errors."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.learn import load_policy

runner = CliRunner()
BASE = ["train", "--city", "mandl", "--alpha", "1.0", "--init", "random", "--episodes", "4",
        "--envs", "4"]


def _one_error(res) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


def test_train_writes_a_complete_run_folder(tmp_path, data_dir):
    out = tmp_path / "run"
    res = runner.invoke(app, BASE + ["--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "curve.png"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())  # TensorBoard event file
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["run"]["ppo"]["n_envs"] == 4 and cfg["run"]["ppo"]["learning_rate"] == 5e-4
    assert cfg["command"].startswith("transitnet train --city mandl --alpha 1 --init random")
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert rows and int(rows[-1]["episodes"]) >= 4
    assert {"return", "r_final", "psi", "omega", "sigma", "tau", "approx_kl",
            "clip_fraction", "entropy"} <= set(rows[0])
    pol = load_policy(out / "policy.pt")
    assert pol.meta["command"] == cfg["command"] and pol.meta["alpha"] == 1.0
    # the finished run resumed: nothing to do, same policy; another configuration: refused
    res = runner.invoke(app, BASE + ["--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    line = _one_error(runner.invoke(app, BASE[:-2] + ["--envs", "2", "--out", str(out), "--resume"]))
    assert "different configuration" in line and "ppo.n_envs: 4 (there) → 2 (now)" in line
    line = _one_error(runner.invoke(app, BASE + ["--out", str(out)]))
    assert "already holds a training run" in line


@pytest.mark.parametrize("args, message", [
    (["--init", "middle"], "'--init': 'middle' is not one of 'transit_center', 'random'"),
    (["--model", "huge"], "'--model': 'huge' is not one of 'default', 'paper'"),
    (["--alpha", "1.5"], "--alpha"),
    (["--envs", "0"], "--envs must be at least 1, got 0"),
    (["--episodes", "0"], "--episodes must be at least 1, got 0"),
    (["--device", "tpu"], "'--device': 'tpu' is not one of 'cpu', 'cuda'"),
    (["--city", "no_such_city"], "no_such_city"),
])
def test_bad_options_are_one_line(tmp_path, data_dir, args, message):
    line = _one_error(runner.invoke(app, BASE + args + ["--out", str(tmp_path / "r")]))
    assert message in line


def test_out_is_a_file(tmp_path, data_dir):
    f = tmp_path / "file"
    f.write_text("x")
    assert "is a file" in _one_error(runner.invoke(app, BASE + ["--out", str(f)]))


def test_cuda_without_a_gpu_is_one_line(tmp_path, data_dir):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    line = _one_error(runner.invoke(app, BASE + ["--device", "cuda", "--out", str(tmp_path / "r")]))
    assert "no CUDA device" in line
    assert not (tmp_path / "r").exists()
