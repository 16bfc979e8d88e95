"""nuPlan's collision classification, fault rules and collision energy, vectorised.

Shared by the CLS-NR metric ``no_ego_at_fault_collisions`` (lilo_sim_bridge.metrics) and PDM-Closed's scorer.
The devkit (``no_ego_at_fault_collisions.py``, ``collision_utils.py``, ``observation/idm/utils.py``) tests
the cases in this order — the first that holds wins:

1. ego speed <= 0.05 m/s                                   -> STOPPED_EGO
2. the track is a static object or its speed <= 0.05 m/s   -> STOPPED_TRACK
3. the track centre lies > 150 deg from the ego heading,
   seen from the ego rear axle                             -> ACTIVE_REAR
4. the ego front-bumper segment (corners FL-FR) touches
   the track box                                           -> ACTIVE_FRONT
5. otherwise                                               -> ACTIVE_LATERAL

The enum values follow the devkit's ``CollisionType`` (note ACTIVE_FRONT = 2 comes before ACTIVE_REAR = 3 in
value, although REAR is tested first).

At fault: ACTIVE_FRONT and STOPPED_TRACK always; ACTIVE_LATERAL only when the ego was not in common or
connected lane objects at that time (lane change, off the lane graph). STOPPED_EGO and ACTIVE_REAR never.

Every function broadcasts over leading dimensions, so a caller may pass one ego against N tracks, or
(proposals x tracks) pairs.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import shapely

from lilo_common.geometry import FRONT_LEFT, FRONT_RIGHT
from lilo_common.state import AgentType

#: Speed below which ego and tracks count as stopped in the collision classification [m/s].
STOPPED_SPEED_THRESHOLD = 5e-2
#: A track whose centre is more than this angle off the ego heading is behind the ego [deg].
BEHIND_ANGLE_DEG = 150.0
#: A track within this angle of the ego heading is ahead of the ego (the TTC filter) [deg].
AHEAD_ANGLE_DEG = 30.0
#: Vehicle masses of the delta-v energy statistic [kg].
EGO_MASS_KG = 2000.0
AGENT_MASS_KG = 2000.0


class CollisionType(IntEnum):
    """nuPlan's CollisionType values."""

    STOPPED_EGO = 0
    STOPPED_TRACK = 1
    ACTIVE_FRONT = 2
    ACTIVE_REAR = 3
    ACTIVE_LATERAL = 4


#: Track-type groups of the collision score and their allowed at-fault counts (yaml: vru 0, vehicle 0, object 1).
VRU_TYPES = (AgentType.PEDESTRIAN, AgentType.BICYCLE)
VEHICLE_TYPES = (AgentType.VEHICLE,)
OBJECT_TYPES = (AgentType.TRAFFIC_CONE, AgentType.BARRIER, AgentType.CZONE_SIGN, AgentType.GENERIC_OBJECT)
COLLISION_GROUPS = {'vru': VRU_TYPES, 'vehicle': VEHICLE_TYPES, 'object': OBJECT_TYPES}
MAX_AT_FAULT = {'vru': 0, 'vehicle': 0, 'object': 1}


def relative_angle(ego_pose, points) -> np.ndarray:
    """Angle [0, pi] between the ego heading and the direction from the ego to each point.

    ``ego_pose`` (..., 3) is the rear-axle pose (x, y, heading); ``points`` (..., 2). A point exactly at the
    ego position has no direction: its angle is NaN, which is neither ahead nor behind (as in the devkit).
    """
    ego_pose = np.asarray(ego_pose, dtype=float)
    points = np.asarray(points, dtype=float)
    d = points[..., :2] - ego_pose[..., :2]
    norm = np.hypot(d[..., 0], d[..., 1])
    with np.errstate(invalid='ignore', divide='ignore'):
        cos = (np.cos(ego_pose[..., 2]) * d[..., 0] + np.sin(ego_pose[..., 2]) * d[..., 1]) / norm
    return np.arccos(np.clip(cos, -1.0, 1.0))


def is_behind(ego_pose, points, angle_deg: float = BEHIND_ANGLE_DEG) -> np.ndarray:
    """nuPlan's ``is_agent_behind``: relative angle > ``angle_deg``."""
    with np.errstate(invalid='ignore'):
        return relative_angle(ego_pose, points) > np.deg2rad(angle_deg)


def is_ahead(ego_pose, points, angle_deg: float = AHEAD_ANGLE_DEG) -> np.ndarray:
    """nuPlan's ``is_agent_ahead``: relative angle < ``angle_deg``."""
    with np.errstate(invalid='ignore'):
        return relative_angle(ego_pose, points) < np.deg2rad(angle_deg)


def is_track_stopped(track_speed, track_is_agent, threshold: float = STOPPED_SPEED_THRESHOLD) -> np.ndarray:
    """Static objects are always stopped; agents when their speed is <= ``threshold``."""
    return ~np.asarray(track_is_agent, dtype=bool) | (np.asarray(track_speed, dtype=float) <= threshold)


def front_bumper_touches(ego_corners, track_corners) -> np.ndarray:
    """Whether the ego front-bumper segment (corners FL-FR) intersects each track box (shapely, vectorised)."""
    ego_corners = np.asarray(ego_corners, dtype=float)
    track_corners = np.asarray(track_corners, dtype=float)
    bumper = np.stack([ego_corners[..., FRONT_LEFT, :], ego_corners[..., FRONT_RIGHT, :]], -2)
    shape = np.broadcast_shapes(bumper.shape[:-2], track_corners.shape[:-2])
    bumper = np.broadcast_to(bumper, shape + (2, 2))
    track_corners = np.broadcast_to(track_corners, shape + (4, 2))
    return shapely.intersects(shapely.linestrings(bumper), shapely.polygons(track_corners))


def boxes_overlap(corners_a, corners_b) -> np.ndarray:
    """Whether oriented boxes (..., 4, 2) overlap or touch (separating-axis test), broadcasting.

    Same answer as shapely ``intersects`` on the two rectangles, without building geometries.
    """
    a = np.asarray(corners_a, dtype=float)
    b = np.asarray(corners_b, dtype=float)
    shape = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    a = np.broadcast_to(a, shape + (4, 2))
    b = np.broadcast_to(b, shape + (4, 2))
    # Edge directions 0-1 and 1-2 of each rectangle; their normals are the candidate separating axes.
    edges = np.concatenate([a[..., 1:3, :] - a[..., 0:2, :], b[..., 1:3, :] - b[..., 0:2, :]], -2)
    axes = np.stack([-edges[..., 1], edges[..., 0]], -1)  # (..., 4, 2)
    pa = np.einsum('...kd,...cd->...kc', axes, a)  # (..., 4 axes, 4 corners)
    pb = np.einsum('...kd,...cd->...kc', axes, b)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~np.any(separated, axis=-1)


def classify_collisions(
    ego_pose,
    ego_speed,
    ego_corners,
    track_xy,
    track_speed,
    track_is_agent,
    track_corners,
    stopped_speed_threshold: float = STOPPED_SPEED_THRESHOLD,
) -> np.ndarray:
    """CollisionType (int8 array) of each (ego, track) pair that is known to be in collision.

    ``ego_pose`` (..., 3) rear axle, ``ego_speed`` (...,), ``ego_corners`` (..., 4, 2) footprint (FL, RL, RR,
    FR); ``track_xy`` (..., 2) box centres, ``track_speed`` (...,), ``track_is_agent`` (...,) bool,
    ``track_corners`` (..., 4, 2). All broadcast against each other.
    """
    ego_stopped = np.asarray(ego_speed, dtype=float) <= stopped_speed_threshold
    track_stopped = is_track_stopped(track_speed, track_is_agent, stopped_speed_threshold)
    rear = is_behind(ego_pose, track_xy)
    shape = np.broadcast_shapes(ego_stopped.shape, track_stopped.shape, rear.shape)
    front = front_bumper_touches(ego_corners, track_corners)
    out = np.full(np.broadcast_shapes(shape, front.shape), CollisionType.ACTIVE_LATERAL, dtype=np.int8)
    # Assign from the last rule to the first so that the earliest matching rule wins.
    out[np.broadcast_to(front, out.shape)] = CollisionType.ACTIVE_FRONT
    out[np.broadcast_to(rear, out.shape)] = CollisionType.ACTIVE_REAR
    out[np.broadcast_to(track_stopped, out.shape)] = CollisionType.STOPPED_TRACK
    out[np.broadcast_to(ego_stopped, out.shape)] = CollisionType.STOPPED_EGO
    return out


def is_at_fault(collision_types, ego_in_common_or_connected_lanes) -> np.ndarray:
    """nuPlan's at-fault rule for classified collisions (broadcasts)."""
    t = np.asarray(collision_types)
    lateral_fault = (t == CollisionType.ACTIVE_LATERAL) & ~np.asarray(ego_in_common_or_connected_lanes, dtype=bool)
    return (t == CollisionType.ACTIVE_FRONT) | (t == CollisionType.STOPPED_TRACK) | lateral_fault


def collision_delta_v(
    ego_speed,
    ego_heading,
    track_speed,
    track_heading,
    track_is_agent,
    ego_mass: float = EGO_MASS_KG,
    agent_mass: float = AGENT_MASS_KG,
) -> np.ndarray:
    """The devkit's collision energy: m_a/(m_a+m_e)·sqrt(v_e² + v_a² − 2·v_e·v_a·cos(ψ_e − ψ_a)).

    Static objects have speed 0. Reporting only; the score uses the counts.
    """
    v_e = np.asarray(ego_speed, dtype=float)
    v_a = np.where(np.asarray(track_is_agent, dtype=bool), np.asarray(track_speed, dtype=float), 0.0)
    rel2 = v_e**2 + v_a**2 - 2.0 * v_e * v_a * np.cos(np.asarray(ego_heading) - np.asarray(track_heading))
    return agent_mass / (agent_mass + ego_mass) * np.sqrt(np.maximum(rel2, 0.0))


def collision_group(agent_type: int) -> str:
    """'vru', 'vehicle' or 'object' for an AgentType value."""
    for name, types in COLLISION_GROUPS.items():
        if agent_type in types:
            return name
    raise ValueError(f'agent type {agent_type!r} belongs to no collision group')


def at_fault_collision_score(counts: dict[str, int], max_at_fault: dict[str, int] = MAX_AT_FAULT) -> float:
    """1 without at-fault collisions, else Π_group max(0, 1 − n_g/(thr_g + 1)) -> {0, 0.5, 1} with the defaults."""
    if sum(counts.values()) == 0:
        return 1.0
    score = 1.0
    for group, thr in max_at_fault.items():
        score *= max(0.0, 1.0 - counts.get(group, 0) / (thr + 1))
    return float(score)
