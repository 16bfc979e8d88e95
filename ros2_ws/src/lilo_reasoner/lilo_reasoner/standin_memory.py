"""A stand-in memory built from real closed-loop records, until lilo_memory's bank lands.

``lilo reasoner standin`` evaluates a few presets (``pdm_closed:<preset>``, the real simulator and CLS-NR)
on a learning split, embeds each scenario's first frame with the packaged scene encoder and stores, per
scenario, the embedding, the motion description and every preset's score in one JSON file. A look-up is
exact cosine k-NN over the stored embeddings; clusters are DBSCAN over them (cosine, computed when the file
is loaded), and a cluster's proven behavior is the preset with the best mean score over its members when that
beats the default's mean (the real memory validates on held-back members; the stand-in has too few).

The reasoner's CLI and benchmark take either file: :func:`load_memory` opens a stand-in JSON file or a real
lilo_memory bank (SQLite), and :func:`retrieval_for` looks a scene up in either; a bank's scenes are embedded
with the bank's own encoder checkpoint (``checkpoint``), a stand-in's with the packaged one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.atomic import write_text_atomic
from lilo_common.errors import DataError
from lilo_memory.retrieval import Neighbour, Retrieval
from lilo_planner.behavior import BehaviorParameters, get_preset

FORMAT = 'lilo-reasoner-standin/1'
DBSCAN_EPS = 0.15  # cosine distance
DBSCAN_MIN_SAMPLES = 2


@dataclass(frozen=True)
class Experience:
    experience_id: str
    scenario_token: str
    scenario_type: str
    embedding: np.ndarray
    description: str
    scores: dict[str, float]  # preset name -> CLS-NR (0-100)

    def best(self, presets: tuple[str, ...]) -> str:
        """The best-scoring preset (the earlier preset on ties, so the default wins a draw)."""
        return max(presets, key=lambda p: (self.scores[p], -presets.index(p)))


class StandinMemory:
    checkpoint = None  # its embeddings come from the packaged encoder

    def __init__(self, experiences: list[Experience], presets: tuple[str, ...], source: str = 'stand-in memory'):
        if not experiences:
            raise DataError(f'{source}: no experiences')
        if presets[0] != 'default':
            raise DataError(f'{source}: the first evaluated preset must be default, got {presets[0]!r}')
        self.experiences = experiences
        self.presets = presets
        self.matrix = np.stack([e.embedding for e in experiences]).astype(np.float64)
        self.labels = self._cluster()
        self.proven: dict[int, tuple[BehaviorParameters, float]] = self._prove()

    def _cluster(self) -> np.ndarray:
        from sklearn.cluster import DBSCAN

        if len(self.experiences) < DBSCAN_MIN_SAMPLES:
            return np.full(len(self.experiences), -1)
        db = DBSCAN(eps=DBSCAN_EPS, min_samples=DBSCAN_MIN_SAMPLES, metric='cosine', algorithm='brute')
        return db.fit(self.matrix).labels_

    def _prove(self) -> dict[int, tuple[BehaviorParameters, float]]:
        proven = {}
        for k in sorted(set(self.labels.tolist()) - {-1}):
            members = [e for e, label in zip(self.experiences, self.labels, strict=True) if label == k]
            means = {p: float(np.mean([e.scores[p] for e in members])) for p in self.presets}
            best = max(self.presets, key=lambda p: (means[p], -self.presets.index(p)))
            if means[best] > means['default']:
                proven[k] = (get_preset(best), means[best] - means['default'])
        return proven

    def retrieve(self, embedding: np.ndarray, k: int = 8, exclude_token: str | None = None) -> Retrieval:
        """The k nearest experiences (cosine), the cluster of the nearest core-distance neighbour."""
        z = np.asarray(embedding, dtype=np.float64)
        z = z / max(np.linalg.norm(z), 1e-12)
        dist = 1.0 - self.matrix @ z
        order = [int(i) for i in np.argsort(dist, kind='stable') if self.experiences[i].scenario_token != exclude_token]
        neighbours = []
        for i in order[:k]:
            e = self.experiences[i]
            best = e.best(self.presets)
            neighbours.append(
                Neighbour(
                    e.experience_id,
                    e.scenario_token,
                    e.scenario_type,
                    float(dist[i]),
                    int(self.labels[i]),
                    get_preset(best),
                    e.scores[best],
                    e.scores['default'],
                    e.description,
                )
            )
        cluster = -1
        if order and dist[order[0]] <= DBSCAN_EPS:
            cluster = int(self.labels[order[0]])
        proven, gain = self.proven.get(cluster, (None, 0.0))
        return Retrieval(tuple(neighbours), cluster, proven, gain)

    # --- file -----------------------------------------------------------------------------------------

    def to_json(self) -> dict:
        return {
            'format': FORMAT,
            'presets': list(self.presets),
            'experiences': [
                {
                    'experience_id': e.experience_id,
                    'scenario_token': e.scenario_token,
                    'scenario_type': e.scenario_type,
                    'embedding': [round(float(v), 6) for v in e.embedding],
                    'description': e.description,
                    'scores': e.scores,
                }
                for e in self.experiences
            ],
        }

    def save(self, path: Path) -> None:
        write_text_atomic(Path(path), json.dumps(self.to_json(), indent=1) + '\n')

    @classmethod
    def load(cls, path: str | Path) -> StandinMemory:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as err:
            raise DataError(f'{path}: cannot read the memory file ({err.strerror or err})') from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:  # random bytes are not UTF-8 text either
            raise DataError(f'{path}: not a JSON stand-in memory ({err})') from None
        if not isinstance(data, dict) or data.get('format') != FORMAT:
            raise DataError(f'{path}: not a stand-in memory file (expected "format": "{FORMAT}")')
        try:
            presets = tuple(data['presets'])
            experiences = [
                Experience(
                    str(r['experience_id']),
                    str(r['scenario_token']),
                    str(r['scenario_type']),
                    np.asarray(r['embedding'], dtype=np.float64),
                    str(r['description']),
                    {p: float(r['scores'][p]) for p in presets},
                )
                for r in data['experiences']
            ]
        except (KeyError, TypeError, ValueError) as err:
            raise DataError(f'{path}: malformed experience record ({type(err).__name__}: {err})') from None
        return cls(experiences, presets, str(path))


class BankMemory:
    """A lilo_memory bank, opened read-only, behind the stand-in's look-up interface."""

    def __init__(self, path: Path):
        from lilo_memory.bank import MemoryBank
        from lilo_memory.operations import embedder_for

        self.bank = MemoryBank.open(path, readonly=True)
        # the bank's own encoder, loaded once; refused, naming it, if the file is missing or changed
        self.checkpoint = embedder_for(self.bank).ckpt

    def retrieve(self, embedding: np.ndarray, k: int = 8, exclude_token: str | None = None) -> Retrieval:
        return self.bank.search(embedding, k, self.bank.encoder_hash, exclude=exclude_token)


def load_memory(path: str | Path) -> StandinMemory | BankMemory:
    """A stand-in JSON memory or a real memory bank (SQLite), by the file's first bytes."""
    path = Path(path)
    try:
        with path.open('rb') as f:
            head = f.read(16)
    except OSError as err:
        raise DataError(f'{path}: cannot read the memory file ({err.strerror or err})') from None
    return BankMemory(path) if head == b'SQLite format 3\x00' else StandinMemory.load(path)


def retrieval_for(
    memory: StandinMemory | BankMemory, embedding: np.ndarray, k: int, exclude_token: str | None = None
) -> Retrieval:
    """THE look-up of the reasoner's CLI and benchmark (the scene itself is left out of its neighbours)."""
    return memory.retrieve(embedding, k, exclude_token)


def build_standin(
    source, presets: tuple[str, ...], per_type: int | None, eval_dir: Path, workers: int | None = None, refs=None
) -> StandinMemory:
    """Evaluate ``presets`` (default first) on ``source``'s split and embed each scenario's first frame.

    ``source`` is a :class:`lilo_reasoner.scenes.SceneSource` (``refs``: a subset of its scenarios instead of
    ``per_type`` of each type); results are cached under ``eval_dir/<preset>`` (``lilo eval``'s layout,
    resumed), so a rebuild only simulates what is new.
    """
    from lilo_sim_bridge.evaluation import evaluate
    from lilo_sim_bridge.evaluation.results import to_percent

    if presets[0] != 'default':
        presets = ('default', *[p for p in presets if p != 'default'])
    for p in presets:
        get_preset(p)  # unknown names fail before any simulation
    refs = source.refs(per_type=per_type) if refs is None else refs
    scores: dict[str, dict[str, float]] = {}
    for p in presets:
        summary = evaluate(
            f'pdm_closed:{p}',
            refs,
            source.maps_root,
            workers=workers,
            out=Path(eval_dir) / p,
            resume=True,
            split=source.split,
            progress=False,
        )
        for token, r in summary['scenarios'].items():
            if r['score'] is not None:
                scores.setdefault(token, {})[p] = to_percent(float(r['score']))
    experiences = []
    for ref in refs:
        if len(scores.get(ref.token, {})) != len(presets):
            continue  # a failed simulation: no complete record
        (scene,) = source.scenes(ref)
        experiences.append(
            Experience(
                f'{source.split}/{ref.token}',
                ref.token,
                ref.scenario_type,
                scene.embedding,
                scene.description,
                scores[ref.token],
            )
        )
    return StandinMemory(experiences, presets, f'{source.data_dir} split {source.split}')
