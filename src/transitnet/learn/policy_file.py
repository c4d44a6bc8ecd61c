"""Policy files (`policy.pt`): the weights of an `ActorCritic`, its `ModelConfig` and metadata.

Stored with `torch.save` as plain tensors, strings and numbers only, and read back with
`torch.load(weights_only=True)`: loading a policy file never unpickles code. The model config
and `meta` (feature dimensions, training config, the command that trained it) are JSON strings
inside the file. Writes are atomic (`transitnet.atomic.atomic_path`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from transitnet.atomic import atomic_path
from transitnet.env.features import n_features
from transitnet.errors import TransitnetError
from transitnet.learn.model import ActorCritic, ModelConfig

FORMAT = "transitnet-policy"
VERSION = 1
EDGE_FEATURES = 2  # (length, free-flow speed) of `transitnet.env.features.edge_features`


class PolicyError(TransitnetError):
    """A policy file that is missing, corrupt, or made for other feature dimensions."""


@dataclass
class LoadedPolicy:
    model: ActorCritic  # in eval mode
    model_config: ModelConfig
    meta: dict
    path: str | None = None


def save_policy(path, model: ActorCritic, model_config: ModelConfig, meta: dict) -> Path:
    """Write `model`'s weights with its config and `meta` (JSON-serialisable) atomically."""
    path = Path(path)
    meta = dict(meta)
    meta.setdefault("node_features", model_config.node_features)
    meta.setdefault("edge_features", model_config.edge_features)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model_config": json.dumps(model_config.to_dict()),
        "meta": json.dumps(meta, sort_keys=True),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def load_policy(path, device="cpu") -> LoadedPolicy:
    """Read a policy file; `PolicyError` (one line naming the file) when it cannot be used."""
    p = Path(path)
    if not p.exists():
        raise PolicyError(f"{p}: policy file not found")
    if p.is_dir():
        raise PolicyError(f"{p}: is a folder, not a policy file (expected e.g. {p / 'policy.pt'})")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is one message
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PolicyError(f"{p}: not a readable policy file ({first[:160]})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise PolicyError(f"{p}: not a transitnet policy file")
    if payload.get("version") != VERSION:
        raise PolicyError(f"{p}: policy file version {payload.get('version')!r}; this transitnet "
                          f"reads version {VERSION}")
    from transitnet.data.json_input import parse_json_text

    try:  # the one bounded JSON reader (issue 17); meta may hold NaN, as json.dumps writes it
        cfg = ModelConfig.from_dict(parse_json_text(payload["model_config"],
                                                    f"{p} (model config)", expect=dict))
        meta = parse_json_text(payload["meta"], f"{p} (meta)", expect=dict, allow_nan=True,
                               own_record=True)
        state = payload["state_dict"]
    except (KeyError, TypeError, ValueError, TransitnetError) as exc:
        raise PolicyError(f"{p}: corrupt policy file ({exc})") from None
    columns = n_features(cfg.features)
    if cfg.node_features != columns or cfg.edge_features != EDGE_FEATURES:
        raise PolicyError(
            f"{p}: the policy was trained with {cfg.node_features} node and {cfg.edge_features} "
            f"edge features; its feature set {cfg.features!r} has {columns} and {EDGE_FEATURES}")
    model = ActorCritic(cfg)
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise PolicyError(f"{p}: weights do not match the model config ({first[:160]})") from None
    model.to(device)
    model.eval()
    return LoadedPolicy(model=model, model_config=cfg, meta=meta, path=str(p))
