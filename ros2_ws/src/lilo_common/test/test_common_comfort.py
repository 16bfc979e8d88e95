"""Comfort signals and each of the six bounds, violated just beyond and kept just inside."""

import numpy as np
import pytest

from lilo_common.comfort import (
    DEVKIT_BOUNDS,
    SIGNALS,
    FilterSettings,
    comfort_signals,
    is_comfortable,
    phase_unwrap,
    within_bounds,
)
from lilo_common.state import StateIndex as S

DT = 0.1
T = 150


def states(ax=0.0, ay=0.0, heading=None, speed=5.0):
    s = np.zeros((T, S.size()))
    s[:, S.VELOCITY_X] = speed
    s[:, S.ACCELERATION_X] = ax
    s[:, S.ACCELERATION_Y] = ay
    if heading is not None:
        s[:, S.HEADING] = heading
    return s


def failing(s):
    ok = within_bounds(comfort_signals(s, DT))
    return sorted(name for name in SIGNALS if not ok[name])


def test_constant_cruise_is_comfortable():
    assert failing(states()) == []
    assert bool(is_comfortable(states(), DT))


@pytest.mark.parametrize('ax,expect', [(2.39, []), (2.41, ['lon_accel']), (-4.04, []), (-4.06, ['lon_accel'])])
def test_lon_accel_bounds(ax, expect):
    assert failing(states(ax=ax)) == expect


@pytest.mark.parametrize('ay,expect', [(4.88, []), (4.90, ['lat_accel']), (-4.90, ['lat_accel'])])
def test_lat_accel_bound(ay, expect):
    assert failing(states(ay=ay)) == expect


@pytest.mark.parametrize('name', SIGNALS)
def test_each_bound_is_strict(name):
    lo, hi = DEVKIT_BOUNDS.interval(name)
    for edge, inside in ((hi, hi - 1e-3), (lo, lo + 1e-3)):
        sig = {n: np.zeros(T) for n in SIGNALS}
        sig[name][40] = inside
        assert all(within_bounds(sig).values())
        sig[name][40] = edge
        ok = within_bounds(sig)
        assert [n for n in SIGNALS if not ok[n]] == [name]


def test_jerk_from_filtered_acceleration():
    t = np.arange(T) * DT
    # Longitudinal jerk 6 m/s^3 between accelerations inside the bounds: only lon_jerk fails.
    assert failing(states(ax=np.clip(-3.5 + 6.0 * (t - 1.0), -3.5, 2.0))) == ['lon_jerk']
    assert failing(states(ax=np.clip(-3.5 + 3.5 * (t - 1.0), -3.5, 2.0))) == []
    # Hard braking step to -9 m/s^2: the magnitude jerk fails too.
    brake = states(ax=np.where(t > 5.0, -9.0, 0.0))
    assert failing(brake) == ['jerk', 'lon_accel', 'lon_jerk']


def test_yaw_rate_and_yaw_accel_bounds():
    t = np.arange(T) * DT
    assert failing(states(heading=0.94 * t)) == []
    assert failing(states(heading=0.96 * t)) == ['yaw_rate']
    # Yaw acceleration 2 rad/s^2 for 0.4 s then constant rate: yaw_accel fails, yaw rate stays < 0.95.
    rate = np.clip(2.0 * (t - 5.0), 0.0, 0.8)
    heading = np.cumsum(rate) * DT
    assert failing(states(heading=heading)) == ['yaw_accel']


def test_heading_wrap_is_unwrapped():
    h = np.linspace(3.0, 3.4, T)
    wrapped = (h + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(phase_unwrap(wrapped), h, atol=1e-12)
    assert failing(states(heading=wrapped)) == []


def test_phase_unwrap_is_the_devkits_rounding_unwrap_to_the_bit():
    rng = np.random.default_rng(4)
    for shape in [(1,), (41,), (15, 41), (2, 3, 7)]:
        h = (np.cumsum(rng.normal(0.0, 2.0, shape), -1) + np.pi) % (2 * np.pi) - np.pi
        adjust = np.zeros_like(h)
        adjust[..., 1:] = np.cumsum(np.round(np.diff(h, axis=-1) / (2.0 * np.pi)), axis=-1)
        assert np.array_equal(phase_unwrap(h), h - 2.0 * np.pi * adjust)


def test_batched_and_custom_settings():
    batch = np.stack([states(), states(ax=3.0)])
    assert is_comfortable(batch, DT).tolist() == [True, False]
    short = FilterSettings(accel_window=3, jerk_window=3, yaw_rate_window=3, yaw_accel_window=5)
    assert comfort_signals(batch, DT, settings=short)['lon_jerk'].shape == (2, T)


def test_center_acceleration_includes_yaw_terms():
    s = states()
    s[:, S.ANGULAR_VELOCITY] = 1.0
    lon = comfort_signals(s, DT)['lon_accel']
    np.testing.assert_allclose(lon, 1.461, atol=1e-6)
