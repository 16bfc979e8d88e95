"""Memory settings: one frozen :class:`MemoryConfig`, stored inside each memory so that a memory always
clusters and validates with the settings it was built with (``lilo memory init --config FILE`` sets them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lilo_common.config import Config, setting
from lilo_memory.retrieval import IMPROVEMENT_MARGIN


@dataclass(frozen=True)
class MemoryConfig(Config):
    SOURCE: ClassVar[str] = 'memory config'

    k: int = setting(8, low=1, high=256, doc='neighbours per look-up')
    embed_iteration: int = setting(0, low=0, high=150, doc='scenario iteration whose scene is embedded')
    eps: float | None = setting(
        None, low=0.0, high=2.0, low_open=True, doc='DBSCAN radius (cosine distance); None: the k-distance knee'
    )
    min_samples: int | None = setting(
        None, low=2, high=100, doc='DBSCAN core-point neighbourhood (itself included); None: 2 x log(n) rule'
    )
    eps_quantile: float = setting(
        0.9, low=0.5, high=1.0, doc='knee rule fallback: this quantile of the k-distances when no knee is found'
    )
    index: str = setting('auto', choices=('auto', 'exact', 'hnsw'), doc='vector index; auto: exact up to hnsw_from')
    hnsw_from: int = setting(10_000, low=1, high=100_000_000, doc='records from which auto builds an HNSW index')
    hnsw_m: int = setting(32, low=4, high=128, doc='HNSW graph degree')
    hnsw_ef_search: int = setting(64, low=8, high=4096, doc='HNSW search beam')
    validation_fraction: float = setting(
        0.4, low=0.1, high=0.9, doc='share of a cluster held out to validate its proven behavior'
    )
    min_validation: int = setting(2, low=1, high=1000, doc='fewest validation members; smaller clusters keep default')
    margin: float = setting(
        IMPROVEMENT_MARGIN,
        low=0.0,
        high=100.0,
        doc='CLS-NR points the proven behavior must beat the default by on validation',
    )
    halving_start: int = setting(2, low=1, high=1000, doc='successive halving: scenarios in the first rung')
    halving_keep: float = setting(0.5, low=0.1, high=0.9, high_open=False, doc='successive halving: share kept')
    synchronous: str = setting(
        'NORMAL', choices=('NORMAL', 'FULL'), doc='SQLite fsync level: NORMAL survives kill -9, FULL power loss too'
    )
    seed: int = setting(0, low=0, high=2**31 - 1, doc='tuning/validation split and halving order')
    # the evidence estimator (lilo_memory.evidence); defaults chosen by `lilo memory crossval` on learning splits
    # (docs/memory.md: the encoder's embedding, the 32 nearest weighed by exp(-d / 0.1), no shrinkage, anchored at the
    # memory's best fixed behavior, a challenger's lead two standard errors clear)
    evidence_k: int = setting(32, low=0, high=100_000, doc='nearest records whose outcomes are weighed; 0: all')
    evidence_scale: float = setting(
        0.1, low=0.0, high=2.0, doc='distance scale of the weights exp(-d/scale); 0: equal weights'
    )
    evidence_shrinkage: float = setting(0.0, low=0.0, high=1000.0, doc='pseudo-records at the prior gain')
    evidence_prior: str = setting('memory', choices=('default', 'memory'), doc='gain an unscored behavior gets')
    evidence_min_gain: float = setting(
        0.0, low=0.0, high=100.0, doc='lead over the anchor (best fixed, or the default) a behavior needs to replace it'
    )
    evidence_z: float = setting(
        2.0, low=0.0, high=10.0, doc="standard errors the lead must stand clear by (the winner's-curse guard)"
    )
    evidence_vote: int = setting(
        5,
        low=0,
        high=1000,
        doc="nearest records electing the query's scenario type, whose best fixed behavior anchors; 0: the memory's",
    )
    anchor_tolerance: float = setting(
        0.5,
        low=0.0,
        high=100.0,
        doc='mean CLS-NR points a new anchor may cost the older records of other types (forgetting guard)',
    )
