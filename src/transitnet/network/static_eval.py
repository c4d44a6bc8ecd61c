"""Static benchmark evaluation in the Mandl/Mumford convention (docs/model.md §14).

Each OD pair takes the journey minimising in-vehicle time + 5 min per transfer (no dwell, no
waiting; ties to fewer transfers). This is `plan_paths` with dwell 0 and penalty 300 s, so the
literature's numbers check the same path code the simulator uses.

The 5 min here is the benchmark's fixed convention, not a service setting: it does not follow
`ServiceSettings.transfer_penalty_s` (the simulated passengers' penalty), so the static numbers
stay comparable with the published ones whatever the simulation is configured with.
"""

from __future__ import annotations


from transitnet.data.city import City
from transitnet.network.paths import plan_paths
from transitnet.network.routes import RouteNetwork
from transitnet.network.service import ServiceSettings

MUMFORD_TRANSFER_PENALTY_S = 300.0
"""The literature's transfer penalty (Mandl 1979, Mumford 2013): 5 min per transfer."""


def static_evaluate(city: City, network: RouteNetwork, *,
                    transfer_penalty_s: float = MUMFORD_TRANSFER_PENALTY_S) -> dict:
    """ATT C_p (min, over demand with a path), d0/d1/d2/d_un (% of all demand), C_o (min)."""
    convention = ServiceSettings(dwell_s=0.0, transfer_penalty_s=transfer_penalty_s)
    plans = plan_paths(city, network, service=convention)
    vol = city.demand[plans.pairs[:, 0], plans.pairs[:, 1]]
    total = float(vol.sum())
    ok = plans.reachable
    served = float(vol[ok].sum())
    att = float((vol[ok] * plans.cost_s[ok]).sum() / served / 60.0) if served > 0 else float("nan")
    tr = plans.n_transfers

    def share(mask) -> float:
        return float(100.0 * vol[mask].sum() / total) if total > 0 else 0.0

    d0, d1, d2 = share(ok & (tr == 0)), share(ok & (tr == 1)), share(ok & (tr == 2))
    d_un = share(~ok | (tr > 2))
    return {
        "att_min": att,
        "d0": d0,
        "d1": d1,
        "d2": d2,
        "d_un": d_un,
        "route_time_min": float(network.route_times(convention.dwell_s).sum() / 60.0),
    }
