"""The two-stage controller against nuPlan's formulation written out the slow way, and its closed-loop behavior."""

import numpy as np
import pytest

from lilo_common.control import (
    BicycleParams,
    LQRParams,
    fit_reference_profiles,
    lqr_commands,
    propagate_state,
    simulate_tracking,
)
from lilo_common.geometry import normalize_angle
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA

DT = 0.1


def _poses_from_speed_and_curvature(v, kappa, dt=DT):
    x = y = h = 0.0
    out = [(x, y, h)]
    for vk, kk in zip(v, kappa):
        x, y, h = x + vk * dt * np.cos(h), y + vk * dt * np.sin(h), h + vk * kk * dt
        out.append((x, y, h))
    return np.array(out)


def _nuplan_fit(poses, p=LQRParams()):
    """nuPlan's least-squares problems with the explicit heading-dependent matrices and pinv."""
    dt = p.discretization_time
    d = np.diff(poses[:, :2], axis=0)
    heading = np.unwrap(poses[:, 2])
    n = len(d)
    A = np.zeros((2 * n, n))
    for k, h in enumerate(heading[:-1]):
        A[2 * k : 2 * k + 2, 0] = [np.cos(h) * dt, np.sin(h) * dt]
        if k:
            A[2 * k : 2 * k + 2, 1 : k + 1] = np.array([[np.cos(h) * dt**2], [np.sin(h) * dt**2]])
    band = -np.eye(n - 2, n - 1) + np.eye(n - 2, n - 1, k=1)
    R = np.hstack([np.zeros((n - 2, 1)), band])
    x = np.linalg.pinv(A.T @ A + p.jerk_penalty * R.T @ R) @ A.T @ d.reshape(-1)
    v = np.cumsum(np.concatenate([[x[0]], x[1:] * dt]))
    Ak = np.tril(np.ones((n, n)))
    Ak[:, 0] = v * dt
    for k in range(1, n):
        Ak[k, 1:] *= v[k] * dt**2
    Q = p.curvature_rate_penalty * np.eye(n)
    Q[0, 0] = p.initial_curvature_penalty
    c = np.linalg.pinv(Ak.T @ Ak + Q) @ Ak.T @ np.diff(heading)
    return v, np.cumsum(np.concatenate([[c[0]], c[1:] * dt]))


def _nuplan_lateral(z0, v_profile, kappa, p=LQRParams(), wheel_base=PACIFICA.wheel_base):
    """nuPlan's lateral LQR with its loop of 3×3 affine steps."""
    dt = p.discretization_time
    A, B, g = np.eye(3), np.zeros((3, 1)), np.zeros(3)
    inp = np.array([[0.0], [0.0], [dt]])
    for v, k in zip(v_profile, kappa):
        step = np.eye(3)
        step[0, 1] = v * dt
        step[1, 2] = v * dt / wheel_base
        A, B, g = step @ A, step @ B + inp, step @ g + np.array([0.0, -v * k * dt, 0.0])
    err = A @ z0 + g
    err[1:] = normalize_angle(err[1:])
    Q, R = np.diag(p.q_lateral), np.array([[p.r_lateral]])
    return float(-(np.linalg.inv(B.T @ Q @ B + R) @ B.T @ Q @ err)[0])


def test_profile_fit_matches_nuplan_least_squares():
    rng = np.random.default_rng(0)
    v = np.clip(6 + np.cumsum(rng.normal(0, 0.2, 60)), 0, None)
    kappa = 0.02 * np.sin(np.linspace(0, 3, 60))
    poses = _poses_from_speed_and_curvature(v, kappa)
    poses[:, 2] = normalize_angle(poses[:, 2] + 2.0)  # wrapped headings must be unwrapped
    poses[:, :2] = poses[:, :2] @ np.array([[np.cos(2.0), np.sin(2.0)], [-np.sin(2.0), np.cos(2.0)]])
    vel, curv = fit_reference_profiles(poses[None])
    v_ref, c_ref = _nuplan_fit(poses)
    np.testing.assert_allclose(vel[0], v_ref, atol=1e-6)
    np.testing.assert_allclose(curv[0], c_ref, atol=1e-5)


def test_closed_form_lateral_lqr_matches_loop():
    rng = np.random.default_rng(1)
    params = LQRParams().as_array()
    for _ in range(5):
        state = np.zeros((1, S.size()))
        state[0, [S.X, S.Y, S.HEADING, S.VELOCITY_X, S.STEERING_ANGLE]] = [0.3, -0.4, 0.1, rng.uniform(1, 12), 0.05]
        kappa = rng.normal(0, 0.03, (1, 10))
        v_ref = state[0, S.VELOCITY_X] + 1.0
        accel, rate = lqr_commands(state[0], np.zeros(3), v_ref, kappa[0], params, PACIFICA.wheel_base)
        v_prof = state[0, S.VELOCITY_X] + np.arange(10) * DT * accel
        # reference pose at the origin: lateral error = −dx·sin(0) + dy·cos(0) = −0.4, heading error 0.1
        expected = _nuplan_lateral(np.array([-0.4, 0.1, 0.05]), v_prof, kappa[0])
        assert rate == pytest.approx(expected, rel=1e-9, abs=1e-12)
        # longitudinal one-step LQR: u = -(qB)/(qB² + r)·(v0 − v_ref), B = 1 s
        assert accel == pytest.approx(10.0 / 11.0 * (v_ref - state[0, S.VELOCITY_X]))


def test_stopping_controller_below_stopping_velocity():
    state = np.zeros((1, S.size()))
    state[0, S.VELOCITY_X] = 0.1
    accel, rate = lqr_commands(state[0], np.zeros(3), 0.0, np.zeros(10), LQRParams().as_array(), PACIFICA.wheel_base)
    assert accel == pytest.approx(-0.05) and rate == 0.0


def test_bicycle_step_by_hand():
    s = np.zeros(S.size())
    s[[S.VELOCITY_X, S.STEERING_ANGLE, S.ACCELERATION_X]] = [10.0, 0.1, 0.0]
    out = np.zeros(S.size())
    propagate_state(s, 1.0, 0.5, 0.1, BicycleParams().as_array(), out)
    accel = 0.1 / 0.3 * 1.0
    steer = 0.1 + 0.1 / 0.15 * (0.05)
    assert out[S.X] == pytest.approx(1.0)
    assert out[S.HEADING] == pytest.approx(0.1 * 10 * np.tan(0.1) / PACIFICA.wheel_base)
    assert out[S.VELOCITY_X] == pytest.approx(10 + 0.1 * accel)
    assert out[S.ACCELERATION_X] == pytest.approx(accel)
    assert out[S.STEERING_ANGLE] == pytest.approx(steer)
    assert out[S.VELOCITY_Y] == 0.0


def test_tracks_straight_and_converges_to_offset_path():
    t = np.arange(81) * DT
    poses = np.stack([8 * t, np.full_like(t, 1.0), np.zeros_like(t)], -1)[None]
    state = np.zeros((1, S.size()))
    state[0, S.VELOCITY_X] = 8.0
    out = simulate_tracking(state, poses, 60)
    assert abs(out[0, -1, S.Y] - 1.0) < 0.1  # lateral error of 1 m removed
    assert abs(out[0, -1, S.VELOCITY_X] - 8.0) < 0.2
    assert np.all(np.abs(out[0, :, S.STEERING_ANGLE]) <= np.pi / 3)


def test_batch_equals_individual_rollouts():
    t = np.arange(41) * DT
    refs = np.stack([np.stack([v * t, 0.05 * v * t**2, 0.1 * v * t], -1) for v in (2.0, 6.0, 11.0)])
    states = np.zeros((3, S.size()))
    states[:, S.VELOCITY_X] = [1.0, 6.0, 12.0]
    batch = simulate_tracking(states, refs, 40)
    for i in range(3):
        np.testing.assert_allclose(batch[i], simulate_tracking(states[i : i + 1], refs[i : i + 1], 40)[0])
