"""Scene tensors in the ego frame: lanes M_R, crosswalks M_C, route lanes M_L, agent history H, ego history.

All positions are in the frame of the current ego rear-axle pose (x forward, y left), headings relative to
the ego heading and wrapped to [-pi, pi). Rows are ordered nearest first (distance from the ego to the
closest point of the polyline / to the agent's current centre); unused rows are zero with a False mask.

A lane or connector that reaches into the query radius contributes the part of its centreline between the
first and the last of its points inside the radius, resampled to ``lane_points`` equally spaced waypoints.
Channel layouts: :data:`lilo_perception.config.LANE_CHANNELS`, ``POLYLINE_CHANNELS``, ``AGENT_CHANNELS``,
``EGO_CHANNELS``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lilo_common.geometry import normalize_angle, to_local
from lilo_common.scenario import INTERVAL_S, Scenario
from lilo_common.state import AgentType, EgoState, TrackedObjects, TrafficLights, TrafficLightStatus
from lilo_perception.config import AGENT_CHANNELS, EGO_CHANNELS, LANE_CHANNELS, POLYLINE_CHANNELS, PerceptionConfig
from lilo_perception.map_index import MapIndex, map_index_for

#: Keys of :meth:`SceneTensors.arrays` (the encoder's inputs and the feature cache's columns).
ARRAY_KEYS = (
    'lanes',
    'lanes_mask',
    'crosswalks',
    'crosswalks_mask',
    'route_lanes',
    'route_lanes_mask',
    'agents',
    'agents_mask',
    'ego',
    'ego_mask',
)

_TL_CHANNEL = {
    TrafficLightStatus.GREEN: 3,
    TrafficLightStatus.YELLOW: 4,
    TrafficLightStatus.RED: 5,
    TrafficLightStatus.UNKNOWN: 6,
}


@dataclass
class SceneTensors:
    lanes: np.ndarray  # (max_lanes, lane_points, 7)
    lanes_mask: np.ndarray  # (max_lanes, lane_points) bool
    crosswalks: np.ndarray  # (max_crosswalks, crosswalk_points, 3)
    crosswalks_mask: np.ndarray
    route_lanes: np.ndarray  # (max_route_lanes, route_lane_points, 3)
    route_lanes_mask: np.ndarray
    agents: np.ndarray  # (max_agents, history_steps, 11), last step = now
    agents_mask: np.ndarray  # (max_agents, history_steps) bool
    ego: np.ndarray  # (history_steps, 8)
    ego_mask: np.ndarray  # (history_steps,) bool
    lane_ids: list[str] = field(default_factory=list)
    crosswalk_ids: list[str] = field(default_factory=list)
    route_lane_ids: list[str] = field(default_factory=list)
    agent_tokens: list[str] = field(default_factory=list)
    agent_types: list[int] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ARRAY_KEYS}


def _circle_crossing(index: MapIndex, flat, inner, outer, bound, origin, radius) -> np.ndarray:
    """Arc length where the centreline leaves the radius between sample ``inner`` (inside) and ``outer``.

    Solving the crossing exactly (instead of stopping at the last sample inside) keeps the clipped lane
    independent of where the cache's samples happen to fall, so the tensors are invariant to rigid motion.
    Where ``inner`` is the edge's own end (``bound``), the edge ends inside the radius.
    """
    at_end = inner == bound
    outer = np.where(at_end, inner, outer)
    p_in, p_out = index.xy[flat[inner]], index.xy[flat[outer]]
    d = p_out - p_in
    f = p_in - np.asarray(origin[:2])
    a = np.maximum(np.sum(d * d, axis=1), 1e-12)
    b = np.sum(f * d, axis=1)
    c = np.sum(f * f, axis=1) - radius * radius
    t = np.clip((-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a, 0.0, 1.0)
    s_in, s_out = index.s[flat[inner]], index.s[flat[outer]]
    return np.where(at_end, s_in, s_in + t * (s_out - s_in))


def _select_polylines(
    index: MapIndex, candidates: np.ndarray, origin, radius: float, k: int, points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest ``k`` candidate edges reaching into the radius: (edge idx, global xy (k,P,2), heading (k,P))."""
    if len(candidates) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, points, 2)), np.zeros((0, points))
    counts = index.counts[candidates]
    starts = index.offsets[candidates]
    seg_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    flat = np.repeat(starts - seg_start, counts) + np.arange(counts.sum())
    d2 = np.sum((index.xy[flat] - np.asarray(origin[:2])) ** 2, axis=1)
    inside = d2 <= radius * radius
    dmin = np.minimum.reduceat(d2, seg_start)
    pos = np.arange(len(flat))
    first = np.minimum.reduceat(np.where(inside, pos, len(flat)), seg_start)
    last = np.maximum.reduceat(np.where(inside, pos, -1), seg_start)
    ok = last >= 0
    order = np.flatnonzero(ok)[np.argsort(dmin[ok], kind='stable')][:k]
    chosen = candidates[order]
    seg_end = seg_start + counts - 1
    s_lo = _circle_crossing(index, flat, first[order], first[order] - 1, seg_start[order], origin, radius)
    s_hi = _circle_crossing(index, flat, last[order], last[order] + 1, seg_end[order], origin, radius)
    t = np.linspace(0.0, 1.0, points)
    s_grid = s_lo[:, None] + (s_hi - s_lo)[:, None] * t[None]
    xy, h = index.sample(chosen, s_grid)
    return chosen, xy, h


def _map_tensors(index: MapIndex, origin, lights: TrafficLights, route_roadblock_ids, cfg: PerceptionConfig) -> dict:
    ox, oy, oh = origin
    r = cfg.radius_m
    box = index.bbox
    near = np.flatnonzero((box[:, 0] <= ox + r) & (box[:, 2] >= ox - r) & (box[:, 1] <= oy + r) & (box[:, 3] >= oy - r))
    out = {}

    idx, xy, h = _select_polylines(index, near, origin, r, cfg.max_lanes, cfg.lane_points)
    lanes = np.zeros((cfg.max_lanes, cfg.lane_points, len(LANE_CHANNELS)), dtype=np.float32)
    n = len(idx)
    lanes[:n, :, :2] = to_local(xy, origin)
    lanes[:n, :, 2] = normalize_angle(h - oh)
    ids = [index.edge_ids[i] for i in idx]
    for row, eid in enumerate(ids):
        status = lights.get(eid)
        if status is not None:
            lanes[row, :, _TL_CHANNEL[TrafficLightStatus(status)]] = 1.0
    mask = np.zeros((cfg.max_lanes, cfg.lane_points), dtype=bool)
    mask[:n] = True
    out.update(lanes=lanes, lanes_mask=mask, lane_ids=ids)

    route = index.route_edges(route_roadblock_ids)
    route_near = np.intersect1d(route, near, assume_unique=True)
    idx, xy, h = _select_polylines(index, route_near, origin, r, cfg.max_route_lanes, cfg.route_lane_points)
    route_t = np.zeros((cfg.max_route_lanes, cfg.route_lane_points, len(POLYLINE_CHANNELS)), dtype=np.float32)
    n = len(idx)
    route_t[:n, :, :2] = to_local(xy, origin)
    route_t[:n, :, 2] = normalize_angle(h - oh)
    mask = np.zeros((cfg.max_route_lanes, cfg.route_lane_points), dtype=bool)
    mask[:n] = True
    out.update(route_lanes=route_t, route_lanes_mask=mask, route_lane_ids=[index.edge_ids[i] for i in idx])

    cw = np.zeros((cfg.max_crosswalks, cfg.crosswalk_points, len(POLYLINE_CHANNELS)), dtype=np.float32)
    mask = np.zeros((cfg.max_crosswalks, cfg.crosswalk_points), dtype=bool)
    cw_ids: list[str] = []
    if len(index.crosswalk_ids):
        d = np.sqrt(np.min(np.sum((index.crosswalk_xy - np.array([ox, oy])) ** 2, axis=-1), axis=1))
        keep = np.flatnonzero(d <= r)
        keep = keep[np.argsort(d[keep], kind='stable')][: cfg.max_crosswalks]
        n = len(keep)
        cw[:n, :, :2] = to_local(index.crosswalk_xy[keep], origin)
        cw[:n, :, 2] = normalize_angle(index.crosswalk_heading[keep] - oh)
        mask[:n] = True
        cw_ids = [index.crosswalk_ids[i] for i in keep]
    out.update(crosswalks=cw, crosswalks_mask=mask, crosswalk_ids=cw_ids)
    return out


def _agent_tensors(objects: list[TrackedObjects], origin, cfg: PerceptionConfig) -> dict:
    """H: the nearest agents of the last frame, tracked back through the earlier frames by track token."""
    T, N = cfg.history_steps, cfg.max_agents
    agents = np.zeros((N, T, len(AGENT_CHANNELS)), dtype=np.float32)
    mask = np.zeros((N, T), dtype=bool)
    current = objects[-1]
    is_agent = current.types <= AgentType.BICYCLE
    d = np.hypot(current.pose[:, 0] - origin[0], current.pose[:, 1] - origin[1])
    cand = np.flatnonzero(is_agent & (d <= cfg.radius_m))
    chosen = cand[np.argsort(d[cand], kind='stable')][:N]
    tokens = [current.track_tokens[i] for i in chosen]
    types = current.types[chosen].astype(int)
    n = len(chosen)
    if n == 0:
        return dict(agents=agents, agents_mask=mask, agent_tokens=[], agent_types=[])
    row_of = {tok: r for r, tok in enumerate(tokens)}
    pose = np.zeros((n, T, 3))
    vel = np.zeros((n, T, 2))
    size = np.zeros((n, T, 2))
    offset = T - len(objects)
    for t, frame in enumerate(objects):
        rows, cols = [], []
        for j, tok in enumerate(frame.track_tokens):
            r = row_of.get(tok)
            if r is not None:
                rows.append(r)
                cols.append(j)
        if rows:
            pose[rows, t + offset] = frame.pose[cols]
            vel[rows, t + offset] = frame.velocity[cols]
            size[rows, t + offset] = frame.size[cols, :2]
            mask[rows, t + offset] = True
    oh = origin[2]
    c, s = np.cos(oh), np.sin(oh)
    local_h = normalize_angle(pose[..., 2] - oh)
    yaw_rate = np.zeros((n, T))
    both = mask[:n, 1:] & mask[:n, :-1]
    yaw_rate[:, 1:] = np.where(both, normalize_angle(np.diff(pose[..., 2], axis=1)) / INTERVAL_S, 0.0)
    feats = np.concatenate(
        [
            to_local(pose[..., :2], origin),
            local_h[..., None],
            (vel[..., 0] * c + vel[..., 1] * s)[..., None],
            (-vel[..., 0] * s + vel[..., 1] * c)[..., None],
            yaw_rate[..., None],
            size,
            np.broadcast_to((types[:, None, None] == np.arange(3)).astype(float), (n, T, 3)),
        ],
        axis=-1,
    )
    agents[:n] = np.where(mask[:n, :, None], feats, 0.0)
    return dict(agents=agents, agents_mask=mask, agent_tokens=tokens, agent_types=types.tolist())


def _ego_tensor(ego_history: list[EgoState], origin, cfg: PerceptionConfig) -> dict:
    T = cfg.history_steps
    ego = np.zeros((T, len(EGO_CHANNELS)), dtype=np.float32)
    mask = np.zeros(T, dtype=bool)
    arr = np.array([[e.x, e.y, e.heading, e.vx, e.vy, e.ax, e.ay, e.yaw_rate] for e in ego_history])
    n = len(arr)
    ego[T - n :, :2] = to_local(arr[:, :2], origin)
    ego[T - n :, 2] = normalize_angle(arr[:, 2] - origin[2])
    ego[T - n :, 3:] = arr[:, 3:]
    mask[T - n :] = True
    return dict(ego=ego, ego_mask=mask)


def build_scene_tensors(
    index: MapIndex,
    ego_history: list[EgoState],
    object_history: list[TrackedObjects],
    traffic_lights: TrafficLights,
    route_roadblock_ids,
    cfg: PerceptionConfig,
) -> SceneTensors:
    """Scene tensors of the last state of the histories (oldest first; at most ``history_steps`` used)."""
    T = cfg.history_steps
    ego_history = list(ego_history)[-T:]
    object_history = list(object_history)[-T:]
    now = ego_history[-1]
    origin = (now.x, now.y, now.heading)
    parts = {}
    parts.update(_map_tensors(index, origin, traffic_lights, [str(r) for r in route_roadblock_ids], cfg))
    parts.update(_agent_tensors(object_history, origin, cfg))
    parts.update(_ego_tensor(ego_history, origin, cfg))
    return SceneTensors(**parts)


def scenario_tensors(
    scenario: Scenario, iteration: int, cfg: PerceptionConfig, index: MapIndex | None = None
) -> SceneTensors:
    """Scene tensors of a scenario at ``iteration`` (0 = the first simulated step; history is before it)."""
    if index is None:
        index = map_index_for(scenario.map_api, cfg.dense_spacing_m, cfg.crosswalk_points)
    k = scenario.history_len + int(iteration)
    if not 0 <= k < len(scenario.ego_states):
        raise IndexError(
            f'scenario {scenario.token}: iteration {iteration} outside '
            f'[{-scenario.history_len}, {scenario.num_iterations - 1}]'
        )
    lo = max(0, k - cfg.history_steps + 1)
    return build_scene_tensors(
        index,
        scenario.ego_states[lo : k + 1],
        scenario.tracked_objects[lo : k + 1],
        scenario.traffic_lights[k],
        scenario.route_roadblock_ids,
        cfg,
    )
