"""The memory bank: one SQLite file (WAL) is the truth; the vector index and cluster view are derived on load.

Tables: ``meta`` (format marker, schema version, encoder identity, embedding size, the memory's config and
its density parameters), ``experiences`` (one row per experienced scenario: token, log, embedding, motion
description, scenario type for reports only, cluster and core flag, when added), ``results`` (the cache:
one row per (scenario, behavior values, code version) with CLS-NR and the metric breakdown), ``clusters``
(size, proven behavior, validation split and scores) and ``cluster_events`` (merges, splits, guard
decisions). Each write is one transaction, so a committed record survives ``kill -9`` of the writer
(``synchronous=NORMAL`` in WAL mode; ``FULL`` for power loss). Readers in other processes keep serving
while a writer evolves: :meth:`MemoryBank.refresh` reloads the derived view when ``PRAGMA data_version``
says another connection committed.

A file that is not a memory (foreign SQLite, corrupt bytes, another schema version) is refused with a
:class:`DataError` and never written to; :meth:`MemoryBank.create` never overwrites an existing file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.errors import ConfigError, DataError, LiloError
from lilo_memory.config import MemoryConfig
from lilo_memory.evidence import EvidenceParams, Reference, decide
from lilo_memory.index import VectorIndex, unit
from lilo_memory.retrieval import Estimate, Neighbour, Retrieval
from lilo_planner.behavior import BehaviorParameters, get_preset

FORMAT = 'lilo-memory'
SCHEMA_VERSION = 1
NOISE = -1

_SCHEMA = """
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE experiences(
    id INTEGER PRIMARY KEY,
    token TEXT NOT NULL UNIQUE,
    log_name TEXT NOT NULL,
    db_path TEXT NOT NULL,
    map_name TEXT NOT NULL,
    scenario_type TEXT NOT NULL,
    split TEXT NOT NULL,
    embedding BLOB NOT NULL,
    description TEXT NOT NULL,
    cluster_id INTEGER NOT NULL DEFAULT -1,
    is_core INTEGER NOT NULL DEFAULT 0,
    added_at REAL NOT NULL
);
CREATE TABLE results(
    token TEXT NOT NULL,
    behavior_hash TEXT NOT NULL,
    code_version TEXT NOT NULL,
    behavior_json TEXT NOT NULL,
    status TEXT NOT NULL,
    score REAL,
    metrics_json TEXT NOT NULL,
    created_at REAL NOT NULL,
    PRIMARY KEY(token, behavior_hash, code_version)
);
CREATE TABLE clusters(
    id INTEGER PRIMARY KEY,
    size INTEGER NOT NULL,
    members_hash TEXT NOT NULL,
    evolved_members_hash TEXT,
    proven_json TEXT,
    proven_gain REAL NOT NULL DEFAULT 0,
    default_val_score REAL,
    proven_val_score REAL,
    tuning_tokens TEXT NOT NULL DEFAULT '[]',
    validation_tokens TEXT NOT NULL DEFAULT '[]',
    updated_at REAL NOT NULL
);
CREATE TABLE cluster_events(seq INTEGER PRIMARY KEY, at REAL NOT NULL, kind TEXT NOT NULL, detail TEXT NOT NULL);
"""
_TABLES = {'meta', 'experiences', 'results', 'clusters', 'cluster_events'}


@dataclass(frozen=True)
class Experience:
    """What one add stores (the embedding must come from the memory's encoder)."""

    token: str
    log_name: str
    db_path: str
    map_name: str
    scenario_type: str  # reports only
    split: str
    embedding: np.ndarray
    description: str = ''


@dataclass(frozen=True)
class SimResult:
    """One cached closed-loop result: CLS-NR on 0-100 (None when the simulation failed)."""

    token: str
    behavior: BehaviorParameters
    code_version: str
    status: str
    score: float | None
    metrics: dict


@dataclass
class ClusterInfo:
    id: int
    size: int
    members_hash: str
    evolved_members_hash: str | None
    proven: BehaviorParameters | None
    proven_gain: float
    default_val_score: float | None
    proven_val_score: float | None
    tuning_tokens: list[str]
    validation_tokens: list[str]

    def to_dict(self) -> dict:
        return {
            'id': self.id,
            'size': self.size,
            'proven_behavior': self.proven.to_dict() if self.proven else None,
            'proven_identity': self.proven.identity if self.proven else None,
            'proven_gain': self.proven_gain,
            'default_validation_score': self.default_val_score,
            'proven_validation_score': self.proven_val_score,
            'tuning': len(self.tuning_tokens),
            'validation': len(self.validation_tokens),
            'evolved': self.evolved_members_hash == self.members_hash,
        }


def _connect(path: Path, readonly: bool, synchronous: str, immutable: bool = False) -> sqlite3.Connection:
    uri = f'file:{path}?mode={"ro" if readonly else "rw"}' + ('&immutable=1' if immutable else '')
    conn = sqlite3.connect(uri, uri=True, timeout=30.0, isolation_level=None, check_same_thread=False)
    conn.execute('PRAGMA busy_timeout=30000')
    if not readonly:
        conn.execute(f'PRAGMA synchronous={synchronous}')
    return conn


def _read_only_storage(path: Path) -> bool:
    """Whether the memory's folder refuses new files (a read-only mount, no write permission): a WAL reader
    then cannot create the ``-shm`` file SQLite needs, although the data is intact."""
    folder = path.parent
    return not os.access(folder, os.W_OK) or os.statvfs(folder).f_flag & os.ST_RDONLY != 0


def _wal_pending(path: Path) -> bool:
    """Whether a ``-wal`` file holds frames that the main file does not (commits not checkpointed yet)."""
    wal = path.with_name(path.name + '-wal')
    return wal.is_file() and wal.stat().st_size > 0


class MemoryBank:
    """A memory on disk plus its derived in-process view (index, records, clusters). See the module doc."""

    def __init__(self, path: Path, conn: sqlite3.Connection, readonly: bool):
        self.path = path
        self._conn = conn
        self.readonly = readonly
        meta = dict(conn.execute('SELECT key, value FROM meta'))
        self.encoder_hash = _field(path, 'meta.encoder_hash', meta.get('encoder_hash'), _text)
        self.encoder_path = meta.get('encoder_path', '')
        self.dim = _field(path, 'meta.dim', meta.get('dim'), _count(1))
        self.config = _field(
            path, 'meta.config', meta.get('config'), lambda v: MemoryConfig.from_dict(json.loads(v), source='config')
        )
        self._version = None
        self._load()

    # -- open / create ----------------------------------------------------------------------------------
    @classmethod
    def create(
        cls, path, encoder_hash: str, dim: int, config: MemoryConfig | None = None, encoder_path: str = ''
    ) -> MemoryBank:
        path = Path(path)
        if path.exists():
            raise DataError(f'{path} already exists; a memory is never overwritten (choose another path)')
        if not encoder_hash:
            raise ConfigError('a memory needs the identity (hash) of its encoder checkpoint')
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f'.{path.name}.init')
        tmp.unlink(missing_ok=True)
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute('PRAGMA journal_mode=WAL')
            conn.executescript(_SCHEMA)
            rows = {
                'format': FORMAT,
                'schema_version': str(SCHEMA_VERSION),
                'encoder_hash': encoder_hash,
                'encoder_path': str(encoder_path),
                'dim': str(int(dim)),
                'config': json.dumps((config or MemoryConfig()).to_dict(), sort_keys=True),
                'created_at': repr(time.time()),
            }
            conn.executemany('INSERT INTO meta VALUES (?, ?)', rows.items())
        finally:
            conn.close()
        tmp.replace(path)  # the memory appears complete or not at all
        return cls.open(path)

    @classmethod
    def open(cls, path, readonly: bool = False) -> MemoryBank:
        path = Path(path)
        if not path.is_file():
            raise DataError(f'memory {path} does not exist (create one with `lilo memory init`)')
        with open(path, 'rb') as f:
            if f.read(16) != b'SQLite format 3\x00':
                raise DataError(f'{path} is not a LiloDriver memory (not an SQLite database)')
        storage_ro = _read_only_storage(path)
        if not readonly and (storage_ro or not os.access(path, os.W_OK)):
            raise DataError(
                f'memory {path} is read-only ({"read-only storage" if storage_ro else "no write permission"}): '
                'it can be read (info, search, eval) but not written; copy it to writable storage to add or evolve'
            )
        immutable = readonly and storage_ro
        if immutable and _wal_pending(path):
            raise DataError(
                f'memory {path} is on read-only storage with commits still in its -wal file, which a reader '
                'cannot apply there; open it once on writable storage (that checkpoints it), then copy it back'
            )
        conn = None
        try:
            conn = _connect(path, readonly, 'NORMAL', immutable)
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if not _TABLES <= tables:
                raise DataError(
                    f'{path} is not a LiloDriver memory (lacks tables {", ".join(sorted(_TABLES - tables))})'
                )
            meta = dict(conn.execute('SELECT key, value FROM meta'))
            if meta.get('format') != FORMAT:
                raise DataError(f'{path} is not a LiloDriver memory (format {meta.get("format")!r})')
            if meta.get('schema_version') != str(SCHEMA_VERSION):
                raise DataError(
                    f'memory {path} has schema version {meta.get("schema_version")}, the code reads {SCHEMA_VERSION}'
                )
            if not readonly and conn.execute('PRAGMA journal_mode').fetchone()[0] != 'wal':
                conn.execute('PRAGMA journal_mode=WAL')
            bank = cls(path, conn, readonly)
        except sqlite3.DatabaseError as err:
            if conn is not None:
                conn.close()
            raise DataError(f'{path} is not a readable LiloDriver memory: {err}') from None
        except BaseException:
            if conn is not None:
                conn.close()
            raise
        if not readonly:
            conn.execute(f'PRAGMA synchronous={bank.config.synchronous}')
        return bank

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> MemoryBank:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- derived view -----------------------------------------------------------------------------------
    def _load(self) -> None:
        """Rebuild index, per-record arrays and cluster table from SQLite."""
        self._digest = None
        conn = self._conn
        conn.execute('BEGIN')
        try:
            self._version = conn.execute('PRAGMA data_version').fetchone()[0]
            rows = conn.execute(
                'SELECT id, token, scenario_type, embedding, description, cluster_id, is_core, split, log_name, '
                'db_path, map_name FROM experiences ORDER BY id'
            ).fetchall()
            results = conn.execute(
                'SELECT token, behavior_json, score, code_version, created_at FROM results WHERE status = ? '
                'ORDER BY token, behavior_hash, code_version',
                ('ok',),
            ).fetchall()
            clusters = conn.execute('SELECT * FROM clusters ORDER BY id').fetchall()
            meta = dict(conn.execute('SELECT key, value FROM meta'))
        finally:
            conn.execute('COMMIT')
        n = len(rows)
        self.ids = [r[0] for r in rows]
        self.tokens = [r[1] for r in rows]
        self.types = [r[2] for r in rows]
        self.descriptions = [r[4] for r in rows]
        self.labels = np.array([r[5] for r in rows], np.int64)
        self.core = np.array([bool(r[6]) for r in rows], bool)
        self.splits = [r[7] for r in rows]
        self.refs = [(r[8], r[9], r[10]) for r in rows]
        self.row_of = {t: i for i, t in enumerate(self.tokens)}
        kind = self.config.index
        if kind == 'auto':
            kind = 'hnsw' if n >= self.config.hnsw_from else 'exact'
        self.index = VectorIndex(self.dim, kind, self.config.hnsw_m, self.config.hnsw_ef_search)
        if n:
            self.index.add(
                np.stack([_field(self.path, f'experiences.embedding of {r[1]}', r[3], self._vector) for r in rows])
            )
        self._best: dict[str, tuple[BehaviorParameters, float]] = {}
        self._default: dict[str, float] = {}
        default_hash = get_preset('default').value_hash
        version = _scoring_versions(results, self.code_version)
        #: records whose scores come from an older code version (none simulated with this one yet)
        self.stale_tokens = {t for t, v in version.items() if v != self.code_version}
        for token, bjson, score, cv, _at in results:
            if cv != version[token]:
                continue
            behavior = _field(self.path, f'results.behavior_json of {token}', bjson, _behavior)
            score = _field(self.path, f'results.score of {token} ({behavior.identity})', score, _score)
            if behavior.value_hash == default_hash:
                self._default[token] = score
            if _better(behavior, score, self._best.get(token)):
                self._best[token] = (behavior, score)
        self.clusters = {c[0]: _cluster_row(self.path, c) for c in clusters}
        self.eps = _field(self.path, 'meta.eps', meta['eps'], _eps) if 'eps' in meta else None
        self.min_samples = (
            _field(self.path, 'meta.min_samples', meta['min_samples'], _count(1)) if 'min_samples' in meta else None
        )
        self.density_rule = meta.get('density_rule')
        #: the settled anchor of the evidence rule ({behavior, identity, rows, checked}), None before any
        self.anchor = (
            _field(self.path, 'meta.anchor', meta['anchor'], lambda v: _anchor(v, n)) if 'anchor' in meta else None
        )
        self.clustered_rows = _field(self.path, 'meta.clustered_rows', meta.get('clustered_rows', '0'), _count(0, n))
        self.next_cluster_id = _field(self.path, 'meta.next_cluster_id', meta.get('next_cluster_id', '0'), _count(0))

    def _vector(self, blob) -> np.ndarray:
        """A stored embedding: ``dim`` finite float32 values of unit length."""
        if not isinstance(blob, bytes) or len(blob) != 4 * self.dim:
            size = len(blob) if isinstance(blob, bytes) else type(blob).__name__
            raise ValueError(f'{size} bytes where {self.dim} float32 values take {4 * self.dim}')
        v = np.frombuffer(blob, np.float32)
        if not np.all(np.isfinite(v)) or abs(float(np.linalg.norm(v)) - 1.0) > 1e-3:
            raise ValueError('not a finite unit vector')
        return v

    def refresh(self) -> bool:
        """Reload the derived view if another connection committed since; True when it did."""
        if self._conn.execute('PRAGMA data_version').fetchone()[0] != self._version:
            self._load()
            return True
        return False

    @property
    def code_version(self) -> str:
        from lilo_memory.code_version import code_version

        return code_version()

    def __len__(self) -> int:
        return len(self.tokens)

    # -- writes -----------------------------------------------------------------------------------------
    def _writable(self) -> None:
        if self.readonly:
            raise DataError(f'memory {self.path} is open read-only')

    def check_embedding(self, embedding: np.ndarray, encoder_hash: str | None, what: str) -> np.ndarray:
        if encoder_hash is not None and encoder_hash != self.encoder_hash:
            raise ConfigError(
                f'{what}: embedding comes from encoder {encoder_hash!r}, memory {self.path} holds embeddings of '
                f'encoder {self.encoder_hash!r}; embed with that checkpoint or start a new memory'
            )
        v = np.asarray(embedding, np.float32).reshape(-1)
        if v.shape[0] != self.dim:
            raise ConfigError(f'{what}: embedding has {v.shape[0]} dimensions, memory {self.path} holds {self.dim}')
        return unit(v)

    def add(self, exp: Experience, encoder_hash: str, result: SimResult | None = None) -> str:
        """Store one experience (and optionally its first result) in one durable transaction; returns its id.

        An experience whose token is already stored is refused (one record per scenario)."""
        return self.add_many([exp], encoder_hash, [result] if result is not None else [])[0]

    def add_many(self, exps: list[Experience], encoder_hash: str, results: list[SimResult] = ()) -> list[str]:
        """Store experiences (and results) in one durable transaction: all of them or none."""
        self._writable()
        vectors = [self.check_embedding(e.embedding, encoder_hash, f'experience {e.token}') for e in exps]
        conn = self._conn
        conn.execute('BEGIN IMMEDIATE')
        try:
            ids = []
            for exp, v in zip(exps, vectors, strict=True):
                if (
                    exp.token in self.row_of
                    or conn.execute('SELECT 1 FROM experiences WHERE token = ?', (exp.token,)).fetchone()
                ):
                    raise DataError(f'memory {self.path} already holds scenario {exp.token}')
                cur = conn.execute(
                    'INSERT INTO experiences(token, log_name, db_path, map_name, scenario_type, split, embedding, '
                    'description, added_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)',
                    (
                        exp.token,
                        exp.log_name,
                        exp.db_path,
                        exp.map_name,
                        exp.scenario_type,
                        exp.split,
                        v.tobytes(),
                        exp.description,
                        time.time(),
                    ),
                )
                ids.append(cur.lastrowid)
            for result in results:
                self._put_result(result)
            conn.execute('COMMIT')
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        for exp, exp_id in zip(exps, ids, strict=True):
            self.ids.append(exp_id)
            self.tokens.append(exp.token)
            self.types.append(exp.scenario_type)
            self.descriptions.append(exp.description)
            self.splits.append(exp.split)
            self.refs.append((exp.log_name, exp.db_path, exp.map_name))
            self.row_of[exp.token] = len(self.tokens) - 1
        self.labels = np.append(self.labels, np.full(len(exps), NOISE))
        self.core = np.append(self.core, np.zeros(len(exps), bool))
        if vectors:
            self.index.add(np.stack(vectors))
        for result in results:
            self._note_result(result)
        self._version = conn.execute('PRAGMA data_version').fetchone()[0]
        return [str(i) for i in ids]

    def _put_result(self, r: SimResult) -> None:
        if r.status == 'ok':  # what _load would refuse is never written
            _field(self.path, f'the score of result {r.token} ({r.behavior.identity})', r.score, _score)
        self._conn.execute(
            'INSERT OR REPLACE INTO results VALUES (?, ?, ?, ?, ?, ?, ?, ?)',
            (
                r.token,
                r.behavior.value_hash,
                r.code_version,
                json.dumps(r.behavior.to_dict(), sort_keys=True),
                r.status,
                r.score,
                json.dumps(r.metrics, sort_keys=True),
                time.time(),
            ),
        )

    def _note_result(self, r: SimResult) -> None:
        if r.status != 'ok' or r.code_version != self.code_version:
            return
        if r.token in self.stale_tokens:  # the first score of this code version replaces the older ones
            self.stale_tokens.discard(r.token)
            self._best.pop(r.token, None)
            self._default.pop(r.token, None)
        if r.behavior.value_hash == get_preset('default').value_hash:
            self._default[r.token] = r.score
        if _better(r.behavior, r.score, self._best.get(r.token)):
            self._best[r.token] = (r.behavior, r.score)

    def put_results(self, results: list[SimResult]) -> None:
        """Cache simulation results (one transaction)."""
        self._writable()
        conn = self._conn
        conn.execute('BEGIN IMMEDIATE')
        try:
            for r in results:
                self._put_result(r)
            conn.execute('COMMIT')
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        for r in results:
            self._note_result(r)

    def cached(self, token: str, behavior: BehaviorParameters, code_version: str | None = None) -> SimResult | None:
        row = self._conn.execute(
            'SELECT status, score, metrics_json FROM results WHERE token = ? AND behavior_hash = ? AND code_version = ?',
            (token, behavior.value_hash, code_version or self.code_version),
        ).fetchone()
        if row is None:
            return None
        return SimResult(token, behavior, code_version or self.code_version, row[0], row[1], json.loads(row[2]))

    def results_of(self, token: str) -> list[SimResult]:
        """Every cached result of one scenario (any code version), best first."""
        rows = self._conn.execute(
            'SELECT behavior_json, code_version, status, score, metrics_json FROM results WHERE token = ? '
            'ORDER BY score DESC, behavior_hash, code_version',
            (token,),
        ).fetchall()
        return [
            SimResult(token, BehaviorParameters.from_dict(json.loads(b)), cv, st, sc, json.loads(m))
            for b, cv, st, sc, m in rows
        ]

    def count_results(self) -> int:
        return self._conn.execute('SELECT COUNT(*) FROM results').fetchone()[0]

    def set_density(self, eps: float, min_samples: int, rule: str) -> None:
        self._writable()
        self._conn.execute('BEGIN IMMEDIATE')
        try:
            self._conn.executemany(
                'INSERT OR REPLACE INTO meta VALUES (?, ?)',
                [('eps', repr(float(eps))), ('min_samples', str(int(min_samples))), ('density_rule', rule)],
            )
            self._conn.execute('COMMIT')
        except BaseException:
            self._conn.execute('ROLLBACK')
            raise
        self.eps, self.min_samples = float(eps), int(min_samples)

    def save_anchor(self, anchor: dict, event: dict | None = None) -> None:
        """Store the settled anchor (:func:`lilo_memory.outcomes.settle`) and, if given, its ``anchor`` event,
        in one transaction."""
        self._writable()
        anchor = _anchor(json.dumps(anchor, sort_keys=True), len(self))
        conn = self._conn
        conn.execute('BEGIN IMMEDIATE')
        try:
            conn.execute('INSERT OR REPLACE INTO meta VALUES (?, ?)', ('anchor', json.dumps(anchor, sort_keys=True)))
            if event is not None:
                conn.execute(
                    'INSERT INTO cluster_events(at, kind, detail) VALUES (?, ?, ?)',
                    (time.time(), 'anchor', json.dumps(event, sort_keys=True)),
                )
            conn.execute('COMMIT')
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        self.anchor = anchor

    def save_clustering(
        self, labels: np.ndarray, core: np.ndarray, events: list[tuple[str, dict]], next_cluster_id: int
    ) -> None:
        """Store the cluster and core flag of the first ``len(labels)`` records, sync the cluster rows
        (membership hashes; a cluster that disappeared is deleted), note how many records are clustered and
        the next unused cluster id (ids are never reused), and log the events, in one transaction."""
        self._writable()
        labels = np.asarray(labels, np.int64)
        core = np.asarray(core, bool)
        conn = self._conn
        now = time.time()
        conn.execute('BEGIN IMMEDIATE')
        try:
            m = len(labels)
            changed = np.flatnonzero((labels != self.labels[:m]) | (core != self.core[:m]))
            conn.executemany(
                'UPDATE experiences SET cluster_id = ?, is_core = ? WHERE id = ?',
                [(int(labels[i]), int(core[i]), self.ids[i]) for i in changed],
            )
            live = set(int(c) for c in np.unique(labels) if c != NOISE)
            for cid in set(self.clusters) - live:
                conn.execute('DELETE FROM clusters WHERE id = ?', (cid,))
            for cid in sorted(live):
                members = sorted(self.tokens[i] for i in np.flatnonzero(labels == cid))
                mh = members_hash(members)
                if cid in self.clusters:
                    conn.execute(
                        'UPDATE clusters SET size = ?, members_hash = ?, updated_at = ? WHERE id = ?',
                        (len(members), mh, now, cid),
                    )
                else:
                    conn.execute(
                        'INSERT INTO clusters(id, size, members_hash, updated_at) VALUES (?, ?, ?, ?)',
                        (cid, len(members), mh, now),
                    )
            conn.executemany(
                'INSERT INTO cluster_events(at, kind, detail) VALUES (?, ?, ?)',
                [(now, kind, json.dumps(detail, sort_keys=True)) for kind, detail in events],
            )
            conn.executemany(
                'INSERT OR REPLACE INTO meta VALUES (?, ?)',
                [('clustered_rows', str(m)), ('next_cluster_id', str(int(next_cluster_id)))],
            )
            conn.execute('COMMIT')
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        self._load()

    def save_cluster_decision(self, info: ClusterInfo, events: list[tuple[str, dict]] = ()) -> None:
        """Store what evolving one cluster decided (proven behavior, split, validation scores)."""
        self._writable()
        conn = self._conn
        now = time.time()
        conn.execute('BEGIN IMMEDIATE')
        try:
            conn.execute(
                'UPDATE clusters SET evolved_members_hash = ?, proven_json = ?, proven_gain = ?, '
                'default_val_score = ?, proven_val_score = ?, tuning_tokens = ?, validation_tokens = ?, '
                'updated_at = ? WHERE id = ?',
                (
                    info.evolved_members_hash,
                    json.dumps(info.proven.to_dict(), sort_keys=True) if info.proven else None,
                    info.proven_gain,
                    info.default_val_score,
                    info.proven_val_score,
                    json.dumps(info.tuning_tokens),
                    json.dumps(info.validation_tokens),
                    now,
                    info.id,
                ),
            )
            conn.executemany(
                'INSERT INTO cluster_events(at, kind, detail) VALUES (?, ?, ?)',
                [(now, kind, json.dumps(detail, sort_keys=True)) for kind, detail in events],
            )
            conn.execute('COMMIT')
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        self.clusters[info.id] = info

    def events(self) -> list[dict]:
        rows = self._conn.execute('SELECT seq, at, kind, detail FROM cluster_events ORDER BY seq').fetchall()
        return [{'seq': s, 'at': a, 'kind': k, **json.loads(d)} for s, a, k, d in rows]

    # -- reads ------------------------------------------------------------------------------------------
    def embeddings(self) -> np.ndarray:
        return self.index.vectors

    def best_of(self, token: str) -> tuple[BehaviorParameters, float]:
        """The best behavior tried on a record and its CLS-NR (the default and NaN when none was tried)."""
        return self._best.get(token, (get_preset('default'), math.nan))

    def search(
        self, embedding: np.ndarray, k: int | None = None, encoder_hash: str | None = None, exclude: str | None = None
    ) -> Retrieval:
        """The ``k`` nearest records by cosine (nearest first), the query's cluster: that of the nearest
        core record within eps among the ``max(k, min_samples)`` nearest (DBSCAN's border rule), and the
        evidence (:meth:`evidence`). ``exclude``: a record's token that the look-up ignores (leave-one-out
        cross-validation: the memory as if it had never met that scenario, the cluster labels aside)."""
        k = check_k(self.config.k if k is None else k)
        q = self.check_embedding(embedding, encoder_hash, 'query')
        skip = self.row_of.get(exclude) if exclude is not None else None
        want = max(k, self.min_samples or 0) + (skip is not None)
        rows, dists = self.index.search(q, want)
        if skip is not None:
            keep = rows != skip
            rows, dists = rows[keep], dists[keep]
        neighbours = []
        for row, dist in zip(rows[:k], dists[:k], strict=True):
            token = self.tokens[row]
            best, best_score = self.best_of(token)
            neighbours.append(
                Neighbour(
                    experience_id=str(self.ids[row]),
                    scenario_token=token,
                    scenario_type=self.types[row],
                    distance=float(max(dist, 0.0)),
                    cluster_id=int(self.labels[row]),
                    best_behavior=best,
                    best_score=float(best_score),
                    default_score=float(self._default.get(token, math.nan)),
                    description=self.descriptions[row],
                )
            )
        cluster_id = NOISE
        if self.eps is not None:
            for row, dist in zip(rows, dists, strict=True):
                if dist <= self.eps and self.core[row] and self.labels[row] != NOISE:
                    cluster_id = int(self.labels[row])
                    break
        info = self.clusters.get(cluster_id)
        proven = info.proven if info else None
        gain = float(info.proven_gain) if proven else 0.0
        evidence = self.evidence(q, skip)
        return Retrieval(tuple(neighbours), cluster_id, proven, gain, float(self.config.margin), evidence)

    def record_scores(self) -> tuple[dict[str, dict[str, float]], dict[str, BehaviorParameters]]:
        """Every record's CLS-NR per behavior value hash, from the code version the memory reads the record
        with (:func:`_scoring_versions`), and the behaviors by hash: the source of the outcome vectors
        (:mod:`lilo_memory.outcomes`)."""
        rows = self._conn.execute(
            'SELECT token, behavior_hash, score, code_version, created_at FROM results WHERE status = ?', ('ok',)
        ).fetchall()
        version = _scoring_versions(rows, self.code_version)
        scores: dict[str, dict[str, float]] = {}
        for token, bhash, score, cv, _at in rows:
            if token in self.row_of and cv == version[token]:
                scores.setdefault(token, {})[bhash] = float(score)
        hashes = {h for by in scores.values() for h in by}
        behaviors = {}
        for bhash, bjson in self._conn.execute(
            'SELECT behavior_hash, MIN(behavior_json) FROM results GROUP BY behavior_hash'
        ):
            if bhash in hashes:
                behaviors[bhash] = BehaviorParameters.from_dict(json.loads(bjson))
        return scores, behaviors

    def outcomes(self):
        """The records' outcome vectors over the default library (:func:`lilo_memory.outcomes.outcome_matrix`),
        cached until this connection writes or :meth:`refresh` reloads."""
        from lilo_memory.outcomes import outcome_matrix

        key = (self._version, self._conn.total_changes, len(self))
        cached = getattr(self, '_outcomes', None)
        if cached is None or cached[0] != key:
            cached = self._outcomes = (key, outcome_matrix(self))
        return cached[1]

    def evidence(self, q: np.ndarray, skip: int | None = None) -> tuple[Estimate, ...]:
        """Every scored behavior's estimated gain near the unit query vector ``q`` (:mod:`lilo_memory.evidence`,
        with this memory's parameters), the rule's choice first, then best first; empty when no record has an
        outcome vector. ``skip``: a
        record row left out, from the neighbours and from the memory-wide prior."""
        out = self.outcomes()
        gains = out.gains if skip is None else np.delete(out.gains, skip, axis=0)
        scored = np.isfinite(gains).any(axis=0)
        if len(gains) == 0 or not scored[1:].any():
            return ()
        params = EvidenceParams.of(self.config)
        want = (params.k or len(self)) + (skip is not None)
        rows, dists = self.index.search(q, min(want, len(self)))
        if skip is not None:
            keep = rows != skip
            rows, dists = rows[keep], dists[keep]
        if skip is None:
            reference = out.reference
        else:
            reference = Reference.of(gains, out.anchor, np.delete(np.asarray(out.types, object), skip))
        # first: the anchor (the voted type's or the memory's best fixed, or the default) where no other behavior's
        # lead clears evidence_min_gain
        neighbour_types = [self.types[r] for r in rows]
        chosen, est, observed, support = decide(out.gains[rows], dists, params, reference, neighbour_types)
        order = sorted(np.flatnonzero(scored | (np.arange(len(est)) == 0)), key=lambda j: (j != chosen, -est[j], j))
        return tuple(Estimate(out.behaviors[j], float(est[j]), float(observed[j]), int(support[j])) for j in order)

    def undriven(self) -> list[str]:
        """Records with a log but no default drive (any code version, ok or failed): ``lilo memory add``
        stores the embeddings before it drives them, so a killed add leaves these; its rerun drives them."""
        rows = self._conn.execute(
            "SELECT token FROM experiences e WHERE db_path != '' AND NOT EXISTS "
            '(SELECT 1 FROM results r WHERE r.token = e.token AND r.behavior_hash = ?) ORDER BY id',
            (get_preset('default').value_hash,),
        ).fetchall()
        return [r[0] for r in rows]

    def digest(self) -> str:
        """A digest of the memory's content (meta, records, results, clusters): what an evaluation with this
        memory is keyed by, so that ``--resume`` never reuses a result of the same path with other content.
        The effective config counts too: a setting that a memory's stored config predates takes its current
        default, which changes the decisions without changing the file. Cached until the next reload on a
        read-only bank (nothing else changes its view)."""
        if self.readonly and self._digest is not None:
            return self._digest
        h = hashlib.sha256(json.dumps(self.config.to_dict(), sort_keys=True).encode())
        conn = self._conn
        conn.execute('BEGIN')
        try:
            for sql in (
                'SELECT key, value FROM meta ORDER BY key',
                'SELECT * FROM experiences ORDER BY id',
                'SELECT * FROM results ORDER BY token, behavior_hash, code_version',
                'SELECT * FROM clusters ORDER BY id',
            ):
                h.update(sql.encode())
                for row in conn.execute(sql):
                    h.update(repr(row).encode())
        finally:
            conn.execute('COMMIT')
        self._digest = h.hexdigest()[:16]
        return self._digest

    def info(self) -> dict:
        """Summary for ``lilo memory info --json``."""
        return {
            'path': str(self.path),
            'records': len(self),
            'encoder_hash': self.encoder_hash,
            'dim': self.dim,
            'index': self.index.kind,
            'eps': self.eps,
            'min_samples': self.min_samples,
            'density_rule': self.density_rule,
            'noise': int(np.sum(self.labels == NOISE)),
            'results_cached': self.count_results(),
            'without_default_drive': len(self.undriven()),
            'code_version': self.code_version,
            'scored_by_older_code': len(self.stale_tokens),
            'splits': {s: self.splits.count(s) for s in sorted(set(self.splits))},
            'anchor': self.anchor,
            'clusters': [c.to_dict() for c in sorted(self.clusters.values(), key=lambda c: c.id)],
        }


def check_k(k) -> int:
    """``k`` neighbours per look-up, or a ConfigError: 0 or a negative k would return nothing, or every record
    but the last few, without a word."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ConfigError(f'k (neighbours per look-up) must be a whole number of at least 1, got {k!r}')
    return int(k)


def _scoring_versions(results, current: str) -> dict[str, str]:
    """Per token, the code version whose results the memory reads: this one where it has any, else the
    newest one that scored the token (by ``created_at``).

    Why not this version only: the code version hashes every source file that decides a score, so any edit
    of the planner or the simulator, a comment included, starts a new one. A memory that read only this
    version's results would forget what every experience taught it at each software update: its neighbours
    would lose their scores and best behaviors. The simulation cache stays exact (``cached`` reuses only
    this version's results), so what evolve simulates again is always simulated with this code.
    """
    newest: dict[str, tuple[str, float]] = {}
    has_current: set[str] = set()
    for token, _b, _s, cv, at in results:
        if cv == current:
            has_current.add(token)
        elif token not in newest or float(at) > newest[token][1]:
            newest[token] = (cv, float(at))
    return {t: current if t in has_current else newest[t][0] for t in has_current | set(newest)}


def members_hash(tokens: list[str]) -> str:
    return hashlib.sha256('\n'.join(sorted(tokens)).encode()).hexdigest()[:16]


def _better(behavior: BehaviorParameters, score: float, best: tuple[BehaviorParameters, float] | None) -> bool:
    """Whether ``behavior`` scoring ``score`` replaces ``best`` as a record's best: a higher score wins; of
    equal scores the default, then the lower value hash. Why a key and not the first seen: results arrive in
    the order the workers finish, so "the first of tied scores" changed a record's best between runs."""
    if best is None or score != best[1]:
        return best is None or score > best[1]
    return _tie_key(behavior) < _tie_key(best[0])


def _tie_key(behavior: BehaviorParameters) -> tuple[bool, str]:
    return behavior.value_hash != get_preset('default').value_hash, behavior.value_hash


def _field(path: Path, name: str, value, parse):
    """``parse(value)`` of one stored field, or a DataError naming the memory file and the field.

    Why: a memory that SQLite reads fine can still hold values no writer of this code stores (an edited
    file, another program's rows); each is refused by name instead of a traceback or a silently wrong view."""
    try:
        return parse(value)
    except (ValueError, TypeError, KeyError, LiloError) as err:  # a JSON error is a ValueError
        shown = repr(value if not isinstance(value, (bytes, str)) or len(value) <= 40 else value[:40])
        raise DataError(f'memory {path}: {name} = {shown} is not valid ({err})') from None


def _text(value) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError('a non-empty text is needed')
    return value


def _count(low: int, high: int | None = None):
    """A parser of a whole number in [low, high] stored as text (SQLite may hand back an int)."""

    def parse(value) -> int:
        if isinstance(value, bool) or not isinstance(value, (str, int)):
            raise TypeError(f'a whole number is needed, got {type(value).__name__}')
        n = int(value)
        if n < low or (high is not None and n > high):
            raise ValueError(f'outside [{low}, {"inf" if high is None else high}]')
        return n

    return parse


def _eps(value) -> float:
    """The stored DBSCAN radius: a finite cosine distance in (0, 2] (a NaN radius matches no neighbour, so
    every query would leave its cluster)."""
    eps = float(value)
    if not (math.isfinite(eps) and 0.0 < eps <= 2.0):
        raise ValueError('a DBSCAN radius is a finite cosine distance in (0, 2]')
    return eps


def _anchor(text, records: int) -> dict:
    """A stored anchor: a JSON object naming a behavior by value hash and identity, chosen over ``rows`` and
    last settled over ``checked`` records (rows <= checked <= the memory's records)."""
    anchor = json.loads(text)
    if not isinstance(anchor, dict) or set(anchor) != {'behavior', 'identity', 'rows', 'checked'}:
        raise ValueError('a JSON object with behavior, identity, rows and checked is needed')
    if not all(isinstance(anchor[k], str) and anchor[k] for k in ('behavior', 'identity')):
        raise ValueError('behavior and identity must be non-empty strings')
    anchor['checked'] = _count(0, records)(anchor['checked'])
    anchor['rows'] = _count(0, anchor['checked'])(anchor['rows'])
    return anchor


def _score(value) -> float:
    """A stored CLS-NR of an ``ok`` result: a finite number in [0, 100]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value <= 100.0):
        raise ValueError('an ok result holds a CLS-NR in [0, 100]')
    return float(value)


def _behavior(text) -> BehaviorParameters:
    return BehaviorParameters.from_dict(json.loads(text), source='behavior')


def _tokens(text) -> list[str]:
    tokens = json.loads(text)
    if not isinstance(tokens, list) or not all(isinstance(t, str) for t in tokens):
        raise ValueError('a JSON list of scenario tokens is needed')
    return tokens


def _finite(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError('a finite number is needed')
    return float(value)


def _optional_score(value) -> float | None:
    return None if value is None else _score(value)


def _cluster_row(path: Path, c) -> ClusterInfo:
    (cid, size, mh, emh, pj, gain, dval, pval, tt, vt, _updated) = c
    where = f'clusters row {cid}'
    return ClusterInfo(
        cid,
        size,
        mh,
        emh,
        _field(path, f'{where}: proven_json', pj, _behavior) if pj else None,
        _field(path, f'{where}: proven_gain', gain, _finite),
        _field(path, f'{where}: default_val_score', dval, _optional_score),
        _field(path, f'{where}: proven_val_score', pval, _optional_score),
        _field(path, f'{where}: tuning_tokens', tt, _tokens),
        _field(path, f'{where}: validation_tokens', vt, _tokens),
    )
