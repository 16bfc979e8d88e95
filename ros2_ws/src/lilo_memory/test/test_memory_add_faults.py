"""`lilo memory add` under faults (issue 25): killed mid-add, two writers, an unreadable log in the split."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from lilo_common.cli import main
from lilo_common.dataset import split_db_paths
from lilo_common.errors import ConfigError
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory.bank import NOISE, MemoryBank
from lilo_memory.clustering import batch_dbscan
from lilo_memory.operations import add_from_dataset, init_memory
from lilo_planner.behavior import get_preset

TYPES = ['following_lane_with_lead', 'stationary_in_traffic', 'near_multiple_vehicles', 'changing_lane']


def _records(path) -> int:
    conn = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
    try:
        return conn.execute('SELECT COUNT(*) FROM experiences').fetchone()[0]
    except sqlite3.OperationalError:  # the writer holds a lock for a moment
        return 0
    finally:
        conn.close()


def test_an_add_killed_between_its_embeddings_and_its_drives_is_completed_by_the_rerun(small_dataset, tmp_path, capsys):
    path = tmp_path / 'm.db'
    init_memory(path, default_checkpoint_path()).close()
    argv = ['memory', 'add', '--memory', str(path), '--data', str(small_dataset), '--split', 'val14']
    argv += ['--types', *TYPES, '--workers', '1']
    proc = subprocess.Popen([sys.executable, '-m', 'lilo_common.cli', *argv], stderr=subprocess.DEVNULL)
    try:
        # kill -9 once the first embeddings are committed: the default drives (seconds each) have not ended
        while _records(path) == 0 and proc.poll() is None:
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    with MemoryBank.open(path, readonly=True) as bank:
        cut = bank.undriven()
        assert len(bank) >= 1 and cut, 'the kill came after the drives: the cut-off state was not reached'
    assert main(['memory', 'info', '--memory', str(path), '--json']) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)['without_default_drive'] == len(cut)
    assert f'{len(cut)} record(s) have no default drive' in out.err

    assert main([*argv, '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['records'] == 4 and summary['without_default_drive'] == 0
    assert summary['driven_again'] == len(set(cut))
    with MemoryBank.open(path, readonly=True) as bank:
        assert bank.undriven() == [] and bank.count_results() == 4
        r = bank.search(bank.embeddings()[0], 4)
        assert all(np.isfinite(n.default_score) for n in r.neighbours)
    assert main(['memory', 'info', '--memory', str(path)]) == 0
    assert 'no default drive' not in capsys.readouterr().err


def test_a_second_writer_is_refused_by_name_and_a_stale_view_is_refreshed_under_the_lock(small_dataset, tmp_path):
    path = tmp_path / 'm.db'
    init_memory(path, default_checkpoint_path()).close()
    holder = subprocess.Popen(
        [
            sys.executable,
            '-c',
            'import sys, time\n'
            'from lilo_memory.lock import MemoryWriterLock\n'
            'MemoryWriterLock(sys.argv[1], "lilo memory add --split val14").__enter__()\n'
            'print("held", flush=True)\n'
            'time.sleep(120)\n',
            str(path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == 'held'
        with (
            MemoryBank.open(path) as bank,
            pytest.raises(ConfigError, match=rf'being written by another process \(pid {holder.pid}'),
        ):
            add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
        assert _records(path) == 0
    finally:
        holder.kill()
        holder.wait()
    # a writer that opened the memory before another one clustered it reads that first, under the lock
    stale, other = MemoryBank.open(path), MemoryBank.open(path)
    first = add_from_dataset(other, small_dataset, 'val14', per_type=1, simulate=False)
    assert first['records'] == 14 and other.eps is not None
    fixed = other.eps
    second = add_from_dataset(stale, small_dataset, 'val14', per_type=1, simulate=False)
    assert second['added'] == 0
    with MemoryBank.open(path, readonly=True) as bank:
        assert bank.eps == fixed  # the density parameters are fixed once, whoever adds next
        labels, core = batch_dbscan(bank.embeddings(), bank.eps, bank.min_samples)
        assert np.array_equal(core, bank.core)
        assert np.array_equal(labels == NOISE, bank.labels == NOISE)


def test_an_unreadable_log_is_skipped_by_name_and_the_rest_of_the_split_is_added(small_dataset, tmp_path, capsys):
    folder = tmp_path / 'split'
    folder.mkdir()
    logs = [p for p in split_db_paths(small_dataset, 'val14') if any(t in p.name for t in TYPES[:2])]
    for p in logs:
        (folder / p.name).symlink_to(p)
    junk = folder / 'zz-broken.db'
    junk.write_bytes(b'not a database at all' * 100)
    path = tmp_path / 'm.db'
    init_memory(path, default_checkpoint_path()).close()
    argv = ['memory', 'add', '--memory', str(path), '--data', str(small_dataset), '--split', str(folder)]
    assert main([*argv, '--workers', '1', '--json']) == 0
    out = capsys.readouterr()
    summary = json.loads(out.out)
    assert summary['added'] == 2 and summary['simulated'] == 2
    ((skip),) = summary['skipped']
    assert skip['log'] == str(junk) and skip['reason']
    assert f'skipped {junk}' in out.err
    with MemoryBank.open(path, readonly=True) as bank:
        assert len(bank) == 2 and bank.cached(bank.tokens[0], get_preset('default')) is not None


def test_evolve_commits_each_simulation_as_it_arrives_with_the_scores_of_one_shared_task(small_dataset, tmp_path):
    from lilo_common.dataset import maps_root
    from lilo_memory.evolve import CachedSimulator
    from lilo_memory.experiences import resolve_ref
    from lilo_memory.grid import load_grid
    from lilo_sim_bridge.evaluation.behaviors import behaviors_task, run_behaviors_task
    from lilo_sim_bridge.evaluation.results import to_percent

    path = tmp_path / 'm.db'
    with init_memory(path, default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES[:1], per_type=1, simulate=False)
        token, behaviors = bank.tokens[0], list(load_grid('small').candidates)
        assert len(behaviors) == 3
        commits = []
        put_results = bank.put_results

        def counted(results):  # the real write, counted: how many results each transaction holds
            commits.append(len(results))
            put_results(results)

        bank.put_results = counted
        scores = CachedSimulator(bank, str(small_dataset), workers=1).scores(behaviors, [token])
        assert commits == [1, 1, 1]
        ref = resolve_ref(bank, token, small_dataset)
    together = run_behaviors_task(behaviors_task(ref, maps_root(small_dataset), behaviors))
    assert [scores[token, b.value_hash] for b in behaviors] == [to_percent(r['score']) for r in together]
