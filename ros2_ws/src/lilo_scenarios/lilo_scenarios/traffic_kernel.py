"""The traffic model's frame loop, compiled: every vehicle's leader, stops and IDM step, frame by frame.

:func:`lilo_scenarios.traffic.simulate` packs the vehicles into flat arrays (:class:`FrameInputs`) and calls
:func:`run_frames`. In Python this loop was about a third of generating a scenario (a million leader
searches a scenario); compiled it is a few milliseconds.

It must give the same bits as the Python model did, since a changed draw changes every scenario of every
seed. So it keeps each operation and its order, and three details of Python's semantics:

* ``min`` / ``max`` return their *first* argument on ties (:func:`_pymin`, :func:`_pymax`), which decides
  the sign of a zero;
* ``x ** 2`` is libm's ``pow``, which differs from ``x * x`` in the last bit for about 1 in 1,200 values.
  LLVM folds ``pow(x, 2.0)`` into ``x * x``, so the exponent arrives as an argument (``two``);
* a leader is the first nearest vehicle in the order the Python registry listed them: vehicles in index
  order, each at its centre, rear and front, each path piece in order (:func:`_registry`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

#: light status codes of :attr:`FrameInputs.light_codes`
GREEN, RED, YELLOW = 0, 1, 2


@dataclass(frozen=True)
class FrameInputs:
    """Everything the frame loop reads, one row per vehicle; ``*_off`` (N + 1,) delimit each vehicle's rows
    of a flat table (its path pieces, speed caps, lights, walkers, blockers, stops, brakes, schedule)."""

    s: np.ndarray  # (N,) initial path arc length
    v: np.ndarray  # (N,) initial speed
    parked: np.ndarray  # (N,) bool
    expert: np.ndarray  # (N,) bool
    front: np.ndarray  # (N,) reference point to front bumper
    rear: np.ndarray  # (N,)
    length: np.ndarray  # (N,)
    path_length: np.ndarray  # (N,)
    driver: np.ndarray  # (N, 7): a_max, b, headway, s0, brake_max, jerk_max (nan: none), ignores lights
    ped_horizon: np.ndarray  # (N,) int64 frames
    span_off: np.ndarray
    span_edge: np.ndarray  # (S,) int64
    spans: np.ndarray  # (S, 5): s0, s1, edge_s0, lo, hi
    cap_off: np.ndarray
    caps: np.ndarray  # (C,) desired speed on the 1 m grid
    light_off: np.ndarray
    light_s: np.ndarray  # (L,) path arc length of the stop line
    light_row: np.ndarray  # (L,) int64 row of light_codes
    light_codes: np.ndarray  # (K, F) int8 GREEN / RED / YELLOW
    ped_off: np.ndarray
    ped_len: np.ndarray  # (W,) int64 frames of each walker track
    ped_s: np.ndarray  # (W, Fw) path arc length of the walker
    ped_inside: np.ndarray  # (W, Fw) bool, inside the vehicle's corridor
    ped_count: np.ndarray  # (W, Fw + 1) int64 running count of inside
    block_off: np.ndarray
    blocks: np.ndarray  # (B,) arc lengths where parked vehicles and objects block the corridor
    vstop_off: np.ndarray
    vstops: np.ndarray  # (V, 3): t0, t1, path s
    brake_off: np.ndarray
    brakes: np.ndarray  # (E, 3): t0, t1, deceleration
    sched_off: np.ndarray
    sched: np.ndarray  # (Q, 2): t, desired speed
    wobble: np.ndarray  # (N, F) desired-speed factor (1 + amplitude sin(...))
    has_wobble: np.ndarray  # (N,) bool


def run_frames(inp: FrameInputs, num_frames: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, F) arc length, speed and acceleration of every vehicle at the start of each frame."""
    return _frames(
        inp.s, inp.v, inp.parked, inp.expert, inp.front, inp.rear, inp.length, inp.path_length, inp.driver,
        inp.ped_horizon, inp.span_off, inp.span_edge, inp.spans, inp.cap_off, inp.caps, inp.light_off,
        inp.light_s, inp.light_row, inp.light_codes, inp.ped_off, inp.ped_len, inp.ped_s, inp.ped_inside,
        inp.ped_count, inp.block_off, inp.blocks, inp.vstop_off, inp.vstops, inp.brake_off, inp.brakes,
        inp.sched_off, inp.sched, inp.wobble, inp.has_wobble, num_frames, dt, dt**2, 2.0,
    )  # fmt: skip


def brake_ahead(cap: np.ndarray, decel_step: float) -> None:
    """Lower a desired-speed profile on a grid, in place, so that each cell is reachable from the next by
    braking: ``cap[i] = min(cap[i], sqrt(cap[i + 1]² + decel_step))``, back to front
    (``decel_step`` = 2 × deceleration × grid step)."""
    _brake_ahead(cap, decel_step, 2.0)


@numba.njit(cache=True)
def _brake_ahead(cap, decel_step, two):
    for i in range(cap.shape[0] - 2, -1, -1):
        cap[i] = _pymin(cap[i], math.sqrt(math.pow(cap[i + 1], two) + decel_step))


@numba.njit(cache=True, inline='always')
def _nearer(stop_s, front, gap, v_lead):
    """The leader (gap, speed) after a stop at path position ``stop_s``: the stop where it is strictly nearer."""
    g = stop_s - front
    return (g, 0.0) if g < gap else (gap, v_lead)


@numba.njit(cache=True, inline='always')
def _pymax(a, b):
    return b if b > a else a


@numba.njit(cache=True, inline='always')
def _pymin(a, b):
    return b if b < a else a


@numba.njit(cache=True)
def _registry(s, parked, front, rear, span_off, span_edge, spans):
    """(edge, arc length of the vehicle's rear on it, vehicle) for every edge a moving vehicle covers at its
    centre, rear or front, sorted by edge; the sort is stable, so each edge lists its vehicles in the order
    the leader search must see them (vehicle index, then centre, rear, front, then path piece)."""
    n = s.shape[0]
    cap = 3 * span_edge.shape[0] + 3 * n
    edge = np.empty(cap, np.int64)
    value = np.empty(cap)
    who = np.empty(cap, np.int64)
    m = 0
    for j in range(n):
        if parked[j]:
            continue
        r = s[j] - rear[j]
        first = m
        for q in range(3):
            pos = s[j] if q == 0 else (r if q == 1 else s[j] + front[j])
            found = False
            for p in range(span_off[j], span_off[j + 1]):
                if spans[p, 3] - 1e-6 <= pos <= spans[p, 4] + 1e-6:
                    found = True
                    m = _add_entry(edge, value, who, first, m, span_edge[p], spans[p, 2] + pos - spans[p, 0], pos, r, j)
            if not found:
                p = span_off[j + 1] - 1
                m = _add_entry(edge, value, who, first, m, span_edge[p], spans[p, 2] + pos - spans[p, 0], pos, r, j)
    order = np.argsort(edge[:m], kind='mergesort')
    return edge[:m][order], value[:m][order], who[:m][order]


@numba.njit(cache=True, inline='always')
def _add_entry(edge, value, who, first, m, e, edge_s, pos, r, j):
    for q in range(first, m):
        if edge[q] == e:
            return m
    edge[m], value[m], who[m] = e, edge_s - (pos - r), j
    return m + 1


@numba.njit(cache=True)
def _leader(i, s, v, length, front_i, rear_i, span_off, span_edge, spans, reg_edge, reg_value, reg_who):
    front = s[i] + front_i
    best, v_lead = np.inf, 0.0
    for p in range(span_off[i], span_off[i + 1]):
        s0, s1, edge_s0, lo, hi = spans[p, 0], spans[p, 1], spans[p, 2], spans[p, 3], spans[p, 4]
        if hi < s[i] - rear_i or s0 > front + 120.0:
            continue
        e = span_edge[p]
        q = np.searchsorted(reg_edge, e)
        while q < reg_edge.shape[0] and reg_edge[q] == e:
            j = reg_who[q]
            if j != i:
                pos = s0 + (reg_value[q] - edge_s0)
                if not (pos < _pymin(lo, s0 - length[j]) or pos > s1 + 1.0):
                    gap = pos - front
                    if -0.5 * length[i] < gap < best and pos > s[i]:
                        best, v_lead = _pymax(gap, 0.05), v[j]
            q += 1
    return best, v_lead


@numba.njit(cache=True)
def _frames(
    s_init, v_init, parked, expert, front, rear, length, path_length, driver, ped_horizon, span_off, span_edge,
    spans, cap_off, caps, light_off, light_s, light_row, light_codes, ped_off, ped_len, ped_s, ped_inside,
    ped_count, block_off, blocks, vstop_off, vstops, brake_off, brakes, sched_off, sched, wobble, has_wobble,
    num_frames, dt, dt2, two,
):  # fmt: skip
    n = s_init.shape[0]
    s, vel, acc = s_init.copy(), v_init.copy(), np.zeros(n)
    out_s, out_v, out_a = np.zeros((n, num_frames)), np.zeros((n, num_frames)), np.zeros((n, num_frames))
    new_acc = np.zeros(n)
    for k in range(num_frames):
        out_s[:, k], out_v[:, k], out_a[:, k] = s, vel, acc
        t = k * dt
        reg_edge, reg_value, reg_who = _registry(s, parked, front, rear, span_off, span_edge, spans)
        new_acc[:] = 0.0
        for i in range(n):
            if parked[i]:
                continue
            a_max, b, headway, s0_gap = driver[i, 0], driver[i, 1], driver[i, 2], driver[i, 3]
            fr = s[i] + front[i]
            gap, v_lead = _leader(i, s, vel, length, front[i], rear[i], span_off, span_edge, spans, reg_edge,
                                  reg_value, reg_who)  # fmt: skip
            for q in range(light_off[i], light_off[i + 1]):  # red lights, and yellow ones it can stop for
                s_stop = light_s[q]
                if driver[i, 6] != 0.0 or s_stop < fr - 0.5 or s_stop > fr + 150.0:
                    continue
                status = light_codes[light_row[q], k]
                if status == RED or (status == YELLOW and s_stop - fr > math.pow(vel[i], two) / (2 * 3.0) + 1.0):
                    gap, v_lead = _nearer(s_stop - 0.5, fr, gap, v_lead)
            for w in range(ped_off[i], ped_off[i + 1]):  # walkers in the corridor within the look-ahead
                f = ped_len[w]
                last = min(k + ped_horizon[i] + 1, f)
                if ped_count[w, last] > ped_count[w, min(k, f)]:
                    hit = np.inf
                    for q in range(k, last):
                        if ped_inside[w, q] and ped_s[w, q] > fr - 1.0 and ped_s[w, q] < hit:
                            hit = ped_s[w, q]
                    if hit < fr + 60.0:
                        gap, v_lead = _nearer(hit - 1.5, fr, gap, v_lead)
            for q in range(block_off[i], block_off[i + 1]):
                if blocks[q] > fr - 0.5:
                    gap, v_lead = _nearer(blocks[q] - 0.5, fr, gap, v_lead)
            if expert[i]:  # the end of the ego's known path
                gap, v_lead = _nearer(path_length[i] - 0.5, fr, gap, v_lead)
            for q in range(vstop_off[i], vstop_off[i + 1]):
                if vstops[q, 0] <= t < vstops[q, 1] and vstops[q, 2] > fr - 0.5:
                    gap, v_lead = _nearer(vstops[q, 2], fr, gap, v_lead)
            n_cap = cap_off[i + 1] - cap_off[i]
            v0 = v_cap = caps[cap_off[i] + min(max(int(s[i]), 0), n_cap - 1)]
            for q in range(sched_off[i], sched_off[i + 1]):
                if t >= sched[q, 0]:
                    v0 = _pymin(v_cap, sched[q, 1])
            if has_wobble[i]:
                v0 *= wobble[i, k]
            new_acc[i] = _idm(vel[i], _pymax(v0, 0.1), gap, v_lead, a_max, b, headway, s0_gap, two)
            for q in range(brake_off[i], brake_off[i + 1]):
                if brakes[q, 0] <= t < brakes[q, 1]:
                    new_acc[i] = _pymin(new_acc[i], -brakes[q, 2])
        for i in range(n):
            if parked[i]:
                continue
            a = _pymin(_pymax(new_acc[i], -driver[i, 4]), driver[i, 0])
            if not math.isnan(driver[i, 5]):
                step = driver[i, 5] * dt
                a = acc[i] + _pymin(_pymax(a - acc[i], -step), step)
            if vel[i] + a * dt < 0.0:
                a = -vel[i] / dt
            acc[i] = a
        for i in range(n):
            s[i] = s[i] + vel[i] * dt + 0.5 * acc[i] * dt2
            nv = vel[i] + acc[i] * dt
            vel[i] = nv if (nv >= 0.0 or math.isnan(nv)) else 0.0  # np.maximum(x, 0.0)
    return out_s, out_v, out_a


@numba.njit(cache=True)
def _idm(v, v0, gap, v_lead, a_max, b, headway, s0, two):
    free = 1.0 - math.pow(v / v0, 4.0)
    if not math.isfinite(gap):
        return a_max * free
    s_star = s0 + _pymax(0.0, v * headway + v * (v - v_lead) / (2.0 * math.sqrt(a_max * b)))
    return a_max * (free - math.pow(s_star / _pymax(gap, 0.1), two))
