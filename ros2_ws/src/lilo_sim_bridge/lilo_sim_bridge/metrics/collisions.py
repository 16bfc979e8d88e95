"""``no_ego_at_fault_collisions`` (multiplier {0, 0.5, 1}).

Each track collides at most once (its first overlapping step); later steps ignore it. Collisions are
classified by :mod:`lilo_common.collision`; a lateral one is at fault when the ego is not in common or
connected lane objects at that step. Overlap is the oriented-box test of :func:`boxes_overlap` (shapely's
``intersects`` on two rectangles, touching included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lilo_common.collision import (
    MAX_AT_FAULT,
    at_fault_collision_score,
    boxes_overlap,
    classify_collisions,
    collision_delta_v,
    collision_group,
    is_at_fault,
)
from lilo_common.geometry import box_corners
from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'no_ego_at_fault_collisions'


@dataclass(frozen=True)
class Collision:
    step: int
    track_token: str
    agent_type: int
    collision_type: int
    delta_v: float
    at_fault: bool


def find_collisions(ctx: MetricContext) -> list[Collision]:
    """Every first collision of a track, in time order, classified.

    The overlap test runs once on all (step, track) pairs of the history; only the steps with an overlap
    go through the per-step first-collision bookkeeping and the classification.
    """
    counts = np.array([len(o) for o in ctx.observations])
    if counts.sum() == 0:
        return []
    step = np.repeat(np.arange(len(counts)), counts)
    pose = np.concatenate([o.pose for o in ctx.observations if len(o)])
    size = np.concatenate([o.size for o in ctx.observations if len(o)])
    corners = box_corners(pose[:, 0], pose[:, 1], pose[:, 2], size[:, 0], size[:, 1])  # every frame at once
    overlap = boxes_overlap(ctx.corners[step], corners)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    collided: set[str] = set()
    out: list[Collision] = []
    in_common = ctx.in_common_route
    for i in np.unique(step[overlap]):
        obs = ctx.observations[i]
        hits = [j for j in np.flatnonzero(overlap[offsets[i] : offsets[i + 1]]) if obs.track_tokens[j] not in collided]
        if not hits:
            continue
        sub = obs.select(np.array(hits))
        types = classify_collisions(
            ctx.rear_pose[i], ctx.speed[i], ctx.corners[i], sub.pose[:, :2], sub.speed, sub.is_agent, sub.corners()
        )
        dv = collision_delta_v(ctx.speed[i], ctx.rear_pose[i, 2], sub.speed, sub.pose[:, 2], sub.is_agent)
        fault = is_at_fault(types, in_common[i])
        for k in range(len(sub)):
            collided.add(sub.track_tokens[k])
            out.append(
                Collision(int(i), sub.track_tokens[k], int(sub.types[k]), int(types[k]), float(dv[k]), bool(fault[k]))
            )
    return out


def no_ego_at_fault_collisions(
    ctx: MetricContext, collisions: list[Collision], max_at_fault: dict[str, int] = MAX_AT_FAULT
) -> MetricResult:
    counts = {g: 0 for g in max_at_fault}
    energies: dict[str, list[float]] = {g: [] for g in max_at_fault}
    for c in collisions:
        if c.at_fault:
            g = collision_group(c.agent_type)
            counts[g] += 1
            energies[g].append(c.delta_v)
    stats = {
        'number_of_all_at_fault_collisions': sum(counts.values()),
        **{f'number_of_at_fault_collisions_with_{g}': n for g, n in counts.items()},
        **{f'max_collision_energy_with_{g}': max(e) for g, e in energies.items() if e},
        'collision_types': [c.collision_type for c in collisions],
    }
    return MetricResult(NAME, at_fault_collision_score(counts, max_at_fault), stats)
