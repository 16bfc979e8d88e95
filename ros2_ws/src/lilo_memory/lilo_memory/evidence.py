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
gain of ``j`` (``prior = 'memory'``). The rule chooses the behavior with the largest estimate if it exceeds
``min_gain``, else the default; ties go to the earlier behavior of the library (the default first).

With ``k = 0``, equal weights and either prior, the estimate of every behavior is its memory-wide mean gain
(shrunk by a common factor towards 0 under the default prior), so the rule chooses the best fixed behavior
of the memory; with fewer neighbours it adapts to the query's neighbourhood, and the shrinkage keeps a
behavior that only a few neighbours scored from winning on luck. The parameters are chosen by
leave-one-scenario-out cross-validation on the learning splits (:mod:`lilo_memory.crossval`).
"""

from __future__ import annotations

from dataclasses import dataclass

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

    def __post_init__(self) -> None:
        if self.prior not in PRIORS:
            raise ConfigError(f'evidence prior must be one of {", ".join(PRIORS)}, got {self.prior!r}')
        if self.k < 0 or self.scale < 0 or self.shrinkage < 0:
            raise ConfigError(f'evidence k, scale and shrinkage must be >= 0, got {self}')

    @classmethod
    def of(cls, cfg) -> EvidenceParams:
        """The parameters of a :class:`~lilo_memory.config.MemoryConfig`."""
        return cls(
            cfg.evidence_k, cfg.evidence_scale, cfg.evidence_shrinkage, cfg.evidence_prior, cfg.evidence_min_gain
        )

    def label(self) -> str:
        k = 'all' if self.k == 0 else str(self.k)
        return (
            f'k {k}, scale {self.scale:g}, shrinkage {self.shrinkage:g}, prior {self.prior}, min gain {self.min_gain:g}'
        )


def memory_prior(gains: np.ndarray) -> np.ndarray:
    """Each behavior's mean gain over the records that scored it (0 where none did)."""
    valid = np.isfinite(gains)
    count = valid.sum(axis=0)
    total = np.where(valid, gains, 0.0).sum(axis=0)
    return np.divide(total, count, out=np.zeros(gains.shape[1]), where=count > 0)


def estimate(
    gains: np.ndarray, distances: np.ndarray, params: EvidenceParams, prior: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(estimate, observed, support)`` per behavior from the neighbours' gains (rows: neighbours nearest
    first, columns: behaviors, NaN: not scored) and their cosine distances; only the first ``params.k`` rows
    count (0: all). ``prior``: the memory-wide mean gains (``params.prior == 'memory'``)."""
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
    return est, observed, valid.sum(axis=0)


def choose(est: np.ndarray, params: EvidenceParams) -> int:
    """The chosen behavior's column: the largest estimate above ``min_gain``, else the default (column 0);
    ties go to the earlier column."""
    best = int(np.argmax(est))  # argmax returns the first of equal maxima
    return best if best != 0 and est[best] > params.min_gain else 0
