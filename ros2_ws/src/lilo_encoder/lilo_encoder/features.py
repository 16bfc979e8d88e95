"""Training features: scene tensors of a few frames per scenario, computed once and cached as ``.npz``.

A :class:`FeatureSet` holds the stacked perception arrays (one row per frame), the scenario type of each
row, the scenario token and the iteration it was taken at. :func:`extract_features` builds one from
scenarios; :func:`load_or_extract` caches it under a file name derived from everything that determines its
content (the split's database files, the type filter, the perception config and the iterations), so a
changed input never reuses a stale cache. The cache is a plain ``np.savez_compressed`` file (no pickle).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lilo_common.atomic import atomic_path
from lilo_common.errors import DataError
from lilo_perception.config import PerceptionConfig
from lilo_perception.scene_tensors import ARRAY_KEYS, SceneTensors, scenario_tensors

CACHE_VERSION = 1


@dataclass
class FeatureSet:
    arrays: dict[str, np.ndarray]  # ARRAY_KEYS -> (S, ...)
    labels: np.ndarray  # (S,) scenario type names
    tokens: np.ndarray  # (S,) scenario tokens
    iterations: np.ndarray  # (S,) int

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, idx) -> FeatureSet:
        idx = np.asarray(idx)
        return FeatureSet(
            {k: v[idx] for k, v in self.arrays.items()}, self.labels[idx], self.tokens[idx], self.iterations[idx]
        )

    def batch(self, idx=None) -> dict[str, torch.Tensor]:
        """Torch tensors of rows ``idx`` (all rows when None), the model's input dict."""
        sel = slice(None) if idx is None else np.asarray(idx)
        return {k: torch.from_numpy(np.ascontiguousarray(v[sel])) for k, v in self.arrays.items()}

    def save(self, path: Path) -> None:
        with atomic_path(path) as tmp:
            np.savez_compressed(
                tmp,
                labels=self.labels.astype(str),
                tokens=self.tokens.astype(str),
                iterations=self.iterations,
                **self.arrays,
            )

    @classmethod
    def load(cls, path: Path) -> FeatureSet:
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in (*ARRAY_KEYS, 'labels', 'tokens', 'iterations') if k not in data]
                if missing:
                    raise DataError(f'feature cache {path} lacks {", ".join(missing)}; delete it to rebuild')
                return cls({k: data[k] for k in ARRAY_KEYS}, data['labels'], data['tokens'], data['iterations'])
        except (OSError, ValueError) as err:
            raise DataError(f'cannot read feature cache {path}: {err}') from err

    @classmethod
    def from_tensors(cls, rows: list[tuple[SceneTensors, str, str, int]]) -> FeatureSet:
        if not rows:
            raise DataError('no frames to build features from (empty dataset or type filter)')
        arrays = {k: np.stack([getattr(r[0], k) for r in rows]) for k in ARRAY_KEYS}
        return cls(
            arrays,
            np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows], dtype=np.int64),
        )


def extract_features(
    scenarios: Iterable,
    perception: PerceptionConfig,
    iterations: tuple[int, ...],
    total: int | None = None,
    desc: str = 'features',
) -> FeatureSet:
    """Scene tensors of each scenario at each of ``iterations`` (those past its end are skipped).

    ``scenarios`` may be a lazy iterable (one scenario in memory at a time).
    """
    rows = []
    for scenario in tqdm(scenarios, total=total, desc=desc, unit='scenario', leave=False):
        for it in iterations:
            if it < scenario.num_iterations:
                rows.append(
                    (scenario_tensors(scenario, it, perception), scenario.scenario_type, scenario.token, int(it))
                )
    return FeatureSet.from_tensors(rows)


def _cache_key(db_paths: list[Path], types, per_type, perception: PerceptionConfig, iterations) -> str:
    files = []
    for p in sorted(db_paths):
        st = p.stat()
        files.append([p.name, st.st_size, int(st.st_mtime)])
    blob = json.dumps(
        {
            'v': CACHE_VERSION,
            'files': files,
            'types': sorted(types) if types else None,
            'per_type': per_type,
            'perception': perception.to_dict(),
            'iterations': list(iterations),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load_or_extract(
    data_dir: Path,
    split: str,
    perception: PerceptionConfig,
    iterations: tuple[int, ...],
    types=None,
    per_type: int | None = None,
    cache_dir: Path | None = None,
) -> FeatureSet:
    """Features of a generated split (``DIR/splits/<split>/*.db``), from the cache when it is current."""
    from lilo_common.dataset import maps_root, split_db_paths
    from lilo_common.nuplan_db.scenario_builder import discover_scenarios, load_scenario

    data_dir = Path(data_dir)
    db_paths = [Path(p) for p in split_db_paths(data_dir, split)]
    key = _cache_key(db_paths, types, per_type, perception, iterations)
    cache_dir = Path(cache_dir) if cache_dir is not None else data_dir / 'cache' / 'encoder'
    path = cache_dir / f'{split}-{key}.npz'
    if path.is_file():
        return FeatureSet.load(path)
    refs = discover_scenarios(db_paths, types=list(types) if types else None, per_type=per_type)
    root = maps_root(data_dir)
    features = extract_features(
        (load_scenario(ref, root) for ref in refs), perception, iterations, total=len(refs), desc=f'features {split}'
    )
    features.save(path)
    return features
