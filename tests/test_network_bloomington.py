"""Bloomington's 16 existing routes under the network rules; the numbers go into the README."""

from __future__ import annotations

import numpy as np
import pytest

from transitnet.network import (CoverageTracker, OverlapTracker, RouteNetwork, bus_trips,
                                coverage_potential, fleet_size, max_load_frequencies, overlap,
                                plan_paths, vehicles_per_route)


@pytest.fixture(scope="module")
def existing(bloomington):
    return RouteNetwork.existing(bloomington).validate()


def test_existing_network_rules(bloomington, existing, capsys):
    city = bloomington
    psi, omega = coverage_potential(city, existing), overlap(city, existing)
    assert 0.0 < psi <= 1.0 and 0.0 <= omega <= 1.0
    assert CoverageTracker(city, existing).value == psi
    assert OverlapTracker(city, existing).value == pytest.approx(omega, abs=1e-15)
    lines = [f"Bloomington existing: psi={psi:.4f} omega={omega:.4f} nodes_covered="
             f"{existing.nodes_covered} edges_used={existing.edges_used} "
             f"edges_shared={existing.edges_shared}"]
    fleets = {}
    for alpha in (0.3, 1.0):
        fr = max_load_frequencies(city, existing, alpha)
        assert fr.freq.shape == (16,) and np.all((fr.freq >= 1) & (fr.freq <= 30))
        veh = vehicles_per_route(city, existing, fr.freq)
        fleets[alpha] = fleet_size(city, existing, fr.freq)
        assert fleets[alpha] == veh.sum() >= 16
        lines.append(f"alpha={alpha}: freq={fr.freq.tolist()} fleet={fleets[alpha]} "
                     f"bus_trips={bus_trips(city, existing, fr.freq)}")
    assert fleets[1.0] >= fleets[0.3]  # more bus demand never needs fewer buses
    with capsys.disabled():
        print("\n" + "\n".join(lines))


def test_existing_paths_consistent_with_psi(bloomington, existing):
    plans = plan_paths(bloomington, existing)
    vol = bloomington.od_volume
    assert vol[plans.reachable].sum() / vol.sum() == pytest.approx(
        coverage_potential(bloomington, existing))
    assert np.all(plans.n_transfers[plans.reachable] >= 0)
    assert np.all(plans.cost_s[plans.reachable] >= plans.in_vehicle_s[plans.reachable])
