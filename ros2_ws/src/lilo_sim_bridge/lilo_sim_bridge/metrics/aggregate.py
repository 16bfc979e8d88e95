"""CLS-NR scenario score and the weighted-average aggregation (``weighted_average_metric_aggregator.py``).

Scenario score = Π(multiplier metrics) × Σ wᵢ·sᵢ / Σ wᵢ over the other metrics whose score is not None.
Weights come from ``metric_weights`` with a ``default`` entry (a weight of 0 or a missing one falls back to
``default``, as the devkit's ``_get_metric_weight`` does). Per type: the mean scenario score; final: the
scenario-count-weighted mean of the type scores, i.e. the plain mean over scenarios. The devkit reports
[0, 1]; LiloDriver reports ×100 like the papers.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping

import numpy as np

CLS_NR_MULTIPLIERS = (
    'no_ego_at_fault_collisions',
    'drivable_area_compliance',
    'ego_is_making_progress',
    'driving_direction_compliance',
)
CLS_NR_WEIGHTS = {
    'default': 1.0,
    'ego_progress_along_expert_route': 5.0,
    'time_to_collision_within_bound': 5.0,
    'speed_limit_compliance': 4.0,
    'ego_is_comfortable': 2.0,
}


def metric_weight(name: str, weights: Mapping[str, float]) -> float:
    return weights.get(name) or weights.get('default', 1.0)


def scenario_score(
    scores: Mapping[str, float | None],
    weights: Mapping[str, float] = CLS_NR_WEIGHTS,
    multipliers: Iterable[str] = CLS_NR_MULTIPLIERS,
) -> float:
    """Score [0, 1] of one scenario from its metric scores (None = unscored, left out)."""
    multipliers = set(multipliers)
    factor = 1.0
    num = den = 0.0
    for name, value in scores.items():
        if value is None:
            continue
        if name in multipliers:
            factor *= float(value)
        else:
            w = metric_weight(name, weights)
            num += w * float(value)
            den += w
    if den == 0.0:
        raise ValueError(f'no weighted metric among {sorted(scores)}')
    return factor * num / den


def aggregate(rows: Iterable[tuple[str, float]]) -> dict:
    """(scenario_type, scenario score [0, 1]) rows -> per-type means and the final score, both [0, 1]."""
    by_type: dict[str, list[float]] = defaultdict(list)
    for scenario_type, score in rows:
        by_type[scenario_type].append(float(score))
    per_type = {t: float(np.mean(v)) for t, v in sorted(by_type.items())}
    total = sum(len(v) for v in by_type.values())
    final = sum(per_type[t] * len(v) for t, v in by_type.items()) / total if total else float('nan')
    return {
        'per_type': per_type,
        'per_type_count': {t: len(v) for t, v in sorted(by_type.items())},
        'final_score': float(final),
        'num_scenarios': total,
    }
