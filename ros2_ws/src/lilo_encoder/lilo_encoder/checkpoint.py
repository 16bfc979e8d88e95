"""Encoder checkpoints: weights plus the configuration they were trained with, as plain tensors and dicts.

Saved with ``torch.save`` of a dict of tensors, lists, strings and numbers (written to a temp file, then
renamed) and loaded with ``torch.load(..., weights_only=True)``. Loading refuses, with a
:class:`ConfigError`, a checkpoint whose schema version differs from the code's, whose stored encoder or
perception config the code cannot parse or does not accept (a NaN radius, say), or whose weights do not fit
the model that config describes; and with a :class:`DataError` one whose class names are not in the order
training gives them (reversed names would silently relabel every prediction).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import torch

from lilo_common.atomic import atomic_path
from lilo_common.errors import ConfigError, DataError
from lilo_encoder.config import SCHEMA_VERSION, EncoderConfig
from lilo_encoder.model import SceneEncoder
from lilo_perception.config import PerceptionConfig

#: The packaged default: pre-trained on the common types only (the lifelong protocol's starting point).
DEFAULT_CHECKPOINT = 'scene_encoder_common.pt'


def default_checkpoint_path() -> Path:
    return Path(str(resources.files('lilo_encoder') / 'checkpoints' / DEFAULT_CHECKPOINT))


@dataclass
class EncoderCheckpoint:
    model: SceneEncoder
    config: EncoderConfig
    perception: PerceptionConfig
    classes: list[str]
    excluded_types: list[str] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)


def save_checkpoint(path: Path, ckpt: EncoderCheckpoint) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        'schema_version': SCHEMA_VERSION,
        'config': ckpt.config.to_dict(),
        'perception': ckpt.perception.to_dict(),
        'classes': list(ckpt.classes),
        'excluded_types': list(ckpt.excluded_types),
        'metrics': {k: float(v) for k, v in ckpt.metrics.items()},
        'state_dict': {k: v.detach().clone().contiguous() for k, v in ckpt.model.state_dict().items()},
    }
    # Written through a file object: torch names the archive's root folder after a path it is given (here a
    # random temp name), so the same weights would give different bytes and a different file hash each save.
    with atomic_path(path) as tmp, open(tmp, 'wb') as f:
        torch.save(blob, f)


def load_checkpoint(path: Path | None = None) -> EncoderCheckpoint:
    """Load a checkpoint (the packaged default when ``path`` is None) into an eval-mode model."""
    path = Path(path) if path is not None else default_checkpoint_path()
    if not path.is_file():
        raise DataError(
            f'encoder checkpoint {path} does not exist'
            + (' (train one with `lilo encoder train`)' if path == default_checkpoint_path() else '')
        )
    try:
        blob = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as err:  # torch raises several types for corrupt or unsafe files
        raise DataError(f'cannot read encoder checkpoint {path}: {err}') from err
    if not isinstance(blob, dict) or 'state_dict' not in blob:
        raise DataError(f'encoder checkpoint {path} is not a LiloDriver encoder checkpoint')
    version = blob.get('schema_version')
    if version != SCHEMA_VERSION:
        raise ConfigError(
            f'encoder checkpoint {path} has schema_version {version!r}, the code expects '
            f'{SCHEMA_VERSION}; retrain it with `lilo encoder train`'
        )
    config = EncoderConfig.from_dict(blob.get('config'), source=f'encoder checkpoint {path}')
    perception = PerceptionConfig.from_dict(blob.get('perception'), source=f'encoder checkpoint {path}')
    classes = list(blob.get('classes') or [])
    excluded = list(blob.get('excluded_types') or [])
    _check_classes(classes, excluded, config, path)
    _check_finite(blob['state_dict'], path)
    model = SceneEncoder(config.model, len(classes))
    try:
        model.load_state_dict(blob['state_dict'], strict=True)
    except RuntimeError as err:
        raise ConfigError(
            f'encoder checkpoint {path}: weights do not match the model its config describes: '
            f'{str(err).splitlines()[0]}'
        ) from err
    model.eval()
    return EncoderCheckpoint(model, config, perception, classes, excluded, dict(blob.get('metrics') or {}))


def _check_finite(state_dict, path: Path) -> None:
    """Weights with NaN or infinity (the prototypes, any layer) would give NaN embeddings and distances for
    every scene, which DBSCAN and retrieval take without a word; refused naming the tensor."""
    if not isinstance(state_dict, dict):
        raise DataError(f'encoder checkpoint {path}: state_dict is not a mapping of tensors')
    for name, tensor in state_dict.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise DataError(f'encoder checkpoint {path}: {name} holds NaN or infinity')


def _check_classes(classes: list, excluded: list, config: EncoderConfig, path: Path) -> None:
    """Training orders the classes by the config (:meth:`EncoderConfig.class_order`); any other order (names
    reversed or shuffled by hand) would relabel every prediction, so it is refused."""
    if not classes or not all(isinstance(c, str) for c in classes) or len(set(classes)) != len(classes):
        raise DataError(f'encoder checkpoint {path}: classes must be distinct scenario type names, got {classes!r}')
    expected = config.class_order(classes)
    if classes != expected:
        raise DataError(
            f'encoder checkpoint {path}: classes are not in the order training gives them '
            f'(the config order {expected}); got {classes}'
        )
    held_out = sorted(set(classes) & set(excluded))
    if held_out:
        raise DataError(f'encoder checkpoint {path}: classes {held_out} are also listed as excluded from training')
