"""The SQLite schema of a nuPlan log database (the tables simulation reads) and token helpers.

Tables, columns and types follow the nuPlan devkit's DDL (reference section 1.4). Tokens are 8-byte BLOBs
in the database and 16-character lowercase hex strings in Python; timestamps are INTEGER microseconds.
"""

from __future__ import annotations

import sqlite3

#: table -> [(column, SQL type and constraint)], in nuPlan's column order.
TABLES: dict[str, list[tuple[str, str]]] = {
    'log': [
        ('token', 'BLOB NOT NULL'),
        ('vehicle_name', 'VARCHAR(64)'),
        ('date', 'VARCHAR(64)'),
        ('timestamp', 'INTEGER'),
        ('logfile', 'VARCHAR(64)'),
        ('location', 'VARCHAR(64)'),
        ('map_version', 'VARCHAR(64)'),
    ],
    'ego_pose': [
        ('token', 'BLOB NOT NULL'),
        ('timestamp', 'INTEGER'),
        ('x', 'FLOAT'),
        ('y', 'FLOAT'),
        ('z', 'FLOAT'),
        ('qw', 'FLOAT'),
        ('qx', 'FLOAT'),
        ('qy', 'FLOAT'),
        ('qz', 'FLOAT'),
        ('vx', 'FLOAT'),
        ('vy', 'FLOAT'),
        ('vz', 'FLOAT'),
        ('acceleration_x', 'FLOAT'),
        ('acceleration_y', 'FLOAT'),
        ('acceleration_z', 'FLOAT'),
        ('angular_rate_x', 'FLOAT'),
        ('angular_rate_y', 'FLOAT'),
        ('angular_rate_z', 'FLOAT'),
        ('epsg', 'INTEGER'),
        ('log_token', 'BLOB NOT NULL'),
    ],
    'lidar': [
        ('token', 'BLOB NOT NULL'),
        ('log_token', 'BLOB NOT NULL'),
        ('channel', 'VARCHAR(64)'),
        ('model', 'VARCHAR(64)'),
        ('translation', 'BLOB'),
        ('rotation', 'BLOB'),
    ],
    'lidar_pc': [
        ('token', 'BLOB NOT NULL'),
        ('next_token', 'BLOB'),
        ('prev_token', 'BLOB'),
        ('ego_pose_token', 'BLOB NOT NULL'),
        ('lidar_token', 'BLOB NOT NULL'),
        ('scene_token', 'BLOB'),
        ('filename', 'VARCHAR(128)'),
        ('timestamp', 'INTEGER'),
    ],
    'lidar_box': [
        ('token', 'BLOB NOT NULL'),
        ('lidar_pc_token', 'BLOB NOT NULL'),
        ('track_token', 'BLOB NOT NULL'),
        ('next_token', 'BLOB'),
        ('prev_token', 'BLOB'),
        ('x', 'FLOAT'),
        ('y', 'FLOAT'),
        ('z', 'FLOAT'),
        ('width', 'FLOAT'),
        ('length', 'FLOAT'),
        ('height', 'FLOAT'),
        ('vx', 'FLOAT'),
        ('vy', 'FLOAT'),
        ('vz', 'FLOAT'),
        ('yaw', 'FLOAT'),
        ('confidence', 'FLOAT'),
    ],
    'track': [
        ('token', 'BLOB NOT NULL'),
        ('category_token', 'BLOB NOT NULL'),
        ('width', 'FLOAT'),
        ('length', 'FLOAT'),
        ('height', 'FLOAT'),
    ],
    'category': [('token', 'BLOB NOT NULL'), ('name', 'VARCHAR(64)'), ('description', 'TEXT')],
    'scene': [
        ('token', 'BLOB NOT NULL'),
        ('log_token', 'BLOB NOT NULL'),
        ('name', 'TEXT'),
        ('goal_ego_pose_token', 'BLOB'),
        ('roadblock_ids', 'TEXT'),
    ],
    'scenario_tag': [
        ('token', 'BLOB NOT NULL'),
        ('lidar_pc_token', 'BLOB NOT NULL'),
        ('type', 'TEXT'),
        ('agent_track_token', 'BLOB'),
    ],
    'traffic_light_status': [
        ('token', 'BLOB NOT NULL'),
        ('lidar_pc_token', 'BLOB NOT NULL'),
        ('lane_connector_id', 'INTEGER'),
        ('status', 'VARCHAR(8)'),
    ],
    # Camera sensors and their frames: simulation reads neither, the writer leaves them empty, but the
    # devkit's ORM and sensor queries expect the tables to exist.
    'camera': [
        ('token', 'BLOB NOT NULL'),
        ('log_token', 'BLOB NOT NULL'),
        ('channel', 'VARCHAR(64)'),
        ('model', 'VARCHAR(64)'),
        ('translation', 'BLOB'),
        ('rotation', 'BLOB'),
        ('intrinsic', 'BLOB'),
        ('distortion', 'BLOB'),
        ('width', 'FLOAT'),
        ('height', 'FLOAT'),
    ],
    'image': [
        ('token', 'BLOB NOT NULL'),
        ('next_token', 'BLOB'),
        ('prev_token', 'BLOB'),
        ('ego_pose_token', 'BLOB NOT NULL'),
        ('camera_token', 'BLOB NOT NULL'),
        ('filename_jpg', 'VARCHAR(128)'),
        ('timestamp', 'INTEGER'),
    ],
}

#: Foreign keys as in nuPlan's DDL: (table, column) -> referenced table (its token).
FOREIGN_KEYS = {
    ('ego_pose', 'log_token'): 'log',
    ('lidar', 'log_token'): 'log',
    ('lidar_pc', 'ego_pose_token'): 'ego_pose',
    ('lidar_pc', 'lidar_token'): 'lidar',
    ('lidar_pc', 'scene_token'): 'scene',
    ('lidar_box', 'lidar_pc_token'): 'lidar_pc',
    ('lidar_box', 'track_token'): 'track',
    ('track', 'category_token'): 'category',
    ('scene', 'log_token'): 'log',
    ('scene', 'goal_ego_pose_token'): 'ego_pose',
    ('scenario_tag', 'lidar_pc_token'): 'lidar_pc',
    ('traffic_light_status', 'lidar_pc_token'): 'lidar_pc',
    ('camera', 'log_token'): 'log',
    ('image', 'ego_pose_token'): 'ego_pose',
    ('image', 'camera_token'): 'camera',
}

#: Indices the scenario queries use (real nuPlan DBs index the same columns).
INDICES = {
    'idx_ego_pose_timestamp': ('ego_pose', 'timestamp'),
    'idx_lidar_pc_timestamp': ('lidar_pc', 'timestamp'),
    'idx_lidar_pc_scene_token': ('lidar_pc', 'scene_token'),
    'idx_lidar_box_lidar_pc_token': ('lidar_box', 'lidar_pc_token'),
    'idx_lidar_box_track_token': ('lidar_box', 'track_token'),
    'idx_scenario_tag_lidar_pc_token': ('scenario_tag', 'lidar_pc_token'),
    'idx_scenario_tag_type': ('scenario_tag', 'type'),
    'idx_traffic_light_status_lidar_pc_token': ('traffic_light_status', 'lidar_pc_token'),
}

#: The lidar whose point-cloud frames are the simulation frames.
LIDAR_CHANNEL = 'MergedPointCloud'

#: nuPlan category names and descriptions (the category table).
CATEGORIES = {
    'vehicle': 'Includes all four or more wheeled vehicles, as well as trailers.',
    'bicycle': 'Includes bicycles, motorcycles and tricycles.',
    'pedestrian': 'All types of pedestrians, incl. strollers and wheelchairs.',
    'traffic_cone': 'Cones that are temporarily placed to control the flow of traffic.',
    'barrier': 'Solid barriers that can be either temporary or permanent.',
    'czone_sign': 'Temporary signs that indicate construction zones.',
    'generic_object': 'Animals, debris, pushable/pullable objects, permanent poles.',
}


def create_table_sql(table: str) -> str:
    cols = [f'{name} {sql_type}' for name, sql_type in TABLES[table]]
    cols.append('PRIMARY KEY (token)')
    cols += [f'FOREIGN KEY({col}) REFERENCES {ref} (token)' for (tab, col), ref in FOREIGN_KEYS.items() if tab == table]
    return f'CREATE TABLE {table} (\n\t' + ',\n\t'.join(cols) + '\n)'


def create_tables(con: sqlite3.Connection) -> None:
    for table in TABLES:
        con.execute(create_table_sql(table))


def create_indices(con: sqlite3.Connection) -> None:
    for name, (table, column) in INDICES.items():
        con.execute(f'CREATE INDEX {name} ON {table} ({column})')


def token_blob(token: str) -> bytes:
    """16 hex chars -> the 8-byte BLOB stored in the database."""
    return bytes.fromhex(token)


def token_hex(blob) -> str | None:
    """A token BLOB -> its lowercase hex string (None for NULL)."""
    return None if blob is None else bytes(blob).hex()
