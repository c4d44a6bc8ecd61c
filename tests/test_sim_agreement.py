"""Fast mode vs UXsim mode on Bloomington (issue 3 tolerances; never loosened here).

The full check (existing network + 10 seeded random-walk networks, α ∈ {0.3, 1.0}, ~3 min) is
slow-marked; `benchmarks/agreement.py` prints the same table for BENCHMARKS.md.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from transitnet.network import RouteNetwork
from transitnet.sim import evaluate

ROOT = Path(__file__).resolve().parents[1]


def _agreement():
    spec = importlib.util.spec_from_file_location("agreement", ROOT / "benchmarks" / "agreement.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_existing_network_alpha_03_agrees(bloomington):
    net = RouteNetwork.existing(bloomington)
    f = evaluate(bloomington, net, alpha=0.3, mode="fast", seed=0)
    u = evaluate(bloomington, net, alpha=0.3, mode="uxsim", seed=0)
    assert abs(f.service_rate - u.service_rate) <= 3.0
    assert abs(f.transfer_rate - u.transfer_rate) <= 3.0
    assert abs(f.wait_time_s - u.wait_time_s) <= 0.10 * u.wait_time_s
    assert abs(f.travel_time_s - u.travel_time_s) <= 0.10 * u.travel_time_s
    # the car volume simulated in UXsim mode matches the intended car trips (within 5 %)
    cars = u.cars
    assert abs(cars["simulated"] - cars["intended"]) <= 0.05 * cars["intended"]


@pytest.mark.slow
def test_agreement_bloomington_11_networks(bloomington):
    ag = _agreement()
    rows = ag.run(progress=False)
    summary = ag.check(rows)
    failures = {a: {k: v for k, v in s["pass"].items() if not v} for a, s in summary.items()}
    assert all(not f for f in failures.values()), (failures, ag.markdown(rows, summary))
