"""``driving_direction_compliance`` (multiplier {0, 0.5, 1}; yaml 2 m / 6 m over a 1 s horizon).

Per step, the progress along the baseline of the ego centre's first lane object while that object stays
the same (0 on the first step of an object, with no object, and — a devkit quirk — when the projection is
exactly 0). The movement over the last n+1 samples (n = 1 s / mean dt) is summed; the worst (most negative)
window decides: |min| < 2 m -> 1, < 6 m -> 0.5, else 0.
"""

from __future__ import annotations

import numpy as np

from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'driving_direction_compliance'
COMPLIANCE_THRESHOLD_M = 2.0
VIOLATION_THRESHOLD_M = 6.0
TIME_HORIZON_S = 1.0


def progress_along_baselines(ctx: MetricContext) -> np.ndarray:
    """The devkit's per-step progress along the current lane object's baseline."""
    route = ctx.driven_route
    xy = ctx.center[:, :2]
    first = [objs[0] if objs else None for objs in route]
    # One projection call per edge over all the steps it holds.
    dist = np.full(len(xy), np.nan)
    for edge_id in {e for e in first if e is not None}:
        idx = np.array([i for i, e in enumerate(first) if e == edge_id])
        dist[idx] = ctx.route_map.edge(edge_id).baseline.project(xy[idx])[0]
    progress = np.zeros(len(xy))
    prev_id = first[0]
    prev_dist = None
    for i, e in enumerate(first):
        if e is None:
            continue
        if prev_id is not None and e == prev_id:
            d = dist[i]
            progress[i] = d - prev_dist if (prev_dist is not None and d) else 0.0
            prev_dist = d
        else:
            prev_dist = None
            prev_id = e
    return progress


def driving_direction_compliance(
    ctx: MetricContext,
    compliance: float = COMPLIANCE_THRESHOLD_M,
    violation: float = VIOLATION_THRESHOLD_M,
    horizon_s: float = TIME_HORIZON_S,
) -> MetricResult:
    progress = progress_along_baselines(ctx)
    n = int(horizon_s * 1e6 / np.mean(np.diff(ctx.time_us)))
    c = np.concatenate([[0.0], np.cumsum(progress)])
    idx = np.arange(len(progress))
    windowed = c[idx + 1] - c[np.maximum(0, idx - n)]
    worst = abs(float(np.min(windowed)))
    score = 1.0 if worst < compliance else 0.5 if worst < violation else 0.0
    return MetricResult(NAME, score, {'min_progress_along_driving_direction_in_1s': -worst})
