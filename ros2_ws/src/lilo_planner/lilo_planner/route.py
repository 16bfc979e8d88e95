"""Route handling of PDM-Closed: route loading, the iteration-0 route repair, and the Dijkstra centerline.

Follows tuplan_garage ``abstract_pdm_planner.py`` and ``utils/route_utils.py`` / ``utils/graph_search``:

* loading: duplicate roadblock ids removed (order kept); each id is a roadblock or a roadblock connector,
  and every one of its lanes is a *route lane*;
* repair (first step only): (1) an ego that starts off the route is connected to it by a backward BFS from
  the first route roadblock (depth 15) or else a forward BFS from the ego's roadblock to one of the first
  three route roadblocks (depth 30); (2) gaps between consecutive route roadblocks are filled by a forward
  BFS (depth 30); (3) the route is cut where a roadblock connector overlaps an earlier one by > 1 m²;
* centerline: Dijkstra over route lanes from the starting lane (edge cost = baseline length, start cost 1)
  to any lane of the roadblock ``search_depth`` (30) ahead on the route, falling back to the cheapest node at
  the deepest level reached; the centerline is the concatenation of the lanes' baselines.
"""

from __future__ import annotations

import heapq
from collections import deque

import numpy as np
import shapely

from lilo_common.errors import DataError
from lilo_common.geometry import Polyline, normalize_angle

HEADING_ERROR_THRESHOLD = np.pi / 4
DISPLACEMENT_THRESHOLD = 3.0
CANDIDATE_RADIUS = 1.0
BACKWARD_DEPTH = 15
FORWARD_DEPTH = 30
SEARCH_DEPTH = 30
LOOP_OVERLAP_AREA = 1.0


def _dedupe(ids) -> list[str]:
    seen, out = set(), []
    for i in ids:
        i = str(i)
        if i not in seen:
            seen.add(i)
            out.append(i)
    return out


class Route:
    """The route roadblocks (ids in order) and the lanes of those roadblocks."""

    def __init__(self, map_api, roadblock_ids):
        self.map_api = map_api
        ids = [i for i in _dedupe(roadblock_ids) if self._block(i) is not None]
        if not ids:
            raise DataError(
                f'none of the route roadblocks {list(roadblock_ids)[:5]} exists in map {getattr(map_api, "name", "?")}'
            )
        self.roadblock_ids: list[str] = ids
        self.index_of = {rb: k for k, rb in enumerate(ids)}
        self.lane_ids: list[str] = [e for rb in ids for e in self._block(rb).edge_ids]
        self.lane_set = frozenset(self.lane_ids)

    # -- map access -------------------------------------------------------------------------------------
    def _block(self, rb_id):
        return self.map_api.roadblocks.get(rb_id) or self.map_api.roadblock_connectors.get(rb_id)

    def _edge(self, edge_id):
        return self.map_api.lanes.get(edge_id) or self.map_api.lane_connectors.get(edge_id)

    # -- repair -----------------------------------------------------------------------------------------
    def corrected(self, rear_axle: tuple[float, float, float]) -> Route:
        """The route after PDM's three fixes for an ego at ``rear_axle`` (x, y, heading)."""
        start, candidates = self.current_roadblock_candidates(rear_axle)
        ids = list(self.roadblock_ids)
        if start is not None and start not in self.index_of:
            ids = self._connect_start(ids, start, candidates)
        ids = self._fill_gaps(ids)
        ids = self._remove_loops(ids)
        return Route(self.map_api, ids)

    def current_roadblock_candidates(self, rear_axle):
        """PDM's ``get_current_roadblock_candidates``: (best roadblock id, all candidate roadblock ids)."""
        x, y, heading = rear_axle
        point = shapely.Point(x, y)
        edges = list(self.map_api.lanes.values()) + list(self.map_api.lane_connectors.values())
        if not edges:
            return None, []
        dist = shapely.distance(np.array([e.polygon for e in edges]), point)
        near = np.nonzero(dist <= CANDIDATE_RADIUS)[0]
        if len(near) == 0:
            lanes_n = len(self.map_api.lanes)
            near = [
                k
                for k in (
                    np.argmin(dist[:lanes_n]) if lanes_n else None,
                    lanes_n + np.argmin(dist[lanes_n:]) if len(edges) > lanes_n else None,
                )
                if k is not None
            ]
        blocks = _dedupe(edges[k].roadblock_id for k in near)
        best, best_key = None, None
        for rb in blocks:
            block = self._block(rb)
            if block is None:
                continue
            for edge_id in block.edge_ids:
                edge = self._edge(edge_id)
                if edge is None:
                    continue
                s, lateral = edge.baseline.project(np.array([[x, y]]))
                pose = edge.baseline.interpolate(s[0])
                heading_error = abs(float(normalize_angle(heading - pose[2])))
                displacement = abs(float(lateral[0]))
                if heading_error < HEADING_ERROR_THRESHOLD and displacement < DISPLACEMENT_THRESHOLD:
                    key = (rb not in self.index_of, displacement)
                    if best_key is None or key < best_key:
                        best, best_key = rb, key
        if best is None and blocks:
            best = blocks[0]
        return best, blocks

    def _bfs(self, start: str, targets: set[str], depth: int, forward: bool) -> list[str] | None:
        """Shortest roadblock path from ``start`` to any of ``targets`` within ``depth`` hops (inclusive ends)."""
        queue = deque([(start, [start])])
        seen = {start}
        while queue:
            node, path = queue.popleft()
            if node in targets and node != start:
                return path
            if len(path) > depth:
                continue
            block = self._block(node)
            if block is None:
                continue
            for nxt in block.outgoing_ids if forward else block.incoming_ids:
                nxt = str(nxt)
                if nxt not in seen:
                    seen.add(nxt)
                    queue.append((nxt, path + [nxt]))
        return None

    def _connect_start(self, ids: list[str], start: str, candidates: list[str]) -> list[str]:
        back = self._bfs(ids[0], set(candidates), BACKWARD_DEPTH, forward=False)
        if back is not None:
            return list(reversed(back[1:])) + ids
        forward = self._bfs(start, set(ids[:3]), FORWARD_DEPTH, forward=True)
        if forward is not None:
            return forward[:-1] + ids[ids.index(forward[-1]) :]
        return ids

    def _fill_gaps(self, ids: list[str]) -> list[str]:
        out = [ids[0]]
        for nxt in ids[1:]:
            prev_block = self._block(out[-1])
            if prev_block is not None and nxt not in {str(i) for i in prev_block.outgoing_ids}:
                bridge = self._bfs(out[-1], {nxt}, FORWARD_DEPTH, forward=True)
                if bridge is not None:
                    out.extend(bridge[1:-1])
            out.append(nxt)
        return _dedupe(out)

    def _remove_loops(self, ids: list[str]) -> list[str]:
        seen_connectors = []
        for k, rb in enumerate(ids):
            block = self._block(rb)
            if not getattr(block, 'is_connector', False):
                continue
            if any(shapely.intersection(block.polygon, p).area > LOOP_OVERLAP_AREA for p in seen_connectors):
                return ids[:k]
            seen_connectors.append(block.polygon)
        return ids

    # -- centerline -------------------------------------------------------------------------------------
    def centerline_lanes(self, start_lane: str, search_depth: int = SEARCH_DEPTH) -> list[str]:
        """Dijkstra over route lanes from ``start_lane`` to the roadblock ``search_depth`` ahead."""
        start_edge = self._edge(start_lane)
        start_rb = self.index_of.get(start_edge.roadblock_id, 0)
        window = self.roadblock_ids[start_rb : start_rb + search_depth + 1]
        target_rb = window[-1]
        window_set = set(window)
        # (cost, depth, lane, path); the start costs 1 as in PDM's Dijkstra
        heap = [(1.0, 0, start_lane, (start_lane,))]
        best_cost: dict[str, float] = {start_lane: 1.0}
        deepest: tuple[int, float, tuple[str, ...]] = (0, 1.0, (start_lane,))
        while heap:
            cost, depth, lane, path = heapq.heappop(heap)
            if cost > best_cost.get(lane, np.inf):
                continue
            edge = self._edge(lane)
            if (edge.roadblock_id == target_rb and lane != start_lane) or (
                edge.roadblock_id == target_rb and len(window) == 1
            ):
                return list(path)
            if depth > deepest[0] or (depth == deepest[0] and cost < deepest[1]):
                deepest = (depth, cost, path)
            for nxt in edge.outgoing_ids:
                nxt = str(nxt)
                nxt_edge = self._edge(nxt) if nxt in self.lane_set else None
                if nxt_edge is None or nxt_edge.roadblock_id not in window_set:
                    continue
                new_cost = cost + nxt_edge.baseline.length
                if new_cost < best_cost.get(nxt, np.inf):
                    best_cost[nxt] = new_cost
                    heapq.heappush(heap, (new_cost, depth + 1, nxt, path + (nxt,)))
        return list(deepest[2])

    def centerline(self, lane_ids: list[str]) -> Polyline:
        """Concatenated baselines (joint duplicates are dropped by Polyline)."""
        baselines = [self._edge(i).baseline for i in lane_ids]
        xy = np.concatenate([b.xy for b in baselines])
        heading = np.concatenate([b.heading for b in baselines])
        return Polyline(xy, np.unwrap(heading))
