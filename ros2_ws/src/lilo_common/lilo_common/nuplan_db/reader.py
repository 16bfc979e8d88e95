"""Read-only access to a nuPlan log database, with a schema check that names what is missing.

The check covers exactly the tables and columns the scenario queries read, so real nuPlan DBs (more tables and
columns) and our files from before the camera/image tables open unchanged. The pickled lidar pose is read only
through the restricted unpickler (:mod:`lilo_common.nuplan_db.sensor_pickle`).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from lilo_common.errors import DataError
from lilo_common.nuplan_db.schema import LIDAR_CHANNEL, token_hex
from lilo_common.nuplan_db.sensor_pickle import load_vector

#: table -> the columns the scenario builder reads.
REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    'log': ('token', 'logfile', 'location', 'map_version'),
    'ego_pose': ('token', 'x', 'y', 'qw', 'qx', 'qy', 'qz', 'vx', 'vy', 'acceleration_x', 'acceleration_y'),
    'lidar': ('token', 'log_token', 'channel'),
    'lidar_pc': ('token', 'ego_pose_token', 'lidar_token', 'scene_token', 'timestamp'),
    'lidar_box': ('token', 'lidar_pc_token', 'track_token', 'x', 'y', 'width', 'length', 'height', 'vx', 'vy', 'yaw'),
    'track': ('token', 'category_token'),
    'category': ('token', 'name'),
    'scene': ('token', 'name', 'goal_ego_pose_token', 'roadblock_ids'),
    'scenario_tag': ('lidar_pc_token', 'type'),
    'traffic_light_status': ('lidar_pc_token', 'lane_connector_id', 'status'),
}


class LogReader:
    """An open, schema-checked, read-only log database. Use as a context manager."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.is_file():
            raise DataError(f'{self.path}: log database not found')
        try:
            self._con = sqlite3.connect(f'{self.path.resolve().as_uri()}?mode=ro', uri=True)
        except sqlite3.Error as exc:
            raise DataError(f'{self.path}: cannot open log database: {exc}') from None
        try:
            self._check_schema()
        except BaseException:
            self._con.close()
            raise

    def _check_truncation(self) -> None:
        """A file shorter than its SQLite header says it is (a cut-off copy or download) is refused up front:
        SQLite itself notices only when a query reaches a missing page, if ever."""
        with open(self.path, 'rb') as f:
            header = f.read(100)
        if len(header) < 100 or not header.startswith(b'SQLite format 3\x00'):
            return  # not SQLite at all: the schema query says so
        if Path(f'{self.path}-wal').exists() or header[24:28] != header[92:96]:
            return  # the header's page count is not authoritative (WAL, or written by an old SQLite)
        page_size = int.from_bytes(header[16:18], 'big')
        expected = (65536 if page_size == 1 else page_size) * int.from_bytes(header[28:32], 'big')
        size = self.path.stat().st_size
        if size < expected:
            raise DataError(f'{self.path}: log database is truncated ({size} of {expected} bytes)')

    def _check_schema(self) -> None:
        self._check_truncation()
        try:
            tables = {r[0] for r in self._con.execute("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")}
        except sqlite3.DatabaseError as exc:
            raise DataError(f'{self.path}: not a SQLite log database ({exc})') from None
        missing = [t for t in REQUIRED_COLUMNS if t not in tables]
        if missing:
            raise DataError(f'{self.path}: log database lacks table(s) {", ".join(missing)}')
        for table, columns in REQUIRED_COLUMNS.items():
            present = {r[1] for r in self._con.execute(f'PRAGMA table_info("{table}")')}
            lacking = [c for c in columns if c not in present]
            if lacking:
                raise DataError(f'{self.path}: table {table} lacks column(s) {", ".join(lacking)}')

    def execute(self, sql: str, params=()) -> list[tuple]:
        """All rows of a query; SQLite errors (a corrupt page, ...) become DataError naming the file."""
        try:
            return self._con.execute(sql, params).fetchall()
        except sqlite3.DatabaseError as exc:
            raise DataError(f'{self.path}: query failed ({exc})') from None

    def lidar_pose(self, channel: str = LIDAR_CHANNEL) -> tuple[np.ndarray, np.ndarray]:
        """The ``channel`` lidar's translation (x, y, z) and rotation quaternion (w, x, y, z) in the ego frame."""
        rows = self.execute('SELECT token, translation, rotation FROM lidar WHERE channel = ?', (channel,))
        if not rows:
            raise DataError(f'{self.path}: no lidar with channel {channel!r}')
        token, translation, rotation = rows[0]
        where = f'{self.path}: table lidar, row {token_hex(token)}'
        return load_vector(translation, f'{where}, translation', 3), load_vector(rotation, f'{where}, rotation', 4)

    def tables(self) -> list[str]:
        return [r[0] for r in self.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]

    def columns(self, table: str) -> list[tuple[str, str]]:
        """(name, declared type) of each column of ``table``."""
        return [(r[1], r[2]) for r in self.execute(f'PRAGMA table_info("{table}")')]

    def count(self, table: str) -> int:
        return int(self.execute(f'SELECT COUNT(*) FROM "{table}"')[0][0])

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
