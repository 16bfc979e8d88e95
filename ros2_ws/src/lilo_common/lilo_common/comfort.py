"""nuPlan's six comfort signals and bounds (``ego_is_comfortable``), vectorised over batches of trajectories.

Shared by the CLS-NR metric (devkit filter settings, :data:`DEVKIT_FILTER`) and PDM-Closed's scorer (which
passes its own :class:`FilterSettings`). Signals, as the devkit's ``state_extractors.py`` computes them:

- ``lon_accel``: centre acceleration x, Savitzky–Golay smoothed (window min(8, T), order 2), 8 decimals;
  the devkit's centre acceleration is the rear-axle one plus d·(ω² + α) on x only (``dynamic_car_state.py``,
  d = rear axle to centre), y unchanged;
- ``lat_accel``: centre acceleration y, smoothed the same way;
- ``jerk``: d/dt of the smoothed rear-axle acceleration magnitude (SG derivative, window min(15, T), order 2);
- ``lon_jerk``: d/dt of the smoothed ``lon_accel`` (same settings);
- ``yaw_rate``: d/dt of the phase-unwrapped rear-axle heading (SG, window min(5, T) — the devkit's
  ``window_length=15`` argument is never passed on — order 2);
- ``yaw_accel``: second derivative of the same heading (window min(5, T), order 3).

A trajectory is comfortable when every signal lies strictly inside its bounds at every step.
The even window 8 is what the devkit passes; SciPy accepts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.signal import savgol_filter

from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA, VehicleParameters

SIGNALS = ('lon_accel', 'lat_accel', 'jerk', 'lon_jerk', 'yaw_rate', 'yaw_accel')


@dataclass(frozen=True)
class ComfortBounds:
    """The devkit's yaml bounds (``ego_*_statistics.yaml``); all checks are strict."""

    min_lon_accel: float = -4.05
    max_lon_accel: float = 2.40
    max_abs_lat_accel: float = 4.89
    max_abs_jerk: float = 8.37
    max_abs_lon_jerk: float = 4.13
    max_abs_yaw_rate: float = 0.95
    max_abs_yaw_accel: float = 1.93

    def interval(self, signal: str) -> tuple[float, float]:
        """(min, max) open interval of one signal."""
        if signal == 'lon_accel':
            return self.min_lon_accel, self.max_lon_accel
        bound = {
            'lat_accel': self.max_abs_lat_accel,
            'jerk': self.max_abs_jerk,
            'lon_jerk': self.max_abs_lon_jerk,
            'yaw_rate': self.max_abs_yaw_rate,
            'yaw_accel': self.max_abs_yaw_accel,
        }[signal]
        return -bound, bound


@dataclass(frozen=True)
class FilterSettings:
    """Savitzky–Golay windows and polynomial orders of each signal."""

    accel_window: int = 8
    accel_order: int = 2
    jerk_window: int = 15
    jerk_order: int = 2
    yaw_rate_window: int = 5
    yaw_rate_order: int = 2
    yaw_accel_window: int = 5
    yaw_accel_order: int = 3
    decimals: int | None = 8


DEVKIT_BOUNDS = ComfortBounds()
DEVKIT_FILTER = FilterSettings()


def phase_unwrap(headings: np.ndarray) -> np.ndarray:
    """The devkit's unwrap along the last axis: successive differences brought into [-pi, pi] by rounding.

    h − 2π·Σ round(Δh / 2π), compiled (PDM-Closed unwraps 15 proposals a step): the same operations in the
    same order as the numpy it replaced (tested), so the same values."""
    headings = np.asarray(headings, dtype=float)
    if headings.ndim == 0 or headings.shape[-1] == 0:
        return headings.copy()
    flat = np.ascontiguousarray(headings).reshape(-1, headings.shape[-1])
    return _phase_unwrap(flat).reshape(headings.shape)


@numba.njit(cache=True)
def _phase_unwrap(h):
    out = np.empty_like(h)
    two_pi = 2.0 * np.pi
    for r in range(h.shape[0]):
        out[r, 0] = h[r, 0] - two_pi * 0.0
        adjust = 0.0
        for t in range(1, h.shape[1]):
            step = np.rint((h[r, t] - h[r, t - 1]) / two_pi)
            adjust = step if t == 1 else adjust + step
            out[r, t] = h[r, t] - two_pi * adjust
    return out


def _savgol(y: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """SG filter along the last axis with window min(window, T). Too short a series to fit the polynomial
    (the devkit raises there) gives the input for smoothing and zeros for derivatives."""
    window = min(window, y.shape[-1])
    if window <= order:
        return y.copy() if deriv == 0 else np.zeros_like(y)
    return savgol_filter(y, window_length=window, polyorder=order, deriv=deriv, delta=delta, axis=-1)


def _round(x: np.ndarray, decimals: int | None) -> np.ndarray:
    return x if decimals is None else np.round(x, decimals)


def comfort_signals(
    states, dt: float, vehicle: VehicleParameters = PACIFICA, settings: FilterSettings = DEVKIT_FILTER
) -> dict[str, np.ndarray]:
    """The six signals of ``states`` (..., T, 11) (StateIndex layout, rear axle) sampled every ``dt`` s.

    Returns name -> (..., T) arrays.
    """
    states = np.asarray(states, dtype=float)
    d = vehicle.rear_axle_to_center
    ax, ay = states[..., S.ACCELERATION_X], states[..., S.ACCELERATION_Y]
    omega, alpha = states[..., S.ANGULAR_VELOCITY], states[..., S.ANGULAR_ACCELERATION]
    f = settings

    def smooth(a):
        return _round(_savgol(a, f.accel_window, f.accel_order), f.decimals)

    def derivative(a, window, order, deriv=1):
        return _round(_savgol(a, window, order, deriv=deriv, delta=dt), f.decimals)

    lon = smooth(ax + d * (omega**2 + alpha))
    lat = smooth(ay)
    magnitude = smooth(np.hypot(ax, ay))
    heading = phase_unwrap(states[..., S.HEADING])
    return {
        'lon_accel': lon,
        'lat_accel': lat,
        'jerk': derivative(magnitude, f.jerk_window, f.jerk_order),
        'lon_jerk': derivative(lon, f.jerk_window, f.jerk_order),
        'yaw_rate': derivative(heading, f.yaw_rate_window, f.yaw_rate_order),
        'yaw_accel': derivative(heading, f.yaw_accel_window, f.yaw_accel_order, deriv=2),
    }


def within_bounds(signals: dict[str, np.ndarray], bounds: ComfortBounds = DEVKIT_BOUNDS) -> dict[str, np.ndarray]:
    """Per signal, whether it stays strictly inside its bounds at every step: name -> (...,) bool."""
    out = {}
    for name in SIGNALS:
        lo, hi = bounds.interval(name)
        v = signals[name]
        out[name] = np.all((v > lo) & (v < hi), axis=-1)
    return out


def is_comfortable(
    states,
    dt: float,
    vehicle: VehicleParameters = PACIFICA,
    settings: FilterSettings = DEVKIT_FILTER,
    bounds: ComfortBounds = DEVKIT_BOUNDS,
) -> np.ndarray:
    """(...,) bool: all six signals within bounds over the whole trajectory."""
    ok = within_bounds(comfort_signals(states, dt, vehicle, settings), bounds)
    return np.logical_and.reduce([ok[name] for name in SIGNALS])
