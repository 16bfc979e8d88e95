"""Microscopic traffic: IDM vehicles on lane paths (the logged ego among them), pedestrians, static objects.

All vehicles are simulated together at the log rate (20 Hz), so the agents react to the ego and the ego
reacts to them. Each vehicle follows its path by arc length; its leader is the nearest vehicle ahead on a
shared lane-graph edge, a red or yellow light it can still stop for, a pedestrian in (or about to enter)
its corridor, or a parked vehicle or object in its corridor. Pedestrians are scripted beforehand (they do
not react to vehicles), so their whole future is known and each vehicle can look ahead at them.

Agents drive like people: a desired speed that wanders (``Driver.speed_wobble``), a lateral drift off the
centreline (``Vehicle.drift``), and the odd red-light runner (``Driver.ignores_lights``).

The ego (``Vehicle.expert``) is the human of the log: IDM with a longer headway, a target speed that
anticipates curves and speed-limit changes (so lateral acceleration, yaw rate and yaw acceleration stay
small), acceleration and jerk limits (its style may loosen them), and a longer look-ahead at pedestrians.
Its reference point is the rear axle, the agents' is the box centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lilo_common.geometry import Polyline
from lilo_common.vehicle import PACIFICA
from lilo_scenarios.network import Network
from lilo_scenarios.paths import Path

DT = 0.05


@dataclass(slots=True)
class Driver:
    """IDM parameters (Treiber's notation) and the limits of one driver."""

    a_max: float = 1.5
    b: float = 2.0
    headway: float = 1.5
    s0: float = 2.5
    speed_factor: float = 1.0  # desired speed = factor x speed limit
    brake_max: float = 6.0
    jerk_max: float | None = None  # m/s^3, None = unlimited
    lat_acc: float = 3.0  # desired-speed cap in curves: v <= sqrt(lat_acc / kappa)
    yaw_rate: float = 0.6
    plan_decel: float = 1.5  # how early speed drops ahead of curves / lower limits
    ped_horizon_s: float = 1.5  # how far ahead in time the driver looks at pedestrians
    ped_margin: float = 0.8  # lateral clearance kept to pedestrians (m)
    ignores_lights: bool = False  # a red-light runner
    #: human speed variation: desired speed x (1 + amplitude * sin(2 pi t / period + phase))
    speed_wobble: tuple[float, float, float] | None = None


@dataclass(slots=True, eq=False)
class Vehicle:
    path: Path
    s: float
    v: float
    length: float
    width: float
    height: float = 1.6
    driver: Driver = field(default_factory=Driver)
    category: str = 'vehicle'
    expert: bool = False
    parked: bool = False
    lateral: float = 0.0  # offset from the path (left positive): parked cars, cyclists at the kerb
    #: drift off the centreline: lateral offset amplitude * sin(2 pi s / wavelength + phase), metres
    drift: tuple[float, float, float] | None = None
    virtual_stops: list[tuple[float, float, float]] = field(default_factory=list)  # (t0, t1, path s)
    #: (t0, t1, deceleration): from t0 the driver brakes at that rate to a standstill and waits until t1
    brake_events: list[tuple[float, float, float]] = field(default_factory=list)
    v0_schedule: list[tuple[float, float]] = field(default_factory=list)  # (t, desired speed)

    @property
    def front(self) -> float:
        """Distance from the reference point to the front bumper."""
        return PACIFICA.front_length if self.expert else self.length / 2

    @property
    def rear(self) -> float:
        return PACIFICA.rear_length if self.expert else self.length / 2


@dataclass(slots=True, eq=False)
class Pedestrian:
    """A scripted walker: positions (F, 2), headings (F,), speeds (F,)."""

    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    size: tuple[float, float, float] = (0.6, 0.6, 1.75)
    category: str = 'pedestrian'


@dataclass(slots=True, eq=False)
class StaticObject:
    x: float
    y: float
    heading: float
    length: float
    width: float
    height: float
    category: str  # traffic_cone | barrier | generic_object


@dataclass(slots=True)
class Rollout:
    """Per-frame results: vehicles (N, F, ...) with their reference-point poses, speed and acceleration."""

    pose: np.ndarray  # (N, F, 3)
    speed: np.ndarray  # (N, F)
    accel: np.ndarray  # (N, F)
    s: np.ndarray  # (N, F)


def speed_cap(net: Network, path: Path, driver: Driver, step: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(s grid, desired speed) along a path: speed limits and curvature caps, slowed ahead of time."""
    s = np.arange(0.0, path.length + step, step)
    limit = np.empty_like(s)
    for p in path.pieces:
        limit[(s >= p.s0 - 1e-6)] = net.edges[p.edge].speed_limit
    states = path.line.interpolate(s)
    heading = np.unwrap(states[:, 2])
    kappa = np.abs(np.gradient(heading, step))
    kappa = np.convolve(kappa, np.ones(7) / 7, mode='same')
    dkappa = np.abs(np.gradient(kappa, step))
    cap = np.minimum(limit * driver.speed_factor, np.sqrt(driver.lat_acc / np.maximum(kappa, 1e-6)))
    cap = np.minimum(cap, driver.yaw_rate / np.maximum(kappa, 1e-6))
    cap = np.minimum(cap, np.sqrt(0.9 / np.maximum(dkappa, 1e-9)))  # bounds yaw acceleration
    for i in range(len(s) - 2, -1, -1):  # brake ahead of slow stretches
        cap[i] = min(cap[i], np.sqrt(cap[i + 1] ** 2 + 2 * driver.plan_decel * step))
    return s, cap


def simulate(
    net: Network,
    vehicles: list[Vehicle],
    pedestrians: list[Pedestrian],
    statics: list[StaticObject],
    light_status: dict[tuple[int, int], np.ndarray],
    num_frames: int,
) -> Rollout:
    """Run all vehicles for ``num_frames`` frames; ``light_status[(intersection, slot)]`` is (F,) str."""
    n = len(vehicles)
    s = np.array([v.s for v in vehicles], dtype=float)
    vel = np.array([0.0 if v.parked else v.v for v in vehicles], dtype=float)
    acc = np.zeros(n)
    caps = [speed_cap(net, v.path, v.driver)[1] for v in vehicles]  # on a 1 m grid
    lights = [_lights_on_path(net, v.path) for v in vehicles]
    ped_tracks = [_project_pedestrians(v, pedestrians) for v in vehicles]
    blockers = [_project_statics(v, vehicles, statics) for v in vehicles]
    out_s = np.zeros((n, num_frames))
    out_v = np.zeros((n, num_frames))
    out_a = np.zeros((n, num_frames))
    for k in range(num_frames):
        out_s[:, k], out_v[:, k], out_a[:, k] = s, vel, acc
        t = k * DT
        s_k, v_k = s.tolist(), vel.tolist()  # plain floats: the same values, read faster than numpy scalars
        registry = _register(vehicles, s_k)
        new_acc = np.zeros(n)
        for i, veh in enumerate(vehicles):
            if veh.parked:
                continue
            d = veh.driver
            front = s_k[i] + veh.front
            gap, v_lead = _leader(i, veh, s_k, v_k, registry, vehicles)
            for stop_s in _stops(veh, s_k[i], v_k[i], t, k, lights[i], light_status, ped_tracks[i], blockers[i]):
                g = stop_s - front
                if g < gap:
                    gap, v_lead = g, 0.0
            cap = caps[i]
            v0 = v_cap = float(cap[min(max(int(s_k[i]), 0), len(cap) - 1)])
            for t_sched, v_sched in veh.v0_schedule:
                if t >= t_sched:
                    v0 = min(v_cap, v_sched)
            if d.speed_wobble is not None:
                amp, period, phase = d.speed_wobble
                v0 *= 1.0 + amp * np.sin(2.0 * np.pi * t / period + phase)
            new_acc[i] = _idm(v_k[i], max(v0, 0.1), gap, v_lead, d)
            for t0, t1, decel in veh.brake_events:
                if t0 <= t < t1:
                    new_acc[i] = min(new_acc[i], -decel)
        for i, veh in enumerate(vehicles):
            if veh.parked:
                continue
            d = veh.driver
            a = min(max(float(new_acc[i]), -d.brake_max), d.a_max)
            if d.jerk_max is not None:
                step = d.jerk_max * DT
                a = float(acc[i]) + min(max(a - float(acc[i]), -step), step)
            if vel[i] + a * DT < 0.0:
                a = -vel[i] / DT
            acc[i] = a
        s = s + vel * DT + 0.5 * acc * DT**2
        vel = np.maximum(vel + acc * DT, 0.0)
    pose = np.zeros((n, num_frames, 3))
    for i, veh in enumerate(vehicles):
        pose[i] = veh.path.line.interpolate(out_s[i])
        lateral = np.full(num_frames, veh.lateral)
        if veh.drift is not None:
            amp, wavelength, phase = veh.drift
            lateral += amp * np.sin(2.0 * np.pi * out_s[i] / wavelength + phase)
        if lateral.any():
            h = pose[i, :, 2]
            pose[i, :, 0] -= lateral * np.sin(h)
            pose[i, :, 1] += lateral * np.cos(h)
    return Rollout(pose, out_v, out_a, out_s)


def _idm(v: float, v0: float, gap: float, v_lead: float, d: Driver) -> float:
    free = 1.0 - (v / v0) ** 4
    if not math.isfinite(gap):
        return d.a_max * free
    s_star = d.s0 + max(0.0, v * d.headway + v * (v - v_lead) / (2.0 * math.sqrt(d.a_max * d.b)))
    return d.a_max * (free - (s_star / max(gap, 0.1)) ** 2)


def _register(vehicles: list[Vehicle], s: list[float]) -> dict[int, list[tuple[float, int]]]:
    """edge -> [(edge arc length of the vehicle's rear, vehicle index)] for every edge a vehicle covers."""
    reg: dict[int, list[tuple[float, int]]] = {}
    for j, veh in enumerate(vehicles):
        if veh.parked:
            continue
        rear = s[j] - veh.rear
        seen = set()
        for pos in (s[j], rear, s[j] + veh.front):
            for edge, edge_s in veh.path.edge_positions(pos):
                if edge in seen:
                    continue
                seen.add(edge)
                reg.setdefault(edge, []).append((edge_s - (pos - rear), j))
    return reg


def _leader(i: int, veh: Vehicle, s: list[float], vel: list[float], reg, vehicles) -> tuple[float, float]:
    front = s[i] + veh.front
    best, v_lead = np.inf, 0.0
    for edge, s0, s1, edge_s0, lo, hi in veh.path.spans:
        if hi < s[i] - veh.rear or s0 > front + 120.0:
            continue
        for edge_rear, j in reg.get(edge, ()):
            if j == i:
                continue
            pos = s0 + (edge_rear - edge_s0)
            if pos < min(lo, s0 - vehicles[j].length) or pos > s1 + 1.0:
                continue
            gap = pos - front
            if -0.5 * veh.length < gap < best and pos > s[i]:
                best, v_lead = max(gap, 0.05), vel[j]
    return best, v_lead


def _lights_on_path(net: Network, path: Path) -> list[tuple[float, int, int]]:
    out = []
    for p in path.pieces:
        e = net.edges[p.edge]
        if e.kind == 'connector' and e.signal_slot is not None and p.edge_s0 < 1.0:
            out.append((p.s0, e.intersection, e.signal_slot))
    return out


def _project_pedestrians(veh: Vehicle, pedestrians: list[Pedestrian]):
    """Per pedestrian: (F,) path arc length of the walker, (F,) whether it is inside this vehicle's corridor
    (``_corridor_half_width``) and the running count of such frames (F + 1,), so that "inside at some frame
    of the look-ahead window" is one subtraction per frame instead of a scan of the window."""
    if veh.parked or not pedestrians:
        return []
    out = []
    line = veh.path.line
    for ped in pedestrians:
        # Only the stretch of the path near the walker matters: project onto that sub-polyline.
        lo, hi = ped.xy.min(0) - 8.0, ped.xy.max(0) + 8.0
        near = np.flatnonzero(np.all((line.xy >= lo) & (line.xy <= hi), axis=1))
        if len(near) == 0:
            continue
        i0, i1 = max(near.min() - 1, 0), min(near.max() + 2, len(line.xy))
        sub = Polyline(line.xy[i0:i1])
        if len(sub.xy) < 2:
            continue
        sp, lat = sub.project(ped.xy)
        inside = np.abs(lat) < _corridor_half_width(veh)
        out.append((sp + line.s[i0], inside, np.concatenate([[0], np.cumsum(inside)])))
    return out


def _corridor_half_width(veh: Vehicle) -> float:
    """Half the width of the corridor in which a walker makes the vehicle stop."""
    return veh.width / 2 + veh.driver.ped_margin + 0.3


def _project_statics(veh: Vehicle, vehicles: list[Vehicle], statics: list[StaticObject]) -> list[float]:
    """Path arc lengths at which parked vehicles and objects block this vehicle's corridor."""
    if veh.parked:
        return []
    objs = [(o.x, o.y, max(o.length, o.width) / 2) for o in statics]
    for other in vehicles:
        if other.parked:
            x, y, h = other.path.line.interpolate(other.s)
            objs.append((x - other.lateral * np.sin(h), y + other.lateral * np.cos(h), other.width / 2))
    if not objs:
        return []
    arr = np.array(objs)
    sp, lat = veh.path.line.project(arr[:, :2])
    block = np.abs(lat) < arr[:, 2] + veh.width / 2 + 0.3
    return list(sp[block] - arr[block, 2])


def _stops(veh: Vehicle, s_i: float, v_i: float, t: float, k: int, lights, light_status, peds, blockers):
    """Arc lengths on the path where the vehicle must stop now (beyond its front bumper)."""
    front = s_i + veh.front
    d = veh.driver
    for s_stop, inter, slot in lights:
        if d.ignores_lights or s_stop < front - 0.5 or s_stop > front + 150.0:
            continue
        status = light_status[(inter, slot)][k]
        if status == 'red' or (status == 'yellow' and s_stop - front > v_i**2 / (2 * 3.0) + 1.0):
            yield s_stop - 0.5
    horizon = int(d.ped_horizon_s / DT)
    for s_ped, inside, count in peds:
        last = min(k + horizon + 1, len(inside))
        if count[last] > count[min(k, len(inside))]:
            window = slice(k, last)
            s_hit = s_ped[window][inside[window]]
            s_hit = s_hit[s_hit > front - 1.0]
            if len(s_hit) and s_hit.min() < front + 60.0:
                yield float(s_hit.min()) - 1.5
    for s_b in blockers:
        if s_b > front - 0.5:
            yield s_b - 0.5
    if veh.expert:
        yield veh.path.length - 0.5  # the end of the ego's known path
    for t0, t1, s_v in veh.virtual_stops:
        if t0 <= t < t1 and s_v > front - 0.5:
            yield s_v
