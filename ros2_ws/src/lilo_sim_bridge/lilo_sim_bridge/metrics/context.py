"""Shared, computed-once inputs of the CLS-NR metrics for one history (ego arrays, footprints, routes)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from lilo_common.geometry import box_corners, translate_along_heading
from lilo_common.state import EgoState
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA, VehicleParameters
from lilo_sim_bridge.metrics.route import RouteMap, in_common_or_connected


@dataclass(frozen=True)
class MetricResult:
    """One metric: its score (None for the unscored bookkeeping ones) and named statistics."""

    name: str
    score: float | None
    statistics: dict = field(default_factory=dict)


def states_to_array(states: list[EgoState]) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([s.time_us for s in states], dtype=np.int64),
        np.stack([s.to_array() for s in states]) if states else np.zeros((0, S.size())),
    )


class MetricContext:
    """Ego arrays of a history plus the lazily computed route bookkeeping (``ego_lane_change``)."""

    def __init__(
        self,
        time_us,
        ego_states,
        observations,
        map_api,
        expert_states: np.ndarray,
        vehicle: VehicleParameters = PACIFICA,
    ):
        self.time_us = np.asarray(time_us, dtype=np.int64)
        self.states = np.asarray(ego_states, dtype=float)
        self.observations = observations
        self.map_api = map_api
        self.route_map = RouteMap(map_api)
        self.expert_states = np.asarray(expert_states, dtype=float)
        self.vehicle = vehicle
        if len(self.time_us) < 2:
            raise ValueError(f'metrics need at least 2 history samples, got {len(self.time_us)}')

    @cached_property
    def dt_s(self) -> float:
        return float(np.mean(np.diff(self.time_us))) * 1e-6

    @cached_property
    def rear_pose(self) -> np.ndarray:
        return self.states[:, :3]

    @cached_property
    def speed(self) -> np.ndarray:
        return np.hypot(self.states[:, S.VELOCITY_X], self.states[:, S.VELOCITY_Y])

    def _centers(self, states: np.ndarray) -> np.ndarray:
        cx, cy = translate_along_heading(
            states[:, S.X], states[:, S.Y], states[:, S.HEADING], self.vehicle.rear_axle_to_center
        )
        return np.stack([cx, cy, states[:, S.HEADING]], -1)

    @cached_property
    def center(self) -> np.ndarray:
        """(N, 3) geometric centre pose."""
        return self._centers(self.states)

    @cached_property
    def expert_center(self) -> np.ndarray:
        return self._centers(self.expert_states)

    @cached_property
    def corners(self) -> np.ndarray:
        """(N, 4, 2) footprint corners FL, RL, RR, FR."""
        c = self.center
        return box_corners(c[:, 0], c[:, 1], c[:, 2], self.vehicle.length, self.vehicle.width)

    @cached_property
    def driven_route(self) -> list[list[str]]:
        return self.route_map.driven_route(self.center[:, :2])

    @cached_property
    def corners_route(self):
        return self.route_map.corners_route(self.corners)

    @cached_property
    def in_common_route(self) -> np.ndarray:
        """(N,) bool: the ego's corners share or connect lane objects (devkit ``timestamps_in_common_...``)."""
        return in_common_or_connected(self.route_map.common_or_connected(self.corners_route))

    @cached_property
    def in_intersection(self) -> np.ndarray:
        return np.asarray(self.map_api.is_in_layer(self.rear_pose[:, :2], 'intersections'), dtype=bool)
