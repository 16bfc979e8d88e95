"""Scenario discovery and loading from nuPlan log databases, with the devkit's rules.

Discovery (``get_scenarios_from_db``): a candidate is a lidar_pc of the 'MergedPointCloud' lidar, LEFT
JOINed with its scenario tags, in a *valid* scene (scenes ordered by name without the first two and the
last two) whose goal ego pose resolves. Loading (``extract_sensor_tokens_as_scenario``): iteration 0 is 3 s
before the tagged frame, the window lasts 15 s (both ends inclusive) and every 2nd 20 Hz frame is taken
(10 Hz); 2 s of history (20 frames at 10 Hz) precede iteration 0. Reference: section 1.5.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.errors import DataError
from lilo_common.nuplan_db.reader import LogReader
from lilo_common.nuplan_db.schema import LIDAR_CHANNEL, token_blob, token_hex
from lilo_common.scenario import HISTORY_S, INTERVAL_S, SCENARIO_DURATION_S, SCENARIO_OFFSET_S, Scenario
from lilo_common.state import CATEGORY_TO_TYPE, AgentType, EgoState, TrackedObjects, TrafficLightStatus

#: lidar_pc rate of nuPlan logs (NuPlanScenario._database_row_interval).
DATABASE_ROW_INTERVAL_S = 0.05
#: nuPlan's name for the type of an untagged frame.
UNKNOWN_TYPE = 'unknown'
#: Token filters up to this size go into the SQL; larger ones are applied to the rows.
_MAX_SQL_TOKENS = 5000

_DISCOVER_SQL = """
WITH ordered_scenes AS (
    SELECT token, ROW_NUMBER() OVER (ORDER BY name ASC) AS row_num, COUNT(*) OVER () AS cnt FROM scene
), valid_scenes AS (
    SELECT token FROM ordered_scenes WHERE row_num >= 3 AND row_num < cnt - 1
)
SELECT lp.token, lp.timestamp, st.type, l.logfile, l.map_version
FROM lidar_pc AS lp
LEFT OUTER JOIN scenario_tag AS st ON st.lidar_pc_token = lp.token
INNER JOIN lidar AS ld ON ld.token = lp.lidar_token
INNER JOIN log AS l ON l.token = ld.log_token
INNER JOIN valid_scenes AS vs ON vs.token = lp.scene_token
INNER JOIN scene AS s ON s.token = lp.scene_token
INNER JOIN ego_pose AS goal ON goal.token = s.goal_ego_pose_token
WHERE ld.channel = ?
"""


@dataclass(frozen=True, slots=True)
class ScenarioRef:
    """Where a scenario lives: its log database and anchor lidar_pc token (16 hex chars)."""

    db_path: str
    token: str
    scenario_type: str
    log_name: str
    map_name: str
    timestamp_us: int = 0

    def sort_key(self) -> tuple:
        return self.scenario_type, self.log_name, self.timestamp_us, self.token


def unreadable_log_ref(db_path) -> ScenarioRef:
    """The stand-in for a log that exists but cannot be read (truncated, not SQLite, a table missing).

    Its token is derived from the absolute path, so a resumed evaluation finds the same one however the
    dataset folder is spelled; loading it raises the DataError that made the log unreadable, so an evaluation
    fails this one entry with that reason.
    """
    digest = hashlib.blake2b(f'unreadable-log/{Path(db_path).resolve()}'.encode(), digest_size=8).hexdigest()
    return ScenarioRef(str(db_path), digest, UNKNOWN_TYPE, Path(db_path).stem, '', 0)


def discover_scenarios(
    db_paths, types=None, per_type=None, tokens=None, include_untagged: bool = False, keep_unreadable: bool = False
) -> list[ScenarioRef]:
    """Candidate scenarios of ``db_paths`` filtered like nuPlan's scenario filter.

    ``types``: scenario types to keep; ``tokens``: anchor tokens to keep; ``per_type``: at most this many of
    each type, the first ones in the deterministic order (type, log name, anchor time, token) that the result
    is sorted in. Untagged frames (type 'unknown' in nuPlan) are candidates only with ``include_untagged``.
    A log that exists but cannot be read raises DataError, or with ``keep_unreadable`` adds its
    :func:`unreadable_log_ref` (whatever the filters: nobody can tell what it holds) so that the failure is
    one scenario's, at load time.
    """
    sql = _DISCOVER_SQL
    params: list = [LIDAR_CHANNEL]
    if not include_untagged:
        sql += ' AND st.type IS NOT NULL'
    if types is not None:
        types = list(types)
        sql += f' AND st.type IN ({", ".join("?" * len(types))})' if types else ' AND 0'
        params += types
    wanted = None
    if tokens is not None:
        try:
            blobs = [token_blob(t) for t in tokens]
        except ValueError as exc:
            raise DataError(f'scenario token filter: not a hex token ({exc})') from None
        if len(blobs) <= _MAX_SQL_TOKENS:
            sql += f' AND lp.token IN ({", ".join("?" * len(blobs))})' if blobs else ' AND 0'
            params += blobs
        else:  # beyond SQLite's bound-parameter limit: filter the rows instead
            wanted = set(blobs)
    refs, unreadable = [], []
    for db_path in db_paths:
        try:
            with LogReader(db_path) as db:
                rows = db.execute(sql, params)
        except DataError:
            if not keep_unreadable or not Path(db_path).is_file():
                raise
            unreadable.append(unreadable_log_ref(db_path))
            continue
        for token, ts, stype, log_name, map_name in rows:
            if wanted is not None and token not in wanted:
                continue
            refs.append(
                ScenarioRef(
                    str(db_path), token_hex(token), stype or UNKNOWN_TYPE, str(log_name), str(map_name), int(ts)
                )
            )
    refs.sort(key=ScenarioRef.sort_key)
    if per_type is not None:
        kept: dict[str, int] = defaultdict(int)
        selected = []
        for ref in refs:
            if kept[ref.scenario_type] < per_type:
                kept[ref.scenario_type] += 1
                selected.append(ref)
        refs = selected
    return refs + unreadable


def quaternion_yaw(qw, qx, qy, qz) -> np.ndarray:
    """Yaw (rotation about z) of quaternions, as pyquaternion's yaw_pitch_roll[0]."""
    qw, qx, qy, qz = (np.asarray(v, dtype=float) for v in (qw, qx, qy, qz))
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _in_list(n: int) -> str:
    return ', '.join('?' * n)


def _frames(db: LogReader, ref: ScenarioRef) -> tuple[list[bytes], np.ndarray, int]:
    """Tokens and timestamps of the history and iteration frames, and the history length."""
    anchor = db.execute('SELECT timestamp FROM lidar_pc WHERE token = ?', (token_blob(ref.token),))
    if not anchor:
        raise DataError(f'{ref.db_path}: no lidar_pc with scenario token {ref.token}')
    step = int(round(INTERVAL_S / DATABASE_ROW_INTERVAL_S))
    start = int(anchor[0][0]) + int(round(SCENARIO_OFFSET_S * 1e6))
    end = start + int(round(SCENARIO_DURATION_S * 1e6))
    frame_sql = (
        'SELECT lp.token, lp.timestamp FROM lidar_pc AS lp JOIN lidar AS ld ON ld.token = lp.lidar_token '
        'WHERE ld.channel = ? AND lp.timestamp {} ORDER BY lp.timestamp {}'
    )
    window = db.execute(frame_sql.format('BETWEEN ? AND ?', 'ASC'), (LIDAR_CHANNEL, start, end))[::step]
    if not window:
        raise DataError(f'{ref.db_path}: scenario {ref.token} has no frames in its window')
    history_frames = int(round(HISTORY_S / INTERVAL_S))
    before = db.execute(
        frame_sql.format('< ?', 'DESC') + ' LIMIT ?', (LIDAR_CHANNEL, int(window[0][1]), history_frames * step)
    )
    history = before[step - 1 :: step][::-1]  # 0.1 s, 0.2 s, ... 2.0 s before iteration 0, oldest first
    rows = history + window
    return [r[0] for r in rows], np.array([r[1] for r in rows], dtype=np.int64), len(history)


def _finite_rows(rows: list[tuple], columns: tuple[str, ...], where: str, table: str) -> np.ndarray:
    """``rows`` (token, value...) as a float array; a NULL, NaN or infinite value (SQLite stores 9e999 as
    inf) raises DataError naming the table, row and column: a pose made of them would score as if driven."""
    numbers = [[v if isinstance(v, int | float) else np.nan for v in r[1:]] for r in rows]  # text, blobs: NaN
    values = np.array(numbers, dtype=float).reshape(len(rows), len(columns))
    bad = ~np.isfinite(values)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise DataError(
            f'{where}: table {table}, row {token_hex(rows[i][0])}: column {columns[j]} is {rows[i][1 + j]!r}, '
            f'not a finite number'
        )
    return values


_EGO_COLUMNS = ('x', 'y', 'qw', 'qx', 'qy', 'qz', 'vx', 'vy', 'acceleration_x', 'acceleration_y')
_GOAL_COLUMNS = _EGO_COLUMNS[:6]


def _ego_states(db: LogReader, tokens: list[bytes], times: np.ndarray, where: str) -> list[EgoState]:
    rows = db.execute(
        f'SELECT lp.token, ep.token, {", ".join("ep." + c for c in _EGO_COLUMNS)} '
        'FROM lidar_pc AS lp JOIN ego_pose AS ep ON ep.token = lp.ego_pose_token '
        f'WHERE lp.token IN ({_in_list(len(tokens))})',
        tokens,
    )
    by_token = {r[0]: r[1:] for r in rows}
    missing = [token_hex(t) for t in tokens if t not in by_token]
    if missing:
        raise DataError(f'{where}: lidar_pc {missing[0]} has no ego_pose')
    v = _finite_rows([by_token[t] for t in tokens], _EGO_COLUMNS, where, 'ego_pose')
    yaw = quaternion_yaw(v[:, 2], v[:, 3], v[:, 4], v[:, 5])
    return [
        EgoState(int(t), x, y, h, vx, vy, ax, ay)
        for t, x, y, h, vx, vy, ax, ay in zip(
            times.tolist(),
            v[:, 0].tolist(),
            v[:, 1].tolist(),
            yaw.tolist(),
            v[:, 6].tolist(),
            v[:, 7].tolist(),
            v[:, 8].tolist(),
            v[:, 9].tolist(),
        )
    ]


def _tracked_objects(db: LogReader, tokens: list[bytes]) -> list[TrackedObjects]:
    categories = dict(
        db.execute('SELECT t.token, c.name FROM track AS t JOIN category AS c ON c.token = t.category_token')
    )
    # Rows come grouped by lidar_pc and, within a frame, in rowid (= written) order.
    rows = db.execute(
        'SELECT lidar_pc_token, token, track_token, x, y, yaw, length, width, height, vx, vy '
        f'FROM lidar_box WHERE lidar_pc_token IN ({_in_list(len(tokens))})',
        tokens,
    )
    position = {t: i for i, t in enumerate(tokens)}
    frame = np.array([position[r[0]] for r in rows], dtype=np.int64)
    types = np.array(
        [CATEGORY_TO_TYPE.get(categories.get(r[2]), AgentType.GENERIC_OBJECT) for r in rows], dtype=np.int8
    )
    num = np.array([r[3:] for r in rows], dtype=float).reshape(-1, 8)
    num = np.where(np.isnan(num), 0.0, num)
    # nuPlan builds static objects (cones, barriers, ...) without a velocity
    num[types > AgentType.BICYCLE, 6:8] = 0.0
    order = np.argsort(frame, kind='stable')
    bounds = np.searchsorted(frame[order], np.arange(len(tokens) + 1))
    box_tokens = [bytes(r[1]).hex() for r in rows]
    track_tokens = [bytes(r[2]).hex() for r in rows]
    out = []
    for k in range(len(tokens)):
        idx = order[bounds[k] : bounds[k + 1]]
        out.append(
            TrackedObjects(
                [box_tokens[i] for i in idx],
                [track_tokens[i] for i in idx],
                types[idx],
                num[idx, 0:3],
                num[idx, 3:6],
                num[idx, 6:8],
            )
        )
    return out


def _traffic_lights(db: LogReader, tokens: list[bytes]) -> list[dict]:
    rows = db.execute(
        'SELECT lidar_pc_token, lane_connector_id, status FROM traffic_light_status '
        f'WHERE lidar_pc_token IN ({_in_list(len(tokens))}) ORDER BY rowid',
        tokens,
    )
    position = {t: i for i, t in enumerate(tokens)}
    out: list[dict] = [{} for _ in tokens]
    for pc, connector, status in rows:
        if connector is not None:
            out[position[pc]][str(int(connector))] = TrafficLightStatus.from_string(status)
    return out


def _route_and_goal(db: LogReader, ref: ScenarioRef, where: str) -> tuple[list[str], tuple[float, float, float] | None]:
    rows = db.execute(
        'SELECT s.roadblock_ids, goal.token, goal.x, goal.y, goal.qw, goal.qx, goal.qy, goal.qz FROM lidar_pc AS lp '
        'JOIN scene AS s ON s.token = lp.scene_token LEFT JOIN ego_pose AS goal ON goal.token = s.goal_ego_pose_token '
        'WHERE lp.token = ?',
        (token_blob(ref.token),),
    )
    if not rows:
        return [], None
    roadblocks, *goal = rows[0]
    route = [r for r in str(roadblocks or '').split(' ') if r]
    if goal[0] is None:  # no goal ego pose: nuPlan's "invalid goal"
        return route, None
    x, y, qw, qx, qy, qz = _finite_rows([goal], _GOAL_COLUMNS, where, 'ego_pose')[0].tolist()
    return route, (x, y, float(quaternion_yaw(qw, qx, qy, qz)))


def load_scenario(ref: ScenarioRef, maps_root) -> Scenario:
    """The scenario of ``ref`` read from its log; its map API loads lazily from ``maps_root``."""
    if ref.token == unreadable_log_ref(ref.db_path).token:
        discover_scenarios([ref.db_path])  # raises why the log is unreadable
        raise DataError(
            f'{ref.db_path}: this log could not be read when it was discovered; it reads now, discover again'
        )
    with LogReader(ref.db_path) as db:
        tokens, times, history_len = _frames(db, ref)
        where = f'{ref.db_path} (scenario {ref.token})'
        ego = _ego_states(db, tokens, times, where)
        objects = _tracked_objects(db, tokens)
        lights = _traffic_lights(db, tokens)
        route, goal = _route_and_goal(db, ref, where)
    return Scenario(
        token=ref.token,
        log_name=ref.log_name,
        scenario_type=ref.scenario_type,
        map_name=ref.map_name,
        timestamps_us=times,
        ego_states=ego,
        tracked_objects=objects,
        traffic_lights=lights,
        route_roadblock_ids=route,
        mission_goal=goal,
        history_len=history_len,
        map_root=None if maps_root is None else str(maps_root),
        db_path=str(ref.db_path),
    )
