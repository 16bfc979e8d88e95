"""Procedural towns: specs of a few fixed layouts and the builder that turns a spec into a :class:`Network`.

A town is a set of signalized four-way intersections (nodes) joined by two-way roads, plus roads that run
to the map edge (terminals). Each road carries its own lane counts, lane width, speed limit and shape
(a cubic Bezier between its ends, or waypoints joined by circular fillets for sharp bends), and may hold a
mid-block crosswalk and pickup/drop-off bays. The towns do not depend on any scenario seed: every split
written into one dataset folder shares the same maps.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from lilo_common.geometry import Polyline, normalize_angle
from lilo_scenarios.network import (
    Crosswalk,
    Edge,
    Intersection,
    Network,
    PickupBay,
    Road,
    Roadblock,
    SignalPlan,
)

EPSG = 32619  # WGS 84 / UTM zone 19N (the Boston zone)
ARM_HEADING = {'E': 0.0, 'N': math.pi / 2, 'W': math.pi, 'S': -math.pi / 2}
CROSSWALK_DEPTH = (1.0, 5.0)  # crosswalk strip inside the intersection box, from its edge
SIDEWALK_W = 2.5
SHOULDER_W = 0.8  # drivable margin between the outer lane edge and the curb
BAY_W = 3.0


@dataclass(frozen=True)
class RoadSpec:
    a: str  # node or terminal name
    b: str
    lanes_ab: int
    lanes_ba: int
    speed_limit: float  # m/s
    a_arm: str | None = None  # arm of node a ('E','N','W','S'); None when a is a terminal
    b_arm: str | None = None
    lane_width: float = 3.5
    via: tuple[tuple[float, float], ...] = ()  # waypoints (local m); with them the road is filleted
    radius: float = 40.0  # fillet radius at the waypoints
    crosswalk_at: float | None = None  # mid-block crosswalk at this fraction of the length
    bays: tuple[tuple[str, float, float], ...] = ()  # ('ab'|'ba', start fraction, end fraction)
    kind: str = 'street'


@dataclass(frozen=True)
class TownSpec:
    name: str
    version: str
    origin: tuple[float, float]
    nodes: dict[str, tuple[float, float]]
    terminals: dict[str, tuple[float, float, float]]  # x, y, heading pointing into the road
    roads: tuple[RoadSpec, ...]
    green_s: dict[str, float] = field(default_factory=dict)


S25, S30, S35, S40, S45, S50 = (mph * 0.44704 for mph in (25, 30, 35, 40, 45, 50))

GRID = TownSpec(
    name='lilo-synth-grid',
    version='1.4.2026',
    origin=(330000.0, 4690000.0),
    nodes={'A': (0, 0), 'B': (210, 8), 'C': (-5, 180), 'D': (205, 195)},
    terminals={
        'w1': (-240, 6, 0.0),
        'e1': (470, 40, math.pi),
        's1': (8, -240, math.pi / 2),
        'n1': (-60, 420, -math.pi / 2),
        's2': (230, -250, math.pi / 2),
        'w2': (-240, 172, 0.0),
        'e2': (460, 330, math.pi),
        'e3': (470, 205, math.pi),
    },
    roads=(
        RoadSpec('w1', 'A', 2, 2, S30, b_arm='W', bays=(('ab', 0.45, 0.7),), crosswalk_at=0.3),
        RoadSpec(
            'A', 'B', 2, 2, S30, a_arm='E', b_arm='W', crosswalk_at=0.5, bays=(('ab', 0.12, 0.38), ('ba', 0.6, 0.86))
        ),
        RoadSpec('B', 'e1', 2, 2, S35, a_arm='E', kind='arterial'),
        RoadSpec('s1', 'A', 1, 1, S25, b_arm='S', lane_width=3.4, crosswalk_at=0.55),
        RoadSpec('A', 'C', 1, 1, S25, a_arm='N', b_arm='S', lane_width=3.4, bays=(('ab', 0.3, 0.6),)),
        RoadSpec('C', 'n1', 1, 1, S25, a_arm='N', lane_width=3.4, kind='curve'),
        RoadSpec('s2', 'B', 2, 2, S35, b_arm='S', kind='arterial'),
        RoadSpec('B', 'D', 2, 2, S30, a_arm='N', b_arm='S', crosswalk_at=0.45),
        RoadSpec('D', 'e2', 1, 1, S25, a_arm='N', via=((205, 265),), radius=32.0, kind='curve', lane_width=3.6),
        RoadSpec('C', 'D', 1, 1, S25, a_arm='E', b_arm='W', lane_width=3.4, crosswalk_at=0.5, bays=(('ba', 0.2, 0.5),)),
        RoadSpec('w2', 'C', 1, 1, S25, b_arm='W', lane_width=3.4),
        RoadSpec('D', 'e3', 1, 1, S25, a_arm='E', lane_width=3.4),
    ),
    green_s={'A': 11.0, 'B': 12.0, 'C': 9.0, 'D': 10.0},
)

ARTERIAL = TownSpec(
    name='lilo-synth-arterial',
    version='2.1.2026',
    origin=(334000.0, 4689000.0),
    nodes={'P': (0, 0), 'Q': (560, 30)},
    terminals={
        'w': (-760, -70, 0.0),
        'e': (1420, 260, math.pi),
        'n': (-170, 330, -math.pi / 2),
        's': (0, -300, math.pi / 2),
        'n2': (760, 320, math.pi),
        's2': (640, -300, math.pi / 2),
    },
    roads=(
        RoadSpec('w', 'P', 3, 3, S45, b_arm='W', kind='arterial', via=((-420, -60),), radius=600.0),
        RoadSpec(
            'P',
            'Q',
            3,
            3,
            S40,
            a_arm='E',
            b_arm='W',
            kind='arterial',
            crosswalk_at=0.4,
            bays=(('ab', 0.55, 0.8), ('ba', 0.15, 0.4)),
        ),
        RoadSpec('Q', 'e', 3, 3, S50, a_arm='E', kind='arterial', via=((900, 40),), radius=700.0),
        RoadSpec(
            'P', 'n', 1, 1, S25, a_arm='N', kind='curve', via=((0, 140), (-170, 170)), radius=30.0, lane_width=3.6
        ),
        RoadSpec('s', 'P', 2, 2, S30, b_arm='S'),
        RoadSpec(
            'Q',
            'n2',
            1,
            1,
            S25,
            a_arm='N',
            kind='curve',
            via=((560, 250),),
            radius=36.0,
            lane_width=3.6,
            crosswalk_at=0.2,
        ),
        RoadSpec('s2', 'Q', 2, 2, S30, b_arm='S', via=((640, -150),), radius=90.0),
    ),
    green_s={'P': 13.0, 'Q': 12.0},
)

TOWNS: dict[str, TownSpec] = {t.name: t for t in (GRID, ARTERIAL)}


def _bezier(p0, d0, p3, d3, step=1.0) -> np.ndarray:
    """Cubic Bezier from p0 leaving along d0 to p3 arriving along -d3 (d3 points back into the curve)."""
    chord = float(np.linalg.norm(p3 - p0))
    k = 0.39 * chord
    p1, p2 = p0 + k * d0, p3 + k * d3
    n = max(int(math.ceil(chord * 1.3 / step)), 8)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return ((1 - t) ** 3) * p0 + 3 * ((1 - t) ** 2) * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _filleted(points: list[np.ndarray], radius: float, step=1.0) -> np.ndarray:
    """A polyline through ``points`` whose corners are replaced by circular arcs of ``radius``."""
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, b, c = points[i - 1], points[i], points[i + 1]
        u, v = (a - b) / np.linalg.norm(a - b), (c - b) / np.linalg.norm(c - b)
        theta = math.acos(float(np.clip(np.dot(u, v), -1.0, 1.0)))  # interior angle
        if abs(math.pi - theta) < 1e-3:
            continue
        t = radius / math.tan(theta / 2.0)
        t = min(t, 0.45 * np.linalg.norm(a - b), 0.45 * np.linalg.norm(c - b))
        r = t * math.tan(theta / 2.0)
        p_in, p_out = b + u * t, b + v * t
        bis = (u + v) / np.linalg.norm(u + v)
        centre = b + bis * (r / math.sin(theta / 2.0))
        a0 = math.atan2(*(p_in - centre)[::-1])
        a1 = math.atan2(*(p_out - centre)[::-1])
        sweep = float(normalize_angle(a1 - a0))
        n = max(int(abs(sweep) * r / step), 4)
        ang = a0 + np.linspace(0.0, sweep, n + 1)
        out.extend(centre + r * np.stack([np.cos(ang), np.sin(ang)], -1))
    out.append(points[-1])
    pts = np.vstack([np.atleast_2d(p) for p in out])
    return _resample(pts, step)


def _resample(xy: np.ndarray, step: float) -> np.ndarray:
    line = Polyline(xy)
    n = max(int(math.ceil(line.length / step)), 2)
    return line.interpolate(np.linspace(0.0, line.length, n + 1))[:, :2]


def _strip(line: Polyline, lo: float, hi: float, s0: float = 0.0, s1: float | None = None) -> shapely.Polygon:
    """Polygon between lateral offsets ``lo < hi`` of ``line`` (left positive), over arc length [s0, s1]."""
    s1 = line.length if s1 is None else s1
    n = max(int(math.ceil((s1 - s0) / 1.0)), 2)
    sub = Polyline(line.interpolate(np.linspace(s0, s1, n + 1))[:, :2])
    left, right = sub.offset(hi).xy, sub.offset(lo).xy
    return shapely.make_valid(shapely.Polygon(np.vstack([left, right[::-1]])))


class _Builder:
    def __init__(self, spec: TownSpec):
        self.spec = spec
        self.net = Network(spec.name, spec.version, EPSG)
        self.ids = itertools.count(1)
        self.origin = np.array(spec.origin, dtype=float)
        # arm -> (road index, lanes entering the node (left->right), lanes leaving it (left->right), half width)
        self.arms: dict[tuple[str, str], dict] = {}
        self.box: dict[str, float] = {}

    def node_xy(self, name: str) -> np.ndarray:
        return self.origin + np.array(self.spec.nodes[name], dtype=float)

    def build(self) -> Network:
        spec = self.spec
        for name in spec.nodes:
            widths = [r.lane_width * max(r.lanes_ab, r.lanes_ba) for r in spec.roads if name in (r.a, r.b)]
            self.box[name] = max(widths) + 7.0
        for index, road in enumerate(spec.roads):
            self._road(index, road)
        for name in spec.nodes:
            self._intersection(name)
        return self.net

    def _end(self, name: str, arm: str | None) -> tuple[np.ndarray, np.ndarray]:
        """Road end point and the unit direction pointing into the road."""
        if arm is None:
            x, y, h = self.spec.terminals[name]
            return self.origin + np.array([x, y]), np.array([math.cos(h), math.sin(h)])
        d = np.array([math.cos(ARM_HEADING[arm]), math.sin(ARM_HEADING[arm])])
        return self.node_xy(name) + self.box[name] * d, d

    def _road(self, index: int, spec: RoadSpec) -> None:
        net = self.net
        pa, da = self._end(spec.a, spec.a_arm)
        pb, db = self._end(spec.b, spec.b_arm)
        if spec.via:
            pts = [pa, pa + 12.0 * da] + [self.origin + np.array(v, dtype=float) for v in spec.via]
            pts += [pb + 12.0 * db, pb]
            xy = _filleted(pts, spec.radius)
        else:
            xy = _resample(_bezier(pa, da, pb, db), 1.0)
        centre = Polyline(xy)
        w = spec.lane_width
        hw_r, hw_l = spec.lanes_ab * w, spec.lanes_ba * w  # right side carries a->b
        forward = self._roadblock(index, centre, spec.lanes_ab, w, spec.speed_limit)
        back_line = Polyline(xy[::-1])
        backward = self._roadblock(index, back_line, spec.lanes_ba, w, spec.speed_limit)
        half = max(hw_l, hw_r) + SHOULDER_W
        segment = _strip(centre, -hw_r - SHOULDER_W, hw_l + SHOULDER_W)
        net.roads.append(Road(index, centre, half, forward, backward, spec.speed_limit, spec.kind, segment))
        # Sidewalks on both sides, pushed out behind the pickup bays.
        bay_polys = []
        for side, f0, f1 in spec.bays:
            line, rb, hw = (centre, forward, hw_r) if side == 'ab' else (back_line, backward, hw_l)
            s0, s1 = f0 * line.length, f1 * line.length
            poly = _strip(line, -hw - BAY_W, -hw, s0, s1)
            lane = net.roadblocks[rb].lanes[-1]
            bay = PickupBay(next(self.ids), poly, lane, s0, s1, -(w / 2 + BAY_W / 2))
            net.bays[bay.id] = bay
            bay_polys.append(poly)
        walk = shapely.union_all(
            [
                _strip(centre, hw_l + SHOULDER_W, hw_l + SHOULDER_W + SIDEWALK_W),
                _strip(centre, -hw_r - SHOULDER_W - SIDEWALK_W, -hw_r - SHOULDER_W),
            ]
        )
        for poly in bay_polys:
            walk = walk.difference(poly).union(
                poly.buffer(SIDEWALK_W, join_style='mitre')
                .difference(poly.buffer(0.01))
                .difference(_strip(centre, -hw_r, hw_l))
            )
        self._add_walkway(walk)
        if spec.crosswalk_at is not None:
            s = spec.crosswalk_at * centre.length
            edge_r, edge_l = hw_r + SHOULDER_W + 0.2, hw_l + SHOULDER_W + 0.2  # curb to curb
            poly = _strip(centre, -edge_r, edge_l, s - 2.0, s + 2.0)
            x, y, h = centre.interpolate(s)
            n = np.array([-math.sin(h), math.cos(h)])
            p = np.array([x, y])
            cw = Crosswalk(
                next(self.ids),
                poly,
                p - n * (edge_r + 0.3),
                p + n * (edge_l + 0.3),
                None,
                tuple(r for r in (forward, backward) if r is not None),
            )
            net.crosswalks[cw.id] = cw
        for end, arm, rb_in, rb_out in (
            (spec.a, spec.a_arm, backward, forward),
            (spec.b, spec.b_arm, forward, backward),
        ):
            if arm is not None:
                self.arms[(end, arm)] = {'road': index, 'in': rb_in, 'out': rb_out, 'half': half}

    def _add_walkway(self, geom) -> None:
        for g in getattr(geom, 'geoms', [geom]):
            if isinstance(g, shapely.Polygon) and g.area > 1.0:
                self.net.walkways.append(g)

    def _roadblock(self, road: int, line: Polyline, n_lanes: int, w: float, limit: float) -> int | None:
        if n_lanes == 0:
            return None
        net = self.net
        rb = Roadblock(next(self.ids), [], road)
        bounds = []
        for k in range(n_lanes + 1):
            bid = next(self.ids)
            net.boundaries[bid] = line.offset(-k * w)
            bounds.append(bid)
        for i in range(n_lanes):
            base = line.offset(-(i + 0.5) * w)
            lane = Edge(
                next(self.ids),
                'lane',
                rb.id,
                base,
                w,
                limit,
                lane_index=i,
                left_boundary=bounds[i],
                right_boundary=bounds[i + 1],
            )
            lb, rbd = net.boundaries[bounds[i]].xy, net.boundaries[bounds[i + 1]].xy
            lane.polygon = shapely.make_valid(shapely.Polygon(np.vstack([lb, rbd[::-1]])))
            net.edges[lane.id] = lane
            rb.lanes.append(lane.id)
        for a, b in zip(rb.lanes, rb.lanes[1:]):
            net.edges[a].right, net.edges[b].left = b, a
        rb.polygon = shapely.make_valid(
            shapely.Polygon(np.vstack([net.boundaries[bounds[0]].xy, net.boundaries[bounds[-1]].xy[::-1]]))
        )
        net.roadblocks[rb.id] = rb
        return rb.id

    def _intersection(self, name: str) -> None:
        net, centre, box = self.net, self.node_xy(name), self.box[name]
        arms = [a for a in ('E', 'N', 'W', 'S') if (name, a) in self.arms]
        iid = next(self.ids)
        # Drivable core: the convex hull of the road cross-sections at the box edge.
        sections = []
        for arm in arms:
            info = self.arms[(name, arm)]
            h = ARM_HEADING[arm]
            d, n = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
            p = centre + box * d
            sections += [p + n * info['half'] + d * 0.5, p - n * info['half'] + d * 0.5]
        hull = shapely.MultiPoint(np.array(sections)).convex_hull
        green = self.spec.green_s.get(name, 11.0)
        inter = Intersection(iid, centre, hull, SignalPlan(len(arms), green))
        net.intersections[iid] = inter
        # Crosswalks across each arm, inside the box; corner walkways between arms.
        for arm in arms:
            info = self.arms[(name, arm)]
            h = ARM_HEADING[arm]
            d, n = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
            lo, hi = box - CROSSWALK_DEPTH[1], box - CROSSWALK_DEPTH[0]
            half = info['half'] + 0.5
            corners = [
                centre + d * lo + n * half,
                centre + d * hi + n * half,
                centre + d * hi - n * half,
                centre + d * lo - n * half,
            ]
            mid = centre + d * (lo + hi) / 2
            rbs = tuple(r for r in (info['in'], info['out']) if r is not None)
            cw = Crosswalk(
                next(self.ids), shapely.Polygon(corners), mid - n * (half + 0.5), mid + n * (half + 0.5), iid, rbs
            )
            net.crosswalks[cw.id] = cw
        # Connectors between every pair of arms (no U-turns), one light slot per arm.
        for slot, arm_in in enumerate(arms):
            rb_in = self.arms[(name, arm_in)]['in']
            if rb_in is None:
                continue
            lanes_in = net.roadblocks[rb_in].lanes
            stop_ids = {}
            for lid in lanes_in:
                lane = net.edges[lid]
                s = lane.baseline.length
                stop = _strip(lane.baseline, -lane.width / 2, lane.width / 2, s - 2.0, s)
                sid = next(self.ids)
                net.stop_lines[sid] = stop
                stop_ids[lid] = sid
                inter.approaches[lid] = slot
            travel = ARM_HEADING[arm_in] + math.pi
            for arm_out in arms:
                if arm_out == arm_in:
                    continue
                rb_out = self.arms[(name, arm_out)]['out']
                if rb_out is None:
                    continue
                rel = float(normalize_angle(ARM_HEADING[arm_out] - travel))
                turn = 'straight' if abs(rel) < 0.3 else ('left' if rel > 0 else 'right')
                lanes_out = net.roadblocks[rb_out].lanes
                if turn == 'left':
                    pairs = [(lanes_in[0], lanes_out[0])]
                elif turn == 'right':
                    pairs = [(lanes_in[-1], lanes_out[-1])]
                else:
                    k = min(len(lanes_in), len(lanes_out))
                    pairs = list(zip(lanes_in[-k:], lanes_out[-k:]))
                self._connectors(inter, rb_in, rb_out, pairs, turn, slot, stop_ids)
        # The drivable polygon also covers the swept area of the turns (curb radii), within the box.
        turns = [e.polygon.buffer(1.5) for e in net.edges.values() if e.intersection == iid]
        clip = shapely.box(*(centre - box - 0.5), *(centre + box + 0.5))
        inter.polygon = shapely.union_all([hull] + turns).intersection(clip).simplify(0.05)
        outer = shapely.box(*(centre - box - SIDEWALK_W), *(centre + box + SIDEWALK_W))
        roads = shapely.union_all([self._arm_strip(name, a) for a in arms])
        self._add_walkway(outer.difference(inter.polygon.buffer(0.01)).difference(roads))

    def _arm_strip(self, name: str, arm: str) -> shapely.Polygon:
        info = self.arms[(name, arm)]
        h = ARM_HEADING[arm]
        d, n = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
        c = self.node_xy(name)
        half = info['half']
        far = self.box[name] + SIDEWALK_W + 1.0
        return shapely.Polygon([c + n * half, c + d * far + n * half, c + d * far - n * half, c - n * half])

    def _connectors(self, inter, rb_in, rb_out, pairs, turn, slot, stop_ids) -> None:
        net = self.net
        group = Roadblock(next(self.ids), [], -1, from_roadblock=rb_in, to_roadblock=rb_out, intersection=inter.id)
        polys = []
        for lin, lout in pairs:
            a, b = net.edges[lin], net.edges[lout]
            p0, h0 = a.baseline.xy[-1], a.baseline.heading[-1]
            p3, h3 = b.baseline.xy[0], b.baseline.heading[0]
            xy = _resample(
                _bezier(p0, np.array([math.cos(h0), math.sin(h0)]), p3, -np.array([math.cos(h3), math.sin(h3)])), 0.5
            )
            base = Polyline(xy)
            width = (a.width + b.width) / 2
            limit = min(a.speed_limit, b.speed_limit)
            conn = Edge(
                next(self.ids),
                'connector',
                group.id,
                base,
                width,
                limit,
                successors=[lout],
                predecessors=[lin],
                turn=turn,
                intersection=inter.id,
                signal_slot=slot,
                stop_line=stop_ids[lin],
            )
            conn.left_boundary, conn.right_boundary = next(self.ids), next(self.ids)
            net.boundaries[conn.left_boundary] = base.offset(width / 2)
            net.boundaries[conn.right_boundary] = base.offset(-width / 2)
            conn.polygon = shapely.make_valid(
                shapely.Polygon(
                    np.vstack([net.boundaries[conn.left_boundary].xy, net.boundaries[conn.right_boundary].xy[::-1]])
                )
            )
            polys.append(conn.polygon)
            net.edges[conn.id] = conn
            a.successors.append(conn.id)
            b.predecessors.append(conn.id)
            group.lanes.append(conn.id)
        group.polygon = shapely.union_all(polys).convex_hull
        net.roadblocks[group.id] = group


_CACHE: dict[str, Network] = {}


def build_town(name: str) -> Network:
    """The network of town ``name`` (built once per process; towns are fixed, not seeded per scenario)."""
    if name not in _CACHE:
        _CACHE[name] = _Builder(TOWNS[name]).build()
    return _CACHE[name]
