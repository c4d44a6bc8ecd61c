"""Route-network rules (docs/model.md §3–§7, §14): routes, Ψ/ω, path choice, frequencies, fleet, static eval."""

from transitnet.network.coverage import (CoverageTracker, OverlapTracker, coverage_potential,
                                         overlap, transit_components)
from transitnet.network.frequencies import (FrequencyResult, SegmentLoads, bus_trips,
                                            cycle_times_s, fleet_size, headways_from_freq,
                                            max_load_frequencies, segment_loads,
                                            vehicles_per_route)
from transitnet.network.paths import PathPlans, leg_candidates, plan_paths
from transitnet.network.routes import Route, RouteNetwork, load_routes_json, save_routes_json
from transitnet.network.service import (DEFAULT_SERVICE, AlphaError, ScenarioError,
                                        ServiceSettings, SettingsError, validate_alpha)
from transitnet.network.static_eval import static_evaluate

__all__ = [
    "ServiceSettings", "DEFAULT_SERVICE", "SettingsError", "ScenarioError", "AlphaError",
    "validate_alpha",
    "Route", "RouteNetwork", "load_routes_json", "save_routes_json",
    "coverage_potential", "overlap", "transit_components", "CoverageTracker", "OverlapTracker",
    "PathPlans", "plan_paths", "leg_candidates",
    "SegmentLoads", "FrequencyResult", "segment_loads", "max_load_frequencies", "cycle_times_s",
    "vehicles_per_route", "fleet_size", "bus_trips", "headways_from_freq",
    "static_evaluate",
]
