"""A plain-text motion description of a scene for the reasoner's prompts, derived from the scene tensors.

Everything comes from :class:`~lilo_perception.scene_tensors.SceneTensors` (ego frame, nearest first), so
the description always matches what the encoder saw. Sentences, in order: ego speed and acceleration; the
lead agent in the ego lane; nearby agents by type and relative position; pedestrians at crosswalks; the
traffic light ahead on the route; the route's next manoeuvre.
"""

from __future__ import annotations

import re

import numpy as np
import shapely

from lilo_common.geometry import Polyline
from lilo_perception.config import AGENT_CHANNELS, EGO_CHANNELS, LANE_CHANNELS, PerceptionConfig
from lilo_perception.scene_tensors import SceneTensors

_TYPE_NAMES = ('vehicle', 'pedestrian', 'cyclist')
_SECTORS = ('ahead', 'ahead-left', 'left', 'behind-left', 'behind', 'behind-right', 'right', 'ahead-right')
_LIGHT_NAMES = ('green', 'yellow', 'red', 'unknown')
_TURN_RAD = np.deg2rad(35.0)

# Channel positions, from the channel names the tensors are built with (never literal indices).
_EGO_VX, _EGO_VY, _EGO_AX = (EGO_CHANNELS.index(c) for c in ('vx', 'vy', 'ax'))
_AGENT_HEADING, _AGENT_VX, _AGENT_VY = (AGENT_CHANNELS.index(c) for c in ('heading', 'vx', 'vy'))
_AGENT_TYPES = slice(AGENT_CHANNELS.index('is_vehicle'), AGENT_CHANNELS.index('is_bicycle') + 1)
_LANE_POSE = slice(0, LANE_CHANNELS.index('heading') + 1)
_LANE_LIGHTS = slice(LANE_CHANNELS.index('tl_green'), LANE_CHANNELS.index('tl_unknown') + 1)
assert _TYPE_NAMES == tuple(c.removeprefix('is_').replace('bicycle', 'cyclist') for c in AGENT_CHANNELS[_AGENT_TYPES])
assert _LIGHT_NAMES == tuple(c.removeprefix('tl_') for c in LANE_CHANNELS[_LANE_LIGHTS])


def _sector(x: float, y: float) -> str:
    """One of eight 45-degree sectors around the ego (x forward, y left)."""
    angle = np.arctan2(y, x)
    return _SECTORS[int(np.round(angle / (np.pi / 4))) % 8]


def _agent_motion(speed: float, rel_heading: float) -> str:
    if speed < 0.3:
        return 'stopped'
    c = np.cos(rel_heading)
    direction = 'same direction' if c > 0.7 else 'oncoming' if c < -0.7 else 'crossing'
    return f'{speed:.1f} m/s, {direction}'


def _ego_lane(st: SceneTensors) -> Polyline | None:
    """The lane row whose centreline passes closest to the ego with a heading within 45 degrees of it."""
    best, best_d = None, 3.0
    for row in np.flatnonzero(st.lanes_mask[:, 0]):
        pts = st.lanes[row, :, _LANE_POSE].astype(float)
        i = int(np.argmin(np.hypot(pts[:, 0], pts[:, 1])))
        d = float(np.hypot(pts[i, 0], pts[i, 1]))
        if d < best_d and np.cos(pts[i, 2]) > np.cos(np.pi / 4):
            best, best_d = row, d
    if best is None:
        return None
    line = Polyline(st.lanes[best, :, :2])
    return line if line.length > 0 else None


def describe_scene(st: SceneTensors, cfg: PerceptionConfig) -> str:
    sentences = []
    ego_now = st.ego[-1]
    speed, accel = float(np.hypot(ego_now[_EGO_VX], ego_now[_EGO_VY])), float(ego_now[_EGO_AX])
    state = 'stationary' if speed < 0.3 else f'driving at {speed:.1f} m/s ({speed * 3.6:.0f} km/h)'
    trend = 'accelerating' if accel > 0.3 else 'braking' if accel < -0.3 else 'holding speed'
    sentences.append(f'Ego is {state}, {trend} ({accel:+.1f} m/s^2).')

    valid = np.flatnonzero(st.agents_mask[:, -1])
    now = st.agents[valid, -1].astype(float)
    types = np.argmax(now[:, _AGENT_TYPES], axis=1) if len(valid) else np.zeros(0, dtype=int)
    dist = np.hypot(now[:, 0], now[:, 1])
    agent_speed = np.hypot(now[:, _AGENT_VX], now[:, _AGENT_VY])

    lane = _ego_lane(st)
    if len(valid):
        if lane is not None:
            s_agents, lateral = lane.project(now[:, :2])
            s_ego, _ = lane.project(np.zeros((1, 2)))
            ahead = s_agents - s_ego[0]
        else:
            ahead, lateral = now[:, 0], now[:, 1]
        in_lane = (np.abs(lateral) < cfg.lead_lateral_m) & (ahead > 0) & (ahead < cfg.lead_range_m)
    else:
        in_lane, ahead = np.zeros(0, dtype=bool), np.zeros(0)
    lead = None
    if in_lane.any():
        lead = int(np.flatnonzero(in_lane)[np.argmin(ahead[in_lane])])
        gap = float(ahead[lead])
        sentences.append(
            f'Lead {_TYPE_NAMES[types[lead]]} {gap:.0f} m ahead in the ego lane, '
            f'{_agent_motion(agent_speed[lead], now[lead, _AGENT_HEADING])} '
            f'(closing at {speed - agent_speed[lead] * np.cos(now[lead, _AGENT_HEADING]):+.1f} m/s).'
        )
    else:
        sentences.append('No lead agent in the ego lane.')

    near = [i for i in np.flatnonzero(dist <= cfg.nearby_range_m) if i != lead][: cfg.max_nearby]
    if near:
        counts = {name: int(np.sum(types[near] == k)) for k, name in enumerate(_TYPE_NAMES)}
        summary = ', '.join(f'{n} {name}{"s" if n > 1 else ""}' for name, n in counts.items() if n)
        items = '; '.join(
            f'{_TYPE_NAMES[types[i]]} {dist[i]:.0f} m {_sector(*now[i, :2])} '
            f'({_agent_motion(agent_speed[i], now[i, _AGENT_HEADING])})'
            for i in near
        )
        sentences.append(f'Nearby within {cfg.nearby_range_m:.0f} m: {summary} — {items}.')
    else:
        sentences.append(f'No other agents within {cfg.nearby_range_m:.0f} m.')

    cw_rows = np.flatnonzero(st.crosswalks_mask[:, 0])
    peds = np.flatnonzero(types == 1)
    at_cw = np.zeros(0, dtype=int)
    if len(cw_rows) and len(peds):
        polys = shapely.polygons(st.crosswalks[cw_rows, :, :2].astype(float))
        pts = shapely.points(now[peds, :2])
        d = shapely.distance(pts[:, None], polys[None, :]).min(axis=1)
        at_cw = peds[d <= cfg.crosswalk_near_m]
        if len(at_cw):
            items = '; '.join(
                f'{dist[i]:.0f} m {_sector(*now[i, :2])} ({"walking" if agent_speed[i] >= 0.3 else "standing"})'
                for i in at_cw
            )
            sentences.append(f'{len(at_cw)} pedestrian{"s" if len(at_cw) > 1 else ""} at a crosswalk: {items}.')
    if len(cw_rows) and not len(at_cw):
        d_cw = float(np.min(np.hypot(st.crosswalks[cw_rows, :, 0], st.crosswalks[cw_rows, :, 1])))
        sentences.append(f'Nearest crosswalk {d_cw:.0f} m away, no pedestrian on it.')

    route_ids = set(st.route_lane_ids)
    light = None
    for row, eid in enumerate(st.lane_ids):
        tl = st.lanes[row, :, _LANE_LIGHTS]
        if eid in route_ids and tl[0].any():
            start = st.lanes[row, 0, :2].astype(float)
            end = st.lanes[row, -1, :2].astype(float)
            if end[0] > 0 and np.hypot(*start) <= cfg.light_range_m:
                d = max(0.0, float(start[0]))
                if light is None or d < light[1]:
                    light = (_LIGHT_NAMES[int(np.argmax(tl[0]))], d)
    if light is not None:
        where = 'at the ego position' if light[1] < 1.0 else f'{light[1]:.0f} m ahead'
        sentences.append(f'Traffic light on the route {where}: {light[0]}.')
    else:
        sentences.append('No traffic light on the route ahead.')

    sentences.append(_next_manoeuvre(st, cfg.radius_m))
    return ' '.join(sentences)


def _next_manoeuvre(st: SceneTensors, lookahead_m: float) -> str:
    rows = np.flatnonzero(st.route_lanes_mask[:, 0])
    if not len(rows):
        return 'Route: no route lane within range.'
    pts = st.route_lanes[rows].reshape(-1, 3).astype(float)
    near = pts[np.abs(pts[:, 0]) < 10.0]
    if len(near) and np.min(np.abs(near[:, 1])) > 1.8 and np.min(np.hypot(near[:, 0], near[:, 1])) > 1.8:
        side = 'left' if near[np.argmin(np.abs(near[:, 1])), 1] > 0 else 'right'
        return f'Route: change lanes to the {side} to reach the route.'
    ahead = pts[(pts[:, 0] > 0) & (np.hypot(pts[:, 0], pts[:, 1]) < lookahead_m)]
    turning = ahead[np.abs(ahead[:, 2]) > _TURN_RAD]
    if len(turning):
        first = turning[np.argmin(np.hypot(turning[:, 0], turning[:, 1]))]
        side = 'left' if first[2] > 0 else 'right'
        return f'Route: turn {side} in about {np.hypot(first[0], first[1]):.0f} m.'
    return 'Route: continue straight.'


#: (pattern of one of :func:`describe_scene`'s sentences, its terse form; '' drops the sentence)
_TERSE = (
    (r'Ego is stationary, (\w+(?: \w+)?) \([^)]*\)\.', r'Ego stopped, \1.'),
    (r'Ego is driving at ([\d.]+) m/s \(\d+ km/h\), (\w+(?: \w+)?) \([^)]*\)\.', r'Ego \1 m/s, \2.'),
    (r'Lead (\w+) (\d+) m ahead in the ego lane, stopped \(closing at ([-+\d.]+) m/s\)\.', r'Lead \1 \2 m, stopped.'),
    (
        r'Lead (\w+) (\d+) m ahead in the ego lane, [\d.]+ m/s, [\w ]+ \(closing at ([-+\d.]+) m/s\)\.',
        r'Lead \1 \2 m, closing \3 m/s.',
    ),
    (r'No lead agent in the ego lane\.', 'No lead.'),
    (r'Nearby within \d+ m: ([^—]+) — .*?\.(?= [A-Z0-9]|$)', r'Near: \1.'),
    (r'No other agents within \d+ m\.', ''),
    (r'1 pedestrian at a crosswalk: ([^.;]*?)\.(?= [A-Z0-9]|$)', r'Pedestrian at crosswalk \1.'),
    (r'(\d+) pedestrians at a crosswalk: ([^;]*?);.*?\.(?= [A-Z0-9]|$)', r'\1 pedestrians at crosswalk, nearest \2.'),
    (r'Nearest crosswalk \d+ m away, no pedestrian on it\.', ''),
    (r'Traffic light on the route at the ego position: (\w+)\.', r'Light \1 here.'),
    (r'Traffic light on the route (\d+) m ahead: (\w+)\.', r'Light \2 in \1 m.'),
    (r'No traffic light on the route ahead\.', ''),
    (r'Route: continue straight\.', ''),
    (r'Route: turn (\w+) in about (\d+) m\.', r'Turn \1 in \2 m.'),
    (r'Route: change lanes to the (\w+) to reach the route\.', r'Change lanes \1.'),
)


def terse_description(text: str) -> str:
    """The same scene in far fewer tokens, for prompts that pay for every token on two cores.

    Rewrites each sentence of :func:`describe_scene` to its terse form (ego speed and trend, the lead's gap
    and closing speed, the nearby counts without the per-agent list, the pedestrians at crosswalks and the
    nearest of them, the light and the next turn) and drops the sentences that say nothing is there; text in any other form stays as it is.
    """
    out = text.replace('\n', ' ')
    for pattern, repl in _TERSE:
        out = re.sub(pattern, repl, out)
    return ' '.join(out.split())
