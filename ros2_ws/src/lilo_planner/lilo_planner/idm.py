"""The Intelligent Driver Model law, vectorised — the one implementation shared by the IDM baseline planner
and PDM-Closed's proposal unroll.

    s*  = s0 + v·T + v·(v − v_lead) / (2·√(a·b))
    a_c = a·[1 − (v/v0)^δ − (s*/s)²],  clipped to [−b, a]

nuPlan's IDM planner uses δ = 4 and PDM-Closed hard-codes δ = 10. Both omit the textbook's max(0, ·) around
the dynamic part of s* (so a faster lead shrinks the desired gap below s0); ``nonnegative_dynamic_gap=True``
selects the textbook form of DESIGN.md instead.
"""

from __future__ import annotations

import numpy as np


def idm_acceleration(
    v,
    v_lead,
    gap,
    target_velocity,
    *,
    min_gap,
    headway_time,
    accel_max,
    decel_max,
    exponent=4.0,
    nonnegative_dynamic_gap=False,
):
    """IDM acceleration for speeds ``v`` behind a lead at ``gap`` metres moving at ``v_lead``.

    ``gap`` is the bumper-to-bumper distance; it is floored at ``min_gap`` as in nuPlan and PDM-Closed.
    All arguments broadcast; ``target_velocity`` must be positive.
    """
    v = np.asarray(v, dtype=float)
    dynamic = v * headway_time + v * (v - v_lead) / (2.0 * np.sqrt(accel_max * decel_max))
    if nonnegative_dynamic_gap:
        dynamic = np.maximum(dynamic, 0.0)
    s_star = min_gap + dynamic
    s = np.maximum(np.asarray(gap, dtype=float), min_gap)
    free = np.power(np.maximum(v, 0.0) / np.asarray(target_velocity, dtype=float), exponent)
    accel = accel_max * (1.0 - free - (s_star / s) ** 2)
    return np.clip(accel, -decel_max, accel_max)
