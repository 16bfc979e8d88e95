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

from dataclasses import dataclass, field

import numpy as np

from lilo_common.geometry import Polyline
from lilo_common.vehicle import PACIFICA
from lilo_scenarios.network import Network
from lilo_scenarios.paths import Path
from lilo_scenarios.traffic_kernel import GREEN, RED, YELLOW, FrameInputs, brake_ahead, run_frames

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
    brake_ahead(cap, 2 * driver.plan_decel * step)  # slow down ahead of slow stretches
    return s, cap


def simulate(
    net: Network,
    vehicles: list[Vehicle],
    pedestrians: list[Pedestrian],
    statics: list[StaticObject],
    light_status: dict[tuple[int, int], np.ndarray],
    num_frames: int,
) -> Rollout:
    """Run all vehicles for ``num_frames`` frames; ``light_status[(intersection, slot)]`` is (F,) str.

    Each frame every vehicle takes the nearest of its leader and its stops (a red light, or a yellow one it
    can stop for; a walker in its corridor within its look-ahead; a parked vehicle or object in its
    corridor; the end of the ego's known path; a scripted stop), its IDM acceleration towards its desired
    speed (curve and limit caps, the scripted speeds, the wobble), then its brake events and its braking and
    jerk limits. The loop runs compiled (:mod:`lilo_scenarios.traffic_kernel`)."""
    inputs = _frame_inputs(net, vehicles, pedestrians, statics, light_status, num_frames)
    s, vel, acc = run_frames(inputs, num_frames, DT)
    pose = np.zeros((len(vehicles), num_frames, 3))
    for i, veh in enumerate(vehicles):
        pose[i] = veh.path.line.interpolate(s[i])
        lateral = np.full(num_frames, veh.lateral)
        if veh.drift is not None:
            amp, wavelength, phase = veh.drift
            lateral += amp * np.sin(2.0 * np.pi * s[i] / wavelength + phase)
        if lateral.any():
            h = pose[i, :, 2]
            pose[i, :, 0] -= lateral * np.sin(h)
            pose[i, :, 1] += lateral * np.cos(h)
    return Rollout(pose, vel, acc, s)


def _frame_inputs(net, vehicles, pedestrians, statics, light_status, num_frames: int) -> FrameInputs:
    """The vehicles as the flat tables of :class:`~lilo_scenarios.traffic_kernel.FrameInputs`."""
    light_rows = {key: r for r, key in enumerate(sorted(light_status))}
    codes = np.zeros((max(len(light_rows), 1), num_frames), dtype=np.int8)
    for key, r in light_rows.items():
        status = np.asarray(light_status[key])[:num_frames]
        codes[r, : len(status)] = np.where(status == 'red', RED, np.where(status == 'yellow', YELLOW, GREEN))
    drivers = [veh.driver for veh in vehicles]
    t = np.arange(num_frames) * DT
    wobble = np.ones((len(vehicles), num_frames))
    for i, d in enumerate(drivers):
        if d.speed_wobble is not None:
            amp, period, phase = d.speed_wobble
            wobble[i] = 1.0 + amp * np.sin(2.0 * np.pi * t / period + phase)
    lights = [
        [(s_stop, light_rows[(inter, slot)]) for s_stop, inter, slot in _lights_on_path(net, veh.path)]
        for veh in vehicles
    ]
    tracks = [_project_pedestrians(veh, pedestrians) for veh in vehicles]
    walkers = [track for rows in tracks for track in rows]
    frames = max((len(inside) for _, inside, _ in walkers), default=0)
    ped_s = np.zeros((len(walkers), frames))
    ped_inside = np.zeros((len(walkers), frames), dtype=bool)
    ped_count = np.zeros((len(walkers), frames + 1), dtype=np.int64)
    for w, (s_ped, inside, count) in enumerate(walkers):
        ped_s[w, : len(s_ped)], ped_inside[w, : len(inside)], ped_count[w, : len(count)] = s_ped, inside, count
    blocks = [_project_statics(veh, vehicles, statics) for veh in vehicles]
    caps = [speed_cap(net, veh.path, veh.driver)[1] for veh in vehicles]
    span_off, spans = _flat([[span[1:] for span in veh.path.spans] for veh in vehicles], 5)
    vstop_off, vstops = _flat([veh.virtual_stops for veh in vehicles], 3)
    brake_off, brakes = _flat([veh.brake_events for veh in vehicles], 3)
    sched_off, sched = _flat([veh.v0_schedule for veh in vehicles], 2)
    return FrameInputs(
        s=np.array([veh.s for veh in vehicles], dtype=float),
        v=np.array([0.0 if veh.parked else veh.v for veh in vehicles], dtype=float),
        parked=np.array([veh.parked for veh in vehicles], dtype=bool),
        expert=np.array([veh.expert for veh in vehicles], dtype=bool),
        front=np.array([veh.front for veh in vehicles], dtype=float),
        rear=np.array([veh.rear for veh in vehicles], dtype=float),
        length=np.array([veh.length for veh in vehicles], dtype=float),
        path_length=np.array([veh.path.length for veh in vehicles], dtype=float),
        driver=np.array(
            [
                (
                    d.a_max,
                    d.b,
                    d.headway,
                    d.s0,
                    d.brake_max,
                    np.nan if d.jerk_max is None else d.jerk_max,
                    d.ignores_lights,
                )
                for d in drivers
            ],
            dtype=float,
        ).reshape(-1, 7),
        ped_horizon=np.array([int(d.ped_horizon_s / DT) for d in drivers], dtype=np.int64),
        span_off=span_off,
        span_edge=np.array([span[0] for veh in vehicles for span in veh.path.spans], dtype=np.int64),
        spans=spans,
        cap_off=_offsets(caps),
        caps=np.concatenate(caps) if caps else np.zeros(0),
        light_off=_offsets(lights),
        light_s=np.array([s_stop for rows in lights for s_stop, _ in rows], dtype=float),
        light_row=np.array([r for rows in lights for _, r in rows], dtype=np.int64),
        light_codes=codes,
        ped_off=_offsets(tracks),
        ped_len=np.array([len(inside) for _, inside, _ in walkers], dtype=np.int64),
        ped_s=ped_s,
        ped_inside=ped_inside,
        ped_count=ped_count,
        block_off=_offsets(blocks),
        blocks=np.array([b for rows in blocks for b in rows], dtype=float),
        vstop_off=vstop_off,
        vstops=vstops,
        brake_off=brake_off,
        brakes=brakes,
        sched_off=sched_off,
        sched=sched,
        wobble=wobble,
        has_wobble=np.array([d.speed_wobble is not None for d in drivers], dtype=bool),
    )


def _offsets(rows: list) -> np.ndarray:
    """(N + 1,) int64 start of each vehicle's rows in the flat table of ``rows`` (one list per vehicle)."""
    return np.concatenate([[0], np.cumsum([len(r) for r in rows], dtype=np.int64)]).astype(np.int64)


def _flat(rows: list, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Every vehicle's rows stacked into one (R, width) float table, with their offsets (:func:`_offsets`)."""
    table = np.array([tuple(row) for group in rows for row in group], dtype=float).reshape(-1, width)
    return _offsets(rows), table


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
