"""Memory bank speed: retrieval, durable adds, HNSW recall against exact search, and evolve's simulation rate.

`lilo bench memory [--entries N] [--dim D] [--queries Q] [--adds A] [--evolve-scenarios S] [--workers W]`.
The bank is filled with N synthetic unit embeddings (clustered, like scene embeddings: :func:`_embeddings`) in one transaction,
then: Q look-ups with k = 8 through ``MemoryBank.search`` (the full Retrieval, HNSW at N >= hnsw_from and
exact faiss search besides it for comparison), A single-record adds, each its own committed transaction, and
evolve on S scenarios (one per type) of a freshly generated dataset with the small grid (no cache: every pair simulated).
The last line is one JSON object with ``retrieval_p50_ms``, ``retrieval_p99_ms``, ``add_p99_ms``,
``recall_at_10``, ``evolve_sims_per_min``, the exact-search figures, and the CPU-time p99 of look-ups and
adds beside the wall-clock ones (on a shared machine the wall-clock tail is the scheduler's).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from lilo_memory.bank import Experience, MemoryBank
from lilo_memory.config import MemoryConfig
from lilo_memory.index import VectorIndex, exact_search, unit

ENC = 'bench-encoder'


def _embeddings(n: int, dim: int, seed: int) -> np.ndarray:
    """64 archetypes, each spread over its own 8-dimensional subspace plus a little isotropic noise: scene
    embeddings of the trained encoder have such a low intrinsic dimension (99 % of their variance lies in
    11 principal components), and isotropic noise in 64-D would make nearest neighbours meaningless."""
    rng = np.random.default_rng(seed)
    centres = unit(rng.standard_normal((64, dim)))
    basis = 0.08 * rng.standard_normal((64, dim, 8))
    label = rng.integers(0, 64, n)
    local = np.einsum('ndk,nk->nd', basis[label], rng.standard_normal((n, 8)))
    return unit(centres[label] + local + 0.01 * rng.standard_normal((n, dim)))


def _exp(i: int, v) -> Experience:
    return Experience(f'tok{i:07d}', 'log', 'x.db', 'map', 'bench', 'train', v, '')


def _ms(samples) -> tuple[float, float]:
    a = np.asarray(samples) * 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _retrieval(args, folder: Path) -> dict:
    vectors = _embeddings(args.entries, args.dim, 0)
    queries = unit(vectors[: args.queries] + 0.05 * np.random.default_rng(1).standard_normal((args.queries, args.dim)))
    cfg = MemoryConfig(hnsw_from=args.hnsw_from)
    path = folder / 'bench.db'
    bank = MemoryBank.create(path, ENC, args.dim, cfg)
    t0 = time.perf_counter()
    bank.add_many([_exp(i, v) for i, v in enumerate(vectors)], ENC)
    fill_s = time.perf_counter() - t0
    bank.close()
    t0 = time.perf_counter()
    bank = MemoryBank.open(path)  # the index is rebuilt from SQLite on load
    load_s = time.perf_counter() - t0
    times, cpu, recall_hits = [], [], 0
    for q in queries:
        t, c = time.perf_counter(), time.thread_time()
        bank.search(q, 8)
        times.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
    exact, exact_times = VectorIndex(args.dim, 'exact'), []
    exact.add(bank.embeddings())
    for q in queries:
        t = time.perf_counter()
        exact.search(q, 8)
        exact_times.append(time.perf_counter() - t)
    for q in queries[:200]:
        truth = set(exact_search(bank.embeddings(), q, 10)[0])
        recall_hits += len(truth & set(bank.index.search(q, 10)[0]))
    add_times, add_cpu = [], []
    extra = _embeddings(args.adds, args.dim, 2)
    for i, v in enumerate(extra):
        t, c = time.perf_counter(), time.thread_time()
        bank.add(_exp(args.entries + i, v), ENC)
        add_times.append(time.perf_counter() - t)
        add_cpu.append(time.thread_time() - c)
    p50, p99 = _ms(times)
    e50, e99 = _ms(exact_times)
    a50, a99 = _ms(add_times)
    out = {
        'entries': args.entries,
        'index': bank.index.kind,
        'retrieval_p50_ms': p50,
        'retrieval_p99_ms': p99,
        'exact_p50_ms': e50,
        'exact_p99_ms': e99,
        'retrieval_cpu_p99_ms': _ms(cpu)[1],
        'add_p50_ms': a50,
        'add_p99_ms': a99,
        'add_cpu_p99_ms': _ms(add_cpu)[1],
        'load_average': os.getloadavg()[0],
        'synchronous': cfg.synchronous,
        'recall_at_10': recall_hits / (10 * min(200, len(queries))),
        'fill_s': fill_s,
        'load_s': load_s,
    }
    bank.close()
    return out


def _evolve(args, folder: Path) -> dict:
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.evolve import evolve
    from lilo_memory.operations import add_from_dataset, init_memory
    from lilo_scenarios.generate import generate_split
    from lilo_scenarios.situations import SCENARIO_TYPES

    data = folder / 'data'
    generate_split('train', data, per_type=1, seed=0, workers=args.workers)
    cfg = MemoryConfig(eps=2.0, min_samples=2, min_validation=1)  # one cluster of every scenario
    types = sorted(SCENARIO_TYPES)[: args.evolve_scenarios]
    with init_memory(folder / 'evolve.db', default_checkpoint_path(), cfg) as bank:
        add_from_dataset(bank, data, 'train', types=types, per_type=1, simulate=False)
        report = evolve(bank, data, grid='small', workers=args.workers)
    return {
        'evolve_simulated': report['simulated'],
        'evolve_simulation_s': report['simulation_s'],
        'evolve_sims_per_min': report['sims_per_min'],
        'evolve_workers': report['workers'],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='lilo bench memory', description=__doc__.split('\n')[0])
    p.add_argument('--entries', type=int, default=100_000)
    p.add_argument('--dim', type=int, default=64)
    p.add_argument('--queries', type=int, default=1000)
    p.add_argument('--adds', type=int, default=300)
    p.add_argument('--hnsw-from', type=int, default=MemoryConfig().hnsw_from)
    p.add_argument('--evolve-scenarios', type=int, default=4, help='0: skip the evolve measurement')
    p.add_argument('--workers', type=int, default=2)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='lilo-bench-memory-') as tmp:
        out = _retrieval(args, Path(tmp))
        print(json.dumps(out), flush=True)
        if args.evolve_scenarios > 0:
            out.update(_evolve(args, Path(tmp)))
    print(json.dumps(out))
    return 0
