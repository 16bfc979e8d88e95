"""Hard-split selection: the lowest-scoring candidates per type are kept, deterministically for a seed, and
test14-hard and learn14-hard never share a seed, a token or a log."""

from __future__ import annotations

import hashlib
from operator import itemgetter
from pathlib import Path

import numpy as np

from lilo_common.dataset import SPLITS_DIR
from lilo_common.nuplan_db.scenario_builder import discover_scenarios, load_scenario
from lilo_scenarios.generate import generate_split
from lilo_scenarios.selection import POOLS_DIR, find_scorer, read_selection, select_lowest

TYPES = ('stopping_with_lead', 'changing_lane')


def expert_speed_scorer(db_paths, maps_root, workers):
    """A cheap real scorer for the tests (PDM-Closed takes tens of seconds a scenario here): the mean
    speed of the logged expert, read back from each log."""
    return {
        r.log_name: round(float(np.mean([s.speed for s in load_scenario(r, maps_root).expert_trajectory])), 4)
        for r in discover_scenarios(db_paths)
    }


def _generate(root: Path, split: str, types=TYPES) -> list[Path]:
    return generate_split(
        split, root, per_type=1, seed=4, workers=1, types=types, pool_factor=3, scorer=expert_speed_scorer
    )


def test_select_lowest_keeps_the_lowest_of_each_type_and_never_a_failed_one():
    cands = [
        {'scenario_type': 'a', 'index': 0, 'score': 90.0},
        {'scenario_type': 'a', 'index': 1, 'score': 40.0},
        {'scenario_type': 'a', 'index': 2, 'score': None},
        {'scenario_type': 'a', 'index': 3, 'score': 40.0},
        {'scenario_type': 'b', 'index': 0, 'score': None},
        {'scenario_type': 'b', 'index': 1, 'score': 70.0},
    ]
    kept, cut = select_lowest(cands, 2)
    assert [(c['scenario_type'], c['index']) for c in kept] == [('a', 1), ('a', 3), ('b', 1)]
    assert cut == {'a': 40.0, 'b': 70.0}
    assert not cands[2]['selected'] and not cands[4]['selected']


def test_hard_splits_are_selected_deterministically_from_disjoint_pools(tmp_path):
    first, second = tmp_path / 'a', tmp_path / 'b'
    kept = _generate(first, 'test14-hard')
    again = _generate(second, 'test14-hard')
    learn = _generate(first, 'learn14-hard')
    assert len(kept) == len(TYPES) == len(learn)
    # deterministic: the same logs, byte for byte, and the same record
    assert [p.name for p in kept] == [p.name for p in again]
    for a, b in zip(kept, again):
        assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()
    test_sel = read_selection(first / SPLITS_DIR / 'test14-hard')
    assert test_sel == read_selection(second / SPLITS_DIR / 'test14-hard')
    assert not (second / POOLS_DIR).exists()  # the pool is gone once the split is selected
    # the split holds exactly the selected candidates, the lowest-scoring of each type
    assert sorted(p.name for p in (first / SPLITS_DIR / 'test14-hard').glob('*.db')) == [p.name for p in kept]
    assert len(test_sel['candidates']) == 3 * len(TYPES)
    for name in TYPES:
        group = [c for c in test_sel['candidates'] if c['scenario_type'] == name]
        chosen = [c for c in group if c['selected']]
        assert len(chosen) == 1 and chosen[0]['score'] == min(c['score'] for c in group) == test_sel['cut'][name]
        assert f'{chosen[0]["log_name"]}.db' in {p.name for p in kept}
    # disjoint: no seed, token or log shared between the two pools (candidates, not only the kept ones)
    learn_sel = read_selection(first / SPLITS_DIR / 'learn14-hard')
    for key in ('seed', 'token', 'log_name'):
        a = {str(c[key]) for c in test_sel['candidates']}
        b = {str(c[key]) for c in learn_sel['candidates']}
        assert len(a) == len(test_sel['candidates']) and not a & b, key
    refs = {r.log_name for r in discover_scenarios(kept)} | {r.log_name for r in discover_scenarios(learn)}
    assert len(refs) == 2 * len(TYPES)


def test_the_default_scorer_is_pdm_closed_from_the_evaluation_runner():
    scorer = find_scorer()
    assert (scorer.__module__, scorer.__name__) == ('lilo_sim_bridge.evaluation.scorers', 'pdm_closed')


def test_the_generator_imports_only_lilo_common():
    src = Path(__file__).resolve().parents[1] / 'lilo_scenarios'
    for path in src.glob('*.py'):
        text = path.read_text()
        for other in ('lilo_sim_bridge', 'lilo_planner', 'lilo_memory', 'lilo_encoder'):
            assert f'import {other}' not in text and f'from {other}' not in text, (path.name, other)


def test_regenerating_one_type_keeps_the_other_types_logs_and_selection_records(tmp_path):
    kept = _generate(tmp_path, 'test14-hard')
    folder = tmp_path / SPLITS_DIR / 'test14-hard'
    full = read_selection(folder)
    before = {p.name: p.read_bytes() for p in kept}
    again = _generate(tmp_path, 'test14-hard', types=('changing_lane',))
    assert [p.name for p in again] == [p.name for p in kept if 'changing_lane' in p.name]
    # the same seed gives the record of the full run back, with the other type's candidates and cut kept
    assert read_selection(folder) == {**full, 'candidates': read_selection(folder)['candidates']}
    key = itemgetter('scenario_type', 'index')
    assert sorted(read_selection(folder)['candidates'], key=key) == sorted(full['candidates'], key=key)
    assert {p.name: p.read_bytes() for p in folder.glob('*.db')} == before
