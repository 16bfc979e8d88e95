"""Pedestrian walk model: walk a polyline at a preferred speed, with a start time and hesitation pauses.

Speed changes are smooth (bounded acceleration); a hesitating walker stops for a while at chosen points of
the walk (typically the curb, or halfway across). Walkers are scripted: they do not react to the
vehicles, which must yield to them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lilo_common.geometry import Polyline
from lilo_scenarios.traffic import DT, Pedestrian


@dataclass(slots=True)
class Walk:
    points: np.ndarray  # (K, 2) waypoints
    speed: float = 1.3  # m/s preferred
    start_s: float = 0.0  # initial arc length along the walk
    start_time: float = 0.0  # standing until then
    pauses: list[tuple[float, float]] = field(default_factory=list)  # (arc length, seconds)
    accel: float = 0.8


def walk(spec: Walk, num_frames: int) -> Pedestrian:
    line = Polyline(spec.points)
    s = spec.start_s
    v = 0.0
    pauses = sorted(spec.pauses)
    pause_until = -1.0
    ss = np.zeros(num_frames)
    vv = np.zeros(num_frames)
    for k in range(num_frames):
        t = k * DT
        ss[k], vv[k] = s, v
        target = spec.speed if t >= spec.start_time and s < line.length - 0.05 else 0.0
        if pauses and s >= pauses[0][0] - v * v / (2 * spec.accel) and pause_until < 0:
            pause_until = t + pauses[0][1]
        if pause_until >= 0:
            if t < pause_until:
                target = 0.0
            else:
                pauses.pop(0)
                pause_until = -1.0
        v = float(np.clip(target, v - spec.accel * DT, v + spec.accel * DT))
        s = min(s + v * DT, line.length)
    states = line.interpolate(ss)
    return Pedestrian(states[:, :2], states[:, 2], vv)
