"""The fault matrix through the lockstep graph: one per-callback error policy in every node (log with the
topic and stamp, count, refuse the message, keep running), the vehicle braking when a tick has no
trajectory, and a node dying only on a NodeFault, named."""

import logging

import pytest

from lilo_bringup.graph_runner import bridge_wiring
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode, NodeFault
from lilo_common.runtime.lockstep import LockstepGraph, NodeDied
from lilo_planner.pdm.planner import PDMClosedPlanner
from lilo_planner.planner_node import PlannerNode
from lilo_sim_bridge.sim_bridge_node import SimBridgeNode

TYPE = 'stopping_with_lead'


def graph_with_planner(small_dataset, iterations=12, **bridge):
    graph = LockstepGraph()
    planner = graph.add_node(PlannerNode, {'use_sim_time': True})
    values = {
        'data_dir': str(small_dataset),
        'split': 'val14',
        'per_type': 1,
        'scenario_types': TYPE,
        'max_iterations': iterations,
        **bridge_wiring(['planner']),
        'trajectory_timeout_s': 0.05,
        **bridge,
    }
    return graph, planner, graph.add_node(SimBridgeNode, values)


def test_a_planner_exception_fails_that_tick_the_vehicle_brakes_and_the_graph_goes_on(
    small_dataset, monkeypatch, caplog
):
    real = PDMClosedPlanner.compute_trajectory
    calls = []

    def flaky(self, planner_input):
        calls.append(planner_input.iteration)
        if len(calls) in (3, 4):
            raise ZeroDivisionError('planner bug (simulated)')
        return real(self, planner_input)

    monkeypatch.setattr(PDMClosedPlanner, 'compute_trajectory', flaky)
    graph, planner, bridge = graph_with_planner(small_dataset)
    with caplog.at_level(logging.ERROR, logger='lilo.planner_node'):
        assert graph.spin() is not None  # the scenario finished, the graph was not stopped
    (result,) = bridge.results
    assert result.iterations == 12 and 1 <= result.fallback_ticks <= 2
    assert sum(planner.refused.values()) == 2
    assert 'ZeroDivisionError: planner bug (simulated)' in caplog.text and ' us' in caplog.text


def test_nan_in_an_observation_is_refused_and_the_vehicle_brakes(small_dataset, monkeypatch, caplog):
    real = codecs.ego_state_to_msg
    sent = []

    def corrupt(state):
        msg = real(state)
        sent.append(msg)
        if len(sent) == 25:  # an iteration after the 20 history frames
            msg.x = float('nan')
        return msg

    monkeypatch.setattr(codecs, 'ego_state_to_msg', corrupt)
    graph, planner, bridge = graph_with_planner(small_dataset)
    with caplog.at_level(logging.ERROR, logger='lilo.planner_node'):
        graph.spin()
    (result,) = bridge.results
    assert planner.refused[topics.EGO_STATE.name] == 1 and result.fallback_ticks >= 1
    assert f'refused {topics.EGO_STATE.name}' in caplog.text and 'ego state holds NaN' in caplog.text


def test_the_encoder_node_refuses_a_bad_message_and_keeps_running(caplog):
    from lilo_encoder.encoder_node import EncoderNode

    graph = LockstepGraph()
    encoder = graph.add_node(EncoderNode)
    embeddings = []
    graph.tap(lambda topic, _t, msg, _s, _q: topic == topics.SCENE_EMBEDDING.name and embeddings.append(msg))
    bad = codecs.scene_tensors_to_msg(codecs.SceneTensorsData('a1', 100, {'nonsense': [[1.0, 2.0]]}))
    with caplog.at_level(logging.ERROR, logger='lilo.encoder_node'):
        graph.publish(topics.SCENE_TENSORS.name, topics.SCENE_TENSORS.msgtype, bad, topics.SCENE_TENSORS.qos)
        graph.publish(topics.SCENE_TENSORS.name, topics.SCENE_TENSORS.msgtype, bad, topics.SCENE_TENSORS.qos)
    assert encoder.refused[topics.SCENE_TENSORS.name] == 2 and embeddings == []
    assert 'refused /lilo/perception/scene_tensors (100 us; 2 refused so far)' in caplog.text


class Fragile(LiloNode):
    NAME = 'fragile'

    def __init__(self, host):
        super().__init__(host)
        self.subscribe(topics.ROUTE, self.on_route)

    def on_route(self, msg):
        if msg.scenario_token == 'fatal':
            raise NodeFault('the memory store is gone (simulated)')
        raise ValueError('one bad route')


def test_only_a_node_fault_stops_the_node_and_it_is_named():
    graph = LockstepGraph()
    node = graph.add_node(Fragile)

    def route(token):
        info = codecs.RouteInfo(token, 't', 'log', [], None, 1, 0)
        graph.publish(topics.ROUTE.name, topics.ROUTE.msgtype, codecs.route_to_msg(info), topics.ROUTE.qos)

    route('bad')
    assert node.refused[topics.ROUTE.name] == 1
    with pytest.raises(NodeDied, match=r'node fragile died: the memory store is gone \(simulated\)'):
        route('fatal')


def test_the_sim_bridge_node_writes_the_evaluation_record_schema(small_dataset, tmp_path):
    from lilo_sim_bridge.evaluation.results import check_record, load_finished, to_percent

    graph, _planner, bridge = graph_with_planner(small_dataset, iterations=5, output_dir=str(tmp_path))
    graph.spin()
    (result,) = bridge.results
    (record,) = load_finished(tmp_path, 'pdm_closed').values()
    assert check_record(record, 'node record') is record and record['status'] == 'ok'
    assert record['token'] == result.scenario_token and to_percent(record['score']) == result.score
    assert record['fallback_ticks'] == result.fallback_ticks and record['behavior'].startswith('default@')


class _FakeRosNode:
    def __init__(self):
        self.handlers = {}

    def create_subscription(self, msg_class, topic, handler, qos, raw=False):
        assert raw
        self.handlers[topic] = handler


class _EgoListener(LiloNode):
    NAME = 'ego_listener'

    def __init__(self, host):
        super().__init__(host)
        self.got = []
        self.subscribe(topics.EGO_STATE, lambda msg: self.got.append(codecs.msg_to_ego_state(msg)))


def test_under_rclpy_a_garbled_message_is_refused_not_fatal(monkeypatch, caplog):
    """The rclpy host hands raw CDR to the node's policy, so even a message that does not deserialize is one
    refused message (rclpy itself is not installed here: a stand-in node records the raw handler)."""
    from lilo_common.messages.fuzz import sample_messages
    from lilo_common.messages.typestore import serialize
    from lilo_common.runtime import rclpy_host
    from lilo_common.runtime.parameters import Parameters

    monkeypatch.setattr(rclpy_host, 'ros_class', lambda msgtype: msgtype)
    monkeypatch.setattr(rclpy_host, 'ros_qos', lambda qos: qos)
    host = object.__new__(rclpy_host.RclpyHost)
    host.ros_node, host.name, host.params = _FakeRosNode(), 'ego_listener', Parameters({})
    host.logger = logging.getLogger('lilo.ego_listener')
    node = _EgoListener(host)
    handler = host.ros_node.handlers[topics.EGO_STATE.name]
    raw = serialize(sample_messages()[codecs.EGO_STATE], codecs.EGO_STATE)
    with caplog.at_level(logging.ERROR, logger='lilo.ego_listener'):
        handler(raw)
        handler(raw[:9])
        handler(raw)
    assert len(node.got) == 2 and node.refused[topics.EGO_STATE.name] == 1
    assert 'malformed lilo_msgs/msg/EgoState bytes' in caplog.text


def test_a_scenario_whose_scoring_fails_is_a_failed_record_and_the_graph_goes_on(
    small_dataset, tmp_path, monkeypatch, caplog
):
    from lilo_sim_bridge import sim_bridge_node
    from lilo_sim_bridge.evaluation.results import load_finished

    def broken(history, scenario):
        raise ValueError('metric bug (simulated)')

    monkeypatch.setattr(sim_bridge_node, 'compute_metrics', broken)
    graph, _planner, bridge = graph_with_planner(small_dataset, iterations=3, output_dir=str(tmp_path))
    with caplog.at_level(logging.ERROR, logger='lilo.sim_bridge_node'):
        assert graph.spin() == 'all 1 scenario(s) done'
    assert bridge.results == [] and 'metric bug (simulated)' in caplog.text
    (record,) = load_finished(tmp_path, 'pdm_closed').values()
    assert record['status'] == 'failed' and record['reason'] == 'ValueError: metric bug (simulated)'
