"""State types shared by every package: ego states, tracked objects, traffic lights.

Conventions (nuPlan's): global UTM-like metric frame; the ego pose is the **rear axle**; ego velocity and
acceleration are in the ego body frame at the rear axle; agent boxes are centred, with global-frame
velocity; time is integer microseconds.

Batched ego states (controller, simulator, planner proposals) are float arrays whose last axis follows
:class:`StateIndex` — the 11 fields PDM-Closed's simulator uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np

from lilo_common.geometry import box_corners, translate_along_heading
from lilo_common.vehicle import PACIFICA, VehicleParameters


class AgentType(IntEnum):
    """nuPlan's TrackedObjectType values."""

    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2
    TRAFFIC_CONE = 3
    BARRIER = 4
    CZONE_SIGN = 5
    GENERIC_OBJECT = 6
    EGO = 7

    @property
    def is_agent(self) -> bool:
        """Agents move (have a velocity); the others are static objects."""
        return self in (AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE)


#: nuPlan category table names -> types (nuplan/database/utils/label/utils.py).
CATEGORY_TO_TYPE = {
    'vehicle': AgentType.VEHICLE,
    'pedestrian': AgentType.PEDESTRIAN,
    'bicycle': AgentType.BICYCLE,
    'traffic_cone': AgentType.TRAFFIC_CONE,
    'barrier': AgentType.BARRIER,
    'czone_sign': AgentType.CZONE_SIGN,
    'generic_object': AgentType.GENERIC_OBJECT,
}
TYPE_TO_CATEGORY = {v: k for k, v in CATEGORY_TO_TYPE.items()}


class TrafficLightStatus(IntEnum):
    """nuPlan's TrafficLightStatusType; the log stores 'green'/'yellow'/'red', anything else is UNKNOWN."""

    GREEN = 0
    YELLOW = 1
    RED = 2
    UNKNOWN = 3

    @classmethod
    def from_string(cls, text: str) -> TrafficLightStatus:
        return {'green': cls.GREEN, 'yellow': cls.YELLOW, 'red': cls.RED}.get(str(text).lower(), cls.UNKNOWN)


class StateIndex(IntEnum):
    """Last-axis layout of batched ego-state arrays (rear axle, body-frame velocity/acceleration)."""

    X = 0
    Y = 1
    HEADING = 2
    VELOCITY_X = 3
    VELOCITY_Y = 4
    ACCELERATION_X = 5
    ACCELERATION_Y = 6
    STEERING_ANGLE = 7
    STEERING_RATE = 8
    ANGULAR_VELOCITY = 9
    ANGULAR_ACCELERATION = 10

    @classmethod
    def size(cls) -> int:
        return len(cls)


@dataclass(frozen=True, slots=True)
class EgoState:
    """One ego state at the rear axle."""

    time_us: int
    x: float
    y: float
    heading: float
    vx: float = 0.0
    vy: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    steering_angle: float = 0.0
    steering_rate: float = 0.0
    yaw_rate: float = 0.0
    yaw_accel: float = 0.0

    @property
    def speed(self) -> float:
        return float(np.hypot(self.vx, self.vy))

    def center(self, vehicle: VehicleParameters = PACIFICA) -> tuple[float, float, float]:
        """Geometric centre pose (x, y, heading) of the ego box."""
        cx, cy = translate_along_heading(self.x, self.y, self.heading, vehicle.rear_axle_to_center)
        return float(cx), float(cy), self.heading

    def corners(self, vehicle: VehicleParameters = PACIFICA) -> np.ndarray:
        cx, cy, h = self.center(vehicle)
        return box_corners(cx, cy, h, vehicle.length, vehicle.width)

    def to_array(self) -> np.ndarray:
        return np.array(
            [
                self.x,
                self.y,
                self.heading,
                self.vx,
                self.vy,
                self.ax,
                self.ay,
                self.steering_angle,
                self.steering_rate,
                self.yaw_rate,
                self.yaw_accel,
            ]
        )

    @classmethod
    def from_array(cls, time_us: int, a) -> EgoState:
        return cls(int(time_us), *(float(v) for v in np.asarray(a)[: StateIndex.size()]))

    def with_time(self, time_us: int) -> EgoState:
        return replace(self, time_us=int(time_us))


@dataclass(slots=True)
class TrackedObjects:
    """All tracked objects of one frame as arrays (struct of arrays, N objects).

    ``tokens`` are the lidar_box tokens, ``track_tokens`` identify the object across frames.
    ``pose`` is (N, 3) centre x, y, heading; ``size`` (N, 3) length, width, height; ``velocity`` (N, 2) global.
    """

    tokens: list[str] = field(default_factory=list)
    track_tokens: list[str] = field(default_factory=list)
    types: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    size: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __len__(self) -> int:
        return len(self.track_tokens)

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    @property
    def is_agent(self) -> np.ndarray:
        return self.types <= AgentType.BICYCLE

    def corners(self) -> np.ndarray:
        """(N, 4, 2) box corners."""
        return box_corners(self.pose[:, 0], self.pose[:, 1], self.pose[:, 2], self.size[:, 0], self.size[:, 1])

    def select(self, mask_or_index) -> TrackedObjects:
        idx = np.arange(len(self))[mask_or_index]
        return TrackedObjects(
            [self.tokens[i] for i in idx],
            [self.track_tokens[i] for i in idx],
            self.types[idx],
            self.pose[idx],
            self.size[idx],
            self.velocity[idx],
        )


#: Traffic-light status of one frame: lane-connector id (map fid, as str) -> status.
TrafficLights = dict[str, TrafficLightStatus]
