"""Outcome vectors: every record's CLS-NR under each behavior of the shared library, and their targeted filling.

The memory pays for many (scenario, behavior) simulations and caches every one in ``results``; an outcome
vector is a record's row of that cache over the library (:func:`lilo_memory.library.behavior_library`, the
grid then the presets), plus any other behavior the memory simulated (a grid file of an earlier evolve).
Where a pair was never simulated the entry is NaN: the evidence estimator (:mod:`lilo_memory.evidence`)
weighs what was measured and counts it as support.

:func:`fill_outcomes` (``lilo memory outcomes``) simulates what is missing through the memory's
:class:`~lilo_memory.evolve.CachedSimulator`, so it is resumable (every result is durable as it arrives) and
never simulates a pair twice: ``top = None`` the whole library on every record, ``top = N`` the default and
the N behaviors that the record's neighbours' evidence rates highest (the behaviors that can change its
decision), which costs N + 1 simulations a record instead of the library's size.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from lilo_memory.evidence import EvidenceParams, Reference, best_fixed, estimate, settle_anchor
from lilo_memory.library import behavior_library
from lilo_planner.behavior import BehaviorParameters


@dataclass(frozen=True)
class Outcomes:
    """Rows: the memory's records (its row order); columns: behaviors, the default first."""

    tokens: tuple[str, ...]
    behaviors: tuple[BehaviorParameters, ...]
    scores: np.ndarray  # (records, behaviors) CLS-NR 0-100; NaN: not simulated
    anchor: int | None = None  # the column of the anchor the memory settled on (None: not settled yet)
    types: tuple[str, ...] | None = None  # each record's scenario type (the type anchors of the evidence rule)

    @cached_property
    def gains(self) -> np.ndarray:
        """Each score minus the record's default score (NaN where either is missing)."""
        return self.scores - self.scores[:, :1]

    @cached_property
    def reference(self) -> Reference:
        """The memory-wide prior gains, the anchor (the settled one, else the best fixed behavior among those
        every record scored), each type's best fixed behavior and the spreads (:class:`lilo_memory.evidence.Reference`)."""
        return Reference.of(self.gains, self.anchor, self.types)

    @property
    def prior(self) -> np.ndarray:
        """Each behavior's memory-wide mean gain (the ``memory`` prior; 0 where nobody scored it)."""
        return self.reference.prior

    def complete(self, columns: int | None = None) -> np.ndarray:
        """Rows whose vector holds every behavior (of the first ``columns``: the library's)."""
        return np.isfinite(self.scores[:, :columns]).all(axis=1)

    def column(self, behavior: BehaviorParameters) -> int | None:
        return next((j for j, b in enumerate(self.behaviors) if b.value_hash == behavior.value_hash), None)


@lru_cache(maxsize=4)
def _library(grid: str | None) -> tuple[BehaviorParameters, ...]:
    return behavior_library(grid)


def outcome_matrix(bank, library: tuple[BehaviorParameters, ...] | None = None) -> Outcomes:
    """The memory's outcome vectors over ``library`` (default: the default grid's library), then every other
    behavior the memory scored (by identity), with the column of its settled anchor."""
    scores, known = bank.record_scores()
    library = tuple(library) if library is not None else _library(None)
    seen = {b.value_hash for b in library}
    extra = sorted((b for h, b in known.items() if h not in seen), key=lambda b: b.identity)
    behaviors = (*library, *extra)
    matrix = np.full((len(bank.tokens), len(behaviors)), np.nan)
    col = {b.value_hash: j for j, b in enumerate(behaviors)}
    for i, token in enumerate(bank.tokens):
        for bhash, score in scores.get(token, {}).items():
            matrix[i, col[bhash]] = score
    anchor = col.get(bank.anchor['behavior']) if bank.anchor else None
    return Outcomes(tuple(bank.tokens), behaviors, matrix, anchor, tuple(bank.types))


def targets(
    outcomes: Outcomes, distances: np.ndarray, params: EvidenceParams, top: int | None, width: int
) -> list[int]:
    """The library columns (the first ``width``) to simulate for one record: all (``top`` None), else the default
    and the ``top`` that its neighbours' evidence rates highest (``distances`` to every record, inf for itself)."""
    if top is None:
        return list(range(width))
    others = np.flatnonzero(np.isfinite(distances))
    order = others[np.argsort(distances[others], kind='stable')]
    est, _, _ = estimate(outcomes.gains[order][:, :width], distances[order], params, outcomes.prior[:width])
    ranked = sorted(range(1, width), key=lambda j: (-est[j], j))
    return [0, *ranked[:top]]


def fill_outcomes(
    bank,
    data_dir,
    grid: str | None = None,
    top: int | None = None,
    workers: int = 1,
    cache_from: tuple[str, ...] = (),
    progress: bool = True,
) -> dict:
    """Simulate each record's missing library behaviors (module doc); returns counts and the cost per record.
    The memory's writer lock is held throughout (:mod:`lilo_memory.lock`)."""
    from lilo_memory.lock import writing

    with writing(bank, f'lilo memory outcomes --top {"all" if top is None else top}'):
        return _fill(bank, data_dir, _library(grid), top, workers, cache_from, progress)


def _fill(bank, data_dir, library, top, workers, cache_from, progress) -> dict:
    from lilo_memory.evolve import CachedSimulator

    sim = CachedSimulator(bank, str(data_dir), workers, cache_from=tuple(cache_from))
    rows = [i for i in range(len(bank)) if bank.refs[i][1]]  # records stored without a log cannot be driven
    vectors = bank.embeddings()
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(rows), desc='outcomes', unit='record', file=sys.stderr)
    params = EvidenceParams.of(bank.config)
    touched = 0
    outcomes = outcome_matrix(bank, library)
    for row in rows:
        if top is not None:  # the targets follow the evidence, which the last record's results changed
            outcomes = outcome_matrix(bank, library)
        distances = 1.0 - vectors @ vectors[row]
        distances[row] = np.inf
        columns = targets(outcomes, distances, params, top, len(library))
        missing = [outcomes.behaviors[j] for j in columns if np.isnan(outcomes.scores[row, j])]
        if missing:
            sim.scores(missing, [bank.tokens[row]])
            touched += 1
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    seconds = time.perf_counter() - t0
    final = outcome_matrix(bank, library)
    anchor = settle(bank, final)
    return {
        'anchor': anchor,
        'records': len(rows),
        'library': len(library),
        'top': top,
        'records_simulated': touched,
        'simulated': sim.stats.simulated,
        'cache_hits': sim.stats.cache_hits,
        'failed': sim.stats.failed,
        'seconds': round(seconds, 1),
        'simulations_per_record': round(sim.stats.simulated / touched, 2) if touched else 0.0,
        'seconds_per_record': round(seconds / touched, 2) if touched else 0.0,
        'complete_records': int(final.complete(len(library)).sum()),
        'coverage': float(np.isfinite(final.scores[:, : len(library)]).mean()) if len(bank) else 0.0,
    }


def settle(bank, outcomes: Outcomes) -> dict:
    """Settle the memory's anchor over its records (:func:`lilo_memory.evidence.settle_anchor`, the memory's
    ``anchor_tolerance``; ``outcomes``: the memory's :func:`outcome_matrix`), store it and log an ``anchor``
    event when it changes or is kept against a better candidate; returns the stored anchor (``rows``: the
    records it was chosen over, ``checked``: the records it was last settled over) with the candidate and its
    loss on the ``rows``."""
    stored = bank.anchor
    incumbent = outcomes.anchor
    old_rows = stored['rows'] if stored else 0
    column, loss = settle_anchor(outcomes.gains, incumbent, old_rows, bank.config.anchor_tolerance, bank.types)
    candidate = best_fixed(outcomes.gains)
    behavior = outcomes.behaviors[column]
    # a kept anchor still answers to the records it was chosen over, so a rerun keeps it too (idempotent)
    rows = old_rows if column != candidate else len(bank)
    anchor = {'behavior': behavior.value_hash, 'identity': behavior.identity, 'rows': rows, 'checked': len(bank)}
    event = None
    if column != incumbent or candidate != column:
        event = {
            'anchor': behavior.identity,
            'previous': None if incumbent is None else outcomes.behaviors[incumbent].identity,
            'candidate': outcomes.behaviors[candidate].identity,
            'loss_on_older_records': round(loss, 4),
            'older_records': old_rows,
            'kept': column != candidate,
        }
    if anchor != stored:
        bank.save_anchor(anchor, event)
    return {**anchor, 'candidate': outcomes.behaviors[candidate].identity, 'loss_on_older_records': round(loss, 4)}
