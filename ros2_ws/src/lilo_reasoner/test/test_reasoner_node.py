"""The reasoner node on the lockstep host: same decisions as a direct run, at start and every period."""

from __future__ import annotations

import json

from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_planner.behavior import load_presets
from lilo_reasoner.config import ReasonerConfig
from lilo_reasoner.reasoner import Reasoner
from lilo_reasoner.reasoner_node import ReasonerNode, retrieval_from_msg

TOKEN = 'feedc0de00000001'


def _retrieval_msg(retrieval, token):
    """What the memory node publishes for ``retrieval`` (neighbours by preset name and hash)."""
    proven = retrieval.proven_behavior
    cmd = (
        codecs.behavior_command_to_msg(codecs.BehaviorCommandData(proven.name, proven.value_hash, proven.to_dict()))
        if proven is not None
        else codecs.behavior_command_to_msg(codecs.BehaviorCommandData('', '', {}))
    )
    neighbors = [
        make(
            'lilo_msgs/msg/MemoryNeighbor',
            experience_id=n.experience_id,
            scenario_token=n.scenario_token,
            scenario_type=n.scenario_type,
            distance=n.distance,
            cluster_id=n.cluster_id,
            behavior_name=n.best_behavior.name,
            behavior_hash=n.best_behavior.value_hash,
            score=n.best_score,
        )
        for n in retrieval.neighbours
    ]
    return make(
        topics.MEMORY_RETRIEVAL.msgtype,
        header=codecs.header(0),
        scenario_token=token,
        neighbors=neighbors,
        cluster_id=retrieval.cluster_id,
        proven_behavior=cmd,
        proven_score=retrieval.proven_gain,
    )


def _drive(graph, description, retrieval_msg, seconds):
    graph.publish(topics.CLOCK.name, topics.CLOCK.msgtype, codecs.clock_msg(0), topics.CLOCK.qos)
    route = codecs.RouteInfo(TOKEN, 'stopping_with_lead', 'log', ['rb'], None, 150, 0)
    graph.publish(topics.ROUTE.name, topics.ROUTE.msgtype, codecs.route_to_msg(route), topics.ROUTE.qos)
    desc = codecs.motion_description_to_msg(TOKEN, 0, description)
    graph.publish(
        topics.MOTION_DESCRIPTION.name, topics.MOTION_DESCRIPTION.msgtype, desc, topics.MOTION_DESCRIPTION.qos
    )
    graph.publish(
        topics.MEMORY_RETRIEVAL.name, topics.MEMORY_RETRIEVAL.msgtype, retrieval_msg, topics.MEMORY_RETRIEVAL.qos
    )
    for tick in range(1, int(seconds * 10) + 1):
        graph.publish(topics.CLOCK.name, topics.CLOCK.msgtype, codecs.clock_msg(tick * 100_000), topics.CLOCK.qos)


def _records(graph):
    out = []
    graph.tap(lambda name, _t, msg, _s, _q: out.append(msg) if name == topics.REASONER_DECISION.name else None)
    return out


def test_lockstep_node_decides_at_start_and_every_period_like_a_direct_run(query):
    description, retrieval = query
    msg = _retrieval_msg(retrieval, TOKEN)
    graph = LockstepGraph()
    node = graph.add_node(ReasonerNode, {'blocking': True, 'deadline_s': 60.0})
    records = _records(graph)
    commands = []
    graph.tap(lambda name, _t, m, _s, _q: commands.append(m) if name == topics.BEHAVIOR_COMMAND.name else None)
    try:
        _drive(graph, description, msg, 15.5)
    finally:
        graph.close()
    assert len(records) == 2 and len(commands) == 2  # t = 0 and t = 15 s
    direct = Reasoner(ReasonerConfig(n_threads=node.cfg.n_threads, deadline_s=60.0))
    try:
        expected = direct.decide(description, retrieval_from_msg(msg))
    finally:
        direct.close()
    first = records[0]
    assert first.backend == 'llama_cpp' and first.fallback == '' and first.scenario_token == TOKEN
    assert (first.candidate_id, first.prompt_hash) == (expected.candidate_id, expected.prompt_hash)
    assert first.command.rationale == expected.rationale and first.command.source == 'reasoner'
    data = codecs.msg_to_behavior_command(commands[0])
    assert data.hash == expected.behavior.value_hash and json.loads(commands[0].parameters_json) == data.parameters


def test_retrieval_message_keeps_preset_neighbours_and_the_proven_behavior(query):
    _, retrieval = query
    back = retrieval_from_msg(_retrieval_msg(retrieval, TOKEN))
    assert [n.best_behavior for n in back.neighbours] == [n.best_behavior for n in retrieval.neighbours]
    assert back.proven_behavior == retrieval.proven_behavior and back.cluster_id == retrieval.cluster_id
    assert all(b.name in load_presets() for b in (n.best_behavior for n in back.neighbours))


def test_threaded_node_publishes_from_a_later_tick_and_drops_other_scenarios(query):
    description, retrieval = query
    graph = LockstepGraph()
    node = graph.add_node(ReasonerNode, {'backend': 'memory_vote', 'blocking': False})
    records = _records(graph)
    try:
        _drive(graph, description, _retrieval_msg(retrieval, TOKEN), 0.0)
        assert node.pending is not None and not records  # decided off the callback thread
        node.pending[1].result(timeout=30)
        graph.publish(topics.CLOCK.name, topics.CLOCK.msgtype, codecs.clock_msg(100_000), topics.CLOCK.qos)
        other = _retrieval_msg(retrieval, 'another-scenario')
        graph.publish(topics.MEMORY_RETRIEVAL.name, topics.MEMORY_RETRIEVAL.msgtype, other, topics.MEMORY_RETRIEVAL.qos)
    finally:
        graph.close()
    assert len(records) == 1 and records[0].backend == 'memory_vote' and records[0].command.source == 'memory'


def test_threaded_node_sends_the_behavior_as_soon_as_it_is_known_and_the_record_when_complete(query):
    # choice_first on the llama backend: the command goes out from the first tick after the candidate id,
    # while the rationale is still being generated; the record follows with it. Each exactly once.
    import time

    description, retrieval = query
    graph = LockstepGraph()
    graph.add_node(ReasonerNode, {'backend': 'llama_cpp', 'blocking': False, 'deadline_s': 60.0})
    out = []
    wanted = (topics.BEHAVIOR_COMMAND.name, topics.REASONER_DECISION.name)
    graph.tap(lambda name, _t, msg, _s, _q: out.append((name, msg)) if name in wanted else None)
    try:
        _drive(graph, description, _retrieval_msg(retrieval, TOKEN), 0.0)
        tick = 1
        while topics.REASONER_DECISION.name not in [n for n, _ in out] and tick < 1200:
            time.sleep(0.02)
            graph.publish(topics.CLOCK.name, topics.CLOCK.msgtype, codecs.clock_msg(tick * 100_000), topics.CLOCK.qos)
            tick += 1
    finally:
        graph.close()
    assert [n for n, _ in out] == list(wanted)
    (_, command), (_, record) = out
    assert record.backend == 'llama_cpp' and record.fallback == '' and record.latency_ms < record.total_ms
    assert command.source == 'reasoner' and command.rationale == '' and record.command.rationale
    assert (command.name, command.hash) == (record.command.name, record.command.hash)
    assert codecs.stamp_us(command) < codecs.stamp_us(record.command)
