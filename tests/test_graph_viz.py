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
    agent_ids = []
    for scene in scenes:
        clears = [m for m in scene.markers if m.action == 3]
        markers = [m for m in scene.markers if m.action != 3]
        # DELETEALL in each namespace that holds markers (RViz2 and Foxglove clear only the one named), first
        assert scene.markers[: len(clears)] == clears and {m.ns for m in clears} == {m.ns for m in markers}
        t = codecs.time_us_of(clears[0].header.stamp)
        by_ns = {}
        for m in markers:
            by_ns.setdefault(m.ns, []).append(m)
        assert len(by_ns['agents']) == len(objects[t]) > 0
        agent_ids.append(dict(zip(objects[t].track_tokens, (m.id for m in by_ns['agents']))))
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
    # an agent keeps its marker id from tick to tick (ids from track ids, not list positions), no two share one
    ids = {}
    for tick in agent_ids:
        assert len(set(tick.values())) == len(tick)
        for track, mid in tick.items():
            assert ids.setdefault(track, mid) == mid, track
    assert len(ids) > 1

    (map_array,) = by_topic[topics.MAP_MARKERS.name]
    drawn = [m for m in map_array.markers if m.action != 3]
    cleared = [m.ns for m in map_array.markers if m.action == 3]
    namespaces = [m.ns for m in drawn]
    assert namespaces.count('route') > 0 and namespaces.count('lanes') > 0 and 'crosswalks' in namespaces
    assert sorted(cleared) == sorted(set(namespaces)) and all(len(m.points) >= 2 for m in drawn)


def test_an_agent_marker_id_follows_its_track_not_its_place_in_the_frame(small_dataset):
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_common.visualization import scene_markers

    (ref,) = load_split(small_dataset, 'val14', types=['near_multiple_vehicles'])
    scenario = load_scenario(ref, maps_root(small_dataset))
    objects = scenario.objects_at(0)
    assert len(objects) > 2
    shuffled = objects.select(np.arange(len(objects))[::-1])

    def ids(objs):
        markers = scene_markers(scenario.ego_states[0], objs, None, '').markers
        agents = [m for m in markers if m.ns == 'agents' and m.action != 3]
        return dict(zip(objs.track_tokens, (m.id for m in agents)))

    assert ids(shuffled) == ids(objects) and len(set(ids(objects).values())) == len(objects)
