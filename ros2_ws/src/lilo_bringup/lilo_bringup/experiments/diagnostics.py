"""Where the chain loses points, measured from the decisions recorded in the scenario results.

Per decision: did the query fall in a cluster (a retrieval miss otherwise), were its nearest neighbours of
the scenario's own type (the type is read here, for the report, never by retrieval), did the cluster have a
proven behavior, and did the reasoner choose it (or fall back). Per scenario: the score against the
default behavior's score on the same scenario (PDM-Closed's evaluation), when the caller has it: the mean
gain and how many scenarios got better or worse.
"""

from __future__ import annotations

import numpy as np


def decision_stats(results: list[dict], default_scores: dict[str, float] | None = None) -> dict:
    decisions = [(r, d) for r in results if r['status'] == 'ok' for d in r.get('decisions', [])]
    n = len(decisions)
    if not n:
        return {'decisions': 0, 'summary': 'no decision recorded'}
    in_cluster = sum(d['cluster_id'] >= 0 for _, d in decisions)
    proven = [(r, d) for r, d in decisions if d['proven_behavior']]
    followed = sum(d['behavior'] == d['proven_behavior'] for _, d in proven)
    fallback = sum(bool(d.get('fallback_reason')) for _, d in decisions)
    same_type = [
        np.mean([nb['scenario_type'] == r['scenario_type'] for nb in d['neighbours']])
        for r, d in decisions
        if d['neighbours']
    ]
    non_default = sum(not d['behavior'].startswith('default@') for _, d in decisions)
    latency = [sum(d['latency_ms'].values()) for _, d in decisions]
    out = {
        'decisions': n,
        'in_cluster': in_cluster / n,
        'with_proven_behavior': len(proven) / n,
        'followed_proven': followed / len(proven) if proven else None,
        'fallback': fallback / n,
        'neighbour_type_accuracy': float(np.mean(same_type)) if same_type else None,
        'non_default_choice': non_default / n,
        'decision_ms_median': float(np.median(latency)),
    }
    gains = np.asarray(
        [100.0 * (r['score'] - default_scores[r['token']]) for r in results if r['token'] in (default_scores or {})]
    )
    if len(gains):
        out['mean_gain_vs_default'] = float(gains.mean())
        out['better_than_default'] = int((gains > 0).sum())
        out['worse_than_default'] = int((gains < 0).sum())
    acc = out['neighbour_type_accuracy']
    out['summary'] = (
        f'{n} decisions; {100 * out["in_cluster"]:.0f}% in a cluster, '
        f'{100 * out["with_proven_behavior"]:.0f}% with a proven behavior'
        + (f' ({100 * out["followed_proven"]:.0f}% followed)' if proven else '')
        + f', {100 * out["non_default_choice"]:.0f}% not the default, {100 * out["fallback"]:.0f}% fallbacks; '
        + (f'neighbours of the same type {100 * acc:.0f}%' if acc is not None else 'no neighbours')
        + f'; median {out["decision_ms_median"]:.0f} ms a decision'
        + (
            f'; against the default behavior on the same scenarios {out["mean_gain_vs_default"]:+.2f} points '
            f'({out["better_than_default"]} better, {out["worse_than_default"]} worse of {len(gains)})'
            if len(gains)
            else ''
        )
    )
    return out
