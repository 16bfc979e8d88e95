"""Network -> :class:`MapData` with nuPlan's layers and columns (reference section 2.4)."""

from __future__ import annotations

import itertools

import shapely

from lilo_common.maps.map_data import LAYER_COLUMNS, STOP_PED_CROSSING, STOP_TRAFFIC_LIGHT, Feature, MapData
from lilo_scenarios.network import Network

#: Fids of features that have no network object of their own (baseline paths, connector polygons).
_EXTRA_FID_BASE = 1_000_000


def network_to_map(net: Network) -> MapData:
    extra = itertools.count(_EXTRA_FID_BASE)
    layers: dict[str, list[Feature]] = {name: [] for name in LAYER_COLUMNS}
    for e in sorted(net.edges.values(), key=lambda e: e.id):
        line = e.baseline.linestring()
        if e.kind == 'lane':
            layers['lanes_polygons'].append(
                Feature(
                    str(e.id),
                    e.polygon,
                    {
                        'lane_fid': e.id,
                        'lane_group_fid': e.roadblock,
                        'lane_index': e.lane_index,
                        'left_boundary_fid': e.left_boundary,
                        'right_boundary_fid': e.right_boundary,
                        'speed_limit_mps': float(e.speed_limit),
                    },
                )
            )
            layers['baseline_paths'].append(
                Feature(str(next(extra)), line, {'lane_fid': e.id, 'lane_connector_fid': None})
            )
        else:
            stops = '' if e.stop_line is None else str(e.stop_line)
            layers['lane_connectors'].append(
                Feature(
                    str(e.id),
                    line,
                    {
                        'exit_lane_fid': e.predecessors[0],
                        'entry_lane_fid': e.successors[0],
                        'lane_group_connector_fid': e.roadblock,
                        'speed_limit_mps': float(e.speed_limit),
                        'traffic_light_stop_line_fids': stops,
                        'intersection_fid': e.intersection,
                    },
                )
            )
            layers['gen_lane_connectors_scaled_width_polygons'].append(
                Feature(
                    str(next(extra)),
                    e.polygon,
                    {
                        'lane_connector_fid': e.id,
                        'left_boundary_fid': e.left_boundary,
                        'right_boundary_fid': e.right_boundary,
                    },
                )
            )
            layers['baseline_paths'].append(
                Feature(str(next(extra)), line, {'lane_fid': None, 'lane_connector_fid': e.id})
            )
    for bid, line in sorted(net.boundaries.items()):
        layers['boundaries'].append(Feature(str(bid), line.linestring(), {}))
    for rb in sorted(net.roadblocks.values(), key=lambda r: r.id):
        if rb.road >= 0:
            layers['lane_groups_polygons'].append(Feature(str(rb.id), rb.polygon, {}))
        else:
            layers['lane_group_connectors'].append(
                Feature(
                    str(rb.id),
                    rb.polygon,
                    {
                        'from_lane_group_fid': rb.from_roadblock,
                        'to_lane_group_fid': rb.to_roadblock,
                        'intersection_fid': rb.intersection,
                    },
                )
            )
    for sid, poly in sorted(net.stop_lines.items()):
        layers['stop_polygons'].append(Feature(str(sid), poly, {'stop_polygon_type_fid': STOP_TRAFFIC_LIGHT}))
    for cw in sorted(net.crosswalks.values(), key=lambda c: c.id):
        layers['crosswalks'].append(Feature(str(cw.id), cw.polygon, {}))
        if cw.intersection is None:
            # Mid-block crossings get a pedestrian stop polygon on each lane before them.
            for rb_id in cw.roadblocks:
                for lane_id in net.roadblocks[rb_id].lanes:
                    lane = net.edges[lane_id]
                    s, _ = lane.baseline.project(cw.polygon.centroid.coords[0])
                    p0 = lane.baseline.interpolate(max(float(s[0]) - 4.5, 0.0))
                    p1 = lane.baseline.interpolate(max(float(s[0]) - 2.5, 0.0))
                    stop = shapely.LineString([p0[:2], p1[:2]]).buffer(lane.width / 2, cap_style='flat')
                    layers['stop_polygons'].append(
                        Feature(str(next(extra)), stop, {'stop_polygon_type_fid': STOP_PED_CROSSING})
                    )
    for inter in sorted(net.intersections.values(), key=lambda i: i.id):
        layers['intersections'].append(Feature(str(inter.id), inter.polygon, {}))
    for bay in sorted(net.bays.values(), key=lambda b: b.id):
        layers['carpark_areas'].append(Feature(str(bay.id), bay.polygon, {}))
    for walk in net.walkways:
        layers['walkways'].append(Feature(str(next(extra)), walk, {}))
    for road in net.roads:
        layers['road_segments'].append(Feature(str(next(extra)), road.segment, {}))
    meta = {
        'projectedCoordSystem': f'EPSG:{net.epsg}',
        'generator': 'lilo_scenarios',
        'version': net.version,
    }
    return MapData(net.name, net.version, layers, meta)
