"""Acceptance check of a simulated situation: the logged expert is a human who does not crash.

A draw is rejected (and the situation drawn again from the same random stream) when the expert's box
touches any other object, or when its motion does not show the scenario type (a high_lateral_acceleration
below the 2.6 m/s^2 it was drawn at, a stopping_with_lead without a stop, ...). Like nuPlan's experts, it
may speed a little, cut a corner, brake hard or pass close (its style, ``situations.EXPERT_STYLES``): such
draws are kept, so the expert loses points where nuPlan's does (comfort included).
"""

from __future__ import annotations

import numpy as np
import shapely

from lilo_common.geometry import box_polygons
from lilo_common.vehicle import PACIFICA
from lilo_scenarios.situations import Situation
from lilo_scenarios.traffic import Rollout

#: Frames the scenario loader reads: 2 s of history before iteration 0 (frame 50), then 15 s, at 10 Hz.
SCENARIO_FRAMES = slice(10, 351, 2)


def _signature(scenario_type: str, v: np.ndarray, lat: np.ndarray) -> str | None:
    """Why the expert's motion over the 15 s window does not show its type (None when it does)."""
    checks = {
        'high_lateral_acceleration': (np.abs(lat).max() >= 2.6, 'no lateral acceleration of 2.6 m/s^2'),
        'high_magnitude_speed': (v.mean() > 15.0, 'mean speed not above 15 m/s'),
        'low_magnitude_speed': (v.mean() < 5.0 and v.max() < 8.0, 'not a low-speed stretch'),
        'stationary_in_traffic': (np.median(v) < 0.5, 'not stationary most of the time'),
        'stopping_with_lead': (v.min() < 1.0 < v.max(), 'no stop behind the lead'),
        'waiting_for_pedestrian_to_cross': (v.min() < 1.0, 'no stop for the walkers'),
    }
    ok, why = checks.get(scenario_type, (True, ''))
    return None if ok else why


def expert_problems(sit: Situation, rollout: Rollout, ego_rows: np.ndarray) -> list[str]:
    problems = []
    window = ego_rows[50:351:2]
    why = _signature(sit.scenario_type, window[:, 4], window[:, 7])
    if why:
        problems.append(f'{sit.scenario_type}: {why}')
    frames = np.arange(rollout.pose.shape[1])[SCENARIO_FRAMES]
    pose = rollout.pose[0, frames]
    cx = pose[:, 0] + PACIFICA.rear_axle_to_center * np.cos(pose[:, 2])
    cy = pose[:, 1] + PACIFICA.rear_axle_to_center * np.sin(pose[:, 2])
    ego_boxes = box_polygons(cx, cy, pose[:, 2], PACIFICA.length, PACIFICA.width)
    others = []
    for i, veh in enumerate(sit.vehicles[1:], start=1):
        p = rollout.pose[i, frames]
        # as in the log: vehicles that reached the end of their path at the map edge are gone
        visible = np.full(len(frames), True) if veh.parked else rollout.s[i, frames] < veh.path.length - 0.5
        others.append((p[:, 0], p[:, 1], p[:, 2], veh.length, veh.width, visible))
    n = len(frames)
    for ped in sit.pedestrians:
        others.append(
            (ped.xy[frames, 0], ped.xy[frames, 1], ped.heading[frames], ped.size[0], ped.size[1], np.full(n, True))
        )
    for obj in sit.statics:
        others.append(
            (np.full(n, obj.x), np.full(n, obj.y), np.full(n, obj.heading), obj.length, obj.width, np.full(n, True))
        )
    for x, y, h, length, width, visible in others:
        close = visible & (np.hypot(x - cx, y - cy) < (length + PACIFICA.length) / 2 + 1.0)
        if close.any():
            boxes = box_polygons(x[close], y[close], h[close], length, width)
            if shapely.intersects(ego_boxes[close], boxes).any():
                problems.append('expert touches another object')
                break
    return problems
