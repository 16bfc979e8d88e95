"""``time_to_collision_within_bound`` (weight 5; yaml time_step_size 0.1 s, time_horizon 3.0 s, 0.95 s).

Per step (the devkit's ``compute_time_to_collision``):
- tracks collided at or before this step are dropped;
- kept: tracks ahead (centre within 30 deg of the ego heading); when the ego is not in common/connected
  lane objects or its rear axle is in an intersection, also tracks not behind (<= 150 deg);
- TTC = 0 at an at-fault collision step; inf without tracks or when the ego speed <= 5e-3 m/s;
- pre-filter: ego and track boxes elongated along their heading by the distance covered over the horizon;
- then for t in np.arange(0.1, 3.0, 0.1) both are moved at constant speed along their own heading
  (static objects do not move); the first overlap gives TTC = t.
Score 1 when TTC > 0.95 s at every step (strict), else 0. Vectorised over (time offsets x tracks).
"""

from __future__ import annotations

import numpy as np

from lilo_common.collision import boxes_overlap, is_ahead, is_behind
from lilo_common.geometry import box_corners
from lilo_sim_bridge.metrics.collisions import Collision
from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'time_to_collision_within_bound'
TIME_STEP_S = 0.1
TIME_HORIZON_S = 3.0
LEAST_MIN_TTC_S = 0.95
STOPPED_SPEED = 5e-3


def time_to_collision(
    ctx: MetricContext,
    collisions: list[Collision],
    time_step: float = TIME_STEP_S,
    horizon: float = TIME_HORIZON_S,
    stopped_speed: float = STOPPED_SPEED,
) -> np.ndarray:
    """(N,) TTC per history step (inf where none is found).

    Vectorised over every (step, track) pair of the history at once: the observations are flattened, the
    filters and the elongated-box pre-filter run on all pairs, and the constant-velocity projection runs on
    the surviving pairs x the 29 time offsets. The TTC of a step is the earliest hit over its tracks, which
    is what the devkit's loop (time outer, tracks inner) returns.
    """
    n = len(ctx.time_us)
    ttc = np.full(n, np.inf)
    first_collision = {}
    at_fault = np.zeros(n, dtype=bool)
    for c in collisions:
        first_collision.setdefault(c.track_token, c.step)
        at_fault[c.step] |= c.at_fault
    ttc[at_fault] = 0.0
    counts = np.array([len(o) for o in ctx.observations])
    if counts.sum() == 0:
        return ttc
    step = np.repeat(np.arange(n), counts)
    obs = [o for o in ctx.observations if len(o)]
    pose = np.concatenate([o.pose for o in obs])
    size = np.concatenate([o.size for o in obs])
    speed = np.concatenate([np.where(o.is_agent, o.speed, 0.0) for o in obs])
    tokens = [t for o in obs for t in o.track_tokens]
    # Tracks collided at or before the step are dropped.
    collided = np.array([first_collision.get(t, n) for t in tokens]) <= step
    relaxed = ~ctx.in_common_route | ctx.in_intersection
    ahead = is_ahead(ctx.rear_pose[step], pose[:, :2])
    not_behind = ~is_behind(ctx.rear_pose[step], pose[:, :2])
    keep = ~collided & ~at_fault[step] & (ctx.speed[step] > stopped_speed) & (ahead | (relaxed[step] & not_behind))
    if not keep.any():
        return ttc
    step, pose, size, speed = step[keep], pose[keep], size[keep], speed[keep]
    offsets = np.arange(time_step, horizon, time_step)
    k = offsets / time_step  # 1, 2, ... as the devkit accumulates
    n_steps = horizon / time_step
    heading = ctx.center[:, 2]
    e_d = np.stack([np.cos(heading), np.sin(heading)], -1) * (ctx.speed * time_step)[:, None]  # (N, 2)
    e_long = box_corners(
        ctx.center[:, 0] + n_steps / 2 * e_d[:, 0],
        ctx.center[:, 1] + n_steps / 2 * e_d[:, 1],
        heading,
        ctx.vehicle.length + np.hypot(e_d[:, 0], e_d[:, 1]) * n_steps,
        ctx.vehicle.width,
    )
    t_d = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1) * (speed * time_step)[:, None]  # (P, 2)
    t_long = box_corners(
        pose[:, 0] + n_steps / 2 * t_d[:, 0],
        pose[:, 1] + n_steps / 2 * t_d[:, 1],
        pose[:, 2],
        size[:, 0] + np.hypot(t_d[:, 0], t_d[:, 1]) * n_steps,
        size[:, 1],
    )
    relevant = boxes_overlap(e_long[step], t_long)
    if not relevant.any():
        return ttc
    step, pose, size, t_d = step[relevant], pose[relevant], size[relevant], t_d[relevant]
    tr_c = box_corners(pose[:, 0], pose[:, 1], pose[:, 2], size[:, 0], size[:, 1])  # (R, 4, 2)
    shift = k[None, :, None, None]  # (1, K, 1, 1)
    ego_moved = ctx.corners[step][:, None] + shift * e_d[step][:, None, None, :]  # (R, K, 4, 2)
    tr_moved = tr_c[:, None] + shift * t_d[:, None, None, :]
    hit = boxes_overlap(ego_moved, tr_moved)  # (R, K)
    first = np.where(hit.any(axis=1), offsets[np.argmax(hit, axis=1)], np.inf)
    per_step = np.full(n, np.inf)
    np.minimum.at(per_step, step, first)
    return np.where(at_fault, 0.0, per_step)


def time_to_collision_within_bound(
    ctx: MetricContext, collisions: list[Collision], least_min_ttc: float = LEAST_MIN_TTC_S, **kwargs
) -> MetricResult:
    ttc = time_to_collision(ctx, collisions, **kwargs)
    ok = bool(np.all(ttc > least_min_ttc))
    return MetricResult(NAME, 1.0 if ok else 0.0, {'min_time_to_collision': float(np.min(ttc))})
