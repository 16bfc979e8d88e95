"""The reasoner's inputs for a logged scene: its motion description and its scene embedding.

What the perception and encoder nodes publish in the graph, computed directly from a scenario in a dataset
folder (the CLI, the benchmark and the stand-in memory builder).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import DataError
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
        refs = load_split(self.data_dir, self.split, per_type=per_type, tokens=tokens)
        if tokens:
            missing = sorted(set(tokens) - {r.token for r in refs})
            if missing:
                raise DataError(f'{self.data_dir} split {self.split}: no scenario with token {", ".join(missing)}')
        return refs

    def scenes(self, ref: ScenarioRef, iterations: tuple[int, ...] = (0,)) -> list[Scene]:
        scenario = load_scenario(ref, self.maps_root)
        cfg = self.embedder.perception
        out = []
        for it in iterations:
            tensors = scenario_tensors(scenario, it, cfg)
            out.append(
                Scene(ref.token, ref.scenario_type, it, describe_scene(tensors, cfg), self.embedder.embed(tensors))
            )
        return out
