"""The README's "α as an input, or one policy per α" tables (issue 21): the greedy designs of
the general policies on the 26 unseen cities and Bloomington, at each α, from the
`generalization.csv` files of `transitnet generalization --no-search` runs.

    python benchmarks/policy_pairs.py [--runs runs/generalization]

Reads RUNS/cross_a{α} (the other α's per-α policy, labelled `general-a<other>`, against the
per-α policy, `general`), RUNS/alpha_a{α} (`alpha-input`), RUNS/cont_a{α} (`general-4k`) and
RUNS/cont10_a1.0 (`general-a1.0-4k`) and RUNS/ft_a1.0 (`general-a1.0-ft`), the folders and labels of the README's commands. Per
policy: mean R_final and demand served over the unseen cities, the mean paired R_final
difference to the per-α policy with a normal 95 % confidence interval over the cities, the
cities where it is ahead, and Bloomington's row. Prints Markdown.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def load(path: Path) -> dict:
    with open(path, newline="") as fh:
        return {(r["city"], r["designer"]): r for r in csv.DictReader(fh)}


def table(runs: Path, alpha: str, other: str) -> str:
    base = load(runs / f"cross_a{alpha}" / "generalization.csv")
    rows = [(f"general-a{alpha}-random as first shipped (2,000 ep., α = {alpha})", base,
             "general greedy"),
            (f"general-a{other}-random as first shipped (2,000 ep., α = {other})", base,
             f"general-a{other} greedy"),
            ("α as an input (2,000 ep., both α)",
             load(runs / f"alpha_a{alpha}" / "generalization.csv"), "alpha-input greedy"),
            ("general-a0.3-random continued (4,000 ep., α = 0.3)",
             load(runs / f"cont_a{alpha}" / "generalization.csv"), "general-4k greedy")]
    if alpha == "1.0":
        rows.append(("general-a1.0-random continued (4,000 ep., α = 1.0)",
                     load(runs / "cont10_a1.0" / "generalization.csv"), "general-a1.0-4k greedy"))
        rows.append(("general-a0.3-random (4,000 ep.) fine-tuned at α = 1.0 (+1,500 ep.; "
                     "shipped as general-a1.0-random)",
                     load(runs / "ft_a1.0" / "generalization.csv"), "general-a1.0-ft greedy"))
    cities = sorted({c for c, _ in base if c != "bloomington"})
    ref = np.array([float(base[c, "general greedy"]["r_final"]) for c in cities])
    out = [f"α = {alpha}", "",
           "| policy (greedy) | R_final, 26 unseen cities | served | vs the per-α policy (95 % CI)"
           " | cities ahead | Bloomington |", "|---|---:|---:|---:|---:|---:|"]
    for label, t, key in rows:
        r = np.array([float(t[c, key]["r_final"]) for c in cities])
        s = np.array([float(t[c, key]["demand_served"]) for c in cities])
        d = r - ref
        if d.any():
            half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
            vs = f"{d.mean():+.2f} ({d.mean() - half:+.2f} … {d.mean() + half:+.2f})"
            ahead = f"{int((d > 0).sum())} of {len(d)}"
        else:  # the per-α policy itself
            vs = ahead = "–"
        bl = t["bloomington", key]
        out.append(f"| {label} | {r.mean():.2f} | {s.mean():.1f} % | {vs} | {ahead} | "
                   f"{float(bl['r_final']):.2f} ({float(bl['demand_served']):.0f} %) |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs/generalization", help="the comparison folders' parent")
    args = ap.parse_args()
    print("\n\n".join(table(Path(args.runs), a, o) for a, o in (("0.3", "1.0"), ("1.0", "0.3"))))


if __name__ == "__main__":
    main()
