"""sim_bridge node: braking fallback (missing / invalid trajectory), the next-scenario service, and the
graph giving exactly the scores of a direct run (lilo eval --graph)."""

import logging

import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.planning import Trajectory
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_sim_bridge.evaluation.runner import evaluate
from lilo_sim_bridge.sim_bridge_node import SimBridgeNode

TYPE = 'stopping_with_lead'


class ShortPlanner(LiloNode):
    """Answers every ego state with a 1 s trajectory (invalid: 8 s are required)."""

    NAME = 'short_planner'

    def __init__(self, host):
        super().__init__(host)
        self.pub = host.create_publisher(topics.TRAJECTORY.name, topics.TRAJECTORY.msgtype, topics.TRAJECTORY.qos)
        host.create_subscription(topics.EGO_STATE.name, topics.EGO_STATE.msgtype, self.on_ego, topics.EGO_STATE.qos)

    def on_ego(self, msg):
        t = codecs.stamp_us(msg) + np.arange(11, dtype=np.int64) * 100_000
        states = np.zeros((11, 11))
        states[:, 0] = msg.x
        self.pub.publish(codecs.trajectory_to_msg(Trajectory(t, states), codecs.stamp_us(msg), 'short'))


def bridge(graph, small_dataset, **overrides):
    values = {
        'data_dir': str(small_dataset),
        'split': 'val14',
        'per_type': 1,
        'scenario_types': TYPE,
        'max_iterations': 5,
        'wait_for_nodes': '',
        'min_subscriptions': 0,
        'wait_for_recorder': False,
        'trajectory_timeout_s': 0.05,
        **overrides,
    }
    return graph.add_node(SimBridgeNode, values)


def test_missing_trajectory_brakes_to_a_stop_and_says_why(small_dataset, caplog):
    graph = LockstepGraph()
    node = bridge(graph, small_dataset, max_iterations=30)
    with caplog.at_level(logging.WARNING, logger='lilo.sim_bridge_node'):
        graph.spin()
    (result,) = node.results
    assert result.fallback_ticks == result.iterations == 30
    assert 'no trajectory within 0.050 s; braking' in caplog.text
    speed = node.last_history.ego_states[:, 3]
    assert speed[0] > 1.0 and speed[-1] < 0.5 * speed[0] and np.all(np.diff(speed) <= 1e-6)


def test_invalid_trajectory_brakes_and_names_the_problem(small_dataset, caplog):
    graph = LockstepGraph()
    graph.add_node(ShortPlanner, {})
    node = bridge(graph, small_dataset)
    with caplog.at_level(logging.WARNING, logger='lilo.sim_bridge_node'):
        graph.spin()
    assert node.results[0].fallback_ticks == 5
    assert 'invalid trajectory' in caplog.text and 'at least 8.0 s' in caplog.text


def test_next_scenario_service_starts_each_scenario(small_dataset):
    graph = LockstepGraph()
    node = bridge(
        graph,
        small_dataset,
        auto_advance=False,
        shutdown_when_done=False,
        max_iterations=2,
        scenario_types=f'{TYPE},starting_left_turn',
    )
    request = make('std_srvs/srv/Trigger_Request')
    graph.spin(max_steady_s=1.0)
    assert node.results == [] and node.loop is None  # nothing starts by itself
    first = graph.call_service(topics.NEXT_SCENARIO.name, request)
    assert first.success and 'started scenario' in first.message
    busy = graph.call_service(topics.NEXT_SCENARIO.name, request)
    assert not busy.success and 'still running' in busy.message
    graph.spin(max_steady_s=1.0)
    assert len(node.results) == 1
    assert graph.call_service(topics.NEXT_SCENARIO.name, request).success
    graph.spin(max_steady_s=1.0)
    assert len(node.results) == 2
    done = graph.call_service(topics.NEXT_SCENARIO.name, request)
    assert not done.success and done.message == 'no scenarios left'


def test_graph_gives_the_scores_of_the_direct_run(small_dataset):
    refs = load_split(small_dataset, 'val14', types=['starting_right_turn', TYPE], per_type=1)
    direct = evaluate('pdm_closed', refs, maps_root(small_dataset), workers=1, progress=False)
    graph = evaluate('pdm_closed', refs, maps_root(small_dataset), workers=1, progress=False, graph=True)
    assert direct['num_failed'] == graph['num_failed'] == 0
    assert direct['final_score'] == graph['final_score']
    assert direct == graph
