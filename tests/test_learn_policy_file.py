"""Policy files: round trip, and one-line errors for missing, corrupt or mismatched files."""

from __future__ import annotations

import json

import pytest
import torch

from transitnet.learn import ActorCritic, ModelConfig, PolicyError, load_policy, save_policy
from transitnet.learn.policy_file import FORMAT, VERSION


def test_round_trip(tmp_path):
    torch.manual_seed(3)
    cfg = ModelConfig.named("default")
    model = ActorCritic(cfg)
    path = save_policy(tmp_path / "p" / "policy.pt", model, cfg, {"command": "transitnet train x"})
    loaded = load_policy(path)
    assert loaded.model_config == cfg
    assert loaded.meta["command"] == "transitnet train x"
    assert loaded.meta["node_features"] == 16 and loaded.meta["edge_features"] == 2
    assert not loaded.model.training
    for (k, a), (k2, b) in zip(model.state_dict().items(), loaded.model.state_dict().items()):
        assert k == k2 and torch.equal(a, b)
    assert [p.name for p in (tmp_path / "p").iterdir()] == ["policy.pt"]  # no temp file left


def _write(path, payload):
    torch.save(payload, path)
    return path


def _good_payload(cfg=None):
    cfg = cfg or ModelConfig.named("default")
    return {"format": FORMAT, "version": VERSION, "model_config": json.dumps(cfg.to_dict()),
            "meta": "{}", "state_dict": ActorCritic(cfg).state_dict()}


def test_bad_files(tmp_path):
    with pytest.raises(PolicyError, match="not found"):
        load_policy(tmp_path / "missing.pt")
    with pytest.raises(PolicyError, match="is a folder"):
        load_policy(tmp_path)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"this is not a torch file")
    with pytest.raises(PolicyError, match="junk.pt: not a readable policy file"):
        load_policy(junk)
    with pytest.raises(PolicyError, match="not a transitnet policy"):
        load_policy(_write(tmp_path / "other.pt", {"weights": torch.zeros(3)}))
    bad = _good_payload()
    bad["model_config"] = "{not json"
    with pytest.raises(PolicyError, match="corrupt"):
        load_policy(_write(tmp_path / "c.pt", bad))
    other = ModelConfig(node_features=12)
    with pytest.raises(PolicyError, match="12 node and 2 edge features; its feature set .paper. has 16"):
        load_policy(_write(tmp_path / "dims.pt", _good_payload(other)))
    wrong = _good_payload()
    wrong["state_dict"] = ActorCritic(ModelConfig.named("paper")).state_dict()
    with pytest.raises(PolicyError, match="do not match"):
        load_policy(_write(tmp_path / "w.pt", wrong))


def test_pickled_code_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("unpickled!",))

    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "x": Evil()}, path)
    with pytest.raises(PolicyError, match="evil.pt: not a readable policy file"):
        load_policy(path)
