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


def fit_reference_profiles(poses: np.ndarray, params: LQRParams = LQRParams()) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (B, T-1) of reference poses (B, T, 3) sampled every dt.

    The element-wise steps run compiled (:func:`_along_track`, :func:`_curvature_terms`, :func:`_profile`),
    the matrix products and the solve in numpy: the fit runs once per planning step (15 references) and once
    per simulator tick, and on these sizes numpy's per-call cost was most of it. The compiled steps do
    numpy's operations in its order, so the profiles are the same to the bit."""
    dt = params.discretization_time
    poses = np.asarray(poses, dtype=float)
    n = poses.shape[1] - 1
    if n < 3:
        raise ValueError(f'a reference needs at least 4 poses, got {poses.shape[1]}')
    heading = unwrap_angles(poses[:, :, 2])
    h0 = heading[:, :-1]
    along = _along_track(poses, np.cos(h0), np.sin(h0))
    x = along @ _velocity_solver(n, dt, params.jerk_penalty).T
    velocity = _profile(x, dt)

    L = _integration_matrix(n, dt)
    weighted, rhs = _curvature_terms(velocity, heading, L)
    AtA = L.T @ weighted
    AtA += _curvature_penalty(n, params.curvature_rate_penalty, params.initial_curvature_penalty)
    c = np.linalg.solve(AtA, (rhs @ L)[..., None])[..., 0]
    return velocity, _profile(c, dt)


@numba.njit(cache=True)
def _along_track(poses, cos_h, sin_h):
    """(B, T-1) displacement of each reference step along the heading at its start: Δx·cos h + Δy·sin h."""
    B, n = cos_h.shape
    out = np.empty((B, n))
    for b in range(B):
        for k in range(n):
            dx, dy = poses[b, k + 1, 0] - poses[b, k, 0], poses[b, k + 1, 1] - poses[b, k, 1]
            out[b, k] = dx * cos_h[b, k] + dy * sin_h[b, k]
    return out


@numba.njit(cache=True)
def _profile(solution, dt):
    """The profile (B, n) from a solution [x0, x'_0 .. x'_{n-2}]: the running sum of x0 and the rates · dt."""
    B, n = solution.shape
    out = np.empty((B, n))
    for b in range(B):
        acc = solution[b, 0]
        out[b, 0] = acc
        for k in range(1, n):
            acc = acc + solution[b, k] * dt
            out[b, k] = acc
    return out


@numba.njit(cache=True)
def _curvature_terms(velocity, heading, L):
    """The curvature fit's A = diag(v)·L as AᵀA's inner factor v²·L (B, n, n), and v·Δheading (B, n)."""
    B, n = velocity.shape
    weighted = np.empty((B, n, n))
    rhs = np.empty((B, n))
    for b in range(B):
        for i in range(n):
            w = velocity[b, i] * velocity[b, i]
            for j in range(n):
                weighted[b, i, j] = w * L[i, j]
            rhs[b, i] = velocity[b, i] * (heading[b, i + 1] - heading[b, i])
    return weighted, rhs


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
