"""One cache folder with one layout; named cities are handed out as private copies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from transitnet.cache import cache_dir


def test_one_cache_folder_for_datasets_and_link_tables(tmp_path, monkeypatch):
    from transitnet.data.registry import cache_dir as datasets_dir
    from transitnet.sim.linktable import cache_dir as linktables_dir

    monkeypatch.setenv("TRANSITNET_CACHE", str(tmp_path / "c"))
    assert datasets_dir() == cache_dir("datasets") == tmp_path / "c" / "datasets"
    assert linktables_dir() == cache_dir("linktables") == tmp_path / "c" / "linktables"
    monkeypatch.delenv("TRANSITNET_CACHE")
    import platformdirs

    base = Path(platformdirs.user_cache_dir("transitnet"))
    assert datasets_dir() == base / "datasets" and linktables_dir() == base / "linktables"
    with pytest.raises(ValueError, match="unknown cache kind 'models'"):
        cache_dir("models")


def test_resolve_city_gives_every_caller_its_own_city(data_dir):
    from transitnet.env.design_env import resolve_city

    a, b = resolve_city("bloomington"), resolve_city("bloomington")
    assert a is not b and a.demand is not b.demand
    total = b.total_demand
    a.demand *= 3  # one environment's change ...
    a.warnings.append("mine")
    c = resolve_city("bloomington")
    assert b.total_demand == c.total_demand == total  # ... reaches no other
    assert "mine" not in c.warnings
    assert np.array_equal(b.link_length, c.link_length) and b.n_nodes == c.n_nodes == 143
    assert resolve_city(a) is a  # a City is used as given
