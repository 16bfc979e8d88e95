"""The reasoner's inputs for a logged scene: its motion description and its scene embedding.

What the perception and encoder nodes publish in the graph, computed directly from a scenario in a dataset
folder (the CLI, the benchmark and the stand-in memory builder).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError, DataError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, load_scenario
from lilo_encoder.checkpoint import EncoderCheckpoint
from lilo_encoder.inference import SceneEmbedder
from lilo_perception.motion_description import describe_scene
from lilo_perception.scene_tensors import scenario_tensors


@dataclass(frozen=True)
class Scene:
    token: str
    scenario_type: str
    iteration: int
    description: str
    embedding: np.ndarray


class SceneSource:
    """Scenes of one split of a dataset folder, embedded with one encoder checkpoint (default: packaged)."""

    def __init__(
        self, data_dir: str | Path, split: str, checkpoint: Path | EncoderCheckpoint | None = None, threads: int = 1
    ):
        self.data_dir, self.split = Path(data_dir), split
        self.maps_root = maps_root(self.data_dir)
        self.embedder = SceneEmbedder(checkpoint, threads=threads)

    def refs(self, per_type: int | None = None, tokens: list[str] | None = None) -> list[ScenarioRef]:
        """The split's scenarios; with ``tokens``, exactly those (a split's unreadable logs come as entries of
        their own whatever the filter: they are named when a token is not found, it may be in one of them)."""
        refs = load_split(self.data_dir, self.split, per_type=per_type, tokens=tokens)
        if tokens:
            unreadable = [Path(r.db_path).name for r in refs if r.token not in tokens]
            refs = [r for r in refs if r.token in tokens]
            missing = sorted(set(tokens) - {r.token for r in refs})
            if missing:
                also = f' (unreadable logs: {", ".join(unreadable)})' if unreadable else ''
                raise DataError(
                    f'{self.data_dir} split {self.split}: no scenario with token {", ".join(missing)}{also}'
                )
        return refs

    def scenes(self, ref: ScenarioRef, iterations: tuple[int, ...] = (0,)) -> list[Scene]:
        """The scene at each of ``iterations``; ConfigError for one outside the scenario."""
        scenario = load_scenario(ref, self.maps_root)
        cfg = self.embedder.perception
        out = []
        for it in iterations:
            if not -scenario.history_len <= it < scenario.num_iterations:
                raise ConfigError(
                    f'scenario {ref.token}: iteration {it} outside [{-scenario.history_len}, '
                    f'{scenario.num_iterations - 1}]'
                )
            tensors = scenario_tensors(scenario, it, cfg)
            out.append(
                Scene(ref.token, ref.scenario_type, it, describe_scene(tensors, cfg), self.embedder.embed(tensors))
            )
        return out
