"""PDM-Closed's proposals: lateral paths × IDM policies, unrolled with the lead object from the forecasts.

Follows tuplan_garage ``proposal/pdm_generator.py`` and ``batch_idm_policy.py``, vectorised over all
proposals at once (the only loop is over time steps):

* paths: the centerline and its parallel offsets (positive = left); proposal ``i`` uses path
  ``i // F`` and speed-limit fraction ``i % F`` (F = number of fractions);
* initial state: progress = projection of the rear axle on the path, v = rear-axle longitudinal speed;
* every ``lead_update_rate`` (2) steps the lead object is searched among the forecast boxes that touch the
  driving corridor (the path from the ego's initial progress to + v_max · 8 s, ± half the ego width) and lie
  ahead of the proposal's progress at t − 1; the nearest by box-to-box distance gives
  ``x_lead = x + distance`` and ``v_lead = |v|·cos(Δheading)`` (0 for static objects and red lights); with
  nothing ahead, ``x_lead`` = path length and ``l_rear`` = half the ego length upstream (the front bumper
  then stops ~0.5 m past the path end), the rear-axle-to-front length here (it stops s0 before it);
  with ``route_end_always`` (``pdm_closed_lookahead``) the acceleration is also capped by the IDM's towards
  the standing path end when an object leads, so the ego does not follow a car at speed up to a route end;
* IDM step with exponent 10 (the law of :func:`lilo_planner.idm.idm_acceleration`), explicit Euler
  (x += dt·v, then v += dt·a). The time loop runs compiled (:mod:`lilo_planner.pdm.kernels`).

Quirk switches (:class:`UnrollQuirks`, all ``True`` reproduces upstream): the all-zero lead slot at t = 1,
the lead buffer shared across a path's proposals, speeds allowed to go negative, the free-road stop point.

Geometry is done in the centerline's Frenet frame: objects are projected once per planning step (all forecast
maps together) onto the centerline resampled at 0.5 m (a compiled search finds the nearest sample, the adjacent
segments refine it); a lateral path with offset ``o`` then covers ``|d − o| <= w/2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lilo_common.geometry import Polyline, normalize_angle
from lilo_common.vehicle import PACIFICA, VehicleParameters
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.pdm.kernels import corridor_boxes, frenet_boxes, interp_paths, nearest_points, unroll
from lilo_planner.pdm.observation import PDMObservation

IDM_EXPONENT = 10.0
LEAD_UPDATE_RATE = 2
CORRIDOR_TIME_S = 8.0
FRENET_SPACING = 0.5
_BIG = 1.0e7


@dataclass(frozen=True)
class UnrollQuirks:
    first_step_zero_lead: bool = False  # A.3 (a): the t = 1 lead slot is all zeros (brake at −b)
    shared_lead_buffer: bool = False  # A.3 (b): unset lead fields carry over between proposals
    negative_speed: bool = False  # no v >= 0 clamp in the IDM
    half_length_path_end: bool = False  # free road: stop with the rear axle half a car length before the
    #                                      path end, so the front bumper ends past it (fixed: the front stops
    #                                      min_gap before the end of the route)


class StackedPaths:
    """L paths with batched arc-length interpolation (one ``searchsorted`` over all rows)."""

    def __init__(self, centerline: Polyline, offsets):
        self.centerline = centerline
        self.offsets = np.asarray(offsets, dtype=float)
        paths = [centerline if o == 0.0 else centerline.offset(float(o)) for o in self.offsets]
        n = max(len(p.s) for p in paths)
        L = len(paths)
        self.s = np.empty((L, n))
        self.values = np.empty((L, n, 4))  # x, y, unwrapped heading, centerline arc length
        self.lengths = np.array([p.length for p in paths])
        self.num_points = np.zeros(L, dtype=np.int64)
        for l, p in enumerate(paths):
            if len(p.s) == len(centerline.s):
                s_center = centerline.s
            else:  # points were dropped by the offset: project them
                s_center = np.maximum.accumulate(centerline.project(p.xy)[0])
            k = len(p.s)
            self.num_points[l] = k
            self.s[l, :k], self.s[l, k:] = p.s, p.s[-1] + 1e-9 * np.arange(1, n - k + 1)
            vals = np.column_stack([p.xy, p.heading, s_center])
            self.values[l, :k], self.values[l, k:] = vals, vals[-1]
        self._flat_s = (self.s + _BIG * np.arange(L)[:, None]).ravel()
        self._flat_v = self.values.reshape(L * n, 4)
        self._n = n

    def __len__(self) -> int:
        return len(self.offsets)

    def _interp(self, rows: np.ndarray, s: np.ndarray) -> np.ndarray:
        flat_rows = np.empty(s.shape, dtype=np.int64)
        flat_rows[...] = rows  # broadcast (np.broadcast_to costs more than the copy here)
        flat_rows = flat_rows.reshape(-1)
        out = interp_paths(flat_rows, s.reshape(-1), self._flat_s, self._flat_v, self.lengths, self._n, _BIG)
        return out.reshape(s.shape + (4,))

    def poses(self, rows, s) -> np.ndarray:
        """(..., 3) poses x, y, heading in [-π, π) of path ``rows`` at progress ``s`` (broadcast)."""
        v = self._interp(np.asarray(rows), np.asarray(s, dtype=float))
        out = v[..., :3].copy()
        out[..., 2] = normalize_angle(out[..., 2])
        return out

    def centerline_s(self, rows, s) -> np.ndarray:
        """Centerline arc length of the point at progress ``s`` of path ``rows``."""
        return self._interp(np.asarray(rows), np.asarray(s, dtype=float))[..., 3]


class CenterlineWindow:
    """A stretch of the centerline for cheap projections (``Polyline.project`` costs points × segments, and
    a 30-roadblock centerline has thousands of segments). Arc lengths are those of the whole centerline."""

    def __init__(self, centerline: Polyline, s_lo: float, s_hi: float):
        n = len(centerline.s)
        i0 = max(int(np.searchsorted(centerline.s, s_lo)) - 1, 0)
        i1 = min(int(np.searchsorted(centerline.s, s_hi)) + 1, n)
        if i1 - i0 < 2:
            i0, i1 = max(0, n - 2), n
        self.line = centerline.piece(i0, i1)
        self.offset = float(centerline.s[i0])
        self.end = float(centerline.s[i1 - 1])

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        s, lateral = self.line.project(points)
        return s + self.offset, lateral


def locate_on_centerline(
    centerline: Polyline, xy, previous_s: float | None, reach: float = 60.0
) -> tuple[float, float]:
    """(arc length, lateral offset) of ``xy``'s projection, searched near ``previous_s`` first (the ego
    moves < 3 m a step); the whole centerline is searched when that fails."""
    point = np.asarray(xy, dtype=float)[None]
    if previous_s is not None:
        window = CenterlineWindow(centerline, previous_s - reach, previous_s + reach)
        s, lateral = window.project(point)
        inside = window.offset < s[0] < window.end or s[0] in (0.0, centerline.length)
        if inside and abs(lateral[0]) < 5.0:
            return float(s[0]), float(lateral[0])
    s, lateral = centerline.project(point)
    return float(s[0]), float(lateral[0])


class FrenetObjects:
    """The forecast boxes of one planning step in the centerline frame, restricted to the corridor."""

    def __init__(self, paths: StackedPaths, observation: PDMObservation, s_lo: float, s_hi: float):
        cl = paths.centerline
        s_grid = np.arange(max(0.0, s_lo - 5.0), min(cl.length, s_hi + 5.0) + FRENET_SPACING, FRENET_SPACING)
        s_grid = np.clip(s_grid, 0.0, cl.length)
        pts = cl.interpolate_xy(s_grid)
        self.s_grid = s_grid
        centers = observation.centers  # (M, N, 2)
        M, N = centers.shape[:2]
        self.shape = (M, N)
        if N == 0 or len(s_grid) < 2:
            self.s = np.zeros((M, N))
            self.d_lo = self.d_hi = self.s_min = self.s_max = np.zeros((M, N))
            return
        k = np.minimum(nearest_points(pts, centers.reshape(-1, 2)), len(s_grid) - 2)
        # refine on the segment after and before the nearest sample (the closer projection), then the corners
        self.s, self.d_lo, self.d_hi, self.s_min, self.s_max = frenet_boxes(
            pts, s_grid, k, centers, observation.corners
        )

    def in_corridor(self, offsets: np.ndarray, s_start: np.ndarray, s_end: np.ndarray, half_width: float) -> np.ndarray:
        """(M, L, N): boxes of each map that touch each path's corridor (square caps)."""
        return corridor_boxes(self.d_lo, self.d_hi, self.s_min, self.s_max, offsets, s_start, s_end, half_width)


class ProposalUnroll:
    """IDM unroll of all proposals of one planning step; :meth:`extend` continues one of them to 8 s."""

    def __init__(
        self,
        paths: StackedPaths,
        behavior: BehaviorParameters,
        speed_limit: float | None,
        observation: PDMObservation,
        rear_axle_s: float,
        rear_axle_vx: float,
        proposal_steps: int = 40,
        trajectory_steps: int = 80,
        dt: float = 0.1,
        quirks: UnrollQuirks = UnrollQuirks(),
        vehicle: VehicleParameters = PACIFICA,
        route_end_always: bool = False,
    ):
        self.paths, self.obs, self.quirks = paths, observation, quirks
        self.proposal_steps, self.trajectory_steps = proposal_steps, trajectory_steps
        fractions = np.asarray(behavior.speed_limit_fractions)
        L, F = len(paths), len(fractions)
        self.path_of = np.repeat(np.arange(L), F)
        limit = speed_limit if speed_limit is not None else behavior.fallback_target_velocity
        self.target_velocity = np.maximum(np.tile(fractions, L) * limit * behavior.target_speed_scale, 0.1)
        T = trajectory_steps + 1
        P = L * F
        self.x, self.v, self.a = np.zeros((P, T)), np.zeros((P, T)), np.zeros((P, T))
        self.lead = np.zeros((P, T, 3))  # x_lead, v_lead, l_rear
        # initial progress on each path: the rear axle's centerline arc length mapped to that path
        start = np.array([np.interp(rear_axle_s, paths.values[l, :, 3], paths.s[l]) for l in range(L)])
        self.x[:, 0] = start[self.path_of]
        self.v[:, 0] = rear_axle_vx
        end = start + float(fractions.max() * limit * behavior.target_speed_scale) * CORRIDOR_TIME_S
        rows_l = np.arange(L)
        cs_start, cs_end = paths.centerline_s(rows_l, start), paths.centerline_s(rows_l, end)
        frenet = FrenetObjects(paths, observation, float(cs_start.min()), float(cs_end.max()))
        self._objects = (
            frenet.in_corridor(paths.offsets, cs_start, cs_end, 0.5 * vehicle.width),
            np.ascontiguousarray(frenet.s),
            observation.corners,
            observation.speeds,
            observation.headings,
            observation.is_agent,
            observation.is_red_light,
            observation.active_mask(),
        )
        self._params = np.array(
            [
                behavior.min_gap,
                behavior.headway_time,
                behavior.accel_max,
                behavior.decel_max,
                IDM_EXPONENT,
                dt,
                vehicle.length,
                vehicle.width,
                vehicle.rear_axle_to_center,
                0.5 * vehicle.length if quirks.half_length_path_end else vehicle.front_length,
            ]
        )
        self._flags = np.array(
            [
                quirks.first_step_zero_lead,
                quirks.shared_lead_buffer,
                quirks.negative_speed,
                LEAD_UPDATE_RATE,
                route_end_always,
            ],
            dtype=np.int64,
        )
        self._run(np.arange(P), 1, proposal_steps)

    @property
    def num_proposals(self) -> int:
        return len(self.path_of)

    def proposal_poses(self) -> np.ndarray:
        """(P, proposal_steps + 1, 3) rear-axle poses of all proposals."""
        return self.paths.poses(self.path_of[:, None], self.x[:, : self.proposal_steps + 1])

    def extend(self, proposal: int) -> np.ndarray:
        """Continue one proposal's IDM unroll to ``trajectory_steps``; returns its (T, 3) poses."""
        self._run(np.array([proposal]), self.proposal_steps + 1, self.trajectory_steps)
        return self.paths.poses(self.path_of[proposal], self.x[proposal])

    def _run(self, rows: np.ndarray, t_first: int, t_last: int) -> None:
        p = self.paths
        unroll(
            rows,
            t_first,
            t_last,
            self.x,
            self.v,
            self.a,
            self.lead,
            self.path_of,
            self.target_velocity,
            p.s,
            p.values,
            p.num_points,
            p.lengths,
            *self._objects,
            self.obs.sample_res,
            self._params,
            self._flags,
        )
