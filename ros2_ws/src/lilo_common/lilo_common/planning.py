"""The planner interface, in the spirit of nuPlan's AbstractPlanner.

A planner is initialised once per scenario with the map, the route roadblocks and the mission goal, then
called every 0.1 s with the 2 s history buffer (22 samples) and the current traffic lights, and returns a
trajectory of rear-axle states at 0.1 s spacing covering at least 8 s.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lilo_common.errors import LiloError
from lilo_common.state import EgoState, StateIndex, TrackedObjects, TrafficLights

if TYPE_CHECKING:
    from lilo_common.maps.map_api import MapAPI

MIN_TRAJECTORY_HORIZON_S = 8.0
HISTORY_BUFFER_SIZE = 22


class InvalidTrajectory(LiloError):
    """A planner returned a trajectory that cannot be tracked (NaN, too short, unordered times)."""


@dataclass(frozen=True)
class PlannerInitialization:
    route_roadblock_ids: list[str]
    mission_goal: tuple[float, float, float] | None
    map_api: MapAPI


@dataclass(frozen=True)
class PlannerInput:
    iteration: int
    time_us: int
    ego_history: list[EgoState]  # oldest first; the last one is the current state
    observation_history: list[TrackedObjects]  # aligned with ego_history
    traffic_lights: TrafficLights

    @property
    def current_state(self) -> EgoState:
        return self.ego_history[-1]

    @property
    def current_observation(self) -> TrackedObjects:
        return self.observation_history[-1]


@dataclass(frozen=True)
class Trajectory:
    """Rear-axle states: ``time_us`` (T,) int64 and ``states`` (T, 11) laid out by StateIndex."""

    time_us: np.ndarray
    states: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.time_us[-1] - self.time_us[0]) * 1e-6 if len(self.time_us) else 0.0

    def validate(self, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S) -> None:
        """Raise :class:`InvalidTrajectory` naming what is wrong."""
        if self.states.ndim != 2 or self.states.shape[1] != StateIndex.size() or len(self.states) != len(self.time_us):
            raise InvalidTrajectory(f'trajectory has shape {self.states.shape} for {len(self.time_us)} times')
        if len(self.time_us) < 2:
            raise InvalidTrajectory(f'trajectory has {len(self.time_us)} states, at least 2 are needed')
        if not np.all(np.isfinite(self.states[:, :3])):
            raise InvalidTrajectory('trajectory contains NaN or infinite poses')
        if np.any(np.diff(self.time_us) <= 0):
            raise InvalidTrajectory('trajectory times are not strictly increasing')
        if self.duration_s < min_horizon_s - 1e-6:
            raise InvalidTrajectory(
                f'trajectory covers {self.duration_s:.2f} s, at least {min_horizon_s:.1f} s is required'
            )


class AbstractPlanner(ABC):
    name: str = 'planner'

    @abstractmethod
    def initialize(self, initialization: PlannerInitialization) -> None: ...

    @abstractmethod
    def compute_trajectory(self, planner_input: PlannerInput) -> Trajectory: ...
