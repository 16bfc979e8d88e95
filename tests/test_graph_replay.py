"""Rosbag-replay regression: each node of the six-node LiloDriver graph gets its recorded inputs and must
reproduce its recorded outputs within the stated tolerances, and the closed loop must reproduce each bag's
recorded ScenarioResult (a whole scenario, a real CLS-NR score). The bags and their memory are in tests/bags
(see lilo_bringup/regression_bags.py); re-record them with scripts/record_regression_bags.sh after an intended
behavior change. The memory node serves a temp copy of the memory (a writer's open would touch the file)
whose cached results are re-stamped with the running code version (``serving_copy``): the memory keys its
cache by the code version, which any edit of lilo_common, lilo_planner or lilo_sim_bridge changes, and the
neighbours' winners and gains the reasoner votes with are part of the recorded input.

Tolerances: trajectories 1e-6 (m, rad, m/s; the planner is deterministic, this only absorbs BLAS
differences between machines), embeddings and class probabilities 1e-4 (torch CPU kernels; the bags do not
hold the scene tensors, so the encoder is fed by the perception node from the recorded frames, and a
changed tensor shows up in the embeddings), retrieval distances 1e-6 (the same float32 vectors), motion
descriptions, every other field of a retrieval (neighbours whole: ids, clusters, best behaviors, scores,
descriptions; the proven behavior and gain) and behavior commands exactly, the score 1e-6.
"""

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lilo_bringup.regression_bags import (
    BAGS_DIR,
    MEMORY_FILE,
    SCENARIO_TYPES,
    bag_graph,
    bag_name,
    lilodriver_parameters,
    seeded_checkpoint,
    serving_copy,
)
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.replay import in_publication_order, read_bag, replay

TRAJECTORY_ATOL = 1e-6
EMBEDDING_ATOL = 1e-4
DISTANCE_ATOL = 1e-6
SCORE_ATOL = 1e-6
GAIN_ATOL = 1e-4  # CLS-NR points; one CPU's float32 kernels against another's moved them by 2e-6

FRAME_INPUTS = set(topics.SIM_FRAME_TOPICS)
BAGS = [BAGS_DIR / bag_name(t) for t in SCENARIO_TYPES]


@pytest.fixture(scope='module', params=BAGS, ids=lambda p: p.name)
def bag(request):
    assert request.param.is_dir(), f'{request.param} missing: run scripts/record_regression_bags.sh'
    return read_bag(request.param)


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp('encoder') / 'seeded.pt')


@pytest.fixture
def memory(tmp_path):
    """A copy of the committed memory for the memory node to open (read-write, as on a vehicle), serving the
    cached results it served when recorded."""
    return serving_copy(tmp_path / MEMORY_FILE)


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
    # recorded with the planner waiting for each decision on its own frame, as LiloDriver's graph runs it
    from lilo_bringup.nodes import planner_waits_for_decisions
    from lilo_planner.planner_node import PlannerNode

    inputs = FRAME_INPUTS | {topics.BEHAVIOR_COMMAND.name}
    overrides = planner_waits_for_decisions()[PlannerNode.NAME]
    out = run_node(PlannerNode, bag, inputs, {topics.TRAJECTORY.name}, small_dataset, overrides)
    assert_trajectories_match(out[topics.TRAJECTORY.name], recorded(bag, topics.TRAJECTORY.name))


def as_a_busy_dds_recorder_took_it(messages):
    """The bag's order as a recorder over DDS took it under load (each writer in order, not across writers): the
    history frames before the route, and the traffic lights of a tick after the next tick's /clock and ego."""
    first = next(i for i, m in enumerate(messages) if m.topic == topics.EGO_STATE.name)
    route = next(i for i, m in enumerate(messages) if m.topic == topics.ROUTE.name)
    out = [m for m in messages if m.topic != topics.ROUTE.name]
    out.insert(first + 2, messages[route])  # after two history samples
    lights = [i for i, m in enumerate(out) if m.topic == topics.TRAFFIC_LIGHTS.name]
    k = lights[len(lights) // 2]
    after = next(i for i in range(k + 1, len(out)) if out[i].topic == topics.EGO_STATE.name)
    out.insert(after, out.pop(k))
    return out


def test_a_bag_in_the_order_a_dds_recorder_took_it_replays_in_publication_order(bag, small_dataset):
    from lilo_bringup.nodes import planner_waits_for_decisions
    from lilo_planner.planner_node import PlannerNode

    inputs = FRAME_INPUTS | {topics.BEHAVIOR_COMMAND.name}
    overrides = planner_waits_for_decisions()[PlannerNode.NAME]
    shuffled = as_a_busy_dds_recorder_took_it(bag)
    expected = recorded(bag, topics.TRAJECTORY.name)
    with pytest.raises(AssertionError):  # as recorded, the planner misses the history and a frame
        replayed = run_node(PlannerNode, shuffled, inputs, {topics.TRAJECTORY.name}, small_dataset, overrides)
        assert_trajectories_match(replayed[topics.TRAJECTORY.name], expected)
    restored = in_publication_order(shuffled)
    out = run_node(PlannerNode, restored, inputs, {topics.TRAJECTORY.name}, small_dataset, overrides)
    assert_trajectories_match(out[topics.TRAJECTORY.name], expected)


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


def test_perception_and_encoder_reproduce_their_recorded_descriptions_and_embeddings(bag, small_dataset, checkpoint):
    from lilo_encoder.encoder_node import EncoderNode
    from lilo_perception.perception_node import PerceptionNode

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


def retrieval_fields(msg) -> dict:
    """Everything the memory decides from its stored records but the distances and the evidence gains (compared
    within tolerance: they are float32 sums, whose last bits the CPU's vector kernels decide)."""
    proven = codecs.msg_to_behavior_command(msg.proven_behavior) if msg.proven_behavior.name else None
    return {
        'stamp_us': codecs.stamp_us(msg),
        'scenario_token': msg.scenario_token,
        'cluster_id': msg.cluster_id,
        'proven': (proven.name, proven.hash, proven.parameters) if proven else None,
        'proven_gain': msg.proven_gain,
        'neighbours': [
            (
                n.experience_id,
                n.scenario_token,
                n.scenario_type,
                n.cluster_id,
                n.behavior_name,
                n.behavior_hash,
                n.behavior_parameters_json,
                n.score,
                n.default_score,
                n.description,
            )
            for n in msg.neighbors
        ],
        'evidence': [
            (b.name, b.hash, int(n)) for b, n in zip(msg.evidence_behaviors, msg.evidence_support, strict=True)
        ],
    }


def assert_retrievals_match(replayed, expected):
    assert len(replayed) == len(expected) > 0
    for got, want in zip(replayed, expected):
        assert retrieval_fields(got) == retrieval_fields(want)
        np.testing.assert_allclose(
            [n.distance for n in got.neighbors], [n.distance for n in want.neighbors], rtol=0, atol=DISTANCE_ATOL
        )
        np.testing.assert_allclose(got.evidence_gains, want.evidence_gains, rtol=0, atol=GAIN_ATOL)


def test_the_memory_reproduces_its_recorded_retrievals(bag, memory, checkpoint, small_dataset):
    from lilo_memory.memory_node import MemoryNode

    params = lilodriver_parameters(memory, checkpoint)['memory_node']
    inputs = {topics.CLOCK.name, topics.SCENE_EMBEDDING.name}
    out = run_node(MemoryNode, bag, inputs, {topics.MEMORY_RETRIEVAL.name}, small_dataset, params)
    assert_retrievals_match(out[topics.MEMORY_RETRIEVAL.name], recorded(bag, topics.MEMORY_RETRIEVAL.name))


def test_the_retrieval_check_fails_when_a_neighbour_changes(bag):
    expected = recorded(bag, topics.MEMORY_RETRIEVAL.name)
    msg = expected[0]
    neighbours = [replace(msg.neighbors[0], distance=msg.neighbors[0].distance + 1e-4), *msg.neighbors[1:]]
    with pytest.raises(AssertionError):
        assert_retrievals_match([replace(msg, neighbors=neighbours), *expected[1:]], expected)
    swapped = [msg.neighbors[1], msg.neighbors[0], *msg.neighbors[2:]]
    with pytest.raises(AssertionError):
        assert_retrievals_match([replace(msg, neighbors=swapped), *expected[1:]], expected)
    stale = [replace(msg.neighbors[0], default_score=msg.neighbors[0].score + 1.0), *msg.neighbors[1:]]
    with pytest.raises(AssertionError):
        assert_retrievals_match([replace(msg, neighbors=stale), *expected[1:]], expected)
    gains = np.array(msg.evidence_gains, dtype=np.float32)
    gains[0] += 1e-3
    with pytest.raises(AssertionError):
        assert_retrievals_match([replace(msg, evidence_gains=gains), *expected[1:]], expected)


def commands(msgs) -> list[codecs.BehaviorCommandData]:
    return [codecs.msg_to_behavior_command(m) for m in msgs]


def test_the_reasoner_reproduces_its_recorded_behavior_commands(bag, memory, checkpoint, small_dataset):
    from lilo_reasoner.reasoner_node import ReasonerNode

    params = lilodriver_parameters(memory, checkpoint)['reasoner_node']
    inputs = {topics.CLOCK.name, topics.ROUTE.name, topics.MOTION_DESCRIPTION.name, topics.MEMORY_RETRIEVAL.name}
    out = run_node(ReasonerNode, bag, inputs, {topics.BEHAVIOR_COMMAND.name}, small_dataset, params)
    want = commands(recorded(bag, topics.BEHAVIOR_COMMAND.name))
    assert len(want) > 0 and commands(out[topics.BEHAVIOR_COMMAND.name]) == want


def test_the_bags_replay_the_evidence_rule_inside_and_outside_a_proving_cluster():
    # What makes the reasoner and memory checks above bite: each bag drives what the evidence rule (the
    # reasoner's default vote) decides from the estimates its retrieval carries, i.e. from its neighbours'
    # outcome vectors; one bag lies in the cluster that proved a behavior, the other in no cluster, where only
    # the evidence moves it off the default (the neighbours' own vote would keep the default there).
    from lilo_memory.retrieval_msg import msg_to_retrieval
    from lilo_reasoner.backends.memory_vote import memory_vote
    from lilo_reasoner.candidates import build_candidates

    seen = {}
    for t in SCENARIO_TYPES:
        bag = read_bag(BAGS_DIR / bag_name(t))
        (retrieval, *_) = [msg_to_retrieval(m) for m in recorded(bag, topics.MEMORY_RETRIEVAL.name)]
        driven = {c.name for c in commands(recorded(bag, topics.BEHAVIOR_COMMAND.name))}
        rule = memory_vote(retrieval, build_candidates(retrieval, evidence=3), 'evidence')[0].behavior.name
        vote = memory_vote(retrieval, build_candidates(retrieval), 'neighbours')[0].behavior.name
        seen[t] = (retrieval.proven_behavior is not None, driven, rule, vote, len(retrieval.evidence))
    assert all(n > 1 and driven == {rule} for _, driven, rule, _, n in seen.values()), seen
    assert any(proven and driven - {'default'} for proven, driven, *_ in seen.values()), seen
    assert any(not proven and driven != {vote} for proven, driven, _, vote, _ in seen.values()), seen


def test_a_truncated_bag_is_a_data_error_naming_it(tmp_path):
    from lilo_common.errors import DataError

    copy = tmp_path / BAGS[0].name
    shutil.copytree(BAGS[0], copy)
    mcap = next(copy.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(DataError, match=rf'{copy.name}: cannot read the bag \(truncated or corrupt\)'):
        read_bag(copy)


def recorded_result(bag) -> codecs.ScenarioResultData:
    (result,) = recorded(bag, topics.SCENARIO_RESULT.name)
    return codecs.msg_to_scenario_result(result)


def assert_results_match(got: codecs.ScenarioResultData, want: codecs.ScenarioResultData):
    assert (got.scenario_token, got.iterations, got.fallback_ticks) == (want.scenario_token, want.iterations, 0)
    assert abs(got.score - want.score) <= SCORE_ATOL, f'score {got.score} != recorded {want.score}'
    assert got.metrics.keys() == want.metrics.keys()
    for name, value in want.metrics.items():
        assert abs(got.metrics[name] - value) <= SCORE_ATOL, name


def test_the_six_node_closed_loop_reproduces_the_recorded_score(bag, memory, checkpoint, small_dataset):
    from lilo_bringup.graph_runner import run_graph

    want = recorded_result(bag)
    assert want.score > 0 and want.iterations >= 140  # a whole scenario with a real score
    graph = bag_graph(small_dataset, memory, checkpoint, tokens=[want.scenario_token])
    assert set(graph.nodes) == {
        'sim_bridge_node',
        'perception_node',
        'encoder_node',
        'memory_node',
        'reasoner_node',
        'planner_node',
    }
    (got,) = run_graph(graph)
    assert_results_match(got, want)


def test_the_score_check_fails_when_the_score_changes(bag):
    want = recorded_result(bag)
    with pytest.raises(AssertionError, match='score'):
        assert_results_match(replace(want, score=want.score - 0.01, fallback_ticks=0), want)
