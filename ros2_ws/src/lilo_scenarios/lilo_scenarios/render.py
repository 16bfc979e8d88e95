"""Draw one scenario to a PNG: the map around the ego, the agents at iteration 0 with their future paths,
the traffic lights, the expert path coloured by speed and, optionally, a planner's path. A vehicle that
stands still for the whole log (parked, double-parked, broken down) is drawn hatched and pale, so the
obstacle a scene is about stands out from the traffic; a legend names what is drawn.

Works on any :class:`lilo_common.scenario.Scenario` (synthetic or real nuPlan) through its map API, so
the evaluation report reuses :func:`render_scenario`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
import shapely
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from lilo_common.atomic import atomic_path
from lilo_common.geometry import box_corners
from lilo_common.state import AgentType, TrafficLightStatus
from lilo_common.vehicle import PACIFICA

_COLORS = {
    'background': '#f4f1ea',
    'walkway': '#dcd6cb',
    'road': '#5d6166',
    'intersection': '#686c72',
    'carpark': '#7f9f80',
    'crosswalk': '#f7f7f2',
    'lane': '#c9ccd1',
    'connector': '#9aa0a8',
    'ego': '#d62728',
    'vehicle': '#2f6db5',
    'standing': '#a9bdd6',
    'pedestrian': '#ff8c1a',
    'bicycle': '#8c4fd1',
    'static': '#e3c23a',
    'planner': '#e11fb4',
}
_LIGHT = {
    TrafficLightStatus.GREEN: '#2ecc40',
    TrafficLightStatus.YELLOW: '#ffdc00',
    TrafficLightStatus.RED: '#ff3b30',
    TrafficLightStatus.UNKNOWN: '#aaaaaa',
}


#: a vehicle that moves less than this over the whole log (m) is drawn as standing
STANDING_M = 0.5
#: the ``_COLORS`` key of each agent type (anything else is a static object); 'standing' is drawn hatched
_KIND = {AgentType.VEHICLE: 'vehicle', AgentType.PEDESTRIAN: 'pedestrian', AgentType.BICYCLE: 'bicycle'}
_HATCH = {'standing': '////'}


def _polys(geom) -> list[np.ndarray]:
    out = []
    for g in getattr(geom, 'geoms', [geom]):
        if isinstance(g, shapely.Polygon) and not g.is_empty:
            out.append(np.asarray(g.exterior.coords))
    return out


def _fill(ax, geoms, color, z, alpha=1.0, edge='none', lw=0.0):
    verts = [v for g in geoms for v in _polys(g)]
    if verts:
        ax.add_collection(
            PolyCollection(verts, facecolors=color, edgecolors=edge, linewidths=lw, alpha=alpha, zorder=z)
        )


def _window(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents (x, y) of the view: the ego's whole log window plus a margin, with an
    aspect ratio between 1:1.6 and 1.6:1 so long straight drives are shown wide rather than tiny."""
    xy = np.array([[s.x, s.y] for s in scenario.ego_states])
    lo, hi = xy.min(0), xy.max(0)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2 + 20.0, 30.0)
    half = np.maximum(half, half[::-1] / 1.6)
    return centre, half


def render_scenario(scenario, out_png, planner_path=None, title: str | None = None, dpi: int = 72) -> Path:
    """Write the PNG ``out_png`` (temp file, then rename) and return its path.

    ``planner_path``: optional (N, 2+) array of rear-axle positions a planner drove, drawn over the expert.
    """
    map_api = scenario.map_api
    centre, half = _window(scenario)
    radius = float(np.hypot(*half))
    fig, ax = plt.subplots(figsize=(11.0 * half[0] / half.max() + 1.2, 11.0 * half[1] / half.max() + 0.8))
    ax.set_facecolor(_COLORS['background'])
    within = {
        layer: map_api.objects_within(centre, radius, layer)
        for layer in (
            'lanes',
            'lane_connectors',
            'crosswalks',
            'intersections',
            'carpark_areas',
            'walkways',
            'roadblocks',
        )
    }
    _fill(ax, [map_api.walkways[i].polygon for i in within['walkways']], _COLORS['walkway'], 1)
    _fill(ax, [map_api.roadblock_like(i).polygon for i in within['roadblocks']], _COLORS['road'], 2)
    _fill(ax, [map_api.intersections[i].polygon for i in within['intersections']], _COLORS['intersection'], 2)
    _fill(
        ax,
        [map_api.carpark_areas[i].polygon for i in within['carpark_areas']],
        _COLORS['carpark'],
        3,
        edge='#e8efe3',
        lw=0.8,
    )
    _crosswalks(ax, [map_api.crosswalks[i].polygon for i in within['crosswalks']])
    lanes = [map_api.lanes[i] for i in within['lanes']]
    for lane in lanes:
        for bound in (lane.left_boundary, lane.right_boundary):
            if bound is not None:
                ax.plot(*bound.xy.T, color=_COLORS['lane'], lw=0.6, ls=(0, (4, 4)), zorder=4)
    ax.add_collection(
        LineCollection([ln.baseline.xy for ln in lanes], colors='#ffffff', linewidths=0.4, alpha=0.35, zorder=4)
    )
    _arrows(ax, lanes)
    lights = scenario.lights_at(0)
    conns = [map_api.lane_connectors[i] for i in within['lane_connectors']]
    ax.add_collection(
        LineCollection([c.baseline.xy for c in conns], colors=_COLORS['connector'], linewidths=0.4, alpha=0.6, zorder=4)
    )
    for c in conns:
        status = lights.get(c.id)
        if status is not None:
            # A stop bar across the lane where the connector starts, in the light's colour.
            x, y, h = c.baseline.interpolate(0.0)
            n = np.array([-np.sin(h), np.cos(h)]) * 1.5
            ax.plot(
                [x - n[0], x + n[0]],
                [y - n[1], y + n[1]],
                color=_LIGHT[status],
                lw=3.5,
                solid_capstyle='butt',
                zorder=5,
            )
    kinds = _agents(ax, scenario)
    _expert(ax, fig, scenario)
    if planner_path is not None:
        p = np.asarray(planner_path, dtype=float)
        ax.plot(p[:, 0], p[:, 1], color=_COLORS['planner'], lw=2.0, ls='--', zorder=9)
    _legend(ax, kinds, scenario.mission_goal is not None, planner_path is not None)
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_aspect('equal')
    # Ticks in metres from a round origin near the window centre (UTM coordinates are too long to read).
    x0, y0 = np.round(centre, -2)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f'{v - x0:.0f}'))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f'{v - y0:.0f}'))
    ax.set_xlabel(f'x - {x0:.0f} [m]', fontsize=8)
    ax.set_ylabel(f'y - {y0:.0f} [m]', fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title(title or f'{scenario.scenario_type}\n{scenario.map_name}  ·  token {scenario.token}', fontsize=10)
    fig.tight_layout()
    out = Path(out_png)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, facecolor=_COLORS['background'])
    plt.close(fig)
    return out


def _crosswalks(ax, polygons) -> None:
    """Zebra stripes: the crosswalk clipped by bands parallel to its walking direction."""
    for poly in polygons:
        rect = poly.minimum_rotated_rectangle
        c = np.asarray(rect.exterior.coords)[:4]
        e0, e1 = c[1] - c[0], c[2] - c[1]
        if np.linalg.norm(e0) > np.linalg.norm(e1):
            origin, long_e, short_e = c[0], e0, e1
        else:
            origin, long_e, short_e = c[1], e1, -e0
        n_stripes = max(int(np.linalg.norm(long_e) / 1.0), 2)
        u = long_e / np.linalg.norm(long_e)
        bands = []
        for k in range(0, n_stripes, 2):
            a = origin + u * k * np.linalg.norm(long_e) / n_stripes
            b = origin + u * (k + 1) * np.linalg.norm(long_e) / n_stripes
            bands.append(shapely.Polygon([a, b, b + short_e, a + short_e]).intersection(poly))
        _fill(ax, bands, _COLORS['crosswalk'], 3)


def _arrows(ax, lanes) -> None:
    for lane in lanes:
        if lane.baseline.length < 12.0:
            continue
        x, y, h = lane.baseline.interpolate(lane.baseline.length * 0.5)
        ax.annotate(
            '',
            xy=(x + 1.5 * np.cos(h), y + 1.5 * np.sin(h)),
            xytext=(x - 1.5 * np.cos(h), y - 1.5 * np.sin(h)),
            arrowprops=dict(arrowstyle='-|>', color='#e6e6e6', lw=0.8),
            zorder=4,
        )


def _agents(ax, scenario) -> set[str]:
    """Draw the agents of iteration 0; returns the kinds drawn (keys of ``_COLORS``) for the legend."""
    first = scenario.objects_at(0)
    futures: dict[str, list] = {}
    for k in range(0, scenario.num_iterations, 2):
        objs = scenario.objects_at(k)
        for tok, pose in zip(objs.track_tokens, objs.pose):
            futures.setdefault(tok, []).append(pose[:2])
    kinds = set()
    for i, tok in enumerate(first.track_tokens):
        kind = AgentType(int(first.types[i]))
        path = np.array(futures.get(tok, []))
        moved = len(path) > 1 and float(np.linalg.norm(path - path[0], axis=1).max()) >= STANDING_M
        name = _KIND.get(kind, 'static')
        if name == 'vehicle' and not moved:
            name = 'standing'
        kinds.add(name)
        color = _COLORS[name]
        x, y, h = first.pose[i]
        length, width = first.size[i, 0], first.size[i, 1]
        corners = box_corners(x, y, h, length, width)
        ax.add_patch(
            plt.Polygon(
                corners,
                closed=True,
                facecolor=color,
                edgecolor='#1b1b1b',
                lw=0.6,
                hatch=_HATCH.get(name),
                zorder=7,
            )
        )
        if kind.is_agent:
            if moved:
                ax.plot(path[:, 0], path[:, 1], color=color, lw=1.0, alpha=0.7, zorder=6)
            if kind == AgentType.VEHICLE:
                nose = np.mean(corners[[0, 3]], axis=0)
                ax.plot([x, nose[0]], [y, nose[1]], color='white', lw=0.8, zorder=8)
    return kinds


#: legend label of each drawn kind, in legend order
_LABELS = {
    'vehicle': 'vehicle (line: its path)',
    'standing': 'vehicle standing all log',
    'pedestrian': 'pedestrian',
    'bicycle': 'cyclist',
    'static': 'static object',
}


def _legend(ax, kinds: set[str], goal: bool, planner: bool) -> None:
    handles = [Patch(facecolor=_COLORS['ego'], edgecolor='black', label='ego at iteration 0')]
    handles += [
        Patch(facecolor=_COLORS[k], edgecolor='#1b1b1b', hatch=_HATCH.get(k), label=_LABELS[k])
        for k in _LABELS
        if k in kinds
    ]
    if goal:
        handles.append(
            Line2D([], [], marker='*', color='#ffd700', markeredgecolor='black', ls='', markersize=10, label='goal')
        )
    if planner:
        handles.append(Line2D([], [], color=_COLORS['planner'], lw=2.0, ls='--', label='planner'))
    ax.legend(handles=handles, loc='upper right', fontsize=7, framealpha=0.85).set_zorder(11)


def _expert(ax, fig, scenario) -> None:
    ego = scenario.expert_trajectory
    xy = np.array([[s.x, s.y] for s in ego])
    speed = np.array([s.speed for s in ego])
    segs = np.stack([xy[:-1], xy[1:]], 1)
    lc = LineCollection(segs, cmap='plasma', linewidths=3.0, zorder=8)
    lc.set_array(speed[:-1])
    lc.set_clim(0.0, max(float(speed.max()), 1.0))
    ax.add_collection(lc)
    cbar = fig.colorbar(lc, ax=ax, fraction=0.035, pad=0.02)
    cbar.set_label('expert speed [m/s]', fontsize=8)
    cbar.ax.tick_params(labelsize=7)
    s0 = ego[0]
    cx, cy, h = s0.center(PACIFICA)
    corners = box_corners(cx, cy, h, PACIFICA.length, PACIFICA.width)
    ax.add_patch(plt.Polygon(corners, closed=True, facecolor=_COLORS['ego'], edgecolor='black', lw=0.8, zorder=9))
    nose = np.mean(corners[[0, 3]], axis=0)
    ax.plot([cx, nose[0]], [cy, nose[1]], color='white', lw=1.0, zorder=10)
    if scenario.mission_goal is not None:
        gx, gy, _ = scenario.mission_goal
        ax.plot(gx, gy, marker='*', color='#ffd700', markeredgecolor='black', markersize=12, zorder=9)
