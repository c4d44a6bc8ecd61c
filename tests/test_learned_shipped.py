"""Shipped policies: names resolve wherever a policy is accepted, the `learned` designer uses the
one shipped for the city, α and init, and the demo designs with it. The package folder is
pointed at a folder of policies made here (the real ones are added by the lead)."""

from __future__ import annotations

import io

import pytest
from rich.console import Console
from typer.testing import CliRunner

from learned_policies import make_policy
from transitnet.cli import app
from transitnet.designers import DesignConfig, design
from transitnet.learn import shipped

runner = CliRunner()


@pytest.fixture
def shipped_dir(tmp_path, monkeypatch):
    folder = tmp_path / "policies"
    monkeypatch.setattr(shipped, "SHIPPED_DIR", folder)
    return folder


def _ship(folder, name, seed):
    path = make_policy(folder / name / "policy.pt", seed=seed)
    (folder / name / "config.json").write_text("{}\n")
    (folder / name / "command.txt").write_text("transitnet train ...\n")
    return path


def test_no_shipped_policies_is_handled(shipped_dir, data_dir):
    assert shipped.shipped_names() == []  # the folder does not even exist
    with pytest.raises(shipped.TransitnetError, match="no policies are shipped"):
        shipped.resolve_policy("bloomington-a0.3-random")


def test_shipped_names_resolve_and_drive_the_default_designer(shipped_dir, data_dir, tmp_path):
    from transitnet.data import load_city

    p03 = _ship(shipped_dir, "mandl-a0.3-random", seed=1)
    _ship(shipped_dir, "mandl-a1.0-random", seed=2)
    (shipped_dir / "not-a-policy").mkdir()  # ignored: not a policy name
    (shipped_dir / "mandl-a0.5-random").mkdir()  # ignored: no policy.pt
    assert shipped.shipped_names() == ["mandl-a0.3-random", "mandl-a1.0-random"]
    assert shipped.resolve_policy("mandl-a0.3-random") == p03
    mandl = load_city("mandl")
    by_default = design("learned", mandl, DesignConfig(init="random", alpha=0.3), 0)
    by_path = design("learned", mandl, DesignConfig(init="random", alpha=0.3, policy=str(p03)), 0)
    by_name = design("learned", mandl, DesignConfig(init="random", alpha=1.0,
                                                    policy="mandl-a0.3-random"), 0)
    assert [r.nodes for r in by_default.routes] == [r.nodes for r in by_path.routes]
    assert [r.nodes for r in by_name.routes] == [r.nodes for r in by_path.routes]  # greedy
    res = runner.invoke(app, ["design", "--policy", "mandl-a1.0-random", "--city", "sioux_falls",
                              "--alpha", "0.3", "--init", "random", "--out",
                              str(tmp_path / "sf.json")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["design", "--policy", "mandl-a0.7-random", "--city", "mandl",
                              "--alpha", "0.3", "--init", "random", "--out",
                              str(tmp_path / "x.json")])
    assert res.exit_code == 2
    assert "shipped policies: mandl-a0.3-random, mandl-a1.0-random" in res.output


def test_demo_designs_with_a_shipped_policy(shipped_dir, bloomington):
    from transitnet.cli.demo import learned_design_step
    from transitnet.network import RouteNetwork
    from transitnet.sim import evaluate

    existing = {"α = 0.3": evaluate(bloomington, RouteNetwork.existing(bloomington), alpha=0.3,
                                    mode="fast", seed=0).to_json()}
    buf = io.StringIO()
    console = Console(file=buf, width=120)
    assert learned_design_step(console, bloomington, existing) is False
    assert "no shipped policy for bloomington" in buf.getvalue()
    _ship(shipped_dir, "bloomington-a0.3-random", seed=3)
    buf.truncate(0)
    assert learned_design_step(console, bloomington, existing) is False  # 1 of 4 shipped
    text = buf.getvalue()
    assert "policy bloomington-a0.3-random: greedy design" in text and "learned (random start)" in text
    for name in ("bloomington-a1.0-random", "bloomington-a0.3-transit_center",
                 "bloomington-a1.0-transit_center"):
        _ship(shipped_dir, name, seed=4)
    assert learned_design_step(Console(file=io.StringIO()), bloomington, existing) is True


def test_ship_policy_copies_a_training_run(shipped_dir, tmp_path, data_dir):
    """A finished `transitnet train` run becomes a shipped policy: its files and the exact
    command, under the name of its city, α and init; the name then resolves."""
    run = tmp_path / "run"
    res = runner.invoke(app, ["train", "--city", "mandl", "--alpha", "1.0", "--init", "random",
                              "--episodes", "2", "--out", str(run)])
    assert res.exit_code == 0, res.output
    folder = shipped.ship_policy(run)
    assert folder == shipped_dir / "mandl-a1.0-random"
    assert sorted(p.name for p in folder.iterdir()) == sorted(shipped.SHIPPED_FILES)
    assert (folder / "policy.pt").read_bytes() == (run / "policy.pt").read_bytes()
    command = (folder / "command.txt").read_text().strip()
    assert command.startswith("transitnet train --city mandl --alpha 1 --init random "
                              "--episodes 2")
    assert shipped.resolve_policy("mandl-a1.0-random") == folder / "policy.pt"
    (run / "policy.pt").write_bytes(b"")  # an unfinished or damaged run is refused
    with pytest.raises(shipped.TransitnetError):
        shipped.ship_policy(run, dest=tmp_path / "elsewhere")
