"""Write a :class:`LogData` as a nuPlan log database (SQLite), atomically and byte-reproducibly.

Tokens are derived from (log name, table, row index) through a 64-bit mixing function, so the same LogData
always gives the same file and tokens of different logs do not collide in practice. The one lidar row
('MergedPointCloud', at the ego's rear axle) stores its translation and rotation pickled, as nuPlan does
(:mod:`lilo_common.nuplan_db.sensor_pickle`); the camera and image tables exist and stay empty.
"""

from __future__ import annotations

import contextlib
import hashlib
import sqlite3
from pathlib import Path

import numpy as np

from lilo_common.atomic import atomic_path
from lilo_common.errors import DataError
from lilo_common.nuplan_db.log_data import BOX_COLUMNS, EGO_COLUMNS, LogData
from lilo_common.nuplan_db.schema import CATEGORIES, LIDAR_CHANNEL, TABLES, create_indices, create_tables
from lilo_common.nuplan_db.sensor_pickle import dump_vector

_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)
#: The lidar's pose in the ego frame: (x, y, z) and the quaternion (w, x, y, z).
LIDAR_TRANSLATION = (0.0, 0.0, 0.0)
LIDAR_ROTATION = (1.0, 0.0, 0.0, 0.0)


def _mix64(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: a bijection on uint64, so distinct inputs give distinct tokens."""
    with np.errstate(over='ignore'):
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return (x ^ (x >> np.uint64(31))) & _MASK


def make_tokens(namespace: str, table: str, count: int) -> list[bytes]:
    """``count`` deterministic 8-byte tokens for rows 0..count-1 of ``table`` in log ``namespace``."""
    base = np.frombuffer(hashlib.blake2b(f'{namespace}/{table}'.encode(), digest_size=8).digest(), '>u8')[0]
    with np.errstate(over='ignore'):
        values = _mix64(np.uint64(base) + np.arange(count, dtype=np.uint64))
    raw = values.astype('>u8').tobytes()
    return [raw[i : i + 8] for i in range(0, 8 * count, 8)]


def heading_to_quaternion(heading: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (qw, qx, qy, qz) of rotations by ``heading`` about the z axis."""
    half = 0.5 * np.asarray(heading, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], -1)


def _check(log: LogData) -> None:
    n = len(log.timestamps_us)
    where = f'LogData {log.log_name!r}'
    if log.ego.shape != (n, len(EGO_COLUMNS)):
        raise DataError(f'{where}: ego has shape {log.ego.shape}, expected ({n}, {len(EGO_COLUMNS)})')
    if n and np.any(np.diff(log.timestamps_us) <= 0):
        raise DataError(f'{where}: frame timestamps must increase strictly')
    if log.boxes.size and log.boxes.shape[1] != len(BOX_COLUMNS):
        raise DataError(f'{where}: boxes have {log.boxes.shape[1]} columns, expected {len(BOX_COLUMNS)}')
    if log.boxes.size:
        frames, tracks = log.boxes[:, 0], log.boxes[:, 1]
        if frames.min() < 0 or frames.max() >= n or tracks.min() < 0 or tracks.max() >= len(log.tracks):
            raise DataError(f'{where}: a box refers to a frame or track that does not exist')
    for scene in log.scenes:
        if not 0 <= scene.first_frame <= scene.last_frame < n or (
            scene.goal_frame is not None and not 0 <= scene.goal_frame < n
        ):
            raise DataError(f'{where}: scene {scene.name!r} refers to frames outside the log')
    for tag in log.tags:
        if not 0 <= tag.frame < n:
            raise DataError(f'{where}: scenario tag {tag.type!r} at frame {tag.frame} is outside the log')
    for track in log.tracks:
        if track.category not in CATEGORIES:
            raise DataError(f'{where}: track {track.token} has unknown category {track.category!r}')


def _insert(con: sqlite3.Connection, table: str, rows) -> None:
    marks = ', '.join('?' * len(TABLES[table]))
    con.executemany(f'INSERT INTO {table} VALUES ({marks})', rows)


def _write_rows(con: sqlite3.Connection, log: LogData) -> None:
    ns = log.log_name
    n = len(log.timestamps_us)
    ts = [int(t) for t in log.timestamps_us]
    (log_token,), (lidar_token,) = make_tokens(ns, 'log', 1), make_tokens(ns, 'lidar', 1)
    _insert(
        con,
        'log',
        [(log_token, log.vehicle_name, log.date, ts[0] if n else 0, log.log_name, log.location, log.map_name)],
    )

    ego = {c: log.ego[:, i] for i, c in enumerate(EGO_COLUMNS)}
    quat = heading_to_quaternion(ego['heading'])
    ego_tokens = make_tokens(ns, 'ego_pose', n)
    zeros = [0.0] * n
    _insert(
        con,
        'ego_pose',
        zip(
            ego_tokens,
            ts,
            ego['x'].tolist(),
            ego['y'].tolist(),
            ego['z'].tolist(),
            *(quat[:, k].tolist() for k in range(4)),
            ego['vx'].tolist(),
            ego['vy'].tolist(),
            zeros,
            ego['ax'].tolist(),
            ego['ay'].tolist(),
            zeros,
            zeros,
            zeros,
            zeros,
            [None] * n,
            [log_token] * n,
        ),
    )

    _insert(
        con,
        'lidar',
        [
            (
                lidar_token,
                log_token,
                LIDAR_CHANNEL,
                'lilo-synthetic',
                dump_vector(LIDAR_TRANSLATION),
                dump_vector(LIDAR_ROTATION),
            )
        ],
    )

    scene_tokens = make_tokens(ns, 'scene', len(log.scenes))
    frame_scene: list[bytes | None] = [None] * n
    for token, scene in zip(scene_tokens, log.scenes):
        frame_scene[scene.first_frame : scene.last_frame + 1] = [token] * (scene.last_frame - scene.first_frame + 1)
    _insert(
        con,
        'scene',
        [
            (
                token,
                log_token,
                s.name,
                None if s.goal_frame is None else ego_tokens[s.goal_frame],
                ' '.join(str(r) for r in s.roadblock_ids),
            )
            for token, s in zip(scene_tokens, log.scenes)
        ],
    )

    pc_tokens = make_tokens(ns, 'lidar_pc', n)
    _insert(
        con,
        'lidar_pc',
        zip(
            pc_tokens,
            pc_tokens[1:] + [None],
            [None] + pc_tokens[:-1],
            ego_tokens,
            [lidar_token] * n,
            frame_scene,
            [f'{log.log_name}/{LIDAR_CHANNEL}/{t.hex()}.pcd' for t in pc_tokens],
            ts,
        ),
    )

    category_tokens = {name: make_tokens('nuplan', f'category/{name}', 1)[0] for name in CATEGORIES}
    _insert(con, 'category', [(category_tokens[name], name, text) for name, text in CATEGORIES.items()])
    track_tokens = [bytes.fromhex(t.token) for t in log.tracks]
    _insert(
        con,
        'track',
        [(tok, category_tokens[t.category], t.width, t.length, t.height) for tok, t in zip(track_tokens, log.tracks)],
    )

    boxes = log.boxes.reshape(-1, len(BOX_COLUMNS))
    m = len(boxes)
    box_tokens = make_tokens(ns, 'lidar_box', m)
    frame_idx, track_idx = boxes[:, 0].astype(np.int64), boxes[:, 1].astype(np.int64)
    # next/prev link consecutive appearances of the same track
    order = np.lexsort((frame_idx, track_idx))
    same = track_idx[order][1:] == track_idx[order][:-1]
    next_of = np.full(m, -1)
    prev_of = np.full(m, -1)
    next_of[order[:-1][same]] = order[1:][same]
    prev_of[order[1:][same]] = order[:-1][same]
    b = {c: boxes[:, i].tolist() for i, c in enumerate(BOX_COLUMNS)}
    _insert(
        con,
        'lidar_box',
        zip(
            box_tokens,
            [pc_tokens[f] for f in frame_idx],
            [track_tokens[t] for t in track_idx],
            [box_tokens[j] if j >= 0 else None for j in next_of],
            [box_tokens[j] if j >= 0 else None for j in prev_of],
            b['x'],
            b['y'],
            b['z'],
            b['width'],
            b['length'],
            b['height'],
            b['vx'],
            b['vy'],
            [0.0] * m,
            b['heading'],
            [1.0] * m,
        ),
    )

    _insert(
        con,
        'scenario_tag',
        [
            (tok, pc_tokens[tag.frame], tag.type, None if tag.agent_track is None else track_tokens[tag.agent_track])
            for tok, tag in zip(make_tokens(ns, 'scenario_tag', len(log.tags)), log.tags)
        ],
    )
    _insert(
        con,
        'traffic_light_status',
        [
            (tok, pc_tokens[frame], int(connector), str(status))
            for tok, (frame, connector, status) in zip(
                make_tokens(ns, 'traffic_light_status', len(log.traffic_lights)), log.traffic_lights
            )
        ],
    )


def write_log(log_data: LogData, path) -> Path:
    """Write ``log_data`` to the nuPlan log database ``path`` (temp file, then rename)."""
    _check(log_data)
    path = Path(path)
    with atomic_path(path) as tmp, contextlib.closing(sqlite3.connect(tmp)) as con:
        # A log is written once, then only read. While writing it is a temp file that is deleted on
        # failure, so no journal is needed; and the finished file stays in rollback-journal mode, never
        # WAL, so it is one self-contained file that read-only readers (and read-only media) can open
        # without -wal/-shm side files. Crash safety comes from the rename.
        con.execute('PRAGMA journal_mode=OFF')
        con.execute('PRAGMA synchronous=OFF')
        con.execute('PRAGMA cache_size=-262144')  # 256 MiB: the token indices stay in memory
        with con:
            create_tables(con)
            _write_rows(con, log_data)
            create_indices(con)
    return path
