"""The six-node LiloDriver graph under real rclpy and Fast DDS: sim_bridge, perception, encoder, memory, reasoner
and planner as separate processes, started from their installed executables by ``scripts/bringup.sh --ros``
(with the recorder node), on the regression bags' memory and seeded encoder (tests/bags/README.md) with the
memory-vote reasoner, over three val14 scenarios whose ``/clock`` jumps forward and then back between
scenarios. Every scenario is driven to its result with the lockstep run's iterations, the reasoner decides
with the same backend and no fallback, and the behavior switches come in the lockstep run's order, never early.

What does not hold under DDS, and is not asserted: the same scores. Nothing orders the reasoner's behavior
command before the planner's next tick, and sim_bridge does not wait for the reasoner (the vehicle's path), so
the behavior in effect switches when the decision is published: 0 or 1 ticks late in most runs, 52 ticks once
on this 2-core machine with every node busy (a fresh-clone run, 2026-12-23); in other runs iteration 0 of a
scenario went unplanned, and a decision saw another frame's retrieval. Exact scores need a lockstep wait for
the decision over DDS, which is not built; the test prints both scores. The recorder node's bag, received over DDS, decodes with
both independent readers (the mcap library, rosbags) and replays through the planner's rosbag-replay check:
every trajectory is reproduced except at most one at each behavior command, where the recorder received the
command on the other side of the planner's tick than the planner did (and, once in a fresh-clone run, two
of 180 ticks missing, not explained yet).
"""

from __future__ import annotations

import itertools
import os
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
from lilo_common.runtime.replay import read_bag, replay

REPO = Path(__file__).resolve().parents[1]
#: sim_bridge drives them in this order (by type); their logs start at times that go forward, then back.
TYPES = ('starting_right_turn', 'stopping_with_lead', 'waiting_for_pedestrian_to_cross')
MAX_ITERATIONS = 60  # 6 s per scenario: the reasoner's decision at the start, then PDM-Closed at 10 Hz
RUN_TIMEOUT_S = 900  # a bound against hangs only
SWITCH_LAG_TICKS = 2  # a replayed trajectory may differ this many ticks after a behavior command


@pytest.fixture(scope='module')
def encoder(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp('dds_graph_encoder') / 'seeded.pt')


@pytest.fixture(scope='module')
def lockstep(small_dataset, encoder, tmp_path_factory):
    """The lockstep host's run of the same graph: (results, decisions, bag messages)."""
    tmp = tmp_path_factory.mktemp('dds_graph_lockstep')
    memory = serving_copy(tmp / 'memory.db')
    graph = bag_graph(small_dataset, memory, encoder, types=list(TYPES), max_iterations=MAX_ITERATIONS)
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
    ]
    proc = subprocess.run(
        cmd, env={**ros_env, 'LILO_STOP_GRACE_S': '30'}, capture_output=True, text=True, timeout=RUN_TIMEOUT_S
    )
    out = proc.stdout + proc.stderr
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


def test_the_dds_graph_drives_every_scenario_and_reports_how_it_differs_from_lockstep(dds, lockstep):
    """What holds in every run: each scenario driven to its result with the lockstep run's iterations, bringup
    printing it, and the same behavior switches in the same order, never early. Not asserted (module doc,
    seen in fresh-clone runs on 2026-12-23): a tick's plan, a switch's tick and so the score; the figures are
    printed for the record."""
    out, bag = dds
    want, _, want_messages = lockstep
    messages = read_bag(bag)
    got = results_of(messages)
    assert [r.scenario_token for r in got] == [r.scenario_token for r in want] and len(got) == len(TYPES)
    assert [g.iterations for g in got] == [w.iterations for w in want], out[-4000:]
    got_ticks, want_ticks = behaviors_per_tick(messages), behaviors_per_tick(want_messages)
    got_sw, want_sw = switches(got_ticks), switches(want_ticks)
    assert [b for _, b in got_sw] == [b for _, b in want_sw]
    assert all(g >= w for (g, _), (w, _) in zip(got_sw, want_sw)), (got_sw, want_sw)
    for g, w in zip(got, want):
        print(f'{g.scenario_type}: DDS {g.score:.4f} ({g.fallback_ticks} fallback ticks), lockstep {w.score:.4f}')
    for r in want:  # bringup printed each score as sim_bridge logged it
        assert r.scenario_token in out


def test_the_dds_graph_decides_with_the_lockstep_memory_vote(dds, lockstep):
    _, bag = dds
    _, want, _ = lockstep
    got = decisions(read_bag(bag))
    # not one per scenario as in lockstep: a decision that lands after its scenario's route is read in the next
    # (seen once: 2 of 3); each is the vote's, valid and without fallback
    assert got and len(want) >= len(TYPES)
    backend = {w.backend for w in want}
    for g in got:
        assert g.backend in backend and g.fallback_reason is None, g
        assert g.behavior in g.candidates, (g.behavior, g.candidates)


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
    from lilo_planner.planner_node import PlannerNode

    _, bag = dds
    messages = read_bag(bag)
    inputs = {*topics.SIM_FRAME_TOPICS, topics.BEHAVIOR_COMMAND.name}
    graph = LockstepGraph()
    graph.add_node(PlannerNode, None)
    maps = str(small_dataset / 'maps')
    got = replay(
        graph,
        messages,
        inputs,
        {topics.TRAJECTORY.name},
        lambda m: replace(m.msg, map_root=maps) if m.topic == topics.MAP.name else m.msg,
    )[topics.TRAJECTORY.name]
    want = [m.msg for m in messages if m.topic == topics.TRAJECTORY.name]
    commands = [codecs.stamp_us(m.msg) for m in messages if m.topic == topics.BEHAVIOR_COMMAND.name]
    # every tick's trajectory, in the bag and in the replay, but for at most one a behavior command: a fresh-clone
    # run on 2026-12-23 replayed 178 of the bag's 180 (not explained yet; every other run gave all 180)
    iterations = sum(r.iterations for r in results_of(messages))
    assert iterations - len(commands) <= min(len(got), len(want)) and max(len(got), len(want)) <= iterations
    by_stamp = {codecs.stamp_us(g): g for g in got}
    pairs = [(by_stamp[codecs.stamp_us(w)], w) for w in want if codecs.stamp_us(w) in by_stamp]
    assert len(pairs) >= iterations - len(commands)
    differ = []
    for g, w in pairs:
        a, b = codecs.msg_to_trajectory(g), codecs.msg_to_trajectory(w)
        np.testing.assert_array_equal(a.time_us, b.time_us)
        if not np.allclose(a.states, b.states, rtol=0, atol=1e-6):  # the replay tests' tolerance
            differ.append(codecs.stamp_us(w))
    # only where a behavior command met a tick, at most one trajectory per command
    near = {c + k * 100_000 for c in commands for k in range(SWITCH_LAG_TICKS + 1)}
    assert set(differ) <= near and len(differ) <= len(commands), (differ, commands)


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
