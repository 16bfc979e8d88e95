"""In-memory form of a nuPlan GeoPackage map: named layers of features, with nuPlan's layer and column names.

The generator builds a :class:`MapData`, the GeoPackage writer writes one and the reader returns one; the map
API is built on top of it. Feature ids are the GeoPackage FIDs as strings, as nuPlan's map API uses them.
Columns per layer follow the nuPlan devkit (reference: nuplan-format-and-metrics.md, section 2.4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import shapely

#: layer name -> {column: python type}; the minimum each layer carries (real maps may carry more).
LAYER_COLUMNS: dict[str, dict[str, type]] = {
    'lanes_polygons': {
        'lane_fid': int,
        'lane_group_fid': int,
        'lane_index': int,
        'left_boundary_fid': int,
        'right_boundary_fid': int,
        'speed_limit_mps': float,
    },
    'lane_connectors': {
        'exit_lane_fid': int,
        'entry_lane_fid': int,
        'lane_group_connector_fid': int,
        'speed_limit_mps': float,
        'traffic_light_stop_line_fids': str,
        'intersection_fid': int,
    },
    'gen_lane_connectors_scaled_width_polygons': {
        'lane_connector_fid': int,
        'left_boundary_fid': int,
        'right_boundary_fid': int,
    },
    'baseline_paths': {'lane_fid': int, 'lane_connector_fid': int},
    'boundaries': {},
    'lane_groups_polygons': {},
    'lane_group_connectors': {'from_lane_group_fid': int, 'to_lane_group_fid': int, 'intersection_fid': int},
    'stop_polygons': {'stop_polygon_type_fid': int},
    'crosswalks': {},
    'intersections': {},
    'walkways': {},
    'carpark_areas': {},
    'generic_drivable_areas': {},
    'road_segments': {},
}

#: Geometry type of each layer, as written to gpkg_geometry_columns.
LAYER_GEOMETRY: dict[str, str] = {
    name: ('LINESTRING' if name in ('lane_connectors', 'baseline_paths', 'boundaries') else 'POLYGON')
    for name in LAYER_COLUMNS
}

#: nuPlan StopLineType values (stop_polygons.stop_polygon_type_fid).
STOP_PED_CROSSING, STOP_SIGN, STOP_TRAFFIC_LIGHT, STOP_TURN, STOP_YIELD, STOP_UNKNOWN = range(6)

#: Map locations and versions of nuPlan (maps_root/<location>/<version>/map.gpkg).
NUPLAN_MAP_VERSIONS = {
    'sg-one-north': '9.17.1964',
    'us-ma-boston': '9.12.1817',
    'us-nv-las-vegas-strip': '9.15.1915',
    'us-pa-pittsburgh-hazelwood': '9.17.1937',
}


@dataclass(slots=True)
class Feature:
    """One map feature: its fid (str), geometry and attribute columns."""

    fid: str
    geometry: shapely.Geometry
    properties: dict[str, Any] = field(default_factory=dict)


@dataclass(slots=True)
class MapData:
    """A whole map: ``layers[name]`` is the list of that layer's features.

    ``meta`` mirrors the gpkg ``meta`` layer (key -> value); ``meta['projectedCoordSystem']`` names the
    metric CRS (e.g. an EPSG:326xx UTM zone) that every geometry here is in.
    """

    name: str
    version: str
    layers: dict[str, list[Feature]] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)

    def layer(self, name: str) -> list[Feature]:
        return self.layers.get(name, [])
