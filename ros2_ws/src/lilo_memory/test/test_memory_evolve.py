"""Planner generation on real closed-loop simulations: kill -9 during evolve, the cache, the acceptance rule,
and that sharing behavior-independent work does not change a score."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory.bank import MemoryBank
from lilo_memory.config import MemoryConfig
from lilo_memory.evolve import CachedSimulator, evolve
from lilo_memory.experiences import resolve_ref
from lilo_memory.grid import load_grid
from lilo_memory.operations import add_from_dataset, init_memory
from lilo_planner.behavior import get_preset

TYPES = ['following_lane_with_lead', 'stationary_in_traffic', 'near_multiple_vehicles', 'changing_lane']
# one cluster of everything (eps = 2 covers the sphere), so the test evolves exactly one cluster
CONFIG = MemoryConfig(eps=2.0, min_samples=2, min_validation=1, validation_fraction=0.5, halving_start=1)

_EVOLVE = textwrap.dedent(
    """
    import sys
    from lilo_memory.bank import MemoryBank
    from lilo_memory.evolve import evolve
    evolve(MemoryBank.open(sys.argv[1]), sys.argv[2], grid='small', halving=True, workers=1)
    """
)


@pytest.fixture(scope='module')
def memory(small_dataset, tmp_path_factory):
    path = tmp_path_factory.mktemp('memory') / 'm.db'
    with init_memory(path, default_checkpoint_path(), CONFIG) as bank:
        out = add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
    assert out['added'] == 4
    return path


def test_kill_9_during_evolve_then_the_cache_and_the_acceptance_rule(memory, small_dataset):
    proc = subprocess.Popen([sys.executable, '-c', _EVOLVE, str(memory), str(small_dataset)])
    reader = MemoryBank.open(memory, readonly=True)
    deadline = time.monotonic() + 120
    while reader.count_results() == 0 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    seen = reader.count_results()
    assert seen > 0
    bank = MemoryBank.open(memory)
    assert len(bank) == 4 and bank.count_results() >= seen  # nothing committed was lost
    assert bank._conn.execute('PRAGMA integrity_check').fetchone()[0] == 'ok'

    first = evolve(bank, small_dataset, grid='small', halving=True, workers=1)
    assert first['cache_hits'] >= seen  # the killed run's results are reused, not simulated again
    assert len(first['clusters_evolved']) == 1
    again = evolve(bank, small_dataset, grid='small', halving=True, workers=1, clusters=list(bank.clusters))
    assert again['simulated'] == 0 and again['cache_hits'] > 0
    assert again['clusters_evolved'][0]['proven'] == first['clusters_evolved'][0]['proven']

    (info,) = bank.clusters.values()
    assert info.size == 4 and info.validation_tokens and info.tuning_tokens
    assert not set(info.validation_tokens) & set(info.tuning_tokens)
    if info.proven is None:
        assert info.proven_val_score == info.default_val_score
    else:
        assert info.proven_val_score - info.default_val_score >= CONFIG.margin
    # the retrieval carries the cluster and its decision
    r = bank.search(bank.embeddings()[0], 3)
    assert r.cluster_id == info.id and r.proven_behavior == info.proven
    assert all(n.default_score == n.default_score for n in r.neighbours)  # every member was driven by default


def test_shared_work_gives_the_same_scores(memory, small_dataset):
    from lilo_common.dataset import maps_root
    from lilo_sim_bridge.evaluation.behaviors import behaviors_task, run_behaviors_task

    bank = MemoryBank.open(memory, readonly=True)
    token = bank.tokens[0]
    behaviors = list(load_grid('small').candidates[:2])
    ref = resolve_ref(bank, token, small_dataset)
    shared = run_behaviors_task(behaviors_task(ref, maps_root(small_dataset), behaviors, share=True))
    alone = run_behaviors_task(behaviors_task(ref, maps_root(small_dataset), behaviors, share=False))
    assert [r['status'] for r in shared] == ['ok', 'ok']
    assert [r['score'] for r in shared] == [r['score'] for r in alone]
    assert [r['metrics'] for r in shared] == [r['metrics'] for r in alone]


def test_a_memory_reusing_another_ones_simulations_ends_as_if_it_ran_them(memory, small_dataset, tmp_path):
    first = MemoryBank.open(memory)
    evolve(first, small_dataset, grid='small', halving=True, workers=1)  # a cache hit where the test above ran
    second = tmp_path / 'second.db'
    with init_memory(second, default_checkpoint_path(), CONFIG) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, cache_from=(str(memory),))
        out = evolve(bank, small_dataset, grid='small', halving=True, workers=1, cache_from=(str(memory),))
        assert out['simulated'] == 0 and out['cache_hits'] > 0
        ((a, b),) = zip(first.clusters.values(), bank.clusters.values(), strict=True)
        assert (a.proven, a.proven_val_score, a.default_val_score) == (
            b.proven,
            b.proven_val_score,
            b.default_val_score,
        )
        assert all(bank.best_of(t) == first.best_of(t) for t in bank.tokens)
    # a record of another log under the same token is never taken from the other memory
    with MemoryBank.open(memory, readonly=True) as other, MemoryBank.open(second) as bank:
        token = bank.tokens[0]
        bank.refs[0] = ('another-log', *bank.refs[0][1:])
        bank._conn.execute('DELETE FROM results WHERE token = ?', (token,))
        sim = CachedSimulator(bank, str(small_dataset), 1, cache_from=(str(memory),))
        sim.scores([get_preset('default')], [token])
        assert sim.stats.simulated == 1 and other.cached(token, get_preset('default')) is not None
