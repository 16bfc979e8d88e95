"""Reasoner decision latency on logged scenes, and the planner's step time while decisions run.

    lilo bench reasoner [--memory M] [--data DIR] [--split val14] [--iterations 0 30 60 90]
                        [--backend B] [--model NAME|PATH] [--order O] [--threads N] [--with-planner]
                        [--vote evidence] [--llm-role always|ambiguous]

Scenes: every scenario of the split at each ``--iterations`` frame (without ``--data``, a small val14 set,
one scenario per type, is generated first: 14 x 4 = 56 scenes), each with its motion description and its
retrieval from ``--memory`` (default: the stand-in memory of the reasoner's tests, built from train).
``cold_ms``: the first decision of a fresh reasoner (its static prefix not evaluated yet, no deadline; model
load excluded, reported as ``load_ms``; the prefix is warmed after it); then one decision per scene on the warm
model: ``median_ms`` / ``p95_ms`` until the behavior is known (the id token with ``choice_first``), ``total_*``
until the rationale is in too.
``asked``: the decisions that went to the model (with ``--llm-role ambiguous`` the evidence rule decides the
clear ones itself, in a few ms), with their own ``asked_median_ms`` / ``asked_p95_ms``.
``valid_fraction``: decisions that came from the model inside the grammar and the deadline (no fallback).

``--scores S``: a ``lilo reasoner standin`` file of the same (held-out) split, which holds every preset's
closed-loop score per scenario: the decisions at iteration 0 are scored by looking up the chosen preset's
CLS-NR there (``score_mean``; the memory vote's, the default's and the best preset's alongside), and
``agree_best`` / ``agree_vote`` count decisions that score as well as the best preset there / equal the
memory vote. Scoring only: nothing is tuned on it.

``--with-planner``: PDM-Closed steps at 10 Hz wall-clock in the main thread (closed loop over the scenes'
scenarios), first alone, then while the reasoner decides back to back on its worker thread; prints the
planner's step p95 in both phases. Last line: one JSON object. Target (issue 11): median <= 400 ms and
p95 <= 1000 ms on two cores with the default model, valid_fraction 1.0, planner step p95 <= 10 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

MEMORY = Path(__file__).resolve().parents[1] / 'ros2_ws/src/lilo_reasoner/test/data/standin_memory.json'


def _scenes(args, data: Path):
    from lilo_reasoner.scenes import SceneSource
    from lilo_reasoner.standin_memory import load_memory, retrieval_for

    memory = load_memory(args.memory)
    source = SceneSource(data, args.split, checkpoint=memory.checkpoint)
    refs = source.refs(per_type=args.per_type)
    out = []
    for ref in refs:
        for scene in source.scenes(ref, tuple(args.iterations)):
            out.append((scene, retrieval_for(memory, scene.embedding, k=args.k, exclude_token=scene.token)))
    return source, refs, out


def _planner_steps(source, refs, stop: threading.Event | None, max_steps: int, busy=None) -> list[float]:
    """Step wall times (ms) of PDM-Closed paced at 10 Hz; with ``busy``, only steps taken while it is set."""
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_planner.behavior import get_preset
    from lilo_planner.pdm.planner import PDMClosedPlanner
    from lilo_sim_bridge.simulation import ClosedLoop

    times: list[float] = []
    k = 0
    while len(times) < max_steps and not (stop is not None and stop.is_set()):
        loop = ClosedLoop(load_scenario(refs[k % len(refs)], source.maps_root))
        k += 1
        planner = PDMClosedPlanner(get_preset('default'))
        planner.initialize(loop.planner_initialization())
        next_t = time.perf_counter()
        while not loop.done and len(times) < max_steps and not (stop is not None and stop.is_set()):
            inp = loop.planner_input()
            during = busy is None or busy.is_set()
            t0 = time.perf_counter()
            trajectory = planner.compute_trajectory(inp)
            if during and (busy is None or busy.is_set()):
                times.append((time.perf_counter() - t0) * 1e3)
            loop.check(trajectory)
            loop.step(trajectory)
            next_t += 0.1
            time.sleep(max(0.0, next_t - time.perf_counter()))
    return times


def _quality(args, scenes, decisions) -> dict:
    """Closed-loop score of the chosen presets (looked up) and agreement, over the iteration-0 decisions."""
    from lilo_reasoner.config import ReasonerConfig
    from lilo_reasoner.reasoner import Reasoner
    from lilo_reasoner.standin_memory import StandinMemory

    table = {e.scenario_token: e.scores for e in StandinMemory.load(args.scores).experiences}
    vote = Reasoner(ReasonerConfig(backend='memory_vote'))
    rows = []
    for (scene, retrieval), d in zip(scenes, decisions, strict=True):
        scores = table.get(scene.token)
        if scene.iteration != 0 or scores is None or d.behavior.name not in scores:
            continue
        v = vote.decide(scene.description, retrieval).behavior.name
        rows.append((scores[d.behavior.name], scores[v], scores['default'], max(scores.values()), d.behavior.name == v))
    if not rows:
        return {'scored': 0}
    a = np.array(rows, dtype=float)
    return {
        'scored': len(rows),
        'score_mean': round(float(a[:, 0].mean()), 2),
        'vote_score_mean': round(float(a[:, 1].mean()), 2),
        'default_score_mean': round(float(a[:, 2].mean()), 2),
        'best_score_mean': round(float(a[:, 3].mean()), 2),
        'agree_best': round(float(np.mean(a[:, 0] >= a[:, 3])), 3),
        'agree_vote': round(float(a[:, 4].mean()), 3),
    }


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits

    from lilo_common.cli import main as lilo_main
    from lilo_common.errors import LiloError
    from lilo_reasoner.config import BACKENDS, LLM_ROLES, ORDERS, VOTES, ReasonerConfig
    from lilo_reasoner.reasoner import Reasoner

    p = argparse.ArgumentParser(prog='lilo bench reasoner', description=__doc__.splitlines()[0])
    p.add_argument(
        '--memory', default=str(MEMORY), help='memory bank or stand-in file (default: the tests stand-in memory)'
    )
    p.add_argument('--data', default=None, help='dataset folder (default: generate a small val14 set)')
    p.add_argument('--split', default='val14')
    p.add_argument('--per-type', type=int, default=1, help='scenarios per type (default 1)')
    p.add_argument('--iterations', type=int, nargs='+', default=[0, 30, 60, 90], help='frames per scenario')
    p.add_argument('--backend', choices=BACKENDS, default='llama_cpp')
    p.add_argument('--model', default=None, help='packaged model name or GGUF path (default: the config default)')
    p.add_argument('--order', choices=ORDERS, default=None)
    p.add_argument('--threads', type=int, default=None, help='llama.cpp threads (default: the config default)')
    p.add_argument('--deadline', type=float, default=None)
    p.add_argument('--examples', type=int, default=None)
    p.add_argument('--nice', type=int, default=None, help='niceness of the inference thread (default: the config)')
    p.add_argument('--with-planner', action='store_true', help='also time PDM-Closed steps while deciding')
    p.add_argument('--scores', default=None, help='standin file of the scenes split: score the decisions')
    p.add_argument('--vote', choices=VOTES, default=None, help='decision rule (default: the config default)')
    p.add_argument('--llm-role', choices=LLM_ROLES, default=None, help='vote evidence: always or ambiguous only')
    args = p.parse_args(argv)
    changes = {'backend': args.backend}
    for key, value in (
        ('model', args.model),
        ('order', args.order),
        ('n_threads', args.threads),
        ('examples', args.examples),
        ('nice', args.nice),
        ('vote', args.vote),
        ('llm_role', args.llm_role),
    ):
        if value is not None:
            changes[key] = value
    if args.deadline is not None:
        changes['deadline_s'] = args.deadline
    cfg = ReasonerConfig(**changes)
    args.k = cfg.examples

    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        data = Path(args.data) if args.data else Path(tmp) / 'data'
        if args.data is None:
            rc = lilo_main(['data', 'generate', '--split', args.split, '--out', str(data), '--per-type', '1'])
            if rc:
                raise LiloError('lilo data generate failed')
        source, refs, scenes = _scenes(args, data)
        if len(scenes) < 2:
            raise LiloError(f'{len(scenes)} scenes: need at least 2')
        t0 = time.perf_counter()
        reasoner = Reasoner(cfg)
        load_ms = (time.perf_counter() - t0) * 1e3
        if reasoner.missing:
            raise LiloError(reasoner.missing)
        try:
            cold = reasoner.decide(scenes[0][0].description, scenes[0][1], deadline_s=600.0)
            reasoner.warm()  # as the node does at start: a cold scene the evidence decided left the prefix cold
            planner_alone: list[float] = []
            planner_during: list[float] = []
            if args.with_planner:
                planner_alone = _planner_steps(source, refs, None, 150)
                busy, stop = threading.Event(), threading.Event()
                decisions = []

                def decide_all():
                    for scene, retrieval in scenes:
                        reasoner.idle()
                        busy.set()
                        decisions.append(reasoner.decide(scene.description, retrieval))
                        busy.clear()
                        time.sleep(0.05)
                    stop.set()

                worker = threading.Thread(target=decide_all)
                worker.start()
                planner_during = _planner_steps(source, refs, stop, 100_000, busy)
                worker.join()
            else:
                decisions = []
                for scene, retrieval in scenes:
                    reasoner.idle()  # a timed-out answer finishes first: measure decisions, not 'busy'
                    decisions.append(reasoner.decide(scene.description, retrieval))
        finally:
            reasoner.close()

    lat = np.array([d.latency_ms for d in decisions])
    asked = np.array([d.latency_ms for d in decisions if d.backend != 'memory_vote' or d.fallback])
    total = np.array([d.total_ms for d in decisions])
    fallbacks: dict[str, int] = {}
    for d in decisions:
        if d.fallback:
            fallbacks[d.fallback] = fallbacks.get(d.fallback, 0) + 1
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    result = {
        'backend': cfg.backend,
        'model': reasoner.model,
        'order': cfg.order,
        'n_threads': cfg.n_threads,
        'nice': cfg.nice,
        'deadline_s': cfg.deadline_s,
        'decisions': len(decisions),
        'distinct_prompts': len({d.prompt_hash for d in decisions}),
        'prompt_tokens': int(np.median([d.prompt_tokens for d in decisions])),
        'load_ms': round(load_ms, 1),
        'cold_ms': round(cold.latency_ms, 1),
        'median_ms': round(float(np.median(lat)), 1),
        'p95_ms': round(float(np.percentile(lat, 95)), 1),
        'asked': len(asked),
        'asked_median_ms': round(float(np.median(asked)), 1) if len(asked) else None,
        'asked_p95_ms': round(float(np.percentile(asked, 95)), 1) if len(asked) else None,
        'total_median_ms': round(float(np.median(total)), 1),
        'total_p95_ms': round(float(np.percentile(total, 95)), 1),
        'valid_fraction': round(sum(not d.fallback for d in decisions) / len(decisions), 4),
        'fallbacks': fallbacks,
        'choices': {
            k: sum(d.behavior.name == k for d in decisions) for k in sorted({d.behavior.name for d in decisions})
        },
        'load_average': round(load, 2),
    }
    if args.scores:
        result.update(_quality(args, scenes, decisions))
    if args.with_planner:
        result['planner_alone_p95_ms'] = round(float(np.percentile(planner_alone, 95)), 3)
        result['planner_p95_ms'] = round(float(np.percentile(planner_during, 95)), 3) if planner_during else None
        result['planner_steps_during'] = len(planner_during)
    print(
        f'{result["decisions"]} decisions ({cfg.backend}, {result["model"] or "-"}, {cfg.order}, '
        f'{cfg.n_threads} threads): median {result["median_ms"]} ms, p95 {result["p95_ms"]} ms, '
        f'cold {result["cold_ms"]} ms; load average {load:.1f}',
        flush=True,
    )
    print(json.dumps(result), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
