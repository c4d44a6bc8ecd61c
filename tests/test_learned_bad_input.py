"""Bad policies and cities for `transitnet design`: each one line, exit code 2, nothing
written (an existing output file keeps its content)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from learned_policies import TINY, make_policy
from transitnet.cli import app

runner = CliRunner()
KEEP = b"[]  # an earlier routes file\n"


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("pol") / "policy.pt", seed=1)


def _fails(tmp_path, policy_arg, message, *, city="mandl", extra=()):
    out = tmp_path / "routes.json"
    out.write_bytes(KEEP)
    res = runner.invoke(app, ["design", "--policy", str(policy_arg), "--city", str(city),
                              "--alpha", "0.3", "--init", "random", "--out", str(out), *extra])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert message in lines[0], lines[0]
    assert "Traceback" not in res.output
    assert out.read_bytes() == KEEP  # nothing written over it
    return lines[0]


def test_missing_policy_file(tmp_path, data_dir):
    _fails(tmp_path, tmp_path / "nowhere" / "policy.pt", "no such policy file or folder")


def test_unknown_policy_name_lists_the_shipped_ones(tmp_path, data_dir):
    from transitnet.learn.shipped import shipped_names

    line = _fails(tmp_path, "bloomington-a0.7-random", "unknown policy name")
    names = shipped_names()
    assert (", ".join(names) if names else "no policies are shipped") in line


def test_folder_without_policy_pt(tmp_path, data_dir):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("episodes\n")
    _fails(tmp_path, run, "folder has no policy.pt")


@pytest.mark.parametrize("damage", ["random_bytes", "truncated", "empty", "json"])
def test_corrupt_policy_file(tmp_path, policy, data_dir, damage):
    bad = tmp_path / "bad.pt"
    data = policy.read_bytes()
    bad.write_bytes({"random_bytes": np.random.default_rng(0).bytes(4096),
                     "truncated": data[: len(data) // 2],
                     "empty": b"",
                     "json": b'{"format": "transitnet-policy"}'}[damage])
    line = _fails(tmp_path, bad, str(bad))
    assert "policy file" in line


@pytest.mark.parametrize("dims, words", [({"node_features": 12}, "12 node and 2 edge features"),
                                         ({"edge_features": 3}, "16 node and 3 edge features")])
def test_policy_trained_with_other_feature_dimensions(tmp_path, data_dir, dims, words):
    other = make_policy(tmp_path / "other.pt", config=replace(TINY, **dims))
    _fails(tmp_path, other, f"the policy was trained with {words}; its feature set 'paper' has 16 and 2")


def test_city_the_policy_cannot_read(tmp_path, policy, data_dir):
    """A city folder that is not a city, and a city without demand to design for."""
    folder = tmp_path / "not_a_city"
    folder.mkdir()
    (folder / "nodes.csv").write_text("id,x\nA,oops\n")
    _fails(tmp_path, policy, str(folder), city=folder)
    import shutil

    quiet = tmp_path / "quiet"
    shutil.copytree(data_dir / "bloomington", quiet)
    lines = (quiet / "demand.csv").read_text().splitlines()
    (quiet / "demand.csv").write_text(lines[0] + "\n")  # header only: no OD pair
    _fails(tmp_path, policy, "has no demand", city=quiet)


def test_outputs_never_overwrite_inputs(tmp_path, policy, data_dir):
    copy = tmp_path / "policy.pt"
    copy.write_bytes(policy.read_bytes())
    res = runner.invoke(app, ["design", "--policy", str(copy), "--city", "mandl", "--alpha",
                              "0.3", "--init", "random", "--out", str(copy)])
    assert res.exit_code == 2 and "is an input of this command" in res.output
    assert copy.read_bytes() == policy.read_bytes()


@pytest.mark.parametrize("extra, message", [
    (["--samples", "0"], "--samples must be in 1..100,000"),
    (["--seed", "-1"], "--seed: seed must be a whole number in 0..2^63-1"),
    (["--sim-seed", "-2"], "--sim-seed: seed must be a whole number in 0..2^63-1"),
    (["--mode", "warp"], "'--mode': 'warp' is not one of 'fast', 'uxsim'"),
])
def test_bad_numbers(tmp_path, policy, data_dir, extra, message):
    _fails(tmp_path, policy, message, extra=extra)


def test_transit_centre_start_on_a_city_without_one(tmp_path, policy, data_dir):
    out = tmp_path / "r.json"
    res = runner.invoke(app, ["design", "--policy", str(policy), "--city", "mandl", "--alpha",
                              "0.3", "--init", "transit_center", "--out", str(out)])
    assert res.exit_code == 2 and "has no transit centre; use --init random" in res.output
    assert not out.exists()
