"""lilo_msgs in the rosbags typestore, and the codecs between core types and messages (exact round trips)."""

import numpy as np
import pytest

from lilo_common.errors import ConfigError, DataError
from lilo_common.messages import codecs
from lilo_common.messages.interfaces import interface_files
from lilo_common.messages.typestore import definitions_to_types, deserialize, make, serialize, typestore
from lilo_common.planning import Trajectory
from lilo_common.state import EgoState, TrackedObjects, TrafficLightStatus


def roundtrip(msg, typename):
    return deserialize(serialize(msg, typename), typename)


def test_every_interface_file_is_registered_with_a_hash():
    store = typestore()
    files = interface_files()
    assert 'lilo_msgs/msg/TrackedObjectArray' in files and 'lilo_msgs/srv/AddExperience' in files
    for name in files:
        parts = [name] if '/msg/' in name else [name + '_Request', name + '_Response']
        for part in parts:
            assert part in store.types
            assert store.hash_rihs01(part).startswith('RIHS01_')
    # std_srvs/Trigger is not in rosbags' Jazzy store; ours carries its two messages.
    assert [f for f, _ in store.fielddefs['std_srvs/srv/Trigger_Response'][1]] == ['success', 'message']


def test_common_interface_hash_matches_the_reference():
    # ros2-jazzy.md section 4: std_msgs/String's RIHS01 hash as rosbags and ros2_pyterfaces compute it.
    assert (
        typestore().hash_rihs01('std_msgs/msg/String')
        == 'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18'
    )


def test_bad_service_definition_is_refused_with_its_name():
    with pytest.raises(ConfigError, match='lilo_msgs/srv/Broken'):
        definitions_to_types({'lilo_msgs/srv/Broken': 'int32 a\n'})
    with pytest.raises(ConfigError, match='no field'):
        make('lilo_msgs/msg/EgoState', speed=1.0)


def test_ego_state_round_trip_is_exact():
    state = EgoState(1_600_000_000_123_456, 1.0 / 3.0, -2.5e5, 3.0, 4.25, 0.1, -0.7, 0.05, 0.2, 0.01, 0.33, -0.4)
    back = codecs.msg_to_ego_state(roundtrip(codecs.ego_state_to_msg(state), codecs.EGO_STATE))
    assert back == state
    odom = roundtrip(codecs.ego_state_to_odometry(state), codecs.ODOMETRY)
    q = odom.pose.pose.orientation
    assert 2 * np.arctan2(q.z, q.w) == pytest.approx(state.heading)
    assert odom.twist.twist.linear.x == state.vx and odom.header.frame_id == 'map'


def test_tracked_objects_and_lights_round_trip_exactly():
    rng = np.random.default_rng(0)
    objs = TrackedObjects(
        ['a1', 'b2', 'c3'],
        ['ta', 'tb', 'tc'],
        np.array([0, 1, 4], dtype=np.int8),
        rng.normal(size=(3, 3)),
        rng.uniform(1, 5, size=(3, 3)),
        rng.normal(size=(3, 2)),
    )
    back = codecs.msg_to_tracked_objects(roundtrip(codecs.tracked_objects_to_msg(objs, 7), codecs.TRACKED_OBJECTS))
    assert back.tokens == objs.tokens and back.track_tokens == objs.track_tokens
    for attr in ('types', 'pose', 'size', 'velocity'):
        np.testing.assert_array_equal(getattr(back, attr), getattr(objs, attr))
    empty = codecs.msg_to_tracked_objects(
        roundtrip(codecs.tracked_objects_to_msg(TrackedObjects(), 1), codecs.TRACKED_OBJECTS)
    )
    assert len(empty) == 0 and empty.pose.shape == (0, 3)
    lights = {'101': TrafficLightStatus.RED, '7': TrafficLightStatus.GREEN}
    msg = roundtrip(codecs.traffic_lights_to_msg(lights, 9), codecs.TRAFFIC_LIGHTS)
    assert codecs.msg_to_traffic_lights(msg) == lights and codecs.stamp_us(msg) == 9


def test_trajectory_route_and_result_round_trip():
    t = 1_000_000 + np.arange(81, dtype=np.int64) * 100_000
    states = np.random.default_rng(1).normal(size=(81, 11))
    back = codecs.msg_to_trajectory(
        roundtrip(codecs.trajectory_to_msg(Trajectory(t, states), int(t[0]), 'pdm'), codecs.TRAJECTORY)
    )
    np.testing.assert_array_equal(back.time_us, t)
    np.testing.assert_array_equal(back.states, states)
    route = codecs.RouteInfo('tok', 'starting_left_turn', 'log', ['1', '22'], (1.5, -2.0, 0.25), 150, 42)
    assert codecs.msg_to_route(roundtrip(codecs.route_to_msg(route), codecs.ROUTE)) == route
    no_goal = codecs.RouteInfo('tok', 't', 'log', [], None, 3, 5)
    assert codecs.msg_to_route(roundtrip(codecs.route_to_msg(no_goal), codecs.ROUTE)).mission_goal is None
    result = codecs.ScenarioResultData('tok', 'type', 'log', 'pdm_closed', 87.5, {'progress': 0.9, 'comfort': 1.0}, 150)
    assert (
        codecs.msg_to_scenario_result(roundtrip(codecs.scenario_result_to_msg(result), codecs.SCENARIO_RESULT))
        == result
    )


def test_scene_tensors_embedding_and_behavior_round_trip():
    rng = np.random.default_rng(2)
    data = codecs.SceneTensorsData(
        'tok',
        5,
        {'lanes': rng.normal(size=(4, 3, 7)).astype(np.float32), 'ego': rng.normal(size=(21, 8)).astype(np.float32)},
        {'lanes': rng.uniform(size=(4, 3)) > 0.5},
    )
    back = codecs.msg_to_scene_tensors(roundtrip(codecs.scene_tensors_to_msg(data), codecs.SCENE_TENSORS))
    np.testing.assert_array_equal(back.tensors['lanes'], data.tensors['lanes'])
    np.testing.assert_array_equal(back.masks['lanes'], data.masks['lanes'])
    assert 'ego' not in back.masks and back.tensors['ego'].shape == (21, 8)
    with pytest.raises(DataError, match='no tensor'):
        codecs.scene_tensors_to_msg(codecs.SceneTensorsData('t', 0, {}, {'x': np.ones(2)}))
    bad = codecs.scene_tensors_to_msg(data)
    bad.tensors[0].shape = np.array([5, 3, 7], dtype=np.uint32)
    with pytest.raises(DataError, match="'lanes'"):
        codecs.msg_to_scene_tensors(bad)

    emb = codecs.EmbeddingData(
        'tok', 5, rng.normal(size=16).astype(np.float32), ['a', 'b'], np.array([0.25, 0.75], dtype=np.float32), 'abc'
    )
    e2 = codecs.msg_to_embedding(roundtrip(codecs.embedding_to_msg(emb), codecs.SCENE_EMBEDDING))
    np.testing.assert_array_equal(e2.embedding, emb.embedding)
    assert e2.class_names == ['a', 'b'] and e2.checkpoint_hash == 'abc'

    cmd = codecs.BehaviorCommandData(
        'cautious', 'deadbeef', {'min_gap': 2.0, 'lateral_offsets': [-1.0, 1.0]}, 'reasoner', 'pedestrians ahead', 11
    )
    assert (
        codecs.msg_to_behavior_command(roundtrip(codecs.behavior_command_to_msg(cmd), codecs.BEHAVIOR_COMMAND)) == cmd
    )
    broken = codecs.behavior_command_to_msg(cmd)
    broken.parameters_json = '{not json'
    with pytest.raises(DataError, match='cautious'):
        codecs.msg_to_behavior_command(broken)


def test_proposal_markers_serialize():
    paths = np.random.default_rng(3).normal(size=(3, 5, 2))
    msg = roundtrip(codecs.proposals_to_markers(paths, np.array([0.1, 0.9, 0.5]), 10, chosen=1), codecs.MARKER_ARRAY)
    assert msg.markers[0].action == 3 and len(msg.markers) == 4
    assert len(msg.markers[2].points) == 2 and msg.markers[2].scale.x > msg.markers[1].scale.x


def test_lilo_msgs_depends_on_every_package_its_files_use():
    # rosidl on a ROS machine fails when a field uses a package CMakeLists/package.xml do not name.
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'lilo_msgs'
    used = set()
    for path in list((root / 'msg').glob('*.msg')) + list((root / 'srv').glob('*.srv')):
        for line in path.read_text().splitlines():
            field = line.split('#')[0].split()
            if len(field) >= 2 and '/' in field[0]:
                used.add(field[0].split('/')[0])
    cmake = (root / 'CMakeLists.txt').read_text()
    declared = set(re.search(r'DEPENDENCIES ([\w ]+)', cmake).group(1).split())
    package_xml = (root / 'package.xml').read_text()
    assert used <= declared, used - declared
    assert all(f'<depend>{pkg}</depend>' in package_xml and f'find_package({pkg} REQUIRED)' in cmake for pkg in used)
    assert '<member_of_group>rosidl_interface_packages</member_of_group>' in package_xml


def test_interfaces_avoid_deprecated_types_and_every_file_is_built():
    import re
    from pathlib import Path

    from lilo_common.messages.typestore import typestore

    root = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'lilo_msgs'
    files = sorted((root / 'msg').glob('*.msg')) + sorted((root / 'srv').glob('*.srv'))
    # common_interfaces: "Deprecated as of Foxy and will potentially be removed in any following release"
    assert not [
        f.name for f in files if any(line.startswith('geometry_msgs/Pose2D') for line in f.read_text().splitlines())
    ]
    store = typestore()
    for f in files:
        name = f'lilo_msgs/{f.parent.name}/{f.stem}'
        assert (name + '_Request' if f.suffix == '.srv' else name) in store.types, name
    # the glob that lists them for rosidl is re-evaluated at build time, so a new file is never missed
    cmake = (root / 'CMakeLists.txt').read_text()
    globs = re.findall(r'file\(GLOB \w+( CONFIGURE_DEPENDS)?', cmake)
    assert globs == [' CONFIGURE_DEPENDS'] * 2
    pose = store.types['lilo_msgs/msg/TrackedObject'].__dataclass_fields__['pose'].type
    assert 'PlanarPose' in str(pose)
