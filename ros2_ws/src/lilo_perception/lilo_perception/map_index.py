"""A per-map cache of the geometry the scene tensors query every frame.

Every lane and lane connector ("edge") centreline is resampled once at a fixed arc-length spacing and stored
flat (all edges' samples in one array, with offsets), and every crosswalk outline is resampled to a fixed
number of points. Per frame, :mod:`lilo_perception.scene_tensors` then needs only array arithmetic: a
bounding-box prefilter over edges, distances over the candidates' samples, segment reductions and a linear
interpolation — no Python loop over map objects.

The index is built from plain geometry (:meth:`MapIndex.from_geometry`, used by tests and by any map source)
or from the project's map API (:func:`map_index_for`, cached per map API object).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import shapely

from lilo_common.errors import DataError
from lilo_common.geometry import Polyline


@dataclass(frozen=True)
class EdgeGeometry:
    """One lane or lane connector: its id, centreline (N, 2), roadblock id and successors."""

    id: str
    xy: np.ndarray
    roadblock_id: str = ''
    is_connector: bool = False
    outgoing_ids: tuple[str, ...] = ()


class MapIndex:
    """Flat, resampled centrelines of every edge and outlines of every crosswalk of one map."""

    def __init__(
        self,
        edges: list[EdgeGeometry],
        crosswalks: list[tuple[str, np.ndarray]],
        spacing_m: float = 1.0,
        crosswalk_points: int = 30,
    ):
        if spacing_m <= 0:
            raise DataError(f'map index: spacing must be positive, got {spacing_m}')
        self.spacing_m = float(spacing_m)
        self.crosswalk_points = int(crosswalk_points)
        self.edge_ids = [e.id for e in edges]
        self.edge_pos = {eid: i for i, eid in enumerate(self.edge_ids)}
        self.is_connector = np.array([e.is_connector for e in edges], dtype=bool)
        self.roadblock_of = [e.roadblock_id for e in edges]
        self.outgoing = [tuple(e.outgoing_ids) for e in edges]
        self.edges_of_roadblock: dict[str, np.ndarray] = {}
        for i, rb in enumerate(self.roadblock_of):
            self.edges_of_roadblock.setdefault(rb, []).append(i)
        self.edges_of_roadblock = {k: np.array(v, dtype=np.int64) for k, v in self.edges_of_roadblock.items()}

        xy_parts, h_parts, s_parts, counts, steps, lengths = [], [], [], [], [], []
        for e in edges:
            line = Polyline(e.xy)
            length = line.length
            n = max(2, int(np.ceil(length / self.spacing_m)) + 1)
            s = np.linspace(0.0, length, n)
            states = line.interpolate(s)
            xy_parts.append(states[:, :2])
            h_parts.append(np.unwrap(states[:, 2]))
            s_parts.append(s)
            counts.append(n)
            steps.append(length / (n - 1))
            lengths.append(length)
        self.counts = np.array(counts, dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(self.counts)]).astype(np.int64)
        self.step = np.array(steps, dtype=float)
        self.length = np.array(lengths, dtype=float)
        self.xy = np.concatenate(xy_parts) if xy_parts else np.zeros((0, 2))
        self.heading = np.concatenate(h_parts) if h_parts else np.zeros(0)
        self.s = np.concatenate(s_parts) if s_parts else np.zeros(0)
        if len(edges):
            seg_min = np.minimum.reduceat(self.xy, self.offsets[:-1], axis=0)
            seg_max = np.maximum.reduceat(self.xy, self.offsets[:-1], axis=0)
            self.bbox = np.concatenate([seg_min, seg_max], axis=1)
        else:
            self.bbox = np.zeros((0, 4))

        self.crosswalk_ids = [cid for cid, _ in crosswalks]
        outlines = [_resample_ring(ring, self.crosswalk_points) for _, ring in crosswalks]
        self.crosswalk_xy = np.stack([o[0] for o in outlines]) if outlines else np.zeros((0, self.crosswalk_points, 2))
        self.crosswalk_heading = (
            np.stack([o[1] for o in outlines]) if outlines else np.zeros((0, self.crosswalk_points))
        )

    @classmethod
    def from_geometry(cls, edges, crosswalks=(), spacing_m: float = 1.0, crosswalk_points: int = 30) -> MapIndex:
        """Build from :class:`EdgeGeometry` items and (id, polygon or outline (N, 2)) crosswalks."""
        rings = []
        for cid, geom in crosswalks:
            ring = np.asarray(geom.exterior.coords) if isinstance(geom, shapely.Polygon) else np.asarray(geom)
            rings.append((str(cid), ring[:, :2]))
        return cls(list(edges), rings, spacing_m, crosswalk_points)

    def route_edges(self, roadblock_ids) -> np.ndarray:
        """Indices of the edges that belong to the given roadblocks / roadblock connectors."""
        parts = [self.edges_of_roadblock[r] for r in roadblock_ids if r in self.edges_of_roadblock]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)

    def sample(self, edge_idx: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global (K, P, 2) positions and (K, P) headings of edges ``edge_idx`` at arc lengths ``s`` (K, P).

        Linear interpolation between the cached samples, which are uniform in arc length per edge.
        """
        step = np.maximum(self.step[edge_idx], 1e-9)[:, None]
        f = np.clip(s / step, 0.0, (self.counts[edge_idx] - 1)[:, None].astype(float))
        i0 = np.minimum(np.floor(f).astype(np.int64), (self.counts[edge_idx] - 2)[:, None])
        frac = (f - i0)[..., None]
        g = self.offsets[edge_idx][:, None] + i0
        xy = self.xy[g] * (1.0 - frac) + self.xy[g + 1] * frac
        h = self.heading[g] * (1.0 - frac[..., 0]) + self.heading[g + 1] * frac[..., 0]
        return xy, h


def _resample_ring(ring: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points evenly spaced along a closed outline (first point not repeated) and their headings."""
    ring = np.asarray(ring, dtype=float)
    if len(ring) < 2:
        raise DataError(f'crosswalk outline needs at least 2 points, got {len(ring)}')
    if not np.allclose(ring[0], ring[-1]):
        ring = np.vstack([ring, ring[:1]])
    line = Polyline(ring)
    s = np.arange(n) * (line.length / n)
    states = line.interpolate(s)
    return states[:, :2], states[:, 2]


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def map_index_for(map_api, spacing_m: float = 1.0, crosswalk_points: int = 30) -> MapIndex:
    """The :class:`MapIndex` of a map API (``lanes``/``lane_connectors``/``crosswalks`` dicts), cached."""
    key = (float(spacing_m), int(crosswalk_points))
    per_map = _CACHE.setdefault(map_api, {})
    if key not in per_map:
        edges = []
        for table, is_conn in ((map_api.lanes, False), (map_api.lane_connectors, True)):
            for eid, edge in table.items():
                edges.append(
                    EdgeGeometry(
                        str(eid),
                        np.asarray(edge.baseline.xy),
                        str(edge.roadblock_id),
                        is_conn,
                        tuple(str(o) for o in edge.outgoing_ids),
                    )
                )
        crosswalks = [(str(cid), obj.polygon) for cid, obj in map_api.crosswalks.items()]
        per_map[key] = MapIndex.from_geometry(edges, crosswalks, spacing_m, crosswalk_points)
    return per_map[key]
