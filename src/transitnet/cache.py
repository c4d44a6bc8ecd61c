"""The one cache folder of transitnet: `cache_dir(kind)` = <base>/<kind>.

<base> is $TRANSITNET_CACHE when set, else the user cache folder of the platform (platformdirs,
e.g. ~/.cache/transitnet). Kinds: "datasets" (downloaded city files, one sub-folder per
dataset, checked against their sha256 on every use) and "linktables" (fast mode's car-only
link-time tables, keyed by the content of their inputs). Everything in it can be deleted.
"""

from __future__ import annotations

import os
from pathlib import Path

KINDS = ("datasets", "linktables")


def cache_base() -> Path:
    """$TRANSITNET_CACHE, else the platform's user cache folder for transitnet."""
    env = os.environ.get("TRANSITNET_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("transitnet"))


def cache_dir(kind: str) -> Path:
    """The cache folder of one kind of cached file (not created here)."""
    if kind not in KINDS:
        raise ValueError(f"unknown cache kind {kind!r} (known: {', '.join(KINDS)})")
    return cache_base() / kind
