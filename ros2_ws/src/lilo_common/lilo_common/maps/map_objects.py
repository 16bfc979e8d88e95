"""Map objects of the nuPlan vector map, as the map API hands them out.

Ids are GeoPackage FIDs as strings (nuPlan's convention). Lanes and lane connectors are both "edges" of the
lane graph: ``incoming_ids``/``outgoing_ids`` name edges of the other kind (a lane's outgoing edges are the
connectors leaving it; a connector's outgoing edge is the lane it enters). Roadblocks (nuPlan lane groups)
and roadblock connectors (lane group connectors) form the coarser graph that routes are written in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import shapely

from lilo_common.geometry import Polyline


@dataclass(slots=True, eq=False)
class Edge:
    """What lanes and lane connectors share: the nodes of the lane graph that a route and a path run on."""

    id: str
    roadblock_id: str
    polygon: shapely.Polygon
    baseline: Polyline
    speed_limit_mps: float | None
    incoming_ids: list[str] = field(default_factory=list)
    outgoing_ids: list[str] = field(default_factory=list)
    left_neighbor_id: str | None = None
    right_neighbor_id: str | None = None
    left_boundary: Polyline | None = None
    right_boundary: Polyline | None = None


@dataclass(slots=True, eq=False)
class Lane(Edge):
    """A lane of a roadblock; ``left/right_neighbor_id`` are the lanes with lane_index -1/+1 in its group."""

    lane_index: int | None = None
    is_connector: ClassVar[bool] = False


@dataclass(slots=True, eq=False)
class LaneConnector(Edge):
    """A lane connector through an intersection or a merge; it has no neighbours (as in nuPlan).

    ``stop_line_ids`` are the stop_polygons its traffic light governs; ``intersection_id`` may be None.
    """

    stop_line_ids: list[str] = field(default_factory=list)
    intersection_id: str | None = None
    is_connector: ClassVar[bool] = True


@dataclass(slots=True, eq=False)
class RoadblockLike:
    """What roadblocks and roadblock connectors share: the nodes of the roadblock graph a route lists."""

    id: str
    polygon: shapely.Polygon
    edge_ids: list[str] = field(default_factory=list)
    incoming_ids: list[str] = field(default_factory=list)
    outgoing_ids: list[str] = field(default_factory=list)


@dataclass(slots=True, eq=False)
class Roadblock(RoadblockLike):
    """A lane group: ``edge_ids`` are its lanes ordered by lane_index (leftmost first); incoming and
    outgoing are the roadblock connectors ending and starting here."""

    is_connector: ClassVar[bool] = False


@dataclass(slots=True, eq=False)
class RoadblockConnector(RoadblockLike):
    """A lane group connector: ``edge_ids`` are its lane connectors; incoming = [from_lane_group_fid],
    outgoing = [to_lane_group_fid]."""

    intersection_id: str | None = None
    is_connector: ClassVar[bool] = True


@dataclass(slots=True, eq=False)
class PolygonObject:
    """A plain polygon feature: crosswalk, intersection, walkway, carpark area, drivable-area piece."""

    id: str
    polygon: shapely.Geometry


@dataclass(slots=True, eq=False)
class StopLine:
    """A stop polygon; ``stop_type`` is nuPlan's StopLineType (maps.map_data.STOP_*)."""

    id: str
    polygon: shapely.Geometry
    stop_type: int
