"""Run a trained encoder on scene tensors: the embedding the memory stores and the predicted type.

This is what the encoder node wraps: ``SceneEmbedder(path).embed(scene_tensors)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lilo_encoder.checkpoint import EncoderCheckpoint, load_checkpoint
from lilo_perception.scene_tensors import ARRAY_KEYS, SceneTensors


def stack_tensors(scenes: list[SceneTensors]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([getattr(s, k) for s in scenes])) for k in ARRAY_KEYS}


class SceneEmbedder:
    def __init__(self, checkpoint: Path | EncoderCheckpoint | None = None, threads: int | None = None):
        self.ckpt = checkpoint if isinstance(checkpoint, EncoderCheckpoint) else load_checkpoint(checkpoint)
        self.ckpt.model.eval()
        torch.set_num_threads(int(threads or self.ckpt.config.training.threads))

    @property
    def perception(self):
        """The perception config the encoder was trained with (build its input tensors with it)."""
        return self.ckpt.perception

    @torch.inference_mode()
    def embed_batch(self, batch: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray]:
        """L2-normalised embeddings (B, D) and class probabilities (B, C)."""
        z, logits = self.ckpt.model(batch)
        return F.normalize(z, dim=-1).numpy(), torch.softmax(logits, dim=-1).numpy()

    def embed(self, scene: SceneTensors) -> np.ndarray:
        return self.embed_batch(stack_tensors([scene]))[0][0]

    def classify(self, scene: SceneTensors) -> tuple[str, float]:
        probs = self.embed_batch(stack_tensors([scene]))[1][0]
        k = int(np.argmax(probs))
        return self.ckpt.classes[k], float(probs[k])
