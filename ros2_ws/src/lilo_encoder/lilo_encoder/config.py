"""Encoder configuration: model, loss, features, training and evaluation sections of ``encoder.yaml``.

Each section is a frozen dataclass; unknown or missing keys and bad values raise :class:`ConfigError`
(a section's ``OPTIONAL_KEYS``, added after checkpoints existed, may be missing: they default to off).
``SCHEMA_VERSION`` is the version of the checkpoint layout and of the model section's meaning; bump it
whenever the model code changes in a way that old weights no longer fit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import ClassVar

import yaml

from lilo_common.errors import ConfigError

SCHEMA_VERSION = 1


def _section(cls, data, name: str, source: str):
    if not isinstance(data, dict):
        raise ConfigError(f'{source}: section {name!r} must be a mapping, got {type(data).__name__}')
    known = {f.name for f in fields(cls)}
    optional = getattr(cls, 'OPTIONAL_KEYS', frozenset())
    unknown, missing = sorted(set(data) - known), sorted(known - set(data) - optional)
    if unknown:
        raise ConfigError(f'{source}: unknown key(s) in {name!r}: {", ".join(unknown)}')
    if missing:
        raise ConfigError(f'{source}: missing key(s) in {name!r}: {", ".join(missing)}')
    try:
        return cls(**data)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{source}: bad value in {name!r}: {err}') from err


def _positive(obj, *names):
    for n in names:
        v = getattr(obj, n)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v <= 0:
            raise ValueError(f'{n} must be a positive number, got {v!r}')


@dataclass(frozen=True)
class ModelConfig:
    d_model: int = 64
    embed_dim: int = 64
    lstm_hidden: int = 64
    polyline_hidden: int = 64
    num_layers: int = 2
    num_heads: int = 4
    ff_dim: int = 128
    dropout: float = 0.1

    def __post_init__(self):
        _positive(self, 'd_model', 'embed_dim', 'lstm_hidden', 'polyline_hidden', 'num_layers', 'num_heads', 'ff_dim')
        if self.d_model % self.num_heads:
            raise ValueError(f'd_model ({self.d_model}) must be divisible by num_heads ({self.num_heads})')
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f'dropout must be in [0, 1), got {self.dropout}')


@dataclass(frozen=True)
class LossConfig:
    #: Keys added after the first checkpoints; absent (older checkpoint or YAML) means the default, i.e. off.
    OPTIONAL_KEYS: ClassVar[frozenset] = frozenset(
        {'contrastive_weight', 'contrastive_temperature', 'contrastive_drop'}
    )
    lambda_cls: float = 0.5
    margin_pos: float = 0.1
    margin_neg: float = 1.0
    aux_weight: float = 0.0
    contrastive_weight: float = 0.0
    contrastive_temperature: float = 0.2
    contrastive_drop: float = 0.2

    def __post_init__(self):
        if self.lambda_cls < 0 or self.aux_weight < 0 or self.contrastive_weight < 0:
            raise ValueError(
                f'lambda_cls, aux_weight and contrastive_weight must be >= 0, got '
                f'{self.lambda_cls}, {self.aux_weight}, {self.contrastive_weight}'
            )
        _positive(self, 'contrastive_temperature')
        if not 0.0 <= self.contrastive_drop < 1.0:
            raise ValueError(f'contrastive_drop must be in [0, 1), got {self.contrastive_drop}')
        if not 0.0 <= self.margin_pos < self.margin_neg <= 2.0:
            raise ValueError(f'need 0 <= margin_pos < margin_neg <= 2, got {self.margin_pos}, {self.margin_neg}')


@dataclass(frozen=True)
class FeatureConfig:
    iterations: tuple[int, ...] = (0, 10, 20, 30)

    def __post_init__(self):
        its = tuple(int(i) for i in self.iterations)
        if not its or min(its) < 0:
            raise ValueError(f'iterations must be a non-empty list of iterations >= 0, got {self.iterations}')
        object.__setattr__(self, 'iterations', its)


@dataclass(frozen=True)
class TrainingConfig:
    seed: int = 0
    epochs: int = 60
    batch_size: int = 64
    learning_rate: float = 0.002
    weight_decay: float = 0.0001
    val_fraction: float = 0.2
    patience: int = 8
    threads: int = 1

    def __post_init__(self):
        _positive(self, 'epochs', 'batch_size', 'learning_rate', 'patience', 'threads')
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f'val_fraction must be in (0, 1), got {self.val_fraction}')


@dataclass(frozen=True)
class EvaluationConfig:
    knn_k: int = 5
    dbscan_min_samples: int = 5
    dbscan_eps: float | None = None
    projection: str = 'pca'

    def __post_init__(self):
        _positive(self, 'knn_k', 'dbscan_min_samples')
        if self.dbscan_eps is not None:
            _positive(self, 'dbscan_eps')
        if self.projection not in ('pca', 'tsne'):
            raise ValueError(f"projection must be 'pca' or 'tsne', got {self.projection!r}")


@dataclass(frozen=True)
class EncoderConfig:
    scenario_types: tuple[str, ...]
    lifelong_types: tuple[str, ...]
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    schema_version: int = SCHEMA_VERSION

    def to_dict(self) -> dict:
        d = asdict(self)
        d['scenario_types'] = list(self.scenario_types)
        d['lifelong_types'] = list(self.lifelong_types)
        d['features']['iterations'] = list(self.features.iterations)
        return d

    @classmethod
    def from_dict(cls, data: dict, source: str = 'encoder config') -> EncoderConfig:
        if not isinstance(data, dict):
            raise ConfigError(f'{source}: expected a mapping, got {type(data).__name__}')
        sections = {
            'model': ModelConfig,
            'loss': LossConfig,
            'features': FeatureConfig,
            'training': TrainingConfig,
            'evaluation': EvaluationConfig,
        }
        known = set(sections) | {'scenario_types', 'lifelong_types', 'schema_version'}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) {", ".join(unknown)}')
        version = data.get('schema_version')
        if version != SCHEMA_VERSION:
            raise ConfigError(
                f'{source}: schema_version {version!r} does not match the code (expected {SCHEMA_VERSION})'
            )
        types = data.get('scenario_types')
        if not isinstance(types, list) or not types or len(set(types)) != len(types):
            raise ConfigError(f'{source}: scenario_types must be a non-empty list of distinct names')
        lifelong = data.get('lifelong_types') or []
        stray = sorted(set(lifelong) - set(types))
        if stray:
            raise ConfigError(f'{source}: lifelong_types not in scenario_types: {", ".join(stray)}')
        parts = {name: _section(c, data.get(name), name, source) for name, c in sections.items()}
        return cls(tuple(types), tuple(lifelong), **parts)


def default_config_path() -> Path:
    return Path(str(resources.files('lilo_encoder') / 'config' / 'encoder.yaml'))


def load_config(path: str | Path | None = None) -> EncoderConfig:
    path = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ConfigError(f'cannot read encoder config {path}: {err}') from err
    except yaml.YAMLError as err:
        raise ConfigError(f'encoder config {path} is not valid YAML: {err}') from err
    return EncoderConfig.from_dict(data, source=str(path))
