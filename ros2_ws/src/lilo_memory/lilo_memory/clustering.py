"""Scenario archetypes: DBSCAN over unit embeddings (cosine distance), batch and incremental.

Density parameters, unless configured, follow a documented rule fixed at the memory's first clustering and
stored with it (incremental updates need fixed parameters):

- ``min_samples = max(3, round(ln n))`` (the point itself included, as scikit-learn counts);
- ``eps`` = the knee of the sorted k-distance curve (k = min_samples - 1 other points): the point farthest
  from the chord between the curve's ends (Kneedle); ``eps_quantile`` of the k-distances if the curve is
  straight.

Batch is scikit-learn's ``DBSCAN(metric='cosine', algorithm='brute')``. :class:`IncrementalDBSCAN` inserts
one point at a time (Ester et al., 1998, insertions): neighbour counts are updated, points that become core
merge the clusters of the core points in their neighbourhood (the largest keeps its id, so tuned parameters
stay attached) or found a new one, and non-core points join a neighbouring core's cluster as border points.
Insertions never demote a core point, so the core partition equals batch DBSCAN's on the same points in any
order; border points may differ, as DBSCAN allows. Splits only occur on a batch re-clustering
(:func:`stable_labels` keeps ids by overlap and reports both kinds of event).
"""

from __future__ import annotations

import math

import numpy as np

NOISE = -1
KNEE_SAMPLE = 4000  # rows of the k-distance curve (all when fewer)


def density_rule(vectors: np.ndarray, eps_quantile: float = 0.9) -> tuple[float, int]:
    """(eps, min_samples) by the rule above; needs at least 3 points."""
    n = len(vectors)
    min_samples = max(3, round(math.log(max(n, 2))))
    k = min(min_samples - 1, n - 1)
    vectors = np.asarray(vectors, np.float64)
    sample = vectors[np.linspace(0, n - 1, min(n, KNEE_SAMPLE)).astype(int)]
    sims = sample @ vectors.T  # (m, n); each sample row meets itself once
    kth_sim = np.partition(sims, n - 1 - k, axis=1)[:, n - 1 - k]  # k-th largest besides itself
    curve = np.sort(np.clip(1.0 - kth_sim, 0.0, 2.0))
    if len(curve) < 3 or curve[-1] - curve[0] < 1e-9:
        return float(max(np.quantile(curve, eps_quantile), 1e-6)), int(min_samples)
    x = np.linspace(0.0, 1.0, len(curve))
    y = (curve - curve[0]) / (curve[-1] - curve[0])
    gap = x - y  # distance below the chord of a convex increasing curve
    knee = int(np.argmax(gap))
    if gap[knee] <= 1e-3:
        return float(max(np.quantile(curve, eps_quantile), 1e-6)), int(min_samples)
    # halfway to the next k-distance, so that no pair sits exactly on the radius (float rounding would decide)
    eps = 0.5 * (curve[knee] + curve[min(knee + 1, len(curve) - 1)])
    return float(max(eps, 1e-6)), int(min_samples)


def batch_dbscan(vectors: np.ndarray, eps: float, min_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(labels, core mask) of scikit-learn DBSCAN with cosine distance."""
    from sklearn.cluster import DBSCAN

    n = len(vectors)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, bool)
    vectors = np.asarray(vectors, np.float64)
    db = DBSCAN(eps=eps, min_samples=min_samples, metric='cosine', algorithm='brute').fit(vectors)
    core = np.zeros(n, bool)
    core[db.core_sample_indices_] = True
    return db.labels_.astype(np.int64), core


class IncrementalDBSCAN:
    """DBSCAN state that grows one point at a time; ``labels``/``core`` follow the rows of ``vectors``."""

    def __init__(self, eps: float, min_samples: int, dim: int):
        self.eps = float(eps)
        self.min_samples = int(min_samples)
        self.vectors = np.zeros((0, dim), np.float64)
        self.counts = np.zeros(0, np.int64)
        self.labels = np.zeros(0, np.int64)
        self.core = np.zeros(0, bool)
        self.next_id = 0
        self.events: list[tuple[str, dict]] = []

    @classmethod
    def from_state(cls, vectors, labels, core, eps, min_samples) -> IncrementalDBSCAN:
        """Resume from a stored clustering (neighbour counts are recomputed from the vectors)."""
        vectors = np.asarray(vectors, np.float64)
        state = cls(eps, min_samples, vectors.shape[1])
        state.vectors = vectors.copy()
        if len(vectors):
            state.counts = (1.0 - vectors @ vectors.T <= eps).sum(axis=1).astype(np.int64)
        state.labels = np.asarray(labels, np.int64).copy()
        state.core = np.asarray(core, bool).copy()
        state.next_id = int(state.labels.max()) + 1 if len(state.labels) and state.labels.max() >= 0 else 0
        return state

    def _neighbours(self, v: np.ndarray) -> np.ndarray:
        return np.flatnonzero(1.0 - self.vectors @ v <= self.eps)

    def insert(self, v: np.ndarray) -> int:
        """Insert one unit vector; returns its label."""
        v = np.asarray(v, np.float64).reshape(-1)
        p = len(self.vectors)
        self.vectors = np.vstack([self.vectors, v[None]])
        self.counts = np.append(self.counts, 0)
        self.labels = np.append(self.labels, NOISE)
        self.core = np.append(self.core, False)
        nbrs = self._neighbours(v)  # includes p itself
        self.counts[nbrs] += 1
        self.counts[p] = len(nbrs)
        new_cores = [int(q) for q in nbrs if not self.core[q] and self.counts[q] >= self.min_samples]
        for c in new_cores:
            self.core[c] = True
        for c in new_cores:
            self._connect(c)
        if not self.core[p] and self.labels[p] == NOISE:
            cores = [q for q in nbrs if self.core[q]]
            if cores:
                nearest = max(cores, key=lambda q: float(self.vectors[q] @ v))
                self.labels[p] = self.labels[nearest]
        return int(self.labels[p])

    def _connect(self, c: int) -> None:
        """A new core point: merge the clusters of the cores it reaches, then claim its unlabelled borders."""
        nbrs = self._neighbours(self.vectors[c])
        ids = {int(self.labels[q]) for q in nbrs if self.core[q] and self.labels[q] != NOISE}
        if not ids:
            target = self.next_id
            self.next_id += 1
            self.events.append(('new', {'cluster': target}))
        else:
            sizes = {i: int(np.sum(self.labels == i)) for i in ids}
            target = min(ids, key=lambda i: (-sizes[i], i))
            merged = sorted(ids - {target})
            if merged:
                self.labels[np.isin(self.labels, merged)] = target
                self.events.append(('merge', {'into': target, 'merged': merged, 'sizes': sizes}))
        for q in nbrs:
            if self.core[q] or self.labels[q] == NOISE:
                self.labels[q] = target
        self.labels[c] = target


def stable_labels(new: np.ndarray, old: np.ndarray, next_id: int) -> tuple[np.ndarray, list[tuple[str, dict]]]:
    """Rename batch labels ``new`` so that each keeps the id of the old cluster it overlaps most (largest
    overlap first); clusters with no old match get fresh ids from ``next_id``. Returns the labels and the
    merge/split/new events."""
    out = np.full(len(new), NOISE, np.int64)
    events: list[tuple[str, dict]] = []
    pairs = []
    for c in np.unique(new[new != NOISE]):
        olds, counts = np.unique(old[(new == c) & (old != NOISE)], return_counts=True)
        for o, cnt in zip(olds, counts, strict=True):
            pairs.append((-int(cnt), int(c), int(o)))
        if len(olds) > 1:
            events.append(('merge', {'merged': sorted(int(o) for o in olds)}))
    pairs.sort()
    taken_new, taken_old, mapping = set(), set(), {}
    for _neg, c, o in pairs:
        if c not in taken_new and o not in taken_old:
            mapping[c] = o
            taken_new.add(c)
            taken_old.add(o)
    for c in np.unique(new[new != NOISE]):
        c = int(c)
        if c not in mapping:
            mapping[c] = next_id
            events.append(('new', {'cluster': next_id}))
            next_id += 1
        out[new == c] = mapping[c]
    for o in np.unique(old[old != NOISE]):
        parts = np.unique(out[(old == o) & (out != NOISE)])
        if len(parts) > 1:
            events.append(('split', {'cluster': int(o), 'into': sorted(int(p) for p in parts)}))
    return out, events
