"""``speed_limit_compliance`` (weight 4; yaml max_overspeed_value_threshold 2.23 m/s).

The limit on a lane is its own; on lane connector(s) it is the largest limit of all their incoming and
outgoing lanes (the connector's own column is not used). A step is skipped when any of those limits is
missing or 0. Over-speed = max(0, |v_rear| − limit). Score = 1 without violation, else
max(0, 1 − Σ over-speed · dt / (2.23 · T)). Statistics as the devkit's violation windows: COUNT, MAX/MIN of
each window's extremum, MEAN weighted by window duration.
"""

from __future__ import annotations

import numpy as np

from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'speed_limit_compliance'
MAX_OVERSPEED_MPS = 2.23


def speed_limit_at(ctx: MetricContext, objs: list[str]) -> float | None:
    edges = [ctx.route_map.edge(e) for e in objs]
    if not edges[0].is_connector:
        limits = [edges[0].speed_limit_mps]
    else:
        limits = [ctx.route_map.edge(o).speed_limit_mps for e in edges for o in (*e.outgoing_ids, *e.incoming_ids)]
    if not limits or not all(limits):
        return None
    return float(max(limits))


def overspeed(ctx: MetricContext) -> np.ndarray:
    out = np.zeros(len(ctx.time_us))
    cache: dict[tuple, float | None] = {}
    for i, objs in enumerate(ctx.driven_route):
        if not objs:
            continue
        key = tuple(objs)
        if key not in cache:
            cache[key] = speed_limit_at(ctx, objs)
        limit = cache[key]
        if limit is not None:
            out[i] = max(0.0, ctx.speed[i] - limit)
    return out


def violation_statistics(time_us: np.ndarray, depths: np.ndarray) -> dict:
    """The devkit's violation windows over a time series of over-speed values."""
    windows = []  # (start, end, depths)
    start = None
    for i, d in enumerate(depths):
        if d > 0:
            if start is None:
                start = i
        elif start is not None:
            windows.append((time_us[start], time_us[i], depths[start:i]))
            start = None
    if start is not None:
        windows.append((time_us[start], time_us[-1], depths[start:]))
    if not windows:
        return {'number_of_violations': 0}
    extrema = [float(np.max(w[2])) for w in windows]
    durations = np.array([float(w[1] - w[0]) for w in windows])
    means = np.array([float(np.mean(w[2])) for w in windows])
    mean = float(np.sum(means * durations) / durations.sum()) if durations.sum() > 0 else float(np.mean(means))
    return {
        'number_of_violations': len(windows),
        'max_violation': max(extrema),
        'min_violation': min(extrema),
        'mean_violation': mean,
    }


def speed_limit_score(time_us: np.ndarray, depths: np.ndarray, max_overspeed: float = MAX_OVERSPEED_MPS) -> float:
    if not np.any(depths > 0):
        return 1.0
    duration = (time_us[-1] - time_us[0]) * 1e-6
    if duration <= 0:
        return 1.0
    dt = float(np.mean(np.diff(time_us))) * 1e-6
    loss = float(np.sum(depths)) * dt / (max(max_overspeed, 1e-3) * duration)
    return float(max(0.0, 1.0 - loss))


def speed_limit_compliance(ctx: MetricContext, max_overspeed: float = MAX_OVERSPEED_MPS) -> MetricResult:
    depths = overspeed(ctx)
    stats = violation_statistics(ctx.time_us, depths)
    stats['overspeed'] = [round(float(d), 4) for d in depths]
    return MetricResult(NAME, speed_limit_score(ctx.time_us, depths, max_overspeed), stats)
