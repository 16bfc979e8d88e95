"""The viz node: /tf is the ego rear axle in the map frame, the scene markers are this tick's objects, ego
box, chosen trajectory and behavior text, and the map markers draw the lanes (route highlighted) once."""

import math

import numpy as np

from lilo_bringup.graph_runner import build_graph, run_graph
from lilo_common.messages import codecs
from lilo_common.runtime import topics


def test_viz_markers_and_tf_match_the_scene(small_dataset):
    graph = build_graph(
        small_dataset,
        'val14',
        per_type=1,
        types=['waiting_for_pedestrian_to_cross'],
        nodes=['planner', 'viz'],
        max_iterations=3,
    )
    seen = []
    graph.tap(lambda topic, _type, msg, _s, _q: seen.append((topic, msg)))
    run_graph(graph)
    by_topic = {}
    for topic, msg in seen:
        by_topic.setdefault(topic, []).append(msg)
    egos = {codecs.stamp_us(m): codecs.msg_to_ego_state(m) for m in by_topic[topics.EGO_STATE.name]}
    objects = {codecs.stamp_us(m): codecs.msg_to_tracked_objects(m) for m in by_topic[topics.TRACKED_OBJECTS.name]}
    trajectories = {codecs.stamp_us(m): codecs.msg_to_trajectory(m) for m in by_topic[topics.TRAJECTORY.name]}

    for tf in by_topic[topics.TF.name]:
        (transform,) = tf.transforms
        ego = egos[codecs.time_us_of(transform.header.stamp)]
        assert (transform.header.frame_id, transform.child_frame_id) == ('map', 'base_link')
        assert (transform.transform.translation.x, transform.transform.translation.y) == (ego.x, ego.y)
        q = transform.transform.rotation
        assert math.isclose(2 * math.atan2(q.z, q.w), ego.heading, abs_tol=1e-9)

    scenes = by_topic[topics.SCENE_MARKERS.name]
    assert len(scenes) == len(trajectories) == 3
    for scene in scenes:
        first, *markers = scene.markers
        assert first.action == 3  # DELETEALL: the previous tick's boxes go
        t = codecs.time_us_of(first.header.stamp)
        by_ns = {}
        for m in markers:
            by_ns.setdefault(m.ns, []).append(m)
        assert len(by_ns['agents']) == len(objects[t]) > 0
        np.testing.assert_allclose(
            sorted((m.pose.position.x, m.pose.position.y) for m in by_ns['agents']),
            sorted(map(tuple, objects[t].pose[:, :2])),
        )
        (ego_box,) = by_ns['ego']
        cx, cy, _ = egos[t].center()
        assert math.isclose(ego_box.pose.position.x, cx) and math.isclose(ego_box.pose.position.y, cy)
        (line,) = by_ns['trajectory']
        np.testing.assert_allclose([(p.x, p.y) for p in line.points], trajectories[t].states[:, :2])
        (text,) = by_ns['behavior']
        assert text.text.startswith('default (default)')

    (map_array,) = by_topic[topics.MAP_MARKERS.name]
    namespaces = [m.ns for m in map_array.markers[1:]]
    assert namespaces.count('route') > 0 and namespaces.count('lanes') > 0 and 'crosswalks' in namespaces
    assert all(len(m.points) >= 2 for m in map_array.markers[1:])
