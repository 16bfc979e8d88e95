"""nuPlan's LQR trajectory tracker (lqr_tracker.yaml gains), with the reference fit batched.

Reference profiles: velocity and curvature are fitted to the reference *poses* by regularised least squares
(jerk penalty 1e-4, curvature-rate penalty 1e-2, initial-curvature regularisation 1e-10), as nuPlan's
``get_velocity_curvature_profiles_with_derivatives_from_poses`` does. Two observations make the fit cheap:
for the velocity problem AᵀA = LᵀL does not depend on the headings (cos² + sin² = 1), so its regularised
inverse is one cached matrix per trajectory length; for the curvature problem A = diag(v)·L with the same
lower-triangular L, so one batched solve remains.

Control (:func:`lqr_commands`, compiled): a one-step longitudinal LQR holding the acceleration over the 1 s
horizon; a one-step lateral LQR on the error state [lateral error, heading error, steering angle] rolled
through the linearised dynamics for 10 steps (nuPlan's loop of 3×3 affine steps, done on scalars); below
0.2 m/s (reference and current speed) a proportional stopping controller instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from lilo_common.control.bicycle import STEER, VX, H, X, Y
from lilo_common.geometry import unwrap_angles


@dataclass(frozen=True, slots=True)
class LQRParams:
    q_longitudinal: float = 10.0
    r_longitudinal: float = 1.0
    q_lateral: tuple[float, float, float] = (1.0, 10.0, 0.0)
    r_lateral: float = 1.0
    discretization_time: float = 0.1
    tracking_horizon: int = 10
    jerk_penalty: float = 1e-4
    curvature_rate_penalty: float = 1e-2
    stopping_proportional_gain: float = 0.5
    stopping_velocity: float = 0.2
    initial_curvature_penalty: float = 1e-10

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.q_longitudinal,
                self.r_longitudinal,
                *self.q_lateral,
                self.r_lateral,
                self.discretization_time,
                self.tracking_horizon,
                self.stopping_proportional_gain,
                self.stopping_velocity,
            ]
        )


@lru_cache(maxsize=32)
def _integration_matrix(n: int, dt: float) -> np.ndarray:
    """L (n, n): row k maps [x0, x'_0 .. x'_{n-2}] to dt·x_k = dt·(x0 + dt·Σ_{j<k} x'_j)."""
    L = np.tril(np.full((n, n), dt * dt))
    L[:, 0] = dt
    return L


@lru_cache(maxsize=32)
def _velocity_solver(n: int, dt: float, jerk_penalty: float) -> np.ndarray:
    """(LᵀL + λ·RᵀR)⁻¹·Lᵀ for the velocity fit; R differences consecutive accelerations."""
    L = _integration_matrix(n, dt)
    m = n - 1
    band = -np.eye(m - 1, m) + np.eye(m - 1, m, k=1)
    R = np.hstack([np.zeros((m - 1, 1)), band])
    return np.linalg.pinv(L.T @ L + jerk_penalty * R.T @ R) @ L.T


@lru_cache(maxsize=32)
def _curvature_penalty(n: int, rate_penalty: float, initial_penalty: float) -> np.ndarray:
    """Q (n, n) of the curvature fit: the curvature-rate penalty on the diagonal, the initial curvature's first."""
    Q = rate_penalty * np.eye(n)
    Q[0, 0] = initial_penalty
    Q.flags.writeable = False
    return Q


def _profile(initial: np.ndarray, derivatives: np.ndarray, dt: float) -> np.ndarray:
    return np.cumsum(np.concatenate([initial[:, None], derivatives * dt], axis=1), axis=1)


def fit_reference_profiles(poses: np.ndarray, params: LQRParams = LQRParams()) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (B, T-1) of reference poses (B, T, 3) sampled every dt."""
    dt = params.discretization_time
    poses = np.asarray(poses, dtype=float)
    n = poses.shape[1] - 1
    if n < 3:
        raise ValueError(f'a reference needs at least 4 poses, got {poses.shape[1]}')
    d_xy = np.diff(poses[:, :, :2], axis=1)
    heading = unwrap_angles(poses[:, :, 2])
    h0 = heading[:, :-1]
    along = d_xy[..., 0] * np.cos(h0) + d_xy[..., 1] * np.sin(h0)
    x = along @ _velocity_solver(n, dt, params.jerk_penalty).T
    velocity = _profile(x[:, 0], x[:, 1:], dt)

    L = _integration_matrix(n, dt)
    Q = _curvature_penalty(n, params.curvature_rate_penalty, params.initial_curvature_penalty)
    AtA = L.T @ ((velocity**2)[:, :, None] * L) + Q
    Aty = (velocity * np.diff(heading, axis=1)) @ L
    c = np.linalg.solve(AtA, Aty[..., None])[..., 0]
    curvature = _profile(c[:, 0], c[:, 1:], dt)
    return velocity, curvature


@numba.njit(cache=True)
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def lqr_commands(state, ref_pose, v_ref, kappa, params, wheel_base):
    """(acceleration, steering rate) for one state (11,) tracking ``ref_pose`` (3,) now, the fitted speed
    ``v_ref`` one horizon ahead and the fitted curvatures ``kappa`` (horizon,) over it."""
    q_lon, r_lon, q0, q1, q2, r_lat = params[0], params[1], params[2], params[3], params[4], params[5]
    dt, horizon, stop_gain, stop_v = params[6], int(params[7]), params[8], params[9]
    v0 = state[VX]
    if v_ref <= stop_v and v0 <= stop_v:
        return -stop_gain * (v0 - v_ref), 0.0
    b_lon = horizon * dt
    accel = -(q_lon * b_lon) / (q_lon * b_lon * b_lon + r_lon) * (v0 - v_ref)

    dx, dy, href = state[X] - ref_pose[0], state[Y] - ref_pose[1], ref_pose[2]
    z_e = -dx * math.sin(href) + dy * math.cos(href)
    z_psi = _wrap(state[H] - href)
    z_d = state[STEER]
    # z_N = A·z_0 + B·u + g, accumulated step by step: A_k = [[1, v dt, 0], [0, 1, v dt / L], [0, 0, 1]]
    a00, a01, a02, a11, a12 = 1.0, 0.0, 0.0, 1.0, 0.0
    b0, b1, b2 = 0.0, 0.0, 0.0
    g0, g1 = 0.0, 0.0
    for k in range(horizon):
        v = v0 + k * dt * accel
        e_gain, psi_gain = v * dt, v * dt / wheel_base
        a01, a02 = a01 + e_gain * a11, a02 + e_gain * a12
        a12 = a12 + psi_gain
        b0, b1 = b0 + e_gain * b1, b1 + psi_gain * b2
        b2 = b2 + dt
        g0, g1 = g0 + e_gain * g1, g1 - v * kappa[k] * dt
    err_e = a00 * z_e + a01 * z_psi + a02 * z_d + g0
    err_psi = _wrap(a11 * z_psi + a12 * z_d + g1)
    err_d = _wrap(z_d)
    steering_rate = -(q0 * b0 * err_e + q1 * b1 * err_psi + q2 * b2 * err_d) / (
        q0 * b0 * b0 + q1 * b1 * b1 + q2 * b2 * b2 + r_lat
    )
    return accel, steering_rate
