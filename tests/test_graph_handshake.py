"""sim_bridge's start and stop protocol (lilo_common/runtime/readiness.py): /clock first, nothing starts
before the nodes it waits for are up and matched, iteration 0 only after they acknowledged the scenario
(the planner warming its kernels first), and no shutdown before the last result is acknowledged."""

import logging

import pytest

from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.readiness import Readiness
from lilo_sim_bridge.sim_bridge_node import SimBridgeNode

TYPE = 'stopping_with_lead'


def bridge(graph, small_dataset, **overrides):
    values = {
        'data_dir': str(small_dataset),
        'split': 'val14',
        'per_type': 1,
        'scenario_types': TYPE,
        'max_iterations': 3,
        'trajectory_timeout_s': 0.05,
        'wait_for_nodes': '',
        'min_subscriptions': 0,
        'wait_for_recorder': False,
        **overrides,
    }
    return graph.add_node(SimBridgeNode, values)


class SlowNode(LiloNode):
    """Subscribes the frame stream, is up at once, acknowledges a scenario 2 steady seconds after its route."""

    NAME = 'slow_node'

    def __init__(self, host):
        super().__init__(host)
        self.readiness = Readiness(host)
        self.route_at = None
        self.token = ''
        for topic in (topics.EGO_STATE, topics.TRACKED_OBJECTS, topics.TRAFFIC_LIGHTS, topics.ROUTE, topics.MAP):
            host.create_subscription(topic.name, topic.msgtype, lambda m, t=topic: self.on(t, m), topic.qos)
        host.create_timer(0.1, self.tick, steady=True)
        self.readiness.up()

    def on(self, topic, msg):
        if topic is topics.ROUTE:
            self.route_at, self.token = self.host.steady_s(), msg.scenario_token

    def tick(self):
        if self.route_at is not None and self.host.steady_s() - self.route_at >= 2.0:
            self.readiness.scenario(self.token, 2.0, 'slow')
            self.route_at = None


def publications(graph):
    seen = []
    graph.tap(lambda topic, _type, msg, steady_ns, _q: seen.append((topic, msg, steady_ns)))
    return seen


def test_clock_comes_first_and_iteration_zero_waits_for_the_acknowledgement(small_dataset):
    graph = LockstepGraph()
    seen = publications(graph)
    graph.add_node(SlowNode, {'use_sim_time': True})
    node = bridge(graph, small_dataset, wait_for_nodes='slow_node', min_subscriptions=1)
    graph.spin()
    assert len(node.results) == 1
    bridge_topics = [(t, m, s) for t, m, s in seen if t != topics.READY.name]
    route = next(m for t, m, _ in bridge_topics if t == topics.ROUTE.name)
    t0 = codecs.stamp_us(route)
    # The scenario opens with /clock at its first iteration, before the map, route and history.
    assert bridge_topics[0][0] == topics.CLOCK.name and codecs.time_us_of(bridge_topics[0][1].clock) == t0
    assert [t for t, _, _ in bridge_topics[1:3]] == [topics.MAP.name, topics.ROUTE.name]
    # Iteration 0 (the first frame stamped t0) comes only once slow_node acknowledged, 2 s after the route.
    route_ns = next(s for t, _, s in bridge_topics if t == topics.ROUTE.name)
    first = next(s for t, m, s in bridge_topics if t == topics.EGO_STATE.name and codecs.stamp_us(m) == t0)
    ack = next(s for t, m, s in seen if t == topics.READY.name and m.scenario_token == route.scenario_token)
    assert first >= ack >= route_ns + 2_000_000_000
    # No braking: the wait is before the loop, not inside it.
    assert node.results[0].fallback_ticks == node.results[0].iterations == 3


def test_nothing_starts_until_subscriptions_match_and_a_missing_node_is_named(small_dataset, caplog):
    graph = LockstepGraph()
    node = bridge(graph, small_dataset, wait_for_nodes='planner_node', min_subscriptions=1, ready_timeout_s=3.0)
    with caplog.at_level(logging.INFO, logger='lilo.sim_bridge_node'):
        reason = graph.spin()
    assert node.results == [] and node.next_index == 0 and graph.failed
    assert 'graph not ready: planner_node' in reason and '/lilo/ego/state (0/1 subscriptions)' in reason
    assert 'first scenario: waiting for planner_node' in caplog.text
    # The recorder counts too: with wait_for_recorder every topic needs one more subscription.
    graph = LockstepGraph()
    graph.add_node(SlowNode, {'use_sim_time': True})
    node = bridge(graph, small_dataset, min_subscriptions=1, wait_for_recorder=True, ready_timeout_s=1.0)
    reason = graph.spin()
    assert node.results == [] and '/lilo/scenario_result (0/1 subscriptions)' in reason
    assert '/lilo/ego/state (1/2 subscriptions)' in reason


def test_the_planner_warms_up_once_and_acknowledges_every_scenario(small_dataset):
    from lilo_planner.planner_node import PlannerNode

    graph = LockstepGraph()
    seen = publications(graph)
    graph.add_node(PlannerNode)
    node = bridge(
        graph,
        small_dataset,
        scenario_types=f'{TYPE},starting_left_turn',
        wait_for_nodes='planner_node',
        min_subscriptions=1,
    )
    graph.spin()
    acks = [m for t, m, _ in seen if t == topics.READY.name and m.node == 'planner_node']
    assert [a.scenario_token for a in acks] == [''] + [r.scenario_token for r in node.results]
    assert acks[1].warmup_s > 0 and 'kernels' in acks[1].detail and acks[2].warmup_s == 0
    assert all(r.fallback_ticks == 0 for r in node.results), node.results
    # active behavior stamped with each scenario's start, not 0
    active = [codecs.stamp_us(m) for t, m, _ in seen if t == topics.ACTIVE_BEHAVIOR.name]
    routes = [codecs.stamp_us(m) for t, m, _ in seen if t == topics.ROUTE.name]
    assert active == routes and all(a > 10**15 for a in active)


def test_shutdown_waits_for_the_last_result_to_be_acknowledged(small_dataset, caplog):
    graph = LockstepGraph()
    node = bridge(graph, small_dataset, result_ack_timeout_s=5.0)
    result_pub = node.pubs[topics.SCENARIO_RESULT.name]
    asked = []
    real = result_pub.wait_for_all_acked

    def slow_ack(timeout_s):
        asked.append(graph.steady_ns)
        return len(asked) > 4 and real(timeout_s)

    result_pub.wait_for_all_acked = slow_ack
    assert graph.spin() == 'all 1 scenario(s) done' and not graph.failed
    assert len(node.results) == 1 and len(asked) == 5  # it asked until the subscribers had it all
    # Never acknowledged: it gives up after result_ack_timeout_s and says so.
    graph = LockstepGraph()
    node = bridge(graph, small_dataset, result_ack_timeout_s=0.5)
    node.pubs[topics.SCENARIO_RESULT.name].wait_for_all_acked = lambda timeout_s: False
    with caplog.at_level(logging.WARNING, logger='lilo.sim_bridge_node'):
        start = graph.steady_ns
        reason = graph.spin()
    # a run whose results nobody took is a failure (the process exits non-zero), and says why
    assert reason == 'all 1 scenario(s) done, but the scenario results were not acknowledged within 0.5 s'
    assert graph.failed and reason in caplog.text and graph.steady_ns - start > 500_000_000


def test_sim_bridge_sees_every_node_that_came_up_before_it(small_dataset):
    # Every node latches its NodeReady on one keyless topic; sim_bridge joins last and must read them all.
    graph = LockstepGraph()
    names = [f'slow_node_{i}' for i in range(3)]
    for name in names:
        graph.add_node(type(name, (SlowNode,), {'NAME': name}), {'use_sim_time': True})
    node = bridge(graph, small_dataset, wait_for_nodes=','.join(names), min_subscriptions=3, ready_timeout_s=30.0)
    assert node.readiness.missing(names) == []
    graph.spin()
    assert len(node.results) == 1


def test_a_graph_that_never_becomes_ready_fails_the_run(small_dataset):
    from lilo_bringup.graph_runner import build_graph, run_graph
    from lilo_common.errors import LiloError

    overrides = {'sim_bridge_node': {'wait_for_nodes': 'planner_node,ghost_node', 'ready_timeout_s': 1.0}}
    graph = build_graph(small_dataset, 'val14', types=[TYPE], nodes=('planner',), overrides=overrides)
    with pytest.raises(LiloError, match=r'sim_bridge stopped the run: graph not ready: ghost_node$'):
        run_graph(graph)


def test_up_is_stamped_with_the_system_clock_and_each_result_at_its_last_clock(small_dataset):
    from lilo_planner.planner_node import PlannerNode

    graph = LockstepGraph()
    seen = publications(graph)
    node = bridge(graph, small_dataset, wait_for_nodes='planner_node', min_subscriptions=1, ready_timeout_s=30.0)
    graph.spin(max_steady_s=2.5)  # sim_bridge waits for the planner, which comes up 2.5 s later
    came_up_us = graph.steady_ns // 1000  # the lockstep host's system clock is its steady clock
    graph.add_node(PlannerNode)
    graph.spin()
    (up, ack) = [m for t, m, _ in seen if t == topics.READY.name]
    # not 0 (1970): the planner's sim clock had no time yet
    assert (up.scenario_token, codecs.time_us_of(up.stamp)) == ('', came_up_us) and came_up_us >= 2_500_000
    route = next(m for t, m, _ in seen if t == topics.ROUTE.name)
    assert codecs.time_us_of(ack.stamp) == codecs.stamp_us(route)
    clocks = [codecs.time_us_of(m.clock) for t, m, _ in seen if t == topics.CLOCK.name]
    (result,) = [m for t, m, _ in seen if t == topics.SCENARIO_RESULT.name]
    assert codecs.stamp_us(result) == clocks[-1] == codecs.stamp_us(route) + 200_000 and len(node.results) == 1
