"""Tiny policies for the learned-designer tests: real `ActorCritic`s, freshly initialised with
a seed and saved with `save_policy` (never a mock; training is tested in test_learn_*)."""

from __future__ import annotations

from pathlib import Path

import torch

from transitnet.learn import ActorCritic, ModelConfig, save_policy

TINY = ModelConfig(name="tiny", proj_channels=8, channels=(8,), heads=(1,), attn_dropout=(0.0,),
                   block_dropout=(0.0,), actor_hidden=(16,), critic_hidden=(16,))
"""One small GATv2 block: the decoding path of any model, at a fraction of the cost."""


def make_policy(path, *, seed: int = 0, config: ModelConfig = TINY, **meta) -> Path:
    """Write a freshly initialised policy (weights drawn with `seed`) to `path`."""
    torch.manual_seed(seed)
    model = ActorCritic(config)
    return save_policy(Path(path), model, config, {"note": "untrained test policy", **meta})
