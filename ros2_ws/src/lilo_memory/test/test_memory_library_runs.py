"""Every library behavior on real closed-loop simulations: kept per scenario, resumed, borrowed from memories."""

from __future__ import annotations

import json

import pytest

from lilo_common.dataset import load_split
from lilo_common.errors import DataError
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory import library_runs
from lilo_memory.bank import SimResult
from lilo_memory.code_version import code_version
from lilo_memory.grid import load_grid
from lilo_memory.library_runs import library_scores
from lilo_memory.operations import add_from_dataset, init_memory

TYPES = ['following_lane_with_lead', 'stationary_in_traffic']


@pytest.fixture(scope='module')
def refs(small_dataset):
    return load_split(small_dataset, 'val14', types=TYPES, per_type=1)


def test_every_behavior_once_then_resumed_without_simulating(refs, small_dataset, tmp_path, monkeypatch):
    behaviors = load_grid('small').candidates
    scores = library_scores(refs, small_dataset, behaviors, tmp_path, progress=False)
    assert set(scores) == {r.token for r in refs}
    for per in scores.values():
        assert list(per) == [b.identity for b in behaviors]
        assert all(0.0 <= s <= 100.0 for s in per.values())
    stored = json.loads((tmp_path / f'{refs[0].token}.json').read_text())
    assert stored['code_version'] == code_version() and len(stored['results']) == len(behaviors)
    assert library_runs.stored_scores(tmp_path) == scores  # what a report reads back from the folder

    def no_simulation(*args, **kwargs):
        raise AssertionError('a rerun simulated again')

    monkeypatch.setattr('lilo_sim_bridge.evaluation.behaviors.evaluate_behaviors', no_simulation)
    assert library_scores(refs, small_dataset, behaviors, tmp_path, progress=False) == scores


def test_a_memory_s_cached_result_is_used_instead_of_a_simulation(refs, small_dataset, tmp_path, monkeypatch):
    behaviors = load_grid('small').candidates[:1]
    path = tmp_path / 'm.db'
    with init_memory(path, default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
        bank.put_results([SimResult(r.token, behaviors[0], code_version(), 'ok', 42.5, {}) for r in refs])
    monkeypatch.setattr('lilo_sim_bridge.evaluation.behaviors.evaluate_behaviors', pytest.fail)
    scores = library_scores(refs, small_dataset, behaviors, tmp_path / 'out', cache_from=(str(path),), progress=False)
    assert scores == {r.token: {behaviors[0].identity: 42.5} for r in refs}


def test_a_corrupt_result_file_is_named(refs, small_dataset, tmp_path):
    (tmp_path / f'{refs[0].token}.json').write_text('{not json')
    with pytest.raises(DataError, match=refs[0].token):
        library_scores(refs, small_dataset, load_grid('small').candidates, tmp_path, progress=False)


def test_results_of_other_code_are_simulated_again(refs, small_dataset, tmp_path):
    behaviors = load_grid('small').candidates[:1]
    ref = refs[0]
    library_runs._save(
        tmp_path / f'{ref.token}.json', ref, 'older', {behaviors[0].value_hash: {'status': 'ok', 'score': 1.0}}
    )
    assert library_runs.stored_scores(tmp_path) == {}  # nor read back
    scores = library_scores([ref], small_dataset, behaviors, tmp_path, progress=False)
    assert json.loads((tmp_path / f'{ref.token}.json').read_text())['code_version'] == code_version()
    assert scores[ref.token][behaviors[0].identity] != 1.0


def test_the_command_chooses_best_fixed_on_the_learning_split_and_scores_it_on_the_other(tmp_path):
    from lilo_common.cli import main
    from lilo_memory.rivals import best_fixed
    from lilo_scenarios.generate import generate_split

    data = tmp_path / 'data'
    for split in ('train', 'val14'):
        generate_split(split, data, per_type=1, seed=3, workers=1, types=tuple(TYPES))
    out = tmp_path / 'out'
    argv = ['memory', 'library', '--data', str(data), '--split', 'val14', '--out', str(out), '--grid', 'small']
    assert main([*argv, '--fixed-from', 'train']) == 0
    table = json.loads((out / 'table-val14.json').read_text())
    assert table['chosen_on'] == 'train'
    order = table['order']
    train = library_runs.stored_scores(out / 'train')
    assert len(train) == len(TYPES) and table['fixed_behavior'] == best_fixed(train, order)
    assert set(table['rows']) == {*TYPES, 'total'}
    total = table['rows']['total']
    assert total['default'] <= total['oracle'] and total['best_fixed'] <= total['oracle']
    assert main(argv + ['--types', 'no_such_type']) == 2


def test_resolved_to_the_oracle_it_drives_less_and_gives_the_full_library_s_answers(refs, small_dataset, tmp_path):
    """Each scenario searched in library order up to its first drive at the ceiling, plus its rivals' behaviors:
    the oracle, the oracle's behavior and every score it holds are the full library's; the rest is not driven,
    and a later call without ``rivals`` fills it in."""
    from lilo_memory.library import behavior_library
    from lilo_memory.rivals import CEILING, check_resolved, oracle, oracle_behaviors

    behaviors = behavior_library('small')
    order = [b.identity for b in behaviors]
    rival = {r.token: (order[-1],) for r in refs}  # a preset, last in the order: driven whatever the search finds
    resolved = library_scores(refs, small_dataset, behaviors, tmp_path / 'r', rivals=rival, progress=False)
    full = library_scores(refs, small_dataset, behaviors, tmp_path / 'f', progress=False)
    check_resolved(resolved, order, rival)
    assert oracle(resolved) == oracle(full) and oracle_behaviors(resolved, order) == oracle_behaviors(full, order)
    for token, per in resolved.items():
        assert per == {b: full[token][b] for b in per} and order[-1] in per
        first = next((i for i, b in enumerate(order) if full[token][b] >= CEILING), len(order) - 1)
        assert set(per) == {*order[: first + 1], order[-1]}  # nothing after the first at the ceiling
    assert sum(map(len, resolved.values())) < sum(map(len, full.values()))  # the data has a search that ended early
    assert library_scores(refs, small_dataset, behaviors, tmp_path / 'r', progress=False) == full
