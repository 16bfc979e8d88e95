"""The vector index over the memory's unit embeddings: derived from SQLite, rebuilt on load, never stored.

Both kinds are faiss indexes, single-threaded: ``IndexFlatIP`` (exact) up to ``hnsw_from`` records (default
10k), ``IndexHNSWFlat`` with the inner-product metric (M = 32, efConstruction = 64, efSearch = 64) from there,
or always with ``index: hnsw``. Exact search is memory-bandwidth bound (25 MB per query at 100k records,
D = 64) and far over the 1 ms target at 100k on this shared 2-core machine; ``lilo bench memory`` measures
both and HNSW's recall@10 against exact search (docs/memory.md). faiss was chosen over usearch and hnswlib
because it is the one the local package index carries, and one library gives both the exact reference and
HNSW with the same metric. The index is rebuilt from SQLite on load (HNSW: 33-111 s at 100k here), on one
thread on purpose: faiss builds the graph deterministically only single-threaded, and the same memory must
give the same neighbours.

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
        try:
            import faiss
        except ImportError as exc:
            raise ConfigError(f'the vector index needs faiss-cpu: {exc}') from None
        # One thread: a look-up is far too small to split, and on a loaded machine a second thread that
        # waits for its time slice turns a 0.1 ms search into tens of milliseconds (measured).
        faiss.omp_set_num_threads(1)
        if kind == 'hnsw':
            self._faiss = faiss.IndexHNSWFlat(self.dim, hnsw_m, faiss.METRIC_INNER_PRODUCT)
            self._faiss.hnsw.efConstruction = max(40, 2 * hnsw_m)
            self._faiss.hnsw.efSearch = ef_search
        else:
            self._faiss = faiss.IndexFlatIP(self.dim)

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
        self._faiss.add(vectors)

    def search(self, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(row indices, cosine distances) of the ``k`` nearest rows, nearest first."""
        k = min(int(k), self._n)
        if k <= 0:
            return np.zeros(0, np.int64), np.zeros(0, np.float32)
        q = np.ascontiguousarray(query, dtype=np.float32).reshape(1, self.dim)
        sims, rows = self._faiss.search(q, k)
        keep = rows[0] >= 0
        return rows[0][keep].astype(np.int64), (1.0 - sims[0][keep]).astype(np.float32)


def exact_search(matrix: np.ndarray, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact cosine k-NN of a unit ``query`` among unit rows of ``matrix`` in numpy (the reference for
    recall and tests; ties by row)."""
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
