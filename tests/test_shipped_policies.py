"""The four Bloomington policies shipped in the package (issue 9): each name resolves, the file
says what trained it (city, α, init, 2,000 episodes, seed 0, the PPO settings and the exact
command), and it designs a valid Bloomington network greedily — the same network twice."""

from __future__ import annotations

import json
import re

import pytest

from transitnet.learn.policy_file import load_policy
from transitnet.learn.ppo import PPO_PRESETS
from transitnet.learn.shipped import SHIPPED_DIR, SHIPPED_PRESET, resolve_policy, shipped_names

NAMES = [f"bloomington-a{a}-{i}" for a in ("0.3", "1.0") for i in ("transit_center", "random")]


def test_the_four_policies_are_shipped():
    assert set(NAMES) <= set(shipped_names())


@pytest.mark.parametrize("name", NAMES)
def test_shipped_policy_records_how_it_was_trained(name):
    folder = SHIPPED_DIR / name
    pol = load_policy(resolve_policy(name))
    alpha, init = float(name.split("-a")[1].split("-")[0]), name.split("-", 2)[2]
    assert pol.meta["city"] == "bloomington" and pol.meta["alpha"] == alpha
    assert pol.meta["init"] == init and pol.meta["episodes"] >= 2000 and pol.meta["seed"] == 0
    command = (folder / "command.txt").read_text().strip()
    assert command == pol.meta["command"] == json.loads((folder / "config.json").read_text())["command"]
    for part in ("transitnet train", "--city bloomington", f"--alpha {alpha:g}", f"--init {init}",
                 "--episodes 2000", "--seed 0", "--rollout-steps 1024"):
        assert part in command
    ppo = pol.meta["ppo"]
    shape = PPO_PRESETS[SHIPPED_PRESET]  # the one table of batch shapes: rollout 1024, mb 64, 4 ep
    assert {k: ppo[k] for k in shape} == shape == {"rollout_steps": 1024, "minibatch_size": 64,
                                                   "update_epochs": 4}
    assert ppo["mask_rule"] == "paper"
    assert (folder / "policy.pt").stat().st_size < 2_000_000  # a few hundred kB, not MB


def test_a_shipped_policy_designs_a_valid_network_the_same_twice(bloomington):
    from transitnet.learn.decode import design_with_policy

    pol = load_policy(resolve_policy("bloomington-a0.3-random"))
    nets = [design_with_policy(pol, bloomington, alpha=0.3, init="random", seed=1)[0]
            for _ in range(2)]
    assert [r.nodes for r in nets[0].routes] == [r.nodes for r in nets[1].routes]
    assert len(nets[0].routes) == 16
    assert all(2 <= len(r.nodes) <= 14 for r in nets[0].routes)
    nets[0].validate(bloomington.constraints)


GENERAL = [f"general-a{a}-random" for a in ("0.3", "1.0")]


@pytest.mark.parametrize("name", GENERAL)
def test_the_general_policies_record_their_cities_and_none_is_held_out(name):
    """One policy for many cities (issue 21): trained with --cities on the size-free features;
    no city of its recorded schedule is in the evaluation set."""
    from transitnet.data.heldout import heldout_cities
    from transitnet.learn.training_cities import TrainingCities

    folder = SHIPPED_DIR / name
    pol = load_policy(resolve_policy(name))
    assert pol.model_config.features == "general"
    # command.txt: the command of each stage (one line per stage for a policy continued with
    # --init-from; the earlier stages' config.json shipped as init_config.json, then
    # init_config_2.json, …), the last is the policy's own
    commands = (folder / "command.txt").read_text().strip().splitlines()

    def without_init_from(command):  # the start policy's path: where the first stage wrote it
        return re.sub(r" --init-from \S+", "", command)

    assert without_init_from(commands[-1]) == without_init_from(pol.meta["command"])
    earlier = [folder / "init_config.json"] + [folder / f"init_config_{k}.json"
                                               for k in range(2, len(commands))]
    configs = [json.loads(f.read_text())["run"] for f in earlier if f.exists()]
    configs.append(json.loads((folder / "config.json").read_text())["run"])
    assert len(commands) == len(configs)
    for cfg in configs[1:]:  # every later stage started from a recorded policy
        assert cfg["ppo"]["init_from"] and cfg["init_from"]["sha256"]
    assert sum(c["ppo"]["episodes"] for c in configs) >= 2000
    held = {r["name"] for r in heldout_cities()}
    for command, cfg in zip(commands, configs):
        assert "--cities generated:40-400,bloomington" in command and "--model general" in command
        sched = cfg["city_schedule"]
        assert sched == TrainingCities(cfg["ppo"]["cities"], cfg["ppo"]["seed"],
                                       4).schedule(len(sched))
        assert not held & {r["city"] for r in sched}
        assert all(r["seed"] >= 1_000_000 for r in sched if "seed" in r)


def test_a_general_policy_designs_an_unseen_city(city_named):
    from transitnet.learn.decode import design_with_policy

    mandl = city_named("mandl")
    net, info = design_with_policy(load_policy(resolve_policy("general-a0.3-random")), mandl,
                                   alpha=0.3, init="random", seed=0)
    net.validate(mandl.constraints)
    assert len(net.routes) == mandl.constraints.n_routes and info["psi"] > 0.5
