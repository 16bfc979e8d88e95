"""The reasoner node on the lockstep host: same decisions as a direct run, at start and every period."""

from __future__ import annotations

import json

from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_memory.retrieval_msg import msg_to_retrieval, retrieval_to_msg
from lilo_reasoner.config import LOCKSTEP, MAX_WAIT_S, ReasonerConfig
from lilo_reasoner.reasoner import Reasoner
from lilo_reasoner.reasoner_node import PENDING_FRAMES, ReasonerNode

TOKEN = 'feedc0de00000001'
ROUTE = codecs.RouteInfo(TOKEN, 'stopping_with_lead', 'log', ['rb'], None, 150, 0)


def _publish(graph, topic, msg):
    graph.publish(topic.name, topic.msgtype, msg, topic.qos)


def _drive(graph, description, retrieval, seconds, describe=None):
    """A scenario on the graph's topics: /clock, then each tick's motion description and retrieval stamped with
    the tick, as perception and the memory publish them (``describe(t_us)``: a tick's own description)."""
    for tick in range(int(seconds * 10) + 1):
        t_us = tick * 100_000
        _publish(graph, topics.CLOCK, codecs.clock_msg(t_us))
        if tick == 0:
            _publish(graph, topics.ROUTE, codecs.route_to_msg(ROUTE))
        text = describe(t_us) if describe else description
        _publish(graph, topics.MOTION_DESCRIPTION, codecs.motion_description_to_msg(TOKEN, t_us, text))
        _publish(graph, topics.MEMORY_RETRIEVAL, retrieval_to_msg(retrieval, TOKEN, t_us))


def _records(graph):
    out = []
    graph.tap(lambda name, _t, msg, _s, _q: out.append(msg) if name == topics.REASONER_DECISION.name else None)
    return out


def _vote_node():
    """A blocking memory-vote reasoner node on a lockstep graph, in a scenario opened at /clock 0: (graph, node,
    its decision records)."""
    graph = LockstepGraph()
    node = graph.add_node(ReasonerNode, {'backend': 'memory_vote', 'blocking': True})
    records = _records(graph)
    _publish(graph, topics.CLOCK, codecs.clock_msg(0))
    _publish(graph, topics.ROUTE, codecs.route_to_msg(ROUTE))
    return graph, node, records


def test_lockstep_node_decides_at_start_and_every_period_like_a_direct_run(query):
    description, retrieval = query
    graph = LockstepGraph()
    node = graph.add_node(ReasonerNode, {'blocking': True, **LOCKSTEP})
    records = _records(graph)
    commands, ready = [], []
    graph.tap(lambda name, _t, m, _s, _q: commands.append(m) if name == topics.BEHAVIOR_COMMAND.name else None)
    graph.tap(lambda name, _t, m, _s, _q: ready.append(m) if name == topics.READY.name else None)
    try:
        _drive(graph, description, retrieval, 15.5)
    finally:
        graph.close()
    assert len(records) == 2 and len(commands) == 2  # t = 0 and t = 15 s
    # up only once the model is warm (sim_bridge starts no scenario before), then the scenario acknowledged
    up, ack = ready
    assert (up.node, up.scenario_token, ack.scenario_token) == ('reasoner_node', '', TOKEN)
    assert up.warmup_s > 0 and 'warm' in up.detail
    direct = Reasoner(ReasonerConfig(n_threads=node.cfg.n_threads, **LOCKSTEP))
    try:
        expected = direct.decide(description, retrieval)
    finally:
        direct.close()
    first = records[0]
    assert first.backend == 'llama_cpp' and first.fallback == '' and first.scenario_token == TOKEN
    assert (first.candidate_id, first.prompt_hash) == (expected.candidate_id, expected.prompt_hash)
    assert first.command.rationale == expected.rationale and first.command.source == 'reasoner'
    data = codecs.msg_to_behavior_command(commands[0])
    assert data.hash == expected.behavior.value_hash and json.loads(commands[0].parameters_json) == data.parameters


def test_each_decision_is_on_its_own_frame_when_the_timer_comes_first(query):
    # The lockstep host runs the timer made ready by /clock(15 s) before that tick's description and retrieval
    # arrive (rclpy's order): the decision due at 15 s must still be on the 15 s scene, as in the direct run.
    description, retrieval = query
    graph = LockstepGraph()
    graph.add_node(ReasonerNode, {'backend': 'memory_vote', 'blocking': True})
    records = _records(graph)

    def describe(t_us):
        return f'{description} (at {t_us} us)'

    try:
        _drive(graph, description, retrieval, 15.5, describe)
    finally:
        graph.close()
    direct = Reasoner(ReasonerConfig(backend='memory_vote'))
    try:
        expected = [direct.decide(describe(t_us), retrieval).prompt_hash for t_us in (0, 15_000_000)]
    finally:
        direct.close()
    assert [(codecs.stamp_us(r), r.prompt_hash) for r in records] == list(zip((0, 15_000_000), expected))


def test_the_node_decides_on_the_retrieval_the_memory_published(query):
    # every neighbour whole (behavior values, both scores, description), as the direct run sees it
    _, retrieval = query
    assert msg_to_retrieval(retrieval_to_msg(retrieval, TOKEN, 0)) == retrieval


def test_threaded_node_publishes_from_a_later_tick_and_drops_other_scenarios(query):
    description, retrieval = query
    graph = LockstepGraph()
    node = graph.add_node(ReasonerNode, {'backend': 'memory_vote', 'blocking': False})
    records = _records(graph)
    try:
        _drive(graph, description, retrieval, 0.0)
        assert node.pending is not None and not records  # decided off the callback thread
        node.pending[2].result(timeout=30)
        graph.publish(topics.CLOCK.name, topics.CLOCK.msgtype, codecs.clock_msg(100_000), topics.CLOCK.qos)
        other = retrieval_to_msg(retrieval, 'another-scenario', 0)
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
    graph.add_node(ReasonerNode, {'backend': 'llama_cpp', 'blocking': False, **LOCKSTEP})
    out = []
    wanted = (topics.BEHAVIOR_COMMAND.name, topics.REASONER_DECISION.name)
    graph.tap(lambda name, _t, msg, _s, _q: out.append((name, msg)) if name in wanted else None)
    try:
        _drive(graph, description, retrieval, 0.0)
        tick, give_up = 1, time.monotonic() + 2 * MAX_WAIT_S  # the reasoner's own bound comes first
        while topics.REASONER_DECISION.name not in [n for n, _ in out] and time.monotonic() < give_up:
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
    # both stamped with the frame decided on (t = 0), not the later ticks they went out at
    assert codecs.stamp_us(command) == codecs.stamp_us(record.command) == 0


def test_a_decision_is_stamped_with_the_frame_it_decided_on_not_the_node_clock(query):
    # Under DDS the /clock of the next tick may reach the reasoner before this frame's description and
    # retrieval; the planner applies a decision from the frame of its stamp, so the stamp is the frame's.
    description, retrieval = query
    graph, _node, records = _vote_node()
    try:
        _publish(graph, topics.CLOCK, codecs.clock_msg(100_000))
        _publish(graph, topics.MOTION_DESCRIPTION, codecs.motion_description_to_msg(TOKEN, 0, description))
        _publish(graph, topics.MEMORY_RETRIEVAL, retrieval_to_msg(retrieval, TOKEN, 0))
    finally:
        graph.close()
    (record,) = records
    assert codecs.stamp_us(record) == codecs.stamp_us(record.command) == 0


def test_a_description_that_overtakes_the_frames_retrieval_does_not_move_the_decision_to_a_later_frame(query):
    # Under DDS the planner plans frame 0 and sim_bridge sends frame 1 while the encoder and the memory still
    # work on frame 0, so perception's description of frame 1 can reach the reasoner before the memory's
    # retrieval of frame 0. The decision due at the start is still on frame 0, as on the lockstep host: a
    # decision on frame 1 would never release the planner, which waits for frame 0's before planning frame 1.
    description, retrieval = query
    graph, _node, records = _vote_node()
    try:
        for t_us in (0, 100_000):
            text = f'{description} (at {t_us} us)'
            _publish(graph, topics.MOTION_DESCRIPTION, codecs.motion_description_to_msg(TOKEN, t_us, text))
        for t_us in (0, 100_000):
            _publish(graph, topics.MEMORY_RETRIEVAL, retrieval_to_msg(retrieval, TOKEN, t_us))
    finally:
        graph.close()
    direct = Reasoner(ReasonerConfig(backend='memory_vote'))
    try:
        expected = direct.decide(f'{description} (at 0 us)', retrieval)
    finally:
        direct.close()
    assert [(codecs.stamp_us(r), r.prompt_hash) for r in records] == [(0, expected.prompt_hash)]


def test_descriptions_whose_retrievals_never_come_are_bounded_and_the_first_complete_frame_decides(query):
    description, retrieval = query
    graph, node, records = _vote_node()
    try:
        for tick in range(PENDING_FRAMES + 20):  # the memory is silent: nothing pairs
            msg = codecs.motion_description_to_msg(TOKEN, tick * 100_000, description)
            _publish(graph, topics.MOTION_DESCRIPTION, msg)
        assert len(node.descriptions) == PENDING_FRAMES and min(node.descriptions) == 20 * 100_000
        assert records == []
        _publish(graph, topics.MEMORY_RETRIEVAL, retrieval_to_msg(retrieval, TOKEN, 30 * 100_000))
    finally:
        graph.close()
    assert [codecs.stamp_us(r) for r in records] == [30 * 100_000]
    assert node.descriptions == {}  # the frames after it come before the next decision is due (18 s)
