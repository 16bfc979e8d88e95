"""Each node's own adapters: the planner's behavior command (hash-checked), perception's scene tensors to and
from messages, and the frame assembler that rebuilds the simulator's PlannerInput from the stream."""

import logging

import numpy as np
import pytest

from lilo_common.errors import ConfigError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import deserialize, serialize
from lilo_common.runtime import topics
from lilo_common.runtime.frames import FrameAssembler
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.state import EgoState, TrackedObjects, TrafficLightStatus


def test_behavior_command_round_trip_and_hash_check():
    from lilo_planner.behavior import get_preset
    from lilo_planner.planner_node import behavior_to_command, command_to_behavior

    cautious = get_preset('cautious')
    data = behavior_to_command(cautious, 'reasoner', 'pedestrians ahead', 5)
    msg = deserialize(serialize(codecs.behavior_command_to_msg(data), codecs.BEHAVIOR_COMMAND), codecs.BEHAVIOR_COMMAND)
    back = command_to_behavior(codecs.msg_to_behavior_command(msg))
    assert back == cautious and back.value_hash == msg.hash
    tampered = codecs.BehaviorCommandData(data.name, data.hash, {**data.parameters, 'min_gap': 9.0})
    with pytest.raises(ConfigError, match='hash to'):
        command_to_behavior(tampered)


def test_planner_node_takes_valid_commands_and_refuses_others(caplog):
    from lilo_planner.behavior import get_preset
    from lilo_planner.planner_node import PlannerNode, behavior_to_command

    graph = LockstepGraph()
    active = []
    stamps = []

    def on_active(topic, _t, msg, _s, _q):
        if topic == topics.ACTIVE_BEHAVIOR.name:
            active.append(msg.name)
            stamps.append(codecs.time_us_of(msg.header.stamp))

    graph.tap(on_active)
    node = graph.add_node(PlannerNode)
    # Nothing to stamp before a scenario: the behavior in use is announced when the route opens one.
    assert node.behavior.name == 'default' and active == []
    route = codecs.RouteInfo('tok', 'type', 'log', [], None, 10, 1_600_000_000_000_000)
    graph.publish(topics.ROUTE.name, topics.ROUTE.msgtype, codecs.route_to_msg(route), topics.ROUTE.qos)
    assert active == ['default'] and stamps == [route.time_us]
    good = behavior_to_command(get_preset('assertive'), 'reasoner')
    graph.publish(
        topics.BEHAVIOR_COMMAND.name,
        codecs.BEHAVIOR_COMMAND,
        codecs.behavior_command_to_msg(good),
        topics.BEHAVIOR_COMMAND.qos,
    )
    assert node.behavior == get_preset('assertive') and node.behavior_source == 'reasoner'
    bad = codecs.BehaviorCommandData('odd', 'deadbeef', {'min_gap': -1.0}, 'reasoner')
    with caplog.at_level(logging.ERROR, logger='lilo.planner_node'):
        graph.publish(
            topics.BEHAVIOR_COMMAND.name,
            codecs.BEHAVIOR_COMMAND,
            codecs.behavior_command_to_msg(bad),
            topics.BEHAVIOR_COMMAND.qos,
        )
    assert 'refused behavior command' in caplog.text and node.behavior.name == 'assertive'
    assert active == ['default', 'assertive']


def test_scene_tensors_round_trip_through_the_perception_adapters():
    from lilo_perception.perception_node import data_to_scene, scene_to_data
    from lilo_perception.scene_tensors import ARRAY_KEYS, SceneTensors

    rng = np.random.default_rng(0)
    shapes = {
        'lanes': (4, 5, 7),
        'crosswalks': (2, 3, 3),
        'route_lanes': (2, 5, 3),
        'agents': (3, 21, 11),
        'ego': (21, 8),
    }
    arrays = {}
    for name, shape in shapes.items():
        arrays[name] = rng.normal(size=shape).astype(np.float32)
        arrays[name + '_mask'] = rng.uniform(size=shape[:-1]) > 0.3
    scene = SceneTensors(**arrays)
    msg = codecs.scene_tensors_to_msg(scene_to_data(scene, 'tok', 42))
    back = data_to_scene(
        codecs.msg_to_scene_tensors(deserialize(serialize(msg, codecs.SCENE_TENSORS), codecs.SCENE_TENSORS))
    )
    for key in ARRAY_KEYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(scene, key), err_msg=key)
        assert getattr(back, key).dtype == getattr(scene, key).dtype, key


def frame_msgs(t, x):
    ego = codecs.ego_state_to_msg(EgoState(t, x, 0.0, 0.0, vx=1.0))
    objs = codecs.tracked_objects_to_msg(
        TrackedObjects(
            ['a'], ['ta'], np.zeros(1, np.int8), np.array([[x, 3.0, 0.0]]), np.ones((1, 3)), np.zeros((1, 2))
        ),
        t,
    )
    lights = codecs.traffic_lights_to_msg({'5': TrafficLightStatus.RED}, t)
    return ego, objs, lights


def test_frame_assembler_rebuilds_the_planner_buffer():
    frames = FrameAssembler(window=22)
    route = codecs.RouteInfo('tok', 'type', 'log', ['1'], None, 10, time_us=2_000_000)
    ego, objs, lights = frame_msgs(0, 0.0)
    assert frames.add_ego(ego) is None and frames.planner_input() is None  # nothing before the route
    frames.reset(route)
    for k in range(21):  # 20 history frames + iteration 0, parts in mixed order
        ego, objs, lights = frame_msgs(k * 100_000, float(k))
        assert frames.add_lights(lights) is None and frames.add_ego(ego) is None
        assert frames.add_objects(objs) is not None
    first = frames.planner_input()
    assert first.iteration == 0 and len(first.ego_history) == 21 and first.time_us == 2_000_000
    assert first.traffic_lights == {'5': TrafficLightStatus.RED}
    for k in (21, 22):
        for m in frame_msgs(k * 100_000, float(k)):
            getattr(
                frames,
                {
                    'lilo_msgs/msg/EgoState': 'add_ego',
                    'lilo_msgs/msg/TrackedObjectArray': 'add_objects',
                    'lilo_msgs/msg/TrafficLightStateArray': 'add_lights',
                }[m.__msgtype__],
            )(m)
    later = frames.planner_input()
    assert later.iteration == 2 and len(later.ego_history) == 22
    assert [e.x for e in later.ego_history] == [float(k) for k in range(1, 23)]
    assert later.current_observation.pose[0, 0] == 22.0
    ego, objs, lights = frame_msgs(21 * 100_000, 99.0)  # a stale, repeated frame changes nothing
    frames.add_ego(ego), frames.add_lights(lights)
    assert frames.add_objects(objs) is None
    assert frames.planner_input().ego_history == later.ego_history and frames.iteration == 2
    frames.reset(route)
    assert frames.planner_input() is None and frames.iteration == -1


def add_frame(frames, t, x):
    ego, objs, lights = frame_msgs(t, x)
    frames.add_objects(objs), frames.add_ego(ego)
    return frames.add_lights(lights)


def test_frames_that_overtake_their_route_are_kept():
    # On ROS the history burst may arrive before the (latched) route of its scenario.
    frames = FrameAssembler(window=22)
    for k in range(3):
        assert add_frame(frames, 1_800_000 + k * 100_000, float(k)) is None
    frames.reset(codecs.RouteInfo('s1', 'type', 'log', ['1'], None, 2, time_us=2_000_000))
    first = frames.planner_input()
    assert first.iteration == 0 and [e.x for e in first.ego_history] == [0.0, 1.0, 2.0]
    assert add_frame(frames, 2_100_000, 3.0) is not None and frames.iteration == 1  # the last of 2 iterations
    # The next scenario's history arrives before its route, with earlier stamps (another log).
    for k in range(2):
        assert add_frame(frames, 500_000 + k * 100_000, 10.0 + k) is None
    assert frames.planner_input().iteration == 1  # still the finished scenario's view
    frames.reset(codecs.RouteInfo('s2', 'type', 'log2', ['1'], None, 5, time_us=700_000))
    assert frames.planner_input() is None  # history only, iteration 0 not here yet
    assert add_frame(frames, 700_000, 12.0) is not None
    second = frames.planner_input()
    assert second.iteration == 0 and [e.x for e in second.ego_history] == [10.0, 11.0, 12.0]


def test_perception_node_matches_offline_tensors_at_the_first_iteration(small_dataset):
    # At iteration 0 the simulated ego is still the logged one, so the node must give exactly the tensors
    # the offline feature extraction (encoder training) computes from the scenario.
    from lilo_bringup.graph_runner import build_graph, run_graph
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_perception.config import load_config
    from lilo_perception.perception_node import data_to_scene
    from lilo_perception.scene_tensors import ARRAY_KEYS, scenario_tensors

    graph = build_graph(
        small_dataset,
        'val14',
        per_type=1,
        types=['traversing_pickup_dropoff'],
        nodes=('perception',),
        max_iterations=2,
        overrides={'sim_bridge_node': {'trajectory_timeout_s': 0.01}},
    )
    got = []
    graph.tap(lambda topic, _t, msg, _s, _q: topic == topics.SCENE_TENSORS.name and got.append(msg))
    run_graph(graph)
    (ref,) = load_split(small_dataset, 'val14', types=['traversing_pickup_dropoff'], per_type=1)
    expected = scenario_tensors(load_scenario(ref, maps_root(small_dataset)), 0, load_config())
    scene = data_to_scene(codecs.msg_to_scene_tensors(got[0]))
    for key in ARRAY_KEYS:
        np.testing.assert_array_equal(getattr(scene, key), getattr(expected, key), err_msg=key)
