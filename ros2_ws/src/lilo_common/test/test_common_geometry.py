"""Polyline projection: arc length and signed lateral offset of the closest path point."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from lilo_common.geometry import Polyline, normalize_angle, unwrap_angles


def test_projection_matches_shapely_on_random_paths():
    rng = np.random.default_rng(3)
    for _ in range(50):
        xy = np.cumsum(rng.normal(size=(rng.integers(2, 60), 2)) * 3.0, axis=0)
        line = Polyline(xy)
        ring = shapely.LineString(line.xy)
        points = line.xy[rng.integers(0, len(line.xy), 12)] + rng.normal(size=(12, 2)) * 4.0
        s, lateral = line.project(points)
        for p, s_p, d_p in zip(points, s, lateral, strict=True):
            closest = line.interpolate(s_p)[:2]
            assert np.hypot(*(p - closest)) == pytest.approx(abs(d_p), abs=1e-9)
            assert abs(d_p) == pytest.approx(ring.distance(shapely.Point(p)), abs=1e-9)


def test_lateral_offset_is_positive_on_the_left():
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]))
    s, lateral = line.project(np.array([[5.0, 2.0], [15.0, -3.0], [-4.0, 0.0], [25.0, 1.0]]))
    np.testing.assert_allclose(s, [5.0, 15.0, 0.0, 20.0])
    np.testing.assert_allclose(lateral, [2.0, -3.0, 0.0, 5.0990195135927845])


def test_a_vertex_projects_on_itself_and_a_single_point_has_no_segment():
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    s, lateral = line.project(np.array([[10.0, 0.0]]))
    assert (s[0], lateral[0]) == (10.0, 0.0)
    assert line.project(np.zeros((0, 2)))[0].shape == (0,)
    with pytest.raises(ValueError):
        Polyline(np.array([[1.0, 2.0]])).project(np.zeros((1, 2)))


def test_unwrap_angles_is_numpys_unwrap_along_the_last_axis():
    rng = np.random.default_rng(8)
    for shape in [(2,), (41,), (15, 41), (3, 4, 9)]:
        for scale in (0.1, 2.0, 6.0):
            a = np.cumsum(rng.normal(0.0, scale, shape), axis=-1)
            assert np.array_equal(unwrap_angles(a), np.unwrap(a, axis=-1))
    exact = np.array([0.0, np.pi, 0.0, -np.pi, 2 * np.pi, 4 * np.pi, np.nan, 1.0])  # jumps of exactly pi, a NaN
    np.testing.assert_array_equal(unwrap_angles(exact), np.unwrap(exact))
    assert unwrap_angles(np.zeros((3, 0))).shape == (3, 0)


def _project_full_scan(points, xy, s_cum):
    """Polyline.project as the (points × segments) numpy it was: every segment, the first smallest one."""
    a, ab = xy[:-1], np.diff(xy, axis=0)
    denom = np.maximum((ab * ab).sum(-1), 1e-12)
    ap = points[:, None] - a[None]
    t = np.clip((ap[..., 0] * ab[:, 0] + ap[..., 1] * ab[:, 1]) / denom, 0.0, 1.0)
    dx = points[:, None, 0] - (a[:, 0] + t * ab[:, 0])
    dy = points[:, None, 1] - (a[:, 1] + t * ab[:, 1])
    d2 = dx * dx + dy * dy
    bi = np.argmin(d2, 1)
    k = np.arange(len(points))
    cross = ab[bi, 0] * ap[k, bi, 1] - ab[bi, 1] * ap[k, bi, 0]
    return s_cum[bi] + t[k, bi] * np.sqrt(denom[bi]), np.sign(cross) * np.sqrt(d2[k, bi])


def test_projection_skips_only_segments_that_cannot_be_nearest():
    """The block-pruned projection finds the full scan's segment (the first of equal distances): curves
    that come back near themselves, integer vertices (exact ties), a zero-length segment, points on the
    vertices, halfway along the segments and far away."""
    from lilo_common.geometry import _project

    rng = np.random.default_rng(4)
    for trial in range(60):
        n = int(rng.choice([2, 5, 17, 40, 300]))
        theta = np.linspace(0.0, rng.uniform(0.1, 9.0), n)
        xy = np.column_stack([(10 + 4 * theta) * np.cos(theta), (10 + 4 * theta) * np.sin(theta)])
        xy = np.round(xy) if trial % 3 == 0 else xy
        if trial % 4 == 0 and n > 2:
            xy[n // 2] = xy[n // 2 - 1]
        near = xy[rng.integers(0, n, 40)] + rng.normal(0, rng.uniform(0.01, 20.0), (40, 2))
        points = np.concatenate([near, rng.uniform(-100, 100, (20, 2)), xy, 0.5 * (xy[1:] + xy[:-1])])
        s_cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        for got, expected in zip(_project(points, xy, s_cum), _project_full_scan(points, xy, s_cum), strict=True):
            assert np.array_equal(got, expected)


def test_normalize_angle_is_numpys_modulo_to_the_bit():
    """The compiled wrap of float64 arrays gives numpy's (a + π) % 2π − π, ±π, ±0, multiples of 2π, the
    neighbours of each, infinities and NaN included; other inputs take numpy's path."""
    rng = np.random.default_rng(3)
    special = np.array([np.pi, -np.pi, 0.0, -0.0, 2 * np.pi, -3 * np.pi, 1e300, -1e-300, np.inf, -np.inf, np.nan])
    a = np.concatenate([rng.uniform(-50, 50, 5000), special])
    a = np.concatenate([a, np.nextafter(a, np.inf), np.nextafter(a, -np.inf)]).reshape(3, -1)[:, ::2]
    with np.errstate(invalid='ignore'):
        expected = (a + np.pi) % (2.0 * np.pi) - np.pi
    got = normalize_angle(a)
    assert got.shape == a.shape and np.array_equal(got.view(np.int64), expected.view(np.int64))
    assert normalize_angle(3 * np.pi) == pytest.approx(-np.pi) and normalize_angle([7, 1]).dtype == np.float64


def test_wrap_angle_is_the_modulo_to_the_bit_around_every_branch():
    """wrap_angle skips fmod where a + π lies in (−2π, 4π): around the branch limits (a + π at 0, 2π, 4π,
    −2π, up to 100 ulps either side), multiples of π, tiny, huge, infinite and NaN angles it gives the
    modulo's bits."""
    import numba

    from lilo_common.geometry import wrap_angle

    @numba.njit
    def wrapped(a):
        out = np.empty_like(a)
        for i in range(a.shape[0]):
            out[i] = wrap_angle(a[i])
        return out

    limits = np.array([0.0, 2 * np.pi, 4 * np.pi, -2 * np.pi]) - np.pi
    special = np.array([k * np.pi for k in range(-7, 8)] + [0.0, -0.0, 1e-300, 1e300, -1e300, np.inf, np.nan])
    values = [np.random.default_rng(6).uniform(-20.0, 20.0, 20000)]
    for start in (limits, special):
        up, down = start.copy(), start.copy()
        for _ in range(100):
            up, down = np.nextafter(up, np.inf), np.nextafter(down, -np.inf)
            values += [up, down]
    a = np.concatenate(values + [limits, special])
    with np.errstate(invalid='ignore'):
        expected = (a + np.pi) % (2.0 * np.pi) - np.pi
    assert np.array_equal(wrapped(a).view(np.int64), expected.view(np.int64))


def test_a_piece_is_the_polyline_of_its_points():
    rng = np.random.default_rng(9)
    line = Polyline(np.cumsum(rng.normal(size=(80, 2)), axis=0))
    for i0, i1 in ((0, 80), (10, 30), (78, 80), (5, 6)):
        piece, direct = line.piece(i0, i1), Polyline(line.xy[i0:i1])
        for attr in ('xy', 's', 'heading'):
            assert np.array_equal(getattr(piece, attr), getattr(direct, attr))
        assert piece.length == direct.length
        points = rng.normal(size=(7, 2)) * 5 + line.xy[i0]
        if i1 - i0 > 1:
            for a, b in zip(piece.project(points), direct.project(points), strict=True):
                assert np.array_equal(a, b)
