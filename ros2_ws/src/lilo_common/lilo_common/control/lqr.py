"""nuPlan's LQR trajectory tracker (lqr_tracker.yaml gains), with the reference fit batched.

Reference profiles: velocity and curvature are fitted to the reference *poses* by regularised least squares
(jerk penalty 1e-4, curvature-rate penalty 1e-2, initial-curvature regularisation 1e-10), as nuPlan's
``get_velocity_curvature_profiles_with_derivatives_from_poses`` does. Two observations make the fit cheap:
for the velocity problem AᵀA = LᵀL does not depend on the headings (cos² + sin² = 1), so its regularised
inverse is one cached matrix per trajectory length; the curvature problem, written in the curvatures
themselves instead of nuPlan's [κ0, κ'_0 ..] (the same minimiser), has a tridiagonal normal matrix, solved in
O(n) (:func:`_curvature_profile`) instead of a dense (n, n) LU per reference.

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
from lilo_common.geometry import unwrap_angles, wrap_angle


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


def fit_reference_profiles(poses: np.ndarray, params: LQRParams = LQRParams()) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (B, T-1) of reference poses (B, T, 3) sampled every dt.

    The velocity fit is a product with a cached solver matrix (numpy), the rest runs compiled
    (:func:`_along_track`, :func:`_profile`, :func:`_curvature_profile`): the fit runs once per planning
    step (15 references) and once per simulator tick, and on these sizes numpy's per-call cost and the dense
    solve were most of it. The velocities are nuPlan's formulation to the bit; the curvatures solve the same
    least-squares problem by another elimination, so they agree to rounding: about 1e-14 on smooth
    references, up to 1e-9 on noisy ones at standstill, where nuPlan's dense matrix is ill-conditioned."""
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
    curvature = _curvature_profile(
        velocity, heading, dt, params.curvature_rate_penalty, params.initial_curvature_penalty
    )
    return velocity, curvature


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
def _curvature_profile(velocity, heading, dt, rate_penalty, initial_penalty):
    """Curvatures κ (B, n) minimising Σ (dt·v_k·κ_k − Δh_k)² + λ0·κ_0² + λ·Σ ((κ_k − κ_{k−1}) / dt)².

    nuPlan solves this over [κ0, κ'_0 .. κ'_{n-2}] through the dense (LᵀWL + Q); in κ = L·c / dt the
    normal matrix is tridiagonal (diagonal dt²·v_k² plus the rate penalty of the one or two differences that
    touch k, off-diagonal −λ/dt²), symmetric positive definite, so Thomas elimination is stable."""
    B, n = velocity.shape
    p = rate_penalty / (dt * dt)
    out = np.empty((B, n))
    upper = np.empty(n)
    for b in range(B):
        # forward sweep on rows k: −p·κ_{k−1} + d_k·κ_k − p·κ_{k+1} = dt·v_k·Δh_k
        for k in range(n):
            v = velocity[b, k]
            d = dt * dt * v * v + (p if k == 0 or k == n - 1 else 2.0 * p)
            if k == 0:
                d += initial_penalty
            r = dt * v * (heading[b, k + 1] - heading[b, k])
            if k > 0:
                d -= p * upper[k - 1]
                r += p * out[b, k - 1]
            upper[k] = p / d
            out[b, k] = r / d
        for k in range(n - 2, -1, -1):
            out[b, k] += upper[k] * out[b, k + 1]
    return out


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
    z_psi = wrap_angle(state[H] - href)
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
    err_psi = wrap_angle(a11 * z_psi + a12 * z_d + g1)
    err_d = wrap_angle(z_d)
    steering_rate = -(q0 * b0 * err_e + q1 * b1 * err_psi + q2 * b2 * err_d) / (
        q0 * b0 * b0 + q1 * b1 * b1 + q2 * b2 * b2 + r_lat
    )
    return accel, steering_rate
