"""PDM-Closed's observation: constant-velocity forecasts of the objects around the ego, as box arrays.

Follows tuplan_garage ``observation/pdm_observation.py`` and ``pdm_object_manager.py``:

* objects within 50 m of the ego centre (``pdm_closed_lookahead``: within :func:`braking_radius`), minus
  tokens already collided with, nearest first, capped per type (50 vehicles, 25 pedestrians, 10 bicycles,
  50 static objects);
* forecast: rigid translation at |v| along the box heading (flipped by π for a reversing agent), no
  rotation; static objects do not move; one map every ``sample_res`` × 0.1 s up to 8 s (41 maps at 0.2 s);
  a 0.1 s step ``k`` reads map ``k // sample_res`` (:func:`map_index`);
* a red traffic light on a route lane connector is a static obstacle. PDM adds the whole connector polygon;
  here it is the connector's first metre as a box across the lane (``RED_LIGHT_DEPTH``): the same stopping
  point for the IDM (the entry), and every obstacle stays a rectangle, so all tests are vectorised;
* after each update, tokens touching the ego footprint now are *collided* and ignored from then on; a red
  light only once the ego box lies within its connector polygon (so a car inside the junction drives on).

Instead of 41 STR-trees the maps are arrays: ``corners (M, N, 4, 2)`` and ``centers (M, N, 2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from lilo_common.geometry import box_corners, normalize_angle
from lilo_common.state import AgentType, EgoState, TrackedObjects, TrafficLights, TrafficLightStatus
from lilo_common.vehicle import PACIFICA, VehicleParameters
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.pdm.kernels import forecast_boxes, overlaps, select_capped

MAP_RADIUS = 50.0
TYPE_CAPS = {AgentType.VEHICLE: 50, AgentType.PEDESTRIAN: 25, AgentType.BICYCLE: 10}
STATIC_CAP = 50
_CAPS = np.array(
    [TYPE_CAPS[AgentType.VEHICLE], TYPE_CAPS[AgentType.PEDESTRIAN], TYPE_CAPS[AgentType.BICYCLE], STATIC_CAP]
)
RED_LIGHT_DEPTH = 1.0
RED_LIGHT_PREFIX = 'red_light_'
#: nuPlan red-light "type": a static object that the scorers skip.
RED_LIGHT_TYPE = -1


def braking_radius(speed: float, behavior: BehaviorParameters, vehicle: VehicleParameters = PACIFICA) -> float:
    """The observation radius at which a standing object still lets the IDM stop at ``decel_max``.

    PDM's 50 m is shorter than the braking distance above about 16 m/s (3 m/s²: 42 m from 16 m/s plus the
    tracker's lag), so on a 45 mph road a broken-down car enters the observation too late and every
    proposal hits it. This radius covers the IDM's standstill gap, one headway of travel (the lead search
    every 0.2 s and the tracker's lag fit well inside it), the braking distance and the ego's length (the
    radius runs centre to centre); it is never below PDM's 50 m, so urban speeds see what upstream sees.
    """
    v = max(float(speed), 0.0)
    reach = behavior.min_gap + behavior.headway_time * v + v * v / (2.0 * behavior.decel_max) + vehicle.length
    return max(MAP_RADIUS, reach)


def map_index(step, sample_res: int, num_maps: int) -> np.ndarray:
    """Forecast map (int64) of 0.1 s step(s) ``step``: PDM's ``step // sample_res``, clamped to the horizon."""
    return np.minimum(np.asarray(step, dtype=np.int64) // sample_res, num_maps - 1)


@dataclass
class RedLightGeometry:
    """A route lane connector prepared once per scenario: its entry box and its polygon."""

    token: str
    corners: np.ndarray  # (4, 2) entry box
    center: np.ndarray  # (2,)
    heading: float
    polygon: shapely.Polygon
    bounds: tuple[float, float, float, float]  # of the polygon: a box not inside them is not inside it


def red_light_geometry(connector) -> RedLightGeometry:
    base = connector.baseline
    depth = min(RED_LIGHT_DEPTH, base.length)
    x, y, h = base.interpolate(0.5 * depth)
    width = connector.polygon.area / max(base.length, 1e-3)
    corners = box_corners(x, y, h, depth, width)
    shapely.prepare(connector.polygon)
    return RedLightGeometry(
        RED_LIGHT_PREFIX + str(connector.id),
        corners,
        np.array([x, y]),
        float(h),
        connector.polygon,
        tuple(connector.polygon.bounds),
    )


@dataclass(frozen=True)
class SceneForecast:
    """The constant-velocity forecast of *every* object of one frame (before PDM's radius and caps).

    Non-reactive agents replay the log, so this depends only on the frame, never on the ego: planners that
    drive the same scenario (the behaviors of the grid search) compute it once per iteration and share it
    (:class:`lilo_planner.pdm.planner.PDMShared`); each then selects its rows around its own ego. Every
    value is computed per object, so a selected row equals the forecast of the selected objects alone
    (tested)."""

    corners: np.ndarray  # (M, N, 4, 2)
    centers: np.ndarray  # (M, N, 2)
    headings: np.ndarray  # (N,)
    speeds: np.ndarray  # (N,) 0 for static objects
    is_agent: np.ndarray  # (N,) bool
    radius: np.ndarray  # (N,) half diagonals


def forecast_scene(objects: TrackedObjects, num_maps: int, sample_res: int) -> SceneForecast:
    """Forecast maps every ``sample_res`` x 0.1 s of all ``objects`` (module doc: rigid translation at |v|
    along the box heading, flipped for a reversing agent; static objects stand)."""
    headings = objects.pose[:, 2].astype(float)
    speeds = objects.speed.astype(float)
    agent = objects.is_agent.astype(bool)
    vel_angle = np.arctan2(objects.velocity[:, 1], objects.velocity[:, 0])
    reverse = np.abs(normalize_angle(headings - vel_angle)) >= np.pi / 2
    direction = np.where(reverse, headings + np.pi, headings)
    step_speed = np.where(agent, speeds, 0.0)
    times = np.arange(num_maps) * 0.1 * sample_res
    corners0 = box_corners(objects.pose[:, 0], objects.pose[:, 1], headings, objects.size[:, 0], objects.size[:, 1])
    corners, centers = forecast_boxes(
        corners0,
        np.ascontiguousarray(objects.pose[:, :2], dtype=float),
        times,
        step_speed,
        np.cos(direction),
        np.sin(direction),
    )
    return SceneForecast(
        corners,
        centers,
        headings,
        step_speed,
        agent,
        0.5 * np.hypot(objects.size[:, 0], objects.size[:, 1]),
    )


class PDMObservation:
    """Forecast occupancy of one planning step (arrays), plus the scenario-long collided-token set."""

    def __init__(
        self,
        num_maps: int = 41,
        sample_res: int = 2,
        map_radius: float = MAP_RADIUS,
        vehicle: VehicleParameters = PACIFICA,
    ):
        self.num_maps = num_maps
        self.sample_res = sample_res
        self.map_radius = map_radius
        self.vehicle = vehicle
        self.collided: set[str] = set()
        self._clear()

    def _clear(self) -> None:
        self.tokens: list[str] = []
        self.types = np.zeros(0, dtype=np.int16)
        self.is_agent = np.zeros(0, dtype=bool)
        self.is_red_light = np.zeros(0, dtype=bool)
        self.headings = np.zeros(0)
        self.speeds = np.zeros(0)
        self.radius = np.zeros(0)
        self.corners = np.zeros((self.num_maps, 0, 4, 2))
        self.centers = np.zeros((self.num_maps, 0, 2))
        self._active: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.tokens)

    def update(
        self,
        ego: EgoState,
        objects: TrackedObjects,
        lights: TrafficLights,
        red_light_candidates: dict[str, RedLightGeometry],
        scene: SceneForecast | None = None,
    ) -> None:
        """Forecast the current objects; ``red_light_candidates`` are the route's lane connectors by id.

        ``scene``: the forecast of every object of ``objects`` (:func:`forecast_scene`), when the caller
        shares it between planners driving the same log; otherwise it is computed here."""
        cx, cy, _ = ego.center(self.vehicle)
        keep = self._select(objects, np.array([cx, cy]))
        n = len(keep)
        if scene is None:  # forecast the selected objects only
            scene, rows = forecast_scene(objects.select(keep), self.num_maps, self.sample_res), slice(None)
        else:
            rows = keep
        corners = scene.corners[:, rows]
        centers = scene.centers[:, rows]
        agent = scene.is_agent[rows]

        reds = [
            red_light_candidates[c]
            for c, status in lights.items()
            if status == TrafficLightStatus.RED and str(c) in red_light_candidates
        ]
        reds = [r for r in reds if r.token not in self.collided]
        if reds:
            r_corners = np.stack([r.corners for r in reds])
            corners = np.concatenate([corners, np.broadcast_to(r_corners, (self.num_maps,) + r_corners.shape)], 1)
            r_centers = np.stack([r.center for r in reds])
            centers = np.concatenate([centers, np.broadcast_to(r_centers, (self.num_maps,) + r_centers.shape)], 1)
        k = len(reds)
        self.tokens = [objects.track_tokens[i] for i in keep] + [r.token for r in reds]
        self.types = np.concatenate([objects.types[keep].astype(np.int16), np.full(k, RED_LIGHT_TYPE, np.int16)])
        self.is_agent = np.concatenate([agent, np.zeros(k, bool)])
        self.is_red_light = np.concatenate([np.zeros(n, bool), np.ones(k, bool)])
        self.headings = np.concatenate([scene.headings[rows], [r.heading for r in reds]])
        self.speeds = np.concatenate([scene.speeds[rows], np.zeros(k)])
        r_half = [0.5 * np.hypot(*(r.corners[0] - r.corners[2])) for r in reds]
        self.radius = np.concatenate([scene.radius[rows], r_half])
        self.corners = np.ascontiguousarray(corners)
        self.centers = np.ascontiguousarray(centers)
        self._active = None
        self._mark_collided(ego, reds)

    def _select(self, objects: TrackedObjects, center: np.ndarray) -> np.ndarray:
        if len(objects) == 0:
            return np.zeros(0, dtype=np.int64)
        dist = np.hypot(objects.pose[:, 0] - center[0], objects.pose[:, 1] - center[1])
        ok = dist <= self.map_radius
        if self.collided:
            ok &= np.array([t not in self.collided for t in objects.track_tokens])
        return select_capped(dist, ok, objects.types, _CAPS)

    def _mark_collided(self, ego: EgoState, reds: list[RedLightGeometry]) -> None:
        if not len(self.tokens):
            return
        ego_corners = ego.corners(self.vehicle)
        n_obj = len(self.tokens) - len(reds)
        hit = overlaps(np.broadcast_to(ego_corners, (n_obj, 4, 2)).copy(), self.corners[0, :n_obj].copy())
        for i in np.nonzero(hit)[0]:
            self.collided.add(self.tokens[i])
        (x0, y0), (x1, y1) = ego_corners.min(0), ego_corners.max(0)
        inside = [
            r for r in reds if r.bounds[0] <= x0 and r.bounds[1] <= y0 and x1 <= r.bounds[2] and y1 <= r.bounds[3]
        ]
        if inside:  # the polygon test only where the ego box lies within the connector's bounding box
            ego_poly = shapely.Polygon(ego_corners)
            for r in inside:
                if r.polygon.contains(ego_poly):
                    self.collided.add(r.token)

    def active_mask(self) -> np.ndarray:
        """Objects not yet collided with (the lead search and both scorers skip the others); read-only,
        computed once per update (the collided set grows only in :meth:`update`)."""
        if self._active is None:
            if not self.collided:
                self._active = np.ones(len(self.tokens), dtype=bool)
            else:
                self._active = np.array([t not in self.collided for t in self.tokens], dtype=bool)
        return self._active
