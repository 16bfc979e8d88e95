"""One situation per nuPlan challenge scenario type: where the ego is, who is around, what happens.

Every situation places the ego on a path through a town so that the event that names the type happens
near the tagged anchor frame (5.5 s into the log: the scenario window starts 3 s before it), adds the
agents that make it happen (leads that brake, queues at red lights, walkers on crosswalks, parked and
double-parked cars at pickup bays, long vehicles, dense neighbours), sets the light cycles, and adds
background traffic and walkers. Parameters are drawn from the scenario's own random stream, so no two
scenarios are alike; ``hard=True`` (test14-hard) draws denser traffic, later and more hesitant crossings,
closer and harder-braking leads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from lilo_common.geometry import Polyline
from lilo_common.scenario import SCENARIO_TYPES
from lilo_common.vehicle import PACIFICA
from lilo_scenarios.network import Network
from lilo_scenarios.paths import (
    Path,
    Piece,
    connector_to,
    extend_backward,
    extend_forward,
    extend_path,
    path_from_edges,
)
from lilo_scenarios.towns import SHOULDER_W, TOWNS, build_town
from lilo_scenarios.traffic import DT, Driver, Pedestrian, Rollout, StaticObject, Vehicle, simulate
from lilo_scenarios.walkers import Walk, walk

NUM_FRAMES = 361  # 18 s at 20 Hz: 2 s history + 3 s before the anchor + 12 s after it, + margins
ANCHOR_FRAME = 110  # 5.5 s: scenario iteration 0 is frame 50, history starts at frame 10
T_ANCHOR = ANCHOR_FRAME * 0.05
LOG_S = (NUM_FRAMES - 1) * 0.05


#: The logged expert is a human, drawn per scenario (nuPlan's expert loses points too): a careful driver;
#: one who speeds a little (desired speed x1.08-1.22, at most 12 % over the limit, and quicker in bends);
#: one who cuts corners (its path smoothed with sigma 3.5-5 m instead of 2.5 m); one who brakes hard and
#: late (comfortable deceleration 3.5-4.5 m/s^2, up to 5.5-6.5 with jerk 5-8 m/s^3, slowing for curves
#: and lower limits at 1.5-2.2 m/s^2, a shorter headway); one who follows and passes close (headway
#: 0.8-1.2 s, standstill gap 1.8-2.4 m, 0.7-1.0 m to walkers).
MAX_EXPERT_SPEED_FACTOR = 1.12
EXPERT_STYLES = {'careful': 0.5, 'speeding': 0.2, 'corner_cutting': 0.1, 'hard_braking': 0.1, 'close': 0.1}


@dataclass(slots=True, eq=False)
class Situation:
    town: str
    scenario_type: str
    net: Network
    vehicles: list[Vehicle] = field(default_factory=list)  # vehicles[0] is the ego
    pedestrians: list[Pedestrian] = field(default_factory=list)
    statics: list[StaticObject] = field(default_factory=list)
    light_offsets: dict[int, float] = field(default_factory=dict)
    #: permissive phases: (intersection, slot) -> the slot whose lights it shows (opposite arms green together)
    shared_phase: dict[tuple[int, int], int] = field(default_factory=dict)
    expert_style: str = 'careful'
    #: the long-tail ingredients this situation holds (names of the functions that added them)
    long_tail: list[str] = field(default_factory=list)

    @property
    def ego(self) -> Vehicle:
        return self.vehicles[0]


def light_status(sit: Situation, num_frames: int = NUM_FRAMES) -> dict[tuple[int, int], np.ndarray]:
    """(intersection, slot) -> (F,) light status ('green'/'yellow'/'red') of the situation's log."""
    t = np.arange(num_frames) * DT
    out = {}
    for iid, inter in sit.net.intersections.items():
        for slot in range(inter.plan.slots):
            shown = sit.shared_phase.get((iid, slot), slot)
            out[(iid, slot)] = inter.plan.status(shown, t, sit.light_offsets[iid])
    return out


def simulate_situation(sit: Situation) -> Rollout:
    return simulate(sit.net, sit.vehicles, sit.pedestrians, sit.statics, light_status(sit), NUM_FRAMES)


class Retry(Exception):
    """A situation could not be placed with the draws so far; draw again from the same stream."""


class _Ctx:
    def __init__(self, scenario_type: str, rng: np.random.Generator, hard: bool, town: str):
        self.rng, self.hard = rng, hard
        self.net = build_town(town)
        self.sit = Situation(town, scenario_type, self.net)
        self.gap_acceptance: tuple[int, float] | None = None  # (connector, from time): see accept_gap
        self.column: set[Vehicle] = set()  # the oncoming column (see add_oncoming)
        for iid, inter in sorted(self.net.intersections.items()):
            self.sit.light_offsets[iid] = float(rng.uniform(0.0, inter.plan.cycle_s))
        # The timidity traps (issue 23) draw from a stream of their own, so that a draw without one is the
        # same, byte for byte, as before they existed (every other draw comes from ``rng``).
        self.trap_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])

    def trap(self, normal: float, hard: float) -> bool:
        """True with probability ``normal`` (``hard`` in the hard splits), drawn from the traps' own stream."""
        return bool(self.trap_rng.random() < (hard if self.hard else normal))

    def u(self, lo, hi) -> float:
        return float(self.rng.uniform(lo, hi))

    # -- drivers and vehicles -------------------------------------------------------------------------
    def expert_driver(self, style: str = 'careful', **kw) -> Driver:
        """The logged human: a careful base driver, the situation's overrides ``kw``, then its style's
        habits (:data:`EXPERT_STYLES`)."""
        u = self.u
        base = dict(
            a_max=u(1.1, 1.5),
            b=u(1.6, 2.1),
            headway=u(1.6, 2.0),
            s0=u(3.0, 3.6),
            speed_factor=u(0.88, 0.95),
            brake_max=3.6,
            jerk_max=2.0,
            lat_acc=u(1.8, 2.3),
            yaw_rate=0.5,
            plan_decel=0.9,
            ped_horizon_s=3.5,
            ped_margin=1.4,
        )
        base.update(kw)
        if style == 'speeding':
            base['speed_factor'] = min(base['speed_factor'] * u(1.08, 1.22), MAX_EXPERT_SPEED_FACTOR)
            base['lat_acc'] *= 1.15
            base['a_max'] *= 1.2
        elif style == 'hard_braking':
            base.update(
                b=u(3.5, 4.5),
                brake_max=u(5.5, 6.5),
                jerk_max=u(5.0, 8.0),
                plan_decel=u(1.5, 2.2),
                headway=base['headway'] * 0.75,
            )
        elif style == 'close':
            base.update(headway=u(0.8, 1.2), s0=u(1.8, 2.4), ped_margin=u(0.7, 1.0), ped_horizon_s=2.5)
        return Driver(**base)

    def agent_driver(self, **kw) -> Driver:
        u = self.u
        hw = u(0.7, 1.3) if self.hard else u(1.0, 1.8)
        base = dict(
            a_max=u(1.0, 2.0),
            b=u(1.5, 3.0),
            headway=hw,
            s0=u(1.5, 3.0),
            speed_factor=u(0.82, 1.06),
            brake_max=6.0,
            lat_acc=u(2.5, 3.5),
            plan_decel=2.0,
        )
        base.update(kw)
        return Driver(**base)

    def ego(self, path: Path, s: float, v: float, **driver) -> Vehicle:
        if s < 0.0 or path.length - s < v * LOG_S + 40.0:
            raise Retry('the ego path is too short for the log')
        names, weights = zip(*EXPERT_STYLES.items())
        style = names[int(self.rng.choice(len(names), p=np.array(weights)))]
        self.sit.expert_style = style
        ego = Vehicle(
            smooth_path(path, self.u(3.5, 5.0) if style == 'corner_cutting' else 2.5),
            max(s, 0.0),
            v,
            PACIFICA.length,
            PACIFICA.width,
            PACIFICA.height,
            self.expert_driver(style, **driver),
            expert=True,
        )
        self.sit.vehicles.insert(0, ego)
        return ego

    def car(self, path: Path, s: float, v: float, long: bool = False, **kw) -> Vehicle:
        if long:
            dims = (self.u(10.0, 15.5), self.u(2.45, 2.6), self.u(3.0, 3.8))
        else:
            dims = (self.u(4.3, 5.3), self.u(1.8, 2.05), self.u(1.45, 1.95))
        driver = kw.pop('driver', None) or self.agent_driver()
        veh = Vehicle(path, s, v, *dims, driver=driver, **kw)
        if not veh.parked:
            self.humanize(veh)
        self.sit.vehicles.append(veh)
        return veh

    def humanize(self, veh: Vehicle) -> None:
        """Half the agents drift off the centreline (0.15-0.5 m, hard 0.2-0.7 m, over 50-150 m) and half
        let their desired speed wander (+-3-12 % over 6-15 s), as people do."""
        if self.rng.random() < 0.5:
            amp = self.u(0.2, 0.7) if self.hard else self.u(0.15, 0.5)
            veh.drift = (amp, self.u(50.0, 150.0), self.u(0.0, 2 * math.pi))
        if self.rng.random() < 0.5:
            veh.driver.speed_wobble = (self.u(0.03, 0.12), self.u(6.0, 15.0), self.u(0.0, 2 * math.pi))

    def chance(self, normal: float, hard: float) -> bool:
        """True with probability ``normal`` (``hard`` in the hard splits)."""
        return bool(self.rng.random() < (hard if self.hard else normal))

    def lead_on(self, ego: Vehicle, path: Path, gap: float, v: float, **kw) -> Vehicle:
        """A vehicle ahead of the ego on ``path`` (the ego's own edges), ``gap`` metres bumper to bumper."""
        long = kw.pop('long', False)
        veh = self.car(path, 0.0, v, long=long, **kw)
        veh.s = _path_s(path, ego.path, ego.s) + ego.front + gap + veh.length / 2
        return veh

    def green_at(self, inter: int, slot: int, t: float) -> None:
        """Shift the intersection's cycle so that ``slot`` turns green at log time ``t``."""
        plan = self.net.intersections[inter].plan
        self.sit.light_offsets[inter] = float(np.mod(slot * plan.slot_s - t, plan.cycle_s))

    # -- paths ----------------------------------------------------------------------------------------
    def path_around(self, edges: list[int], back: float, fwd: float) -> tuple[Path, float]:
        """Path through ``edges`` extended ``back`` m backwards and ``fwd`` m forwards; returns the path and
        the arc length at which ``edges[0]`` starts."""
        full = extend_backward(self.net, edges, back, self.rng)
        lead_in = full[: len(full) - len(edges)]
        full = extend_forward(
            self.net, full, back + fwd + sum(self.net.edges[e].baseline.length for e in edges), self.rng
        )
        path = path_from_edges(self.net, full)
        return path, sum(self.net.edges[e].baseline.length for e in lead_in)

    def lanes(self, pred) -> list[int]:
        return sorted(e.id for e in self.net.lanes() if pred(e))

    def pick(self, items):
        return items[int(self.rng.integers(len(items)))]


def smooth_path(path: Path, sigma: float = 2.5) -> Path:
    """Gaussian-smoothed copy of a path (the ego's reference): removes curvature jumps at joints."""
    line = path.line
    step = 0.5
    s = np.arange(0.0, line.length, step)
    xy = line.interpolate(s)[:, :2]
    half = int(3 * sigma / step)
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * step / sigma) ** 2)
    k /= k.sum()
    pad = np.vstack([2 * xy[0] - xy[half:0:-1], xy, 2 * xy[-1] - xy[-2 : -half - 2 : -1]])
    sm = np.stack([np.convolve(pad[:, i], k, mode='valid') for i in range(2)], -1)
    new = Polyline(sm)
    ratio = new.length / max(line.length, 1e-9)
    pieces = [
        Piece(
            p.edge,
            p.s0 * ratio,
            p.s1 * ratio,
            p.edge_s0,
            None if p.cover0 is None else p.cover0 * ratio,
            None if p.cover1 is None else p.cover1 * ratio,
        )
        for p in path.pieces
    ]
    return Path(new, pieces)


def _path_s(target: Path, source: Path, s: float) -> float:
    """Arc length on ``target`` of the point at ``s`` on ``source``."""
    st, _ = target.line.project(source.line.interpolate(s)[None, :2])
    return float(st[0])


def _edge_offset(path: Path, edge: int) -> float:
    for p in path.pieces:
        if p.edge == edge:
            return p.s0
    raise KeyError(edge)


# ---------------------------------------------------------------------------------------------------------
# shared ingredients


def add_background(ctx: _Ctx, centre: np.ndarray, count: int, radius: float = 110.0) -> None:
    """Vehicles on the lanes within ``radius`` of ``centre``, spaced along their lanes, on random forward
    paths, a quarter of those on multi-lane roads changing lanes (more vehicles in the hard split), plus
    the odd construction barrier or cone on a sidewalk, and, off the ego's own lanes, sometimes a cyclist
    (kerb side or in the lane), a double-parked car and a walker lingering at the kerb."""
    net, rng = ctx.net, ctx.rng
    count = int(round(count * (1.5 if ctx.hard else 1.0))) + 4
    add_street_furniture(ctx, centre)
    lanes = ctx.lanes(lambda e: shapely.distance(e.polygon, shapely.Point(centre)) < radius)
    occupied: dict[int, list[float]] = {}
    for veh in ctx.sit.vehicles:
        for pos in (veh.s - veh.rear, veh.s, veh.s + veh.front):
            for edge, es in veh.path.edge_positions(pos):
                occupied.setdefault(edge, []).append(es)
    for _ in range(count * 3):
        if count <= 0 or not lanes:
            break
        lane = net.edges[ctx.pick(lanes)]
        if lane.baseline.length < 25.0:
            continue
        s_c = float(lane.baseline.project(centre[None])[0][0])
        lo, hi = max(5.0, s_c - radius), min(lane.baseline.length - 8.0, s_c + radius)
        if hi <= lo:
            continue
        s = ctx.u(lo, hi)
        if any(abs(s - o) < 14.0 for o in occupied.get(lane.id, [])):
            continue
        neighbours = [n for n in (lane.left, lane.right) if n is not None]
        if neighbours and s + 90.0 < lane.baseline.length and rng.random() < 0.25:
            # This one changes lanes a little way ahead.
            edges = extend_forward(net, [lane.id, ctx.pick(neighbours)], 450.0, rng)
            path = path_from_edges(net, edges, {0: (s + ctx.u(15.0, 35.0), ctx.u(35.0, 50.0))})
        else:
            path = path_from_edges(net, extend_forward(net, [lane.id], 450.0, rng))
        ctx.car(path, s, ctx.u(0.5, 0.85) * lane.speed_limit)
        occupied.setdefault(lane.id, []).append(s)
        count -= 1
    own = set(ctx.sit.ego.path.edges())
    kerb_lanes = [e for e in lanes if e not in own and net.edges[e].right is None and net.edges[e].kind == 'lane']
    for _ in range(int(ctx.chance(0.35, 0.5)) + int(ctx.chance(0.1, 0.25))):
        if kerb_lanes:
            lane = net.edges[ctx.pick(kerb_lanes)]
            s = ctx.u(5.0, max(lane.baseline.length - 20.0, 6.0))
            if not any(abs(s - o) < 10.0 for o in occupied.get(lane.id, [])):
                add_cyclist(ctx, lane.id, s, kerb=ctx.rng.random() < 0.7)
                occupied.setdefault(lane.id, []).append(s)
    if ctx.chance(0.15, 0.3):
        add_double_parked(ctx, centre, own)
    if kerb_lanes and ctx.chance(0.25, 0.4):
        lane = net.edges[ctx.pick(kerb_lanes)]
        add_kerb_lingerer(ctx, lane.id, ctx.u(8.0, max(lane.baseline.length - 10.0, 9.0)))


def add_street_furniture(ctx: _Ctx, centre: np.ndarray) -> None:
    """Sometimes a row of barriers (sidewalk works) or cones along the curb of a road near ``centre``."""
    if ctx.rng.random() > 0.45:
        return
    roads = [r for r in ctx.net.roads if abs(r.centreline.project(centre[None])[1][0]) < 60.0]
    if not roads:
        return
    road = ctx.pick(roads)
    side = ctx.pick([-1.0, 1.0])
    barrier = ctx.rng.random() < 0.5
    line = road.centreline.offset(side * (road.half_width + (1.2 if barrier else 0.4)))
    s_c = float(line.project(centre[None])[0][0]) + ctx.u(-40.0, 40.0)
    n = int(ctx.rng.integers(2, 5))
    for s in np.clip(s_c + np.arange(n) * (2.2 if barrier else 3.0), 0.0, line.length):
        x, y, h = line.interpolate(s)
        if barrier:
            ctx.sit.statics.append(StaticObject(float(x), float(y), float(h), 2.0, 0.5, 1.0, 'barrier'))
        else:
            ctx.sit.statics.append(StaticObject(float(x), float(y), float(h), 0.45, 0.45, 0.75, 'traffic_cone'))


def add_sidewalk_walkers(ctx: _Ctx, centre: np.ndarray, count: int) -> None:
    """Walkers along sidewalks of the roads near ``centre`` (they do not cross)."""
    roads = [r for r in ctx.net.roads if r.centreline.project(centre[None])[1][0] ** 2 < 120.0**2]
    for _ in range(count):
        if not roads:
            return
        road = ctx.pick(roads)
        side = ctx.pick([-1.0, 1.0])
        line = road.centreline.offset(side * (road.half_width + 1.25))
        s_c, _ = line.project(centre[None])
        s0 = float(np.clip(s_c[0] + ctx.u(-60.0, 60.0), 0.0, line.length - 35.0))
        s1 = s0 + ctx.u(25.0, 35.0)
        pts = line.interpolate(np.linspace(s0, s1, 8))[:, :2]
        if ctx.rng.random() < 0.5:
            pts = pts[::-1]
        ctx.sit.pedestrians.append(walk(Walk(pts, speed=ctx.u(0.9, 1.5), start_time=ctx.u(0.0, 6.0)), NUM_FRAMES))


def crossing_walk(ctx: _Ctx, cw, start_time: float, speed: float, reverse: bool, shift: float, pauses=()) -> Pedestrian:
    axis = cw.end - cw.start
    axis /= np.linalg.norm(axis)
    along = np.array([-axis[1], axis[0]]) * shift
    a, b = cw.start - axis * 1.5 + along, cw.end + axis * 2.0 + along
    if reverse:
        a, b = cw.end + axis * 1.5 + along, cw.start - axis * 2.0 + along
    ped = walk(Walk(np.stack([a, b]), speed=speed, start_time=start_time, pauses=list(pauses)), NUM_FRAMES)
    ctx.sit.pedestrians.append(ped)
    return ped


def crosswalks_on(ctx: _Ctx, path: Path, s_min: float, s_max: float) -> list[tuple[float, object]]:
    """(arc length, crosswalk) of the crosswalks the path crosses between s_min and s_max."""
    out = []
    line = path.line.linestring()
    for cw in ctx.net.crosswalks.values():
        if not line.intersects(cw.polygon):
            continue
        s = path.line.project(np.array(cw.polygon.centroid.coords))[0]
        if s_min <= s[0] <= s_max:
            out.append((float(s[0]), cw))
    return sorted(out, key=lambda x: x[0])


def add_cones(ctx: _Ctx, xy: np.ndarray, heading: float, n: int, spacing: float = 2.0) -> None:
    d = np.array([math.cos(heading), math.sin(heading)])
    for i in range(n):
        p = xy + d * spacing * i
        ctx.sit.statics.append(StaticObject(float(p[0]), float(p[1]), heading, 0.45, 0.45, 0.75, 'traffic_cone'))


def lane_point(lane, s: float, lateral: float) -> np.ndarray:
    x, y, h = lane.baseline.interpolate(s)
    return np.array([x - lateral * math.sin(h), y + lateral * math.cos(h)])


# ---------------------------------------------------------------------------------------------------------
# the long tail: ingredients that make driving hard, added to the situations below


def add_cyclist(ctx: _Ctx, lane_id: int, s: float, kerb: bool) -> Vehicle:
    """A cyclist (nuPlan category ``bicycle``) riding at 3.5-6.5 m/s on ``lane_id`` from ``s``: near the kerb
    (0.5 m from the lane's right edge) or in the lane (0.3-0.8 m right of its centre)."""
    lane = ctx.net.edges[lane_id]
    path = path_from_edges(ctx.net, extend_forward(ctx.net, [lane_id], 300.0, ctx.rng))
    v = ctx.u(3.5, 6.5)
    driver = ctx.agent_driver(a_max=ctx.u(0.6, 1.0), b=ctx.u(1.5, 2.5), headway=1.5, lat_acc=2.0)
    lateral = -(lane.width / 2 - 0.5) if kerb else -ctx.u(0.3, 0.8)
    dims = (ctx.u(1.7, 1.9), ctx.u(0.6, 0.7), ctx.u(1.6, 1.8))
    bike = Vehicle(path, s, v, *dims, driver=driver, category='bicycle', lateral=lateral)
    bike.v0_schedule = [(0.0, v)]
    ctx.sit.long_tail.append('cyclist_kerb' if kerb else 'cyclist_in_lane')
    ctx.humanize(bike)
    if bike.drift is not None:  # riders wobble less than they would need to leave the lane
        bike.drift = (min(bike.drift[0], 0.3), *bike.drift[1:])
    ctx.sit.vehicles.append(bike)
    return bike


def add_red_light_runner(ctx: _Ctx, iid: int, ego_slot: int, t_green: float) -> Vehicle | None:
    """A car on a crossing approach that ignores its red and crosses its stop line 0.5 s before to 1.5 s
    after the ego's green (hard: up to 2.5 s after), at 80-100 % of the limit."""
    net = ctx.net
    inter = net.intersections[iid]
    options = []
    for lane, slot in sorted(inter.approaches.items()):
        conn = connector_to(net, lane, 'straight')
        if slot != ego_slot and conn is not None:
            options.append((lane, conn))
    if not options:
        return None
    lane, conn = ctx.pick(options)
    v = net.edges[lane].speed_limit * ctx.u(0.8, 1.0)
    t_cross = t_green + (ctx.u(-0.5, 2.5) if ctx.hard else ctx.u(-0.5, 1.5))
    edges = extend_backward(net, [lane, conn], v * t_cross + 20.0, ctx.rng)
    path = path_from_edges(net, extend_forward(net, edges, 600.0, ctx.rng))
    s_stop = _edge_offset(path, conn)
    s0 = s_stop - v * t_cross
    if s0 < 2.0:
        return None
    driver = ctx.agent_driver(ignores_lights=True, speed_factor=1.0, a_max=ctx.u(1.5, 2.5))
    ctx.sit.long_tail.append('red_light_runner')
    return ctx.car(path, s0, v, driver=driver)


def add_oncoming(ctx: _Ctx, iid: int, lane_id: int, slot: int, t_green: float) -> None:
    """An unprotected left turn: the opposite approach shares the ego's green (a permissive phase) and a
    column of oncoming cars (0-2 queued at the line of each lane, then, on one lane or sometimes two, more
    arriving 2-6 s apart, with one gap of 6-9 s) drives straight through it."""
    net = ctx.net
    inter = net.intersections[iid]
    h_ego = float(net.edges[lane_id].baseline.heading[-1])
    flowing = None  # the one oncoming lane with a moving column (the others have their queue only)
    ctx.sit.long_tail.append('unprotected_left')
    for lane, opp_slot in sorted(inter.approaches.items()):
        h = float(net.edges[lane].baseline.heading[-1])
        conn = connector_to(net, lane, 'straight')
        if opp_slot == slot or conn is None or abs(math.remainder(h - h_ego - math.pi, 2 * math.pi)) > 0.5:
            continue
        ctx.sit.shared_phase[(iid, opp_slot)] = slot
        length = net.edges[lane].baseline.length
        path = path_from_edges(net, extend_forward(net, [lane, conn], length + 500.0, ctx.rng))
        v = net.edges[lane].speed_limit * ctx.u(0.7, 0.9)
        pos = length - 1.5 - ctx.u(0.0, 3.0)
        for _ in range(int(ctx.rng.integers(0, 3))):  # queued at the red before the green
            car = ctx.car(path, 0.0, 0.0)
            ctx.column.add(car)
            car.s = pos - car.length / 2
            pos -= car.length + ctx.u(2.0, 3.0)
        if flowing is not None and ctx.rng.random() < 0.7:
            continue
        flowing = lane
        # then a moving column, spaced in time at the line, with one gap of 6-9 s a human would take
        t = t_green + ctx.u(1.0, 3.0)
        green = net.intersections[iid].plan.green_s
        gap_from = t_green + ctx.u(3.0, max(green - 7.0, 3.5))
        gap = (gap_from, gap_from + ctx.u(6.0, 9.0))
        while pos > 10.0:
            s0 = length - v * t
            if s0 < pos - 8.0 and s0 > 5.0 and not gap[0] < t < gap[1]:
                ctx.column.add(ctx.car(path, s0, v))
                pos = s0 - 6.0
            t += ctx.u(2.0, 6.0)
            if length - v * t < 5.0:
                break


def accept_gap(ctx: _Ctx) -> None:
    """The expert of an unprotected turn waits at the line until the conflict area of its connector stays
    clear of other vehicles long enough for it to pull through from a standstill (its gap acceptance).
    The other vehicles' motion does not depend on a waiting ego, so a rollout with the ego held at the
    line shows when the gaps come, and one with the ego released shows how long it needs at each point
    of its turn. Background cars that fill the oncoming column's gap are left out of the situation (and
    the rollout redone, as their followers then move up)."""
    conn, t_from = ctx.gap_acceptance
    ego, net = ctx.sit.ego, ctx.net
    s_line = _edge_offset(ego.path, conn)
    line = net.edges[conn].baseline
    pts = line.interpolate(np.arange(0.0, line.length, 2.0))[:, :2]
    reach = 2.0 + PACIFICA.length / 2
    t_go = t_from + ctx.u(0.6, 1.2)
    hold = (0.0, LOG_S + 1.0, s_line - 0.5)
    for _ in range(4):
        ego.virtual_stops.append(hold)
        rollout = simulate_situation(ctx.sit)
        ego.virtual_stops.remove(hold)
        # released once it has (almost) stopped at the line, not before the green and its reaction time
        slow = np.flatnonzero(rollout.speed[0, int(t_go / DT) :] < 0.5)
        k_ref = int(t_go / DT) + (int(slow[0]) if len(slow) else 0)
        # the ego released from the line at k_ref: frames (relative to k_ref) it spends near each point,
        # with 0.5 s of margin either side
        ego.virtual_stops.append((0.0, k_ref * DT, s_line - 0.5))
        released = simulate_situation(ctx.sit)
        ego.virtual_stops.pop()
        pose = released.pose[0]
        centre = pose[:, :2] + PACIFICA.rear_axle_to_center * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        windows = []
        for j, p in enumerate(pts):
            near = np.flatnonzero(np.linalg.norm(centre[k_ref:] - p, axis=1) < reach)
            if len(near):
                windows.append((j, max(int(near[0]) - 10, 0), int(near[-1]) + 11))
        if not windows:
            raise Retry('the ego does not get through its turn')
        # the turn starts while the ego's light is green and at least 4 s before the log ends
        conn_edge = net.edges[conn]
        green = light_status(ctx.sit)[(conn_edge.intersection, conn_edge.signal_slot)] == 'green'
        not_green = np.flatnonzero(~green[k_ref:])
        last = min(NUM_FRAMES - int(4.0 / DT), k_ref + (int(not_green[0]) if len(not_green) else NUM_FRAMES))
        per_vehicle = {}  # vehicle -> near[j, k]: within reach of connector point j at frame k
        for i, veh in enumerate(ctx.sit.vehicles[1:], start=1):
            if conn not in veh.path.edges():
                near = np.linalg.norm(rollout.pose[i, None, :, :2] - pts[:, None], axis=-1) < 2.0 + veh.length / 2
                if near.any():
                    per_vehicle[veh] = near

        k = _first_gap(list(per_vehicle.values()), windows, k_ref, last)
        k_column = _first_gap([o for v, o in per_vehicle.items() if v in ctx.column], windows, k_ref, last)
        if k < last and k <= k_column + int(1.0 / DT):
            ego.virtual_stops.append((0.0, k * DT, s_line - 0.5))
            return
        if k_column >= last:
            break
        gone = {v for v, occ in per_vehicle.items() if _blocked(occ, windows, k_column)}
        ctx.sit.vehicles = [v for v in ctx.sit.vehicles if v not in gone]
    raise Retry('no gap in the oncoming traffic for the unprotected turn')


def _blocked(occupied: np.ndarray, windows, k: int) -> bool:
    """Whether an ego released at frame ``k`` meets ``occupied[j, frame]`` within its window at any point."""
    return any(occupied[j, k + lo : k + hi].any() for j, lo, hi in windows)


def _first_gap(occupancies: list[np.ndarray], windows, k_from: int, k_last: int) -> int:
    """The first release frame from ``k_from`` (up to ``k_last``) that none of ``occupancies`` blocks."""
    if not occupancies:
        return k_from
    occupied = np.logical_or.reduce(occupancies)
    k = k_from
    while k < k_last and _blocked(occupied, windows, k):
        k += 1
    return k


def _kerb_offset(lane) -> float:
    """Lateral offset (negative: right) of the kerb from a rightmost lane's baseline."""
    return -(lane.width / 2 + SHOULDER_W)


def add_jaywalker(ctx: _Ctx, ego: Vehicle, t_arrive: float, occluder: bool = True) -> Pedestrian | None:
    """A walker who steps into the road away from any crosswalk, from behind a van or bus parked on the kerb
    (``occluder``), and crosses the ego's roadblock; it reaches the ego's lane 1.8-3.5 s (hard: 1.2-2.5 s)
    before the ego would get there at its current speed."""
    net = ctx.net
    s_x = ego.s + ego.front + ego.v * t_arrive
    lane_id = ego.path.piece_at(s_x).edge
    lane = net.edges[lane_id]
    if lane.kind != 'lane':
        return None
    rb = net.roadblocks[lane.roadblock]
    right = net.edges[rb.lanes[-1]]
    xy = ego.path.line.interpolate(s_x)[None, :2]
    s_r = float(right.baseline.project(xy)[0][0])
    if s_r < 15.0 or s_r > right.baseline.length - 10.0:
        return None
    kerb = _kerb_offset(right)
    if occluder:
        long = ctx.rng.random() < 0.35
        car = ctx.car(path_from_edges(net, [right.id]), 0.0, 0.0, long=long, parked=True, lateral=kerb + 0.3)
        car.s = s_r - 1.0 - car.length / 2
    # from the sidewalk, just ahead of the occluder, across every lane of the roadblock
    width = sum(net.edges[e].width for e in rb.lanes)
    a = lane_point(right, s_r, kerb - 1.0)
    b = lane_point(right, s_r + ctx.u(-2.0, 2.0), right.width / 2 + width + 1.0)
    speed = ctx.u(1.2, 2.0)  # a brisk step, some run
    to_lane = abs(float(right.baseline.project(a[None])[1][0]) - float(lane.baseline.project(xy)[1][0]))
    to_lane = max(to_lane - lane.width / 2 - 0.3, 0.0)
    lead = ctx.u(1.2, 2.5) if ctx.hard else ctx.u(1.8, 3.5)
    start = t_arrive - lead - to_lane / speed - speed / 0.8 / 2
    if start < 0.5:
        return None
    ped = walk(Walk(np.stack([a, b]), speed=speed, start_time=start, accel=0.8), NUM_FRAMES)
    ctx.sit.pedestrians.append(ped)
    ctx.sit.long_tail.append('jaywalker')
    return ped


def add_kerb_lingerer(ctx: _Ctx, lane_id: int, s: float) -> Pedestrian:
    """A walker who comes to the kerb of a rightmost lane at ``s`` and lingers there 4-12 s (looking, on the
    phone) before walking on along the sidewalk."""
    lane = ctx.net.edges[lane_id]
    kerb = _kerb_offset(lane)
    a = lane_point(lane, s - ctx.u(3.0, 6.0), kerb - 2.0)
    b = lane_point(lane, s, kerb - 0.45)
    c = lane_point(lane, s + ctx.u(3.0, 8.0), kerb - 1.5)
    line_ab = float(np.linalg.norm(b - a))
    spec = Walk(np.stack([a, b, c]), speed=ctx.u(0.9, 1.4), start_time=ctx.u(0.0, 3.0))
    spec.pauses = [(line_ab, ctx.u(4.0, 12.0))]
    ped = walk(spec, NUM_FRAMES)
    ctx.sit.pedestrians.append(ped)
    ctx.sit.long_tail.append('kerb_lingerer')
    return ped


def stop_and_go(ctx: _Ctx, veh: Vehicle, v: float, t_from: float) -> None:
    """A stop-and-go wave through ``veh``: 2-3 stops of 1-3 s, 4-7 s apart, from ``t_from`` on, each braking
    at 2.5-4 m/s^2 (hard 3.5-5.5 m/s^2) from about ``v`` to a standstill (a brake event, wherever the
    vehicle is then: a stop line placed ahead of time missed the vehicle, which mostly never stopped)."""
    t = t_from
    for _ in range(int(ctx.rng.integers(2, 4))):
        decel = ctx.u(3.5, 5.5) if ctx.hard else ctx.u(2.5, 4.0)
        veh.brake_events.append((t, t + ctx.u(1.0, 3.0) + v / decel, decel))
        veh.driver.brake_max = max(veh.driver.brake_max, decel)
        t += ctx.u(4.0, 7.0) + v / decel
    veh.driver.b = max(veh.driver.b, 3.0)
    ctx.sit.long_tail.append('stop_and_go')


def add_double_parked(ctx: _Ctx, centre: np.ndarray, avoid: set[int]) -> None:
    """A car standing double-parked in a lane near ``centre`` (not one of ``avoid``), cones behind it."""
    lanes = ctx.lanes(
        lambda e: (
            e.id not in avoid
            and e.baseline.length > 60.0
            and shapely.distance(e.polygon, shapely.Point(centre)) < 60.0
            and e.right is None
        )
    )
    if not lanes:
        return
    lane = ctx.net.edges[ctx.pick(lanes)]
    s = ctx.u(20.0, lane.baseline.length - 20.0)
    car = ctx.car(path_from_edges(ctx.net, [lane.id]), s, 0.0, parked=True, lateral=ctx.u(-0.9, -0.3))
    xy = lane_point(lane, s - car.length / 2 - 3.0, -0.6)
    add_cones(ctx, xy, float(lane.baseline.interpolate(s)[2]) + math.pi, 2, 1.5)
    ctx.sit.long_tail.append('double_parked')


# ---------------------------------------------------------------------------------------------------------
# the situations


def _intersection_start(ctx: _Ctx, turn: str) -> None:
    """Ego at a signalized approach: waiting at red (maybe in a queue) or rolling up; the light turns green
    around the anchor and the ego starts its turn or straight traversal."""
    net = ctx.net
    options = []
    for iid, inter in sorted(net.intersections.items()):
        for lane, slot in sorted(inter.approaches.items()):
            conn = connector_to(net, lane, turn)
            if conn is not None and net.edges[lane].baseline.length > 60.0:
                options.append((iid, slot, lane, conn))
    iid, slot, lane, conn = ctx.pick(options)
    path, s_lane = ctx.path_around([lane, conn], 80.0, 260.0)
    s_stop = s_lane + net.edges[lane].baseline.length
    waiting = ctx.rng.random() < 0.7
    permissive = turn == 'left' and ctx.chance(0.7, 0.7)
    queue = int(ctx.rng.integers(0, 2)) if waiting and not permissive else 0
    # Waiting: the green comes so that the ego pulls into the intersection around the anchor.
    t_green = T_ANCHOR - ctx.u(1.5, 3.0) - 1.5 * queue if waiting else ctx.u(0.5, 3.0)
    ctx.green_at(iid, slot, t_green)
    pos = s_stop - 1.5
    for _ in range(queue):
        veh = ctx.car(path, 0.0, 0.0, driver=ctx.agent_driver(a_max=ctx.u(1.5, 2.2)))
        veh.s = pos - veh.length / 2
        pos -= veh.length + ctx.u(2.0, 3.0)
    v0 = ctx.u(5.0, 9.0)
    brisk = dict(a_max=ctx.u(1.4, 1.8))
    if waiting:
        ctx.ego(path, pos - 3.5 - PACIFICA.front_length - ctx.u(0.0, 12.0), ctx.u(0.0, 2.5), **brisk)
    else:
        ctx.ego(path, s_stop - v0 * ctx.u(T_ANCHOR - 1.0, T_ANCHOR + 0.5), v0, **brisk)
    if permissive:
        add_oncoming(ctx, iid, lane, slot, t_green)
        ctx.gap_acceptance = (conn, t_green)
    if turn != 'right' and ctx.chance(0.35, 0.4):
        add_red_light_runner(ctx, iid, slot, t_green)
    if turn in ('left', 'right') and ctx.rng.random() < (0.6 if ctx.hard else 0.35):
        for _s_cw, cw in crosswalks_on(ctx, path, s_stop + 8.0, s_stop + 45.0)[:1]:
            crossing_walk(
                ctx, cw, t_green + ctx.u(-4.0, 1.0), ctx.u(1.1, 1.6), ctx.rng.random() < 0.5, ctx.u(-1.0, 1.0)
            )
    centre = net.intersections[iid].center
    add_background(ctx, centre, int(ctx.rng.integers(6, 12 if ctx.hard else 9)))
    add_sidewalk_walkers(ctx, centre, int(ctx.rng.integers(1, 5)))


def starting_left_turn(ctx: _Ctx) -> None:
    _intersection_start(ctx, 'left')


def starting_right_turn(ctx: _Ctx) -> None:
    _intersection_start(ctx, 'right')


def starting_straight_traffic_light_intersection_traversal(ctx: _Ctx) -> None:
    _intersection_start(ctx, 'straight')


def _road_lane(ctx: _Ctx, min_len: float, pred=lambda e: True) -> int:
    lanes = ctx.lanes(lambda e: e.baseline.length > min_len and pred(e))
    return ctx.pick(lanes)


def _free_lane_start(ctx: _Ctx, v: float, min_len: float = 120.0, pred=lambda e: True):
    """A path whose first long lane holds the ego at the anchor; returns (path, anchor s)."""
    lane = _road_lane(ctx, min_len, pred)
    path, s_lane = ctx.path_around([lane], v * T_ANCHOR + 20.0, v * (LOG_S - T_ANCHOR) + 120.0)
    s_anchor = s_lane + ctx.u(0.2, 0.5) * ctx.net.edges[lane].baseline.length
    return path, s_anchor, lane


def stopping_with_lead(ctx: _Ctx) -> None:
    v = ctx.u(7.0, 12.0)
    path, s_anchor, lane = _free_lane_start(ctx, v, pred=lambda e: e.speed_limit > 10.0)
    ego = ctx.ego(path, s_anchor - v * T_ANCHOR, v)
    gap = (ctx.u(10.0, 16.0) if ctx.hard else ctx.u(16.0, 28.0)) + v * 0.6
    lead = ctx.lead_on(ego, path, gap, v)
    lead.v0_schedule = [(0.0, v)]
    decel = ctx.u(3.5, 6.0) if ctx.hard else ctx.u(1.5, 3.5)
    t_brake = T_ANCHOR - ctx.u(0.0, 1.5)
    s_brake = lead.s + v * t_brake
    stop_s = s_brake + v * v / (2 * decel) + 2.0
    lead.virtual_stops.append((t_brake, t_brake + ctx.u(7.0, 11.0), stop_s))
    lead.driver.b = max(lead.driver.b, decel)
    lead.driver.brake_max = max(lead.driver.brake_max, decel + 0.5)
    if decel > 4.0:
        ctx.sit.long_tail.append('hard_braking_lead')
    add_background(ctx, path.line.interpolate(s_anchor)[:2], int(ctx.rng.integers(4, 9)))
    add_sidewalk_walkers(ctx, path.line.interpolate(s_anchor)[:2], int(ctx.rng.integers(0, 4)))


def following_lane_with_lead(ctx: _Ctx) -> None:
    v = ctx.u(7.0, 13.0)
    path, s_anchor, lane = _free_lane_start(ctx, v, pred=lambda e: e.speed_limit > 10.0)
    ego = ctx.ego(path, s_anchor - v * T_ANCHOR, v)
    gap = ctx.u(1.0, 1.6) * v + 6.0
    if ctx.chance(0.15, 0.25):  # the lead is a cyclist riding in the lane
        bike = add_cyclist(ctx, lane, 0.0, kerb=False)
        bike.path = path
        bike.s = _path_s(path, ego.path, ego.s) + ego.front + gap * 0.6 + bike.length / 2
    else:
        lead = ctx.lead_on(ego, path, gap, v * ctx.u(0.95, 1.05))
        sched = []
        for _ in range(int(ctx.rng.integers(1, 4))):
            sched.append((ctx.u(0.0, LOG_S), ctx.u(0.6, 1.0) * ctx.net.edges[lane].speed_limit))
        lead.v0_schedule = sorted(sched)
        if ctx.chance(0.25, 0.45):
            stop_and_go(ctx, lead, v, ctx.u(T_ANCHOR - 2.0, T_ANCHOR + 1.0))
    if ctx.chance(0.3, 0.3):
        add_jaywalker(ctx, ego, ctx.u(T_ANCHOR + 0.5, T_ANCHOR + 4.0))
    centre = path.line.interpolate(s_anchor)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(4, 9)))
    add_sidewalk_walkers(ctx, centre, int(ctx.rng.integers(0, 4)))


#: a timidity trap (issue 23), probability (normal, hard) of the behind_long_vehicle draws on a multi-lane
#: road: the long vehicle ahead stands in the ego's own lane for the rest of the log (a bus at a stop, a truck
#: broken down), 0.75-0.9 m off the lane's centre, away from the neighbouring lane the expert overtakes in, so
#: that a lateral offset of 2 m passes it and 1 m does not.
STANDING_P = (0.3, 0.5)
STANDING_LATERAL = (0.75, 0.9)


def behind_long_vehicle(ctx: _Ctx) -> None:
    v = ctx.u(5.0, 10.0)
    path, s_anchor, lane = _free_lane_start(ctx, v)
    ego = ctx.ego(path, s_anchor - v * T_ANCHOR, v)
    lead = ctx.lead_on(
        ego,
        path,
        ctx.u(1.2, 2.0) * v + 5.0,
        v,
        long=True,
        driver=ctx.agent_driver(a_max=ctx.u(0.6, 1.1), speed_factor=ctx.u(0.6, 0.85)),
    )
    if ctx.rng.random() < 0.5:
        lead.virtual_stops.append((ctx.u(4.0, 9.0), ctx.u(10.0, 14.0), lead.s + ctx.u(40.0, 70.0)))
    edge = ctx.net.edges[lane]
    if (edge.left is not None or edge.right is not None) and ctx.trap(*STANDING_P):
        standing_long_vehicle(ctx, ego, lead, path, lane)
    centre = path.line.interpolate(s_anchor)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(4, 9)))
    add_sidewalk_walkers(ctx, centre, int(ctx.rng.integers(0, 3)))


def standing_long_vehicle(ctx: _Ctx, ego: Vehicle, bus: Vehicle, path: Path, lane: int) -> None:
    """The long vehicle ahead stops in the ego's lane, off its centre (a bus pulling in at a stop, a truck
    breaking down), and stands there for the rest of the log; the expert overtakes it in the neighbouring
    lane (the left one where there is one). Only a planner that moves over far enough passes
    (PDM-Closed's 2 m proposal does, its 1 m one does not); one that waits behind it makes no progress.
    Draws from the traps' stream only; where there is no room for it, nothing changes."""
    net, r = ctx.net, ctx.trap_rng
    edge = net.edges[lane]
    side = 1.0 if edge.left is not None else -1.0  # the overtaking side (left positive)
    other = edge.left if side > 0 else edge.right
    s_lane = _edge_offset(path, lane)
    s_stop = bus.s + float(r.uniform(25.0, 45.0))  # where the bus's centre comes to rest
    lc_end = s_stop - bus.length / 2 - float(r.uniform(6.0, 12.0))
    lc_len = float(r.uniform(25.0, 35.0))
    lc_start = lc_end - lc_len
    lane_end = s_lane + net.edges[lane].baseline.length
    if lc_start < max(s_lane + 1.0, ego.s + ego.front + 5.0) or s_stop + bus.length / 2 > lane_end - 2.0:
        return
    edges = path.edges()
    i = edges.index(lane)
    full = extend_forward(net, [*edges[: i + 1], other], path.length + 200.0, r)
    new = path_from_edges(net, full, {i: (lc_start - s_lane, lc_len)})
    ego.path = smooth_path(new, 2.5 if ctx.sit.expert_style != 'corner_cutting' else float(r.uniform(3.5, 5.0)))
    bus.lateral = -side * float(r.uniform(*STANDING_LATERAL))
    bus.drift = None
    bus.virtual_stops = [(0.0, LOG_S + 1.0, s_stop)]
    ctx.sit.long_tail.append('standing_long_vehicle')


def high_magnitude_speed(ctx: _Ctx) -> None:
    fast = max(e.speed_limit for e in ctx.net.lanes())
    v = fast * ctx.u(0.85, 0.95)
    path, s_anchor, lane = _free_lane_start(ctx, v, min_len=300.0, pred=lambda e: e.speed_limit >= fast - 0.1)
    ctx.ego(path, s_anchor - v * T_ANCHOR, v, speed_factor=ctx.u(0.93, 0.98), lat_acc=2.0)
    centre = path.line.interpolate(s_anchor)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(3, 8)), radius=250.0)


def low_magnitude_speed(ctx: _Ctx) -> None:
    v = ctx.u(1.0, 3.0)
    path, s_anchor, lane = _free_lane_start(ctx, 6.0, min_len=90.0)
    ego = ctx.ego(path, s_anchor - v * T_ANCHOR, v)
    slow = ctx.u(1.5, 3.5)
    lead = ctx.lead_on(ego, path, ctx.u(5.0, 9.0), v, driver=ctx.agent_driver(a_max=ctx.u(0.5, 0.9), headway=1.5))
    lead.v0_schedule = [(0.0, slow)]
    if ctx.rng.random() < 0.5:
        lead.virtual_stops.append((ctx.u(3.0, 8.0), ctx.u(9.0, 13.0), lead.s + ctx.u(8.0, 20.0)))
    rightmost = ctx.net.edges[ctx.net.roadblocks[ctx.net.edges[lane].roadblock].lanes[-1]]
    if ctx.chance(0.3, 0.5):
        s_lane = float(rightmost.baseline.project(path.line.interpolate(ego.s)[None, :2])[0][0])
        add_kerb_lingerer(ctx, rightmost.id, min(s_lane + ctx.u(5.0, 25.0), rightmost.baseline.length - 5.0))
    centre = path.line.interpolate(s_anchor)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(4, 9)))
    add_sidewalk_walkers(ctx, centre, int(ctx.rng.integers(1, 5)))


def high_lateral_acceleration(ctx: _Ctx) -> None:
    net = ctx.net

    def curvature(lane):
        return np.abs(np.gradient(np.unwrap(lane.baseline.heading), lane.baseline.s))

    # Lanes with a bend sharp enough for 3.6 m/s^2 at the speed limit (so 3.3 at 96 % of it), leading
    # into the town.
    lanes = ctx.lanes(
        lambda e: (
            bool(e.successors)
            and e.speed_limit**2 * float(np.convolve(curvature(e), np.ones(9) / 9, mode='same').max()) > 3.6
        )
    )
    if not lanes:
        raise Retry('no sharp bend in this town')
    lane = net.edges[ctx.pick(lanes)]
    kappa = curvature(lane)
    s_apex = float(lane.baseline.s[int(np.argmax(np.convolve(kappa, np.ones(9) / 9, mode='same')))])
    lat = ctx.u(2.6, 3.3)
    v = min(lane.speed_limit, math.sqrt(lat / max(kappa.max(), 1e-3)))
    path, s_lane = ctx.path_around([lane.id], v * T_ANCHOR + 60.0, v * (LOG_S - T_ANCHOR) + 100.0)
    s_event = s_lane + s_apex - v * ctx.u(1.0, 3.0)
    ctx.ego(path, s_event - v * T_ANCHOR, v, lat_acc=lat, yaw_rate=0.55, speed_factor=ctx.u(0.96, 1.0), plan_decel=0.7)
    centre = path.line.interpolate(s_event)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(2, 6)))
    # Nothing but the road in the bend: the TTC metric projects the ego straight ahead, which in a 30 m bend
    # sweeps 1-2 m across the oncoming lane and the kerb, so any car or object there gave every planner
    # (and the expert) a TTC violation: an artefact of the scene, not of driving.
    apex = shapely.LineString(lane.baseline.interpolate(np.linspace(s_apex - 40.0, s_apex + 40.0, 33))[:, :2])
    bend = apex.buffer(12.0)
    own = set(path.edges())
    ctx.sit.vehicles = [
        v
        for v in ctx.sit.vehicles
        if v.expert or set(v.path.edges()) & own or not v.path.line.linestring().intersects(bend)
    ]
    ctx.sit.statics = [o for o in ctx.sit.statics if not bend.contains(shapely.Point(o.x, o.y))]
    ctx.sit.pedestrians = [p for p in ctx.sit.pedestrians if not shapely.intersects(bend, shapely.points(p.xy)).any()]


def traversing_pickup_dropoff(ctx: _Ctx) -> None:
    net = ctx.net
    bay = ctx.pick(sorted(net.bays.values(), key=lambda b: b.id))
    lane = net.edges[bay.lane]
    rb = net.roadblocks[lane.roadblock]
    v = ctx.u(5.0, 9.0)
    multi = len(rb.lanes) > 1
    ego_lane = lane.id
    double = multi and ctx.rng.random() < 0.7
    lane_changes = None
    edges = [ego_lane]
    if double:
        left = net.edges[lane.left]
        s_dp = ctx.u(bay.s_start + 5.0, bay.s_end - 5.0)
        if ctx.rng.random() < 0.5:
            edges = [lane.id, left.id]
            lane_changes = {0: (max(s_dp - ctx.u(45.0, 60.0), 2.0), ctx.u(30.0, 40.0))}
        else:
            edges = [left.id]
    back = v * T_ANCHOR + 30.0
    full = extend_backward(net, edges, back, ctx.rng)
    shift = len(full) - len(edges)
    full = extend_forward(net, full, back + 400.0, ctx.rng)
    lc = None if lane_changes is None else {shift: lane_changes[0]}
    path = path_from_edges(net, full, lc)
    s_lane = _edge_offset(path, edges[0])
    s_bay = s_lane + bay.s_start
    ctx.ego(path, s_bay - v * ctx.u(T_ANCHOR - 0.5, T_ANCHOR + 1.5), v)
    # Parked in the bay, one may stand double-parked in the lane with hazard-like cones behind it.
    lane_path = path_from_edges(net, [lane.id])
    s = bay.s_start + ctx.u(1.0, 4.0)
    while s < bay.s_end - 5.0:
        bus = ctx.rng.random() < (0.3 if ctx.hard else 0.15) and s + 16.0 < bay.s_end
        car = ctx.car(lane_path, s, 0.0, long=bus, parked=True, lateral=bay.offset + ctx.u(-0.2, 0.3))
        car.s = s + car.length / 2
        s += car.length + ctx.u(1.5, 6.0)
        if ctx.rng.random() < 0.25:
            s += ctx.u(4.0, 10.0)
    if double:
        car = ctx.car(lane_path, s_dp, 0.0, parked=True, lateral=ctx.u(-0.9, -0.3))
        xy = lane_point(lane, s_dp - car.length / 2 - 3.0, -0.6)
        add_cones(ctx, xy, float(lane.baseline.interpolate(s_dp)[2]) + math.pi, 2, 1.5)
    # Passengers walking between the bay and the sidewalk.
    for _ in range(int(ctx.rng.integers(1, 4))):
        s_p = ctx.u(bay.s_start, bay.s_end)
        a = lane_point(lane, s_p, bay.offset - 0.3)
        b = lane_point(lane, s_p + ctx.u(-3.0, 3.0), bay.offset - 3.2)
        pts = np.stack([a, b]) if ctx.rng.random() < 0.5 else np.stack([b, a])
        ctx.sit.pedestrians.append(walk(Walk(pts, speed=ctx.u(0.8, 1.3), start_time=ctx.u(0.0, 8.0)), NUM_FRAMES))
    if ctx.chance(0.5, 0.6):  # one steps out between the parked cars and crosses the road
        add_jaywalker(ctx, ctx.sit.ego, ctx.u(T_ANCHOR + 0.5, T_ANCHOR + 4.0), occluder=False)
    if ctx.chance(0.25, 0.4):
        add_kerb_lingerer(ctx, lane.id, ctx.u(bay.s_start, bay.s_end))
    if multi and not double:
        other = net.edges[rb.lanes[0]]
        ctx.car(
            path_from_edges(net, extend_forward(net, [other.id], 300.0, ctx.rng)),
            max(bay.s_start - ctx.u(0.0, 30.0), 1.0),
            v,
        )
    centre = bay.polygon.centroid
    add_background(ctx, np.array(centre.coords[0]), int(ctx.rng.integers(3, 8)))


def waiting_for_pedestrian_to_cross(ctx: _Ctx) -> None:
    net = ctx.net
    mid = sorted((c for c in net.crosswalks.values() if c.intersection is None), key=lambda c: c.id)
    cw = ctx.pick(mid)
    rb = net.roadblocks[ctx.pick(list(cw.roadblocks))]
    lane = net.edges[ctx.pick(rb.lanes)]
    v = ctx.u(6.0, 0.95 * lane.speed_limit)
    path, s_lane = ctx.path_around([lane.id], v * T_ANCHOR + 80.0, v * (LOG_S - T_ANCHOR) + 100.0)
    s_cw = float(path.line.project(np.array(cw.polygon.centroid.coords))[0][0])
    t_arrive = ctx.u(T_ANCHOR + 0.5, T_ANCHOR + 2.5)
    ctx.ego(path, s_cw - 4.0 - v * t_arrive, v)
    # The first walker reaches the ego's lane `lead` seconds before the ego would reach the crossing.
    lead = ctx.u(1.0, 2.5) if ctx.hard else ctx.u(3.0, 5.0)
    ego_xy = path.line.interpolate(s_cw)[:2]
    n_peds = int(ctx.rng.integers(1, 5 if ctx.hard else 4))
    for k in range(n_peds):
        reverse = ctx.rng.random() < 0.5
        start = cw.end if reverse else cw.start
        speed = ctx.u(1.0, 1.6)
        to_lane = float(np.linalg.norm(ego_xy - start)) + 1.5
        pauses = []
        if ctx.rng.random() < (0.5 if ctx.hard else 0.3):
            pauses.append((ctx.u(0.5, 1.6), ctx.u(0.8, 2.5)))  # hesitates at the curb
        if ctx.hard and ctx.rng.random() < 0.6:  # and stops at the edge of the ego's lane, then steps in
            pauses.append((max(to_lane - ctx.u(2.0, 3.0), 0.5), ctx.u(1.0, 2.5)))
        t_start = t_arrive - lead - to_lane / speed - sum(p for _, p in pauses) + k * ctx.u(0.5, 2.5)
        crossing_walk(ctx, cw, max(t_start, 0.0), speed, reverse, ctx.u(-1.2, 1.2), pauses)
    if ctx.chance(0.3, 0.5):  # and one who waits at the kerb beside it without crossing
        rightmost = net.edges[rb.lanes[-1]]
        s_r = float(rightmost.baseline.project(ego_xy[None])[0][0])
        add_kerb_lingerer(ctx, rightmost.id, s_r - ctx.u(3.0, 6.0))
    add_background(ctx, ego_xy, int(ctx.rng.integers(3, 8)))
    add_sidewalk_walkers(ctx, ego_xy, int(ctx.rng.integers(1, 4)))


def stationary_in_traffic(ctx: _Ctx) -> None:
    net = ctx.net
    options = []
    for iid, inter in sorted(net.intersections.items()):
        for lane, slot in sorted(inter.approaches.items()):
            if net.edges[lane].baseline.length > 70.0:
                options.append((iid, slot, lane))
    iid, slot, lane_id = ctx.pick(options)
    lane = net.edges[lane_id]
    path, s_lane = ctx.path_around([lane_id], 60.0, 260.0)
    s_stop = s_lane + lane.baseline.length
    # Red from the start; the green comes late in the log or after it.
    ctx.green_at(iid, slot, ctx.u(LOG_S - 8.0, LOG_S + 20.0))
    queue = int(ctx.rng.integers(2, 6))
    pos = s_stop - 1.5
    for _ in range(queue):
        car = ctx.car(path, 0.0, 0.0, long=ctx.rng.random() < 0.1)
        car.s = pos - car.length / 2
        pos -= car.length + ctx.u(2.0, 3.5)
    ego = ctx.ego(path, pos - ctx.u(3.2, 4.0) - PACIFICA.front_length, ctx.u(0.0, 0.5))
    for _ in range(int(ctx.rng.integers(0, 3))):
        car = ctx.car(path, 0.0, 0.0)
        car.s = ego.s - ego.rear - ctx.u(6.0, 12.0) - car.length / 2
    # neighbours queued in the other lanes of the approach
    rb = net.roadblocks[lane.roadblock]
    for other in rb.lanes:
        if other == lane_id:
            continue
        p2 = path_from_edges(net, extend_forward(net, [other], 200.0, ctx.rng))
        pos2 = net.edges[other].baseline.length - 1.5
        for _ in range(int(ctx.rng.integers(1, 5))):
            car = ctx.car(p2, 0.0, 0.0)
            car.s = pos2 - car.length / 2
            pos2 -= car.length + ctx.u(2.0, 4.0)
    add_background(ctx, net.intersections[iid].center, int(ctx.rng.integers(4, 10)))
    add_sidewalk_walkers(ctx, net.intersections[iid].center, int(ctx.rng.integers(1, 5)))


def near_multiple_vehicles(ctx: _Ctx) -> None:
    net = ctx.net
    v = ctx.u(5.0, 10.0)
    path, s_anchor, lane_id = _free_lane_start(
        ctx, v, min_len=150.0, pred=lambda e: len(net.roadblocks[e.roadblock].lanes) >= 2
    )
    ego = ctx.ego(path, s_anchor - v * T_ANCHOR, v)
    lane = net.edges[lane_id]
    rb = net.roadblocks[lane.roadblock]
    s_ego_lane = ego.s - _edge_offset(path, lane_id) if ego.s >= _edge_offset(path, lane_id) else 0.0
    density = ctx.u(1.3, 1.8) if ctx.hard else ctx.u(0.9, 1.3)
    # Same lane: a lead; other lanes of the group: a packed column around the ego, from which one car
    # may cut in ahead of the ego around the anchor.
    lead = ctx.lead_on(ego, path, v * ctx.u(1.0, 1.5) + 4.0, v)
    if ctx.chance(0.2, 0.5):
        stop_and_go(ctx, lead, v, ctx.u(T_ANCHOR - 2.0, T_ANCHOR + 2.0))
    cut_in = ctx.rng.random() < (0.7 if ctx.hard else 0.4)
    # how far ahead of the ego it cuts in: closer than 10 m in 60 % of hard and 40 % of normal cut-ins
    close = ctx.chance(0.4, 0.6)
    window = (4.0, 10.0) if close else (10.0, 35.0)
    for other in rb.lanes:
        if other == lane_id:
            continue
        p2 = path_from_edges(net, extend_forward(net, [other], 400.0, ctx.rng))
        pos = s_ego_lane + ctx.u(-20.0, 0.0)
        for _ in range(int(4 * density)):
            ahead = pos - s_ego_lane
            if cut_in and other in (lane.left, lane.right) and window[0] < ahead < window[1]:
                cut_in = False
                length = ctx.u(20.0, 32.0) if close else ctx.u(30.0, 45.0)
                start = pos + v * ctx.u(T_ANCHOR - 2.0, T_ANCHOR)
                if start + length + 5.0 < net.edges[other].baseline.length:
                    edges = extend_forward(net, [other, lane_id], 400.0, ctx.rng)
                    car = ctx.car(path_from_edges(net, edges, {0: (start, length)}), pos, v)
                    ctx.sit.long_tail.append('close_cut_in' if close else 'cut_in')
                    if close:  # it slows as it squeezes in (to 60-85 % of the ego's speed; hard: 30-60 %)
                        slow = ctx.u(0.3, 0.6) if ctx.hard else ctx.u(0.6, 0.85)
                        car.v0_schedule = [(max((start - pos) / max(v, 1.0) - 1.0, 0.0), v * slow)]
                        if ctx.hard:
                            car.driver.b = max(car.driver.b, 3.0)
                    pos += car.length + v * ctx.u(0.9, 1.4) / density + 3.0
                    continue
            car = ctx.car(p2, pos, v * ctx.u(0.9, 1.1))
            pos += car.length + v * ctx.u(0.9, 1.4) / density + 3.0
    # Oncoming column.
    road = net.roads[rb.road]
    opp = road.backward if road.forward == rb.id else road.forward
    if opp is not None:
        for other in net.roadblocks[opp].lanes:
            p3 = path_from_edges(net, extend_forward(net, [other], 300.0, ctx.rng))
            ego_xy = ego.path.line.interpolate(ego.s)[None, :2]
            s_here = float(net.edges[other].baseline.project(ego_xy)[0][0])
            pos = max(s_here - 120.0, 0.0) + ctx.u(0.0, 10.0)
            while pos < min(net.edges[other].baseline.length - 10.0, s_here + 60.0):
                car = ctx.car(p3, pos, net.edges[other].speed_limit * ctx.u(0.6, 0.85))
                pos += car.length + ctx.u(12.0, 25.0) / density
    add_background(ctx, path.line.interpolate(s_anchor)[:2], int(6 * density))
    add_sidewalk_walkers(ctx, path.line.interpolate(s_anchor)[:2], int(ctx.rng.integers(1, 4)))


#: hard changing_lane draws: why the ego changes lanes (else it simply moves over, as in the normal split)
BLOCKED_LANE_P = 0.35
CRAWLER_P = 0.35


def changing_lane(ctx: _Ctx) -> None:
    net = ctx.net
    lanes = ctx.lanes(lambda e: e.baseline.length > 150.0 and (e.left is not None or e.right is not None))
    lane = net.edges[ctx.pick(lanes)]
    target = lane.left if (lane.left is not None and (lane.right is None or ctx.rng.random() < 0.5)) else lane.right
    v = ctx.u(6.0, 0.92 * lane.speed_limit)
    length = float(np.clip(v * ctx.u(4.0, 5.5), 30.0, 70.0))
    s_start = ctx.u(20.0, max(lane.baseline.length - length - 30.0, 21.0))
    back = v * T_ANCHOR + 20.0
    full = extend_backward(net, [lane.id, target], back, ctx.rng)
    shift = len(full) - 2
    # After the change, a turn only the target lane offers (when there is one) makes it required.
    tgt = net.edges[target]
    turns = [net.edges[c].turn for c in tgt.successors]
    own = {net.edges[c].turn for c in lane.successors}
    need = [t for t in turns if t not in own]
    weights = ((need[0], 1.0),) if need else (('straight', 0.6), ('left', 0.2), ('right', 0.2))
    full = extend_forward(net, full, back + 400.0, ctx.rng, turn_weights=weights)
    path = path_from_edges(net, full, {shift: (s_start, length)})
    s_lc = _edge_offset(path, lane.id) + s_start
    t_lc = ctx.u(0.5, 2.5) if ctx.hard else ctx.u(T_ANCHOR - 1.0, T_ANCHOR + 1.0)
    ego = ctx.ego(path, s_lc - v * t_lc, v)
    # Traffic in both lanes, with a gap in the target lane where the ego merges.
    own_path = path_from_edges(net, extend_forward(net, [lane.id], 400.0, ctx.rng))
    tgt_path = path_from_edges(net, extend_forward(net, [target], 400.0, ctx.rng))
    s_lane0 = ego.s - _edge_offset(path, lane.id)
    why = ctx.rng.random() if ctx.hard else 1.0
    if why < BLOCKED_LANE_P:
        # hard: the own lane is blocked past the change (a broken-down car, hazards on), far enough that the
        # expert, which treats both lanes as its own while it changes, has left it before it would brake
        s_block = s_start + length + v * 1.0 + ctx.u(10.0, 25.0)
        ctx.car(own_path, s_block, 0.0, parked=True, lateral=ctx.u(-0.3, 0.3))
        ctx.sit.long_tail.append('blocked_lane')
    elif why < BLOCKED_LANE_P + CRAWLER_P:
        # hard: a crawling car close ahead in the own lane (a learner, a truck climbing)
        slow = ctx.car(own_path, s_lane0 + ctx.u(15.0, 30.0) + v * 1.0, v * ctx.u(0.5, 0.7))
        slow.driver.speed_factor = ctx.u(0.35, 0.55)
        ctx.sit.long_tail.append('crawler')
    else:
        ctx.car(own_path, s_lane0 + ctx.u(25.0, 45.0) + v * 1.0, v * ctx.u(0.85, 1.0))
    gap_ahead = ctx.u(15.0, 25.0) if ctx.hard else ctx.u(30.0, 50.0)
    ctx.car(tgt_path, s_start + gap_ahead + v * 0.3, v * ctx.u(0.95, 1.1))
    # behind in the target lane: slower and further back; hard: close (10-22 m) and closing in
    s_behind = s_start - v * t_lc - (ctx.u(10.0, 22.0) if ctx.hard else ctx.u(25.0, 40.0))
    if s_behind > 1.0:
        behind = ctx.car(tgt_path, s_behind, v * (ctx.u(1.0, 1.15) if ctx.hard else ctx.u(0.85, 0.95)))
        if not ctx.hard:
            behind.driver.speed_factor = min(behind.driver.speed_factor, 0.8)
    centre = path.line.interpolate(s_lc)[:2]
    add_background(ctx, centre, int(ctx.rng.integers(4, 10 if ctx.hard else 8)))
    if why < BLOCKED_LANE_P:
        # no one else changes into or out of the blocked lane: stuck behind the broken-down car halfway over,
        # it would hold up the target lane for the rest of the log (background drivers do not look for gaps)
        ctx.sit.vehicles = [ego] + [
            veh
            for veh in ctx.sit.vehicles[1:]
            if not any(p.edge == lane.id and (p.cover0, p.cover1) != (None, None) for p in veh.path.pieces)
        ]
    add_sidewalk_walkers(ctx, centre, int(ctx.rng.integers(0, 4)))


def reach_map_edge(ctx: _Ctx) -> None:
    """Extend every moving agent's path until it reaches the map edge or outlasts the log at its top speed,
    so that agents leave the log only at the map edge (or out of sensor range), never at a stop line."""
    top = max(e.speed_limit for e in ctx.net.lanes())
    for veh in ctx.sit.vehicles[1:]:
        if not veh.parked:
            reach = veh.s + veh.front + max(veh.v, top * max(veh.driver.speed_factor, 1.0)) * LOG_S + 30.0
            veh.path = extend_path(ctx.net, veh.path, reach, ctx.rng)


SITUATIONS = {name: globals()[name] for name in SCENARIO_TYPES}

#: Towns each type may use (types that need a feature only some towns have are restricted to them).
TOWN_CHOICES = {name: tuple(TOWNS) for name in SCENARIO_TYPES}
TOWN_CHOICES['high_magnitude_speed'] = ('lilo-synth-arterial',)


def build_situation(scenario_type: str, rng: np.random.Generator, hard: bool, attempts: int = 50) -> Situation:
    """The situation of one scenario; deterministic given the state of ``rng``."""
    for _ in range(attempts):
        town = TOWN_CHOICES[scenario_type][int(rng.integers(len(TOWN_CHOICES[scenario_type])))]
        ctx = _Ctx(scenario_type, rng, hard, town)
        try:
            SITUATIONS[scenario_type](ctx)
            reach_map_edge(ctx)
            if ctx.gap_acceptance is not None:
                accept_gap(ctx)
        except Retry:
            continue
        return ctx.sit
    raise RuntimeError(f'could not place a {scenario_type} situation in {attempts} attempts')
