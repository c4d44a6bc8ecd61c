"""Fast vs UXsim agreement on Bloomington: the existing network + 10 seeded random-walk networks,
alpha in {0.3, 1.0}, both modes with the same seeds (issue 3).

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/agreement.py [--json out.json]

Prints a Markdown table per alpha and the pass/fail of each tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
import time
import warnings

import numpy as np

TOL = {"service_rate": 3.0, "transfer_rate": 3.0, "wait_rel": 0.10, "travel_rel": 0.10, "rho": 0.9}


def networks(city, n_random: int = 10):
    from transitnet.network import RouteNetwork
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from testnets import random_walk_network  # the tests' seeded random-walk networks

    nets = [("existing", RouteNetwork.existing(city))]
    nets += [(f"rw{s}", random_walk_network(city, s)) for s in range(n_random)]
    return nets


def run(alphas=(0.3, 1.0), seed: int = 0, n_random: int = 10, config=None, progress=True):
    from transitnet.data import load_city
    from transitnet.sim import SimConfig, evaluate

    config = config or SimConfig()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        city = load_city("bloomington")
    rows = []
    for alpha in alphas:
        for name, net in networks(city, n_random):
            r = {"alpha": alpha, "network": name}
            for mode in ("fast", "uxsim"):
                t = time.perf_counter()
                res = evaluate(city, net, alpha=alpha, mode=mode, seed=seed, config=config)
                r[mode] = res.to_json()
                r[mode + "_s"] = time.perf_counter() - t
            rows.append(r)
            if progress:
                f, u = r["fast"], r["uxsim"]
                print(f"alpha={alpha} {name}: wait {f['wait_time_min']:.2f}/{u['wait_time_min']:.2f} "
                      f"travel {f['travel_time_min']:.2f}/{u['travel_time_min']:.2f} "
                      f"sr {f['service_rate']:.1f}/{u['service_rate']:.1f} "
                      f"tr {f['transfer_rate']:.1f}/{u['transfer_rate']:.1f} "
                      f"({r['fast_s']:.2f}s/{r['uxsim_s']:.1f}s)", file=sys.stderr, flush=True)
    return rows


def check(rows):
    from scipy.stats import spearmanr

    out = {}
    for alpha in sorted({r["alpha"] for r in rows}):
        rs = [r for r in rows if r["alpha"] == alpha]
        f = {k: np.array([r["fast"][k] for r in rs]) for k in
             ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min", "demand_served")}
        u = {k: np.array([r["uxsim"][k] for r in rs]) for k in f}
        d = {
            "service_rate_pts": np.abs(f["service_rate"] - u["service_rate"]),
            "transfer_rate_pts": np.abs(f["transfer_rate"] - u["transfer_rate"]),
            "wait_rel": np.abs(f["wait_time_min"] - u["wait_time_min"]) / u["wait_time_min"],
            "travel_rel": np.abs(f["travel_time_min"] - u["travel_time_min"]) / u["travel_time_min"],
        }
        rho_ds = float(spearmanr(f["demand_served"], u["demand_served"]).statistic)
        rho_tt = float(spearmanr(f["travel_time_min"], u["travel_time_min"]).statistic)
        out[alpha] = {
            "max_service_rate_pts": float(d["service_rate_pts"].max()),
            "max_transfer_rate_pts": float(d["transfer_rate_pts"].max()),
            "max_wait_rel": float(d["wait_rel"].max()),
            "max_travel_rel": float(d["travel_rel"].max()),
            "rho_demand_served": rho_ds, "rho_travel_time": rho_tt,
            "pass": {
                "service_rate": bool(d["service_rate_pts"].max() <= TOL["service_rate"]),
                "transfer_rate": bool(d["transfer_rate_pts"].max() <= TOL["transfer_rate"]),
                "wait": bool(d["wait_rel"].max() <= TOL["wait_rel"]),
                "travel": bool(d["travel_rel"].max() <= TOL["travel_rel"]),
                "rho_demand_served": bool(rho_ds >= TOL["rho"]),
                "rho_travel_time": bool(rho_tt >= TOL["rho"]),
            },
        }
    return out


def markdown(rows, summary) -> str:
    lines = []
    for alpha in sorted(summary):
        lines.append(f"**α = {alpha}** (fast / UXsim; seed 0)\n")
        lines.append("| network | service rate % | wait min | transfer rate % | travel min | demand served % |")
        lines.append("|---|---|---|---|---|---|")
        for r in rows:
            if r["alpha"] != alpha:
                continue
            f, u = r["fast"], r["uxsim"]
            lines.append(
                f"| {r['network']} | {f['service_rate']:.1f} / {u['service_rate']:.1f} "
                f"| {f['wait_time_min']:.2f} / {u['wait_time_min']:.2f} "
                f"| {f['transfer_rate']:.1f} / {u['transfer_rate']:.1f} "
                f"| {f['travel_time_min']:.2f} / {u['travel_time_min']:.2f} "
                f"| {f['demand_served']:.1f} / {u['demand_served']:.1f} |")
        s = summary[alpha]
        ok = lambda b: "pass" if b else "**FAIL**"  # noqa: E731
        p = s["pass"]
        lines.append("")
        lines.append(
            f"max |Δ service rate| {s['max_service_rate_pts']:.2f} pts ({ok(p['service_rate'])}), "
            f"max |Δ transfer rate| {s['max_transfer_rate_pts']:.2f} pts ({ok(p['transfer_rate'])}), "
            f"max rel. Δ wait {100 * s['max_wait_rel']:.1f} % ({ok(p['wait'])}), "
            f"max rel. Δ travel {100 * s['max_travel_rel']:.1f} % ({ok(p['travel'])}), "
            f"Spearman ρ demand served {s['rho_demand_served']:.3f} ({ok(p['rho_demand_served'])}), "
            f"ρ travel time {s['rho_travel_time']:.3f} ({ok(p['rho_travel_time'])}).\n")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", default=None)
    ap.add_argument("--n-random", type=int, default=10)
    ap.add_argument("--alpha", type=float, nargs="*", default=[0.3, 1.0])
    args = ap.parse_args(argv)
    rows = run(tuple(args.alpha), n_random=args.n_random)
    summary = check(rows)
    print(markdown(rows, summary))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "summary": {str(k): v for k, v in summary.items()}}, f, indent=1)
    return 0 if all(all(s["pass"].values()) for s in summary.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
