"""Prepared geometry of the planner: the polygon-set raster, box overlap, ego-area flags."""

import numpy as np
import shapely

from lilo_common.geometry import box_corners
from lilo_planner.pdm.kernels import first_hits, first_ttc_hits, overlaps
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


def test_planner_rasters_of_other_origins_share_the_outlines_and_equal_fresh_builds(monkeypatch):
    """A re-centred raster reuses each polygon's simplified outline (raster._OUTLINES) and is the raster a build
    with no outline kept gives, cell for cell: the outline does not depend on the origin."""
    from lilo_planner.pdm import raster as module

    polys = [
        shapely.Point(0, 0).buffer(10),
        shapely.box(5, -2, 60, 2),
        shapely.LineString([(0, 20), (50, 40)]).buffer(1.8),
    ]
    monkeypatch.setattr(module, '_OUTLINES', {})
    first = PolygonSetRaster(polys, (-20, -20, 70, 50), 0.2)
    kept = dict(module._OUTLINES)
    assert len(kept) == len(polys)
    shifted = PolygonSetRaster(polys, (-13.37, -21.01, 77.7, 48.9), 0.2)
    assert module._OUTLINES.keys() == kept.keys() and all(module._OUTLINES[k] is kept[k] for k in kept)
    for bounds, built in (((-20, -20, 70, 50), first), ((-13.37, -21.01, 77.7, 48.9), shifted)):
        module._OUTLINES.clear()
        fresh = PolygonSetRaster(polys, bounds, 0.2)
        assert np.array_equal(fresh.cells, built.cells) and np.array_equal(fresh.set_members, built.set_members)
    other = shapely.box(5, -2, 60, 2.5)  # an entry under its address that holds another polygon is not its outline
    module._OUTLINES[id(other), 0.05] = (polys[1], *kept[id(polys[1]), 0.05][1:])
    edges, bounds = module._outline(other, 0.05)
    assert bounds == other.bounds and module._OUTLINES[id(other), 0.05][0] is other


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
    hits = first_hits(ego, ego_reach, obj, obj_c, reach, map_idx, valid, active)
    assert hits.tolist() == [[7, 17]]  # fronts touch at x + 2 = 9 and 19 (closed intervals)
    map_idx[:] = 1  # the second box has moved to x = 40
    assert first_hits(ego, ego_reach, obj, obj_c, reach, map_idx, valid, active).tolist() == [[7, -1]]
    valid[0, :9] = False  # steps that may not count are skipped, not ignored
    active[0] = False
    assert first_hits(ego, ego_reach, obj, obj_c, reach, map_idx, valid, active).tolist() == [[-1, -1]]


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


def test_planner_ttc_kernel_finds_the_first_hits_of_the_projected_boxes_exactly():
    """first_ttc_hits builds the projected boxes itself; it must find what first_hits finds on the
    (P, T * K, 4, 2) array of projected boxes that it replaces, in dense random traffic."""
    rng = np.random.default_rng(3)
    P, T, N, M = 6, 41, 25, 21
    times = np.arange(0, 10, 3) * 0.1
    K = len(times)
    ego = box_corners(rng.uniform(0, 40, (P, T)), rng.uniform(-4, 4, (P, T)), rng.uniform(-0.3, 0.3, (P, T)), 5.2, 2.3)
    heading = rng.uniform(-0.3, 0.3, (P, T))
    speed = rng.uniform(0, 15, (P, T))
    vel = np.stack([np.cos(heading), np.sin(heading)], -1) * speed[..., None]
    obj = box_corners(rng.uniform(0, 60, (M, N)), rng.uniform(-6, 6, (M, N)), rng.uniform(-3, 3, (M, N)), 4.5, 2.0)
    obj_c = obj.mean(-2)
    reach = np.full(N, 0.5 * np.hypot(4.5, 2.0))
    ego_reach = 0.5 * float(np.hypot(5.2, 2.3))
    map_idx = np.minimum((np.arange(T)[:, None] + np.arange(0, 10, 3)[None]).ravel() // 2, M - 1).astype(np.int64)
    valid = speed >= 1.0
    active = rng.uniform(size=N) > 0.2
    proj = (ego[:, :, None] + (vel[:, :, None, :] * times[None, None, :, None])[:, :, :, None, :]).reshape(
        P, T * K, 4, 2
    )
    expected = first_hits(proj, ego_reach, obj, obj_c, reach, map_idx, np.repeat(valid, K, 1), active)
    got = first_ttc_hits(ego, vel, times, ego_reach, obj, obj_c, reach, map_idx, valid, active)
    assert (expected >= 0).sum() > 20  # the traffic is dense enough to hit
    assert np.array_equal(got, expected)


def _frenet_numpy(pts, s_grid, k, centers, corners):
    """The numpy projection that kernels.frenet_boxes replaced (the reference, operation for operation)."""
    M, N = centers.shape[:2]
    flat = centers.reshape(-1, 2)
    best_s = best_d = best_t = best_dist = None
    for kk in (k, np.maximum(k - 1, 0)):
        a, b = pts[kk, :2], pts[kk + 1, :2]
        ab = b - a
        seg = np.maximum(np.linalg.norm(ab, axis=1), 1e-9)
        t_hat = ab / seg[:, None]
        rel = flat - a
        along = np.sum(rel * t_hat, 1)
        lat = t_hat[:, 0] * rel[:, 1] - t_hat[:, 1] * rel[:, 0]
        dist = np.hypot(np.clip(along, 0.0, seg) - along, lat)
        s_here = s_grid[kk] + along
        if best_s is None:
            best_s, best_d, best_t, best_dist = s_here, lat, t_hat, dist
        else:
            better = dist < best_dist
            best_s = np.where(better, s_here, best_s)
            best_d = np.where(better, lat, best_d)
            best_t = np.where(better[:, None], t_hat, best_t)
            best_dist = np.where(better, dist, best_dist)
    tangent = best_t.reshape(M, N, 2)
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], -1)
    rel = corners - centers[:, :, None, :]
    d_c = best_d.reshape(M, N)[..., None] + np.einsum('mnkd,mnd->mnk', rel, normal)
    s_c = best_s.reshape(M, N)[..., None] + np.einsum('mnkd,mnd->mnk', rel, tangent)
    return best_s.reshape(M, N), d_c.min(-1), d_c.max(-1), s_c.min(-1), s_c.max(-1)


def test_planner_frenet_kernel_equals_the_numpy_projection_to_the_bit():
    from scipy.spatial import cKDTree

    from lilo_common.geometry import Polyline
    from lilo_planner.pdm.kernels import frenet_boxes

    rng = np.random.default_rng(5)
    theta = np.linspace(0.0, 2.5, 400)
    line = Polyline(np.column_stack([60.0 * np.sin(theta), 60.0 * (1.0 - np.cos(theta))]))
    s_grid = np.arange(0.0, line.length, 0.5)
    pts = np.ascontiguousarray(line.interpolate(s_grid)[:, :2])
    M, N = 41, 30
    base = line.interpolate(rng.uniform(0, line.length, N))
    centers = base[None, :, :2] + np.cumsum(rng.normal(0, 0.4, (M, N, 2)), 0) + rng.normal(0, 3.0, (1, N, 2))
    corners = box_corners(centers[..., 0], centers[..., 1], rng.uniform(-3, 3, (M, N)), 4.5, 2.0)
    _, k = cKDTree(pts).query(centers.reshape(-1, 2))
    k = np.clip(k, 0, len(s_grid) - 2).astype(np.int64)
    got = frenet_boxes(pts, s_grid, k, np.ascontiguousarray(centers), corners)
    for a, b in zip(got, _frenet_numpy(pts, s_grid, k, centers, corners), strict=True):
        assert np.array_equal(a, b)


def test_planner_nearest_sample_search_finds_what_a_kd_tree_finds():
    """nearest_points replaced the KD-tree of the Frenet projection: the same samples, near the line and far
    from it."""
    from scipy.spatial import cKDTree

    from lilo_common.geometry import Polyline
    from lilo_planner.pdm.kernels import nearest_points

    rng = np.random.default_rng(11)
    theta = np.linspace(0.0, 5.0, 300)  # a spiral-like curve that comes back near itself
    line = Polyline(np.column_stack([(40.0 + 5 * theta) * np.cos(theta), (40.0 + 5 * theta) * np.sin(theta)]))
    pts = np.ascontiguousarray(line.interpolate(np.arange(0.0, line.length, 0.5))[:, :2])
    queries = np.concatenate(
        [pts[rng.integers(0, len(pts), 500)] + rng.normal(0, 3.0, (500, 2)), rng.uniform(-150, 150, (500, 2))]
    )
    _, expected = cKDTree(pts).query(queries)
    assert np.array_equal(nearest_points(pts, queries), expected)


def test_planner_nearest_sample_search_skips_only_what_cannot_win():
    """The block-pruned search returns the plain scan's index (first on a tie): queries near and far, on the
    samples, halfway between two of them, and lines shorter than one block."""
    from lilo_planner.pdm.kernels import nearest_points

    rng = np.random.default_rng(12)
    for trial in range(40):
        theta = np.linspace(0.0, rng.uniform(0.5, 8.0), 200)
        radius = rng.uniform(5.0, 60.0)
        pts = np.column_stack([(radius + 3 * theta) * np.cos(theta), (radius + 3 * theta) * np.sin(theta)])
        pts = pts[: rng.integers(1, 6)] if trial % 8 == 0 else pts
        queries = np.concatenate(
            [
                pts[rng.integers(0, len(pts), 200)] + rng.normal(0, rng.uniform(0.01, 10.0), (200, 2)),
                rng.uniform(-150, 150, (100, 2)),
                pts,
                0.5 * (pts[:-1] + pts[1:]),
            ]
        )
        dx, dy = pts[None, :, 0] - queries[:, None, 0], pts[None, :, 1] - queries[:, None, 1]
        assert np.array_equal(nearest_points(np.ascontiguousarray(pts), queries), np.argmin(dx * dx + dy * dy, 1))


def test_planner_comfort_kernel_checks_what_within_bounds_checks_on_the_rounded_signals():
    """comfort_within rounds PDM's three filter products to 8 decimals and checks the six open intervals;
    it must agree with lilo_common.comfort.within_bounds on the separately rounded signals, also for
    values on a bound and one rounding step inside it."""
    from lilo_common.comfort import DEVKIT_BOUNDS, SIGNALS, within_bounds
    from lilo_planner.pdm.kernels import comfort_within

    rng = np.random.default_rng(2)
    P, T = 15, 41
    bounds = np.array([DEVKIT_BOUNDS.interval(name) for name in SIGNALS])
    for _ in range(200):
        accel, jerks, yaw = (
            rng.normal(0, 2.0, (2 * P, T)),
            rng.normal(0, 3.0, (2 * P, T)),
            rng.normal(0, 0.6, (P, 2 * T)),
        )
        for block, (k0, rows) in ((accel, (0, True)), (jerks, (2, True)), (yaw, (4, False))):
            for _ in range(3):  # put some values exactly on a bound, or just inside it before rounding
                i, j, side = rng.integers(block.shape[0]), rng.integers(block.shape[1]), rng.integers(2)
                k = k0 + ((i >= P) if rows else (j >= T))
                block[i, j] = bounds[k, side] + rng.choice([0.0, 4e-9, -4e-9, 6e-9, -6e-9])
        signals = {
            'lon_accel': accel[:P],
            'lat_accel': accel[P:],
            'jerk': jerks[:P],
            'lon_jerk': jerks[P:],
            'yaw_rate': yaw[:, :T],
            'yaw_accel': yaw[:, T:],
        }
        ok = within_bounds({k: np.round(v, 8) for k, v in signals.items()}, DEVKIT_BOUNDS)
        expected = np.logical_and.reduce([ok[name] for name in SIGNALS])
        assert np.array_equal(comfort_within(accel, jerks, yaw, bounds), expected)


def test_planner_object_selection_kernel_picks_what_the_numpy_selection_picked():
    """select_capped against the stable sorts, per-class caps and concatenation it replaced: many objects
    per class (caps reached), distances with exact ties across classes, objects outside the radius."""
    from lilo_planner.pdm.kernels import select_capped

    def numpy_selection(dist, ok, types, caps):
        idx = np.nonzero(ok)[0]
        idx = idx[np.argsort(dist[idx], kind='stable')]
        t = types[idx]
        chosen = [idx[t == c][: caps[c]] for c in range(3)] + [idx[t > 2][: caps[3]]]
        out = np.concatenate(chosen)
        return out[np.argsort(dist[out], kind='stable')]

    rng = np.random.default_rng(5)
    caps = np.array([50, 25, 10, 50])
    for n in (0, 1, 7, 60, 300):
        types = rng.integers(0, 8, n).astype(np.int8)
        dist = np.round(rng.uniform(0.0, 70.0, n), 0 if n > 50 else 3)  # integer distances tie often
        ok = (dist <= 50.0) & (rng.uniform(size=n) > 0.1)
        assert np.array_equal(select_capped(dist, ok, types, caps), numpy_selection(dist, ok, types, caps))
