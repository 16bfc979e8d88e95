"""LiloDriverPlanner: decisions at the start and every period, PDM-Closed switched to the choice, records."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_memory.retrieval import Neighbour, Retrieval
from lilo_planner.behavior import get_preset
from lilo_sim_bridge.planner_registry import build_planner, check_planner, planner_names
from lilo_sim_bridge.simulation import ClosedLoop


class NearestScenes:
    """Exact cosine look-up over a few stored embeddings (the retrieval contract, filled by hand)."""

    def __init__(self, embeddings: np.ndarray, behaviors):
        self.embeddings, self.behaviors = embeddings, behaviors
        self.queries = []

    def search(self, z, k):
        self.queries.append(z)
        d = 1.0 - self.embeddings @ z
        order = np.argsort(d)[:k]
        nbs = tuple(
            Neighbour(f'e{i}', f'tok{i}', 'changing_lane', float(d[i]), 0, self.behaviors[i], 90.0, 80.0, '')
            for i in order
        )
        return Retrieval(nbs, 0, self.behaviors[order[0]], 5.0)


class FollowCluster:
    def __init__(self):
        self.waits = []  # idle() calls: a scenario start waits for a late answer of the previous scenario

    def idle(self, timeout=None):
        self.waits.append(timeout)
        return True

    def decide(self, description, retrieval):
        assert description  # the motion description reaches the reasoner
        b = retrieval.proven_behavior
        return SimpleNamespace(
            behavior=b, rationale=f'cluster proved {b.name}', backend='test', candidates=[b], latency_ms=1.0
        )


@pytest.fixture(scope='module')
def scenario(small_dataset):
    ref = load_split(small_dataset, 'val14', types=['following_lane_with_lead'])[0]
    return load_scenario(ref, maps_root(small_dataset))


def test_decides_at_start_and_every_period_and_drives_the_choice(scenario):
    from lilo_bringup.lilodriver.planner import SETTLE_S, LiloDriverPlanner
    from lilo_encoder.inference import SceneEmbedder
    from lilo_perception.scene_tensors import scenario_tensors

    embedder = SceneEmbedder(None, threads=1)
    here = embedder.embed(scenario_tensors(scenario, 0, embedder.perception))
    stored = np.stack([here, -here, np.roll(here, 1)])  # the scene itself is the nearest
    memory = NearestScenes(stored, [get_preset('cautious'), get_preset('crawl'), get_preset('assertive')])
    reasoner = FollowCluster()
    planner = LiloDriverPlanner(memory, reasoner, embedder, decision_period_s=2.0)
    loop = ClosedLoop(scenario)
    planner.initialize(loop.planner_initialization())
    assert reasoner.waits == [SETTLE_S]  # before its first decision, bounded
    for _ in range(45):
        trajectory = planner.compute_trajectory(loop.planner_input())
        loop.check(trajectory)
        loop.step(trajectory)
    assert [d.iteration for d in planner.decisions] == [0, 20, 40]
    assert [d.time_s for d in planner.decisions] == [0.0, 2.0, 4.0]
    first = planner.decisions[0]
    assert planner.pdm.behavior.identity == planner.decisions[-1].behavior
    assert first.cluster_id == 0 and len(first.neighbours) == 3
    assert first.neighbours[0]['distance'] < 1e-4 and first.behavior.startswith('cautious@')
    assert first.rationale.startswith('cluster proved')
    assert set(first.latency_ms) == {'perception', 'encoder', 'retrieval', 'decision'}
    z = memory.queries[0]
    assert abs(float(np.linalg.norm(z)) - 1.0) < 1e-4  # the memory receives unit embeddings
    assert len(planner.timings['planner_step']) == 45


def test_registry_finds_lilodriver_through_its_entry_point(scenario):
    assert 'lilodriver' in planner_names()
    with pytest.raises(ConfigError, match='needs a memory'):
        build_planner('lilodriver', scenario, {})
    with pytest.raises(ConfigError, match='takes no options'):
        check_planner('pdm_closed', {'memory': 'M'})
    with pytest.raises(ConfigError, match='unknown planner'):
        check_planner('lilodriverx')


def test_evaluation_records_the_decisions_and_the_report_shows_them(small_dataset, tmp_path, monkeypatch):
    import json

    from lilo_bringup.lilodriver.planner import LiloDriverPlanner
    from lilo_encoder.inference import SceneEmbedder
    from lilo_sim_bridge import planner_registry
    from lilo_sim_bridge.evaluation.report import write_report
    from lilo_sim_bridge.evaluation.results import load_finished
    from lilo_sim_bridge.evaluation.runner import evaluate

    embedder = SceneEmbedder(None, threads=1)
    stored = np.eye(embedder.ckpt.config.model.embed_dim, dtype=np.float32)[:1]
    refs = load_split(small_dataset, 'val14', types=['changing_lane'])

    def factory(scenario):
        return LiloDriverPlanner(NearestScenes(stored, [get_preset('wide_offsets')]), FollowCluster(), embedder)

    monkeypatch.setitem(planner_registry.PLANNERS, 'lilotest', factory)
    summary = evaluate('lilotest', refs, maps_root(small_dataset), workers=1, out=tmp_path, progress=False)
    result = load_finished(tmp_path, 'lilotest')[refs[0].token]
    assert result['status'] == 'ok'
    (decision,) = result['decisions']
    assert decision['behavior'].startswith('wide_offsets@') and decision['parameters']['lateral_offsets'] == [
        -2,
        -1,
        1,
        2,
    ]
    json.dumps(result)  # plain JSON
    report = write_report(tmp_path, summary, [result], maps_root(small_dataset), {refs[0].token: refs[0].db_path})
    text = report.read_text()
    assert '## Decisions' in text and 'cluster proved wide_offsets' in text
    assert (tmp_path / 'figures' / f'drive_{refs[0].token}.png').is_file()


def test_the_planners_reasoner_is_warm_before_its_first_decision():
    # an evaluation worker opens the reasoner once; its static prompt prefix is evaluated then, as the reasoner
    # node does at start, so that no worker's first decision pays it and misses its deadline
    from lilo_bringup.lilodriver.factory import open_reasoner
    from lilo_reasoner.candidates import preset_candidates
    from lilo_reasoner.prompt import prompt_prefix

    reasoner = open_reasoner('llama_cpp', None)
    assert reasoner.backend._evaluated == prompt_prefix(preset_candidates(reasoner.presets), reasoner.backend.template)
    assert open_reasoner('memory_vote', None).backend is None  # nothing to warm without a model


def test_a_lockstep_reasoner_waits_for_the_model_where_the_vehicle_one_falls_back():
    from lilo_bringup.lilodriver.factory import open_reasoner
    from lilo_reasoner.config import MAX_WAIT_S, ReasonerConfig

    vehicle, lockstep = open_reasoner('memory_vote', None), open_reasoner('memory_vote', None, True)
    assert (vehicle.cfg.deadline_s, vehicle.cfg.rationale_s) == (
        ReasonerConfig().deadline_s,
        ReasonerConfig().rationale_s,
    )
    assert lockstep.cfg.deadline_s == lockstep.cfg.rationale_s == MAX_WAIT_S
    assert lockstep.cfg.nice == 0 < vehicle.cfg.nice  # the drive waits for it: not starved beside other work
    assert vehicle.cfg.deadline_s < 2.0 < MAX_WAIT_S
