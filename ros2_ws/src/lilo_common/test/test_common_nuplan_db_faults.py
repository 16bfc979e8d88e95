"""Hostile and broken logs: crafted pickles, non-finite ego poses, unreadable files, nuPlan's log table.

Every case names the file (and table, row, column where there is one) in a DataError; an unreadable log of a
split becomes one entry that fails when loaded instead of refusing the split.
"""

import os
import pickle
import shutil
import sqlite3

import numpy as np
import pytest

from lilo_common.dataset import load_split
from lilo_common.errors import DataError
from lilo_common.nuplan_db.reader import LogReader
from lilo_common.nuplan_db.scenario_builder import (
    UNKNOWN_TYPE,
    discover_scenarios,
    load_scenario,
    unreadable_log_ref,
)
from lilo_common.nuplan_db.schema import token_hex
from lilo_common.nuplan_db.sensor_pickle import dump_vector, load_vector
from lilo_common.nuplan_db.writer import write_log


@pytest.fixture
def good_db(tmp_path, make_small_log):
    return write_log(make_small_log(tag_frames=(1000,)), tmp_path / 'good.db')


def _copy(src, dst, *sql, params=()):
    shutil.copyfile(src, dst)
    con = sqlite3.connect(dst)
    for statement in sql:
        con.execute(statement, params)
    con.commit()
    con.close()
    return dst


class _Shell:
    def __init__(self, flag):
        self.flag = flag

    def __reduce__(self):
        return os.system, (f'touch {self.flag}',)


# --------------------------------------------------------------------------------- lidar pickles
def test_common_sensor_pickle_reads_what_nuplan_stores():
    for value in ([1.0, 2.0, 3.0], (1, 2, 3), np.array([1.0, 2.0, 3.0]), [np.float64(1), np.float32(2), np.int64(3)]):
        np.testing.assert_array_equal(load_vector(pickle.dumps(value, protocol=2), 'x', 3), [1.0, 2.0, 3.0])
    # the devkit's own test DBs pickle its Translation/Rotation list types (protocol 2 and 4 opcodes)
    translation = (
        b'\x80\x02cnuplan.database.common.data_types\nTranslation\nq\x00)\x81q\x01(G?\xf0\x00\x00\x00\x00\x00\x00'
        b'G@\x00\x00\x00\x00\x00\x00\x00G@\x08\x00\x00\x00\x00\x00\x00e.'
    )
    np.testing.assert_array_equal(load_vector(translation, 'x', 3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(load_vector(dump_vector([1, 0, 0, 0]), 'x', 4), [1.0, 0.0, 0.0, 0.0])


def test_common_sensor_pickle_refuses_crafted_payloads(tmp_path, good_db):
    flag = tmp_path / 'pwned'
    payloads = {
        'os.system': pickle.dumps(_Shell(flag)),
        'builtins.eval': pickle.dumps(eval),
        'object array': pickle.dumps(np.array([1.0, 'a', None], dtype=object)),
        'dict': pickle.dumps({'x': 1.0}),
        'nested list': pickle.dumps([[1.0, 2.0, 3.0]]),
        'strings': pickle.dumps(['1', '2', '3']),
        'NaN': pickle.dumps([1.0, float('nan'), 3.0]),
        'short': pickle.dumps([1.0, 2.0]),
        'garbage': b'\x80\x04not a pickle',
        'JSON': b'[0.0, 0.0, 0.0]',  # what this project wrote before
    }
    for what, blob in payloads.items():
        db = _copy(good_db, tmp_path / f'{what}.db', 'UPDATE lidar SET translation = ?', params=(blob,))
        with LogReader(db) as reader:
            (token,) = reader.execute('SELECT token FROM lidar')[0]
            with pytest.raises(DataError, match=f'{db}: table lidar, row {token_hex(token)}, translation') as err:
                reader.lidar_pose()
        if what in ('os.system', 'builtins.eval'):
            assert 'is not allowed' in str(err.value), what
    assert not flag.exists()


# --------------------------------------------------------------------------------- ego poses
@pytest.mark.parametrize(
    'value, sql_value',
    [(None, '?'), (float('nan'), '?'), ('NaN', '?'), (None, '9e999'), (None, '-9e999'), (None, 'NULL')],
    ids=['NULL', 'NaN bound (stored as NULL)', 'NaN text', '9e999 (inf)', '-inf', 'NULL literal'],
)
def test_common_nuplan_db_refuses_non_finite_ego_poses(tmp_path, good_db, value, sql_value):
    ref = discover_scenarios([good_db])[0]
    with LogReader(good_db) as reader:
        (pose,) = reader.execute('SELECT ego_pose_token FROM lidar_pc WHERE timestamp = ?', (ref.timestamp_us,))[
            0
        ]  # the anchor frame's pose: one of the scenario's
    params = (value, pose) if sql_value == '?' else (pose,)
    bad = _copy(good_db, tmp_path / 'bad.db', f'UPDATE ego_pose SET vx = {sql_value} WHERE token = ?', params=params)
    ref = discover_scenarios([bad])[0]
    with pytest.raises(DataError, match=f'{bad} .*table ego_pose, row {token_hex(pose)}: column vx is .*not a finite'):
        load_scenario(ref, None)


def test_common_nuplan_db_refuses_a_non_finite_goal(tmp_path, good_db):
    bad = _copy(
        good_db,
        tmp_path / 'bad_goal.db',
        'UPDATE ego_pose SET y = 9e999 WHERE token IN (SELECT goal_ego_pose_token FROM scene)',
    )
    with pytest.raises(DataError, match=f'{bad} .*table ego_pose, row [0-9a-f]{{16}}: column y is inf'):
        load_scenario(discover_scenarios([bad])[0], None)


# --------------------------------------------------------------------------------- unreadable logs
def _unreadable_logs(good_db, folder):
    folder.mkdir()
    data = good_db.read_bytes()
    (folder / 'random.db').write_bytes(np.random.default_rng(0).bytes(50_000))
    (folder / 'truncated.db').write_bytes(data[:-100])  # 100 bytes short: SQLite may never notice
    _copy(good_db, folder / 'no_table.db', 'DROP TABLE lidar_pc')
    return {
        'random.db': 'not a SQLite log database',
        'truncated.db': rf'log database is truncated \({len(data) - 100} of {len(data)} bytes\)',
        'no_table.db': 'lacks table.*lidar_pc',
    }


def test_common_nuplan_db_unreadable_logs_fail_alone_at_load(tmp_path, good_db):
    split = tmp_path / 'split'
    reasons = _unreadable_logs(good_db, split)
    shutil.copyfile(good_db, split / 'good.db')
    with pytest.raises(DataError, match='lacks table'):
        discover_scenarios(sorted(split.glob('*.db')))  # strict by default (data info, encoder features)
    refs = load_split(None, str(split), types=['following_lane_with_lead'], per_type=1)
    good = [r for r in refs if r.db_path.endswith('good.db')]
    assert len(good) == 1 and load_scenario(good[0], None).num_iterations == 151
    stand_ins = {os.path.basename(r.db_path): r for r in refs if r not in good}
    assert sorted(stand_ins) == sorted(reasons)  # whatever the type and count filters
    for name, ref in stand_ins.items():
        assert ref == unreadable_log_ref(ref.db_path) and ref.scenario_type == UNKNOWN_TYPE
        with pytest.raises(DataError, match=f'{ref.db_path}: .*({reasons[name]})'):
            load_scenario(ref, None)
    # stable tokens for --resume, however the folder is spelled
    relative = os.path.relpath(split)
    assert {r.token for r in load_split(None, str(split))} == {r.token for r in load_split(None, relative)}
    missing = split / 'gone.db'
    with pytest.raises(DataError, match='log database not found'):
        discover_scenarios([missing], keep_unreadable=True)


# --------------------------------------------------------------------------------- nuPlan's log table
def test_common_nuplan_db_map_name_comes_from_map_version(tmp_path, good_db):
    """nuPlan's logs hold the area in log.location and the map in log.map_version; our old files held the map
    name in both. Discovery takes map_version, as the devkit's get_scenarios_from_db does."""
    real = _copy(
        good_db, tmp_path / 'real.db', "UPDATE log SET location = 'las_vegas', map_version = 'us-nv-las-vegas-strip'"
    )
    old = _copy(good_db, tmp_path / 'old.db', "UPDATE log SET location = 'us-test-town'")
    assert {r.map_name for r in discover_scenarios([real])} == {'us-nv-las-vegas-strip'}
    assert {r.map_name for r in discover_scenarios([old])} == {'us-test-town'}
