"""The scene as ROS display messages: ``tf2_msgs/TFMessage`` (map -> base_link) and
``visualization_msgs/MarkerArray`` (lanes, crosswalks, route, agents, ego, the chosen trajectory, the
behavior in use with its rationale), so a graph or a recorded bag opens in Foxglove or RViz as a moving scene.

Pure functions from core types to typestore messages; the viz node (:mod:`lilo_bringup.viz_node`) only
wires topics to them. Map markers go out once per scenario (latched), scene markers once per tick. Each array
starts with one DELETEALL per namespace it draws in (:data:`SCENE_NAMESPACES`, :data:`MAP_NAMESPACES`): RViz2
and Foxglove delete only the markers of a DELETEALL's own namespace when it names one, so a DELETEALL in a
namespace that holds nothing left the previous tick's agents on screen. An agent's marker id comes from its
track id (:func:`track_marker_id`), so a display sees the same object keep its marker from tick to tick.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from lilo_common.maps.map_api import MapAPI
from lilo_common.messages.codecs import BASE_LINK, MAP_FRAME, header
from lilo_common.messages.typestore import make
from lilo_common.planning import Trajectory
from lilo_common.state import AgentType, EgoState, TrackedObjects
from lilo_common.vehicle import PACIFICA, VehicleParameters

MARKER = 'visualization_msgs/msg/Marker'
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'
CUBE, LINE_STRIP, TEXT = 1, 4, 9
ADD, DELETEALL = 0, 3
#: Metres around the ego that the map markers cover (nuPlan's planners look about 100 m ahead).
MAP_RADIUS_M = 120.0
#: The namespaces each array draws in; each array clears exactly these.
SCENE_NAMESPACES = ('agents', 'ego', 'trajectory', 'behavior')
MAP_NAMESPACES = ('route', 'lanes', 'crosswalks')

COLORS = {
    'lane': (0.55, 0.55, 0.55, 0.8),
    'route': (0.25, 0.55, 1.0, 0.9),
    'crosswalk': (0.95, 0.95, 0.95, 0.8),
    'ego': (0.1, 0.8, 0.3, 0.9),
    'trajectory': (0.1, 1.0, 0.3, 1.0),
    'text': (1.0, 1.0, 1.0, 1.0),
    AgentType.VEHICLE: (0.95, 0.6, 0.1, 0.8),
    AgentType.PEDESTRIAN: (0.9, 0.2, 0.7, 0.9),
    AgentType.BICYCLE: (0.2, 0.8, 0.9, 0.9),
}
STATIC_COLOR = (0.6, 0.6, 0.3, 0.7)


def quaternion(heading: float):
    return make('geometry_msgs/msg/Quaternion', z=math.sin(heading / 2.0), w=math.cos(heading / 2.0))


def _color(rgba):
    r, g, b, a = rgba
    return make('std_msgs/msg/ColorRGBA', r=float(r), g=float(g), b=float(b), a=float(a))


def _points(xy, z: float = 0.0):
    return [make('geometry_msgs/msg/Point', x=float(x), y=float(y), z=z) for x, y in np.asarray(xy, dtype=float)]


def _marker(hdr, ns: str, mid: int, kind: int, **fields):
    return make(MARKER, header=hdr, ns=ns, id=mid, type=kind, action=ADD, **fields)


def _delete_all(hdr, namespaces) -> list:
    return [make(MARKER, header=hdr, ns=ns, id=0, action=DELETEALL) for ns in namespaces]


def track_marker_id(track_id: str) -> int:
    """A marker id (int32, non-negative) for a track id, the same in every frame and every process."""
    return int.from_bytes(hashlib.blake2b(track_id.encode(), digest_size=4).digest(), 'big') & 0x7FFFFFFF


def _track_ids(track_ids) -> list[int]:
    """Each track's marker id; on the rare collision of two tracks in one frame, the next free id (the later
    track, in track-id order, so the choice does not depend on the objects' order in the frame)."""
    ids: dict[str, int] = {}
    used: set[int] = set()
    for track in sorted(set(track_ids)):
        mid = track_marker_id(track)
        while mid in used:
            mid = (mid + 1) & 0x7FFFFFFF
        ids[track] = mid
        used.add(mid)
    return [ids[t] for t in track_ids]


def _pose(x: float, y: float, z: float, heading: float):
    return make(
        'geometry_msgs/msg/Pose',
        position=make('geometry_msgs/msg/Point', x=x, y=y, z=z),
        orientation=quaternion(heading),
    )


def _line(hdr, ns, mid, xy, rgba, width, z=0.0):
    return _marker(
        hdr,
        ns,
        mid,
        LINE_STRIP,
        pose=_pose(0.0, 0.0, 0.0, 0.0),
        scale=make('geometry_msgs/msg/Vector3', x=width),
        color=_color(rgba),
        points=_points(xy, z),
    )


def _box(hdr, ns, mid, x, y, heading, length, width, height, rgba):
    return _marker(
        hdr,
        ns,
        mid,
        CUBE,
        pose=_pose(float(x), float(y), float(height) / 2.0, float(heading)),
        scale=make('geometry_msgs/msg/Vector3', x=float(length), y=float(width), z=float(height)),
        color=_color(rgba),
    )


def ego_transform(ego: EgoState):
    """map -> base_link (the rear axle) at the ego state's time."""
    transform = make(
        'geometry_msgs/msg/TransformStamped',
        header=header(ego.time_us, MAP_FRAME),
        child_frame_id=BASE_LINK,
        transform=make(
            'geometry_msgs/msg/Transform',
            translation=make('geometry_msgs/msg/Vector3', x=float(ego.x), y=float(ego.y)),
            rotation=quaternion(float(ego.heading)),
        ),
    )
    return make(TF_MESSAGE, transforms=[transform])


def map_markers(map_api: MapAPI, center_xy, route_roadblock_ids, time_us: int, radius: float = MAP_RADIUS_M) -> object:
    """Lane and connector centrelines near ``center_xy`` (route lanes highlighted) and crosswalk outlines."""
    hdr = header(time_us)
    route = set(route_roadblock_ids)
    markers = _delete_all(hdr, MAP_NAMESPACES)
    ids = sorted(map_api.objects_within(center_xy, radius, 'lanes')) + sorted(
        map_api.objects_within(center_xy, radius, 'lane_connectors')
    )
    for i, edge_id in enumerate(ids):
        edge = map_api.edge(edge_id)
        on_route = edge.roadblock_id in route
        markers.append(
            _line(
                hdr, 'route' if on_route else 'lanes', i, edge.baseline.xy, COLORS['route' if on_route else 'lane'], 0.3
            )
        )
    for i, cid in enumerate(sorted(map_api.objects_within(center_xy, radius, 'crosswalks'))):
        ring = np.asarray(map_api.crosswalks[cid].polygon.exterior.coords)[:, :2]
        markers.append(_line(hdr, 'crosswalks', i, ring, COLORS['crosswalk'], 0.2))
    return make(MARKER_ARRAY, markers=markers)


def scene_markers(
    ego: EgoState,
    objects: TrackedObjects,
    trajectory: Trajectory | None,
    behavior_text: str,
    vehicle: VehicleParameters = PACIFICA,
) -> object:
    """One tick: every tracked object as a box (its marker id from its track id), the ego box, the chosen
    trajectory, the behavior as text."""
    hdr = header(ego.time_us)
    markers = _delete_all(hdr, SCENE_NAMESPACES)
    for i, mid in enumerate(_track_ids(objects.track_tokens)):
        x, y, heading = objects.pose[i]
        length, width, height = objects.size[i]
        rgba = COLORS.get(AgentType(int(objects.types[i])), STATIC_COLOR)
        markers.append(_box(hdr, 'agents', mid, x, y, heading, length, width, max(height, 0.5), rgba))
    cx, cy, heading = ego.center(vehicle)
    markers.append(_box(hdr, 'ego', 0, cx, cy, heading, vehicle.length, vehicle.width, vehicle.height, COLORS['ego']))
    if trajectory is not None:
        markers.append(_line(hdr, 'trajectory', 0, trajectory.states[:, :2], COLORS['trajectory'], 0.4, z=0.2))
    if behavior_text:
        markers.append(
            _marker(
                hdr,
                'behavior',
                0,
                TEXT,
                pose=_pose(cx, cy, 4.0, 0.0),
                scale=make('geometry_msgs/msg/Vector3', z=1.5),
                color=_color(COLORS['text']),
                text=behavior_text,
            )
        )
    return make(MARKER_ARRAY, markers=markers)
