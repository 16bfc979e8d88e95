"""Driving paths over the lane graph: edge sequences, optional lane changes, and the geometry they make.

A :class:`Path` is one polyline (the vehicle's reference line, rear axle for the ego, box centre for
agents) plus its *pieces*: which lane-graph edge each stretch of arc length lies on, so that vehicles on
shared edges can find each other by arc length instead of geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lilo_common.geometry import Polyline
from lilo_scenarios.network import Network


@dataclass(slots=True)
class Piece:
    """A stretch of a path on one edge. Around a lane change the two lanes' pieces meet at the middle of
    the manoeuvre, and ``cover0``/``cover1`` widen each to the whole manoeuvre: the vehicle occupies both
    lanes while it changes."""

    edge: int
    s0: float  # path arc length where the piece starts
    s1: float  # ... and ends
    edge_s0: float  # edge arc length at s0
    cover0: float | None = None
    cover1: float | None = None

    @property
    def lo(self) -> float:
        return self.s0 if self.cover0 is None else self.cover0

    @property
    def hi(self) -> float:
        return self.s1 if self.cover1 is None else self.cover1


@dataclass(slots=True, eq=False)
class Path:
    line: Polyline
    pieces: list[Piece]
    #: per piece (edge, s0, s1, edge_s0, lo, hi) as plain numbers, built once: the traffic simulation reads
    #: them for every vehicle at every frame (about a million times a scenario), where properties cost 2x
    spans: tuple[tuple[int, float, float, float, float, float], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.spans = tuple((p.edge, p.s0, p.s1, p.edge_s0, p.lo, p.hi) for p in self.pieces)

    @property
    def length(self) -> float:
        return self.line.length

    def edges(self) -> list[int]:
        return [p.edge for p in self.pieces]

    def piece_at(self, s: float) -> Piece:
        for p in self.pieces:
            if s < p.s1:
                return p
        return self.pieces[-1]

    def edge_positions(self, s: float) -> list[tuple[int, float]]:
        """(edge, arc length on edge) of every piece covering path position ``s`` (two during a lane change)."""
        out = [(edge, edge_s0 + s - s0) for edge, s0, _, edge_s0, lo, hi in self.spans if lo - 1e-6 <= s <= hi + 1e-6]
        if out:
            return out
        edge, s0, _, edge_s0, _, _ = self.spans[-1]
        return [(edge, edge_s0 + s - s0)]

    def roadblocks(self, net: Network) -> list[int]:
        out: list[int] = []
        for p in self.pieces:
            rb = net.edges[p.edge].roadblock
            if not out or out[-1] != rb:
                out.append(rb)
        return out


def path_from_edges(net: Network, edges: list[int], lane_changes: dict[int, tuple[float, float]] | None = None) -> Path:
    """Concatenate baselines. ``lane_changes[i] = (s_start, length)`` blends from ``edges[i]`` to its
    neighbour ``edges[i+1]`` (same roadblock) between those edge arc lengths (quintic smoothstep)."""
    lane_changes = lane_changes or {}
    chunks: list[np.ndarray] = []
    pieces: list[Piece] = []
    s_path = 0.0
    i = 0
    while i < len(edges):
        e = net.edges[edges[i]]
        if i in lane_changes:
            nb = net.edges[edges[i + 1]]
            start, length = lane_changes[i]
            start = float(np.clip(start, 0.0, e.baseline.length - length - 1.0))
            s_a = np.arange(0.0, e.baseline.length, 1.0)
            before = s_a[s_a < start]
            blend_s = np.linspace(start, start + length, int(length) + 1)
            ratio = nb.baseline.length / e.baseline.length
            pa = e.baseline.interpolate(blend_s)[:, :2]
            pb = nb.baseline.interpolate(blend_s * ratio)[:, :2]
            u = (blend_s - start) / length
            w = (10 * u**3 - 15 * u**4 + 6 * u**5)[:, None]
            pts = np.vstack([e.baseline.interpolate(before)[:, :2], (1 - w) * pa + w * pb])
            after = np.arange((start + length) * ratio + 1.0, nb.baseline.length, 1.0)
            pts = np.vstack([pts, nb.baseline.interpolate(after)[:, :2], nb.baseline.xy[-1:]])
            mid = start + length / 2
            pieces.append(Piece(e.id, s_path, s_path + mid, 0.0, cover1=s_path + start + length))
            seg = Polyline(pts)
            pieces.append(Piece(nb.id, s_path + mid, s_path + seg.length, mid * ratio, cover0=s_path + start))
            chunks.append(seg.xy)
            s_path += seg.length
            i += 2
            continue
        pieces.append(Piece(e.id, s_path, s_path + e.baseline.length, 0.0))
        chunks.append(e.baseline.xy)
        s_path += e.baseline.length
        i += 1
    return Path(Polyline(join_chunks(chunks)), pieces)


def join_chunks(chunks: list[np.ndarray]) -> np.ndarray:
    """Concatenated baselines without the duplicated joint points (a repeated point would give its joint
    a heading of atan2(0, 0) = 0, a curvature spike, and a vehicle crawling through it)."""
    out = [chunks[0]]
    for chunk in chunks[1:]:
        out.append(chunk[1:] if np.allclose(chunk[0], out[-1][-1], atol=1e-6) else chunk)
    return np.vstack(out)


def extend_forward(
    net: Network,
    edges: list[int],
    length: float,
    rng: np.random.Generator,
    turn_weights=(('straight', 0.6), ('left', 0.2), ('right', 0.2)),
) -> list[int]:
    """Append successors (choosing turns by weight) until the edges cover ``length`` metres, counted from the
    start of ``edges[0]``, or reach the map edge. Where a vehicle starts further along, what it needs is
    :func:`extend_path` (a path that stopped at a stop line would make its vehicle vanish there)."""
    edges = list(edges)
    total = sum(net.edges[e].baseline.length for e in edges)
    weights = dict(turn_weights)
    while total < length:
        succ = net.edges[edges[-1]].successors
        if not succ:
            break
        w = np.array([weights.get(net.edges[c].turn, 1.0) for c in succ], dtype=float) + 1e-6
        nxt = succ[int(rng.choice(len(succ), p=w / w.sum()))]
        edges.append(nxt)
        total += net.edges[nxt].baseline.length
    return edges


def extend_path(
    net: Network,
    path: Path,
    length: float,
    rng: np.random.Generator,
    turn_weights=(('straight', 0.6), ('left', 0.2), ('right', 0.2)),
) -> Path:
    """``path`` with successors appended (turns chosen by weight) until it is at least ``length`` metres long
    or ends at the map edge (an edge without successors); the path itself when it already is."""
    last = path.pieces[-1].edge
    if path.length >= length or not net.edges[last].successors:
        return path
    extra = extend_forward(net, [last], length - path.length + net.edges[last].baseline.length, rng, turn_weights)[1:]
    chunks, pieces, s_path = [path.line.xy], list(path.pieces), path.length
    for edge in extra:
        baseline = net.edges[edge].baseline
        pieces.append(Piece(edge, s_path, s_path + baseline.length, 0.0))
        chunks.append(baseline.xy)
        s_path += baseline.length
    return Path(Polyline(join_chunks(chunks)), pieces)


def extend_backward(net: Network, edges: list[int], length: float, rng: np.random.Generator) -> list[int]:
    """Prepend predecessors (preferring straight ones) until ``length`` metres are covered or none exist."""
    edges = list(edges)
    total = 0.0
    while total < length:
        pred = net.edges[edges[0]].predecessors
        if not pred:
            break
        w = np.array([3.0 if net.edges[p].turn in (None, 'straight') else 1.0 for p in pred])
        prv = pred[int(rng.choice(len(pred), p=w / w.sum()))]
        edges.insert(0, prv)
        total += net.edges[prv].baseline.length
    return edges


def connector_to(net: Network, lane: int, turn: str) -> int | None:
    """The connector of kind ``turn`` leaving ``lane``, if any."""
    for c in net.edges[lane].successors:
        if net.edges[c].turn == turn:
            return c
    return None
