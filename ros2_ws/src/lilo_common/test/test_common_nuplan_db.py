"""Log database: schema as in the reference, write -> discover -> load round trip, nuPlan's rules, bad input."""

import pickletools
import sqlite3

import numpy as np
import pytest

from lilo_common.errors import DataError
from lilo_common.geometry import normalize_angle
from lilo_common.nuplan_db.log_data import ScenarioTag
from lilo_common.nuplan_db.reader import LogReader
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, discover_scenarios, load_scenario
from lilo_common.nuplan_db.writer import write_log
from lilo_common.state import AgentType, TrafficLightStatus

# Reference section 1.4 (nuPlan's minimal_db_test_utils DDL): table -> {column: declared type}.
REFERENCE_SCHEMA = {
    'log': {
        'token': 'BLOB',
        'vehicle_name': 'VARCHAR(64)',
        'date': 'VARCHAR(64)',
        'timestamp': 'INTEGER',
        'logfile': 'VARCHAR(64)',
        'location': 'VARCHAR(64)',
        'map_version': 'VARCHAR(64)',
    },
    'ego_pose': {
        'token': 'BLOB',
        'timestamp': 'INTEGER',
        **{
            c: 'FLOAT'
            for c in (
                'x',
                'y',
                'z',
                'qw',
                'qx',
                'qy',
                'qz',
                'vx',
                'vy',
                'vz',
                'acceleration_x',
                'acceleration_y',
                'acceleration_z',
                'angular_rate_x',
                'angular_rate_y',
                'angular_rate_z',
            )
        },
        'epsg': 'INTEGER',
        'log_token': 'BLOB',
    },
    'lidar': {
        'token': 'BLOB',
        'log_token': 'BLOB',
        'channel': 'VARCHAR(64)',
        'model': 'VARCHAR(64)',
        'translation': 'BLOB',
        'rotation': 'BLOB',
    },
    'lidar_pc': {
        'token': 'BLOB',
        'next_token': 'BLOB',
        'prev_token': 'BLOB',
        'ego_pose_token': 'BLOB',
        'lidar_token': 'BLOB',
        'scene_token': 'BLOB',
        'filename': 'VARCHAR(128)',
        'timestamp': 'INTEGER',
    },
    'lidar_box': {
        'token': 'BLOB',
        'lidar_pc_token': 'BLOB',
        'track_token': 'BLOB',
        'next_token': 'BLOB',
        'prev_token': 'BLOB',
        **{c: 'FLOAT' for c in ('x', 'y', 'z', 'width', 'length', 'height', 'vx', 'vy', 'vz', 'yaw', 'confidence')},
    },
    'track': {'token': 'BLOB', 'category_token': 'BLOB', 'width': 'FLOAT', 'length': 'FLOAT', 'height': 'FLOAT'},
    'category': {'token': 'BLOB', 'name': 'VARCHAR(64)', 'description': 'TEXT'},
    'scene': {
        'token': 'BLOB',
        'log_token': 'BLOB',
        'name': 'TEXT',
        'goal_ego_pose_token': 'BLOB',
        'roadblock_ids': 'TEXT',
    },
    'scenario_tag': {'token': 'BLOB', 'lidar_pc_token': 'BLOB', 'type': 'TEXT', 'agent_track_token': 'BLOB'},
    'traffic_light_status': {
        'token': 'BLOB',
        'lidar_pc_token': 'BLOB',
        'lane_connector_id': 'INTEGER',
        'status': 'VARCHAR(8)',
    },
    'camera': {
        'token': 'BLOB',
        'log_token': 'BLOB',
        'channel': 'VARCHAR(64)',
        'model': 'VARCHAR(64)',
        'translation': 'BLOB',
        'rotation': 'BLOB',
        'intrinsic': 'BLOB',
        'distortion': 'BLOB',
        'width': 'FLOAT',
        'height': 'FLOAT',
    },
    'image': {
        'token': 'BLOB',
        'next_token': 'BLOB',
        'prev_token': 'BLOB',
        'ego_pose_token': 'BLOB',
        'camera_token': 'BLOB',
        'filename_jpg': 'VARCHAR(128)',
        'timestamp': 'INTEGER',
    },
}

SCENE = 400  # frames per scene (20 s at 20 Hz)


@pytest.fixture
def log_db(tmp_path, make_small_log):
    """A 5-scene log; tags in every scene, only the middle scene (scene-0002, frames 800..1199) is valid."""
    log = make_small_log(tag_frames=(1000,))
    log.tags += [
        ScenarioTag(1100, 'changing_lane'),
        ScenarioTag(1000, 'near_multiple_vehicles'),
        ScenarioTag(100, 'changing_lane'),
        ScenarioTag(500, 'changing_lane'),
        ScenarioTag(1300, 'changing_lane'),
        ScenarioTag(1700, 'changing_lane'),
    ]
    return log, write_log(log, tmp_path / f'{log.log_name}.db')


def test_common_nuplan_db_schema_matches_reference(log_db):
    _, path = log_db
    con = sqlite3.connect(path)
    for table, columns in REFERENCE_SCHEMA.items():
        info = con.execute(f'PRAGMA table_info({table})').fetchall()
        assert {r[1]: r[2] for r in info} == columns, table
        assert [r[1] for r in info if r[5]] == ['token'], table  # token is the primary key
    assert con.execute('SELECT channel FROM lidar').fetchall() == [('MergedPointCloud',)]
    tokens = con.execute('SELECT token FROM lidar_pc').fetchall()
    assert all(isinstance(t, bytes) and len(t) == 8 for (t,) in tokens)
    assert len({t for (t,) in tokens}) == len(tokens) == 5 * SCENE
    assert con.execute('SELECT COUNT(*) FROM camera').fetchone() == con.execute('SELECT COUNT(*) FROM image').fetchone()
    assert con.execute('SELECT COUNT(*) FROM image').fetchone() == (0,)
    assert con.execute('SELECT location, map_version FROM log').fetchall() == [('test_town', 'us-test-town')]
    # pickled as the devkit's queries unpickle them, naming no global: any devkit and numpy version reads them
    for blob in con.execute('SELECT translation, rotation FROM lidar').fetchone():
        ops = [op.name for op, _, _ in pickletools.genops(blob)]
        assert ops[0] == 'PROTO' and not {'GLOBAL', 'STACK_GLOBAL', 'REDUCE'} & set(ops)
    with LogReader(path) as db:
        translation, rotation = db.lidar_pose()
    np.testing.assert_array_equal(translation, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rotation, [1.0, 0.0, 0.0, 0.0])
    assert con.execute('PRAGMA journal_mode').fetchone() == ('delete',)  # one self-contained file
    assert con.execute(
        "SELECT COUNT(*) FROM sqlite_master WHERE type = 'index' AND tbl_name = 'lidar_box' "
        "AND sql LIKE '%lidar_pc_token%'"
    ).fetchone() == (1,)
    con.close()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]


def test_common_nuplan_db_deterministic_bytes(tmp_path, make_small_log):
    a = write_log(make_small_log(num_scenes=3, scene_frames=40, tag_frames=(50,)), tmp_path / 'a' / 'log.db')
    b = write_log(make_small_log(num_scenes=3, scene_frames=40, tag_frames=(50,)), tmp_path / 'b' / 'log.db')
    assert a.read_bytes() == b.read_bytes()


def test_common_nuplan_db_discovery_valid_scenes_and_filters(log_db, tmp_path, make_small_log):
    log, path = log_db
    refs = discover_scenarios([path])
    # tags outside scene-0002 (the first two and last two scenes) are no candidates
    assert [(r.scenario_type, r.timestamp_us) for r in refs] == [
        ('changing_lane', int(log.timestamps_us[1100])),
        ('following_lane_with_lead', int(log.timestamps_us[1000])),
        ('near_multiple_vehicles', int(log.timestamps_us[1000])),
    ]
    assert all(r.log_name == log.log_name and r.map_name == 'us-test-town' and r.db_path == str(path) for r in refs)
    assert refs[1].token == refs[2].token
    assert [r.scenario_type for r in discover_scenarios([path], types=['changing_lane'])] == ['changing_lane']
    assert discover_scenarios([path], tokens=[refs[0].token]) == [refs[0]]
    many = [refs[0].token] + [f'{i:016x}' for i in range(40_000)]  # more than SQLite's parameter limit
    assert discover_scenarios([path], tokens=many) == [refs[0]]
    assert discover_scenarios([path], types=[]) == []
    # per_type caps each type, keeping the first in the deterministic order
    other = make_small_log(log_name='2021.06.01.13.00.00_other', tag_frames=(900, 950))
    path2 = write_log(other, tmp_path / 'other.db')
    both = discover_scenarios([path2, path], types=['following_lane_with_lead'], per_type=2)
    assert [r.log_name for r in both] == [log.log_name, other.log_name]
    assert both == discover_scenarios([path, path2], types=['following_lane_with_lead'], per_type=2)
    # untagged frames of valid scenes become 'unknown' candidates on request
    assert len(discover_scenarios([path], include_untagged=True)) == SCENE + 1
    # a valid scene without a goal is dropped (remove_invalid_goals)
    log.scenes[2].goal_frame = None
    assert discover_scenarios([write_log(log, tmp_path / 'nogoal.db')]) == []


def test_common_nuplan_db_load_scenario_round_trip(log_db):
    log, path = log_db
    ref = discover_scenarios([path], types=['following_lane_with_lead'])[0]
    sc = load_scenario(ref, '/nonexistent/maps')
    # iteration 0 = 3 s (60 frames) before the tag at frame 1000; 151 frames at 10 Hz; 20 history frames
    frames = np.concatenate([np.arange(900, 940, 2), np.arange(940, 1241, 2)])
    assert sc.history_len == 20 and sc.num_iterations == 151
    np.testing.assert_array_equal(sc.timestamps_us, log.timestamps_us[frames])
    assert sc.time_us_at(0) == log.timestamps_us[940] and sc.token == ref.token
    assert (sc.scenario_type, sc.log_name, sc.map_name, sc.db_path) == (
        'following_lane_with_lead',
        log.log_name,
        'us-test-town',
        str(path),
    )
    ego = np.array([[e.x, e.y, e.heading, e.vx, e.vy, e.ax, e.ay] for e in sc.ego_states])
    expected = log.ego[frames][:, [0, 1, 3, 4, 5, 6, 7]]
    np.testing.assert_array_equal(ego[:, [0, 1, 3, 4, 5, 6]], expected[:, [0, 1, 3, 4, 5, 6]])
    np.testing.assert_allclose(normalize_angle(ego[:, 2] - expected[:, 2]), 0.0, atol=1e-12)
    assert [e.time_us for e in sc.ego_states] == sc.timestamps_us.tolist()

    for k, f in enumerate(frames):
        objs = sc.tracked_objects[k]
        rows = log.boxes[log.boxes[:, 0] == f]
        assert objs.track_tokens == [log.tracks[int(t)].token for t in rows[:, 1]]
        np.testing.assert_array_equal(objs.pose, rows[:, [2, 3, 5]])
        np.testing.assert_array_equal(objs.size, rows[:, [8, 9, 10]])
        is_cone = rows[:, 1] == 2
        np.testing.assert_array_equal(objs.velocity[~is_cone], rows[~is_cone][:, [6, 7]])
        assert np.all(objs.velocity[is_cone] == 0.0)
        assert list(objs.types) == [
            [AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.TRAFFIC_CONE][int(t)] for t in rows[:, 1]
        ]
        assert len(set(objs.tokens)) == len(objs)
        lights = {str(c): TrafficLightStatus.from_string(s) for fr, c, s in log.traffic_lights if fr == f}
        assert sc.traffic_lights[k] == lights
    assert sc.lights_at(0) == {'10': TrafficLightStatus.GREEN, '11': TrafficLightStatus.RED}
    assert sc.route_roadblock_ids == ['100', '20', '101']
    goal = log.ego[3 * SCENE - 1]
    assert sc.mission_goal[:2] == (goal[0], goal[1])
    assert sc.mission_goal[2] == pytest.approx(float(normalize_angle(goal[3])), abs=1e-12)
    assert sc.expert_trajectory[0] is sc.ego_at(0)


def test_common_nuplan_db_short_history_at_log_start(tmp_path, make_small_log):
    """With only 10 frames (0.5 s) before iteration 0 the history holds the 5 frames at 10 Hz there are."""
    log = make_small_log(tag_frames=(70,))
    log.scenes[0].last_frame, log.scenes[1].first_frame, log.scenes[1].last_frame = 4, 5, 9
    log.scenes[2].first_frame = 10
    sc = load_scenario(discover_scenarios([write_log(log, tmp_path / 'short.db')])[0], None)
    assert sc.history_len == 5 and sc.num_iterations == 151
    np.testing.assert_array_equal(sc.timestamps_us[:7], log.timestamps_us[[0, 2, 4, 6, 8, 10, 12]])


def test_common_nuplan_db_bad_inputs(tmp_path, log_db):
    _, good = log_db
    missing = tmp_path / 'missing.db'
    with pytest.raises(DataError, match=f'{missing}: log database not found'):
        discover_scenarios([missing])
    garbage = tmp_path / 'garbage.db'
    garbage.write_bytes(b'\x00garbage' * 1000)
    with pytest.raises(DataError, match=f'{garbage}: not a SQLite log database'):
        LogReader(garbage)
    truncated = tmp_path / 'truncated.db'
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 3])
    with pytest.raises(DataError, match=f'{truncated}'):
        load_scenario(discover_scenarios([truncated])[0], None)
    no_table = tmp_path / 'no_table.db'
    no_table.write_bytes(good.read_bytes())
    con = sqlite3.connect(no_table)
    con.execute('DROP TABLE scenario_tag')
    con.commit()
    con.close()
    with pytest.raises(DataError, match=f'{no_table}: log database lacks table.*scenario_tag'):
        discover_scenarios([no_table])
    no_column = tmp_path / 'no_column.db'
    no_column.write_bytes(good.read_bytes())
    con = sqlite3.connect(no_column)
    con.execute('ALTER TABLE lidar_box DROP COLUMN yaw')
    con.commit()
    con.close()
    with pytest.raises(DataError, match=f'{no_column}: table lidar_box lacks column.*yaw'):
        LogReader(no_column)
    ref = discover_scenarios([good])[0]
    unknown = ScenarioRef(str(good), '0123456789abcdef', ref.scenario_type, ref.log_name, ref.map_name)
    with pytest.raises(DataError, match=f'{good}: no lidar_pc with scenario token 0123456789abcdef'):
        load_scenario(unknown, None)
    with pytest.raises(DataError, match='not a hex token'):
        discover_scenarios([good], tokens=['xyz'])
