"""Command-line behaviour on the real datasets: the fast mode's switches, cities without
demand or routes, disconnected road graphs, numbers that are not numbers."""

from __future__ import annotations

import json
import shutil

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.cli.support import sim_config_from_options
from transitnet.errors import TransitnetError
from transitnet.sim import SimConfig

runner = CliRunner()


def test_sim_config_from_options_maps_the_switches():
    assert sim_config_from_options() == SimConfig()  # defaults unchanged
    cfg = sim_config_from_options(link_times="free", bus_queueing=False, uxsim_steps=False,
                                  uxsim_engine="cpp")
    assert (cfg.link_times, cfg.fast_bus_queueing, cfg.fast_uxsim_steps, cfg.uxsim_engine) == (
        "free", False, False, "cpp")
    assert sim_config_from_options(link_times="congested").link_times == "uxsim"
    with pytest.raises(TransitnetError, match="--link-times must be one of congested, free, got 'fast'"):
        sim_config_from_options(link_times="fast")


def test_simulate_fast_mode_switches_reach_the_result(data_dir, tmp_path):
    """Free flow, no bus queueing, exact link times: the existing network at α = 1.0 serves
    nearly everyone (the defaults' congestion and queueing are what cost service), and the JSON
    says which settings made the numbers."""
    out = {}
    for name, flags in (("default", []),
                        ("free", ["--link-times", "free", "--no-bus-queueing", "--exact-times"])):
        f = tmp_path / f"{name}.json"
        res = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                                  "--alpha", "1.0", "--json", str(f), *flags])
        assert res.exit_code == 0, res.output
        out[name] = json.loads(f.read_text())
    d, free = out["default"]["config"], out["free"]["config"]
    assert (d["link_times"], d["fast_bus_queueing"], d["fast_uxsim_steps"]) == ("uxsim", True, True)
    assert (free["link_times"], free["fast_bus_queueing"], free["fast_uxsim_steps"]) == (
        "free", False, False)
    assert out["free"]["service_rate"] > 99 > out["default"]["service_rate"]
    assert out["free"]["wait_time_min"] < out["default"]["wait_time_min"]


@pytest.mark.parametrize("args, message", [
    (["--alpha", "nan"], "--alpha: alpha must lie in (0, 1]"),
    (["--alpha", "inf"], "--alpha: alpha must lie in (0, 1]"),
    (["--alpha", "-inf"], "--alpha: alpha must lie in (0, 1]"),
    (["--alpha", "0"], "--alpha: alpha must lie in (0, 1]"),
    (["--alpha", "0.3", "--seed", "-3"], "--seed: seed must be a whole number in 0..2^63-1, got -3"),
    (["--alpha", "0.3", "--mode", "warp"], "'--mode': 'warp' is not one of 'fast', 'uxsim'"),
    (["--alpha", "0.3", "--link-times", "jammed"],
     "'--link-times': 'jammed' is not one of 'congested', 'free'"),
])
def test_simulate_bad_numbers_are_one_line(args, message):
    res = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing", *args])
    assert res.exit_code == 2
    assert message in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("alpha", ["nan", "inf", "0"])
def test_network_check_refuses_alpha_outside_the_scenario_rule(alpha):
    res = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing",
                              "--alpha", alpha])
    assert res.exit_code == 2 and "--alpha: alpha must lie in (0, 1]" in res.output


@pytest.fixture
def no_demand_city(tmp_path, data_dir):
    city = tmp_path / "quiet"
    shutil.copytree(data_dir / "bloomington", city)
    (city / "demand.csv").write_text("orig,dest,volume\n1,10,0\n")
    return city


def test_city_without_demand_is_shown_with_a_warning_and_not_evaluated(no_demand_city):
    res = runner.invoke(app, ["city", "show", str(no_demand_city), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["od_pairs"] == 0 and any("no OD pair has positive demand" in w for w in s["warnings"])
    for cmd in (["simulate", "--alpha", "0.3", "--routes", "existing"],
                ["static-eval", "--routes", "existing"], ["demo", "--out", str(no_demand_city / "o")]):
        res = runner.invoke(app, [*cmd, "--city", str(no_demand_city)])
        assert res.exit_code == 2, (cmd, res.output)
        assert "has no demand" in res.output and "nothing to evaluate" in res.output
    assert not (no_demand_city / "o").exists()


def test_demo_for_a_city_without_existing_routes_writes_nothing(tmp_path):
    out = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--city", "mandl", "--out", str(out)])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "city mandl has no existing routes" in lines[0]
    assert not out.exists()


def test_disconnected_city_advice_the_cli_user_can_follow(tmp_path, data_dir):
    city = tmp_path / "island"
    shutil.copytree(data_dir / "bloomington", city)
    with open(city / "nodes.csv", "a") as fh:
        fh.write("lonely,500000.0,4300000.0\n")
    res = runner.invoke(app, ["city", "show", str(city)])
    assert res.exit_code == 2
    assert "disconnected" in res.output and "--allow-disconnected" in res.output
    assert "connect them with links, or remove them" in res.output
    res = runner.invoke(app, ["city", "show", str(city), "--allow-disconnected", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["nodes"] == 144 and any("lonely" in w for w in s["warnings"])
