"""`lilo memory measure`: how well the memory separates scenario types it may never have been trained on.

The scenario type is read here, for measurement only (retrieval and clustering never read it):

- cluster purity: the share of clustered records whose cluster's majority type is their own type, overall
  and per focus type, plus where each focus type's records sit (own-majority cluster, other cluster, noise);
- kNN accuracy: the majority type among the k nearest records of each query scenario (a split the memory has
  not stored, e.g. a scoring split) equals its type;
- headroom (optional, simulates): for each query scenario, the CLS-NR of the default, of the best grid
  candidate (the oracle) and of the memory's choice (its retrieved cluster's proven behavior, else the
  default); recovered = sum(memory - default) / sum(oracle - default). Query results are cached in a separate
  scratch memory, so the memory itself never stores anything about the query split.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from lilo_common.dataset import load_split
from lilo_memory.bank import NOISE, MemoryBank
from lilo_memory.experiences import embed_refs
from lilo_memory.grid import load_grid
from lilo_memory.operations import embedder_for
from lilo_planner.behavior import get_preset


def purity(labels: np.ndarray, types: list[str], focus: list[str] | None = None) -> dict:
    labels = np.asarray(labels)
    majority = {}
    for cid in set(labels.tolist()) - {NOISE}:
        majority[cid] = Counter(types[i] for i in np.flatnonzero(labels == cid)).most_common(1)[0][0]
    clustered = labels != NOISE
    pure = [majority[labels[i]] == types[i] for i in np.flatnonzero(clustered)]
    out = {
        'clusters': len(majority),
        'clustered_share': float(clustered.mean()) if len(labels) else 0.0,
        'purity': float(np.mean(pure)) if pure else None,
        'types': {},
    }
    for t in focus or sorted(set(types)):
        rows = [i for i, ti in enumerate(types) if ti == t]
        own = sum(1 for i in rows if labels[i] != NOISE and majority[labels[i]] == t)
        noise = sum(1 for i in rows if labels[i] == NOISE)
        hosts = Counter(majority[labels[i]] for i in rows if labels[i] != NOISE and majority[labels[i]] != t)
        out['types'][t] = {
            'records': len(rows),
            'own_majority_cluster': own / len(rows) if rows else None,
            'noise': noise / len(rows) if rows else None,
            'merged_into': dict(hosts.most_common(3)),
        }
    return out


def knn_accuracy(bank: MemoryBank, vectors: np.ndarray, types: list[str], k: int) -> dict:
    hits: dict[str, list[bool]] = {}
    for v, t in zip(vectors, types, strict=True):
        r = bank.search(v, k)
        vote = Counter(n.scenario_type for n in r.neighbours).most_common(1)[0][0] if r.neighbours else None
        hits.setdefault(t, []).append(vote == t)
    every = [h for hs in hits.values() for h in hs]
    return {
        'accuracy': float(np.mean(every)) if every else None,
        'per_type': {t: float(np.mean(h)) for t, h in sorted(hits.items())},
    }


def headroom(bank: MemoryBank, scratch: MemoryBank, data_dir, exps, grid, workers: int) -> dict:
    from lilo_memory.evolve import CachedSimulator

    for e in exps:
        if e.token not in scratch.row_of:
            scratch.add(e, scratch.encoder_hash)
    sim = CachedSimulator(scratch, str(data_dir), workers)
    candidates = list(grid.candidates)
    scores = sim.scores(candidates, [e.token for e in exps])
    default = get_preset('default').value_hash
    rows = []
    for e in exps:
        r = bank.search(e.embedding, bank.config.k)
        choice = r.proven_behavior.value_hash if r.proven_behavior is not None else default
        if choice not in {b.value_hash for b in candidates}:
            choice_score = sim.scores([r.proven_behavior], [e.token])[e.token, choice]
        else:
            choice_score = scores[e.token, choice]
        oracle = max(scores[e.token, b.value_hash] for b in candidates)
        rows.append(
            {
                'token': e.token,
                'type': e.scenario_type,
                'cluster': r.cluster_id,
                'default': scores[e.token, default],
                'memory': choice_score,
                'oracle': oracle,
            }
        )
    gap = sum(r['oracle'] - r['default'] for r in rows)
    gain = sum(r['memory'] - r['default'] for r in rows)
    per_type = {}
    for t in sorted({r['type'] for r in rows}):
        sel = [r for r in rows if r['type'] == t]
        per_type[t] = {k: float(np.mean([r[k] for r in sel])) for k in ('default', 'memory', 'oracle')}
    return {
        'queries': len(rows),
        'default': float(np.mean([r['default'] for r in rows])),
        'memory': float(np.mean([r['memory'] for r in rows])),
        'oracle': float(np.mean([r['oracle'] for r in rows])),
        'recovered': gain / gap if gap > 0 else None,
        'per_type': per_type,
        'rows': rows,
        'simulated': sim.stats.simulated,
    }


def measure(
    bank: MemoryBank,
    data_dir,
    query_split: str,
    focus: list[str] | None = None,
    per_type: int | None = None,
    scratch: Path | None = None,
    grid: str | None = None,
    workers: int = 2,
) -> dict:
    """Purity of the stored records, kNN accuracy of the query split's scenarios, and (with ``scratch``) the
    headroom the memory's choice recovers on them (module doc)."""
    refs = load_split(data_dir, query_split, types=focus, per_type=per_type)
    exps = embed_refs(refs, data_dir, embedder_for(bank), bank.config.embed_iteration, query_split)
    vectors = np.stack([e.embedding for e in exps]) if exps else np.zeros((0, bank.dim))
    out = {
        'records': len(bank),
        'eps': bank.eps,
        'min_samples': bank.min_samples,
        'purity': purity(bank.labels, bank.types, focus),
        'knn': knn_accuracy(bank, vectors, [e.scenario_type for e in exps], bank.config.k),
        'queries': len(exps),
    }
    if scratch is not None:
        scratch = Path(scratch)
        if not scratch.exists():
            MemoryBank.create(scratch, bank.encoder_hash, bank.dim, bank.config, bank.encoder_path).close()
        with MemoryBank.open(scratch) as s:
            out['headroom'] = headroom(bank, s, data_dir, exps, load_grid(grid), workers)
    return out
