"""Situation -> simulated rollout -> :class:`LogData` with the structure nuPlan's scenario discovery accepts.

A log holds 361 frames at 20 Hz and five scenes: nuPlan never uses the first two and the last two scenes of
a log, so the tagged anchor frame lies in the third. Every scene carries the ego's route (roadblock fids
in driving order, from the one under the ego at the first frame to the end of its path) and the last frame
as its goal. Boxes are kept for objects within :data:`BOX_RANGE_M` of the ego, as a lidar would see them,
and traffic-light statuses for the intersections within the same range.
"""

from __future__ import annotations

import zlib

import numpy as np

from lilo_common.nuplan_db.log_data import BOX_COLUMNS, LogData, ScenarioTag, Scene, Track
from lilo_common.nuplan_db.writer import make_tokens
from lilo_scenarios.situations import ANCHOR_FRAME, NUM_FRAMES, Situation, light_status
from lilo_scenarios.traffic import DT, Rollout

BOX_RANGE_M = 110.0
#: Scene boundaries (first frames); the anchor (frame 110) lies in scene 2, the only valid one.
SCENE_STARTS = (0, 20, 40, 200, 280)
_EPOCH_US = 1_622_548_800_000_000  # 2021-06-01 12:00 UTC, like nuPlan's logging period


def ego_columns(rollout: Rollout) -> np.ndarray:
    """(F, 8) ego rows: rear-axle pose, body-frame velocity and acceleration (lateral = v * yaw rate)."""
    pose, v, a = rollout.pose[0], rollout.speed[0], rollout.accel[0]
    heading = np.unwrap(pose[:, 2])
    yaw_rate = np.gradient(heading, DT)
    ego = np.zeros((len(v), 8))
    ego[:, 0], ego[:, 1], ego[:, 3] = pose[:, 0], pose[:, 1], pose[:, 2]
    ego[:, 4], ego[:, 6], ego[:, 7] = v, a, v * yaw_rate
    return ego


def build_log(sit: Situation, rollout: Rollout, log_name: str) -> LogData:
    status = light_status(sit)
    ego = ego_columns(rollout)
    start_us = _EPOCH_US + (zlib.crc32(log_name.encode()) % 5_000_000) * 1_000_000
    timestamps = start_us + np.arange(NUM_FRAMES, dtype=np.int64) * 50_000
    ego_xy = ego[:, :2]
    tracks: list[Track] = []
    rows: list[np.ndarray] = []
    frames = np.arange(NUM_FRAMES, dtype=float)
    track_tokens = make_tokens(log_name, 'track', len(sit.vehicles) + len(sit.pedestrians) + len(sit.statics))

    def add(category, dims, xy, heading, vel, visible=None):
        near = np.linalg.norm(xy - ego_xy, axis=1) < BOX_RANGE_M
        if visible is not None:
            near &= visible
        if not near.any():
            return
        idx = len(tracks)
        tracks.append(Track(track_tokens[idx].hex(), category, *dims))
        block = np.zeros((int(near.sum()), len(BOX_COLUMNS)))
        block[:, 0], block[:, 1] = frames[near], idx
        block[:, 2:4], block[:, 4] = xy[near], dims[2] / 2
        block[:, 5], block[:, 6:8] = heading[near], vel[near]
        block[:, 8:11] = dims
        rows.append(block)

    for i, veh in enumerate(sit.vehicles[1:], start=1):
        pose, v = rollout.pose[i], rollout.speed[i]
        vel = np.stack([v * np.cos(pose[:, 2]), v * np.sin(pose[:, 2])], -1)
        # Vehicles that reach the end of their path at the map edge leave the log there.
        visible = None if veh.parked else rollout.s[i] < veh.path.length - 0.5
        add(veh.category, (veh.length, veh.width, veh.height), pose[:, :2], pose[:, 2], vel, visible)
    for ped in sit.pedestrians:
        vel = np.stack([ped.speed * np.cos(ped.heading), ped.speed * np.sin(ped.heading)], -1)
        add(ped.category, ped.size, ped.xy, ped.heading, vel)
    for obj in sit.statics:
        xy = np.tile([obj.x, obj.y], (NUM_FRAMES, 1))
        add(
            obj.category,
            (obj.length, obj.width, obj.height),
            xy,
            np.full(NUM_FRAMES, obj.heading),
            np.zeros((NUM_FRAMES, 2)),
        )
    boxes = np.vstack(rows) if rows else np.zeros((0, len(BOX_COLUMNS)))
    boxes = boxes[np.lexsort((boxes[:, 1], boxes[:, 0]))]

    # Like a perception stack, the log reports the lights of intersections within sensor range only; writing
    # every signal of the town at every frame made the lights 90 % of a log's size.
    connectors = sorted(sit.net.signalized_connectors(), key=lambda e: e.id)
    in_range = {
        iid: np.linalg.norm(ego_xy - inter.center[:2], axis=1) < BOX_RANGE_M
        for iid, inter in sit.net.intersections.items()
    }
    lights = [
        (frame, conn.id, str(status[(conn.intersection, conn.signal_slot)][frame]))
        for frame in range(NUM_FRAMES)
        for conn in connectors
        if in_range[conn.intersection][frame]
    ]

    route = route_roadblocks(sit, float(rollout.s[0, 0]))
    last = NUM_FRAMES - 1
    bounds = list(SCENE_STARTS) + [NUM_FRAMES]
    scenes = [
        Scene(f'scene-{k:04d}', bounds[k], bounds[k + 1] - 1, [str(r) for r in route], last)
        for k in range(len(SCENE_STARTS))
    ]
    return LogData(
        log_name=log_name,
        map_name=sit.town,
        location=sit.town,
        timestamps_us=timestamps,
        ego=ego,
        tracks=tracks,
        boxes=boxes,
        traffic_lights=lights,
        scenes=scenes,
        tags=[ScenarioTag(ANCHOR_FRAME, sit.scenario_type)],
    )


def route_roadblocks(sit: Situation, s_start: float) -> list[int]:
    """Roadblock fids of the ego path from the piece under the ego at the first frame to the path's end."""
    out: list[int] = []
    for p in sit.ego.path.pieces:
        if p.s1 < s_start:
            continue
        rb = sit.net.edges[p.edge].roadblock
        if not out or out[-1] != rb:
            out.append(rb)
    return out
