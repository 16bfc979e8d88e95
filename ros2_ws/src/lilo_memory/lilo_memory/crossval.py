"""Leave-one-scenario-out cross-validation of the evidence rule on the learning splits (`lilo memory crossval`).

Held out means held out: only records of the learning splits (``train``, ``learn14-hard``) take part, as
queries and as evidence; a memory holding anything else is refused, so no grid, threshold or feature choice
can see a scored split. For each query record whose outcome vector is complete over the library, the rule
decides from the other records only (their outcome vectors, their distances to the query, and the
memory-wide prior without the query), and

    regret = the query's best library score (its oracle) - the score of the behavior chosen for it.

The table compares every parameter set of :data:`GRID` for each retrieval feature set (the encoder's
embedding, the label-free scene statistics, or both, each cosine distance averaged) with the default
behavior, the best fixed behavior (chosen on the other records by mean score: the rule with k = all) and the
oracle, and the paper's rule: the record's cluster's proven behavior P_k*, in sample (the cluster was
evolved with the record among its members, so it flatters that rule).

Beside it, **leave one split kind out** (:func:`transfer`): the records of one learning split are the memory
and those of the other the queries (``train`` -> ``learn14-hard`` and the reverse), for the memory's own
parameters, the same with the memory-wide anchor, best fixed and the default. A left-out record's neighbours
are the same mixture of random and hard scenes as the record, so leave-one-scenario-out cannot say how a
choice carries over to scenes unlike the memory's; the scored splits (a random val14, a hard test14-hard) ask
exactly that.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from lilo_common.errors import DataError
from lilo_memory.evidence import EvidenceParams, Reference, decide
from lilo_memory.outcomes import Outcomes, outcome_matrix

LEARNING_SPLITS = ('train', 'learn14-hard')
FEATURES = ('embedding', 'statistics', 'both')

#: The parameter sets compared, simplest values first (ties go to the first).
GRID = {
    'k': (0, 1, 2, 4, 8, 16, 32),
    'scale': (0.0, 0.01, 0.03, 0.1, 0.3),
    'shrinkage': (0.0, 1.0, 2.0, 4.0, 8.0),
    'prior': ('memory', 'default'),
    'min_gain': (0.0, 1.0, 2.0, 4.0),
    'z': (0.0, 0.5, 1.0, 2.0),
    'vote': (0, 5),
}


@dataclass(frozen=True)
class Fold:
    """One query's view of the memory without it: the other records nearest first."""

    row: int
    order: np.ndarray  # the other records' rows, nearest first
    distances: np.ndarray  # their distances
    types: np.ndarray  # their scenario types
    reference: Reference  # the memory-wide prior, anchors and spreads without the query


def unit_rows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, float)
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)


def combine(embedding: np.ndarray, statistics: np.ndarray | None, features: str) -> np.ndarray:
    """Unit feature rows whose cosine distance is that of ``features``; ``both`` averages the two distances."""
    if features == 'embedding':
        return unit_rows(embedding)
    if statistics is None:
        raise DataError(f'retrieval features {features!r} need the scene statistics (give the dataset: --data)')
    if features == 'statistics':
        return unit_rows(statistics)
    return np.hstack([unit_rows(embedding), unit_rows(statistics)]) / np.sqrt(2.0)


def folds(features: np.ndarray, gains: np.ndarray, queries: np.ndarray, types) -> list[Fold]:
    """The leave-one-out view of every query row (the memory-wide reference without it; ``types``: every
    row's scenario type, of which the query's own is never read)."""
    types = np.asarray(types, object)
    distances = 1.0 - features @ features.T
    out = []
    for i in queries:
        d = distances[i].copy()
        d[i] = np.inf
        order = np.argsort(d, kind='stable')[:-1]
        reference = Reference.of(np.delete(gains, i, axis=0), types=np.delete(types, i))
        out.append(Fold(int(i), order, np.maximum(d[order], 0.0), types[order], reference))
    return out


def loo_choices(gains: np.ndarray, fold_list: list[Fold], params: EvidenceParams) -> np.ndarray:
    """The column the rule chooses for each fold's query, from the other records."""
    return np.array([decide(gains[f.order], f.distances, params, f.reference, f.types)[0] for f in fold_list], int)


def regrets(scores: np.ndarray, rows: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    return scores[rows].max(axis=1) - scores[rows, chosen]


def learning_outcomes(bank, library=None) -> tuple[Outcomes, int]:
    """The memory's outcome vectors and the library width; refuses a memory with non-learning records."""
    foreign = sorted({s for s in bank.splits if s not in LEARNING_SPLITS})
    if foreign:
        raise DataError(
            f'memory {bank.path} holds records of split(s) {", ".join(foreign)}: cross-validation runs on the '
            f'learning splits only ({", ".join(LEARNING_SPLITS)}), so that no choice sees a scored split'
        )
    out = outcome_matrix(bank, library)
    width = len(library) if library is not None else len(out.behaviors)
    return out, width


def record_statistics(bank, data_dir) -> np.ndarray:
    """The scene statistics of every record at the memory's embed iteration (lilo_encoder.scene_statistics)."""
    from lilo_encoder.scene_statistics import StatisticsEmbedder
    from lilo_memory.experiences import embed_refs, resolve_ref

    refs = [resolve_ref(bank, t, data_dir) for t in bank.tokens]
    exps = embed_refs(refs, data_dir, StatisticsEmbedder(), bank.config.embed_iteration, '')
    return np.stack([e.embedding for e in exps])


def crossval(bank, data_dir=None, features=('embedding',), grid: dict | None = None, library=None) -> dict:
    """The cross-validation table (module doc) as a dict: baselines, every parameter set's mean regret per
    feature set, the best of each, what each knob gains, and the per-type regrets of the best."""
    grid = grid or GRID
    out, width = learning_outcomes(bank, library)
    scores = out.scores[:, :width]
    gains = out.gains[:, :width]
    queries = np.flatnonzero(out.complete(width))
    if len(queries) < 2:
        raise DataError(
            f'memory {bank.path}: {len(queries)} record(s) with a complete outcome vector over the {width} library '
            'behaviors; fill them first (lilo memory outcomes)'
        )
    stats = record_statistics(bank, data_dir) if data_dir is not None and set(features) - {'embedding'} else None
    types = np.array(bank.types)
    oracle = scores[queries].max(axis=1)
    base_folds = folds(combine(bank.embeddings(), None, 'embedding'), gains, queries, types)
    fixed = np.array([f.reference.best for f in base_folds], int)  # best fixed without the query
    baselines = {
        'default': _summary(scores, queries, np.zeros(len(queries), int), oracle),
        'best fixed (the anchor; = the rule with k = all)': _summary(scores, queries, fixed, oracle),
        'oracle': _summary(scores, queries, scores[queries].argmax(axis=1), oracle),
    }
    proven = _proven_choices(bank, out, queries, width)
    baselines['proven P_k*, else default (in sample)'] = _summary(scores, queries, proven, oracle)
    keys = list(grid)
    table, per_query, choices = [], [], []
    for feature in features:
        fold_list = folds(combine(bank.embeddings(), stats, feature), gains, queries, types)
        for values in itertools.product(*(grid[k] for k in keys)):
            params = EvidenceParams(**dict(zip(keys, values, strict=True)))
            if (params.scale > 0 and params.k == 1) or (params.vote and params.prior != 'memory'):
                continue  # one neighbour: the weighting changes nothing; the default prior has no type anchor
            chosen = loo_choices(gains, fold_list, params)
            table.append({'features': feature, **params.__dict__, **_summary(scores, queries, chosen, oracle)})
            per_query.append(oracle - scores[queries, chosen])
            choices.append(chosen)
    # nested: for each record, the parameter set with the least regret on the other records decides it, so the
    # figure does not flatter the rule by choosing its parameters on the record it is scored on
    r = np.array(per_query)  # (parameter sets, queries)
    others = r.sum(axis=1, keepdims=True) - r  # each set's total regret without each query
    nested = np.array(choices)[np.argmin(others, axis=0), np.arange(len(queries))]  # ties: the first set
    baselines['evidence, parameters chosen without the record'] = _summary(scores, queries, nested, oracle)
    best = min(table, key=lambda r: r['regret'])
    best_params = EvidenceParams(**{k: best[k] for k in keys})
    best_chosen = loo_choices(
        gains, folds(combine(bank.embeddings(), stats, best['features']), gains, queries, types), best_params
    )
    per_type = {}
    for t in sorted(set(types[queries])):
        sel = types[queries] == t
        per_type[t] = {
            'records': int(sel.sum()),
            'default': float(regrets(scores, queries[sel], np.zeros(sel.sum(), int)).mean()),
            'best fixed': float(regrets(scores, queries[sel], fixed[sel]).mean()),
            'evidence': float(regrets(scores, queries[sel], best_chosen[sel]).mean()),
        }
    return {
        'records': len(bank),
        'queries': int(len(queries)),
        'transfer': transfer(bank, out, width),
        'library': width,
        'best_fixed_behavior': out.behaviors[Reference.of(gains).best].identity,
        'baselines': baselines,
        'best': best,
        'per_knob': {k: _per_value(table, k) for k in ('features', *keys)},
        'per_type': per_type,
        'chosen': {out.tokens[r]: out.behaviors[c].identity for r, c in zip(queries, best_chosen, strict=True)},
        'table': table,
    }


def transfer(bank, out: Outcomes, width: int) -> list[dict]:
    """Leave one split kind out (module doc), on the encoder's embedding: one row per (memory split, query
    split) with both present, each rule's mean regret over the query split's records with complete vectors."""
    scores, gains = out.scores[:, :width], out.gains[:, :width]
    splits, types = np.array(bank.splits, object), np.array(bank.types, object)
    features = combine(bank.embeddings(), None, 'embedding')
    params = EvidenceParams.of(bank.config)
    rules = {
        "evidence, this memory's parameters": params,
        'evidence, memory-wide anchor (vote 0)': dataclasses.replace(params, vote=0),
    }
    rows = []
    for memory_split, query_split in itertools.permutations(LEARNING_SPLITS, 2):
        memory = np.flatnonzero(splits == memory_split)
        queries = np.flatnonzero((splits == query_split) & out.complete(width))
        if not len(memory) or not len(queries):
            continue
        reference = Reference.of(gains[memory], types=types[memory])
        row = {
            'memory': memory_split,
            'queries': query_split,
            'records': int(len(memory)),
            'scored': int(len(queries)),
            'default': float(regrets(scores, queries, np.zeros(len(queries), int)).mean()),
            'best fixed': float(regrets(scores, queries, np.full(len(queries), reference.best)).mean()),
        }
        distances = 1.0 - features[queries] @ features[memory].T
        for name, rule in rules.items():
            chosen = []
            for d in distances:
                order = np.argsort(d, kind='stable')
                chosen.append(
                    decide(gains[memory[order]], np.maximum(d[order], 0.0), rule, reference, types[memory[order]])[0]
                )
            row[name] = float(regrets(scores, queries, np.array(chosen, int)).mean())
        rows.append(row)
    return rows


def _summary(scores: np.ndarray, rows: np.ndarray, chosen: np.ndarray, oracle: np.ndarray) -> dict:
    picked = scores[rows, chosen]
    return {
        'regret': float((oracle - picked).mean()),
        'score': float(picked.mean()),
        'default_share': float((chosen == 0).mean()),
    }


def _per_value(table: list[dict], key: str) -> dict:
    """The best mean regret with ``key`` at each of its values (every other knob at its best)."""
    best: dict = {}
    for row in table:
        value = row[key]
        if value not in best or row['regret'] < best[value]:
            best[value] = row['regret']
    return {str(v): r for v, r in best.items()}


def _proven_choices(bank, out: Outcomes, queries: np.ndarray, width: int) -> np.ndarray:
    """The column of each query's own cluster's proven behavior (the default where none or not in the library)."""
    chosen = []
    for i in queries:
        info = bank.clusters.get(int(bank.labels[i]))
        col = out.column(info.proven) if info is not None and info.proven is not None else 0
        chosen.append(col if col is not None and col < width else 0)
    return np.array(chosen, int)


def format_table(result: dict) -> str:
    """The CV table as text (what `lilo memory crossval` prints)."""
    lines = [
        f'leave-one-scenario-out over {result["queries"]} learning records with complete outcome vectors '
        f'({result["records"]} records, {result["library"]} behaviors); best fixed: {result["best_fixed_behavior"]}',
        f'{"rule (mean over the left-out records)":58s} {"regret":>7s} {"score":>7s} {"default":>8s}',
    ]
    for name, row in result['baselines'].items():
        lines.append(f'{name:58s} {row["regret"]:7.2f} {row["score"]:7.2f} {row["default_share"]:8.2f}')
    best = result['best']
    params = EvidenceParams(**{k: best[k] for k in GRID})
    lines.append(
        f'{"evidence, best parameters (below)":58s} {best["regret"]:7.2f} {best["score"]:7.2f} {best["default_share"]:8.2f}'
    )
    lines.append(f'  features {best["features"]}; {params.label()}')
    lines.append('best mean regret with each knob at each value (the other knobs at their best):')
    for key, values in result['per_knob'].items():
        lines.append(f'  {key:10s} ' + ', '.join(f'{v}: {r:.2f}' for v, r in values.items()))
    lines.append(f'{"per type (mean regret)":40s} {"n":>3s} {"default":>8s} {"fixed":>8s} {"evidence":>8s}')
    for t, row in result['per_type'].items():
        lines.append(
            f'  {t:38s} {row["records"]:3d} {row["default"]:8.2f} {row["best fixed"]:8.2f} {row["evidence"]:8.2f}'
        )
    if result.get('transfer'):
        lines.append('leave one split kind out (the memory: one learning split, the queries: the other), mean regret:')
        for row in result['transfer']:
            rules = [k for k in row if k not in ('memory', 'queries', 'records', 'scored')]
            lines.append(
                f'  {row["memory"]} ({row["records"]}) -> {row["queries"]} ({row["scored"]}): '
                + '; '.join(f'{r} {row[r]:.2f}' for r in rules)
            )
    return '\n'.join(lines)
