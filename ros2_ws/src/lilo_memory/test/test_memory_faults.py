"""Faults of a hostile pass on the bank (issue 25): ties, logically corrupt fields, read-only storage, k."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from lilo_common.errors import ConfigError, DataError
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.config import MemoryConfig
from lilo_memory.evolve import update_clusters
from lilo_memory.index import unit
from lilo_planner.behavior import get_preset

DIM = 8
ENC = 'enc-a'


def _exp(i: int, v) -> Experience:
    return Experience(f'tok{i:05d}', 'log', f'splits/train/log{i}.db', 'map', 'type', 'train', v, f'scene {i}')


def _clustered(path, n=12):
    """A memory of ``n`` records around one centre, clustered, each with a default result."""
    rng = np.random.default_rng(0)
    centre = unit(rng.standard_normal(DIM))
    default = get_preset('default')
    with MemoryBank.create(path, ENC, DIM, MemoryConfig(eps=0.2, min_samples=3)) as bank:
        for i in range(n):
            v = unit(centre + 0.02 * rng.standard_normal(DIM))
            bank.add(_exp(i, v), ENC, SimResult(f'tok{i:05d}', default, bank.code_version, 'ok', 50.0, {}))
        update_clusters(bank)
        return bank.embeddings()[0].copy()


def test_tied_scores_give_the_same_best_behavior_whatever_order_they_were_stored_in(tmp_path):
    default = get_preset('default')
    a = default.with_values(name='a', min_gap=2.5)
    b = default.with_values(name='b', min_gap=0.5)
    bests = set()
    for order in ((a, b), (b, a)):
        path = tmp_path / f'{order[0].name}.db'
        with MemoryBank.create(path, ENC, DIM) as bank:
            bank.add(_exp(0, np.ones(DIM)), ENC)
            for behavior in order:  # two workers finishing in either order
                bank.put_results([SimResult('tok00000', behavior, bank.code_version, 'ok', 80.0, {})])
            live = bank.best_of('tok00000')[0].value_hash
        with MemoryBank.open(path, readonly=True) as reader:
            loaded = reader.best_of('tok00000')[0].value_hash
        assert live == loaded
        bests.add(loaded)
    assert len(bests) == 1
    # the default wins a tie against any other behavior, stored first or last
    with MemoryBank.open(tmp_path / 'a.db') as bank:
        bank.put_results([SimResult('tok00000', default, bank.code_version, 'ok', 80.0, {})])
        assert bank.best_of('tok00000')[0].value_hash == default.value_hash
        assert MemoryBank.open(bank.path, readonly=True).best_of('tok00000')[0] == default


@pytest.mark.parametrize(
    ('sql', 'params', 'field'),
    [
        ("UPDATE meta SET value = 'nan' WHERE key = 'eps'", (), 'meta.eps'),
        ("UPDATE meta SET value = 'abc' WHERE key = 'eps'", (), 'meta.eps'),
        ("UPDATE meta SET value = '0' WHERE key = 'eps'", (), 'meta.eps'),
        ("UPDATE meta SET value = 'x' WHERE key = 'min_samples'", (), 'meta.min_samples'),
        ("UPDATE meta SET value = '{' WHERE key = 'config'", (), 'meta.config'),
        ("UPDATE meta SET value = 'seven' WHERE key = 'dim'", (), 'meta.dim'),
        ('UPDATE experiences SET embedding = ? WHERE id = 1', (b'\x00' * 12,), 'experiences.embedding of tok00000'),
        (
            'UPDATE experiences SET embedding = ? WHERE id = 1',
            (np.full(DIM, np.nan, np.float32).tobytes(),),
            'experiences.embedding of tok00000',
        ),
        ("UPDATE clusters SET proven_json = '{not json'", (), 'proven_json'),
        ('UPDATE clusters SET proven_json = \'{"decel_max": "fast"}\'', (), 'proven_json'),
        ("UPDATE clusters SET tuning_tokens = '5'", (), 'tuning_tokens'),
        ("UPDATE results SET behavior_json = '[]'", (), 'results.behavior_json'),
        ("UPDATE results SET score = 'abc'", (), 'results.score'),
    ],
)
def test_a_logically_corrupt_field_is_a_data_error_naming_the_file_and_the_field(tmp_path, sql, params, field):
    path = tmp_path / 'm.db'
    _clustered(path)
    conn = sqlite3.connect(path)
    conn.execute(sql, params)
    conn.commit()
    conn.close()
    for readonly in (True, False):
        with pytest.raises(DataError, match=str(path)) as err:
            MemoryBank.open(path, readonly=readonly)
        assert field in str(err.value)


def test_a_nan_score_or_an_out_of_range_one_is_never_written(tmp_path):
    with MemoryBank.create(tmp_path / 'm.db', ENC, DIM) as bank:
        bank.add(_exp(0, np.ones(DIM)), ENC)
        for score in (float('nan'), 150.0):
            with pytest.raises(DataError, match='score of result tok00000'):
                bank.put_results([SimResult('tok00000', get_preset('default'), bank.code_version, 'ok', score, {})])
        assert bank.count_results() == 0


def test_k_below_one_is_refused_wherever_k_is_taken(tmp_path, capsys):
    from lilo_common.cli import main
    from lilo_common.runtime.parameters import resolve_parameters
    from lilo_memory.memory_node import MemoryNode

    query = _clustered(tmp_path / 'm.db')
    node_params = {'memory': 'm.db', 'data_dir': 'd', 'k': 8, 'grid': 'small', 'halving': False, 'workers': 1}
    node_params['refresh_period_s'] = 1.0
    assert resolve_parameters(MemoryNode.PARAMETERS, node_params, MemoryNode.NAME).k == 8
    with MemoryBank.open(tmp_path / 'm.db', readonly=True) as bank:
        assert len(bank.search(query).neighbours) == 8  # None: the memory's k
        for k in (0, -3, 2.5, True):
            with pytest.raises(ConfigError, match='at least 1'):
                bank.search(query, k)
    for k in (0, -3):
        with pytest.raises(ConfigError, match=r'k = -?\d is below its minimum 1'):
            MemoryConfig.from_dict({'k': k})
        with pytest.raises(ConfigError, match="'k'"):
            resolve_parameters(MemoryNode.PARAMETERS, {**node_params, 'k': k}, MemoryNode.NAME)
    argv = ['memory', 'search', '--memory', str(tmp_path / 'm.db'), '--data', str(tmp_path), '--scenario', 'tok00000']
    assert main([*argv, '--k', '0']) == 2
    assert 'k (neighbours per look-up) must be a whole number of at least 1, got 0' in capsys.readouterr().err


_READ_ONLY = textwrap.dedent(
    """
    import sys
    from lilo_common.errors import DataError
    from lilo_memory.bank import MemoryBank
    with MemoryBank.open(sys.argv[1], readonly=True) as bank:
        print('records', len(bank), 'cluster', bank.search(bank.embeddings()[0], 3).cluster_id)
    try:
        MemoryBank.open(sys.argv[1])
    except DataError as err:
        print('refused:', err)
    """
)


def _on_read_only_mount(folder, *argv) -> subprocess.CompletedProcess:
    """Run python ``argv`` with ``folder`` bind-mounted read-only (a user and mount namespace: no root needed)."""
    unshare = shutil.which('unshare')
    if unshare is None or subprocess.run([unshare, '-rm', 'true'], capture_output=True).returncode != 0:
        pytest.skip('needs unshare -rm (user namespaces) for a read-only mount')
    script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"'
    return subprocess.run(
        [unshare, '-rm', 'sh', '-c', script, str(folder), sys.executable, *argv],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_memory_on_read_only_storage_is_read_and_refused_for_writing_by_name(tmp_path):
    folder = tmp_path / 'ro'
    folder.mkdir()
    _clustered(folder / 'm.db')
    assert sorted(p.name for p in folder.iterdir()) == ['m.db']  # closed cleanly: no -wal, no -shm
    done = _on_read_only_mount(folder, '-c', _READ_ONLY, str(folder / 'm.db'))
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == 'records 12 cluster 0'
    assert lines[1].startswith(f'refused: memory {folder / "m.db"} is read-only (read-only storage)')
    assert sorted(p.name for p in folder.iterdir()) == ['m.db']


def test_commits_left_in_the_wal_on_read_only_storage_are_refused_not_skipped(tmp_path):
    folder = tmp_path / 'ro'
    folder.mkdir()
    _clustered(folder / 'm.db')
    holder = MemoryBank.open(folder / 'm.db')  # keeps the -wal: an open writer never checkpoints it away
    holder._conn.execute('PRAGMA wal_autocheckpoint=0')
    holder.add(_exp(99, np.ones(DIM)), ENC)
    shutil.copytree(folder, tmp_path / 'copy')  # as a snapshot onto read-only media would hold it
    holder.close()
    done = _on_read_only_mount(tmp_path / 'copy', '-c', _READ_ONLY, str(tmp_path / 'copy' / 'm.db'))
    assert done.returncode != 0
    assert 'with commits still in its -wal file' in done.stderr
