"""Each ``lilo experiment NAME --small`` end to end: report, JSON and figures, held out.

The small benchmark (three types, one or two scenarios each) is generated once for the module and shared;
LiloDriver decides with the ``memory_vote`` backend except in the efficiency run, where the LLM's latency is
the point.
"""

from __future__ import annotations

import json

import pytest

from lilo_common.cli import main as lilo


@pytest.fixture(scope='module')
def small_data(tmp_path_factory):
    from lilo_bringup.experiments.cli import SMALL_GRID, SMALL_PER_TYPE, SMALL_POOL_FACTOR, SMALL_TYPES
    from lilo_bringup.experiments.common import Experiment, Sizes

    root = tmp_path_factory.mktemp('experiment_data')
    sizes = Sizes(dict(SMALL_PER_TYPE), list(SMALL_TYPES), SMALL_GRID, SMALL_POOL_FACTOR)
    Experiment('data', root, root, sizes, workers=2).ensure_splits(list(SMALL_PER_TYPE))
    return root


def _run(name, data, out, *extra) -> dict:
    assert lilo(['experiment', name, '--small', '--data', str(data), '--out', str(out), '--workers', '2', *extra]) == 0
    payload = json.loads((out / f'{name}.json').read_text()) | {'out': str(out)}
    assert (out / f'{name}.md').is_file()
    assert payload['tuned_tokens'] and payload['scored_tokens']
    assert not set(payload['tuned_tokens']) & set(payload['scored_tokens'])
    return payload


def test_lifelong_phases(small_data, tmp_path):
    payload = _run('lifelong', small_data, tmp_path / 'a', '--reasoner', 'memory_vote')
    names = [p['name'] for p in payload['phases']]
    assert names == ['initial (common)', '+ W']  # --small holds W of the rare types
    for phase in payload['phases']:
        assert {'name', 'Common', 'W', 'N', 'C', 'T', 'Total'} <= set(phase)
    assert (tmp_path / 'a' / 'figures' / 'lifelong_phases.png').is_file()
    fixed, oracle = payload['references']
    assert fixed['name'].startswith('best fixed') and oracle['name'].startswith('oracle')
    assert oracle['Total'] >= max(fixed['Total'], payload['baseline']['Total']) - 1e-6
    assert all('headroom_share' in p and 'regret' in p for p in payload['phases'])
    for phase in payload['phases']:  # the paired difference is the phase's total minus best fixed's
        diff = phase['vs_best_fixed']
        assert diff['mean'] == pytest.approx(phase['Total'] - fixed['Total'], abs=1e-4)
        assert diff['low'] <= diff['mean'] <= diff['high']


def _check_rivals(payload: dict) -> None:
    """Best fixed was chosen on the learning splits (tuned) and the oracle bounds every library behavior."""
    learning = {json.loads(p.read_text())['token'] for p in _library_files(payload, ('train', 'learn14-hard'))}
    assert learning and learning <= set(payload['tuned_tokens'])
    for table in payload['rivals'].values():
        total = table['rows']['total']
        assert table['chosen_on'] == 'train + learn14-hard'
        assert total['oracle'] >= max(total['best_fixed'], total['default'], total['best_per_type']) - 1e-9
        # every behavior's mean, where the split's search drove them all (it is resolved to its oracles only)
        assert table['means'] is None or max(table['means'].values()) <= total['oracle'] + 1e-9


def _check_the_whole_library_gives_the_same_table(payload: dict, data, split: str) -> None:
    """The scored split's library was driven only as far as its oracles and the rivals needed: filled in with
    every behavior, it gives the table of the report, to the digit."""
    from pathlib import Path

    from lilo_bringup.experiments.cli import SMALL_GRID
    from lilo_common.dataset import load_split
    from lilo_memory.library import behavior_library
    from lilo_memory.library_runs import library_scores
    from lilo_memory.rivals import rival_table

    scored = set(payload['scored_tokens'])
    refs = [r for r in load_split(data, split) if r.token in scored]
    folder = Path(payload['out']) / 'library' / split
    kept = sum(len(json.loads(p.read_text())['results']) for p in folder.glob('*.json'))
    full = library_scores(refs, data, behavior_library(SMALL_GRID), folder, workers=2, progress=False)
    assert kept < sum(map(len, full.values()))  # some scenario's search ended before the end of the library
    table = payload['rivals'][split]
    types = {r.token: r.scenario_type for r in refs}
    again = rival_table(full, types, table['order'], table['fixed_behavior'], table['per_type_behaviors'])
    assert again.to_dict()['rows'] == table['rows'] and again.means is not None


def _library_files(payload: dict, splits):
    from pathlib import Path

    out = Path(payload['out'])
    return [p for s in splits for p in (out / 'library' / s).glob('*.json')]


@pytest.mark.parametrize('name', ['main', 'safety', 'ablation'])
def test_tables(name, small_data, tmp_path):
    payload = _run(name, small_data, tmp_path, '--reasoner', 'memory_vote')
    rows = payload['rows']
    if name == 'main':
        assert set(rows) >= {'PDM-Closed', 'LiloDriver (initial)', 'LiloDriver (evolved)'}
        assert set(rows['PDM-Closed']) == {'val14', 'test14-hard'}
        _check_rivals(payload)
        for s in ('val14', 'test14-hard'):
            _check_the_whole_library_gives_the_same_table(payload, small_data, s)
        oracle = rows['oracle (per-scenario best in hindsight; not a planner)']
        # the library's default is PDM-Closed's own run: the oracle is never below it
        assert all(oracle[s] >= rows['PDM-Closed'][s] - 1e-6 for s in oracle)
        (fixed,) = [v for k, v in rows.items() if k.startswith('best fixed (')]
        for label in ('LiloDriver (initial)', 'LiloDriver (evolved)'):  # paired on the same scenarios
            for s, diff in ((s, payload['against_rivals'][label][s]['vs_best_fixed']) for s in fixed):
                assert diff['mean'] == pytest.approx(rows[label][s] - fixed[s], abs=1e-4)  # rows: 6 decimals
                assert diff['low'] <= diff['mean'] <= diff['high']
                assert diff['n'] == payload['rivals'][s]['rows']['total']['n']
        records = {
            k: payload['chain'][k]['memory']['records'] for k in ('LiloDriver (initial)', 'LiloDriver (evolved)')
        }
        assert 0 < records['LiloDriver (initial)'] < records['LiloDriver (evolved)']
        phases = payload['wall_s_by_phase']  # where the time went, summing to the wall time
        assert {'data', 'evaluate pdm_closed', 'evaluate lilodriver', 'memory evolve', 'library'} <= set(phases)
        assert sum(phases.values()) == pytest.approx(payload['wall_s'], abs=0.5)
        assert all(v >= 0 for k, v in phases.items() if k != 'other') and phases['evaluate lilodriver'] > 0
        # LiloDriver is scored in lockstep (the simulation waits for the model), as each record says
        saved = list((tmp_path / 'evals' / 'lilodriver_initial' / 'val14').glob('scenarios/lilodriver/*.json'))
        assert saved and all(json.loads(f.read_text())['planner_options']['lockstep'] is True for f in saved)
        # a rerun resumes, and still scores the initial phase with the initial memory (each phase has its file)
        again = _run(name, small_data, tmp_path, '--reasoner', 'memory_vote')
        assert again['rows'] == rows
        assert {k: again['chain'][k]['memory']['records'] for k in records} == records
    elif name == 'safety':
        assert {'collision_rate', 'ttc', 'total'} <= set(rows['LiloDriver (evolved)'])
        _check_rivals(payload)
        (fixed,) = [v for k, v in rows.items() if k.startswith('best fixed (')]
        oracle = rows['oracle (per-scenario best in hindsight; not a planner)']
        total = payload['rivals']['test14-hard']['rows']['total']
        # driven again for their collisions and TTC, on the same rare scenarios as the library's table
        assert fixed['n'] == oracle['n'] == rows['PDM-Closed']['n'] == total['n']
        assert fixed['total'] == pytest.approx(total['best_fixed']) and oracle['total'] == pytest.approx(
            total['oracle']
        )
        assert 0.0 <= oracle['collision_rate'] <= 1.0 and 0.0 <= fixed['ttc'] <= 1.0
        for label in ('LiloDriver (initial)', 'LiloDriver (evolved)'):  # paired on the same rare scenes
            diff = rows[label]['vs_best_fixed']
            assert diff['n'] == fixed['n'] and diff['low'] <= diff['mean'] <= diff['high']
            assert diff['mean'] == pytest.approx(rows[label]['total'] - fixed['total'], abs=1e-4)
    else:
        assert set(rows) >= {
            'full',
            'without LLM (memory_vote)',
            'without memory (presets only)',
            'without scene encoder (statistics)',
        }
        assert all(set(v) == {'val14', 'test14-hard'} for v in rows.values())  # the ablation's val14 column
        _check_rivals(payload)
        assert set(payload['costs']) == set(rows) - {'full'}
        for label, per_split in payload['costs'].items():  # full − the variant, paired on the same scenes
            for s, diff in per_split.items():
                assert diff['mean'] == pytest.approx(rows['full'][s] - rows[label][s], abs=1e-4)
                assert diff['low'] <= diff['mean'] <= diff['high']


def test_efficiency_with_the_default_llm(small_data, tmp_path):
    payload = _run('efficiency', small_data, tmp_path)
    stages = payload['stages']
    assert stages['planner step']['n'] > 100 and stages['LLM decision']['n'] >= 1
    assert stages['LLM choice']['n'] == stages['LLM decision']['n']
    assert stages['LLM choice']['median_ms'] <= stages['LLM decision']['median_ms']
    assert stages['update']['median_ms'] is not None
