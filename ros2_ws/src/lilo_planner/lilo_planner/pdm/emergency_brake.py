"""PDM-Closed's emergency brake (tuplan_garage ``utils/pdm_emergency_brake.py``).

If the best proposal has an at-fault collision within ``th`` (``ttc_brake_time``, 2 s) and the ego is at most
``emergency_brake_speed`` (5 m/s) fast, the output is replaced by a straight line along the current heading
from the ego centre at a "correcting velocity" (upstream's formula, kept as is: for v > 0.2 m/s it is
1.1·(v + clip(−10·v, −4.05, 2.4)), which is negative for 0.2 < v < 4.05 m/s, so the poses lie behind the
ego and the tracker brakes hard), with all velocities 0.
"""

from __future__ import annotations

import numpy as np

from lilo_common.state import EgoState
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA, VehicleParameters

MAX_LONG_ACCEL = 2.40
MIN_LONG_ACCEL = -4.05


def should_brake(time_to_collision_s: float, ego_speed: float, threshold_s: float, max_speed: float) -> bool:
    return bool(time_to_collision_s <= threshold_s and ego_speed <= max_speed)


def correcting_velocity(ego: EgoState, vehicle: VehicleParameters = PACIFICA) -> float:
    v = ego.vx
    a = ego.ax + vehicle.rear_axle_to_center * (ego.yaw_rate**2 + ego.yaw_accel)
    if v > 0.2:
        return 1.1 * (v + float(np.clip(-10.0 * v, MIN_LONG_ACCEL, MAX_LONG_ACCEL)))
    return float(np.clip(4.0 * (0.0 - v) - a, MIN_LONG_ACCEL, MAX_LONG_ACCEL))


def brake_trajectory(
    ego: EgoState, num_poses: int = 80, dt: float = 0.1, vehicle: VehicleParameters = PACIFICA
) -> np.ndarray:
    """(num_poses + 1, 11) rear-axle states of the braking line (the centre line shifted to the rear axle)."""
    speed = correcting_velocity(ego, vehicle)
    t = np.arange(num_poses + 1) * dt
    out = np.zeros((num_poses + 1, S.size()))
    out[:, S.X] = ego.x + speed * t * np.cos(ego.heading)
    out[:, S.Y] = ego.y + speed * t * np.sin(ego.heading)
    out[:, S.HEADING] = ego.heading
    return out
