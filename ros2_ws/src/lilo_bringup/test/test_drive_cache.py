"""Drives reused across evaluations and the library (lilo_sim_bridge.evaluation.drives): the same record, or none."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lilo_common import code_version as common_code
from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import DataError
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory.library_runs import library_scores
from lilo_memory.operations import add_from_dataset, init_memory
from lilo_planner.behavior import BehaviorParameters, get_preset
from lilo_planner.pdm.planner import PDMOptions, drive_key
from lilo_sim_bridge.evaluation import drives
from lilo_sim_bridge.evaluation.results import load_finished
from lilo_sim_bridge.evaluation.runner import evaluate
from lilo_sim_bridge.simulation import start_simulation

TYPES = ['following_lane_with_lead', 'stationary_in_traffic']


def _drive_part(record: dict) -> dict:
    """A record without what differs between runs of the same drive: timings and decision latencies."""
    out = {k: v for k, v in record.items() if k != 'timing'}
    if 'decisions' in record:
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
        assert key == drive_key(PDMOptions(), BehaviorParameters.from_dict(record['decisions'][0]['parameters']))
        assert stored['code_version'] == common_code.code_version()
        assert len(record['decisions']) == 1  # its own decision, made again on the first tick


def test_evaluations_and_the_library_share_their_drives(small_dataset, tmp_path, monkeypatch):
    """The library's run of a behavior is the drive of PDM-Closed and of a LiloDriver that chose it: an evaluation
    after the library simulates nothing and gives the records of its own runs, and the library after the
    evaluations takes their behaviors' scores from their drives."""
    memory = tmp_path / 'm.db'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
    refs = load_split(small_dataset, 'val14', types=TYPES)
    cache = tmp_path / 'drives'

    def run(planner, out, drive_cache=None, **options) -> dict:
        evaluate(planner, refs, maps_root(small_dataset), workers=1, out=tmp_path / out, progress=False,
                 planner_options=options or None, drive_cache=drive_cache)  # fmt: skip
        return load_finished(tmp_path / out, planner)

    lilo = {'memory': str(memory), 'reasoner': 'memory_vote'}
    plain_lilo, plain_pdm = run('lilodriver', 'lilo', **lilo), run('pdm_closed', 'pdm')
    chosen = {BehaviorParameters.from_dict(r['decisions'][0]['parameters']) for r in plain_lilo.values()}
    behaviors = tuple({b.value_hash: b for b in (get_preset('default'), *chosen)}.values())
    scores = library_scores(refs, small_dataset, behaviors, tmp_path / 'library', progress=False, drives=cache)

    def no_simulation(*args, **kwargs):
        raise AssertionError('simulated a drive the folder holds')

    monkeypatch.setattr('lilo_sim_bridge.simulation.finish_simulation', no_simulation)
    again_lilo = run('lilodriver', 'lilo_again', cache, **lilo)
    again_pdm = run('pdm_closed', 'pdm_again', cache)
    for plain, again in ((plain_lilo, again_lilo), (plain_pdm, again_pdm)):
        assert all(r['timing']['drive'] == 'reused' for r in again.values())
        assert {t: _drive_part(r) for t, r in again.items()} == {t: _drive_part(r) for t, r in plain.items()}

    monkeypatch.setattr('lilo_sim_bridge.evaluation.behaviors.evaluate_behaviors', no_simulation)
    assert library_scores(refs, small_dataset, behaviors, tmp_path / 'library2', progress=False, drives=cache) == scores
    for token, record in plain_pdm.items():
        assert scores[token][get_preset('default').identity] == pytest.approx(100.0 * record['score'], abs=1e-9)


def test_drives_of_other_code_are_driven_again_and_a_broken_file_is_named(tmp_path, monkeypatch):
    fields = {'score': 0.9, 'metrics': {'ego_progress': 1.0}, 'statistics': {}, 'ego_path': [[0.0, 0.0]]}
    cache = drives.DriveCache(tmp_path)
    cache.put('tok', 'log', {'key': fields})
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
        assert key == drive_key(PDMOptions(), get_preset('cautious'))
        assert (
            key
            != drive_key(PDMOptions.faithful(), get_preset('cautious'))
            != drive_key(PDMOptions(), get_preset('default'))
        )
    trajectory = planner.compute_trajectory(loop.planner_input())  # the first tick plans, it does not decide again
    assert len(planner.decisions) == 1 and np.isfinite(trajectory.states).all()
    assert planner.pdm.behavior.identity == get_preset('cautious').identity
