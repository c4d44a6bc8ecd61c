"""Training is reproducible: same seed → same parameters; a killed and resumed run ends with the
same parameters as the uninterrupted one; a resume with another configuration is refused."""

from __future__ import annotations

import json

import pytest
import torch

from env_helpers import hand_city
from learn_helpers import one_torch_thread  # noqa: F401  (fixture)
from transitnet.errors import TransitnetError
from transitnet.learn import load_policy
from transitnet.experiments.training import train_in_folder
from transitnet.learn.ppo import PPOConfig

CFG = PPOConfig(city="grid6", alpha=1.0, init="random", episodes=24, n_envs=2, rollout_steps=8,
                minibatch_size=4, update_epochs=2, checkpoint_every=3, seed=7)

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # as the commands run it


def _run(out, cfg=CFG, **kw):
    return train_in_folder(cfg, out, city=hand_city(3, 4), tensorboard=False, **kw)


def _same(m1, m2):
    s1, s2 = m1.state_dict(), m2.state_dict()
    return s1.keys() == s2.keys() and all(torch.equal(s1[k], s2[k]) for k in s1)


def test_resume_ends_with_the_same_parameters(tmp_path):
    full = _run(tmp_path / "full")
    assert full.episodes >= CFG.episodes and full.updates > 6
    # killed after update 7: its last checkpoint is update 6; resume goes on from there
    part = _run(tmp_path / "part", stop_after_updates=7)
    assert part.updates == 7 and not (tmp_path / "part" / "policy.pt").exists()
    resumed = _run(tmp_path / "part", resume=True)
    assert resumed.updates == full.updates and resumed.steps == full.steps
    assert _same(full.model, resumed.model)
    p1, p2 = load_policy(tmp_path / "full" / "policy.pt"), load_policy(tmp_path / "part" / "policy.pt")
    assert _same(p1.model, p2.model)
    rows_full = (tmp_path / "full" / "metrics.csv").read_text().splitlines()
    rows_res = (tmp_path / "part" / "metrics.csv").read_text().splitlines()
    assert len(rows_full) == len(rows_res) == full.updates + 1
    strip = lambda rows: [r.rsplit(",", 1)[0] for r in rows]  # wall time differs
    assert strip(rows_full) == strip(rows_res)


def test_same_seed_same_parameters_other_seed_differs(tmp_path):
    cfg = PPOConfig(**{**CFG.to_dict(), "episodes": 6})
    a, b = _run(tmp_path / "a", cfg), _run(tmp_path / "b", cfg)
    assert _same(a.model, b.model)
    c = _run(tmp_path / "c", PPOConfig(**{**cfg.to_dict(), "seed": 8}))
    assert not _same(a.model, c.model)


def test_resume_refuses_another_configuration(tmp_path):
    _run(tmp_path / "r", stop_after_updates=3)
    other = PPOConfig(**{**CFG.to_dict(), "learning_rate": 1e-3})
    with pytest.raises(TransitnetError, match="different configuration.*learning_rate"):
        _run(tmp_path / "r", other, resume=True)
    with pytest.raises(TransitnetError, match="already holds a training run"):
        _run(tmp_path / "r")
    with pytest.raises(TransitnetError, match="nothing to resume"):
        _run(tmp_path / "empty", resume=True)
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    assert cfg["run"]["ppo"]["seed"] == 7 and cfg["run"]["model"]["name"] == "default"


def test_resume_of_a_run_from_before_a_new_setting(tmp_path):
    """A config.json without a setting added later (its default) still resumes."""
    _run(tmp_path / "r", stop_after_updates=3)
    path = tmp_path / "r" / "config.json"
    cfg = json.loads(path.read_text())
    del cfg["run"]["ppo"]["mask_rule"]  # added after runs existed; default "paper"
    path.write_text(json.dumps(cfg))
    res = _run(tmp_path / "r", resume=True)
    assert res.episodes >= CFG.episodes


def test_corrupt_checkpoint_is_one_message(tmp_path):
    _run(tmp_path / "r", stop_after_updates=3)
    (tmp_path / "r" / "checkpoint.pt").write_bytes(b"cut short")
    with pytest.raises(TransitnetError, match="checkpoint.pt: unreadable checkpoint"):
        _run(tmp_path / "r", resume=True)


def test_training_leaves_the_thread_count_to_its_caller(tmp_path):
    """`torch.set_num_threads(1)` is the command's call (`transitnet train`), not a side effect
    of the library; the time split comes from the envs' own clocks (nothing is patched)."""
    torch.set_num_threads(2)  # the fixture puts it back
    res = _run(tmp_path / "t", stop_after_updates=2)
    assert torch.get_num_threads() == 2
    assert res.timings["simulation_s"] > 0 and res.timings["env_step_s"] > 0
