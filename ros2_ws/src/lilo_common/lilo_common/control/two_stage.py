"""Closed-loop rollout of the two-stage controller along fixed references (nuPlan's two_stage_controller)."""

from __future__ import annotations

import math

import numba
import numpy as np

from lilo_common.control.bicycle import STEER, BicycleParams, propagate_with_tan
from lilo_common.control.lqr import LQRParams, fit_reference_profiles, lqr_commands


@numba.njit(cache=True)
def _rollout(states, poses, velocity, curvature, num_steps, lqr, bicycle, out):
    batch, horizon, dt = states.shape[0], int(lqr[7]), lqr[6]
    last_pose, last = poses.shape[1] - 1, velocity.shape[1] - 1
    kappa = np.empty(horizon)
    for b in range(batch):
        out[b, 0] = states[b]
        tan_steer = math.tan(states[b, STEER])
        for k in range(num_steps):
            for j in range(horizon):
                kappa[j] = curvature[b, min(k + j, last)]
            accel, rate = lqr_commands(
                out[b, k], poses[b, min(k, last_pose)], velocity[b, min(k + horizon, last)], kappa, lqr, bicycle[0]
            )
            tan_steer = propagate_with_tan(out[b, k], accel, rate, dt, bicycle, out[b, k + 1], tan_steer)


def simulate_tracking(
    initial_states: np.ndarray,
    reference_poses: np.ndarray,
    num_steps: int,
    lqr: LQRParams = LQRParams(),
    bicycle: BicycleParams = BicycleParams(),
) -> np.ndarray:
    """Roll B ego states (B, 11) along reference poses (B, T, 3) sampled every dt from the current time.

    The profiles are fitted once (as PDM-Closed's batch tracker does per planning step); at step k the
    tracker compares the state with reference pose k, tracks the fitted speed at min(k + horizon, T − 2) and
    the curvatures k .. k + horizon − 1 (clamped at the end). Returns (B, num_steps + 1, 11), index 0 being
    the initial states. With ``num_steps=1`` this is exactly one tick of nuPlan's closed-loop controller.
    """
    states = np.ascontiguousarray(initial_states, dtype=float)
    poses = np.ascontiguousarray(reference_poses, dtype=float)
    velocity, curvature = fit_reference_profiles(poses, lqr)
    out = np.empty((states.shape[0], num_steps + 1, states.shape[1]))
    _rollout(states, poses, velocity, curvature, int(num_steps), lqr.as_array(), bicycle.as_array(), out)
    return out
