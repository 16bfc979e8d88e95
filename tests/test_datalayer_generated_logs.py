"""The data layer on generated splits: what nuPlan's devkit reads in every log, and an evaluation over a split
with broken logs, which scores the readable scenarios and fails each broken log alone with its reason, as
nuPlan's runner fails one scenario (issue 14)."""

import shutil
import sqlite3

import numpy as np

from lilo_common.dataset import load_split, maps_root, split_db_paths
from lilo_common.nuplan_db.reader import LogReader
from lilo_sim_bridge.evaluation.runner import evaluate


def test_generated_logs_hold_what_the_devkit_reads(small_dataset):
    for path in split_db_paths(small_dataset, 'val14'):
        with LogReader(path) as db:
            ((location, map_name),) = db.execute('SELECT location, map_version FROM log')
            assert map_name.startswith('lilo-synth-') and location == map_name[len('lilo-') :].replace('-', '_')
            assert {'camera', 'image'} <= set(db.tables())
            translation, rotation = db.lidar_pose()
        assert np.isfinite(translation).all() and np.linalg.norm(rotation) == 1.0


def test_eval_fails_each_unreadable_log_alone(small_dataset, tmp_path):
    data = tmp_path / 'data'
    shutil.copytree(small_dataset, data)
    split = data / 'splits' / 'val14'
    good = sorted(split.glob('*.db'))
    (split / 'random.db').write_bytes(bytes(range(256)) * 64)
    (split / 'truncated.db').write_bytes(good[0].read_bytes()[:-4096])
    shutil.copyfile(good[1], split / 'no_table.db')
    con = sqlite3.connect(split / 'no_table.db')
    con.execute('DROP TABLE ego_pose')
    con.commit()
    con.close()

    refs = load_split(data, 'val14', types=['stationary_in_traffic'])
    summary = evaluate('log_replay', refs, maps_root(data), workers=1, out=tmp_path / 'out', progress=False)
    assert summary['num_scenarios'] == 1 and summary['num_failed'] == 3  # scored, failed
    reasons = sorted(summary['failed'].values())
    assert [r.split(': ', 1)[0].rsplit('/', 1)[-1] for r in reasons] == ['no_table.db', 'random.db', 'truncated.db']
    assert 'lacks table(s) ego_pose' in reasons[0]
    assert 'not a SQLite log database' in reasons[1]
    assert 'log database is truncated' in reasons[2]
    assert summary['final_score'] > 90.0  # the readable scenario still counts
