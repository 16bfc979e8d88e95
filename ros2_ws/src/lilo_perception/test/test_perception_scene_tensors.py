"""Scene tensors on a small hand-made map: shapes, ego-frame invariance, masks, nearest-first ordering."""

import numpy as np
import pytest
import shapely

from lilo_common.errors import ConfigError
from lilo_common.geometry import normalize_angle, to_global
from lilo_common.state import AgentType, EgoState, TrackedObjects, TrafficLightStatus
from lilo_perception.config import PerceptionConfig, load_config
from lilo_perception.map_index import EdgeGeometry, MapIndex
from lilo_perception.scene_tensors import build_scene_tensors

T = 21


def _scene(transform=(0.0, 0.0, 0.0)):
    """A straight 3-lane road along +x, a left-turn connector, a crosswalk, and five moving agents.

    ``transform`` = (tx, ty, yaw) moves the whole scene rigidly (map, ego and agents).
    """
    tx, ty, yaw = transform

    def g(xy):
        return to_global(np.asarray(xy, float), (tx, ty, yaw))

    xs = np.linspace(-100, 60, 33)
    edges = [
        EdgeGeometry(f'lane{i}', g(np.stack([xs, np.full_like(xs, 3.5 * i)], 1)), 'rb0', False, ('conn',))
        for i in range(3)
    ]
    a = np.linspace(0, np.pi / 2, 20)
    edges.append(EdgeGeometry('conn', g(np.stack([60 + 20 * np.sin(a), 20 - 20 * np.cos(a)], 1)), 'rbc', True))
    edges.append(EdgeGeometry('far', g([[500.0, 500.0], [600.0, 500.0]]), 'rbx'))
    cw = shapely.Polygon(g([[20, -2], [24, -2], [24, 10], [20, 10]]))
    index = MapIndex.from_geometry(edges, [('cw0', cw)])

    ego_hist, obj_hist = [], []
    for t in range(T):
        time = t - (T - 1)
        ex, ey = 5.0 * time * 0.1, 0.0
        ((gx, gy),) = g([[ex, ey]])
        ego_hist.append(EgoState(t * 100000, gx, gy, yaw, vx=5.0, ax=0.3))
        local = np.array([[10 + 4.0 * time * 0.1, 0.0], [-8.0, 3.5], [30.0, 7.0], [22.0, 4.0], [60.0, -3.0]])
        headings = np.array([0.0, 0.1, np.pi, np.pi / 2, 0.02 * time]) + yaw
        vel_local = np.array([[4.0, 0.0], [0.0, 0.0], [-6.0, 0.0], [0.0, 1.2], [3.0, 0.5]])
        c, s = np.cos(yaw), np.sin(yaw)
        vel = np.stack([vel_local[:, 0] * c - vel_local[:, 1] * s, vel_local[:, 0] * s + vel_local[:, 1] * c], 1)
        tracks = ['veh_a', 'veh_b', 'veh_c', 'ped_a', 'cyc_a']
        types = np.array(
            [AgentType.VEHICLE, AgentType.VEHICLE, AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE],
            dtype=np.int8,
        )
        keep = np.arange(5) if t >= 15 else np.arange(4)  # the cyclist appears 0.5 s ago
        obj_hist.append(
            TrackedObjects(
                [f'b{t}_{i}' for i in keep],
                [tracks[i] for i in keep],
                types[keep],
                np.column_stack([g(local[keep]), headings[keep]]),
                np.tile([[4.5, 1.9, 1.6]], (len(keep), 1)),
                vel[keep],
            )
        )
    lights = {'conn': TrafficLightStatus.RED}
    return index, ego_hist, obj_hist, lights, ['rb0', 'rbc']


def _tensors(transform=(0.0, 0.0, 0.0), cfg=None):
    index, ego, objs, lights, route = _scene(transform)
    return build_scene_tensors(index, ego, objs, lights, route, cfg or load_config())


def test_shapes_follow_the_paper_defaults():
    st = _tensors()
    assert st.lanes.shape == (40, 50, 7) and st.lanes_mask.shape == (40, 50)
    assert st.crosswalks.shape == (5, 30, 3) and st.crosswalks_mask.shape == (5, 30)
    assert st.route_lanes.shape == (10, 50, 3) and st.route_lanes_mask.shape == (10, 50)
    assert st.agents.shape == (20, 21, 11) and st.agents_mask.shape == (20, 21)
    assert st.ego.shape == (21, 8)
    assert all(a.dtype == np.float32 for k, a in st.arrays().items() if not k.endswith('mask'))


def test_shapes_follow_the_config():
    cfg = PerceptionConfig(
        max_lanes=2,
        lane_points=7,
        max_agents=3,
        history_steps=5,
        max_crosswalks=1,
        crosswalk_points=8,
        max_route_lanes=1,
        route_lane_points=4,
    )
    index, ego, objs, lights, route = _scene()
    index = MapIndex(index_edges(index), [('cw', np.array([[0, 0], [1, 0], [1, 1]]))], 1.0, 8)
    st = build_scene_tensors(index, ego, objs, lights, route, cfg)
    assert st.lanes.shape == (2, 7, 7) and st.agents.shape == (3, 5, 11)
    assert st.crosswalks.shape == (1, 8, 3) and st.route_lanes.shape == (1, 4, 3)


def index_edges(index):
    return [
        EdgeGeometry(eid, index.xy[index.offsets[i] : index.offsets[i + 1]], index.roadblock_of[i])
        for i, eid in enumerate(index.edge_ids)
    ]


@pytest.mark.parametrize('transform', [(350.0, -1200.0, 2.3), (-40.0, 75.0, -np.pi + 0.05)])
def test_rigid_motion_of_the_scene_leaves_the_tensors_unchanged(transform):
    a, b = _tensors(), _tensors(transform)
    for key, value in a.arrays().items():
        other = b.arrays()[key]
        if not key.endswith('mask'):  # headings (channel 2) compare modulo 2 pi
            other = other.copy()
            other[..., 2] = value[..., 2] + normalize_angle(other[..., 2] - value[..., 2])
        np.testing.assert_allclose(other, value, atol=1e-3, err_msg=key)
    assert a.lane_ids == b.lane_ids and a.agent_tokens == b.agent_tokens


def test_ego_frame_values():
    st = _tensors()
    # ego at the origin now, heading 0, moving +x at 5 m/s: 2 s ago it was 10 m behind
    np.testing.assert_allclose(st.ego[-1, :3], 0.0, atol=1e-6)
    np.testing.assert_allclose(st.ego[0, :2], [-10.0, 0.0], atol=1e-6)
    # the ped crossing at (22, 4) heading +y, walking 1.2 m/s to the left
    row = st.agent_tokens.index('ped_a')
    np.testing.assert_allclose(st.agents[row, -1, :6], [22, 4, np.pi / 2, 0, 1.2, 0], atol=1e-5)
    np.testing.assert_array_equal(st.agents[row, -1, 8:], [0, 1, 0])
    # cyclist turning at 0.02 rad per 0.1 s -> 0.2 rad/s yaw rate
    row = st.agent_tokens.index('cyc_a')
    np.testing.assert_allclose(st.agents[row, -1, 5], 0.2, atol=1e-5)


def test_agents_nearest_first_and_masks():
    st = _tensors()
    assert st.agent_tokens == ['veh_b', 'veh_a', 'ped_a', 'veh_c', 'cyc_a']
    d = np.hypot(st.agents[:5, -1, 0], st.agents[:5, -1, 1])
    assert np.all(np.diff(d) >= 0)
    assert st.agents_mask[:4].all()
    row = st.agent_tokens.index('cyc_a')
    assert not st.agents_mask[row, :15].any() and st.agents_mask[row, 15:].all()
    assert not st.agents[row, :15].any()  # invalid steps are zero
    assert not st.agents_mask[5:].any() and not st.agents[5:].any()


def test_lanes_clipped_to_radius_nearest_first_with_lights():
    st = _tensors()
    assert st.lane_ids[:3] == ['lane0', 'lane1', 'lane2'] and 'far' not in st.lane_ids
    assert st.lanes_mask[:4].all() and not st.lanes_mask[4:].any()
    r = np.hypot(st.lanes[:4, :, 0], st.lanes[:4, :, 1])
    assert r.max() <= 80.0 + 1.0
    # lane0 (the ego lane) is clipped 80 m behind and ends 60 m ahead
    np.testing.assert_allclose(st.lanes[0, [0, -1], 0], [-80, 60], atol=1e-3)
    row = st.lane_ids.index('conn')
    assert st.lanes[row, :, 5].all() and not st.lanes[row, :, [3, 4, 6]].any()  # red
    assert not st.lanes[:3, :, 3:].any()  # no signal on lanes
    assert set(st.route_lane_ids) == {'lane0', 'lane1', 'lane2', 'conn'}
    assert st.crosswalk_ids == ['cw0'] and st.crosswalks_mask[0].all()
    assert not st.crosswalks_mask[1:].any()
    xs = st.crosswalks[0, :, 0]
    assert xs.min() == pytest.approx(20.0, abs=1e-4) and xs.max() == pytest.approx(24.0, abs=1e-4)


def test_config_rejects_bad_values(tmp_path):
    with pytest.raises(ConfigError, match='max_lanes'):
        PerceptionConfig(max_lanes=0)
    bad = tmp_path / 'p.yaml'
    bad.write_text('radius_m: 80\nmax_lanez: 3\n')
    with pytest.raises(ConfigError, match='max_lanez'):
        load_config(bad)


def test_motion_description_mentions_the_scene():
    from lilo_perception.motion_description import describe_scene

    text = describe_scene(_tensors(), load_config())
    assert 'Ego is driving at 5.0 m/s' in text and 'accelerating' in text
    assert 'Lead vehicle 10 m ahead in the ego lane' in text
    assert '1 pedestrian at a crosswalk: 22 m ahead (walking)' in text
    assert 'Traffic light on the route' in text and 'red' in text
    assert 'Route: turn left in about 71 m' in text


def test_terse_description_keeps_the_facts_in_far_fewer_words():
    from lilo_perception.motion_description import describe_scene, terse_description

    text = describe_scene(_tensors(), load_config())
    terse = terse_description(text)
    assert terse.startswith('Ego 5.0 m/s, accelerating. Lead vehicle 10 m, closing ')
    assert 'Pedestrian at crosswalk 22 m ahead (walking).' in terse and 'Light red' in terse
    assert terse.endswith('Turn left in 71 m.') and len(terse) < len(text) / 2
    assert terse_description('Something else entirely.') == 'Something else entirely.'


def test_generated_scenarios_through_the_map_api(small_dataset):
    """On real map API objects: route lanes are lanes of the route, rows nearest first, text for every type."""
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_perception.motion_description import describe_scene, terse_description
    from lilo_perception.scene_tensors import scenario_tensors

    cfg = load_config()
    refs = load_split(small_dataset, 'val14', per_type=1)
    for ref in refs[:6]:
        sc = load_scenario(ref, maps_root(small_dataset))
        for it in (0, sc.num_iterations - 1):
            st = scenario_tensors(sc, it, cfg)
            n = int(st.lanes_mask[:, 0].sum())
            assert n > 0 and st.lanes_mask[:n].all() and not st.lanes_mask[n:].any()
            d = np.hypot(st.lanes[:n, :, 0], st.lanes[:n, :, 1]).min(axis=1)
            assert np.all(np.diff(d) >= -0.6)  # nearest first (1 m cache vs 50 resampled points)
            assert np.hypot(st.lanes[:n, :, 0], st.lanes[:n, :, 1]).max() <= cfg.radius_m + 1e-3
            route = {str(e) for rb in sc.route_roadblock_ids for e in sc.map_api.roadblock_like(rb).edge_ids}
            assert st.route_lane_ids and set(st.route_lane_ids) <= route
            text = describe_scene(st, cfg)
            assert text.startswith('Ego is ')
            # every sentence has its terse form: none of the long phrasings survives
            terse = terse_description(text)
            assert not any(w in terse for w in ('km/h', 'm/s^2', 'in the ego lane', 'within 30 m', 'Route:'))
        with pytest.raises(IndexError, match='outside'):
            scenario_tensors(sc, sc.num_iterations, cfg)
