"""The held-out ledger of every experiment: learned and scored tokens must never meet."""

from __future__ import annotations

import json

import pytest

from lilo_bringup.experiments.common import Experiment, HeldOutViolation, Sizes
from lilo_common.nuplan_db.scenario_builder import ScenarioRef


def _ref(token: str) -> ScenarioRef:
    return ScenarioRef('x.db', token, 'changing_lane', 'log', 'map', 0)


def _experiment(tmp_path) -> Experiment:
    return Experiment('main', tmp_path, tmp_path / 'data', Sizes({'train': 1, 'val14': 1}, None, 'small'))


def test_memory_learns_only_from_the_learning_splits(tmp_path):
    exp = _experiment(tmp_path)
    exp.learned('train', [_ref('a')])
    exp.learned('learn14-hard', [_ref('b')])
    for split in ('val14', 'test14-hard'):
        with pytest.raises(HeldOutViolation, match=split):
            exp.learned(split, [_ref('c')])
    assert exp.tuned == {'a', 'b'}


def test_finish_refuses_a_report_whose_scored_tokens_were_tuned_on(tmp_path):
    exp = _experiment(tmp_path)
    exp.learned('train', [_ref('a'), _ref('b')])
    exp.scored |= {'b', 'c'}
    with pytest.raises(HeldOutViolation, match='1 scored token'):
        exp.finish({}, [], 'lilo experiment main')
    assert not (tmp_path / 'main.json').exists()
    exp.scored = {'c'}
    payload = exp.finish({'rows': {}}, ['body'], 'lilo experiment main')
    written = json.loads((tmp_path / 'main.json').read_text())
    assert written['tuned_tokens'] == ['a', 'b'] and written['scored_tokens'] == ['c'] == payload['scored_tokens']
    assert 'body' in (tmp_path / 'main.md').read_text()
