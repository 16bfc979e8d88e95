"""The generator's own view of a town: the lane graph it built, with what the situations need to know.

The map API (lilo_common.maps.map_api) answers the same questions from a written map; the generator keeps
this richer build-time structure (turn kind of each connector, signal slot of each approach, crosswalk
axes, pickup bays) so that situations can be placed without re-deriving it from polygons. Every id here is
the fid the feature gets in the GeoPackage (one counter across layers, so ids never collide).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from lilo_common.geometry import Polyline


@dataclass(slots=True, eq=False)
class Edge:
    """A lane (``kind='lane'``) or a lane connector (``kind='connector'``)."""

    id: int
    kind: str
    roadblock: int
    baseline: Polyline
    width: float
    speed_limit: float
    successors: list[int] = field(default_factory=list)
    predecessors: list[int] = field(default_factory=list)
    lane_index: int = 0
    left: int | None = None
    right: int | None = None
    turn: str | None = None  # connectors: 'straight' | 'left' | 'right'
    intersection: int | None = None  # connectors: the intersection they cross
    signal_slot: int | None = None  # connectors: which phase of the intersection's cycle serves them
    stop_line: int | None = None  # connectors: the stop polygon of their light
    left_boundary: int = 0
    right_boundary: int = 0
    polygon: shapely.Polygon | None = None


@dataclass(slots=True, eq=False)
class Roadblock:
    id: int
    lanes: list[int]  # ordered by lane_index (leftmost first)
    road: int  # index of the road it belongs to (-1: connector group)
    polygon: shapely.Polygon | None = None
    from_roadblock: int | None = None  # lane group connectors only
    to_roadblock: int | None = None
    intersection: int | None = None


@dataclass(slots=True)
class SignalPlan:
    """Split phasing: each approach (slot) gets green, yellow, then all-red, in turn."""

    slots: int
    green_s: float
    yellow_s: float = 3.0
    all_red_s: float = 2.0

    @property
    def slot_s(self) -> float:
        return self.green_s + self.yellow_s + self.all_red_s

    @property
    def cycle_s(self) -> float:
        return self.slots * self.slot_s

    def status(self, slot: int, t: np.ndarray, offset_s: float) -> np.ndarray:
        """'green'/'yellow'/'red' (array of str) of ``slot`` at times ``t`` for a cycle offset."""
        t = np.asarray(t, dtype=float)
        phase = np.mod(t + offset_s, self.cycle_s)
        active = np.floor(phase / self.slot_s).astype(int) == slot
        tau = phase - slot * self.slot_s
        out = np.full(t.shape, 'red', dtype=object)
        out[active & (tau < self.green_s)] = 'green'
        out[active & (tau >= self.green_s) & (tau < self.green_s + self.yellow_s)] = 'yellow'
        return out

    def next_green_start(self, slot: int, t: float, offset_s: float) -> float:
        """Earliest time >= t at which ``slot`` turns green."""
        start = slot * self.slot_s - offset_s
        k = np.ceil((t - start) / self.cycle_s)
        return float(start + k * self.cycle_s)


@dataclass(slots=True, eq=False)
class Intersection:
    id: int
    center: np.ndarray
    polygon: shapely.Polygon
    plan: SignalPlan
    approaches: dict[int, int] = field(default_factory=dict)  # incoming lane id -> signal slot


@dataclass(slots=True, eq=False)
class Crosswalk:
    """A crosswalk: its polygon and the walking axis (curb to curb) across the road."""

    id: int
    polygon: shapely.Polygon
    start: np.ndarray
    end: np.ndarray
    intersection: int | None
    roadblocks: tuple[int, ...]  # the roadblocks it crosses


@dataclass(slots=True, eq=False)
class PickupBay:
    """A pickup/drop-off bay (carpark area) beside the rightmost lane of a roadblock."""

    id: int
    polygon: shapely.Polygon
    lane: int
    s_start: float
    s_end: float
    offset: float  # lateral offset of the bay centre from the lane centre (right < 0)


@dataclass(slots=True, eq=False)
class Road:
    """A two-way road between two ends; ``forward``/``backward`` are its two roadblocks (either may be None);
    ``half_width`` reaches the curb (outer lane edge plus shoulder) on the wider side."""

    index: int
    centreline: Polyline
    half_width: float
    forward: int | None
    backward: int | None
    speed_limit: float
    kind: str  # 'street' | 'arterial' | 'curve'
    segment: shapely.Polygon | None = None  # the road surface, lanes plus shoulders (a road_segments feature)


@dataclass(slots=True, eq=False)
class Network:
    name: str
    version: str
    epsg: int
    edges: dict[int, Edge] = field(default_factory=dict)
    roadblocks: dict[int, Roadblock] = field(default_factory=dict)
    intersections: dict[int, Intersection] = field(default_factory=dict)
    crosswalks: dict[int, Crosswalk] = field(default_factory=dict)
    bays: dict[int, PickupBay] = field(default_factory=dict)
    roads: list[Road] = field(default_factory=list)
    walkways: list[shapely.Polygon] = field(default_factory=list)
    boundaries: dict[int, Polyline] = field(default_factory=dict)
    stop_lines: dict[int, shapely.Polygon] = field(default_factory=dict)

    def lanes(self) -> list[Edge]:
        return [e for e in self.edges.values() if e.kind == 'lane']

    def connectors(self) -> list[Edge]:
        return [e for e in self.edges.values() if e.kind == 'connector']

    def signalized_connectors(self) -> list[Edge]:
        return [e for e in self.connectors() if e.signal_slot is not None]
