"""Computes every CLS-NR metric of one simulation history, in the devkit's dependency order."""

from __future__ import annotations

import numpy as np

from lilo_sim_bridge.metrics.aggregate import scenario_score
from lilo_sim_bridge.metrics.collisions import find_collisions, no_ego_at_fault_collisions
from lilo_sim_bridge.metrics.comfort_metric import ego_is_comfortable
from lilo_sim_bridge.metrics.context import MetricContext, states_to_array
from lilo_sim_bridge.metrics.drivable_area import drivable_area_compliance
from lilo_sim_bridge.metrics.driving_direction import driving_direction_compliance
from lilo_sim_bridge.metrics.progress import ego_is_making_progress, ego_progress_along_expert_route
from lilo_sim_bridge.metrics.speed_limit import speed_limit_compliance
from lilo_sim_bridge.metrics.ttc import time_to_collision_within_bound

METRIC_NAMES = (
    'no_ego_at_fault_collisions',
    'drivable_area_compliance',
    'ego_is_making_progress',
    'driving_direction_compliance',
    'ego_progress_along_expert_route',
    'time_to_collision_within_bound',
    'speed_limit_compliance',
    'ego_is_comfortable',
)


def context_for(history, scenario) -> MetricContext:
    _, expert = states_to_array(scenario.expert_trajectory)
    map_api = history.map_api if history.map_api is not None else scenario.map_api
    return MetricContext(history.time_us, history.ego_states, history.observations, map_api, expert, history.vehicle)


def compute_metrics(history, scenario) -> dict:
    """{'scores': name -> score, 'statistics': name -> dict, 'score': CLS-NR scenario score [0, 1]}."""
    ctx = context_for(history, scenario)
    collisions = find_collisions(ctx)
    progress = ego_progress_along_expert_route(ctx)
    results = [
        no_ego_at_fault_collisions(ctx, collisions),
        drivable_area_compliance(ctx),
        ego_is_making_progress(progress),
        driving_direction_compliance(ctx),
        progress,
        time_to_collision_within_bound(ctx, collisions),
        speed_limit_compliance(ctx),
        ego_is_comfortable(ctx),
    ]
    scores = {r.name: r.score for r in results}
    stats = {r.name: _jsonable(r.statistics) for r in results}
    stats['ego_lane_change'] = {'steps_not_in_common_or_connected_lanes': int((~ctx.in_common_route).sum())}
    return {'scores': scores, 'statistics': stats, 'score': scenario_score(scores)}


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else (None if np.isnan(v) else ('inf' if v > 0 else '-inf'))
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
