"""In-memory form of one nuPlan log: what the generator produces and the SQLite writer writes.

Frames are lidar_pc rows at 20 Hz; every other table refers to frames and tracks by index here and by
8-byte token in the database. Ego columns are rear-axle pose and body-frame velocity/acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Columns of ``LogData.ego`` (one row per frame).
EGO_COLUMNS = ('x', 'y', 'z', 'heading', 'vx', 'vy', 'ax', 'ay')
#: Columns of ``LogData.boxes`` (one row per box); frame and track are integer indices stored as float.
BOX_COLUMNS = ('frame', 'track', 'x', 'y', 'z', 'heading', 'vx', 'vy', 'length', 'width', 'height')


@dataclass(slots=True)
class Track:
    token: str  # 16 hex chars
    category: str  # nuPlan category name: vehicle, pedestrian, bicycle, traffic_cone, ...
    length: float
    width: float
    height: float


@dataclass(slots=True)
class Scene:
    """A scene: a contiguous frame range with its route (roadblock fids) and goal frame."""

    name: str
    first_frame: int
    last_frame: int  # inclusive
    roadblock_ids: list[str]
    goal_frame: int | None  # frame whose ego pose is the mission goal


@dataclass(slots=True)
class ScenarioTag:
    frame: int
    type: str  # one of the 14 challenge types (or any nuPlan tag)
    agent_track: int | None = None


@dataclass(slots=True)
class LogData:
    log_name: str
    map_name: str  # log.map_version: the map (the maps root's location), e.g. 'us-nv-las-vegas-strip'
    location: str  # log.location: the area, e.g. 'las_vegas'
    vehicle_name: str = 'lilo-synthetic'
    date: str = '2021-06-01'
    timestamps_us: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # (F,)
    ego: np.ndarray = field(default_factory=lambda: np.zeros((0, len(EGO_COLUMNS))))  # (F, 8)
    tracks: list[Track] = field(default_factory=list)
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, len(BOX_COLUMNS))))  # (M, 11)
    #: (frame index, lane_connector fid, 'green' | 'yellow' | 'red' | 'unknown')
    traffic_lights: list[tuple[int, int, str]] = field(default_factory=list)
    scenes: list[Scene] = field(default_factory=list)
    tags: list[ScenarioTag] = field(default_factory=list)
