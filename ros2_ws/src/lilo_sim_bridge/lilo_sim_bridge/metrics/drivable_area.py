"""``drivable_area_compliance`` (multiplier {0, 1}; yaml max_violation_threshold 0.3 m).

A footprint corner is outside when no lane/connector holds it and it is not in the drivable-area union.
An outside corner is "far" unless it is within 0.3 m of the polygons of the ego centre's lane objects, and,
failing that, when its distance to the nearest drivable-area polygon is >= 0.3 m (or there is none).
"""

from __future__ import annotations

import numpy as np
import shapely

from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'drivable_area_compliance'
MAX_VIOLATION_M = 0.3


def drivable_area_compliance(ctx: MetricContext, max_violation: float = MAX_VIOLATION_M) -> MetricResult:
    corners = ctx.corners.reshape(-1, 2)
    in_da = np.asarray(ctx.map_api.is_in_layer(corners, 'drivable_area'), dtype=bool).reshape(-1, 4)
    no_edge = np.array([[not objs for objs in step] for step in ctx.corners_route], dtype=bool).reshape(-1, 4)
    outside = no_edge & ~in_da
    far = False
    steps_outside = np.flatnonzero(outside.any(axis=1))
    for i in steps_outside:
        pts = ctx.corners[i][outside[i]]
        rescued = np.zeros(len(pts), dtype=bool)
        center_objs = ctx.driven_route[i]
        if center_objs:
            polys = [ctx.route_map.edge(e).polygon for e in center_objs]
            d = np.min([shapely.distance(p, shapely.points(pts)) for p in polys], axis=0)
            rescued = d < max_violation
        if (~rescued).any():
            d_da = np.asarray(ctx.map_api.distance_to_layer(pts[~rescued], 'drivable_area'), dtype=float)
            if np.any(~np.isfinite(d_da) | (d_da >= max_violation)):
                far = True
                break
    corners_ok = ~outside.any(axis=1)
    return MetricResult(
        NAME,
        0.0 if far else 1.0,
        {'corners_in_drivable_area': bool(corners_ok.all()), 'steps_with_corner_outside': int((~corners_ok).sum())},
    )
