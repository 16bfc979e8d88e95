"""nuPlan's route bookkeeping (``route_extractor.py``, ``ego_lane_change.py``) on lane-graph edge ids.

A "route object" list at one step is a list of edge ids (lanes or lane connectors): the lane containing the
point if there is one, otherwise every lane connector containing it. Point-in-edge queries are batched once
per trajectory (``MapAPI.edges_containing``); the step-by-step candidate logic of the devkit then runs on
those id sets, so it costs set operations, not geometry.

What the metrics need from here:
- ``driven_route(points)``: the devkit's ``get_route`` (ego centres -> edges per step);
- ``corners_route(corners)``: ``extract_corners_route`` (each footprint corner -> edges);
- ``common_or_connected(corners_route)``: per step the set of common / connected edges of the 4 corners,
  ``set()`` when every corner is off the lane graph and None when the corners disagree;
- ``simplified_route`` and ``roadblock_chain``: the expert route as unique consecutive roadblocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from lilo_common.geometry import Polyline

#: The devkit keeps a previous lane connector when the point is still this close to it [m].
PROXIMAL_CONNECTOR_DISTANCE = 5.0


class RouteMap:
    """The lane-graph queries of the route bookkeeping, on top of a MapAPI."""

    def __init__(self, map_api):
        self.map = map_api

    def edge(self, edge_id: str):
        return self.map.edge(edge_id)

    def is_connector(self, edge_id: str) -> bool:
        return bool(self.map.edge(edge_id).is_connector)

    def containing(self, points: np.ndarray) -> list[list[str]]:
        """Edge ids (lanes and connectors) containing each point."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(points):
            return []
        return [list(ids) for ids in self.map.edges_containing(points)]

    def current_route_objects(self, contained: list[str]) -> list[str]:
        """``get_current_route_objects``: the first lane containing the point, else all its connectors."""
        lanes = [e for e in contained if not self.is_connector(e)]
        if lanes:
            return [lanes[0]]
        return [e for e in contained if self.is_connector(e)]

    def with_candidates(self, contained: list[str], candidates: list[str]) -> list[str]:
        """``get_route_obj_with_candidates``: candidates containing the point, else (one candidate only) its
        outgoing edges containing the point."""
        inside = set(contained)
        found = [c for c in candidates if c in inside]
        if not found and len(candidates) == 1:
            found = [o for o in self.edge(candidates[0]).outgoing_ids if o in inside]
        return found

    # ------------------------------------------------------------------------------------------ routes
    def driven_route(self, points: np.ndarray) -> list[list[str]]:
        """``get_route``: the edges of each point of a path, with the devkit's candidate and culling rules."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        contained = self.containing(points)
        in_intersection = None
        route: list[list[str]] = []
        current: list[str] = []
        for i, point in enumerate(points):
            if current:
                current = self.with_candidates(contained[i], current)
            if not current:
                current = self.current_route_objects(contained[i])
                if i > 1 and route[-1] and self.is_connector(route[-1][0]):
                    if current:
                        keep_previous = self.is_connector(current[0])
                    else:
                        if in_intersection is None:
                            in_intersection = np.asarray(self.map.is_in_layer(points, 'intersections'), bool)
                        keep_previous = bool(in_intersection[i])
                    if keep_previous:
                        pt = shapely.Point(point)
                        close = [
                            e
                            for e in route[-1]
                            if shapely.distance(self.edge(e).polygon, pt) < PROXIMAL_CONNECTOR_DISTANCE
                        ]
                        if close:
                            current = close
            route.append(current)
        return self.remove_extra_lane_connectors(route)

    def remove_extra_lane_connectors(self, route: list[list[str]]) -> list[list[str]]:
        """Going backwards, replace steps holding several connectors by the one(s) the ego ends up in."""
        rev = route[::-1]
        for ind, original in enumerate(list(rev)):
            if ind == 0 or len(original) <= 1:
                continue
            later = rev[ind - 1]
            if len(original) > len(later) and all(e in original for e in later):
                rev[ind] = later
            if later and not self.is_connector(later[0]):
                incoming = set(self.edge(later[0]).incoming_ids)
                keep = [e for e in original if e in incoming]
                if keep:
                    rev[ind] = keep
        return rev[::-1]

    def corners_route(self, corners: np.ndarray) -> list[tuple[list[str], ...]]:
        """``extract_corners_route``: per step, the edges of each footprint corner (FL, RL, RR, FR)."""
        corners = np.asarray(corners, dtype=float)
        n = len(corners)
        contained = self.containing(corners.reshape(-1, 2))
        out: list[tuple[list[str], ...]] = []
        candidates: list[str] = []
        for i in range(n):
            next_candidates: list[str] = []
            per_corner = []
            for c in range(4):
                cont = contained[4 * i + c]
                objs = self.with_candidates(cont, candidates) if candidates else []
                if not objs:
                    objs = self.current_route_objects(cont)
                    # The devkit seeds the candidate set at index 1 (its comment says "the first pose").
                    if i == 1:
                        candidates += [o for o in objs if o not in candidates]
                next_candidates += [o for o in objs if o not in next_candidates]
                per_corner.append(objs)
            out.append(tuple(per_corner))
            candidates = next_candidates
        return out

    def _connecting(self, corners: tuple[list[str], ...]) -> set[str]:
        """``get_connecting_route_object``: rear corners same-or-outgoing, front corners same-or-incoming."""
        fl, rl, rr, fr = (set(c) for c in corners)

        def outgoing(ids):
            return {o for e in ids for o in self.edge(e).outgoing_ids}

        def incoming(ids):
            return {o for e in ids for o in self.edge(e).incoming_ids}

        rr_or_out = rr | outgoing(rr)
        rl_or_out = rl | outgoing(rl)
        rear = (rl & rr_or_out) | (rr & rl_or_out)
        if not rear:
            return set()
        fl_rr = (fl | incoming(fl)) & rr_or_out
        fr_rl = (fr | incoming(fr)) & rl_or_out
        return fl_rr & fr_rl

    def common_or_connecting(self, corners: tuple[list[str], ...]) -> set[str] | None:
        """``extract_common_or_connecting_route_objs`` for one step."""
        empty = [not c for c in corners]
        if all(empty):
            return set()
        if any(empty):
            return None
        common = set.intersection(*(set(c) for c in corners))
        if common:
            return common
        connecting = self._connecting(corners)
        return connecting or None

    def common_or_connected(self, corners_route: list[tuple[list[str], ...]]) -> list[set[str] | None]:
        """Per step; recomputed only when the corners' edges change (as the devkit does)."""
        out: list[set[str] | None] = []
        prev = None
        value = None
        for corners in corners_route:
            if prev is None or corners != prev:
                value = self.common_or_connecting(corners)
            out.append(value)
            prev = corners
        return out


def in_common_or_connected(common: list[set[str] | None]) -> np.ndarray:
    """Steps where all four corners share or connect lane objects (a non-empty set)."""
    return np.array([bool(c) for c in common], dtype=bool)


def simplified_route(route: list[list[str]]) -> list[list[str]]:
    """``get_route_simplified``: drop empty steps and steps sharing an edge with the previous kept one."""
    kept: list[list[str]] = []
    for objs in route:
        if not objs:
            continue
        if not kept or not (set(kept[-1]) & set(objs)):
            kept.append(objs)
    return kept


@dataclass(frozen=True)
class RouteBlock:
    """One link of the devkit's RouteRoadBlockLinkedList: a roadblock (or connector) and a baseline."""

    roadblock_id: str
    polygon: shapely.Geometry
    baseline: Polyline


def roadblock_chain(route_map: RouteMap, simplified: list[list[str]]) -> list[RouteBlock]:
    """``get_route_baseline_roadblock_linkedlist``: unique consecutive roadblocks with the baseline of the
    first route object that entered each."""
    chain: list[RouteBlock] = []
    prev = None
    for objs in simplified:
        edge = route_map.edge(objs[0])
        if edge.roadblock_id != prev:
            prev = edge.roadblock_id
            block = route_map.map.roadblock_like(edge.roadblock_id)
            chain.append(RouteBlock(edge.roadblock_id, block.polygon, edge.baseline))
    return chain
