"""The learned designer's policy and its training (paper §3.3): between env/ and designers/.

- `model`: the GATv2 actor-critic (`ModelConfig`, `ActorCritic`, the per-graph masked softmax);
- `graphs`: cheap batches of one city's design states (fixed structure, new features);
- `policy_file`: `save_policy` / `load_policy` (weights-only files), `PolicyError`;
- `decode`: `design_with_policy` (greedy or best of N samples);
- `shipped`: where a policy comes from, and `open_policy`, the one door from a name or path to
  a loaded, checked policy with its SHA-256;
- `ppo`: the PPO trainer (`PPOConfig`, `PPO_PRESETS`, `train`); `ppo_math`: its arithmetic
  (GAE, the clipped loss, the reward normaliser, the running moments, the Gumbel sampler).
"""

from transitnet.learn.model import ActorCritic, ModelConfig, masked_log_softmax_per_graph
from transitnet.learn.policy_file import LoadedPolicy, PolicyError, load_policy, save_policy

__all__ = ["ActorCritic", "ModelConfig", "masked_log_softmax_per_graph", "LoadedPolicy",
           "PolicyError", "load_policy", "save_policy"]
