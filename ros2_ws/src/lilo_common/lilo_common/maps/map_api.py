"""nuPlan map API over a :class:`MapData`: map objects, the lane graph and vectorised spatial queries.

Layer-to-object mapping follows nuPlan's ``NuPlanMap`` (reference section 2.3/2.4): lanes from
``lanes_polygons`` + ``baseline_paths`` + ``boundaries``; lane connectors from ``lane_connectors`` with their
polygons in ``gen_lane_connectors_scaled_width_polygons``; roadblocks = ``lane_groups_polygons``; roadblock
connectors = ``lane_group_connectors``; the drivable area = road_segments + intersections +
generic_drivable_areas + carpark_areas. Every spatial layer gets one shapely STRtree, built when the API is
built; point queries take (N, 2) arrays and run in C through shapely.

"Point in layer" means strictly inside one of the layer's polygons (shapely ``within``), as nuPlan's geopandas
``contains`` row by row; the drivable area is queried piece by piece the same way.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely

from lilo_common.errors import DataError
from lilo_common.geometry import Polyline
from lilo_common.maps.map_data import STOP_UNKNOWN, MapData
from lilo_common.maps.map_objects import (
    Edge,
    Lane,
    LaneConnector,
    PolygonObject,
    Roadblock,
    RoadblockConnector,
    StopLine,
)

#: File in the maps root that lists each location's map version (nuPlan's name for it).
MAPS_JSON = 'nuplan-maps-v1.0.json'

#: Layers the spatial queries accept.
QUERY_LAYERS = (
    'drivable_area',
    'lanes',
    'lane_connectors',
    'roadblocks',
    'roadblock_connectors',
    'crosswalks',
    'intersections',
    'stop_lines',
    'carpark_areas',
    'walkways',
)

DRIVABLE_AREA_LAYERS = ('road_segments', 'intersections', 'generic_drivable_areas', 'carpark_areas')


def fid_str(value) -> str | None:
    """A feature reference as nuPlan's string id; None for NULL / NaN / empty (real maps hold all three)."""
    if value is None:
        return None
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if value.is_integer():
            return str(int(value))
    text = str(value).strip()
    return text or None


def _speed_limit(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def _stop_type(value) -> int:
    return STOP_UNKNOWN if value is None or (isinstance(value, float) and math.isnan(value)) else int(value)


@dataclass(slots=True)
class _Layer:
    """One queryable layer: object ids aligned with their geometries and the STRtree over them."""

    ids: list[str]
    geoms: np.ndarray
    tree: shapely.STRtree
    _prepared: bool = False

    @classmethod
    def build(cls, ids: list[str], geoms: list) -> _Layer:
        arr = np.empty(len(geoms), dtype=object)
        arr[:] = geoms
        return cls(list(ids), arr, shapely.STRtree(arr))

    def containing(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point index, object index) of every (N, 2) point strictly inside an object (shapely ``within``).

        The tree gives the bounding-box candidates, the prepared objects test them (``contains_xy``, the
        same DE-9IM predicate with the operands swapped): a tree query with ``predicate='within'`` prepares
        the *points* instead and cost a third of the CLS-NR metrics' time."""
        point_idx, geom_idx = self.tree.query(shapely.points(xy))
        if len(point_idx) == 0:
            return point_idx, geom_idx
        if not self._prepared:
            shapely.prepare(self.geoms)
            self._prepared = True
        inside = shapely.contains_xy(self.geoms[geom_idx], xy[point_idx, 0], xy[point_idx, 1])
        return point_idx[inside], geom_idx[inside]


class MapAPI:
    """The vector map of one location. Build once per map (see :func:`get_map_api`)."""

    def __init__(self, map_data: MapData):
        self.map_data = map_data
        self.name = map_data.name
        self.version = map_data.version
        self.lanes: dict[str, Lane] = {}
        self.lane_connectors: dict[str, LaneConnector] = {}
        self.roadblocks: dict[str, Roadblock] = {}
        self.roadblock_connectors: dict[str, RoadblockConnector] = {}
        self.crosswalks = self._polygons('crosswalks')
        self.intersections = self._polygons('intersections')
        self.walkways = self._polygons('walkways')
        self.carpark_areas = self._polygons('carpark_areas')
        self.stop_lines: dict[str, StopLine] = {
            f.fid: StopLine(f.fid, f.geometry, _stop_type(f.properties.get('stop_polygon_type_fid')))
            for f in map_data.layer('stop_polygons')
        }
        self._build_edges()
        self._build_roadblocks()
        drivable = [(f.fid, f.geometry) for name in DRIVABLE_AREA_LAYERS for f in map_data.layer(name)]
        self._layers = {
            'drivable_area': _Layer.build([i for i, _ in drivable], [g for _, g in drivable]),
            'lanes': _Layer.build(list(self.lanes), [o.polygon for o in self.lanes.values()]),
            'lane_connectors': _Layer.build(
                list(self.lane_connectors), [o.polygon for o in self.lane_connectors.values()]
            ),
            'roadblocks': _Layer.build(list(self.roadblocks), [o.polygon for o in self.roadblocks.values()]),
            'roadblock_connectors': _Layer.build(
                list(self.roadblock_connectors), [o.polygon for o in self.roadblock_connectors.values()]
            ),
            'crosswalks': self._polygon_layer(self.crosswalks),
            'intersections': self._polygon_layer(self.intersections),
            'stop_lines': self._polygon_layer(self.stop_lines),
            'carpark_areas': self._polygon_layer(self.carpark_areas),
            'walkways': self._polygon_layer(self.walkways),
        }
        # Lanes first, then connectors, each in layer order: the order edges_containing reports them in.
        self._edges = _Layer.build(
            self._layers['lanes'].ids + self._layers['lane_connectors'].ids,
            list(self._layers['lanes'].geoms) + list(self._layers['lane_connectors'].geoms),
        )

    @cached_property
    def drivable_area(self) -> shapely.Geometry:
        """The union of the drivable-area pieces, prepared (built on first use: slow on big real maps)."""
        area = shapely.union_all(self._layers['drivable_area'].geoms)
        shapely.prepare(area)
        return area

    # ----------------------------------------------------------------------------------- construction
    def _polygons(self, layer: str) -> dict[str, PolygonObject]:
        return {f.fid: PolygonObject(f.fid, f.geometry) for f in self.map_data.layer(layer)}

    @staticmethod
    def _polygon_layer(objects: dict) -> _Layer:
        return _Layer.build(list(objects), [o.polygon for o in objects.values()])

    def _boundaries(self) -> dict[str, Polyline]:
        return {
            f.fid: Polyline(shapely.get_coordinates(f.geometry))
            for f in self.map_data.layer('boundaries')
            if not f.geometry.is_empty
        }

    def _build_edges(self) -> None:
        md = self.map_data
        lane_baselines: dict[str, shapely.Geometry] = {}
        connector_baselines: dict[str, shapely.Geometry] = {}
        for f in md.layer('baseline_paths'):
            lane, conn = fid_str(f.properties.get('lane_fid')), fid_str(f.properties.get('lane_connector_fid'))
            if lane is not None:
                lane_baselines[lane] = f.geometry
            elif conn is not None:
                connector_baselines[conn] = f.geometry
        boundaries = self._boundaries()

        def baseline(table: dict, fid: str, kind: str) -> Polyline:
            geom = table.get(fid)
            if geom is None or geom.is_empty:
                raise DataError(f'map {self.name}: {kind} {fid} has no baseline in layer baseline_paths')
            return Polyline(shapely.get_coordinates(geom))

        group_index: dict[str, dict[int, str]] = {}
        for f in md.layer('lanes_polygons'):
            p = f.properties
            lane_id = f.fid
            group = fid_str(p.get('lane_group_fid'))
            index = p.get('lane_index')
            index = None if index is None or (isinstance(index, float) and math.isnan(index)) else int(index)
            self.lanes[lane_id] = Lane(
                id=lane_id,
                roadblock_id=group,
                polygon=f.geometry,
                baseline=baseline(lane_baselines, lane_id, 'lane'),
                speed_limit_mps=_speed_limit(p.get('speed_limit_mps')),
                lane_index=index,
                left_boundary=boundaries.get(fid_str(p.get('left_boundary_fid'))),
                right_boundary=boundaries.get(fid_str(p.get('right_boundary_fid'))),
            )
            if group is not None and index is not None:
                group_index.setdefault(group, {})[index] = lane_id
        for lane in self.lanes.values():
            if lane.roadblock_id in group_index and lane.lane_index is not None:
                same = group_index[lane.roadblock_id]
                lane.left_neighbor_id = same.get(lane.lane_index - 1)
                lane.right_neighbor_id = same.get(lane.lane_index + 1)

        polygons: dict[str, tuple] = {}
        for f in md.layer('gen_lane_connectors_scaled_width_polygons'):
            conn = fid_str(f.properties.get('lane_connector_fid'))
            if conn is not None:
                polygons[conn] = (f.geometry, f.properties)
        for f in md.layer('lane_connectors'):
            p = f.properties
            conn_id = f.fid
            if conn_id not in polygons:
                raise DataError(
                    f'map {self.name}: lane connector {conn_id} has no polygon in layer '
                    'gen_lane_connectors_scaled_width_polygons'
                )
            polygon, poly_props = polygons[conn_id]
            exit_lane, entry_lane = fid_str(p.get('exit_lane_fid')), fid_str(p.get('entry_lane_fid'))
            stops = [s.strip() for s in str(p.get('traffic_light_stop_line_fids') or '').split(',')]
            self.lane_connectors[conn_id] = LaneConnector(
                id=conn_id,
                roadblock_id=fid_str(p.get('lane_group_connector_fid')),
                polygon=polygon,
                baseline=baseline(connector_baselines, conn_id, 'lane connector'),
                speed_limit_mps=_speed_limit(p.get('speed_limit_mps')),
                incoming_ids=[exit_lane] if exit_lane in self.lanes else [],
                outgoing_ids=[entry_lane] if entry_lane in self.lanes else [],
                stop_line_ids=[fid_str(s) for s in stops if fid_str(s) is not None],
                intersection_id=fid_str(p.get('intersection_fid')),
                left_boundary=boundaries.get(fid_str(poly_props.get('left_boundary_fid'))),
                right_boundary=boundaries.get(fid_str(poly_props.get('right_boundary_fid'))),
            )
            if exit_lane in self.lanes:
                self.lanes[exit_lane].outgoing_ids.append(conn_id)
            if entry_lane in self.lanes:
                self.lanes[entry_lane].incoming_ids.append(conn_id)

    def _build_roadblocks(self) -> None:
        md = self.map_data
        for f in md.layer('lane_groups_polygons'):
            self.roadblocks[f.fid] = Roadblock(f.fid, f.geometry)
        for f in md.layer('lane_group_connectors'):
            p = f.properties
            src, dst = fid_str(p.get('from_lane_group_fid')), fid_str(p.get('to_lane_group_fid'))
            self.roadblock_connectors[f.fid] = RoadblockConnector(
                f.fid,
                f.geometry,
                incoming_ids=[src] if src in self.roadblocks else [],
                outgoing_ids=[dst] if dst in self.roadblocks else [],
                intersection_id=fid_str(p.get('intersection_fid')),
            )
            if src in self.roadblocks:
                self.roadblocks[src].outgoing_ids.append(f.fid)
            if dst in self.roadblocks:
                self.roadblocks[dst].incoming_ids.append(f.fid)
        by_index = sorted(self.lanes.values(), key=lambda la: (la.lane_index is None, la.lane_index or 0))
        for lane in by_index:
            if lane.roadblock_id in self.roadblocks:
                self.roadblocks[lane.roadblock_id].edge_ids.append(lane.id)
        for conn in self.lane_connectors.values():
            if conn.roadblock_id in self.roadblock_connectors:
                self.roadblock_connectors[conn.roadblock_id].edge_ids.append(conn.id)

    # ------------------------------------------------------------------------------------- look-ups
    def edge(self, edge_id: str) -> Edge:
        """The lane or lane connector with this id."""
        edge_id = str(edge_id)
        obj = self.lanes.get(edge_id) or self.lane_connectors.get(edge_id)
        if obj is None:
            raise DataError(f'map {self.name}: no lane or lane connector with id {edge_id!r}')
        return obj

    def roadblock_like(self, block_id: str) -> Roadblock | RoadblockConnector:
        """The roadblock or roadblock connector with this id (route ids name either)."""
        block_id = str(block_id)
        obj = self.roadblocks.get(block_id) or self.roadblock_connectors.get(block_id)
        if obj is None:
            raise DataError(f'map {self.name}: no roadblock or roadblock connector with id {block_id!r}')
        return obj

    # ---------------------------------------------------------------------------------- spatial queries
    def _layer(self, layer: str) -> _Layer:
        try:
            return self._layers[layer]
        except KeyError:
            raise ValueError(f'unknown map layer {layer!r}; expected one of {", ".join(QUERY_LAYERS)}') from None

    @staticmethod
    def _points(points) -> np.ndarray:
        return shapely.points(np.atleast_2d(np.asarray(points, dtype=float))[:, :2])

    def edges_containing(self, points) -> list[list[str]]:
        """For each (N, 2) point, the ids of the lanes and then lane connectors that contain it."""
        xy = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
        hits = [[] for _ in range(len(xy))]
        point_idx, edge_idx = self._edges.containing(xy)
        order = np.lexsort((edge_idx, point_idx))
        ids = self._edges.ids
        for p, e in zip(point_idx[order], edge_idx[order]):
            hits[p].append(ids[e])
        return hits

    def is_in_layer(self, points, layer: str) -> np.ndarray:
        """(N,) bool: whether each point lies inside some object of ``layer``."""
        xy = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
        inside = np.zeros(len(xy), dtype=bool)
        point_idx, _ = self._layer(layer).containing(xy)
        inside[point_idx] = True
        return inside

    def distance_to_layer(self, points, layer: str) -> np.ndarray:
        """(N,) distance from each point to the nearest object of ``layer`` (0 inside; inf if empty)."""
        pts = self._points(points)
        lay = self._layer(layer)
        out = np.full(len(pts), np.inf)
        if len(lay.ids):
            (point_idx, _), dist = lay.tree.query_nearest(pts, return_distance=True, all_matches=False)
            out[point_idx] = dist
        return out

    def objects_within(self, xy, radius: float, layer: str) -> list[str]:
        """Ids (layer order) of the objects of ``layer`` within ``radius`` metres of the point ``xy``."""
        lay = self._layer(layer)
        idx = lay.tree.query(shapely.Point(float(xy[0]), float(xy[1])), predicate='dwithin', distance=radius)
        return [lay.ids[i] for i in np.sort(idx)]

    def nearest_edges(self, points) -> tuple[list[str | None], np.ndarray]:
        """Nearest lane or connector (polygon distance; ties: lanes first) of each point, and the distance."""
        pts = self._points(points)
        ids: list[str | None] = [None] * len(pts)
        dist = np.full(len(pts), np.inf)
        if not self._edges.ids:
            return ids, dist
        (point_idx, edge_idx), d = self._edges.tree.query_nearest(pts, return_distance=True, all_matches=True)
        # all_matches returns every equidistant edge; keep the first in edge order for each point.
        order = np.lexsort((edge_idx, point_idx))
        point_idx, edge_idx, d = point_idx[order], edge_idx[order], d[order]
        first = np.ones(len(point_idx), dtype=bool)
        first[1:] = point_idx[1:] != point_idx[:-1]
        for p, e, dd in zip(point_idx[first], edge_idx[first], d[first]):
            ids[p], dist[p] = self._edges.ids[e], dd
        return ids, dist

    def nearest_edge(self, xy) -> tuple[str | None, float]:
        """The lane or lane connector nearest to ``xy`` and its distance (0 when inside)."""
        ids, dist = self.nearest_edges(np.asarray(xy, dtype=float)[None, :2])
        return ids[0], float(dist[0])


# --------------------------------------------------------------------------------------- map loading
_CACHE: dict[tuple[str, str], MapAPI] = {}
_CACHE_LOCK = threading.Lock()


def map_versions(maps_root) -> dict[str, str]:
    """location -> version from the maps json; locations found only as folders are added (first version)."""
    root = Path(maps_root)
    versions: dict[str, str] = {}
    json_path = root / MAPS_JSON
    if json_path.is_file():
        try:
            data = json.loads(json_path.read_text())
            versions = {str(k): str(v['version']) for k, v in data.items()}
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise DataError(f'{json_path}: not a valid maps json ({{location: {{"version": ...}}}}): {exc}') from None
    if root.is_dir():
        for gpkg in sorted(root.glob('*/*/map.gpkg')):
            versions.setdefault(gpkg.parent.parent.name, gpkg.parent.name)
    return versions


def map_path(maps_root, map_name: str) -> Path:
    """maps_root/<location>/<version>/map.gpkg of a map name; DataError naming the known maps otherwise."""
    if maps_root is None:
        raise DataError(f'map {map_name!r}: no maps root given')
    versions = map_versions(maps_root)
    if map_name not in versions:
        known = ', '.join(sorted(versions)) or 'none'
        raise DataError(f'unknown map {map_name!r} in maps root {maps_root} (known maps: {known})')
    return Path(maps_root) / map_name / versions[map_name] / 'map.gpkg'


def get_map_api(maps_root, map_name: str) -> MapAPI:
    """The map API of ``map_name``, read from ``maps_root`` once per process and cached."""
    key = (str(Path(maps_root).resolve()) if maps_root is not None else '', str(map_name))
    with _CACHE_LOCK:
        api = _CACHE.get(key)
        if api is None:
            from lilo_common.maps.gpkg import read_gpkg

            api = MapAPI(read_gpkg(map_path(maps_root, map_name)))
            _CACHE[key] = api
        return api


def clear_map_cache() -> None:
    """Forget the cached maps (tests that rewrite a maps root in place)."""
    with _CACHE_LOCK:
        _CACHE.clear()
