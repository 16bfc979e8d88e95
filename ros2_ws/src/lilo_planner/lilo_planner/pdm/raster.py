"""A label raster of overlapping polygons: which polygons contain each point, for thousands of points in µs.

PDM-Closed tests 15 proposals × 41 steps × 5 box points against every drivable polygon within 50 m each
step (``shapely.vectorized.contains`` in a Python loop, its top hot spot). Here the polygons of a region are
scan-line rasterised once per scenario at ``resolution`` metres; every cell holds the index of its
*polygon set* (the distinct combinations of overlapping polygons are few), and a lookup is two array
gathers. Cell centres decide membership, so a boundary is exact to ±resolution/2.
"""

from __future__ import annotations

import numpy as np
import shapely

from lilo_planner.pdm.kernels import cell_sets

_NO_SET = 0  # set index of "no polygon"

#: (id(polygon), tolerance) -> (polygon, edges (E, 2, 2), bounds) of its simplified outline. The outline does not
#: depend on a raster's origin, so every raster of a map (each behavior's in a grid search, each re-centring, each
#: scenario of the map in this process) shares it; simplifying was about half of a raster's build. The polygon is
#: held, so its id cannot be reused while the entry lives.
_OUTLINES: dict[tuple[int, float], tuple] = {}
_OUTLINES_MAX = 50_000


class PolygonSetRaster:
    """Rasterised polygons over a bounding box; :meth:`lookup` returns the containing polygon indices."""

    def __init__(self, polygons, bounds, resolution: float = 0.2):
        self.resolution = float(resolution)
        x0, y0, x1, y1 = bounds
        self.origin = np.array([x0, y0], dtype=float)
        self.shape = (max(1, int(np.ceil((y1 - y0) / resolution))), max(1, int(np.ceil((x1 - x0) / resolution))))
        self.num_polygons = len(polygons)
        cells = np.zeros(self.shape, dtype=np.int32)
        sets: list[tuple[int, ...]] = [()]
        index_of = {(): _NO_SET}
        for p, poly in enumerate(polygons):
            flat = self._rasterise(poly)
            if flat is None:
                continue
            old = cells.ravel()[flat]
            present = np.zeros(len(sets), dtype=bool)
            present[old] = True
            lut = np.zeros(len(sets), dtype=np.int32)
            for u in np.nonzero(present)[0]:
                members = sets[u] + (p,)
                j = index_of.get(members)
                if j is None:
                    j = index_of[members] = len(sets)
                    sets.append(members)
                lut[u] = j
            cells.ravel()[flat] = lut[old]
        self.cells = cells
        self.max_overlap = max(1, *(len(s) for s in sets))
        table = np.full((len(sets), self.max_overlap), -1, dtype=np.int32)
        for i, members in enumerate(sets):
            table[i, : len(members)] = members
        self.set_members = table  # (S, K) polygon indices, -1 padded

    def contains(self, bounds_xy) -> bool:
        """Whether the (x0, y0, x1, y1) box lies inside the rasterised area."""
        x0, y0, x1, y1 = bounds_xy
        ox, oy = self.origin
        return (
            x0 >= ox
            and y0 >= oy
            and x1 <= ox + self.shape[1] * self.resolution
            and y1 <= oy + self.shape[0] * self.resolution
        )

    def set_index(self, xy) -> np.ndarray:
        """Polygon-set index per point (..., 2) -> (...); points outside the raster get the empty set."""
        xy = np.asarray(xy, dtype=float)
        flat = np.ascontiguousarray(xy.reshape(-1, 2))
        return cell_sets(flat, self.cells, self.origin[0], self.origin[1], self.resolution).reshape(xy.shape[:-1])

    def lookup(self, xy) -> np.ndarray:
        """Containing polygon indices per point: (..., K) int, -1 padded."""
        return self.set_members[self.set_index(xy)]

    def set_flags(self, polygon_flags) -> np.ndarray:
        """Per polygon set: whether any member polygon has the flag (bool per polygon) -> (S,)."""
        flags = np.append(np.asarray(polygon_flags, dtype=bool), False)  # index -1 -> False
        return flags[self.set_members].any(axis=1)

    def _rasterise(self, poly):
        """Flat cell indices of one polygon (even-odd rule on cell centres), O(rows × edges + area).

        The polygon is simplified to ``resolution / 4`` first: map polygons are densely sampled and the
        crossing computation is per row and edge.
        """
        if poly is None or poly.is_empty:
            return None
        r = self.resolution
        edges, (minx, miny, maxx, maxy) = _outline(poly, 0.25 * r)
        c0 = max(0, int(np.floor((minx - self.origin[0]) / r)))
        c1 = min(self.shape[1], int(np.ceil((maxx - self.origin[0]) / r)) + 1)
        r0 = max(0, int(np.floor((miny - self.origin[1]) / r)))
        r1 = min(self.shape[0], int(np.ceil((maxy - self.origin[1]) / r)) + 1)
        if c1 <= c0 or r1 <= r0:
            return None
        ys = self.origin[1] + (np.arange(r0, r1) + 0.5) * r  # row centres
        xa, ya, xb, yb = edges[:, 0, 0], edges[:, 0, 1], edges[:, 1, 0], edges[:, 1, 1]
        # only the (row, edge) pairs that cross: rows within each edge's y-range
        lo = np.minimum(ya, yb)
        hi = np.maximum(ya, yb)
        first = np.searchsorted(ys, lo, side='left')  # ys[k] >= lo  (y0 <= y)
        last = np.searchsorted(ys, hi, side='left')  # ys[k] < hi
        counts = np.maximum(last - first, 0)
        if counts.sum() == 0:
            return None
        e_idx = np.repeat(np.arange(len(edges)), counts)
        row = np.repeat(first, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
        y = ys[row]
        x = xa[e_idx] + (y - ya[e_idx]) * (xb - xa)[e_idx] / (yb - ya)[e_idx]
        order = np.lexsort((x, row))
        row, x = row[order], x[order]
        # pair consecutive crossings of a row: (0, 1), (2, 3), ... (even-odd rule)
        starts = np.r_[0, np.nonzero(np.diff(row))[0] + 1]
        rank = np.arange(len(row)) - np.repeat(starts, np.diff(np.r_[starts, len(row)]))
        left = np.nonzero(rank % 2 == 0)[0]
        left = left[left + 1 < len(row)]
        left = left[row[left + 1] == row[left]]
        span_row = row[left] + r0
        cs = np.clip(np.ceil((x[left] - self.origin[0]) / r - 0.5).astype(np.int64), c0, c1)
        ce = np.clip(np.ceil((x[left + 1] - self.origin[0]) / r - 0.5).astype(np.int64), c0, c1)
        length = np.maximum(ce - cs, 0)
        total = int(length.sum())
        if total == 0:
            return None
        base = np.repeat(span_row * self.shape[1] + cs, length)
        offset = np.arange(total) - np.repeat(np.cumsum(length) - length, length)
        return base + offset  # spans of a row are disjoint under the even-odd pairing


def _outline(poly, tolerance: float) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The edges (E, 2, 2) and bounds of ``poly`` simplified to ``tolerance``, built once per polygon (_OUTLINES)."""
    key = (id(poly), tolerance)
    hit = _OUTLINES.get(key)
    if hit is None or hit[0] is not poly:
        if len(_OUTLINES) >= _OUTLINES_MAX:
            _OUTLINES.clear()
        simple = shapely.simplify(poly, tolerance)
        rings = (
            [simple.exterior, *simple.interiors]
            if isinstance(simple, shapely.Polygon)
            else [ring for g in simple.geoms for ring in (g.exterior, *g.interiors)]
        )
        edges = np.concatenate(
            [np.stack([np.asarray(ring.coords)[:-1], np.asarray(ring.coords)[1:]], 1) for ring in rings]
        )
        edges.flags.writeable = False  # shared by every raster of the map
        hit = _OUTLINES[key] = (poly, edges, simple.bounds)
    return hit[1], hit[2]
