"""`transitnet design` and the learned designers on real cities, with policies made here
(freshly initialised `ActorCritic`s: what is tested is the decoding path, not the training)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from learned_policies import make_policy
from transitnet.cli import app
from transitnet.data.city import DesignConstraints
from transitnet.designers import DesignConfig, design
from transitnet.env.design_env import RouteDesignEnv
from transitnet.env.reward import terminal_reward
from transitnet.errors import TransitnetError
from transitnet.learn.shipped import policy_name, policy_sha256, resolve_policy, shipped_names
from transitnet.network.routes import load_routes_json

runner = CliRunner()


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("pol") / "policy.pt", seed=3)


@pytest.fixture(scope="module")
def mandl(city_named):
    return city_named("mandl")


def _design(args, tmp_path, name):
    out, js = tmp_path / f"{name}.json", tmp_path / f"{name}.metrics.json"
    res = runner.invoke(app, ["design", *args, "--out", str(out), "--json", str(js)])
    assert res.exit_code == 0, res.output
    return out, json.loads(js.read_text()), res.output


def test_design_greedy_same_seed_same_routes(policy, mandl, tmp_path):
    """Greedy decoding repeats exactly; the printed and recorded numbers are those of the
    routes written (R_final recomputed with the selection seed, Ψ/ω and metrics with the
    evaluation's)."""
    args = ["--policy", str(policy), "--city", "mandl", "--alpha", "0.3", "--init", "random",
            "--seed", "5"]
    a, ja, output = _design(args, tmp_path, "a")
    b, jb, _ = _design(args, tmp_path, "b")
    assert a.read_bytes() == b.read_bytes()
    net = load_routes_json(a, mandl, constraints=mandl.constraints)
    assert net.n_routes == mandl.constraints.n_routes
    d = ja["design"]
    assert d["r_finals"] == [d["r_final"]] and d["fast_simulations"] == net.n_routes
    r, parts, _ = terminal_reward(mandl, net, alpha=0.3, seed=d["sim_seed"])
    assert r == pytest.approx(d["r_final"], abs=1e-9)
    assert (parts["psi"], parts["omega"]) == pytest.approx((d["psi"], d["omega"]))
    assert ja["policy_sha256"] == policy_sha256(policy)
    _, _, res = terminal_reward(mandl, net, alpha=0.3, seed=0)
    assert ja["evaluation"]["service_rate"] == pytest.approx(res.service_rate)
    assert "greedy (argmax)" in output and "Ψ / ω" in output


def test_design_best_of_n_keeps_the_sample_with_the_highest_r_final(policy, mandl, tmp_path):
    args = ["--policy", str(policy), "--city", "mandl", "--alpha", "1.0", "--init", "random",
            "--seed", "2", "--samples", "6"]
    out, js, output = _design(args, tmp_path, "best")
    d = js["design"]
    assert len(d["r_finals"]) == 6 and d["fast_simulations"] == 6 * mandl.constraints.n_routes
    assert d["sample"] == int(np.argmax(d["r_finals"]))
    assert d["r_final"] == max(d["r_finals"])
    assert len(set(d["r_finals"])) > 1  # the samples differ: a real choice was made
    net = load_routes_json(out, mandl, constraints=mandl.constraints)
    r, _, _ = terminal_reward(mandl, net, alpha=1.0, seed=d["sim_seed"])  # recomputed
    assert r == pytest.approx(max(d["r_finals"]), abs=1e-9)
    assert "best of 6 samples" in output
    again, js2, _ = _design(args, tmp_path, "best2")  # sampling is seeded
    assert again.read_bytes() == out.read_bytes() and js2["design"] == d


@pytest.mark.parametrize("init", ["random", "transit_center"])
def test_learned_designer_obeys_constraints_and_mask(policy, bloomington, mandl, init):
    """K routes, L_min..L_max nodes, and every step admissible: the routes replayed through
    the environment only ever take a node its action mask allows."""
    city = mandl if init == "random" else bloomington
    cfg = DesignConfig(init=init, alpha=0.3, policy=str(policy), progress=False)
    net = design("learned", city, cfg, 1)
    cons = city.constraints
    net.validate(DesignConstraints(cons.n_routes, cons.min_nodes, cons.max_nodes))
    env = RouteDesignEnv(city, init=init, alpha=0.3)
    obs, info = env.reset(seed=1)
    for k, route in enumerate(net.routes):
        assert route.nodes[0] == info["start_node"], f"route {k + 1} starts elsewhere"
        if init == "transit_center":
            assert route.nodes[0] == city.transit_center
        for node in route.nodes[1:]:
            assert obs["action_mask"][node] == 1, f"route {k + 1}: node {node} was masked"
            obs, _, term, _, info = env.step(node)
    assert term and env.routes == [r.nodes for r in net.routes]


def test_learned_best_of_n_designer_needs_n_and_is_valid(policy, mandl):
    cfg = DesignConfig(init="random", alpha=0.3, policy=str(policy), samples=3, progress=False)
    net = design("learned_best_of_n", mandl, cfg, 0)
    net.validate(mandl.constraints)
    with pytest.raises(TransitnetError, match="learned_best_of_n needs the number of samples"):
        design("learned_best_of_n", mandl, DesignConfig(init="random", policy=str(policy)), 0)
    with pytest.raises(TransitnetError, match="samples must be a whole number >= 1"):
        DesignConfig(samples=0)


def test_policies_dir_layout_and_missing_policy_messages(policy, mandl, tmp_path):
    """--policies DIR reads DIR/<city>-a<α>-<init>/policy.pt; a missing one (or a city with
    no shipped policy) is one error that says how to train it."""
    run = tmp_path / "runs" / policy_name("mandl", 0.3, "random")
    run.mkdir(parents=True)
    (run / "policy.pt").write_bytes(policy.read_bytes())
    cfg = DesignConfig(init="random", alpha=0.3, policies=str(tmp_path / "runs"))
    via_dir = design("learned", mandl, cfg, 0)
    direct = design("learned", mandl, DesignConfig(init="random", alpha=0.3,
                                                    policy=str(policy)), 0)
    assert [r.nodes for r in via_dir.routes] == [r.nodes for r in direct.routes]
    with pytest.raises(TransitnetError, match=r"no mandl-a1\.0-random/policy\.pt .*transitnet "
                                              r"train --city mandl --alpha 1\.0 --init random"):
        design("learned", mandl, DesignConfig(init="random", alpha=1.0,
                                              policies=str(tmp_path / "runs")), 0)
    assert "mandl-a0.3-random" not in shipped_names()
    with pytest.raises(TransitnetError, match=r"no shipped policy mandl-a0\.3-random .*"
                                              r"transitnet train"):
        design("learned", mandl, DesignConfig(init="random", alpha=0.3), 0)


def test_resolve_policy_forms(policy, tmp_path):
    assert resolve_policy(str(policy)) == policy
    assert resolve_policy(str(policy.parent)) == policy.parent / "policy.pt"  # a RUN_DIR
    with pytest.raises(TransitnetError, match="unknown policy name") as exc:
        resolve_policy("bloomington-a0.5-random")
    names = shipped_names()
    assert (", ".join(names) if names else "no policies are shipped") in str(exc.value)
    assert policy_name("Bloomington", 1, "transit_center") == "bloomington-a1.0-transit_center"


def test_one_policy_designs_for_cities_of_any_size(policy, data_dir, tmp_path):
    """The GNN does not depend on the city size: one policy designs valid networks for Sioux
    Falls (24 nodes, K = 10) and Mandl (15 nodes, K = 6)."""
    from transitnet.data import load_city

    for name in ("sioux_falls", "mandl"):
        out, js, _ = _design(["--policy", str(policy), "--city", name, "--alpha", "0.3",
                              "--init", "random"], tmp_path, name)
        city = load_city(name)
        net = load_routes_json(out, city, constraints=city.constraints)
        assert js["city"] == name and net.n_routes == city.constraints.n_routes
