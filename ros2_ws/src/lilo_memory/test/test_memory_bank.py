"""The bank on disk: durable adds (kill -9), refusal of foreign or corrupt files, encoder identity, retrieval."""

from __future__ import annotations

import math
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lilo_common.errors import ConfigError, DataError
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.config import MemoryConfig
from lilo_memory.index import VectorIndex, exact_search, unit
from lilo_planner.behavior import get_preset

DIM = 8
ENC = 'enc-a'


def _exp(i: int, v) -> Experience:
    return Experience(f'tok{i:05d}', 'log', f'splits/train/log{i}.db', 'map', f'type{i % 3}', 'train', v, f'scene {i}')


def _bank(tmp_path, **cfg):
    return MemoryBank.create(tmp_path / 'm.db', ENC, DIM, MemoryConfig(**cfg))


def test_create_refuses_existing_and_open_refuses_foreign_files(tmp_path):
    bank = _bank(tmp_path)
    bank.close()
    with pytest.raises(DataError, match='never overwritten'):
        _bank(tmp_path)
    junk = tmp_path / 'junk.db'
    junk.write_bytes(b'\x00' * 4096)
    with pytest.raises(DataError, match='not an SQLite database'):
        MemoryBank.open(junk)
    assert junk.read_bytes() == b'\x00' * 4096  # never written to
    foreign = tmp_path / 'foreign.db'
    sqlite3.connect(foreign).execute('CREATE TABLE t(x)').connection.commit()
    before = foreign.read_bytes()
    with pytest.raises(DataError, match='lacks tables'):
        MemoryBank.open(foreign)
    assert foreign.read_bytes() == before
    corrupt = tmp_path / 'corrupt.db'
    data = bytearray((tmp_path / 'm.db').read_bytes())
    data[100:] = b'\xff' * (len(data) - 100)
    corrupt.write_bytes(bytes(data))
    with pytest.raises(DataError, match='not'):
        MemoryBank.open(corrupt)
    with pytest.raises(DataError, match='does not exist'):
        MemoryBank.open(tmp_path / 'none.db')


def test_embeddings_of_another_encoder_or_size_are_refused(tmp_path):
    bank = _bank(tmp_path)
    with pytest.raises(ConfigError, match='encoder'):
        bank.add(_exp(0, np.ones(DIM)), 'enc-b')
    with pytest.raises(ConfigError, match='dimensions'):
        bank.add(_exp(0, np.ones(DIM + 1)), ENC)
    with pytest.raises(ConfigError, match='non-zero'):
        bank.add(_exp(0, np.zeros(DIM)), ENC)
    bank.add(_exp(0, np.ones(DIM)), ENC)
    with pytest.raises(DataError, match='already holds'):
        bank.add(_exp(0, np.ones(DIM)), ENC)
    with pytest.raises(ConfigError, match='encoder'):
        bank.search(np.ones(DIM), 1, encoder_hash='enc-b')
    assert len(bank) == 1


def test_search_returns_nearest_with_best_behaviors_and_a_reader_sees_commits(tmp_path):
    rng = np.random.default_rng(0)
    vecs = unit(rng.standard_normal((30, DIM)))
    bank = _bank(tmp_path)
    reader = MemoryBank.open(tmp_path / 'm.db', readonly=True)
    default, other = get_preset('default'), get_preset('default').with_values(name='cautious', min_gap=2.5)
    for i, v in enumerate(vecs):
        results = SimResult(f'tok{i:05d}', default, bank.code_version, 'ok', 50.0 + i, {})
        bank.add(_exp(i, v), ENC, results)
    bank.put_results([SimResult('tok00003', other, bank.code_version, 'ok', 99.0, {'m': 1.0})])
    r = bank.search(vecs[3] + 0.01, 4)
    assert r.neighbours[0].scenario_token == 'tok00003'
    assert r.neighbours[0].best_behavior.identity == other.identity and r.neighbours[0].best_score == 99.0
    assert r.neighbours[0].default_score == 53.0
    assert [n.distance for n in r.neighbours] == sorted(n.distance for n in r.neighbours)
    rows, _ = exact_search(vecs, unit(vecs[3] + 0.01), 4)
    assert [n.scenario_token for n in r.neighbours] == [f'tok{i:05d}' for i in rows]
    assert r.cluster_id == -1 and r.proven_behavior is None  # not clustered yet
    assert len(reader) == 0 and reader.refresh() and len(reader) == 30
    assert reader.best_of('tok00003')[1] == 99.0 and math.isnan(reader.best_of('nope')[1])
    with pytest.raises(DataError, match='read-only'):
        reader.add(_exp(99, vecs[0]), ENC)


def test_a_software_update_keeps_what_the_memory_learned_until_it_is_simulated_again(tmp_path):
    # results of two older code versions (any edit of the planner's source is a new version)
    vecs = unit(np.random.default_rng(1).standard_normal((3, DIM)))
    default, other = get_preset('default'), get_preset('default').with_values(name='cautious', min_gap=2.5)
    bank = _bank(tmp_path)
    bank.add(_exp(0, vecs[0]), ENC, SimResult('tok00000', other, 'oldest', 'ok', 99.0, {}))
    time.sleep(0.01)
    for i, v in enumerate(vecs):
        results = [SimResult(f'tok{i:05d}', default, 'older', 'ok', 60.0 + i, {})]
        if i == 0:
            bank.put_results(results + [SimResult('tok00000', other, 'older', 'ok', 90.0, {})])
        else:
            bank.add(_exp(i, v), ENC, results[0])
    bank.close()
    reader = MemoryBank.open(tmp_path / 'm.db', readonly=True)
    # the newest older version is read, whole: not the oldest's 99, not nothing
    assert reader.best_of('tok00000') == (other, 90.0)
    (first,) = reader.search(vecs[0], 1).neighbours
    assert (first.best_score, first.default_score) == (90.0, 60.0)
    assert reader.info()['scored_by_older_code'] == 3
    assert reader.cached('tok00000', default) is None  # the simulation cache reuses this version's results only
    reader.close()
    bank = MemoryBank.open(tmp_path / 'm.db')
    bank.put_results([SimResult('tok00000', default, bank.code_version, 'ok', 70.0, {})])
    assert bank.best_of('tok00000') == (default, 70.0)  # simulated again: the older scores give way
    assert bank.info()['scored_by_older_code'] == 2
    assert MemoryBank.open(tmp_path / 'm.db', readonly=True).best_of('tok00000') == (default, 70.0)


def test_hnsw_index_recall_against_exact():
    rng = np.random.default_rng(1)
    vecs = unit(rng.standard_normal((3000, 16)))
    exact, hnsw = VectorIndex(16, 'exact'), VectorIndex(16, 'hnsw', ef_search=128)
    exact.add(vecs)
    hnsw.add(vecs)
    queries = unit(vecs[:50] + 0.05 * rng.standard_normal((50, 16)))
    hits = sum(len(set(exact.search(q, 10)[0]) & set(hnsw.search(q, 10)[0])) for q in queries)
    assert hits / 500 >= 0.99


_WRITER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from lilo_memory.bank import Experience, MemoryBank
    bank = MemoryBank.open(sys.argv[1])
    rng = np.random.default_rng(0)
    for i in range(100000):
        token = f'tok{i:05d}'
        bank.add(Experience(token, 'log', 'x.db', 'map', 't', 'train', rng.standard_normal(8), ''), 'enc-a')
        print(token, flush=True)
    """
)


def test_kill_9_during_add_loses_no_committed_record(tmp_path):
    _bank(tmp_path).close()
    proc = subprocess.Popen([sys.executable, '-c', _WRITER, str(tmp_path / 'm.db')], stdout=subprocess.PIPE, text=True)
    committed = []
    deadline = time.monotonic() + 60
    while len(committed) < 40 and time.monotonic() < deadline:
        committed.append(proc.stdout.readline().strip())
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    committed += [line.strip() for line in proc.stdout if line.strip()]
    assert len(committed) >= 40
    bank = MemoryBank.open(tmp_path / 'm.db')
    assert set(committed) <= set(bank.tokens)
    assert bank._conn.execute('PRAGMA integrity_check').fetchone()[0] == 'ok'
    bank.add(_exp(99999, np.ones(DIM)), ENC)  # still writable after the crash
