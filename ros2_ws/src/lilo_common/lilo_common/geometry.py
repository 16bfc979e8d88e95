"""The project's one set of planar geometry helpers (angles, frames, oriented boxes, polylines).

Everything is vectorised over leading dimensions. Box corners follow nuPlan's ``OrientedBox.all_corners``
order — front-left, rear-left, rear-right, front-right — so corners 0 and 3 form the front bumper and the
ring is counter-clockwise.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import shapely

FRONT_LEFT, REAR_LEFT, REAR_RIGHT, FRONT_RIGHT = range(4)


def normalize_angle(angle):
    """Wrap angles to [-pi, pi): (a + π) mod 2π − π. Float64 arrays go through one compiled pass (numba's
    float modulo is numpy's: fmod, then the divisor added when the signs differ), the same values without
    numpy's three ufunc calls and two temporaries (the planner wraps 600 proposal headings a step)."""
    a = np.asarray(angle)
    if a.ndim and a.dtype == np.float64:
        return _normalize(a.reshape(-1)).reshape(a.shape)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@numba.njit(cache=True)
def _normalize(a):
    out = np.empty_like(a)
    for i in range(a.shape[0]):
        out[i] = wrap_angle(a[i])
    return out


@numba.njit(cache=True)
def wrap_angle(a):
    """(a + π) mod 2π − π of one float in compiled code, to the bit what numpy's and Python's modulo give
    (fmod, then the divisor added when the signs differ), without the fmod call (a slow exact loop in libm,
    a quarter of the controller's rollout) where x = a + π lies in (−2π, 4π), as nearly every angle does:
    there the remainder is x, x − 2π (exact by Sterbenz's lemma, as fmod's) or x + 2π (fmod's x plus the
    divisor). The tracker, the bicycle model and the unwraps all wrap through it."""
    period = 2.0 * math.pi
    x = a + math.pi
    if 0.0 <= x < period:
        m = x
    elif period <= x < 2.0 * period:
        m = x - period
    elif -period < x < 0.0:
        m = x + period
    else:
        m = x % period
    return m - math.pi


def unwrap_angles(angles) -> np.ndarray:
    """``np.unwrap`` along the last axis (period 2π, jumps of π or more corrected), compiled: the same
    arithmetic (the difference brought into [-π, π) by the modulo, +π for a jump of exactly +π, corrections
    summed in order), so the same values, without numpy's dozen temporaries (the controller unwraps its
    reference twice every tick)."""
    a = np.asarray(angles, dtype=float)
    if a.ndim == 0 or a.shape[-1] == 0:
        return a.copy()
    return _unwrap(np.ascontiguousarray(a).reshape(-1, a.shape[-1])).reshape(a.shape)


@numba.njit(cache=True)
def _unwrap(p):
    out = np.empty_like(p)
    low = -math.pi
    for r in range(p.shape[0]):
        out[r, 0] = p[r, 0]
        correction = 0.0
        for t in range(1, p.shape[1]):
            dd = p[r, t] - p[r, t - 1]
            ddmod = wrap_angle(dd)  # (dd − low) % 2π + low
            if ddmod == low and dd > 0:
                ddmod = math.pi
            if not abs(dd) < math.pi:  # (a NaN propagates, as in numpy)
                correction += ddmod - dd
            out[r, t] = p[r, t] + correction
    return out


def to_local(points, origin):
    """Express global (..., 2) points in the frame of ``origin`` = (x, y, heading)."""
    ox, oy, oh = origin
    c, s = np.cos(oh), np.sin(oh)
    d = np.asarray(points, dtype=float) - np.array([ox, oy])
    return np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c], -1)


def to_global(points, origin):
    """Inverse of :func:`to_local`."""
    ox, oy, oh = origin
    c, s = np.cos(oh), np.sin(oh)
    p = np.asarray(points, dtype=float)
    return np.stack([ox + p[..., 0] * c - p[..., 1] * s, oy + p[..., 0] * s + p[..., 1] * c], -1)


def translate_along_heading(x, y, heading, distance):
    """Move points by ``distance`` along their heading (e.g. rear axle -> geometric centre)."""
    return x + distance * np.cos(heading), y + distance * np.sin(heading)


def box_corners(x, y, heading, length, width):
    """Corners (..., 4, 2) of oriented boxes given by their centre, heading and size."""
    heading = np.asarray(heading, dtype=float)
    return rotated_box_corners(x, y, np.cos(heading), np.sin(heading), length, width)


def rotated_box_corners(x, y, cos_h, sin_h, length, width):
    """:func:`box_corners` from the cosines and sines of the headings, for a caller that has them already
    (the scorer: numpy's cosine of 600 headings costs as much as the corners)."""
    args = [np.asarray(v, dtype=float) for v in (x, y, cos_h, sin_h, length, width)]
    shape = max((a.shape for a in args), key=len)
    if not all(a.shape == shape or (a.size == 1 and a.ndim <= len(shape)) for a in args):
        shape = np.broadcast_shapes(*(a.shape for a in args))  # (the usual call, one shape and single values, skips it)
    # a single value (the ego's length) is read in place by the kernel, other shapes are broadcast here
    flat = [a.reshape(-1) if a.size == 1 or a.shape == shape else np.broadcast_to(a, shape).reshape(-1) for a in args]
    return _box_corners(math.prod(shape), *flat).reshape(shape + (4, 2))


@numba.njit(cache=True)
def _box_corners(n, x, y, cos_h, sin_h, length, width):
    """The corners of :func:`box_corners` in one pass (numpy's ~15 temporaries cost more than the arithmetic
    on the planner's 600 boxes a step): the local offsets (FL, RL, RR, FR) are the half sizes with signs,
    rotated and added as x + c·l − s·w, y + s·l + c·w (the cosines come from numpy, so the values do not
    change). Inputs are flat, each of size ``n`` (the boxes) or 1 (one value for every box)."""
    out = np.empty((n, 4, 2))
    for b in range(n):
        xb, yb = x[b if x.shape[0] > 1 else 0], y[b if y.shape[0] > 1 else 0]
        c, s = cos_h[b if cos_h.shape[0] > 1 else 0], sin_h[b if sin_h.shape[0] > 1 else 0]
        hl, hw = length[b if length.shape[0] > 1 else 0] / 2.0, width[b if width.shape[0] > 1 else 0] / 2.0
        for k in range(4):
            sl = hl if k == 0 or k == 3 else -hl
            sw = hw if k < 2 else -hw
            out[b, k, 0] = xb + c * sl - s * sw
            out[b, k, 1] = yb + s * sl + c * sw
    return out


def box_polygons(x, y, heading, length, width) -> np.ndarray:
    """Shapely polygons (array) of oriented boxes; vectorised through shapely 2."""
    corners = box_corners(x, y, heading, length, width)
    return shapely.polygons(corners)


def headings_from_xy(xy: np.ndarray) -> np.ndarray:
    """Tangent headings of a polyline's points (the last point repeats the last segment's)."""
    xy = np.asarray(xy, dtype=float)
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1]) if len(h) else np.zeros(len(xy))


class Polyline:
    """A discrete path with arc-length interpolation and projection (nuPlan baselines, PDM centerlines).

    Zero-length segments (duplicated joint points of concatenated baselines) are dropped on construction,
    which removes the NaN case that PDMPath guards against. Headings not given are computed from the points
    *after* that, so a joint never gets the heading ``atan2(0, 0) = 0`` of its zero-length segment. The
    (unwrapped) headings are computed on first use: the planner builds two short windows of its centerline a
    step only to project on them.
    """

    __slots__ = ('_given_heading', '_heading', '_segments', 'length', 's', 'xy')

    def __init__(self, xy, heading=None):
        xy = np.asarray(xy, dtype=float)[:, :2]
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        self.xy = xy[keep]
        self._given_heading = None if heading is None else np.asarray(heading, dtype=float)[keep]
        self._heading = None
        self._segments = None
        self.s = np.concatenate([[0.0], np.cumsum(seg[keep[1:]])])
        self.length = float(self.s[-1])

    def piece(self, i0: int, i1: int) -> Polyline:
        """``Polyline(self.xy[i0:i1])``, built from this line's segment lengths (computed once) instead of
        recomputing them: the planner cuts two windows of its centerline a step. Arc length starts at 0."""
        if self._segments is None:
            self._segments = np.linalg.norm(np.diff(self.xy, axis=0), axis=1)
        seg = self._segments[i0 : i1 - 1]
        if len(seg) and seg.min() <= 1e-9:  # a point the constructor drops
            return Polyline(self.xy[i0:i1])
        out = Polyline.__new__(Polyline)
        out.xy, out._given_heading, out._heading, out._segments = self.xy[i0:i1], None, None, seg
        out.s = np.concatenate([[0.0], np.cumsum(seg)])
        out.length = float(out.s[-1])
        return out

    @property
    def heading(self) -> np.ndarray:
        """Unwrapped headings of the points: the given ones, else the tangents (:func:`headings_from_xy`)."""
        if self._heading is None:
            given = self._given_heading
            self._heading = np.unwrap(headings_from_xy(self.xy) if given is None else given)
            self._given_heading = None
        return self._heading

    def interpolate(self, s) -> np.ndarray:
        """(..., 3) states (x, y, heading in [-pi, pi)) at arc lengths ``s`` (clipped to the path)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.concatenate([self.interpolate_xy(s), self.heading_at(s)[..., None]], -1)

    def heading_at(self, s):
        """Headings in [-pi, pi) at arc lengths ``s`` (clipped to the path): :meth:`interpolate` without the
        points (the planner's starting-lane test needs only the heading, a third of the cost)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return normalize_angle(np.interp(s, self.s, self.heading))

    def interpolate_xy(self, s) -> np.ndarray:
        """(..., 2) points at arc lengths ``s`` (clipped to the path): :meth:`interpolate` without headings."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])], -1)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Arc length of the closest path point and signed lateral offset (left positive) of each point."""
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=float))[..., :2])
        if len(self.xy) < 2:
            raise ValueError('a polyline of one point has no segment to project on')
        return _project(p, self.xy, self.s)

    def offset(self, lateral: float) -> Polyline:
        """A parallel path shifted ``lateral`` metres to the left (negative: right), headings kept."""
        n = np.stack([-np.sin(self.heading), np.cos(self.heading)], -1)
        return Polyline(self.xy + lateral * n, self.heading)

    def linestring(self) -> shapely.LineString:
        return shapely.LineString(self.xy)


PROJECT_BLOCK = 16  # segments per bounding circle of _project


@numba.njit(cache=True)
def block_circles(pts, count, block, extra):
    """Bounding circles (centre x, centre y, radius; one per block) of ``count`` items cut into blocks of
    ``block`` consecutive ones, block k holding the points k·block .. min((k + 1)·block, count) + ``extra`` − 1
    (``extra`` 1: a segment's end vertex). A nearest-item scan skips a block whose circle lies beyond the best
    distance so far (:func:`_project`, ``lilo_planner.pdm.kernels.nearest_points``)."""
    nb = (count + block - 1) // block
    bx, by, br = np.empty(nb), np.empty(nb), np.empty(nb)
    for k in range(nb):
        v0, v1 = k * block, min(k * block + block, count) + extra
        cx, cy = 0.0, 0.0
        for v in range(v0, v1):
            cx += pts[v, 0]
            cy += pts[v, 1]
        cx, cy = cx / (v1 - v0), cy / (v1 - v0)
        r = 0.0
        for v in range(v0, v1):
            r = max(r, math.hypot(pts[v, 0] - cx, pts[v, 1] - cy))
        bx[k], by[k], br[k] = cx, cy, r
    return bx, by, br


@numba.njit(cache=True)
def nearest_block(bx, by, px, py, d2c):
    """The block whose circle centre is nearest to (px, py), the first on a tie; fills ``d2c`` with every
    block's squared centre distance (a scan visits that block first, then only the ones it cannot rule out)."""
    first = 0
    for j in range(bx.shape[0]):
        dx, dy = bx[j] - px, by[j] - py
        d2c[j] = dx * dx + dy * dy
        if d2c[j] < d2c[first]:
            first = j
    return first


@numba.njit(cache=True)
def _project(points, xy, s_cum):
    """:meth:`Polyline.project`, compiled: per point, the closest point a + t·ab (t clipped) of the segment
    with the smallest squared distance dx² + dy², the first of equal ones; the former numpy's arithmetic,
    operation for operation, so the same values to the bit (the planner projects ~30 points on a few hundred
    segments per step, the metrics thousands).

    Segments are cut into blocks of consecutive ones, each bounded by a circle around its vertices: a point
    scans the block whose centre is nearest first, then, in index order, only the blocks whose circle comes
    within the best distance so far (plus 1e-6 m for the rounding), ties going to the lower index, so the
    segment is the full scan's (a point with a NaN coordinate scans every segment, as the full scan did)."""
    n, m, B = points.shape[0], xy.shape[0] - 1, PROJECT_BLOCK
    bx, by, br = block_circles(xy, m, B, 1)  # block k: the vertices of segments k·B .. (k + 1)·B − 1
    nb = bx.shape[0]
    d2c = np.empty(nb)
    s_out, lateral = np.empty(n), np.empty(n)
    for k in range(n):
        px, py = points[k, 0], points[k, 1]
        first = nearest_block(bx, by, px, py, d2c)
        full = math.isnan(px) or math.isnan(py)
        best, bi, bt, bcross, best_d = np.inf, -1, 0.0, 0.0, np.inf
        for j in range(-1, nb):
            if j == first and not full:
                continue
            jj = j if full else (first if j < 0 else j)
            if jj < 0:
                continue
            reach = best_d + br[jj] + 1e-6
            if not full and j >= 0 and d2c[jj] > reach * reach:
                continue
            for i in range(jj * B, min(jj * B + B, m)):
                ax, ay = xy[i, 0], xy[i, 1]
                abx, aby = xy[i + 1, 0] - ax, xy[i + 1, 1] - ay
                denom = max(abx * abx + aby * aby, 1e-12)
                apx, apy = px - ax, py - ay
                t = min(max((apx * abx + apy * aby) / denom, 0.0), 1.0)
                dx, dy = px - (ax + t * abx), py - (ay + t * aby)
                d2 = dx * dx + dy * dy
                if bi < 0 or d2 < best or (d2 == best and i < bi):
                    best, bi, bt, bcross = d2, i, t, abx * apy - aby * apx
                    best_d = math.sqrt(best)
        abx, aby = xy[bi + 1, 0] - xy[bi, 0], xy[bi + 1, 1] - xy[bi, 1]
        s_out[k] = s_cum[bi] + bt * math.sqrt(max(abx * abx + aby * aby, 1e-12))
        lateral[k] = np.sign(bcross) * math.sqrt(best)
    return s_out, lateral
