"""PDM-Closed's scorer on the simulated proposals (tuplan_garage ``scoring/pdm_scorer.py``), vectorised.

score = Π(no at-fault collision, drivable area, driving direction) × (5·progress + 5·TTC + 2·comfort) / 12,
argmax with ties to the first index. The Python loops of upstream over time steps, hits and polygons become
array operations:

* ego areas from :class:`DrivableAreaIndex` (a polygon-set raster of lane, lane-connector and carpark
  polygons built once per scenario): MULTIPLE_LANES, NON_DRIVABLE_AREA, ONCOMING_TRAFFIC as upstream;
* collisions and TTC: upstream keeps, per proposal, a list of tokens to ignore after a first harmless hit,
  so only a token's *first* hit (in time order; for TTC in (t, Δ) order) decides whether it is an
  infraction. That first hit is found by a compiled kernel (:func:`lilo_planner.pdm.kernels.first_hits`:
  centre-distance broad phase, separating axes) and classified with :mod:`lilo_common.collision`;
* comfort: PDM's own Savitzky–Golay windows (rear-axle acceleration, window = horizon for the acceleration
  checks, 8 then horizon for the jerks, 5 for the yaw signals) against nuPlan's bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_filter

from lilo_common.collision import classify_collisions, is_ahead, is_at_fault, is_behind
from lilo_common.comfort import DEVKIT_BOUNDS, SIGNALS, phase_unwrap
from lilo_common.geometry import rotated_box_corners
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA, VehicleParameters
from lilo_planner.pdm.kernels import area_flags, comfort_within, first_hits, first_ttc_hits, worst_run_distance
from lilo_planner.pdm.observation import PDMObservation, map_index
from lilo_planner.pdm.raster import PolygonSetRaster

WEIGHTS = {'progress': 5.0, 'ttc': 5.0, 'comfort': 2.0}
TTC_STEPS = np.arange(0, 10, 3)  # 0, 0.3, 0.6, 0.9 s ahead
STOPPED_SPEED = 5e-3
PROGRESS_DISTANCE_THRESHOLD = 0.1
DRIVING_DIRECTION_COMPLIANCE = 2.0
DRIVING_DIRECTION_VIOLATION = 6.0
STATIC_COLLISION_SCORE = 0.5
_COMFORT_BOUNDS = np.array([DEVKIT_BOUNDS.interval(name) for name in SIGNALS])  # (6, 2) open intervals


class DrivableAreaIndex:
    """Drivable polygons (lanes, connectors, carparks) and intersections, rasterised for point look-ups."""

    def __init__(self, polygons, tokens, route_lane_ids, intersections, bounds, resolution: float = 0.2):
        self.tokens = list(tokens)
        self.raster = PolygonSetRaster(polygons, bounds, resolution)
        on_route = np.array([t in route_lane_ids for t in self.tokens], dtype=bool)
        self.set_on_route = self.raster.set_flags(on_route)
        self.intersections = PolygonSetRaster(intersections, bounds, resolution)
        self.bounds = bounds

    def covers(self, xy_bounds) -> bool:
        return self.raster.contains(xy_bounds)

    def ego_areas(self, corners: np.ndarray, centers: np.ndarray):
        """MULTIPLE_LANES, NON_DRIVABLE_AREA, ONCOMING_TRAFFIC flags (...,) of boxes (..., 4, 2)."""
        shape = centers.shape[:-1]
        corner_sets = self.raster.set_index(corners).reshape(-1, 4)
        center_sets = self.raster.set_index(centers).reshape(-1)
        flags = area_flags(corner_sets, center_sets, self.raster.set_members, self.set_on_route)
        return tuple(f.reshape(shape) for f in flags)

    def in_intersection(self, xy) -> np.ndarray:
        return self.intersections.set_index(xy) != 0


@dataclass
class ScoreResult:
    scores: np.ndarray
    best: int
    collision_time_idx: np.ndarray  # (P,) first at-fault collision step, inf if none
    ttc_time_idx: np.ndarray
    multiplicative: dict[str, np.ndarray]
    weighted: dict[str, np.ndarray]
    progress_raw: np.ndarray


class PDMScorer:
    def __init__(self, area: DrivableAreaIndex, dt: float = 0.1, vehicle: VehicleParameters = PACIFICA):
        self.area, self.dt, self.vehicle = area, dt, vehicle
        self._ego_reach = 0.5 * float(np.hypot(vehicle.length, vehicle.width))  # broad phase of the hit tests

    def score(self, states: np.ndarray, observation: PDMObservation, centerline) -> ScoreResult:
        """``centerline``: anything with ``project(points) -> (arc length, lateral)`` (the progress path)."""
        P, T, _ = states.shape
        v = self.vehicle
        heading = states[..., S.HEADING]
        cos_h, sin_h = np.cos(heading), np.sin(heading)
        cx = states[..., S.X] + v.rear_axle_to_center * cos_h
        cy = states[..., S.Y] + v.rear_axle_to_center * sin_h
        corners = rotated_box_corners(cx, cy, cos_h, sin_h, v.length, v.width)  # (P, T, 4, 2)
        centers = np.stack([cx, cy], -1)
        multiple, non_drivable, oncoming = self.area.ego_areas(corners, centers)
        lane_fault = multiple | non_drivable
        speeds = np.hypot(states[..., S.VELOCITY_X], states[..., S.VELOCITY_Y])
        velocity = np.stack([cos_h, sin_h], -1) * speeds[..., None]  # (P, T, 2)

        no_collision, collision_t = self._collisions(states, corners, speeds, lane_fault, observation)
        ttc, ttc_t = self._ttc(states, corners, velocity, speeds, lane_fault, observation)
        drivable = np.where(non_drivable.any(1), 0.0, 1.0)
        direction = self._driving_direction(centers, oncoming)
        comfort = pdm_comfort(states, self.dt).astype(float)

        multi = no_collision * drivable * direction
        s_ends = centerline.project(np.concatenate([centers[:, 0], centers[:, -1]]))[0]
        raw = np.maximum(s_ends[P:] - s_ends[:P], 0.0)
        progress = raw * multi
        if progress.max() > PROGRESS_DISTANCE_THRESHOLD:
            progress = progress / progress.max()
        else:
            progress = np.where(multi == 0.0, 0.0, 1.0)
        weighted = WEIGHTS['progress'] * progress + WEIGHTS['ttc'] * ttc + WEIGHTS['comfort'] * comfort
        scores = multi * weighted / sum(WEIGHTS.values())
        return ScoreResult(
            scores,
            int(np.argmax(scores)),
            collision_t,
            ttc_t,
            {'no_at_fault_collision': no_collision, 'drivable_area': drivable, 'driving_direction': direction},
            {'progress': progress, 'ttc': ttc, 'comfort': comfort},
            raw,
        )

    # -- collisions -------------------------------------------------------------------------------------
    def _first_hits(self, ego_corners, map_idx, valid, obs: PDMObservation):
        """(p, t, n) of each (proposal, token)'s first hit, red lights and collided tokens skipped."""
        active = obs.active_mask() & ~obs.is_red_light
        if not active.any():
            return (np.zeros(0, dtype=np.int64),) * 3
        first = first_hits(
            np.ascontiguousarray(ego_corners),
            self._ego_reach,
            obs.corners,
            obs.centers,
            obs.radius,
            map_idx,
            np.ascontiguousarray(valid),
            active,
        )
        p, n = np.nonzero(first >= 0)
        return p, first[p, n], n

    def _collisions(self, states, corners, speeds, lane_fault, obs):
        P, T = states.shape[:2]
        score = np.ones(P)
        when = np.full(P, np.inf)
        map_idx = _map_steps(T, (0,), obs.sample_res, obs.num_maps)
        p, t, n = self._first_hits(corners, map_idx, np.ones((P, T), dtype=bool), obs)
        if len(p) == 0:
            return score, when
        m = map_idx[t]
        kinds = classify_collisions(
            states[p, t, :3],
            speeds[p, t],
            corners[p, t],
            obs.centers[m, n],
            obs.speeds[n],
            obs.is_agent[n],
            obs.corners[m, n],
        )
        fault = is_at_fault(kinds, ~lane_fault[p, t])
        value = np.where(obs.is_agent[n], 0.0, STATIC_COLLISION_SCORE)
        np.minimum.at(score, p[fault], value[fault])
        np.minimum.at(when, p[fault], t[fault].astype(float))
        return score, when

    def _ttc(self, states, corners, velocity, speeds, lane_fault, obs):
        P, T = states.shape[:2]
        score = np.ones(P)
        when = np.full(P, np.inf)
        K = len(TTC_STEPS)
        map_idx = _map_steps(T, tuple(TTC_STEPS), obs.sample_res, obs.num_maps)
        active = obs.active_mask() & ~obs.is_red_light
        if not active.any():
            return score, when
        first = first_ttc_hits(
            corners,
            velocity,
            TTC_STEPS * self.dt,
            self._ego_reach,
            obs.corners,
            obs.centers,
            obs.radius,
            map_idx,
            speeds >= STOPPED_SPEED,
            active,
        )
        p, n = np.nonzero(first >= 0)
        if len(p) == 0:
            return score, when
        q = first[p, n]
        t = q // K
        rear_axle = states[p, t, :3]
        track = obs.centers[map_idx[q], n]
        infraction = is_ahead(rear_axle, track) | (
            (lane_fault[p, t] | self.area.in_intersection(rear_axle[:, :2])) & ~is_behind(rear_axle, track)
        )
        score[p[infraction]] = 0.0
        np.minimum.at(when, p[infraction], t[infraction].astype(float))
        return score, when

    @staticmethod
    def _driving_direction(centers, oncoming) -> np.ndarray:
        worst = worst_run_distance(centers, oncoming)  # the longest stretch driven against the traffic
        return np.where(
            worst < DRIVING_DIRECTION_COMPLIANCE, 1.0, np.where(worst < DRIVING_DIRECTION_VIOLATION, 0.5, 0.0)
        )


@lru_cache(maxsize=16)
def _map_steps(T: int, ahead: tuple[int, ...], sample_res: int, num_maps: int) -> np.ndarray:
    """Forecast map (T * K,) of candidate box t * K + k, step t projected ``ahead[k]`` steps on; the same
    for every planning step, so built once (read-only)."""
    out = map_index((np.arange(T)[:, None] + np.array(ahead)[None, :]).ravel(), sample_res, num_maps)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=64)
def _savgol_operator(T: int, window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    """(T, T) matrix A with savgol_filter(y) == y @ A.T (the filter is linear, edges included)."""
    window = min(window, T)
    return savgol_filter(np.eye(T), window_length=window, polyorder=order, deriv=deriv, delta=delta, axis=0).T


@lru_cache(maxsize=16)
def _comfort_operators(T: int, dt: float) -> tuple[np.ndarray, ...]:
    """pdm_comfort's filters: smoothing over the horizon, over 8 steps, the horizon's first derivative, and
    the two yaw derivatives (window 5) side by side."""

    def op(window, order=2, deriv=0):
        return _savgol_operator(T, window, order, deriv, dt)

    return op(T), op(8), op(T, deriv=1), np.concatenate([op(5, deriv=1), op(5, order=3, deriv=2)], 1)


def pdm_comfort(states: np.ndarray, dt: float) -> np.ndarray:
    """(P,) PDM's comfort check of simulated states (P, T, 11) (``pdm_comfort_metrics.ego_is_comfortable``).

    Signals that share a filter go through one matrix product (row blocks of P, or column blocks of T for
    the yaw pair): three products a step instead of six, each row's values those of its own product; the
    last rounding and the bounds are one compiled pass (:func:`~lilo_planner.pdm.kernels.comfort_within`)."""
    T = states.shape[1]
    smooth_horizon, smooth_8, derive_horizon, derive_yaw = _comfort_operators(T, dt)
    ax, ay = states[..., S.ACCELERATION_X], states[..., S.ACCELERATION_Y]
    heading = phase_unwrap(states[..., S.HEADING])
    accel = np.concatenate([ax, ay]) @ smooth_horizon
    jerks = np.round(np.concatenate([np.hypot(ax, ay), ax]) @ smooth_8, 8) @ derive_horizon
    return comfort_within(accel, jerks, heading @ derive_yaw, _COMFORT_BOUNDS)
