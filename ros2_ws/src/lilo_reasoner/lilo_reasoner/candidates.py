"""The behaviors the reasoner may choose: the presets plus the retrieved clusters' proven behaviors.

The model never invents numbers: it picks one candidate id (one capital letter, a single token in both
packaged models' vocabularies) and the id maps back to a validated :class:`BehaviorParameters`. The presets
come first with fixed letters (``presets.yaml`` order), so they and their descriptions belong to the static
prompt prefix that is evaluated once; proven behaviors with new values follow (the query's cluster first, then
the neighbours' clusters, nearest first). Candidates with the same values (``value_hash``) are one candidate,
so the same retrieval always gives the same list, prompt and grammar.
"""

from __future__ import annotations

import string
from dataclasses import dataclass, replace

from lilo_common.errors import ConfigError
from lilo_memory.retrieval import Neighbour, Retrieval
from lilo_planner.behavior import BehaviorParameters, load_presets

IDS = string.ascii_uppercase


@dataclass(frozen=True)
class Candidate:
    """One choosable behavior; ``proven`` names the query's cluster where it is the cluster's proven one."""

    id: str
    behavior: BehaviorParameters
    preset: bool
    proven: str = ''
    gain: float | None = None  # proven CLS-NR gain over the default (points)
    estimate: float | None = None  # the evidence's estimated gain over the default near the query (points)
    support: int = 0  # neighbours that measured it (with the estimate)


def preset_candidates(presets: dict[str, BehaviorParameters] | None = None) -> tuple[Candidate, ...]:
    """The presets with their fixed ids (A = the first preset of presets.yaml, the default)."""
    presets = load_presets() if presets is None else presets
    if len(presets) > len(IDS):
        raise ConfigError(f'{len(presets)} presets: the reasoner has ids for at most {len(IDS)} candidates')
    return tuple(Candidate(IDS[i], b, True) for i, b in enumerate(presets.values()))


def build_candidates(
    retrieval: Retrieval,
    presets: dict[str, BehaviorParameters] | None = None,
    neighbours: int | None = None,
    evidence: int = 0,
) -> tuple[Candidate, ...]:
    """The presets (the one the query's cluster proved marked), then behaviors with new values: the cluster's
    proven one, then the neighbours' winners (nearest first), so every few-shot example's winner has an id.

    ``neighbours``: the winners of the nearest ``neighbours`` only. The model's candidates are those its prompt
    gives evidence for (the proven behavior and the examples' winners): a farther neighbour's winner would
    cost the decision about 20 prompt tokens for a behavior the prompt says nothing about. The result is a
    prefix of the full list (same ids), which the memory vote, counting every neighbour, uses.

    ``evidence`` > 0 (the evidence rule, where the retrieval carries estimates): instead of the neighbours'
    winners, the evidence rule's choice and the ``evidence`` best-estimated behaviors with a positive estimate, and every candidate carries
    its estimate and support."""
    out = list(preset_candidates(presets))
    extra: list[tuple[BehaviorParameters, str, float | None]] = []
    if retrieval.proven_behavior is not None:
        extra.append((retrieval.proven_behavior, f'cluster {retrieval.cluster_id}', retrieval.proven_gain))
    if evidence and retrieval.evidence:
        # the rule's choice (first) whatever its estimate, then the best-estimated with a positive one
        extra += [(e.behavior, '', None) for i, e in enumerate(retrieval.evidence[:evidence]) if i == 0 or e.gain > 0]
    else:
        extra += [
            (n.best_behavior, '', None) for n in retrieval.neighbours[:neighbours] if n.improved(retrieval.margin)
        ]
    for behavior, proven, gain in extra:
        i = next((i for i, c in enumerate(out) if c.behavior.value_hash == behavior.value_hash), None)
        if i is None:
            if len(out) == len(IDS):
                break  # the grammar's id space is full; the cluster's and the nearest winners are in already
            out.append(Candidate(IDS[len(out)], behavior, False, proven, gain))
        elif proven and not out[i].proven:
            out[i] = Candidate(out[i].id, out[i].behavior, out[i].preset, proven, gain)
    if evidence and retrieval.evidence:
        by_hash = {e.behavior.value_hash: e for e in retrieval.evidence}
        out = [
            replace(c, estimate=by_hash[h].gain, support=by_hash[h].support)
            if (h := c.behavior.value_hash) in by_hash
            else c
            for c in out
        ]
    return tuple(out)


def candidate_for(candidates: tuple[Candidate, ...], behavior: BehaviorParameters) -> Candidate | None:
    """The candidate with the same values as ``behavior`` (names may differ)."""
    return next((c for c in candidates if c.behavior.value_hash == behavior.value_hash), None)


def neighbour_winner(n: Neighbour, candidates: tuple[Candidate, ...], margin: float) -> tuple[Candidate | None, float]:
    """What one neighbour is evidence for, and by how many points: its best behavior's candidate where that beat
    the default there by the memory's ``margin`` (None when it has no id), else the default (``candidates[0]``)."""
    if not n.improved(margin):
        return candidates[0], 0.0
    return candidate_for(candidates, n.best_behavior), n.best_score - n.default_score


def by_id(candidates: tuple[Candidate, ...], cid: str) -> Candidate | None:
    return next((c for c in candidates if c.id == cid), None)
