"""Learning curves: episode return and R_final against episodes (the paper's training curves).

`write_curve` draws one run (RUN_DIR/curve.png, written by the trainer); `plot_runs` draws several
runs in one figure, one colour per run, from their `metrics.csv` — the README's figure of the four
Bloomington policies is made by::

    transitnet curves RUN_DIR [RUN_DIR ...] --out docs/img/learning_curves.png

Both smooth with a trailing moving average over about 1/50 of the rows (the raw rows drawn
faintly behind), since one metrics row averages only the last few episodes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from transitnet.errors import TransitnetError
from transitnet.outputs.figures import new_figure, save_png

PANELS = (("return", "episode return"), ("r_final", "R_final (fast evaluator)"))


def smooth(values, window: int) -> np.ndarray:
    """Trailing moving average (NaNs skipped), the same length as `values`."""
    v = np.asarray(values, dtype=float)
    out = np.full(v.shape, np.nan)
    for i in range(v.size):
        seg = v[max(0, i - window + 1):i + 1]
        seg = seg[np.isfinite(seg)]
        if seg.size:
            out[i] = seg.mean()
    return out


def _figure(n_panels: int):
    return new_figure(1, n_panels, figsize=(10, 3.6))


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    save_png(fig, path, dpi=120, tight=False)


def write_curve(path: Path, rows: list[dict], title: str = "") -> None:
    """One run's curves from its metrics rows."""
    fig, axes = _figure(len(PANELS))
    eps = [r["episodes"] for r in rows]
    window = max(1, len(rows) // 50)
    for ax, (key, label) in zip(axes, PANELS):
        vals = [r[key] for r in rows]
        ax.plot(eps, vals, color="0.8", lw=0.8)
        ax.plot(eps, smooth(vals, window), color="C0", lw=1.6)
        ax.set_xlabel("episodes")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    _save(fig, Path(path))


def read_metrics(run_dir) -> "pd.DataFrame":  # noqa: F821 - pandas imported lazily
    """A run's metrics.csv (one row per PPO update), with a clear error when it is missing."""
    import pandas as pd

    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise TransitnetError(f"{path}: no metrics.csv (not a `transitnet train` run folder?)")
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise TransitnetError(f"{path}: unreadable ({exc})") from None
    missing = [c for c in ("episodes", *(k for k, _ in PANELS)) if c not in df.columns]
    if missing:
        raise TransitnetError(f"{path}: missing columns {missing}")
    return df


def plot_runs(run_dirs, out, *, title: str = "") -> Path:
    """Several runs' smoothed curves in one figure (label = the run folder's name)."""
    runs = [(Path(d).name, read_metrics(d)) for d in run_dirs]
    if not runs:
        raise TransitnetError("plot_runs: no run folder given")
    fig, axes = _figure(len(PANELS))
    for i, (name, df) in enumerate(runs):
        window = max(1, len(df) // 50)
        for ax, (key, _label) in zip(axes, PANELS):
            ax.plot(df["episodes"], smooth(df[key], window), color=f"C{i}", lw=1.5, label=name)
    for ax, (_key, label) in zip(axes, PANELS):
        ax.set_xlabel("episodes")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    out = Path(out)
    _save(fig, out)
    return out
