"""The evidence estimator: every behavior's gain over the default near a query, from all the neighbours' outcomes.

The paper's rule lets each cluster prove one behavior, and a neighbour that won with its own search winner
votes for it; a winner on one scene rarely carries over. Here every record's outcome vector (its CLS-NR
under each behavior of the library, :mod:`lilo_memory.outcomes`) is evidence for every behavior at once.
For a query, the ``k`` nearest records (``k = 0``: all of them) give, per behavior ``j``:

    w_i = exp(-d_i / scale)                  (scale 0: every neighbour weighs 1)
    observed_j = sum_i w_i g_ij / W_j,        g_ij = score_i(j) - score_i(default), W_j = sum_i w_i
    estimate_j = (W_j observed_j + shrinkage * prior_j) / (W_j + shrinkage)

where the sums run over the neighbours that scored both ``j`` and the default (``support`` counts them),
and ``prior_j`` is 0 (``prior = 'default'``: an unproven behavior is the default) or the memory-wide mean
gain of ``j`` (``prior = 'memory'``).

The rule starts from an **anchor**: the memory's best fixed behavior (the best mean gain among the behaviors
every record has scored) under the memory prior, the default under the default prior. A memory settles its
anchor each time its outcome vectors are filled, under a forgetting guard (:func:`settle_anchor`): a new
best fixed behavior must not cost the records the memory held before more than ``anchor_tolerance`` points.
A behavior replaces the anchor only where its advantage is clear:

    lower_j = (estimate_j - estimate_anchor) - z * sigma_j / sqrt(n_j + shrinkage)

must exceed ``min_gain``, where ``sigma_j`` is the spread over the whole memory of ``j``'s score minus the
anchor's (how much ``j``'s advantage depends on the scene) and ``n_j`` the neighbours' effective number
(``W_j^2 / sum w^2``). The default is the second reference and is not discounted: its lower bound is its
lead itself. The largest ``lower_j`` wins; ties go to the earlier behavior of the library (the default
first). Why a lower bound: with a library of 28 behaviors and a handful of neighbours, the largest of 28
noisy estimates is biased upwards (the winner's curse); requiring the lead to stand ``z`` standard errors
clear of the anchor keeps a lucky behavior from replacing one that is good everywhere, and ``z = 0``,
``min_gain = 0`` is the plain argmax. Why not the default: the default fails whole scenario types of the
long tail, so its score minus the anchor's spreads widely over the memory, and a discount by that spread
would never let it back where the neighbours show it best (half the learning scenes); those failures follow
the scene type, which the neighbours share, so the neighbours' own estimate is the evidence that counts.
Leave-one-scenario-out on 112 learning records: 4.64 regret with the default undiscounted, 5.21 with it
discounted, 8.62 for the best fixed behavior (docs/memory.md).

**The anchor of the query's type** (``vote > 0``, memory prior only). Every record keeps its scenario type
(nuPlan's scenario tag of its log). The ``vote`` nearest records elect the query's type (the most of them;
a tie goes to the type met first, nearest first), and the anchor is that type's best fixed behavior: the
best mean gain over the memory's records of that type, among the behaviors all of them scored, where the
memory holds at least ``vote`` records of it (fewer are no type-level evidence: one record's best behavior is
its own argmax; the memory's anchor stands). The query's own type is never read, so a vehicle without
scenario tags decides the same way. Why: a scene's best
behavior follows its type more than its nearest few records (leave-one-scenario-out on the 560 learning
records of ``main --seed 2612``: regret 6.15 with the memory-wide anchor, 4.83 with the voted type's, every
other knob unchanged; docs/memory.md), and a phase of new records moves only its own types' anchors, so it
cannot drag the others (the lifelong protocol's forgetting). ``sigma_j`` stays the spread of ``j``'s score
minus the memory's best fixed behavior's, how much ``j``'s advantage depends on the scene (against the type
anchor's instead, the same cross-validation gives 5.25 rather than 4.83).

With ``k = 0``, ``vote = 0`` and equal weights every estimate is its memory-wide mean gain, so the rule
chooses the best fixed behavior of the memory; with fewer neighbours it adapts to the query's neighbourhood. The parameters
are chosen by leave-one-scenario-out cross-validation on the learning splits (:mod:`lilo_memory.crossval`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lilo_common.errors import ConfigError

PRIORS = ('default', 'memory')


@dataclass(frozen=True)
class EvidenceParams:
    """The estimator's knobs (module doc); the memory's own come from its :class:`MemoryConfig`."""

    k: int = 0
    scale: float = 0.0
    shrinkage: float = 0.0
    prior: str = 'default'
    min_gain: float = 0.0
    z: float = 0.0
    vote: int = 0  # nearest records electing the query's type, whose best fixed behavior anchors (0: the memory's)

    def __post_init__(self) -> None:
        if self.prior not in PRIORS:
            raise ConfigError(f'evidence prior must be one of {", ".join(PRIORS)}, got {self.prior!r}')
        if self.k < 0 or self.scale < 0 or self.shrinkage < 0 or self.z < 0 or self.vote < 0:
            raise ConfigError(f'evidence k, scale, shrinkage, z and vote must be >= 0, got {self}')

    @classmethod
    def of(cls, cfg) -> EvidenceParams:
        """The parameters of a :class:`~lilo_memory.config.MemoryConfig`."""
        return cls(
            cfg.evidence_k,
            cfg.evidence_scale,
            cfg.evidence_shrinkage,
            cfg.evidence_prior,
            cfg.evidence_min_gain,
            cfg.evidence_z,
            cfg.evidence_vote,
        )

    def label(self) -> str:
        k = 'all' if self.k == 0 else str(self.k)
        return (
            f'k {k}, scale {self.scale:g}, shrinkage {self.shrinkage:g}, prior {self.prior}, '
            f'min gain {self.min_gain:g}, z {self.z:g}, anchor '
            + (f'the type of the {self.vote} nearest' if self.vote and self.prior == 'memory' else self.prior)
        )


def memory_prior(gains: np.ndarray) -> np.ndarray:
    """Each behavior's mean gain over the records that scored it (0 where none did)."""
    valid = np.isfinite(gains)
    count = valid.sum(axis=0)
    total = np.where(valid, gains, 0.0).sum(axis=0)
    return np.divide(total, count, out=np.zeros(gains.shape[1]), where=count > 0)


@dataclass(frozen=True)
class Reference:
    """What the rule needs from the whole memory besides the neighbours: the prior gains, the best fixed
    behavior's column, each scenario type's best fixed column (``type_best``) and, per behavior, the spread
    over the records of its score minus the best fixed behavior's and minus the default's (``sigma_j`` under
    the memory prior, whichever anchor it is, and under the default prior)."""

    prior: np.ndarray
    best: int
    spread_best: np.ndarray
    spread_default: np.ndarray
    type_best: dict[str, int] = field(default_factory=dict)
    type_records: dict[str, int] = field(default_factory=dict)  # how many records each type's anchor rests on

    @classmethod
    def of(cls, gains: np.ndarray, anchor: int | None = None, types=None) -> Reference:
        """From the memory's gains (rows: records, NaN: not scored). ``anchor``: the column the memory settled on
        (:func:`settle_anchor`), else the best fixed behavior (:func:`best_fixed`); ``types``: each row's
        scenario type (for the type anchors)."""
        gains = np.asarray(gains, float)
        best = best_fixed(gains) if anchor is None else int(anchor)
        type_best, type_records = {}, {}
        if types is not None:
            types = np.asarray(types, object)
            for t in sorted(set(types.tolist())):
                rows = types == t
                type_best[str(t)], type_records[str(t)] = best_fixed(gains[rows]), int(rows.sum())
        spreads = (_spread(gains - gains[:, best : best + 1]), _spread(gains))
        return cls(memory_prior(gains), best, *spreads, type_best, type_records)

    def anchor(self, params: EvidenceParams, neighbour_types=None) -> int:
        """The rule's anchor: under the memory prior the voted type's best fixed behavior (``params.vote`` and
        the neighbours' types, nearest first, given) where the memory holds at least ``params.vote`` records of
        that type, else the memory's best fixed behavior; the default under the default prior."""
        if params.prior != 'memory':
            return 0
        if params.vote and neighbour_types is not None and len(neighbour_types):
            voted = vote_type(neighbour_types[: params.vote])
            if self.type_records.get(voted, 0) >= params.vote:
                return self.type_best[voted]
        return self.best

    def spread(self, params: EvidenceParams) -> np.ndarray:
        return self.spread_best if params.prior == 'memory' else self.spread_default


def vote_type(types) -> str:
    """The type most of ``types`` (nearest first) hold; a tie goes to the one met first."""
    return Counter(map(str, types)).most_common(1)[0][0]  # a stable sort: equal counts keep the order met


def best_fixed(gains: np.ndarray) -> int:
    """The column of the best mean gain among the behaviors that every record with a default drive has scored
    (whatever grid the memory was filled with: ``lilo memory outcomes --top all --grid G`` completes G's
    library); the default where no other behavior is complete."""
    driven = gains[np.isfinite(gains[:, 0])]
    if not len(driven):
        return 0
    complete = np.isfinite(driven).all(axis=0)
    means = np.where(complete, np.where(complete, driven, 0.0).mean(axis=0), -np.inf)
    return int(np.argmax(means))  # the first of equal means: the default before the others


def settle_anchor(
    gains: np.ndarray, incumbent: int | None, old_rows: int, tolerance: float, types=None
) -> tuple[int, float]:
    """``(anchor, loss)``: the forgetting guard on the anchor. The best fixed behavior of all the records replaces
    the ``incumbent`` (the anchor settled when the memory held its first ``old_rows`` records) only if it costs
    the older records of the *other* types (``types``: each row's scenario type; types none of the newer rows
    has) at most ``tolerance`` CLS-NR points on average against the incumbent; ``loss`` is that cost (0 when
    nothing is compared: no other type, or no types given and no older record).

    Why: the anchor decides every query that no challenger's evidence clears, so a phase of new records that
    moves the memory-wide best fixed behavior would move the decisions of scene types the phase never touched
    (on the seed-1224 learning records, adding traversing_pickup_dropoff moved it from ``default-17`` to
    ``default-12``, 1.65 points worse on the 52 records before: 35 of 42 test14-hard decisions changed, Common
    -1.2). It is the evolve's guard on a cluster's proven behavior (:mod:`lilo_memory.evolve`) applied to the
    memory's anchor; the new records still count through the neighbours' evidence. Why only other types: the
    guard keeps a phase from dragging the types it did not bring (issue 23); new records of the same types are
    more of the same evidence, and a guard over them would refuse what the memory learns from harder scenes of
    known types (`main`'s second step, train then learn14-hard: 14 types in both)."""
    candidate = best_fixed(gains)
    if incumbent is None or candidate == incumbent or old_rows <= 0:
        return candidate, 0.0
    old = gains[:old_rows]
    if types is not None:
        types = np.asarray(types, object)
        old = old[~np.isin(types[:old_rows], types[old_rows:])]
    both = np.isfinite(old[:, candidate]) & np.isfinite(old[:, incumbent])
    if not both.any():
        return candidate, 0.0
    loss = float(np.mean(old[both, incumbent] - old[both, candidate]))
    return (incumbent if loss > tolerance else candidate), loss


def _spread(relative: np.ndarray) -> np.ndarray:
    """Each column's sample standard deviation over its finite entries (0 with fewer than two)."""
    valid = np.isfinite(relative)
    count = valid.sum(axis=0)
    square = np.where(valid, (relative - memory_prior(relative)) ** 2, 0.0).sum(axis=0)
    return np.sqrt(np.divide(square, count - 1, out=np.zeros(relative.shape[1]), where=count > 1))


def estimate(
    gains: np.ndarray, distances: np.ndarray, params: EvidenceParams, prior: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(estimate, observed, support)`` per behavior from the neighbours' gains (rows: neighbours nearest
    first, columns: behaviors, NaN: not scored) and their cosine distances; only the first ``params.k`` rows
    count (0: all). ``prior``: the memory-wide mean gains (``params.prior == 'memory'``)."""
    est, observed, support, _ = _weighed(gains, distances, params, prior)
    return est, observed, support


def _weighed(gains, distances, params, prior):
    gains = np.asarray(gains, float)
    distances = np.asarray(distances, float)
    if params.k:
        gains, distances = gains[: params.k], distances[: params.k]
    width = gains.shape[1]
    weights = np.exp(-np.maximum(distances, 0.0) / params.scale) if params.scale > 0 else np.ones(len(distances))
    valid = np.isfinite(gains)
    w = weights[:, None] * valid
    total_w = w.sum(axis=0)
    weighted = (w * np.where(valid, gains, 0.0)).sum(axis=0)
    observed = np.divide(weighted, total_w, out=np.full(width, np.nan), where=total_w > 0)
    if params.prior == 'memory':
        if prior is None:
            raise ConfigError('evidence prior "memory" needs the memory-wide mean gains')
        prior = np.asarray(prior, float)
    else:
        prior = np.zeros(width)
    denominator = total_w + params.shrinkage
    est = np.divide(weighted + params.shrinkage * prior, denominator, out=prior.copy(), where=denominator > 0)
    est[0] = 0.0  # the default against itself
    square_w = (w**2).sum(axis=0)
    effective = np.divide(total_w**2, square_w, out=np.zeros(width), where=square_w > 0)
    return est, observed, valid.sum(axis=0), effective


def decide(
    gains: np.ndarray, distances: np.ndarray, params: EvidenceParams, reference: Reference, types=None
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """``(chosen column, estimate, observed, support)`` for one query (module doc): the anchor unless another
    behavior's lower bound clears ``min_gain``. The anchor (:meth:`Reference.anchor`) is the best fixed
    behavior of the type the ``params.vote`` nearest of the neighbours' ``types`` elect, or of the memory,
    under the memory prior; the default under the default prior."""
    est, observed, support, effective = _weighed(gains, distances, params, reference.prior)
    chosen = choose(est, params, reference.anchor(params, types), reference.spread(params), effective)
    return chosen, est, observed, support


def choose(
    est: np.ndarray,
    params: EvidenceParams,
    anchor: int = 0,
    spread: np.ndarray | None = None,
    effective: np.ndarray | None = None,
) -> int:
    """The chosen column: the behavior whose lower bound over the ``anchor`` is largest where it exceeds
    ``min_gain``, else the anchor; ties go to the earlier column. Without ``spread`` (or ``z = 0``) the lower
    bound is the estimate's lead itself."""
    lead = est - est[anchor]
    if params.z > 0 and spread is not None and effective is not None:
        lead = lead - params.z * spread / np.sqrt(effective + params.shrinkage + 1e-12)
        lead[0] = est[0] - est[anchor]  # the default is the other reference: its lead is not discounted
    lead[anchor] = 0.0
    best = int(np.argmax(lead))  # argmax returns the first of equal maxima
    return best if best != anchor and lead[best] > params.min_gain else anchor
