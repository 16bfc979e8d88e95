"""The vector index over the memory's unit embeddings: derived from SQLite, rebuilt on load, never stored.

Exact search is a float32 matrix-vector product plus ``argpartition``. On this 2-core machine it costs about
2-10 ms at 100k records (memory bandwidth bound, 25 MB per query at D = 64), so above ``hnsw_from`` records
(or with ``index: hnsw``) the index is faiss' ``IndexHNSWFlat`` with inner-product metric: measured by
``lilo bench memory`` at recall@10 >= 0.99 against exact and p99 well under 1 ms (docs/memory.md). faiss was
chosen over usearch and hnswlib because it is the one the local package index carries and because one
library gives both the exact ``IndexFlatIP`` reference and HNSW with the same metric.

Cosine distance on unit vectors is ``1 - dot``.
"""

from __future__ import annotations

import numpy as np

from lilo_common.errors import ConfigError


class VectorIndex:
    """Append-only index of unit vectors; row i is the i-th record in insertion order."""

    def __init__(self, dim: int, kind: str = 'exact', hnsw_m: int = 32, ef_search: int = 64):
        if kind not in ('exact', 'hnsw'):
            raise ConfigError(f'unknown vector index kind {kind!r} (exact, hnsw)')
        self.dim = int(dim)
        self.kind = kind
        self._data = np.zeros((0, self.dim), np.float32)
        self._n = 0
        self._hnsw = None
        if kind == 'hnsw':
            try:
                import faiss
            except ImportError as exc:
                raise ConfigError(f'the hnsw vector index needs faiss-cpu: {exc}') from None
            faiss.omp_set_num_threads(1)
            self._hnsw = faiss.IndexHNSWFlat(self.dim, hnsw_m, faiss.METRIC_INNER_PRODUCT)
            self._hnsw.hnsw.efConstruction = max(40, 2 * hnsw_m)
            self._hnsw.hnsw.efSearch = ef_search

    def __len__(self) -> int:
        return self._n

    @property
    def vectors(self) -> np.ndarray:
        """(N, D) float32 view of the stored rows."""
        return self._data[: self._n]

    def add(self, vectors: np.ndarray) -> None:
        vectors = np.ascontiguousarray(np.atleast_2d(vectors), dtype=np.float32)
        if vectors.shape[1] != self.dim:
            raise ConfigError(f'embedding has {vectors.shape[1]} dimensions, the index holds {self.dim}')
        need = self._n + len(vectors)
        if need > len(self._data):
            grown = np.zeros((max(need, 2 * len(self._data), 1024), self.dim), np.float32)
            grown[: self._n] = self._data[: self._n]
            self._data = grown
        self._data[self._n : need] = vectors
        self._n = need
        if self._hnsw is not None:
            self._hnsw.add(vectors)

    def search(self, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(row indices, cosine distances) of the ``k`` nearest rows, nearest first."""
        k = min(int(k), self._n)
        if k <= 0:
            return np.zeros(0, np.int64), np.zeros(0, np.float32)
        q = np.ascontiguousarray(query, dtype=np.float32).reshape(1, self.dim)
        if self._hnsw is not None:
            sims, rows = self._hnsw.search(q, k)
            keep = rows[0] >= 0
            return rows[0][keep].astype(np.int64), (1.0 - sims[0][keep]).astype(np.float32)
        return exact_search(self.vectors, q[0], k)


def exact_search(matrix: np.ndarray, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact cosine k-NN of a unit ``query`` among unit rows of ``matrix`` (the reference for recall)."""
    sims = matrix @ query
    k = min(k, len(sims))
    top = np.argpartition(-sims, k - 1)[:k] if k < len(sims) else np.arange(len(sims))
    top = top[np.lexsort((top, -sims[top]))]
    return top.astype(np.int64), (1.0 - sims[top]).astype(np.float32)


def unit(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (float32); a zero row is refused."""
    v = np.asarray(vectors, dtype=np.float32)
    norms = np.linalg.norm(v, axis=-1, keepdims=True)
    if not np.all(np.isfinite(v)) or np.any(norms == 0):
        raise ConfigError('embedding must be finite and non-zero')
    return v / norms
