"""The six-node LiloDriver graph under real rclpy and Fast DDS: sim_bridge, perception, encoder, memory, reasoner
and planner as separate processes, started from their installed executables by ``scripts/bringup.sh --ros
--lockstep`` (with the recorder node), on the regression bags' memory and seeded encoder (tests/bags/README.md)
with the memory-vote reasoner, over three val14 scenarios whose ``/clock`` jumps forward and then back between
scenarios. It gives the lockstep host's run exactly: the same results (scores, metrics, iterations, no
braking tick), the same behavior at every planned tick, the same decisions, and a bag whose every trajectory
the planner's rosbag-replay check reproduces.

What makes it exact under DDS (``lilo_bringup.nodes.lockstep_parameters``; docs/deploy.md, "What keeps a ROS
run equal to the lockstep run"): the reasoner stamps a decision with the frame it decided on; the planner
applies it from the next frame whatever the order it arrives in, and plans that next frame only once it holds
the decision (the reasoner's schedule, ``lilo_common.runtime.decisions``); sim_bridge waits for each
trajectory up to a lockstep timeout (30 min) instead of the vehicle's 2 s; iteration 0 is planned whatever
the planner's clock reads after a /clock jump. Without ``--lockstep`` (the vehicle's path) none of this
waits, and a switch lands where the load puts it: 0, 1 or 52 ticks late on this 2-core machine.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from lilo_bringup.graph_runner import DecisionTap, run_graph
from lilo_bringup.regression_bags import REASONER, SPLIT, bag_graph, seeded_checkpoint, serving_copy
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.replay import in_publication_order, read_bag, replay

REPO = Path(__file__).resolve().parents[1]
#: sim_bridge drives them in this order (by type); their logs start at times that go forward, then back.
TYPES = ('starting_right_turn', 'stopping_with_lead', 'waiting_for_pedestrian_to_cross')
MAX_ITERATIONS = 60  # 6 s per scenario: the reasoner's decision at the start, then PDM-Closed at 10 Hz
RUN_TIMEOUT_S = 600  # a bound against hangs only (a passing run takes about 70 s; docs/reliability.md)


@pytest.fixture(scope='module')
def encoder(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp('dds_graph_encoder') / 'seeded.pt')


@pytest.fixture(scope='module')
def lockstep(small_dataset, encoder, tmp_path_factory):
    """The lockstep host's run of the same graph: (results, decisions, bag messages)."""
    tmp = tmp_path_factory.mktemp('dds_graph_lockstep')
    memory = serving_copy(tmp / 'memory.db')
    graph = bag_graph(small_dataset, memory, encoder, lockstep=True, types=list(TYPES), max_iterations=MAX_ITERATIONS)
    results = run_graph(graph, record=tmp / 'bag')
    messages = read_bag(tmp / 'bag')
    return results, decisions(messages), messages


@pytest.fixture(scope='module')
def dds(ros_env, small_dataset, encoder, tmp_path_factory):
    """bringup.sh --ros: (its output, the recorder node's bag folder)."""
    tmp = tmp_path_factory.mktemp('dds_graph_ros')
    bag = tmp / 'bag'
    cmd = [
        'bash',
        str(REPO / 'scripts' / 'bringup.sh'),
        '--ros',
        '--data',
        str(small_dataset),
        '--split',
        SPLIT,
        '--per-type',
        '1',
        '--types',
        *TYPES,
        '--max-iterations',
        str(MAX_ITERATIONS),
        '--checkpoint',
        str(encoder),
        '--memory',
        str(serving_copy(tmp / 'memory.db')),
        '--reasoner',
        REASONER,
        '--record',
        str(bag),
        '--lockstep',
    ]
    # its own process group: a run past the bound is stopped with every node it started (a plain timeout kills
    # bringup alone, and its nodes would go on in this ROS domain, talking to the next session's graph)
    proc = subprocess.Popen(
        cmd,
        env={**ros_env, 'LILO_STOP_GRACE_S': '30'},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)  # bringup stops its nodes on TERM
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
        pytest.fail(f'the DDS graph run did not end within {RUN_TIMEOUT_S} s:\n{out[-6000:]}')
    assert proc.returncode == 0, out[-6000:]
    return out, bag


def decisions(messages) -> list:
    """The reasoner's decisions, read off a bag with one DecisionTap per scenario (each scenario's route starts
    a new one: a tap's times count from its scenario's first decision)."""
    out, tap = [], DecisionTap()
    for m in messages:
        if m.topic == topics.ROUTE.name and tap.records:
            out, tap = out + tap.records, DecisionTap()
        tap(m.topic, m.msgtype, m.msg, m.time_ns, None)
    return out + tap.records


def results_of(messages) -> list[codecs.ScenarioResultData]:
    return [codecs.msg_to_scenario_result(m.msg) for m in messages if m.topic == topics.SCENARIO_RESULT.name]


def test_the_scenarios_jump_the_clock_forward_and_back(dds):
    _, bag = dds
    clock = [codecs.time_us_of(m.msg.clock) for m in read_bag(bag) if m.topic == topics.CLOCK.name]
    # a scenario change moves /clock by days; a lost best-effort sample by one more tick
    jumps = [b - a for a, b in itertools.pairwise(clock) if abs(b - a) > 1_000_000]
    assert len(jumps) == len(TYPES) - 1
    assert jumps[0] > 0 > jumps[1], jumps


def behaviors_per_tick(messages) -> list[tuple[int, str]]:
    """(stamp, behavior) of every planned tick: the behavior in effect when the planner planned it."""
    return [(codecs.stamp_us(m.msg), m.msg.behavior_name) for m in messages if m.topic == topics.TRAJECTORY.name]


def switches(ticks: list[tuple[int, str]]) -> list[tuple[int, str]]:
    return [b for a, b in itertools.pairwise(ticks) if a[1] != b[1]]


def test_the_dds_graph_gives_the_lockstep_scores(dds, lockstep):
    out, bag = dds
    want, _, _ = lockstep
    got = results_of(read_bag(bag))
    for g, w in zip(got, want):
        print(f'{g.scenario_type}: DDS {g.score:.4f} ({g.fallback_ticks} braking ticks), lockstep {w.score:.4f}')
    assert got == want, out[-4000:]
    assert all(r.fallback_ticks == 0 for r in got)
    for r in want:  # bringup printed each score as sim_bridge logged it
        assert f'{r.scenario_token} ({r.scenario_type}): score {r.score:.2f}' in out


def test_the_dds_graph_plans_every_tick_with_the_lockstep_behavior(dds, lockstep):
    _, bag = dds
    _, _, want_messages = lockstep
    got, want = behaviors_per_tick(read_bag(bag)), behaviors_per_tick(want_messages)
    assert len(want) == len(TYPES) * MAX_ITERATIONS
    assert got == want, (switches(got), switches(want))
    # each scenario's decision drives it from its first tick, and not every one is the planner's starting
    # behavior: a decision applied late would show here as ticks planned with the default
    per_scenario = [{b for _, b in want[k : k + MAX_ITERATIONS]} for k in range(0, len(want), MAX_ITERATIONS)]
    assert all(len(behaviors) == 1 for behaviors in per_scenario), per_scenario
    assert set.union(*per_scenario) - {'default'}


def test_the_dds_graph_makes_the_lockstep_decisions(dds, lockstep):
    _, bag = dds
    _, want, _ = lockstep
    got = decisions(read_bag(bag))
    assert len(want) == len(TYPES)  # one at each scenario's start (period 15 s, 6 s scenarios)
    # the same in every field but the time they took
    assert [replace(g, latency_ms={}) for g in got] == [replace(w, latency_ms={}) for w in want]
    assert all(w.fallback_reason is None for w in want)


def test_the_dds_bag_decodes_with_both_readers(dds):
    _, bag = dds
    meta = (bag / 'metadata.yaml').read_text()
    assert 'storage_identifier: mcap' in meta and 'ros_distro: jazzy' in meta
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        by_mcap = {}
        for _schema, channel, _message, _decoded in make_reader(
            fh, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            by_mcap[channel.topic] = by_mcap.get(channel.topic, 0) + 1
    by_rosbags = {}
    for m in read_bag(bag):
        by_rosbags[m.topic] = by_rosbags.get(m.topic, 0) + 1
    assert by_mcap == by_rosbags
    live = {
        topics.CLOCK.name,
        topics.EGO_STATE.name,
        topics.TRAJECTORY.name,
        topics.SCENE_EMBEDDING.name,
        topics.MEMORY_RETRIEVAL.name,
        topics.BEHAVIOR_COMMAND.name,
        topics.REASONER_DECISION.name,
        topics.SCENARIO_RESULT.name,
        topics.READY.name,
    }
    assert live <= set(by_mcap), live - set(by_mcap)
    assert topics.SCENE_TENSORS.name not in by_mcap  # left out unless --record-tensors
    assert by_mcap[topics.SCENARIO_RESULT.name] == len(TYPES)


def test_the_dds_bag_replays_through_the_planner_regression_check(dds, small_dataset):
    """Every trajectory of the bag, reproduced by the planner fed the bag's inputs in the order sim_bridge and the
    reasoner published them (the recorder's order across writers is not that order under load:
    ``in_publication_order``), with the lockstep parameters the DDS planner ran with: each decision frame waits
    for its decision, as the DDS planner did."""
    from lilo_bringup.nodes import lockstep_parameters
    from lilo_planner.planner_node import PlannerNode

    _, bag = dds
    messages = in_publication_order(read_bag(bag))
    inputs = {*topics.SIM_FRAME_TOPICS, topics.BEHAVIOR_COMMAND.name}
    graph = LockstepGraph()
    graph.add_node(PlannerNode, lockstep_parameters()['planner_node'])
    maps = str(small_dataset / 'maps')
    got = replay(
        graph,
        messages,
        inputs,
        {topics.TRAJECTORY.name},
        lambda m: replace(m.msg, map_root=maps) if m.topic == topics.MAP.name else m.msg,
    )[topics.TRAJECTORY.name]
    want = [m.msg for m in messages if m.topic == topics.TRAJECTORY.name]
    assert len(want) == sum(r.iterations for r in results_of(messages)) == len(TYPES) * MAX_ITERATIONS
    assert [codecs.stamp_us(g) for g in got] == [codecs.stamp_us(w) for w in want]
    for g, w in zip(got, want):
        a, b = codecs.msg_to_trajectory(g), codecs.msg_to_trajectory(w)
        np.testing.assert_array_equal(a.time_us, b.time_us)
        np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-6, err_msg=str(codecs.stamp_us(w)))


def test_bringup_refuses_ros_mode_without_rclpy(tmp_path):
    env = {**os.environ, 'PYTHONPATH': str(tmp_path)}
    (tmp_path / 'rclpy.py').write_text('raise ImportError("hidden for this test")\n')
    proc = subprocess.run(
        ['bash', str(REPO / 'scripts' / 'bringup.sh'), '--ros', '--data', str(tmp_path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and '--ros needs rclpy and lilo_msgs importable' in proc.stderr
