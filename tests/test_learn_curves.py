"""The learning-curve figure of several runs (`transitnet curves`)."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.errors import TransitnetError
from transitnet.learn.curves import plot_runs, smooth


def _run(folder, returns):
    folder.mkdir(parents=True)
    lines = ["update,episodes,steps,return,r_final"]
    for i, r in enumerate(returns):
        lines.append(f"{i + 1},{8 * (i + 1)},{128 * (i + 1)},{r},{r / 100}")
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_smooth_is_a_trailing_mean_skipping_nans():
    out = smooth([1.0, 3.0, float("nan"), 5.0], 2)
    np.testing.assert_allclose(out, [1.0, 2.0, 3.0, 5.0])


def test_plot_runs_draws_every_run(tmp_path):
    import matplotlib.image as mpimg

    a = _run(tmp_path / "bloomington-a0.3-random", np.linspace(1000, 3000, 60))
    b = _run(tmp_path / "bloomington-a1.0-random", np.linspace(900, 2500, 60))
    out = plot_runs([a, b], tmp_path / "curves.png")
    img = mpimg.imread(out)
    assert img.shape[0] > 200 and img.shape[1] > 600
    # the two runs are drawn in matplotlib's first two cycle colours
    rgb = img[..., :3]
    for hexcol in ("#1f77b4", "#ff7f0e"):
        c = np.array([int(hexcol[i:i + 2], 16) / 255 for i in (1, 3, 5)])
        assert (np.abs(rgb - c).sum(axis=2) < 0.05).sum() > 50


def test_missing_or_broken_metrics_are_one_message(tmp_path, capsys):
    with pytest.raises(TransitnetError, match="no metrics.csv"):
        plot_runs([tmp_path / "nothing"], tmp_path / "x.png")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.csv").write_text("update,episodes\n1,8\n")
    with pytest.raises(TransitnetError, match="missing columns"):
        plot_runs([bad], tmp_path / "x.png")
    r = CliRunner().invoke(app, ["curves", str(bad), "--out", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "missing columns" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.png").exists()
