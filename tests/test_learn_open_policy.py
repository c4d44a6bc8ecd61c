"""The one door to a policy (`learn.shipped.open_policy`): a name or path in; the file
resolved, hashed, loaded (once per content), checked against the city and fitted to the
constraints out. The learned designer goes through it once per design."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from env_helpers import hand_city
from learned_policies import make_policy
from transitnet.data.city import DesignConstraints
from transitnet.errors import TransitnetError
from transitnet.learn import ActorCritic, PolicyError
from transitnet.learn import shipped
from transitnet.learn.shipped import open_policy, policy_name, policy_sha256


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("door") / "run" / "policy.pt", seed=4)


def test_a_path_or_run_dir_gives_the_loaded_policy_and_its_sha256(policy):
    opened = open_policy(str(policy))
    assert opened.path == policy and opened.sha256 == policy_sha256(policy)
    assert isinstance(opened.loaded.model, ActorCritic) and not opened.loaded.model.training
    assert opened.meta["note"] == "untrained test policy" and opened.city is None
    by_folder = open_policy(policy.parent)  # a RUN_DIR holds its policy.pt
    assert by_folder.path == policy and by_folder.loaded is opened.loaded  # loaded once


def test_the_same_content_is_loaded_once_and_new_content_again(tmp_path):
    path = make_policy(tmp_path / "p.pt", seed=1)
    first = open_policy(path).loaded
    assert open_policy(path).loaded is first
    make_policy(path, seed=2)  # another policy in the same file
    again = open_policy(path)
    assert again.loaded is not first and again.sha256 == policy_sha256(path)


def test_the_city_is_checked_and_fitted_to_the_constraints(policy):
    city = hand_city(2, 3)
    assert open_policy(policy, city=city).city is city
    assert open_policy(policy, city=city, constraints=city.constraints).city is city
    fitted = open_policy(policy, city=city, constraints=(1, 2, 4)).city
    assert fitted is not city and fitted.constraints == DesignConstraints(1, 2, 4)
    assert city.constraints == DesignConstraints(2, 2, 3)  # the caller's city is unchanged
    dot = SimpleNamespace(name="dot", n_nodes=1, n_links=0)
    with pytest.raises(TransitnetError, match="city dot: a policy needs a road graph"):
        open_policy(policy, city=dot)


def test_errors_come_in_order_name_then_file_then_city(tmp_path):
    dot = SimpleNamespace(name="dot", n_nodes=1, n_links=0)
    with pytest.raises(TransitnetError, match="no such policy file or folder"):
        open_policy(str(tmp_path / "missing.pt"), city=dot)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip")
    with pytest.raises(PolicyError, match="junk.pt: not a policy file"):
        open_policy(junk, city=dot)
    empty = tmp_path / "run"
    empty.mkdir()
    with pytest.raises(TransitnetError, match="folder has no policy.pt"):
        open_policy(empty)


def test_without_a_name_the_configuration_picks_the_policy(tmp_path):
    city = hand_city(2, 3)
    folder = tmp_path / "runs" / policy_name(city.name, 0.3, "random")
    path = make_policy(folder / "policy.pt", seed=5)
    opened = open_policy(city=city, alpha=0.3, init="random", policies_dir=tmp_path / "runs")
    assert opened.path == path and opened.city is city
    with pytest.raises(TransitnetError, match="--policies .*no .*a1.0-random"):
        open_policy(city=city, alpha=1.0, init="random", policies_dir=tmp_path / "runs")


def test_a_learned_design_opens_its_policy_once(policy, monkeypatch):
    from transitnet.designers import DesignConfig
    from transitnet.designers.learned import learned_design

    calls = []
    real = shipped.open_policy

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(shipped, "open_policy", counting)
    city = hand_city(2, 3)
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False)
    net, info = learned_design(city, cfg, 0, samples=2)
    assert len(calls) == 1 and Path(info["policy"]) == policy
    assert info["policy_sha256"] == policy_sha256(policy) and net.city is city
