"""Compiled kernels of PDM-Closed: the IDM unroll with its lead-object search, and first box hits.

Both replace per-pair shapely queries of upstream. In numpy they cost ~30 small array operations per lead
update (41 per planning step) and a (proposals × steps × objects) candidate array in dense traffic; compiled,
each is one pass. Boxes are (4, 2) corner arrays in lilo_common.geometry order (FL, RL, RR, FR); overlap is
by separating axes with closed intervals (touching counts, as in shapely ``intersects``), distance is
shapely's polygon-to-polygon distance. The IDM arithmetic mirrors :func:`lilo_planner.idm.idm_acceleration`
(tested against it).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lilo_common.geometry import block_circles, nearest_block


@numba.njit(cache=True)
def _interp_row(s_row, v_row, n_valid, q, out):
    """Linear interpolation of columns of ``v_row`` (N, C) at arc length q on a row of s (PDM clip), into
    ``out`` (C,): column by column, as the array expression did, without its three temporaries (the unroll
    interpolates 300 times a step, and their allocations were most of its time)."""
    length = s_row[n_valid - 1]
    q = min(max(q, 1e-5), length)
    i = np.searchsorted(s_row[:n_valid], q, side='right') - 1
    i = min(max(i, 0), n_valid - 2)
    ds = s_row[i + 1] - s_row[i]
    w = (q - s_row[i]) / ds if ds > 1e-12 else 0.0
    for c in range(out.shape[0]):
        out[c] = v_row[i, c] + w * (v_row[i + 1, c] - v_row[i, c])


@numba.njit(cache=True)
def interp_paths(rows, s, flat_s, flat_v, lengths, n, big):
    """:class:`~lilo_planner.pdm.proposal.StackedPaths` interpolation of B (row, arc length) pairs: the
    paths' arc lengths are one sorted array (row r offset by r · big), so the segment is one binary search
    of s + r · big; s is clipped to [1e-5, length] first, and a zero-length segment gives its first value.
    Returns (B, C) values of ``flat_v`` (rows · n, C)."""
    out = np.empty((s.shape[0], flat_v.shape[1]))
    for b in range(s.shape[0]):
        r = rows[b]
        q = min(max(s[b], 1e-5), lengths[r]) + big * r
        i = np.searchsorted(flat_s, q, side='right') - 1
        i = min(max(i, r * n), r * n + n - 2)
        s0, s1 = flat_s[i], flat_s[i + 1]
        w = (q - s0) / max(s1 - s0, 1e-12) if s1 > s0 else 0.0
        for c in range(flat_v.shape[1]):
            out[b, c] = flat_v[i, c] + w * (flat_v[i + 1, c] - flat_v[i, c])
    return out


@numba.njit(cache=True)
def _seg_dist(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / den if den > 1e-12 else 0.0
    t = min(max(t, 0.0), 1.0)
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return math.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True)
def _overlap(a, b):
    for box in range(2):
        c = a if box == 0 else b
        for e in range(2):
            nx = c[e + 1, 0] - c[e, 0]
            ny = c[e + 1, 1] - c[e, 1]
            amin, amax, bmin, bmax = 1e300, -1e300, 1e300, -1e300
            for k in range(4):
                pa = nx * a[k, 0] + ny * a[k, 1]
                pb = nx * b[k, 0] + ny * b[k, 1]
                amin, amax = min(amin, pa), max(amax, pa)
                bmin, bmax = min(bmin, pb), max(bmax, pb)
            if amax < bmin or bmax < amin:
                return False
    return True


@numba.njit(cache=True)
def _box_distance(a, b):
    if _overlap(a, b):
        return 0.0
    best = 1e300
    for i in range(4):
        j = (i + 1) % 4
        for k in range(4):
            best = min(best, _seg_dist(a[k, 0], a[k, 1], b[i, 0], b[i, 1], b[j, 0], b[j, 1]))
            best = min(best, _seg_dist(b[k, 0], b[k, 1], a[i, 0], a[i, 1], a[j, 0], a[j, 1]))
    return best


@numba.njit(cache=True)
def unroll(
    rows,
    t_first,
    t_last,
    x,
    v,
    acc,
    lead,
    path_of,
    v0,
    path_s,
    path_v,
    path_n,
    path_len,
    corridor,
    obj_s,
    obj_corners,
    obj_speed,
    obj_heading,
    obj_agent,
    obj_red,
    active,
    sample_res,
    params,
    flags,
):
    """Advance proposals ``rows`` from step t_first to t_last in place.

    params: min_gap, headway, accel_max, decel_max, exponent, dt, ego length, ego width, rear-axle-to-centre,
    the free-road rear length (stop point before the path end, from the rear axle).
    flags: first_step_zero_lead, shared_lead_buffer, negative_speed, lead_update_rate, route_end_always (the
    acceleration is also at most the IDM's towards the path end, standing, when an object is the lead: a car
    that drives on past the end of the route does not pull the ego up to it).
    """
    s0, th, am, bm, expo, dt = params[0], params[1], params[2], params[3], params[4], params[5]
    length, width, r2c, free_rear = params[6], params[7], params[8], params[9]
    zero_first, shared, negative, rate = flags[0] != 0, flags[1] != 0, flags[2] != 0, flags[3]
    end_always = flags[4] != 0
    n_maps, n_obj = obj_s.shape[0], obj_s.shape[1]
    ego = np.empty((4, 2))
    pv = np.empty(path_v.shape[2])
    sqrt_ab = 2.0 * math.sqrt(am * bm)
    for t in range(t_first, t_last + 1):
        update = (t % rate == 0) or (t == 1 and not zero_first)
        if update:
            m = min(t // sample_res, n_maps - 1)
            prev_path, carry_v, carry_l = -1, 0.0, 0.0
            for r in rows:
                l = path_of[r]
                if l != prev_path:
                    prev_path, carry_v, carry_l = l, 0.0, 0.0
                n_valid = path_n[l]
                _interp_row(path_s[l], path_v[l], n_valid, x[r, t - 1], pv)
                ego_cs, hx = pv[3], pv[2]
                c, s_ = math.cos(hx), math.sin(hx)
                cx, cy = pv[0] + r2c * c, pv[1] + r2c * s_
                hl, hw = 0.5 * length, 0.5 * width
                for k in range(4):
                    lx = hl if k == 0 or k == 3 else -hl  # FL, RL, RR, FR
                    ly = hw if k < 2 else -hw
                    ego[k, 0] = cx + c * lx - s_ * ly
                    ego[k, 1] = cy + s_ * lx + c * ly
                best, best_n = 1e300, -1
                for n in range(n_obj):
                    if not corridor[m, l, n] or not active[n] or obj_s[m, n] <= ego_cs:
                        continue
                    d = _box_distance(ego, obj_corners[m, n])
                    if d < best:
                        best, best_n = d, n
                if best_n >= 0:
                    lx_ = x[r, t - 1] + best
                    if obj_red[best_n]:
                        lv = carry_v if shared else 0.0
                    else:
                        lv = obj_speed[best_n] * math.cos(obj_heading[best_n] - hx) if obj_agent[best_n] else 0.0
                        carry_v = lv
                    lr = carry_l if shared else 0.0
                else:
                    lx_ = path_len[l]
                    lr = free_rear
                    carry_l = lr
                    lv = carry_v if shared else 0.0
                lead[r, t, 0], lead[r, t, 1], lead[r, t, 2] = lx_, lv, lr
        elif not (t == 1 and zero_first):
            for r in rows:
                lead[r, t] = lead[r, t - 1]
        for r in rows:
            vv = v[r, t - 1]
            dyn = vv * th + vv * (vv - lead[r, t, 1]) / sqrt_ab
            s_star = s0 + dyn
            gap = max(lead[r, t, 0] - x[r, t - 1] - lead[r, t, 2], s0)
            free = (max(vv, 0.0) / v0[r]) ** expo
            a = am * (1.0 - free - (s_star / gap) ** 2)
            if end_always:
                gap_end = max(path_len[path_of[r]] - x[r, t - 1] - free_rear, s0)
                a = min(a, am * (1.0 - free - ((s0 + vv * th + vv * vv / sqrt_ab) / gap_end) ** 2))
            a = min(max(a, -bm), am)
            nv = vv + dt * a
            if not negative:
                nv = max(nv, 0.0)
            x[r, t] = x[r, t - 1] + dt * vv
            v[r, t] = nv
            acc[r, t - 1] = a


NEAREST_BLOCK = 16  # samples per bounding circle of nearest_points


@numba.njit(cache=True)
def nearest_points(pts, queries):
    """Index (Q,) of the nearest of ``pts`` (G, 2) to each query (Q, 2), the first on a tie (squared distance
    dx² + dy², as a KD-tree compares). The samples are cut into blocks of consecutive ones, each bounded by a
    circle; a query scans the block whose centre is nearest first, then, in index order, only the blocks whose
    circle comes within the best distance so far (plus 1e-6 m for the rounding), ties going to the lower
    index, so the index is the full scan's. For the planner's few hundred centerline samples and forecast
    centres that is three times faster than the plain scan (itself three times faster than a KD-tree)."""
    G, B = pts.shape[0], NEAREST_BLOCK
    bx, by, br = block_circles(pts, G, B, 0)
    nb = bx.shape[0]
    d2c = np.empty(nb)
    out = np.zeros(queries.shape[0], dtype=np.int64)
    for q in range(queries.shape[0]):
        qx, qy = queries[q, 0], queries[q, 1]
        first = nearest_block(bx, by, qx, qy, d2c)
        best2, best, best_d = np.inf, 0, np.inf
        for k in range(-1, nb):
            if k == first:
                continue
            kk = first if k < 0 else k
            reach = best_d + br[kk] + 1e-6
            if k >= 0 and d2c[kk] > reach * reach:
                continue
            loc2, loc = np.inf, 0
            for g in range(kk * B, min(kk * B + B, G)):
                dx, dy = pts[g, 0] - qx, pts[g, 1] - qy
                d2 = dx * dx + dy * dy
                if d2 < loc2:
                    loc2, loc = d2, g
            if loc2 < best2 or (loc2 == best2 and loc < best):
                best2, best, best_d = loc2, loc, math.sqrt(loc2)
        out[q] = best
    return out


@numba.njit(cache=True)
def frenet_boxes(pts, s_grid, nearest, centers, corners):
    """Frenet extents of forecast boxes on a centerline sampled at ``pts`` (G, 2) / ``s_grid`` (G,).

    ``nearest`` (M * N,): each centre's nearest sample (clipped to G - 2). The centre is projected on the
    segment after that sample and on the one before it, the closer projection is kept (ties: the segment
    after), and the four corners are put in that segment's frame. Returns s (M, N) of the centre and the
    corners' d_lo, d_hi, s_min, s_max. The arithmetic is the numpy of :class:`FrenetObjects` it replaces,
    operation for operation, so the values are the same to the bit.
    """
    M, N = centers.shape[0], centers.shape[1]
    s_out = np.empty((M, N))
    d_lo, d_hi = np.empty((M, N)), np.empty((M, N))
    s_min, s_max = np.empty((M, N)), np.empty((M, N))
    for m in range(M):
        for n in range(N):
            k0 = nearest[m * N + n]
            px, py = centers[m, n, 0], centers[m, n, 1]
            best_s, best_d, tx, ty, best_dist = 0.0, 0.0, 0.0, 0.0, 0.0
            for j in range(2):
                kk = k0 if j == 0 else max(k0 - 1, 0)
                ax, ay = pts[kk, 0], pts[kk, 1]
                abx, aby = pts[kk + 1, 0] - ax, pts[kk + 1, 1] - ay
                seg = max(math.sqrt(abx * abx + aby * aby), 1e-9)
                ux, uy = abx / seg, aby / seg
                rx, ry = px - ax, py - ay
                along = rx * ux + ry * uy
                lat = ux * ry - uy * rx
                dist = math.hypot(min(max(along, 0.0), seg) - along, lat)
                if j == 0 or dist < best_dist:
                    best_s, best_d, tx, ty, best_dist = s_grid[kk] + along, lat, ux, uy, dist
            s_out[m, n] = best_s
            lo_d, hi_d, lo_s, hi_s = 1e300, -1e300, 1e300, -1e300
            for c in range(4):
                rx, ry = corners[m, n, c, 0] - px, corners[m, n, c, 1] - py
                d = best_d + (rx * -ty + ry * tx)
                sc = best_s + (rx * tx + ry * ty)
                lo_d, hi_d = min(lo_d, d), max(hi_d, d)
                lo_s, hi_s = min(lo_s, sc), max(hi_s, sc)
            d_lo[m, n], d_hi[m, n], s_min[m, n], s_max[m, n] = lo_d, hi_d, lo_s, hi_s
    return s_out, d_lo, d_hi, s_min, s_max


@numba.njit(cache=True)
def forecast_boxes(corners0, xy0, times, speed, cos_d, sin_d):
    """Constant-velocity forecast maps: corners (M, N, 4, 2) and centres (M, N, 2) of boxes (N, 4, 2) at
    ``xy0`` (N, 2) moved by (times[m] · speed[n]) · (cos, sin) of their direction, in one pass instead of
    the broadcast products and sums (numpy's operations in numpy's order, so the same values)."""
    M, N = times.shape[0], corners0.shape[0]
    corners = np.empty((M, N, 4, 2))
    centers = np.empty((M, N, 2))
    for m in range(M):
        for n in range(N):
            step = times[m] * speed[n]
            sx, sy = step * cos_d[n], step * sin_d[n]
            centers[m, n, 0], centers[m, n, 1] = xy0[n, 0] + sx, xy0[n, 1] + sy
            for c in range(4):
                corners[m, n, c, 0] = corners0[n, c, 0] + sx
                corners[m, n, c, 1] = corners0[n, c, 1] + sy
    return corners, centers


@numba.njit(cache=True)
def corridor_boxes(d_lo, d_hi, s_min, s_max, offsets, s_start, s_end, half_width):
    """(M, L, N) whether the Frenet extents (M, N) of each box touch the corridor of each path l: lateral
    offset ``offsets[l]`` ± ``half_width``, arc length ``s_start[l]`` to ``s_end[l]`` with square caps (the
    comparisons of the broadcast it replaces, one pass and no temporaries)."""
    M, N, L = d_lo.shape[0], d_lo.shape[1], offsets.shape[0]
    out = np.empty((M, L, N), dtype=np.bool_)
    for m in range(M):
        for l in range(L):
            lat_lo, lat_hi = offsets[l] - half_width, offsets[l] + half_width
            lon_lo, lon_hi = s_start[l] - half_width, s_end[l] + half_width
            for n in range(N):
                out[m, l, n] = (
                    d_hi[m, n] >= lat_lo and d_lo[m, n] <= lat_hi and s_max[m, n] >= lon_lo and s_min[m, n] <= lon_hi
                )
    return out


@numba.njit(cache=True)
def select_capped(dist, ok, types, caps):
    """PDM's object selection: of the objects with ``ok``, nearest first (``dist``), at most ``caps[c]`` of
    each class c (vehicles, pedestrians, bicycles: types 0, 1, 2; static objects: types above 2), returned
    nearest first, objects at equal distance in class order, then in that order (the stable sorts and
    concatenation of the numpy it replaces, so the same indices; that cost ~15 array calls a step)."""
    idx = np.nonzero(ok)[0]
    order = idx[np.argsort(dist[idx], kind='mergesort')]
    chosen = np.empty(order.shape[0], dtype=np.int64)
    k = 0
    for cls in range(4):
        count = 0
        for i in order:
            t = types[i]
            if (t == cls if cls < 3 else t > 2) and count < caps[cls]:
                chosen[k] = i
                k += 1
                count += 1
    out = chosen[:k]
    return out[np.argsort(dist[out], kind='mergesort')]


@numba.njit(cache=True)
def overlaps(a, b):
    """(N,) bool: whether boxes a[i] and b[i] (N, 4, 2) intersect."""
    out = np.zeros(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        out[i] = _overlap(a[i], b[i])
    return out


@numba.njit(cache=True)
def first_hits(ego_corners, ego_reach, obj_corners, obj_centers, obj_reach, map_idx, valid, active):
    """First step index (P, N) at which ego box (p, t) touches object n of map ``map_idx[t]``; -1 if never.

    ego_corners (P, T, 4, 2), obj_corners (M, N, 4, 2), obj_centers (M, N, 2), obj_reach (N,) half-diagonals;
    ``valid`` (P, T) masks ego boxes that may count, ``active`` (N,) objects. The ego box's centre of the
    broad phase is its corners' sum / 4, as numpy's ``mean`` computes it.
    """
    P, T = ego_corners.shape[0], ego_corners.shape[1]
    N = obj_centers.shape[1]
    out = np.full((P, N), -1, dtype=np.int64)
    centers = np.empty((T, 2))
    for p in range(P):
        for t in range(T):
            cx, cy = 0.0, 0.0
            for c in range(4):
                cx += ego_corners[p, t, c, 0]
                cy += ego_corners[p, t, c, 1]
            centers[t, 0], centers[t, 1] = cx / 4.0, cy / 4.0
        for n in range(N):
            if not active[n]:
                continue
            r = ego_reach + obj_reach[n]
            r2 = r * r
            for t in range(T):
                if not valid[p, t]:
                    continue
                m = map_idx[t]
                dx = centers[t, 0] - obj_centers[m, n, 0]
                dy = centers[t, 1] - obj_centers[m, n, 1]
                if dx * dx + dy * dy > r2:
                    continue
                if _overlap(ego_corners[p, t], obj_corners[m, n]):
                    out[p, n] = t
                    break
    return out


@numba.njit(cache=True)
def first_ttc_hits(
    ego_corners, velocity, shift_times, ego_reach, obj_corners, obj_centers, obj_reach, map_idx, valid, active
):
    """:func:`first_hits` of the ego boxes projected ahead: box (p, t) moved by ``velocity[p, t] *
    shift_times[k]`` is candidate q = t * K + k (the order upstream's TTC loop meets them), against map
    ``map_idx[q]``; returns the first q per (p, n), -1 if never. The projected boxes are built here, one at
    a time, instead of a (P, T * K, 4, 2) array per planning step; the arithmetic is numpy's (corner +
    velocity * time; centre = the corners' sum / 4), so the hits are the same.
    """
    P, T, K = ego_corners.shape[0], ego_corners.shape[1], shift_times.shape[0]
    N = obj_centers.shape[1]
    out = np.full((P, N), -1, dtype=np.int64)
    box = np.empty((4, 2))
    for p in range(P):
        left = 0
        for n in range(N):
            left += active[n]
        for t in range(T):
            if left == 0:
                break
            if not valid[p, t]:
                continue
            for k in range(K):
                q = t * K + k
                m = map_idx[q]
                sx, sy = velocity[p, t, 0] * shift_times[k], velocity[p, t, 1] * shift_times[k]
                cx, cy = 0.0, 0.0
                for c in range(4):
                    box[c, 0] = ego_corners[p, t, c, 0] + sx
                    box[c, 1] = ego_corners[p, t, c, 1] + sy
                    cx += box[c, 0]
                    cy += box[c, 1]
                cx, cy = cx / 4.0, cy / 4.0
                for n in range(N):
                    if not active[n] or out[p, n] >= 0:
                        continue
                    r = ego_reach + obj_reach[n]
                    dx = cx - obj_centers[m, n, 0]
                    dy = cy - obj_centers[m, n, 1]
                    if dx * dx + dy * dy > r * r:
                        continue
                    if _overlap(box, obj_corners[m, n]):
                        out[p, n] = q
                        left -= 1
    return out


@numba.njit(cache=True)
def cell_sets(xy, cells, x0, y0, resolution):
    """Polygon-set index (B,) of the raster cell under each point (B, 2); 0 (no polygon) outside the raster.
    The cell is floor((p - origin) / resolution) per axis, numpy's arithmetic."""
    rows, cols = cells.shape
    out = np.zeros(xy.shape[0], dtype=np.int32)
    for b in range(xy.shape[0]):
        col = math.floor((xy[b, 0] - x0) / resolution)
        row = math.floor((xy[b, 1] - y0) / resolution)
        if 0 <= row < rows and 0 <= col < cols:
            out[b] = cells[int(row), int(col)]
    return out


@numba.njit(cache=True)
def worst_run_distance(centers, flags):
    """(P,) the longest distance travelled in one run of consecutive flagged steps: centers (P, T, 2), flags
    (P, T); step t adds |centers[t] − centers[t − 1]| to the run it belongs to (in time order)."""
    P, T = flags.shape
    out = np.zeros(P)
    for p in range(P):
        worst, run = 0.0, 0.0
        for t in range(T):
            if t > 0 and flags[p, t] != flags[p, t - 1]:
                worst, run = max(worst, run), 0.0
            if flags[p, t] and t > 0:
                dx, dy = centers[p, t, 0] - centers[p, t - 1, 0], centers[p, t, 1] - centers[p, t - 1, 1]
                run += math.sqrt(dx * dx + dy * dy)
        out[p] = max(worst, run)
    return out


@numba.njit(cache=True)
def comfort_within(accel, jerks, yaw, bounds):
    """(P,) whether each proposal's six comfort signals stay strictly inside their bounds at every step.

    The signals are PDM's three filter products before their last rounding: ``accel`` (2P, T) longitudinal
    then lateral rows, ``jerks`` (2P, T) jerk then longitudinal-jerk rows, ``yaw`` (P, 2T) rate then
    acceleration columns. Each value is first rounded to 8 decimals as numpy's ``round`` does (rint(v · 1e8)
    / 1e8). ``bounds`` (6, 2): the open (lo, hi) interval per signal in ``lilo_common.comfort.SIGNALS``
    order: what ``within_bounds`` checks on the six rounded arrays, in one pass.
    """
    P, T = yaw.shape[0], accel.shape[1]
    out = np.ones(P, dtype=np.bool_)
    for p in range(P):
        for t in range(T):
            for k in range(6):
                if k < 2:
                    v = accel[p + k * P, t]
                elif k < 4:
                    v = jerks[p + (k - 2) * P, t]
                else:
                    v = yaw[p, t + (k - 4) * T]
                v = np.rint(v * 1e8) / 1e8
                if not (v > bounds[k, 0] and v < bounds[k, 1]):
                    out[p] = False
    return out


@numba.njit(cache=True)
def area_flags(corner_sets, center_sets, set_members, set_on_route):
    """PDM's ego-area flags from polygon-set indices: corner_sets (B, 4), center_sets (B,) -> 3 × (B,) bool.

    MULTIPLE_LANES: more than one polygon holds a corner and no polygon holds all four; NON_DRIVABLE_AREA:
    a corner in no polygon (set 0 is the empty set); ONCOMING_TRAFFIC: the centre in no route lane.
    """
    B, K = corner_sets.shape[0], set_members.shape[1]
    multiple = np.zeros(B, dtype=np.bool_)
    off_road = np.zeros(B, dtype=np.bool_)
    oncoming = np.zeros(B, dtype=np.bool_)
    for b in range(B):
        oncoming[b] = not set_on_route[center_sets[b]]
        for c in range(4):
            if corner_sets[b, c] == 0:
                off_road[b] = True
        # distinct polygons over the corners, and whether one of corner 0's polygons holds all four
        first = set_members[corner_sets[b, 0]]
        all_four = False
        for i in range(K):
            pid = first[i]
            if pid < 0:
                break
            found = 0
            for c in range(1, 4):
                row = set_members[corner_sets[b, c]]
                for j in range(K):
                    if row[j] == pid:
                        found += 1
                        break
            if found == 3:
                all_four = True
                break
        if all_four:
            continue
        seen = -1
        many = False
        for c in range(4):
            row = set_members[corner_sets[b, c]]
            for j in range(K):
                pid = row[j]
                if pid < 0:
                    break
                if seen < 0:
                    seen = pid
                elif pid != seen:
                    many = True
        multiple[b] = many
    return multiple, off_road, oncoming
