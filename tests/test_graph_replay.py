"""Rosbag-replay regression: each node under test gets the recorded inputs and must reproduce the recorded
outputs within the stated tolerances, and the closed loop must reproduce each bag's recorded ScenarioResult
(a whole scenario, a real CLS-NR score). The bags are in tests/bags (see lilo_bringup/regression_bags.py);
re-record them with scripts/record_regression_bags.sh after an intended behavior change.

Tolerances: trajectories 1e-6 (m, rad, m/s; the planner is deterministic, this only absorbs BLAS
differences between machines), embeddings and class probabilities 1e-4 (torch CPU kernels; the bags do not
hold the scene tensors, so the encoder is fed by the perception node from the recorded frames, and a
changed tensor shows up in the embeddings), motion descriptions exactly, the score 1e-6.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lilo_bringup.regression_bags import BAGS_DIR, SCENARIO_TYPES, bag_name, seeded_checkpoint
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.replay import read_bag, replay

TRAJECTORY_ATOL = 1e-6
EMBEDDING_ATOL = 1e-4
SCORE_ATOL = 1e-6

FRAME_INPUTS = {
    topics.CLOCK.name,
    topics.ROUTE.name,
    topics.MAP.name,
    topics.EGO_STATE.name,
    topics.TRACKED_OBJECTS.name,
    topics.TRAFFIC_LIGHTS.name,
}
BAGS = [BAGS_DIR / bag_name(t) for t in SCENARIO_TYPES]


@pytest.fixture(scope='module', params=BAGS, ids=lambda p: p.name)
def bag(request):
    assert request.param.is_dir(), f'{request.param} missing: run scripts/record_regression_bags.sh'
    return read_bag(request.param)


def remap_maps(maps_root: Path):
    """The bag names the maps root it was recorded with; point it at this session's generated copy."""

    def transform(item):
        if item.topic == topics.MAP.name:
            return replace(item.msg, map_root=str(maps_root))
        return item.msg

    return transform


def recorded(bag, topic):
    return [m.msg for m in bag if m.topic == topic]


def run_node(node_cls, bag, inputs, outputs, small_dataset, overrides=None):
    graph = LockstepGraph()
    graph.add_node(node_cls, overrides)
    return replay(graph, bag, inputs, outputs, remap_maps(small_dataset / 'maps'))


def assert_trajectories_match(replayed, expected):
    assert len(replayed) == len(expected) > 0
    for got, want in zip(replayed, expected):
        assert codecs.stamp_us(got) == codecs.stamp_us(want)
        a, b = codecs.msg_to_trajectory(got), codecs.msg_to_trajectory(want)
        np.testing.assert_array_equal(a.time_us, b.time_us)
        np.testing.assert_allclose(a.states, b.states, rtol=0, atol=TRAJECTORY_ATOL)


def test_planner_reproduces_its_recorded_trajectories(bag, small_dataset):
    from lilo_planner.planner_node import PlannerNode

    out = run_node(
        PlannerNode, bag, FRAME_INPUTS | {topics.BEHAVIOR_COMMAND.name}, {topics.TRAJECTORY.name}, small_dataset
    )
    assert_trajectories_match(out[topics.TRAJECTORY.name], recorded(bag, topics.TRAJECTORY.name))


def test_the_planner_check_fails_when_the_output_changes(bag, small_dataset):
    # The comparison above must notice a changed planner: perturb one recorded trajectory by 1 mm.
    expected = recorded(bag, topics.TRAJECTORY.name)
    changed = list(expected)
    msg = changed[len(changed) // 2]
    points = list(msg.points)
    points[-1] = replace(points[-1], x=points[-1].x + 1e-3)
    changed[len(changed) // 2] = replace(msg, points=points)
    with pytest.raises(AssertionError):
        assert_trajectories_match(changed, expected)


def test_perception_and_encoder_reproduce_their_recorded_descriptions_and_embeddings(bag, small_dataset, tmp_path):
    from lilo_encoder.encoder_node import EncoderNode
    from lilo_perception.perception_node import PerceptionNode

    checkpoint = seeded_checkpoint(tmp_path / 'seeded.pt')
    graph = LockstepGraph()
    graph.add_node(PerceptionNode)
    graph.add_node(EncoderNode, {'checkpoint': str(checkpoint)})
    outputs = {topics.MOTION_DESCRIPTION.name, topics.SCENE_EMBEDDING.name}
    out = replay(graph, bag, FRAME_INPUTS, outputs, remap_maps(small_dataset / 'maps'))
    assert [m.text for m in out[topics.MOTION_DESCRIPTION.name]] == [
        m.text for m in recorded(bag, topics.MOTION_DESCRIPTION.name)
    ]
    got, want = out[topics.SCENE_EMBEDDING.name], recorded(bag, topics.SCENE_EMBEDDING.name)
    assert len(got) == len(want) > 0
    for g, w in zip(got, want):
        a, b = codecs.msg_to_embedding(g), codecs.msg_to_embedding(w)
        assert a.time_us == b.time_us and a.class_names == b.class_names
        np.testing.assert_allclose(a.embedding, b.embedding, rtol=0, atol=EMBEDDING_ATOL)
        np.testing.assert_allclose(a.class_probabilities, b.class_probabilities, rtol=0, atol=EMBEDDING_ATOL)


def recorded_result(bag) -> codecs.ScenarioResultData:
    (result,) = recorded(bag, topics.SCENARIO_RESULT.name)
    return codecs.msg_to_scenario_result(result)


def assert_results_match(got: codecs.ScenarioResultData, want: codecs.ScenarioResultData):
    assert (got.scenario_token, got.iterations, got.fallback_ticks) == (want.scenario_token, want.iterations, 0)
    assert abs(got.score - want.score) <= SCORE_ATOL, f'score {got.score} != recorded {want.score}'
    assert got.metrics.keys() == want.metrics.keys()
    for name, value in want.metrics.items():
        assert abs(got.metrics[name] - value) <= SCORE_ATOL, name


def test_the_closed_loop_reproduces_the_recorded_score(bag, small_dataset):
    from lilo_bringup.graph_runner import build_graph, run_graph

    want = recorded_result(bag)
    assert want.score > 0 and want.iterations >= 140  # a whole scenario with a real score
    graph = build_graph(small_dataset, 'val14', tokens=[want.scenario_token], nodes=['planner'])
    (got,) = run_graph(graph)
    assert_results_match(got, want)


def test_the_score_check_fails_when_the_score_changes(bag):
    want = recorded_result(bag)
    with pytest.raises(AssertionError, match='score'):
        assert_results_match(replace(want, score=want.score - 0.01, fallback_ticks=0), want)
