"""Before/after comparison for refactors that must not change behaviour (issue 19).

Runs a fixed grid of seeded commands through the `transitnet` console entry point — every
designer of `experiment` (baselines, genetic, learned greedy and best-of-N, under a fleet budget
and without), one UXsim evaluation, `design`, the static benchmark (genetic, learned,
learned_genetic, the operator tree sets, NSGA-II), `train` (the paper's and the shipped batch
shape), `simulate`, `static-eval`, `network check`, `export gtfs` and `map` — each in a fresh
folder with relative paths, and writes a digest of every file it produced, with wall-clock fields
taken out (they are the only thing allowed to differ).

    python benchmarks/house_compare.py --write benchmarks/house_baseline.json   # before
    python benchmarks/house_compare.py --check benchmarks/house_baseline.json   # after

`--check` exits 1 and names every file whose digest changed (`--keep DIR` keeps the outputs to
diff by hand). Budgets are counts, never seconds, so that every run is deterministic.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

# Wall-clock and machine fields: removed from JSON/CSV before hashing (the rest must be equal).
TIMING = re.compile(r"(^|_)(elapsed|wall|seconds|time_s|design_s|eval_s|duration|started|"
                    r"finished|timestamp|created|hostname|pid)($|_)|_s$|^s$")
CHANGED_RECORDS = {"command", "city_fingerprint", "city_data"}
"""Records of a run's inputs that issue 19 changed on purpose, left out of the digests: the
reproducing command of `train` names its preset (`--preset long_rollout …`), and a training
run's city fingerprint is the one of experiment and benchmark (`run_folder.city_fingerprint`)
instead of its own short SHA-1. The trained parameters, metrics and checkpoints are compared.
The baseline was re-digested after issue 21 added the settings `cities`, `episodes_per_city`,
`init_from` (PPO) and `features` (model) to every training record (the parameters, metrics and
every other file of the grid were first checked identical to the pre-issue-21 outputs), and
again after issue 22 added the `simulations` column of results.csv, the `design_info/` files
and new keys of `design --json` (designs, metrics, parameters identical before and after)."""
KEEP = {"travel_time_min", "wait_time_min", "att_min", "route_time_min", "ga_seconds",
        "budget_s"}

COMMANDS: list[tuple[str, list[str]]] = [
    ("experiment_fast", [
        "experiment", "--city", "bloomington", "--alpha", "0.3", "1.0", "--init",
        "transit_center", "random", "--designs", "2", "--designers",
        "real_world,random_walk,greedy_demand,greedy_shortest,genetic,learned,"
        "learned_best_of_n", "--eval-mode", "fast", "--ga-evaluations", "160",
        "--learned-samples", "3", "--sim-seed", "1", "--out", "exp_fast"]),
    ("experiment_budget", [
        "experiment", "--city", "bloomington", "--alpha", "1.0", "--init", "random",
        "--designs", "1", "--designers", "real_world,greedy_demand,genetic,learned",
        "--eval-mode", "fast", "--ga-evaluations", "96", "--fleet-budget", "30", "existing",
        "--cost-per-vehicle-hour", "50", "--no-maps", "--out", "exp_budget"]),
    ("experiment_uxsim", [
        "experiment", "--city", "sioux_falls", "--alpha", "0.3", "--init", "random",
        "--designs", "1", "--designers", "greedy_shortest,learned", "--eval-mode", "uxsim",
        "--policy", "bloomington-a0.3-random", "--no-maps", "--out", "exp_uxsim"]),
    ("design", [
        "design", "--policy", "bloomington-a1.0-transit_center", "--city", "bloomington",
        "--alpha", "1.0", "--seed", "3", "--samples", "4", "--out", "design/routes.json",
        "--json", "design/metrics.json"]),
    ("benchmark_passenger", [
        "benchmark", "--instances", "mandl,mumford0", "--designers",
        "genetic,learned,learned_genetic", "--objective", "passenger", "--seeds", "2",
        "--budget-evals", "300", "--out", "bench_passenger"]),
    ("benchmark_operator", [
        "benchmark", "--instances", "mandl", "--objective", "operator", "--seeds", "2",
        "--budget-evals", "300", "--out", "bench_operator"]),
    ("benchmark_pareto", [
        "benchmark", "--instances", "mandl", "--objective", "pareto", "--seeds", "1",
        "--budget-evals", "600", "--out", "bench_pareto"]),
    ("train_paper", [
        "train", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--episodes", "24",
        "--envs", "8", "--update-epochs", "8", "--minibatch-size", "16", "--rollout-steps",
        "128", "--out", "train_paper"]),
    ("train_long", [
        "train", "--city", "mandl", "--alpha", "1.0", "--init", "random", "--episodes",
        "64", "--envs", "8", "--update-epochs", "4", "--minibatch-size", "64",
        "--rollout-steps", "1024", "--seed", "5", "--out", "train_long"]),
    ("simulate_fast", [
        "simulate", "--city", "bloomington", "--routes", "existing", "--alpha", "0.3",
        "--mode", "fast", "--fleet-budget", "40", "--cost-per-vehicle-km", "2",
        "--json", "simulate/fast.json", "--report", "simulate/report.html"]),
    ("simulate_uxsim", [
        "simulate", "--city", "bloomington", "--routes", "existing", "--alpha", "1.0",
        "--mode", "uxsim", "--seed", "2", "--json", "simulate/uxsim.json"]),
    ("static_eval", [
        "static-eval", "--city", "mandl", "--routes", "bench_passenger/routes/"
        "mandl__genetic__passenger__s0.json", "--json"]),
    ("network_check", [
        "network", "check", "--city", "bloomington", "--routes", "design/routes.json",
        "--alpha", "1.0", "--json"]),
    ("export_gtfs", [
        "export", "gtfs", "--city", "bloomington", "--routes", "design/routes.json",
        "--alpha", "1.0", "--fleet-budget", "49", "--out", "export/feed.zip"]),
    ("map", [
        "map", "--city", "bloomington", "--routes", "design/routes.json", "--compare",
        "existing", "--alpha", "1.0", "--out", "export/map.html"]),
]


def _entry_point() -> str:
    exe = Path(sys.executable).with_name("transitnet")
    return str(exe) if exe.exists() else shutil.which("transitnet") or "transitnet"


_PACKAGE_PATH = re.compile(r"/[^\s'\"]*?/src/transitnet/")
"""The checkout's path in a message (the shipped policies' files): before and after differ."""


def _clean(obj):
    if isinstance(obj, str):
        return _PACKAGE_PATH.sub("<src>/transitnet/", obj)
    if isinstance(obj, dict):
        if isinstance(obj.get("history"), list):  # [wall s, evaluations, value] per point
            obj = dict(obj, history=[h[1:] if isinstance(h, list) else h
                                     for h in obj["history"]])
        return {k: _clean(v) for k, v in obj.items() if k not in CHANGED_RECORDS
                and (k in KEEP or not TIMING.search(str(k).lower()))}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def _clean_csv(text: str) -> str:
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return text
    keep = [i for i, h in enumerate(rows[0]) if h in KEEP or not TIMING.search(h.lower())]
    return "\n".join(",".join(r[i] for i in keep if i < len(r)) for r in rows)


_NUM_TIME = re.compile(r"\b\d+(\.\d+)?\s?(s|min|ms|ep/s)\b")
_TIME_LINE = re.compile(r"elapsed|wall|\(s\)|seconds|time spent|ep/s|\d+:\d\d:\d\d")
_TIME_HEADER = re.compile(r"wall|\(s\)|seconds|elapsed|\bs\b|time \(s|search")
_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
_RANDOM_ID = re.compile(r"(map|html|macro_element|tile_layer|layer_control|marker|popup|"
                        r"poly_line|circle_marker|feature_group|geo_json|element)_[0-9a-f]{32}")


def _clean_text(text: str) -> str:
    """Wall times masked in prose ("in 3.2 s"), in time lines and in the time columns of
    Markdown tables; folium's random element ids masked; everything else kept."""
    out, header = [], None
    text = _PACKAGE_PATH.sub("<src>/transitnet/", text)
    for line in _RANDOM_ID.sub(r"\1_<id>", text).split("\n"):
        cells = line.strip().strip("|").split("|") if line.lstrip().startswith("|") else None
        if cells is None:
            header = None
        elif header is None:
            header = [bool(_TIME_HEADER.search(c.lower())) for c in cells]
        elif len(cells) == len(header):
            line = "|".join("<time>" if t else c for c, t in zip(cells, header))
        if _TIME_LINE.search(line):  # the number and the padding a table gives its width
            line = re.sub(r" {2,}", " ", _NUMBER.sub("<n>", line))
        out.append(_NUM_TIME.sub("<time>", line))
    return "\n".join(out)


def digest(path: Path) -> str:
    data = path.read_bytes()
    name = path.name
    if name.endswith(".json"):
        try:
            data = json.dumps(_clean(json.loads(data)), sort_keys=True).encode()
        except ValueError:
            pass
    elif name.endswith(".csv"):
        data = _clean_csv(data.decode()).encode()
    elif name.endswith((".md", ".html", ".txt", ".stdout")):
        data = _clean_text(data.decode()).encode()
    elif name.endswith(".zip"):
        with zipfile.ZipFile(path) as z:  # member contents, not zip timestamps
            data = b"".join(n.encode() + _feed_dates(n, z.read(n))
                            for n in sorted(z.namelist()))
    elif name.endswith(".pt"):
        return _tensor_digest(path)
    elif name == "curve.png":
        return "figure of wall times"  # training curve: drawn from metrics.csv (compared)
    return hashlib.sha256(data).hexdigest()


_DATE = re.compile(rb"\b20\d{6}\b")


def _feed_dates(member: str, data: bytes) -> bytes:
    """A GTFS feed's service dates start on the day it is exported (without --start-date):
    a wall-clock field, masked in feed_info.txt and calendar.txt."""
    return _DATE.sub(b"<date>", data) if member in ("feed_info.txt", "calendar.txt") else data


def _tensor_digest(path: Path) -> str:
    """A policy/checkpoint: the parameters' bytes (and JSON-able metadata minus timings)."""
    import torch

    obj = torch.load(path, map_location="cpu", weights_only=False)
    h = hashlib.sha256()

    def walk(o, key=""):
        if isinstance(o, torch.Tensor):
            h.update(key.encode() + o.detach().cpu().contiguous().numpy().tobytes())
        elif isinstance(o, dict):
            for k in sorted(o, key=str):
                if k not in CHANGED_RECORDS and (k in KEEP or not TIMING.search(str(k).lower())):
                    walk(o[k], f"{key}/{k}")
        elif isinstance(o, (list, tuple)):
            for i, v in enumerate(o):
                walk(v, f"{key}/{i}")
        elif isinstance(o, str) and o.startswith("{"):  # a JSON record inside (policy meta)
            try:
                walk(_clean(json.loads(o)), key)
            except ValueError:
                h.update(f"{key}={o!r}".encode())
        elif isinstance(o, (str, int, float, bool, type(None))):
            h.update(f"{key}={o!r}".encode())
        else:
            h.update(f"{key}:{type(o).__name__}".encode())

    walk(obj)
    return h.hexdigest()


def run(work: Path, only: set[str] | None = None) -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1", COLUMNS="200", NO_COLOR="1",
               TERM="dumb")
    env.setdefault("TRANSITNET_DATA", str(Path(__file__).resolve().parents[2]
                                          / "shared" / "datasets"))
    exe = _entry_point()
    out: dict[str, str] = {}
    for name, args in COMMANDS:
        if only and name not in only:
            continue
        for a in args:  # output folders of nested paths
            if "/" in a and not a.startswith("bench_"):
                (work / a).parent.mkdir(parents=True, exist_ok=True)
        p = subprocess.run([exe, *args], cwd=work, env=env, capture_output=True, text=True)
        print(f"{name}: exit {p.returncode}", flush=True)
        (work / f"{name}.stdout").write_text(
            f"exit {p.returncode}\n{p.stdout}\n--- stderr\n{p.stderr}")
        if p.returncode:
            print(p.stdout[-2000:], p.stderr[-2000:], sep="\n")
    return collect(work)


def collect(work: Path) -> dict[str, str]:
    """Digests of every file under `work` (TensorBoard event files by name only: they hold
    wall times by design, and their values are metrics.csv's)."""
    out: dict[str, str] = {}
    for f in sorted(work.rglob("*")):
        if not f.is_file() or ".lock" in f.name:
            continue
        rel = str(f.relative_to(work))
        if "events.out.tfevents" in f.name:
            out[str(f.parent.relative_to(work)) + "/events.out.tfevents"] = "tensorboard"
        else:
            out[rel] = digest(f)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    ap.add_argument("--keep", type=Path, help="run in this folder and keep it")
    ap.add_argument("--only", help="comma-separated command names (a quick partial check)")
    ap.add_argument("--rehash", type=Path, help="digest a kept folder instead of running")
    a = ap.parse_args()
    only = set(a.only.split(",")) if a.only else None
    if a.rehash:
        work, a.keep = a.rehash, a.rehash
        got = collect(work)
    elif a.keep:
        shutil.rmtree(a.keep, ignore_errors=True)
        a.keep.mkdir(parents=True)
        work = a.keep
    else:
        work = Path(tempfile.mkdtemp(prefix="house_compare_"))
    if not a.rehash:
        try:
            got = run(work, only)
        finally:
            if not a.keep:
                shutil.rmtree(work, ignore_errors=True)
    if a.write:
        a.write.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(got)} digests to {a.write}")
        return 0
    want = json.loads(a.check.read_text())
    keys = sorted(got) if only else sorted(set(want) | set(got))  # --only: what it ran
    bad = [k for k in keys if want.get(k) != got.get(k)]
    for k in bad:
        print(f"DIFFERS: {k}  (before {want.get(k, 'absent')[:12]}, after "
              f"{got.get(k, 'absent')[:12]})")
    print(f"{len(keys) - len(bad)} of {len(keys)} identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
