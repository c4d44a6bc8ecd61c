"""The learned designer's policy and its training (paper §3.3): between env/ and designers/.

- `model`: the GATv2 actor-critic (`ModelConfig`, `ActorCritic`, the per-graph masked softmax);
- `graphs`: cheap batches of one city's design states (fixed structure, new features);
- `policy_file`: `save_policy` / `load_policy` (weights-only files), `PolicyError`;
- `decode`: `design_with_policy` (greedy or best of N samples);
- `ppo`: the PPO trainer (`PPOConfig`, `train`).
"""

from transitnet.learn.model import ActorCritic, ModelConfig, masked_log_softmax_per_graph
from transitnet.learn.policy_file import LoadedPolicy, PolicyError, load_policy, save_policy

__all__ = ["ActorCritic", "ModelConfig", "masked_log_softmax_per_graph", "LoadedPolicy",
           "PolicyError", "load_policy", "save_policy"]
