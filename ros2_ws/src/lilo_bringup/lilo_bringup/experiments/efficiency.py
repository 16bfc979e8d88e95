"""``lilo experiment efficiency``: the paper's Table V, the cost of each stage on this machine.

LiloDriver drives ``test14-hard`` scenarios in this process (one worker: the stages are timed, not the
pool) and keeps every stage's time per call: the 10 Hz planner step (PDM-Closed), perception (scene
tensors and motion description), the encoder, the memory retrieval, and the reasoner's choice (until the
behavior is known) and whole decision (with the rationale); the memory update is one durable add of a
``learn14-hard`` experience into a scratch memory. Median and p95 in milliseconds, beside the paper's
figures (LLaMA-7B on a GPU; retrieval 0.1 s, update 0.2 s, decision 0.4 s as the paper reports them).
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lilo_bringup.experiments import memory_steps
from lilo_bringup.experiments.common import Experiment, markdown_table

#: The paper's Table V figures in ms (None: not reported).
PAPER_MS = {
    'planner step': None,
    'perception': None,
    'encoder': None,
    'retrieval': 100.0,
    'update': 200.0,
    'LLM choice': None,
    'LLM decision': 400.0,
}
#: 'LLM choice': until the behavior is known (the id token, when the planner switches); 'LLM decision': the
#: whole answer with its rationale, which the behavior does not wait for (the paper reports only this one).
STAGES = {
    'planner step': 'planner_step',
    'perception': 'perception',
    'encoder': 'encoder',
    'retrieval': 'retrieval',
    'LLM choice': 'choice',
    'LLM decision': 'decision',
}


def _stats(seconds: list[float]) -> dict[str, float | None]:
    if not seconds:
        return {'median_ms': None, 'p95_ms': None, 'n': 0}
    ms = 1e3 * np.asarray(seconds)
    return {'median_ms': float(np.median(ms)), 'p95_ms': float(np.percentile(ms, 95)), 'n': int(len(ms))}


def run(exp: Experiment, command: str) -> dict:
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_sim_bridge.planner_registry import build_planner
    from lilo_sim_bridge.simulation import run_simulation

    exp.ensure_splits(('learn14-hard', 'test14-hard'))
    path = memory_steps.init(exp, exp.out / 'memory_efficiency.db')
    memory_steps.add(exp, path, 'learn14-hard')
    memory_steps.evolve(exp, path)
    # timed as on the vehicle (its deadline holds), and the model asked at every decision: its cost is the point
    options = exp.lilodriver_options(path, lockstep=False) | {'llm_role': 'always'}
    scored = exp.refs('test14-hard')
    exp.scored |= {r.token for r in scored}
    timings: dict[str, list[float]] = {k: [] for k in STAGES.values()}
    for ref in tqdm(scored, desc='efficiency', unit='scenario'):
        scenario = load_scenario(ref, exp.maps_root)
        planner = build_planner('lilodriver', scenario, options)
        run_simulation(scenario, planner)
        for key, values in timings.items():
            values.extend(planner.timings.get(key, []))
    rows = {label: _stats(timings[key]) for label, key in STAGES.items()}
    rows['update'] = _stats(_update_times(exp, path, exp.refs('learn14-hard')))
    lines = [
        f'Machine: {platform.processor() or platform.machine()}, {_cpus()} CPU(s) visible; '
        f'backend `{exp.reasoner}`' + (f', model `{exp.model}`' if exp.model else '') + f'; {len(scored)} scenarios.',
        '',
    ]
    lines += markdown_table(
        ['stage', 'calls', 'median ms', 'p95 ms', 'paper ms'],
        [[k, v['n'], v['median_ms'], v['p95_ms'], PAPER_MS[k]] for k, v in rows.items()],
    )
    return exp.finish({'stages': rows, 'paper_ms': PAPER_MS}, lines, command)


def _update_times(exp: Experiment, memory: Path, refs) -> list[float]:
    """Durable adds of real experiences (embedded with the memory's encoder) to a scratch memory with the
    same settings; only ``MemoryBank.add`` is timed (one SQLite transaction each), not the embedding."""
    from lilo_memory.bank import MemoryBank
    from lilo_memory.experiences import embed_refs
    from lilo_memory.operations import embedder_for, init_memory

    source = MemoryBank.open(memory, readonly=True)
    probe = exp.out / 'memory_update_probe.db'
    for suffix in ('', '-wal', '-shm'):
        Path(f'{probe}{suffix}').unlink(missing_ok=True)
    bank = init_memory(probe, Path(source.encoder_path), source.config)
    experiences = embed_refs(refs, exp.data, embedder_for(bank), bank.config.embed_iteration, 'learn14-hard')
    times = []
    for e in experiences:
        t0 = time.perf_counter()
        bank.add(e, bank.encoder_hash)
        times.append(time.perf_counter() - t0)
    bank.close()
    source.close()
    return times


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count() or 1
