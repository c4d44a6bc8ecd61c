"""One policy for many cities (issue 21): `train --cities`, its city schedule, its exact
resume, fine-tuning with `--init-from`, and the evaluation set no training may touch."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from typer.testing import CliRunner

from env_helpers import hand_city
from learn_helpers import one_torch_thread  # noqa: F401  (fixture)
from transitnet.cli import app
from transitnet.data.heldout import (HELDOUT_REGISTRY, check_not_heldout, generated_name,
                                     heldout_cities, heldout_generated, road_graph_hash)
from transitnet.data.synthetic import generate_city
from transitnet.errors import TransitnetError
from transitnet.experiments.training import train_in_folder
from transitnet.learn import load_policy
from transitnet.learn.ppo import PPOConfig
from transitnet.learn.training_cities import (GENERATED_SEED_RANGE, TrainingCities,
                                              parse_city_specs)

runner = CliRunner()
pytestmark = pytest.mark.usefixtures("one_torch_thread")

MANY = PPOConfig(city="", cities="generated:20-30,mumford0", alpha=1.0, init="random",
                 episodes=12, n_envs=2, rollout_steps=16, minibatch_size=8, update_epochs=2,
                 checkpoint_every=2, episodes_per_city=1, seed=3, model="general")


def _params(model):
    return {k: v for k, v in model.named_parameters()}


def _same(m1, m2):
    s1, s2 = m1.state_dict(), m2.state_dict()
    return s1.keys() == s2.keys() and all(torch.equal(s1[k], s2[k]) for k in s1)


# ----- the specs and the schedule -------------------------------------------------------------
def test_specs_parse_and_malformed_ones_are_one_error_each():
    specs = parse_city_specs("generated:50-300:grid, mandl ,generated:20-20")
    assert [(s.generated, s.city, s.low, s.high, s.kind) for s in specs] == [
        (True, "", 50, 300, "grid"), (False, "mandl", 0, 0, ""), (True, "", 20, 20, "")]
    for bad, msg in (("generated:10-20", "sizes must satisfy 20 <= N1"),
                     ("generated:60-50", "sizes must satisfy"),
                     ("generated:50-60:hex", "unknown kind 'hex'"),
                     ("generated:50", "is not generated:N1-N2"),
                     ("mandl,,bloomington", "comma-separated"), ("", "comma-separated")):
        with pytest.raises(TransitnetError, match=msg):
            parse_city_specs(bad)


def test_the_schedule_is_a_function_of_the_seed_and_generated_seeds_are_disjoint():
    a = TrainingCities("generated:40-400,bloomington", seed=0, episodes_per_city=4)
    b = TrainingCities("generated:40-400,bloomington", seed=0, episodes_per_city=4)
    c = TrainingCities("generated:40-400,bloomington", seed=1, episodes_per_city=4)
    assert a.schedule(40) == b.schedule(40) != c.schedule(40)
    rows = a.schedule(200)
    gen = [r for r in rows if "seed" in r]
    assert {r["city"] for r in rows} - {r["city"] for r in gen} == {"bloomington"}
    assert 60 < len(gen) < 140  # about half of the blocks
    assert all(GENERATED_SEED_RANGE[0] <= r["seed"] < GENERATED_SEED_RANGE[1] for r in gen)
    assert all(40 <= r["nodes"] <= 400 for r in gen)
    assert {r["kind"] for r in gen} == {"grid", "radial", "organic"}
    # episodes 0..3 of any env share block 0's city, episode 4 starts block 1
    assert a.key_for(0) == a.key_for(3) == a.key(0) and a.key_for(4) == a.key(1)


# ----- the evaluation set ---------------------------------------------------------------------
def test_the_evaluation_set_file_matches_the_cities_it_names(data_dir):
    from transitnet.data import load_city

    rows = {r["name"]: r for r in heldout_cities()}
    assert len(rows) == len(HELDOUT_REGISTRY) + 1 + 20
    for n, kind, seed in heldout_generated():
        assert rows[generated_name(n, kind, seed)]["road_hash"] == \
            road_graph_hash(generate_city(n, seed, kind))
    assert [n for n, _, _ in heldout_generated()][::19] == [50, 800]
    for name in ("sioux_falls", "mandl", "mumford3"):
        assert rows[name]["road_hash"] == road_graph_hash(load_city(name))


def test_training_refuses_every_city_of_the_evaluation_set(tmp_path, data_dir):
    for spec in ("sioux_falls", "generated:20-30,mumford1"):
        with pytest.raises(TransitnetError, match="evaluation set"):
            train_in_folder(PPOConfig(**{**MANY.to_dict(), "cities": spec}), tmp_path / "r",
                            tensorboard=False)
        assert not (tmp_path / "r").exists()  # nothing written
    # a generated city that happens to be a test city (same size, kind and seed) is refused
    cities = TrainingCities("generated:50-50:grid", seed=0)
    with pytest.raises(TransitnetError, match="test-grid-50-s0 of the general policies"):
        cities.city(("generated", 50, "grid", 0))
    check_not_heldout(generate_city(50, 1_000_001, "grid"), "x")  # another seed is not
    # the rule is the road graph: the same streets with other demand are still the test city
    sf = __import__("transitnet.data", fromlist=["load_city"]).load_city("sioux_falls")
    sf.demand = sf.demand * 2
    with pytest.raises(TransitnetError, match="sioux_falls"):
        check_not_heldout(sf, "--cities my_sioux_falls")


# ----- training on many cities ----------------------------------------------------------------
def test_a_run_on_many_cities_resumes_exactly_and_records_its_cities(tmp_path, data_dir):
    full = train_in_folder(MANY, tmp_path / "full", tensorboard=False)
    assert full.episodes >= MANY.episodes
    part = train_in_folder(MANY, tmp_path / "part", tensorboard=False, stop_after_updates=5)
    assert part.updates == 5
    resumed = train_in_folder(MANY, tmp_path / "part", tensorboard=False, resume=True)
    assert resumed.updates == full.updates and _same(full.model, resumed.model)
    assert _same(load_policy(tmp_path / "full" / "policy.pt").model,
                 load_policy(tmp_path / "part" / "policy.pt").model)
    # per-city metrics: both kinds of city trained on, rows identical after the resume
    text = {k: (tmp_path / k / "city_metrics.csv").read_text() for k in ("full", "part")}
    assert text["full"] == text["part"]
    rows = list(csv.DictReader(text["full"].splitlines()))
    cities = {r["city"] for r in rows}
    assert "mumford0" in cities and any(c.startswith("generated-") for c in cities)
    assert sum(int(r["episodes"]) for r in rows) == full.episodes
    # config.json: the specs, the named city's data and the schedule of the whole run
    cfg = json.loads((tmp_path / "full" / "config.json").read_text())
    assert cfg["run"]["city"] == "cities:generated:20-30,mumford0"
    assert list(cfg["run"]["city_data"]) == ["mumford0"]
    sched = cfg["run"]["city_schedule"]
    assert sched == TrainingCities(MANY.cities, MANY.seed, 1).schedule(len(sched))
    assert cities <= {r["city"] for r in sched}
    from transitnet.experiments.training import train_command_line

    command = train_command_line(MANY, "r")
    assert command.startswith("transitnet train --cities generated:20-30,mumford0 ")
    assert "--episodes-per-city 1" in command and "--city " not in command
    meta = load_policy(tmp_path / "full" / "policy.pt").meta
    assert meta["city"] == "cities:generated:20-30,mumford0"
    assert load_policy(tmp_path / "full" / "policy.pt").model_config.features == "general"


def test_init_from_starts_from_the_policys_weights(tmp_path):
    base = PPOConfig(city="grid6", alpha=1.0, init="random", episodes=4, n_envs=2,
                     rollout_steps=8, minibatch_size=4, update_epochs=1, seed=1, model="general")
    first = train_in_folder(base, tmp_path / "a", city=hand_city(3, 4), tensorboard=False)
    tuned = PPOConfig(**{**base.to_dict(), "init_from": str(tmp_path / "a" / "policy.pt"),
                         "seed": 2})
    start = train_in_folder(tuned, tmp_path / "b", city=hand_city(3, 4), tensorboard=False,
                            stop_after_updates=0)
    p1, p2 = _params(first.model), _params(start.model)
    assert all(torch.equal(p1[k], p2[k]) for k in p1)
    cfg = json.loads((tmp_path / "b" / "config.json").read_text())
    assert len(cfg["run"]["init_from"]["sha256"]) == 64
    wrong = PPOConfig(**{**tuned.to_dict(), "model": "default"})
    with pytest.raises(TransitnetError, match="its model is 'general'.*--model general"):
        train_in_folder(wrong, tmp_path / "c", city=hand_city(3, 4), tensorboard=False)


@pytest.mark.parametrize("args, message", [
    (["--city", "mumford0", "--cities", "generated:20-30"], "not both"),
    ([], "give --city CITY or --cities"),
    (["--city", "mumford0", "--episodes-per-city", "3"], "--episodes-per-city is for --cities"),
    (["--cities", "generated:5-30"], "sizes must satisfy"),
    (["--cities", "mumford2"], "evaluation set"),
    (["--city", "mumford0", "--init-from", "no/such/policy.pt"], "--init-from"),
])
def test_bad_city_options_are_one_line(tmp_path, data_dir, args, message):
    res = runner.invoke(app, ["train", "--alpha", "1.0", "--init", "random", "--episodes", "2",
                              "--model", "general", *args, "--out", str(tmp_path / "r")])
    assert res.exit_code == 2, res.output
    assert message in " ".join(res.output.split()), res.output
    assert "Traceback" not in res.output and not (tmp_path / "r").exists()
