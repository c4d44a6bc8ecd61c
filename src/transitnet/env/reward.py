"""The two-level design reward (paper §3.2 "Reward", docs/model.md §15.3).

- R_partial = β0 Ψ − β1 ω on a step that does not end a route (Ψ, ω over the completed routes
  plus the partial route);
- a route that ends short of L_max adds −β2 (1 − |r_k| / L_max);
- at each route end R_final = β3 Ψ + β4 σ − β5 τ − β6 ω from a simulation of the routes built so
  far: σ = service rate (fraction), τ = min(mean travel time of boarded passengers / 3600 s, 1);
- optionally a service standard on travel time (`max_travel_time_min`, off by default): R_final
  loses `beta_travel_cap` per minute that 60 τ lies above it. β5 alone prices a minute at 0.25,
  less than the service and coverage a longer network buys, so a search under a fleet budget
  trades travel time away; the standard is a penalty method that makes it a near-constraint.

No normalisation here: online reward normalisation belongs to the learner. `terminal_reward`
is also the objective of the genetic designer and the `reward` column of the experiments.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from transitnet.data.city import City


@dataclass(frozen=True)
class RewardConfig:
    """Reward coefficients β0..β6 (defaults: paper §3.2 / docs/model.md §15.3)."""

    beta0: float = 40.0  # Ψ in R_partial
    beta1: float = 20.0  # ω in R_partial
    beta2: float = 15.0  # short-route penalty
    beta3: float = 30.0  # Ψ in R_final
    beta4: float = 15.0  # σ in R_final
    beta5: float = 15.0  # τ in R_final
    beta6: float = 10.0  # ω in R_final
    max_travel_time_min: float | None = None  # travel-time standard on 60 τ (None: none)
    beta_travel_cap: float = 5.0  # R_final lost per minute above the standard

    def partial(self, psi: float, omega: float) -> float:
        return self.beta0 * psi - self.beta1 * omega

    def short_penalty(self, n_nodes: int, max_nodes: int) -> float:
        """The (non-negative) amount subtracted when a route ends with n_nodes < max_nodes."""
        return self.beta2 * max(0.0, 1.0 - n_nodes / max_nodes)

    def final(self, psi: float, sigma: float, tau: float, omega: float) -> float:
        value = self.beta3 * psi + self.beta4 * sigma - self.beta5 * tau - self.beta6 * omega
        if self.max_travel_time_min is None:
            return value
        return value - self.beta_travel_cap * self.travel_excess_min(tau)

    def travel_excess_min(self, tau: float) -> float:
        """Minutes by which the travel time behind τ exceeds the standard (0 without one)."""
        if self.max_travel_time_min is None:
            return 0.0
        return max(0.0, 60.0 * float(tau) - float(self.max_travel_time_min))

    def to_dict(self) -> dict:
        """The coefficients; the standard's two entries only when one is set, so that records
        written before it existed (experiment.json, training configs) compare equal."""
        d = asdict(self)
        if self.max_travel_time_min is None:
            del d["max_travel_time_min"], d["beta_travel_cap"]
        return d


def sigma_tau(result) -> tuple[float, float]:
    """σ (fraction) and τ from a SimulationResult.

    τ uses the mean travel time (wait + in-vehicle time so far) of every passenger who boarded
    a bus — completed, on board, or waiting for a transfer at the horizon (docs/model.md §15.3, the paper's
    1/N_boarded Σ τ_p). When nobody boarded there is no trip to time and τ takes its worst
    value 1 (σ is then 0 as well).
    """
    sigma = float(result.service_rate_frac)
    tt_s = float(result.boarded_travel_time_s)
    if int(result.boarded) == 0 or not math.isfinite(tt_s):
        return sigma, 1.0
    return sigma, min(tt_s / 3600.0, 1.0)


def terminal_reward(city: City, routes, *, alpha: float, mode: str = "fast", seed: int = 0,
                    reward: RewardConfig | None = None, sim_config=None):
    """Simulate `routes` and return (R_final, parts, SimulationResult).

    parts = {"psi", "omega", "sigma", "tau"}; Ψ and ω are computed from the routes (docs/model.md §4).
    """
    from transitnet.network.coverage import coverage_potential, overlap
    from transitnet.network.routes import RouteNetwork
    from transitnet.sim import evaluate

    reward = reward or RewardConfig()
    net = routes if isinstance(routes, RouteNetwork) else RouteNetwork(city, routes)
    kwargs = {} if sim_config is None else {"config": sim_config}
    res = evaluate(city, net, alpha=alpha, mode=mode, seed=seed, **kwargs)
    psi = coverage_potential(city, net)
    omega = overlap(city, net)
    sigma, tau = sigma_tau(res)
    value = reward.final(psi, sigma, tau, omega)
    return value, {"psi": psi, "omega": omega, "sigma": sigma, "tau": tau}, res
