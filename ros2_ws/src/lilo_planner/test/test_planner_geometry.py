"""Prepared geometry of the planner: the polygon-set raster, box overlap, ego-area flags."""

import numpy as np
import shapely

from lilo_common.geometry import box_corners
from lilo_planner.pdm.kernels import first_hits, overlaps
from lilo_planner.pdm.raster import PolygonSetRaster
from lilo_planner.pdm.scoring import DrivableAreaIndex, PDMScorer


def test_planner_raster_matches_shapely_away_from_boundaries():
    polys = [
        shapely.Point(0, 0).buffer(10),
        shapely.box(5, -2, 60, 2),
        shapely.Point(30, 0).buffer(5).difference(shapely.Point(30, 0).buffer(2)),
        shapely.LineString([(0, 20), (50, 40)]).buffer(1.8),
    ]
    raster = PolygonSetRaster(polys, (-20, -20, 70, 50), 0.2)
    pts = np.random.default_rng(0).uniform([-20, -20], [70, 50], (5000, 2))
    ids = raster.lookup(pts)
    got = np.zeros((len(pts), len(polys)), dtype=bool)
    for k in range(ids.shape[1]):
        m = ids[:, k] >= 0
        got[np.nonzero(m)[0], ids[m, k]] = True
    ref = np.stack([shapely.contains_xy(p, pts[:, 0], pts[:, 1]) for p in polys], 1)
    boundary = np.min([shapely.distance(p.boundary, shapely.points(pts)) for p in polys], axis=0)
    far = boundary > 0.15  # half a cell diagonal
    assert far.sum() > 4500
    assert np.array_equal(got[far], ref[far])
    assert raster.max_overlap == 2  # disc and box, box and ring overlap
    assert np.all(raster.lookup(np.array([[500.0, 500.0]])) == -1)


def test_planner_boxes_overlap_matches_shapely():
    rng = np.random.default_rng(1)
    a = box_corners(*rng.uniform(-5, 5, (2, 400)), rng.uniform(-3, 3, 400), 4.5, 2.0)
    b = box_corners(*rng.uniform(-5, 5, (2, 400)), rng.uniform(-3, 3, 400), 3.0, 1.0)
    ref = shapely.intersects(shapely.polygons(a), shapely.polygons(b))
    assert np.array_equal(overlaps(a, b), ref)
    assert 50 < ref.sum() < 350


def test_planner_first_hits_kernel():
    # one ego driving east at 1 m per step; a box at x = 10 (map 0) and one at x = 20 moving away (map 1)
    T = 20
    cx = np.arange(T, dtype=float)
    ego = box_corners(cx, np.zeros(T), 0.0, 4.0, 2.0)[None]  # (1, T, 4, 2)
    obj_c = np.array([[[10.0, 0.0], [20.0, 0.0]], [[10.0, 0.0], [40.0, 0.0]]])  # (M=2, N=2, 2)
    obj = box_corners(obj_c[..., 0], obj_c[..., 1], 0.0, 2.0, 2.0)
    reach = np.full(2, np.hypot(1.0, 1.0))
    map_idx = np.zeros(T, dtype=np.int64)
    valid = np.ones((1, T), dtype=bool)
    active = np.ones(2, dtype=bool)
    ego_reach = float(np.hypot(2.0, 1.0))
    hits = first_hits(ego, ego.mean(-2), ego_reach, obj, obj_c, reach, map_idx, valid, active)
    assert hits.tolist() == [[7, 17]]  # fronts touch at x + 2 = 9 and 19 (closed intervals)
    map_idx[:] = 1  # the second box has moved to x = 40
    assert first_hits(ego, ego.mean(-2), ego_reach, obj, obj_c, reach, map_idx, valid, active).tolist() == [[7, -1]]
    valid[0, :9] = False  # steps that may not count are skipped, not ignored
    active[0] = False
    assert first_hits(ego, ego.mean(-2), ego_reach, obj, obj_c, reach, map_idx, valid, active).tolist() == [[-1, -1]]


def test_planner_ego_area_flags(kit, straight_api):
    lanes = list(straight_api.lanes.values()) + list(straight_api.lane_connectors.values())
    area = DrivableAreaIndex(
        [e.polygon for e in lanes], [e.id for e in lanes], {kit.lane(0, 0)}, [], (-10, -10, 250, 10)
    )
    # in the left lane; straddling both lanes; half off the road; in the right (off-route) lane
    centers = np.array([[20.0, 1.75], [20.0, 0.3], [20.0, 3.2], [20.0, -1.75]])
    corners = box_corners(centers[:, 0], centers[:, 1], 0.0, 5.176, 2.297)
    multiple, off_road, oncoming = area.ego_areas(corners, centers)
    assert list(multiple) == [False, True, False, False]
    assert list(off_road) == [False, False, True, False]
    assert list(oncoming) == [False, False, False, True]


def test_planner_driving_direction_runs():
    centers = np.zeros((3, 41, 2))
    centers[..., 0] = np.arange(41) * 0.5  # 20 m in 4 s
    oncoming = np.zeros((3, 41), dtype=bool)
    oncoming[1, 10:13] = True  # 1.5 m against the traffic: fine
    oncoming[2, 5:20] = True  # 7 m: violation
    assert list(PDMScorer._driving_direction(centers, oncoming)) == [1.0, 1.0, 0.0]
    oncoming[1, 10:20] = True  # 5 m: half
    assert PDMScorer._driving_direction(centers, oncoming)[1] == 0.5
