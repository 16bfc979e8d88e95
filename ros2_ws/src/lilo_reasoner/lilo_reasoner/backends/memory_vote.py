"""The decision without a language model: the cluster's proven behavior, or the neighbours' weighted vote.

It is the fallback of every LLM backend and the "without LLM" ablation. ``cluster_first``: the query's
cluster's proven behavior when there is one, else the vote; ``neighbours``: always the vote. The vote gives
each neighbour the weight ``1 - distance`` (cosine similarity, floored at a small positive value) for the
behavior that scored best on it, counted only where that behavior beat the default there; the default wins
when nobody voted. Ties go to the earlier candidate, so the result is deterministic.
"""

from __future__ import annotations

from lilo_memory.retrieval import Retrieval
from lilo_reasoner.candidates import Candidate, candidate_for

_MIN_WEIGHT = 1e-3


def memory_vote(retrieval: Retrieval, candidates: tuple[Candidate, ...], rule: str) -> tuple[Candidate, str]:
    """(chosen candidate, rationale); ``candidates[0]`` is the default preset."""
    if rule == 'cluster_first' and retrieval.proven_behavior is not None:
        proven = candidate_for(candidates, retrieval.proven_behavior)
        if proven is not None:
            return proven, (
                f'memory: cluster {retrieval.cluster_id} proved {proven.behavior.name} '
                f'({retrieval.proven_gain:+.1f} points over default)'
            )
    weights = {c.id: 0.0 for c in candidates}
    for n in retrieval.neighbours:
        c = candidate_for(candidates, n.best_behavior)
        if c is not None and n.best_score > n.default_score:
            weights[c.id] += max(1.0 - n.distance, _MIN_WEIGHT)
    best = max(candidates, key=lambda c: (weights[c.id], -candidates.index(c)))
    if weights[best.id] <= 0.0:
        return candidates[0], 'memory: no similar scene improved on the default'
    voters = sum(1 for n in retrieval.neighbours if n.best_behavior.value_hash == best.behavior.value_hash)
    return best, f'memory: {voters} of {len(retrieval.neighbours)} similar scenes won with {best.behavior.name}'
