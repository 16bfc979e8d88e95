"""PDMClosedPlanner: one planning step = observation, proposals, pre-simulation, scoring, brake, output.

Per step (tuplan_garage ``abstract_pdm_closed_planner.py``): at the first step repair the route and build
everything that depends only on the map and the route (drivable-area raster, red-light geometry of the
route's lane connectors, the centerline); then forecast the objects, find the starting lane (its speed
limit feeds the IDM), unroll the proposals, simulate them through the shared controller, score them, and
either brake or continue the best proposal's IDM unroll to 8 s (81 rear-axle states at 0.1 s).

:class:`PDMOptions` selects the faithful reproduction of upstream quirks (``PDMOptions.faithful()``), the
fixed behaviour (the default) or the fixed behaviour that also observes objects out to its braking distance
(``PDMOptions.lookahead_variant()``); docs/planner.md records each decision.
"""

from __future__ import annotations

import hashlib
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import shapely

from lilo_common.geometry import normalize_angle
from lilo_common.planning import AbstractPlanner, PlannerInitialization, PlannerInput, Trajectory
from lilo_common.scenario import INTERVAL_S
from lilo_common.state import EgoState, TrackedObjects
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA
from lilo_planner.behavior import BehaviorParameters, get_preset
from lilo_planner.pdm.emergency_brake import brake_trajectory, should_brake
from lilo_planner.pdm.observation import (
    PDMObservation,
    SceneForecast,
    braking_radius,
    forecast_scene,
    red_light_geometry,
)
from lilo_planner.pdm.proposal import CenterlineWindow, ProposalUnroll, StackedPaths, UnrollQuirks, locate_on_centerline
from lilo_planner.pdm.scoring import DrivableAreaIndex, PDMScorer, ScoreResult
from lilo_planner.pdm.simulation import simulate_proposals
from lilo_planner.route import Route
from lilo_planner.variants import PDM_CLOSED, PDM_CLOSED_FAITHFUL, PDM_CLOSED_LOOKAHEAD

PROPOSAL_STEPS = 40
TRAJECTORY_STEPS = 80
REPLAN_LATERAL = 1.0  # [m] rear axle off the centerline before a re-plan (fixed variant)


@dataclass(frozen=True)
class PDMOptions:
    """Planner switches that are not behavior: upstream quirks and prepared-geometry settings."""

    quirks: UnrollQuirks = UnrollQuirks()
    centerline_once: bool = False  # A.1: build the centerline at the first step only
    observation_sample_res: int = 2  # forecast maps every 0.2 s, step k reads map k // 2
    raster_resolution: float = 0.2  # drivable-area raster cell [m]
    region_radius: float = 250.0  # drivable area prepared within this radius, re-centred when left
    lookahead: bool = False  # objects observed within braking_radius() (not PDM's 50 m); the IDM also brakes
    #                           for the route end behind a car it follows
    name: str = PDM_CLOSED

    @classmethod
    def faithful(cls) -> PDMOptions:
        return cls(
            quirks=UnrollQuirks(
                first_step_zero_lead=True, shared_lead_buffer=True, negative_speed=True, half_length_path_end=True
            ),
            centerline_once=True,
            name=PDM_CLOSED_FAITHFUL,
        )

    @classmethod
    def lookahead_variant(cls) -> PDMOptions:
        return cls(lookahead=True, name=PDM_CLOSED_LOOKAHEAD)

    @classmethod
    def for_variant(cls, variant: str) -> PDMOptions:
        """The options of a variant name of :mod:`lilo_planner.variants`."""
        if variant == PDM_CLOSED_FAITHFUL:
            return cls.faithful()
        return cls.lookahead_variant() if variant == PDM_CLOSED_LOOKAHEAD else cls()


def drive_key(options: PDMOptions, behavior: BehaviorParameters) -> str:
    """What decides a whole PDM-Closed drive besides the scenario and the scored code: the variant (every
    option, hashed) and the behavior's values. Drives under the same key are the same drive, whoever planned
    them (lilo_sim_bridge.evaluation.drives)."""
    digest = hashlib.sha256(repr(options).encode()).hexdigest()[:8]
    return f'{options.name}@{digest}|{behavior.value_hash}'


@dataclass
class PDMShared:
    """Behavior-independent work of one scenario, shared by the planners that drive it one after another
    (the memory's grid search): the repaired route with its red-light geometry, keyed by the route and the
    first pose, each drivable-area raster, keyed by its centre, and the forecast of every object of each
    replayed frame (:class:`~lilo_planner.pdm.observation.SceneForecast`), keyed by the frame object itself
    (non-reactive agents: every planner of the scenario is handed the same frames). Entries are read-only
    once built. A planner given no PDMShared keeps a private one without forecasts, so a long-lived planner
    does not hold a scenario's frames."""

    routes: dict = field(default_factory=dict)
    areas: dict = field(default_factory=dict)
    forecasts: dict | None = field(default_factory=dict)

    def scene_forecast(self, objects: TrackedObjects, num_maps: int, sample_res: int) -> SceneForecast | None:
        """The shared forecast of frame ``objects`` (None when this instance shares none)."""
        if self.forecasts is None:
            return None
        key = (id(objects), num_maps, sample_res)
        hit = self.forecasts.get(key)
        if hit is None or hit[0] is not objects:  # the frame is held, so its id cannot be reused meanwhile
            hit = self.forecasts[key] = (objects, forecast_scene(objects, num_maps, sample_res))
        return hit[1]


@dataclass
class StepRecord:
    """What the last planning step decided (for tests, logging and the benchmark)."""

    best: int = -1
    emergency_brake: bool = False
    scores: np.ndarray | None = None
    result: ScoreResult | None = None
    speed_limit: float | None = None
    starting_lane: str | None = None
    proposal_xy: np.ndarray | None = None  # (P, T, 2) simulated proposal positions (display)


class PDMClosedPlanner(AbstractPlanner):
    def __init__(
        self,
        behavior: BehaviorParameters | None = None,
        options: PDMOptions = PDMOptions(),
        shared: PDMShared | None = None,
    ):
        self.behavior = behavior or get_preset('default')
        self.options = options
        self.shared = shared if shared is not None else PDMShared(forecasts=None)
        self.name = options.name
        self.timings: dict[str, float] = defaultdict(float)  # seconds per stage, summed over steps
        self.last = StepRecord()
        self._init: PlannerInitialization | None = None

    # -- AbstractPlanner --------------------------------------------------------------------------------
    def initialize(self, initialization: PlannerInitialization) -> None:
        self._init = initialization
        self.map_api = initialization.map_api
        self.route = Route(self.map_api, initialization.route_roadblock_ids)
        self.observation = PDMObservation(
            num_maps=TRAJECTORY_STEPS // self.options.observation_sample_res + 1,
            sample_res=self.options.observation_sample_res,
        )
        self._iteration = 0
        self._area: DrivableAreaIndex | None = None
        self._centerline_lanes: list[str] | None = None
        self._paths: StackedPaths | None = None
        self._ego_s: float | None = None
        self.last = StepRecord()

    def set_behavior(self, behavior: BehaviorParameters) -> None:
        """Switch behavior between steps (the reasoner's choice); paths are rebuilt if the offsets change."""
        if behavior.lateral_offsets != self.behavior.lateral_offsets:
            self._paths = None
        self.behavior = behavior

    def fixed_drive(self, planner_input: PlannerInput, last_time_us: int) -> str:
        """The key of this run's drive (:func:`drive_key`): one behavior drives it from the first tick to the last."""
        return drive_key(self.options, self.behavior)

    def compute_trajectory(self, planner_input: PlannerInput) -> Trajectory:
        if self._init is None:
            raise RuntimeError('PDMClosedPlanner.compute_trajectory called before initialize')
        clock = _Clock(self.timings)
        ego = planner_input.current_state
        if self._iteration == 0:
            key = (self.map_api.name, tuple(self.route.roadblock_ids), ego.x, ego.y, ego.heading)
            if key not in self.shared.routes:
                route = self.route.corrected((ego.x, ego.y, ego.heading))
                red = {
                    e: red_light_geometry(self.map_api.lane_connectors[e])
                    for e in route.lane_ids
                    if e in self.map_api.lane_connectors
                }
                self.shared.routes[key] = (route, red)
            self.route, self._red_lights = self.shared.routes[key]
            clock.lap('route')
        self._prepare_area(ego)
        clock.lap('area')

        lane = self._starting_lane(ego)
        speed_limit = self.map_api.edge(lane).speed_limit_mps if lane is not None else None
        limit = speed_limit if speed_limit is not None else self.behavior.fallback_target_velocity
        clock.lap('centerline')
        if self.options.lookahead:
            top = limit * self.behavior.target_speed_scale * max(self.behavior.speed_limit_fractions)
            self.observation.map_radius = braking_radius(max(ego.speed, top), self.behavior)
        frame = planner_input.current_observation
        scene = self.shared.scene_forecast(frame, self.observation.num_maps, self.observation.sample_res)
        self.observation.update(ego, frame, planner_input.traffic_lights, self._red_lights, scene)
        clock.lap('observation')

        self._update_paths(lane, ego)
        clock.lap('centerline')

        cl = self._paths.centerline
        horizon = max(abs(ego.vx), limit * self.behavior.target_speed_scale) * PROPOSAL_STEPS * INTERVAL_S
        window = CenterlineWindow(cl, self._ego_s - 20.0, self._ego_s + 2.0 * horizon + 30.0)
        unroll = ProposalUnroll(
            self._paths,
            self.behavior,
            speed_limit,
            self.observation,
            self._ego_s,
            ego.vx,
            PROPOSAL_STEPS,
            TRAJECTORY_STEPS,
            INTERVAL_S,
            self.options.quirks,
            route_end_always=self.options.lookahead,
        )
        poses = unroll.proposal_poses()
        clock.lap('proposals')
        states = simulate_proposals(ego, poses)
        clock.lap('simulation')
        result = PDMScorer(self._area, INTERVAL_S).score(states, self.observation, window)
        clock.lap('scoring')

        best = result.best
        brake = should_brake(
            result.collision_time_idx[best] * INTERVAL_S,
            ego.speed,
            self.behavior.ttc_brake_time,
            self.behavior.emergency_brake_speed,
        )
        if brake:
            out = brake_trajectory(ego, TRAJECTORY_STEPS, INTERVAL_S)
        else:
            out = np.zeros((TRAJECTORY_STEPS + 1, S.size()))
            out[:, :3] = unroll.extend(best)
            out[:, S.VELOCITY_X] = unroll.v[best]
            out[:, S.ACCELERATION_X] = unroll.a[best]
        clock.lap('output')
        self.last = StepRecord(best, brake, result.scores, result, speed_limit, lane, states[..., :2])
        self._iteration += 1
        time_us = planner_input.time_us + (np.arange(TRAJECTORY_STEPS + 1) * INTERVAL_S * 1e6).astype(np.int64)
        return Trajectory(time_us, out)

    # -- per-scenario preparation -----------------------------------------------------------------------
    def _prepare_area(self, ego: EgoState) -> None:
        margin = 80.0
        box = (ego.x - margin, ego.y - margin, ego.x + margin, ego.y + margin)
        if self._area is not None and self._area.covers(box):
            return
        r = self.options.region_radius
        key = (self.map_api.name, tuple(self.route.lane_ids), ego.x, ego.y, r, self.options.raster_resolution)
        if key in self.shared.areas:
            self._area = self.shared.areas[key]
            return
        disk = shapely.Point(ego.x, ego.y).buffer(r, quad_segs=4)
        tokens, polygons = [], []
        for layer in (self.map_api.lanes, self.map_api.lane_connectors, self.map_api.carpark_areas):
            for obj_id, obj in layer.items():
                if obj.polygon.intersects(disk):
                    tokens.append(obj_id)
                    polygons.append(obj.polygon)
        inters = [o.polygon for o in self.map_api.intersections.values() if o.polygon.intersects(disk)]
        bounds = (ego.x - r, ego.y - r, ego.x + r, ego.y + r)
        self._area = DrivableAreaIndex(
            polygons, tokens, self.route.lane_set, inters, bounds, self.options.raster_resolution
        )
        self.shared.areas[key] = self._area

    def _starting_lane(self, ego: EgoState) -> str | None:
        """Route lane under the rear axle with the smallest heading error; else under the centre; else nearest."""
        area = self._area
        rear = np.array([ego.x, ego.y])
        ids = area.raster.lookup(rear)
        on_route = [area.tokens[i] for i in ids if i >= 0 and area.tokens[i] in self.route.lane_set]
        if on_route:
            errors = []
            for lane_id in on_route:
                base = self.map_api.edge(lane_id).baseline
                s, _ = base.project(rear[None])
                errors.append(abs(float(normalize_angle(ego.heading - base.heading_at(s[0])))))
            return on_route[int(np.argmin(errors))]
        cx, cy, _ = ego.center(PACIFICA)
        ids = area.raster.lookup(np.array([cx, cy]))
        for lane_id in self.route.lane_ids:
            if any(i >= 0 and area.tokens[i] == lane_id for i in ids):
                return lane_id
        footprint = shapely.Polygon(ego.corners(PACIFICA))
        lanes = self.route.lane_ids
        if not lanes:
            return None
        dist = shapely.distance(np.array([self.map_api.edge(e).polygon for e in lanes]), footprint)
        return lanes[int(np.argmin(dist))]

    def _update_paths(self, lane: str | None, ego: EgoState) -> None:
        """Centerline at the first step; later (fixed variant) again when the ego has left it: its starting
        lane is not on the centerline and it is more than ``REPLAN_LATERAL`` from it (overlapping junction
        connectors alone do not trigger a re-plan)."""
        if self._centerline_lanes is not None:
            self._ego_s, lateral = locate_on_centerline(self._centerline, (ego.x, ego.y), self._ego_s)
            if (
                self.options.centerline_once
                or lane is None
                or lane in self._centerline_lanes
                or abs(lateral) <= REPLAN_LATERAL
            ):
                lane = None
        if lane is not None:
            self._centerline_lanes = self.route.centerline_lanes(lane)
            self._centerline = self.route.centerline(self._centerline_lanes)
            self._paths = None
            self._ego_s, _ = locate_on_centerline(self._centerline, (ego.x, ego.y), None)
        if self._paths is None:
            self._paths = StackedPaths(self._centerline, self.behavior.path_offsets())


class _Clock:
    def __init__(self, sink: dict[str, float]):
        self.sink = sink
        self.t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.sink[stage] += now - self.t
        self.t = now
