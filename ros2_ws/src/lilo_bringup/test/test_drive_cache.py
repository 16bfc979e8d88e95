"""Drives reused across LiloDriver evaluations (lilo_sim_bridge.evaluation.drives): the same record, or none."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lilo_common import code_version as common_code
from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import DataError
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory.operations import add_from_dataset, init_memory
from lilo_planner.behavior import get_preset
from lilo_sim_bridge.evaluation import drives
from lilo_sim_bridge.evaluation.results import load_finished
from lilo_sim_bridge.evaluation.runner import evaluate
from lilo_sim_bridge.simulation import start_simulation

TYPES = ['following_lane_with_lead', 'stationary_in_traffic']


def _drive_part(record: dict) -> dict:
    """A record without what differs between runs of the same drive: timings and decision latencies."""
    out = {k: v for k, v in record.items() if k != 'timing'}
    out['decisions'] = [{k: v for k, v in d.items() if k != 'latency_ms'} for d in record['decisions']]
    return out


def test_a_reused_drive_gives_the_record_of_the_drive_simulated_anew(small_dataset, tmp_path):
    memory = tmp_path / 'm.db'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
    refs = load_split(small_dataset, 'val14', types=TYPES)
    options = {'memory': str(memory), 'reasoner': 'memory_vote'}
    cache = tmp_path / 'drives'

    def run(out, drive_cache=None) -> dict:
        evaluate('lilodriver', refs, maps_root(small_dataset), workers=1, out=tmp_path / out, progress=False,
                 planner_options=options, drive_cache=drive_cache)  # fmt: skip
        return load_finished(tmp_path / out, 'lilodriver')

    plain, first, second = run('plain'), run('first', cache), run('second', cache)
    assert len(plain) == len(refs) and all(r['status'] == 'ok' for r in plain.values())
    assert {t: _drive_part(r) for t, r in first.items()} == {t: _drive_part(r) for t, r in plain.items()}
    assert {t: _drive_part(r) for t, r in second.items()} == {t: _drive_part(r) for t, r in plain.items()}
    assert not any(r['timing'].get('drive') == 'reused' for r in first.values())
    assert all(r['timing']['drive'] == 'reused' for r in second.values())
    for token, record in second.items():
        stored = json.loads((cache / f'{token}.json').read_text())
        (key,) = stored['drives']
        assert key.split('|')[:2] == ['pdm_closed', record['decisions'][0]['behavior']]
        assert stored['code_version'] == common_code.code_version()
        assert len(record['decisions']) == 1  # its own decision, made again on the first tick


def test_drives_of_other_code_are_driven_again_and_a_broken_file_is_named(tmp_path, monkeypatch):
    fields = {'score': 0.9, 'metrics': {'ego_progress': 1.0}, 'statistics': {}, 'ego_path': [[0.0, 0.0]]}
    cache = drives.DriveCache(tmp_path)
    cache.put('tok', 'log', 'key', fields)
    assert cache.get('tok', 'log', 'key') == fields
    assert cache.get('tok', 'other-log', 'key') is None and cache.get('tok', 'log', 'other') is None
    monkeypatch.setattr(drives, 'code_version', lambda: 'other-code')
    assert drives.DriveCache(tmp_path).get('tok', 'log', 'key') is None
    (tmp_path / 'bad.json').write_text('{not json')
    with pytest.raises(DataError, match=r'bad\.json: not a drive file'):
        cache.get('bad', 'log', 'key')


@pytest.fixture(scope='module')
def scenario(small_dataset):
    from lilo_common.nuplan_db.scenario_builder import load_scenario

    ref = load_split(small_dataset, 'val14', types=['following_lane_with_lead'])[0]
    return load_scenario(ref, maps_root(small_dataset))


class OneScene:
    """A memory whose one neighbour proved ``cautious``."""

    def search(self, z, k):
        from lilo_memory.retrieval import Neighbour, Retrieval

        neighbour = Neighbour('e0', 'tok0', 'changing_lane', 0.0, 0, get_preset('cautious'), 90.0, 80.0, '')
        return Retrieval((neighbour,), 0, get_preset('cautious'), 5.0)


class Proven:
    def decide(self, description, retrieval):
        from types import SimpleNamespace

        b = retrieval.proven_behavior
        return SimpleNamespace(behavior=b, rationale='', backend='test', candidates=[b], latency_ms=1.0)


@pytest.mark.parametrize('period_s, keyed', [(15.0, True), (2.0, False)])
def test_only_a_run_that_one_decision_covers_has_a_drive_key(scenario, period_s, keyed):
    from lilo_bringup.lilodriver.planner import LiloDriverPlanner
    from lilo_encoder.inference import SceneEmbedder

    planner = LiloDriverPlanner(OneScene(), Proven(), SceneEmbedder(None, threads=1), decision_period_s=period_s)
    loop = start_simulation(scenario, planner)
    key = planner.fixed_drive(loop.planner_input(), scenario.time_us_at(scenario.num_iterations - 2))
    assert (key is not None) == keyed
    if keyed:
        assert key.startswith(f'pdm_closed|{get_preset("cautious").identity}|')
    trajectory = planner.compute_trajectory(loop.planner_input())  # the first tick plans, it does not decide again
    assert len(planner.decisions) == 1 and np.isfinite(trajectory.states).all()
    assert planner.pdm.behavior.identity == get_preset('cautious').identity
