"""nuPlan's IDM baseline planner (``idm_planner.py`` / ``abstract_idm_planner.py``) with the devkit defaults.

- Route: a breadth-first search over the lanes and connectors of the route roadblocks, from the edge that
  contains the ego centre in route roadblock 0 or 1 (else the closest one); the path of ego centres is the
  concatenation of their baselines with the map's headings (:func:`ego_path`). On the first call the target
  speed becomes max(speed limit of the first edge, or 10 m/s when it has none; current speed).
- Each of 16 steps of 0.5 s (8 s): the lead is the object nearest to the ego footprint among the tracks
  within 40 m and the RED lane connectors of the route, that intersect the path ahead (target speed × 8 s)
  buffered by half the ego width; forward-Euler IDM (δ = 4, :func:`lilo_planner.idm.idm_acceleration`)
  against it (an agent's speed projected on the ego heading), or against the path end at speed 0 on a free
  road. The first step measures from the ego as it is, later ones from the state planned on the path.
- Output: the 17 centre states converted to the rear axle and resampled every 0.1 s (the simulator and
  nuPlan's InterpolatedTrajectory interpolate the same way).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import shapely

from lilo_common.errors import DataError
from lilo_common.geometry import Polyline, box_corners, normalize_angle
from lilo_common.planning import AbstractPlanner, PlannerInitialization, PlannerInput, Trajectory
from lilo_common.state import StateIndex as S
from lilo_common.state import TrafficLightStatus
from lilo_common.vehicle import PACIFICA, VehicleParameters
from lilo_planner.idm import idm_acceleration


@dataclass(frozen=True)
class IDMPlannerParams:
    """idm_planner.yaml."""

    target_velocity: float = 10.0
    min_gap_to_lead_agent: float = 1.0
    headway_time: float = 1.5
    accel_max: float = 1.0
    decel_max: float = 3.0
    planned_trajectory_samples: int = 16
    planned_trajectory_sample_interval: float = 0.5
    occupancy_map_radius: float = 40.0
    exponent: float = 4.0


def ego_path(baselines: list[Polyline]) -> Polyline:
    """The devkit's ego path (``create_path_from_se2``) from the route edges' baselines, with the map's headings.

    Of two consecutive points at the same progress (a joint: one baseline's last point is the next one's
    first) the devkit keeps the second, so the joint carries the heading of the edge it enters; its mask,
    one shorter than the points, also drops the path's last point.
    """
    xy = np.concatenate([b.xy for b in baselines])
    heading = np.concatenate([b.heading for b in baselines])
    repeated = np.isclose(np.linalg.norm(np.diff(xy, axis=0), axis=1), 0.0)
    return Polyline(xy[:-1][~repeated], heading[:-1][~repeated])


class IDMPlanner(AbstractPlanner):
    name = 'idm'

    def __init__(self, params: IDMPlannerParams = IDMPlannerParams(), vehicle: VehicleParameters = PACIFICA):
        self.params = params
        self.vehicle = vehicle
        self.target_velocity = params.target_velocity
        self.horizon_s = params.planned_trajectory_samples * params.planned_trajectory_sample_interval
        self.map_api = None
        self.route_blocks: list = []
        self.candidate_edges: set[str] = set()
        self.path: Polyline | None = None

    # ------------------------------------------------------------------------------------ set-up
    def initialize(self, initialization: PlannerInitialization) -> None:
        self.map_api = initialization.map_api
        self.route_blocks = []
        for rb in initialization.route_roadblock_ids:
            block = self.map_api.roadblocks.get(str(rb)) or self.map_api.roadblock_connectors.get(str(rb))
            if block is not None:
                self.route_blocks.append(block)
        if not self.route_blocks:
            raise DataError('IDM planner: no roadblock of the route exists in the map')
        self.candidate_edges = {e for b in self.route_blocks for e in b.edge_ids}
        self.path = None
        self.target_velocity = self.params.target_velocity

    def _starting_edge(self, center_xy, footprint: shapely.Polygon) -> str:
        best, best_d = None, np.inf
        point = shapely.Point(center_xy)
        for block in self.route_blocks[:2]:
            for e in block.edge_ids:
                poly = self.map_api.edge(e).polygon
                if poly.contains(point):
                    return e
                d = poly.distance(footprint)
                if d < best_d:
                    best, best_d = e, d
        if best is None:
            raise DataError('IDM planner: the first route roadblocks have no lanes')
        return best

    def _route_plan(self, start: str) -> list[str]:
        """BFS through candidate edges towards the last route roadblock at the expected depth."""
        offset = (
            1 if len(self.route_blocks) > 1 and self.map_api.edge(start).roadblock_id == self.route_blocks[1].id else 0
        )
        target_block = self.route_blocks[-1].id
        target_depth = len(self.route_blocks[offset:])
        queue = deque([[start]])
        seen = {start}
        longest = [start]
        while queue:
            path = queue.popleft()
            if len(path) > len(longest):
                longest = path
            edge = self.map_api.edge(path[-1])
            if edge.roadblock_id == target_block and len(path) >= target_depth:
                return path
            for nxt in edge.outgoing_ids:
                if nxt in self.candidate_edges and nxt not in seen:
                    seen.add(nxt)
                    queue.append(path + [nxt])
        return longest

    def _initialize_path(self, center, speed: float, footprint) -> None:
        plan = self._route_plan(self._starting_edge(center[:2], footprint))
        self.path = ego_path([self.map_api.edge(e).baseline for e in plan])
        limit = self.map_api.edge(plan[0]).speed_limit_mps or self.params.target_velocity
        self.target_velocity = limit if limit > speed else speed

    # ------------------------------------------------------------------------------------ planning
    def _footprint(self, cx, cy, heading) -> shapely.Polygon:
        return shapely.Polygon(box_corners(cx, cy, heading, self.vehicle.length, self.vehicle.width))

    def _path_polygon(self, progress: float, footprint) -> shapely.Geometry:
        p = self.path
        s0 = max(0.0, min(progress, p.length))
        s1 = max(0.0, min(progress + abs(self.target_velocity) * self.horizon_s, p.length))
        inner = (p.s > s0) & (p.s < s1)
        pts = np.concatenate([p.interpolate(s0)[None, :2], p.xy[inner], p.interpolate(s1)[None, :2]])
        line = shapely.LineString(pts) if s1 > s0 else shapely.Point(pts[0])
        return shapely.union(shapely.buffer(line, self.vehicle.width / 2, cap_style='square'), footprint)

    def compute_trajectory(self, planner_input: PlannerInput) -> Trajectory:
        ego = planner_input.current_state
        cx, cy, ch = ego.center(self.vehicle)
        footprint = self._footprint(cx, cy, ch)
        if self.path is None:
            self._initialize_path(np.array([cx, cy]), ego.speed, footprint)
        obs = planner_input.current_observation
        # Occupancy map: tracks within the radius (agents with their speed and heading; static objects and
        # red lights stand still), plus red route connectors.
        geoms, speeds_abs, headings = [], [], []
        if len(obs):
            near = np.hypot(obs.pose[:, 0] - cx, obs.pose[:, 1] - cy) < self.params.occupancy_map_radius
            corners = obs.corners()
            for j in np.flatnonzero(near):
                geoms.append(shapely.Polygon(corners[j]))
                speeds_abs.append(float(np.hypot(*obs.velocity[j])) if obs.is_agent[j] else 0.0)
                headings.append(float(obs.pose[j, 2]))
        for conn_id, status in planner_input.traffic_lights.items():
            if status == TrafficLightStatus.RED and str(conn_id) in self.candidate_edges:
                geoms.append(self.map_api.edge(str(conn_id)).polygon)
                speeds_abs.append(0.0)
                headings.append(0.0)
        geoms_arr = np.array(geoms, dtype=object)
        tree = shapely.STRtree(geoms_arr) if geoms else None

        progress = float(self.path.project(np.array([[cx, cy]]))[0][0])
        velocity = float(ego.vx)
        dt = self.params.planned_trajectory_sample_interval
        progresses, speeds = [progress], [velocity]
        # As the devkit: the first step measures from the ego as it is, later ones from the state planned on
        # the path, whose heading also projects the lead's velocity.
        ego_fp, ego_heading = footprint, ch
        for _ in range(self.params.planned_trajectory_samples):
            lead_gap, lead_v = None, 0.0
            if tree is not None:
                hits = tree.query(self._path_polygon(progress, ego_fp), predicate='intersects')
                if len(hits):
                    d = shapely.distance(ego_fp, geoms_arr[hits])
                    k = hits[int(np.argmin(d))]
                    lead_gap = float(np.min(d))
                    lead_v = speeds_abs[k] * float(np.cos(normalize_angle(headings[k] - ego_heading)))
            if lead_gap is None:  # free road: stop at the path end
                lead_gap = self.path.length - progress - self.vehicle.length / 2
                lead_v = 0.0
            accel = idm_acceleration(
                velocity,
                lead_v,
                lead_gap,
                self.target_velocity,
                min_gap=self.params.min_gap_to_lead_agent,
                headway_time=self.params.headway_time,
                accel_max=self.params.accel_max,
                decel_max=self.params.decel_max,
                exponent=self.params.exponent,
            )
            progress += velocity * dt
            velocity = max(velocity + float(accel) * dt, 0.0)
            progresses.append(progress)
            speeds.append(velocity)
            planned = self.path.interpolate(min(max(progress, 0.0), self.path.length))
            ego_fp, ego_heading = self._footprint(*planned), float(planned[2])
        return self._to_trajectory(planner_input.time_us, np.array(progresses), np.array(speeds), dt)

    def _to_trajectory(self, now_us: int, progress: np.ndarray, speed: np.ndarray, dt: float) -> Trajectory:
        coarse_t = np.arange(len(progress)) * dt
        fine_t = np.arange(int(round(coarse_t[-1] / 0.1)) + 1) * 0.1
        s = np.interp(fine_t, coarse_t, progress)
        v = np.interp(fine_t, coarse_t, speed)
        centers = self.path.interpolate(np.clip(s, 0.0, self.path.length))
        d = self.vehicle.rear_axle_to_center
        states = np.zeros((len(fine_t), S.size()))
        states[:, S.X] = centers[:, 0] - d * np.cos(centers[:, 2])
        states[:, S.Y] = centers[:, 1] - d * np.sin(centers[:, 2])
        states[:, S.HEADING] = centers[:, 2]
        states[:, S.VELOCITY_X] = v
        states[:, S.ACCELERATION_X] = np.gradient(v, 0.1)
        times = now_us + np.round(fine_t * 1e6).astype(np.int64)
        return Trajectory(times, states)
