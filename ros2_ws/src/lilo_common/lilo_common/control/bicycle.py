"""Kinematic bicycle model at the rear axle with first-order actuator lags (nuPlan's KinematicBicycleModel).

One explicit-Euler step: the commanded acceleration and steering rate first pass through the lags
(τ_a = 0.2 s, τ_δ = 0.05 s), then pose, speed and steering angle are integrated with the *pre-step* speed and
steering angle, lateral velocity is forced to zero, and the yaw rate is recomputed from the new state.
Compiled with numba: the controller is stepped 40 times per PDM planning step and once per simulator tick,
and numpy's per-call overhead on 15-element arrays would dominate the planner's budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from lilo_common.geometry import wrap_angle
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA, VehicleParameters

X, Y, H, VX, VY, AX, AY, STEER, STEER_RATE, YAW_RATE, YAW_ACCEL = (int(i) for i in S)


@dataclass(frozen=True, slots=True)
class BicycleParams:
    max_steering_angle: float = np.pi / 3
    accel_time_constant: float = 0.2
    steering_angle_time_constant: float = 0.05
    vehicle: VehicleParameters = PACIFICA

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.vehicle.wheel_base,
                self.max_steering_angle,
                self.accel_time_constant,
                self.steering_angle_time_constant,
            ]
        )


@numba.njit(cache=True)
def propagate_state(state, accel_cmd, steering_rate_cmd, dt, params, out):
    """Write into ``out`` (11,) the state (11,) advanced by ``dt`` under the tracker's ideal commands."""
    propagate_with_tan(state, accel_cmd, steering_rate_cmd, dt, params, out, math.tan(state[STEER]))


@numba.njit(cache=True)
def propagate_with_tan(state, accel_cmd, steering_rate_cmd, dt, params, out, tan_steer):
    """:func:`propagate_state` given tan of the state's steering angle; returns tan of the new one, which
    the state's yaw rate needs anyway: a rollout passes it on to the next step instead of computing it
    again (one of the step's five transcendental calls; the same value, so the same states)."""
    wheel_base, max_steer, tau_a, tau_d = params[0], params[1], params[2], params[3]
    accel, steer, v, heading = state[AX], state[STEER], state[VX], state[H]
    accel_new = accel + dt / (dt + tau_a) * (accel_cmd - accel)
    steer_filtered = steer + dt / (dt + tau_d) * (steer + dt * steering_rate_cmd - steer)
    steer_rate = (steer_filtered - steer) / dt
    out[X] = state[X] + dt * v * math.cos(heading)
    out[Y] = state[Y] + dt * v * math.sin(heading)
    h = heading + dt * v * tan_steer / wheel_base
    out[H] = wrap_angle(h)
    out[VX] = v + dt * accel_new
    out[VY] = 0.0
    out[AX] = accel_new
    out[AY] = 0.0
    out[STEER] = min(max(steer + dt * steer_rate, -max_steer), max_steer)
    out[STEER_RATE] = steer_rate
    tan_new = math.tan(out[STEER])
    yaw_rate = out[VX] * tan_new / wheel_base
    out[YAW_RATE] = yaw_rate
    out[YAW_ACCEL] = (yaw_rate - state[YAW_RATE]) / dt
    return tan_new
