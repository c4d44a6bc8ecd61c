"""The README's served–travel-time table at the real fleet (issue 22): learned_genetic under
travel-time standards of T minutes, from the experiment folders `runs/search/b2000_fleet_tt<T>`
(and the unconstrained `runs/search/b2000_fleet`), α = 0.3, random starts, 49 vehicles.

    python benchmarks/travel_standard_table.py [FOLDER_ROOT]

A design *meets the goal* when it serves ≥ 90 % of the demand with a mean travel time no worse
than the real network's, both in UXsim on the experiment's simulation seed."""

from __future__ import annotations

import csv
import re
import statistics
import sys
from pathlib import Path

ALPHA, INIT, DESIGNER = "0.3", "random", "learned_genetic"
SERVED_GOAL = 90.0


def _rows(folder: Path) -> list[dict]:
    with open(folder / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def main(root: Path) -> None:
    if not (root / "b2000_fleet" / "results.csv").is_file():
        sys.exit(f"{root / 'b2000_fleet'}: no results.csv (run the README's real-fleet "
                 f"experiment first)")
    folders = [("none", root / "b2000_fleet")]
    caps = sorted((float(m.group(1)), p) for p in root.glob("b2000_fleet_tt*")
                  if (m := re.fullmatch(r"b2000_fleet_tt(\d+(?:\.\d+)?)", p.name))
                  and (p / "results.csv").is_file())
    folders += [(f"{c:g} min", p) for c, p in caps]
    real = next((r for r in _rows(root / "b2000_fleet")
                 if r["designer"] == "real_world" and r["alpha"] == ALPHA), None)
    if real is None:
        sys.exit(f"{root / 'b2000_fleet'}: no real_world row at α = {ALPHA}")
    real_tt = float(real["travel_time_min"])
    print(f"real network: {float(real['demand_served']):.1f} % served, {real_tt:.2f} min\n")
    print("| standard on τ | R_final (UXsim, under the standard) | demand served | travel time "
          "(min) | route km | designs meeting both |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, folder in folders:
        rs = [r for r in _rows(folder) if r["designer"] == DESIGNER and r["alpha"] == ALPHA
              and r["init"] == INIT]
        if not rs:
            continue
        col = lambda c: [float(r[c]) for r in rs]  # noqa: E731
        served, tt = col("demand_served"), col("travel_time_min")
        meets = sum(s >= SERVED_GOAL and t <= real_tt for s, t in zip(served, tt))
        sd = statistics.stdev(col("reward")) if len(rs) > 1 else 0.0
        print(f"| {label} | {statistics.mean(col('reward')):.2f} ± {sd:.2f} | "
              f"{statistics.mean(served):.1f} % ({min(served):.1f}–{max(served):.1f}) | "
              f"{statistics.mean(tt):.2f} ({min(tt):.2f}–{max(tt):.2f}) | "
              f"{statistics.mean(col('route_length_km')):.0f} | {meets} of {len(rs)} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/search"))
