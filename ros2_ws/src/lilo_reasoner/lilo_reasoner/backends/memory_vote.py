"""The decision without a language model: the evidence rule, the cluster's proven behavior, or the neighbours' vote.

It is the fallback of every LLM backend and the "without LLM" ablation. ``evidence``: the evidence rule's choice, which the memory puts first
in the retrieval (lilo_memory.evidence: the memory's best fixed behavior unless another one's lead near the
query is clear); a retrieval without estimates (a memory without outcome vectors) falls to
``cluster_first``: the query's cluster's proven behavior when there is one (the paper's rule), else the vote;
``neighbours``: always the vote. Each neighbour votes
with the weight ``1 - distance`` (cosine similarity, floored at a small positive value): for the behavior that
scored best on it where that behavior beat the default there by the memory's margin
(:meth:`Neighbour.improved`), else for the default. A neighbour the default drove as well as anything tried is
evidence for the default; without that vote a single scene's search luck (a fraction of a point) would move
every similar scene off it. Neighbours never simulated with the default abstain; the default wins when nobody
voted. Ties go to the earlier candidate, so the result is deterministic.
"""

from __future__ import annotations

import math

from lilo_memory.retrieval import Retrieval
from lilo_reasoner.candidates import Candidate, candidate_for, neighbour_winner

_MIN_WEIGHT = 1e-3


def memory_vote(retrieval: Retrieval, candidates: tuple[Candidate, ...], rule: str) -> tuple[Candidate, str]:
    """(chosen candidate, rationale); ``candidates[0]`` is the default preset."""
    if rule == 'evidence' and retrieval.evidence:
        top = retrieval.evidence[0]  # the memory's evidence rule put its choice first
        chosen = candidate_for(candidates, top.behavior)
        if chosen is candidates[0]:
            return chosen, f'memory: nothing clearly beats the default in {top.support} similar scenes'
        if chosen is not None:
            return chosen, (
                f'memory: {chosen.behavior.name} estimated {top.gain:+.1f} points over the default '
                f'in {top.support} similar scenes'
            )
    if rule in ('cluster_first', 'evidence') and retrieval.proven_behavior is not None:
        proven = candidate_for(candidates, retrieval.proven_behavior)
        if proven is not None:
            return proven, (
                f'memory: cluster {retrieval.cluster_id} proved {proven.behavior.name} '
                f'({retrieval.proven_gain:+.1f} points over default)'
            )
    weights = {c.id: 0.0 for c in candidates}
    votes = {c.id: 0 for c in candidates}
    for n in retrieval.neighbours:
        if math.isnan(n.default_score):
            continue
        c, _ = neighbour_winner(n, candidates, retrieval.margin)
        if c is not None:
            weights[c.id] += max(1.0 - n.distance, _MIN_WEIGHT)
            votes[c.id] += 1
    best = max(candidates, key=lambda c: (weights[c.id], -candidates.index(c)))
    if best is candidates[0]:
        return best, f'memory: {votes[best.id]} of {len(retrieval.neighbours)} similar scenes did best with the default'
    return best, f'memory: {votes[best.id]} of {len(retrieval.neighbours)} similar scenes won with {best.behavior.name}'


def evidence_is_clear(retrieval: Retrieval, margin: float) -> bool:
    """Whether the rule's choice (listed first) and the best other estimate are more than ``margin`` points
    apart, either way (or only one behavior is estimated): there the evidence rule decides without the model
    under ``llm_role: ambiguous``. Either way, because the rule can keep its anchor below a challenger's point
    estimate when the challenger's lead does not stand clear of its spread: that is the rule's verdict on
    noise, not a close call, and a model handed it would take the higher number (lilo reasoner crossval)."""
    e = retrieval.evidence
    return bool(e) and (len(e) < 2 or abs(e[0].gain - e[1].gain) > margin)
