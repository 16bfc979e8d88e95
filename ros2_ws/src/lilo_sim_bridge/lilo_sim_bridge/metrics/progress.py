"""``ego_progress_along_expert_route`` (weight 5; yaml score_progress_threshold 2 m) and
``ego_is_making_progress`` (multiplier; ratio >= 0.2).

The expert route is the chain of unique consecutive roadblocks the expert centre passes through, each with
the baseline of the lane object that entered it. Per frame, progress within the current roadblock is the
change of the projection on its baseline; on leaving it, the following roadblocks are searched for the pose
and the progress adds the rest of the old baseline, the offset into the new one and the skipped roadblocks
(0 when the pose lies in none). Ratio = 0 if the ego total < −2 m, else min(1, max(ego, 2) / max(expert, 2));
1 when the expert has no route at all.
"""

from __future__ import annotations

import numpy as np
import shapely

from lilo_sim_bridge.metrics.context import MetricContext, MetricResult
from lilo_sim_bridge.metrics.route import RouteBlock, roadblock_chain, simplified_route

NAME = 'ego_progress_along_expert_route'
MAKING_PROGRESS = 'ego_is_making_progress'
SCORE_PROGRESS_THRESHOLD_M = 2.0
MIN_PROGRESS_RATIO = 0.2


def _proj(block: RouteBlock, xy) -> float:
    return float(block.baseline.project(np.asarray(xy, dtype=float)[None])[0][0])


def per_frame_progress(chain: list[RouteBlock], xy: np.ndarray) -> np.ndarray:
    """The devkit's PerFrameProgressAlongRouteComputer over poses ``xy`` (N, 2).

    The containment and projection of every pose on every roadblock of the chain are computed up front
    (one vectorised call per roadblock); the frame loop then only follows the devkit's bookkeeping.
    """
    inside = np.stack([shapely.contains_xy(b.polygon, xy[:, 0], xy[:, 1]) for b in chain])  # (blocks, N)
    proj = np.stack([b.baseline.project(xy)[0] for b in chain])  # (blocks, N)
    cur = 0
    prev_dist = float(proj[cur, 0])
    progress = [0.0]
    for i in range(1, len(xy)):
        if inside[cur, i]:
            d = float(proj[cur, i])
            progress.append(d - prev_dist)
            prev_dist = d
            continue
        total, skipped_progress = 0.0, 0.0
        nxt, skipped = cur + 1, None
        while nxt < len(chain):
            if inside[nxt, i]:
                prev_block = chain[cur]
                rest = prev_block.baseline.length - prev_dist
                last = prev_block.baseline.xy[-1]
                cur = nxt
                d = float(proj[cur, i])
                total = rest + d - _proj(chain[cur], last) + skipped_progress
                prev_dist = d
                break
            if nxt + 1 >= len(chain):
                break
            start_point = chain[skipped].baseline.xy[-1] if skipped is not None else chain[cur].baseline.xy[-1]
            skipped = nxt
            nxt += 1
            skipped_progress += _proj(chain[skipped], chain[nxt].baseline.xy[0]) - _proj(chain[skipped], start_point)
        progress.append(float(total))
    return np.asarray(progress)


def progress_ratio(ego_total: float, expert_total: float, threshold: float = SCORE_PROGRESS_THRESHOLD_M) -> float:
    if ego_total < -threshold:
        return 0.0
    return float(min(1.0, max(ego_total, threshold) / max(expert_total, threshold)))


def ego_progress_along_expert_route(ctx: MetricContext, threshold: float = SCORE_PROGRESS_THRESHOLD_M) -> MetricResult:
    expert_xy = ctx.expert_center[:, :2]
    simplified = simplified_route(ctx.route_map.driven_route(expert_xy))
    if not simplified:
        return MetricResult(NAME, 1.0, {'expert_total_progress_along_route': 0.0, 'ratio': 1.0})
    chain = roadblock_chain(ctx.route_map, simplified)
    ego_total = float(np.sum(per_frame_progress(chain, ctx.center[:, :2])))
    expert_total = float(np.sum(per_frame_progress(chain, expert_xy)))
    ratio = progress_ratio(ego_total, expert_total, threshold)
    return MetricResult(
        NAME,
        ratio,
        {
            'expert_total_progress_along_route': expert_total,
            'ego_total_progress_along_route': ego_total,
            'ratio': ratio,
        },
    )


def ego_is_making_progress(progress: MetricResult, min_ratio: float = MIN_PROGRESS_RATIO) -> MetricResult:
    ratio = progress.score
    return MetricResult(MAKING_PROGRESS, 1.0 if ratio >= min_ratio else 0.0, {'ratio': ratio})
