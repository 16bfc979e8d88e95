"""Encoder configuration: model, loss, features, training and evaluation sections of ``encoder.yaml``.

Each section is a :class:`lilo_common.config.Config` (bounds and finiteness in the field metadata); unknown
or missing keys and bad values — NaN, infinity, 2.5 epochs, a negative weight decay, a seed 'abc' — raise
:class:`ConfigError` (a section's ``OPTIONAL_KEYS``, added after checkpoints existed, may be missing: they
default to off).
``SCHEMA_VERSION`` is the version of the checkpoint layout and of the model section's meaning; bump it
whenever the model code changes in a way that old weights no longer fit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import ClassVar

import yaml

from lilo_common.config import Config, setting
from lilo_common.errors import ConfigError

SCHEMA_VERSION = 1


def _section(cls, data, name: str, source: str):
    if not isinstance(data, dict):
        raise ConfigError(f'{source}: section {name!r} must be a mapping, got {type(data).__name__}')
    known = {f.name for f in fields(cls)}
    optional = getattr(cls, 'OPTIONAL_KEYS', frozenset())
    missing = sorted(known - set(data) - optional)
    if missing:
        raise ConfigError(f'{source}: missing key(s) in {name!r}: {", ".join(missing)}')
    return cls.from_dict(data, source=f'{source}: {name}')


@dataclass(frozen=True)
class ModelConfig(Config):
    SOURCE: ClassVar[str] = 'encoder config: model'

    d_model: int = setting(64, low=1, high=4096, doc='token width of the Transformer')
    embed_dim: int = setting(64, low=1, high=4096, doc='dimension of the scene embedding z')
    lstm_hidden: int = setting(64, low=1, high=4096, doc='agent / ego history LSTM hidden size')
    polyline_hidden: int = setting(64, low=1, high=4096, doc='per-point MLP width before the max-pool')
    num_layers: int = setting(2, low=1, high=64, doc='Transformer encoder layers')
    num_heads: int = setting(4, low=1, high=64, doc='attention heads')
    ff_dim: int = setting(128, low=1, high=16384, doc='Transformer feed-forward width')
    dropout: float = setting(0.1, low=0.0, high=1.0, high_open=True, doc='dropout probability')

    def validate(self) -> None:
        if self.d_model % self.num_heads:
            raise ConfigError(
                f'{self.SOURCE}: d_model ({self.d_model}) must be divisible by num_heads ({self.num_heads})'
            )


@dataclass(frozen=True)
class LossConfig(Config):
    SOURCE: ClassVar[str] = 'encoder config: loss'
    #: Keys added after the first checkpoints; absent (older checkpoint or YAML) means the default, i.e. off.
    OPTIONAL_KEYS: ClassVar[frozenset] = frozenset(
        {'contrastive_weight', 'contrastive_temperature', 'contrastive_drop'}
    )
    lambda_cls: float = setting(0.5, low=0.0, high=1000.0, doc='weight of the cross-entropy term')
    margin_pos: float = setting(0.1, low=0.0, high=2.0, doc='m_p: free cosine distance to the own prototype')
    margin_neg: float = setting(1.0, low=0.0, high=2.0, doc='m_n: other prototypes pushed at least this far')
    aux_weight: float = setting(0.0, low=0.0, high=1000.0, doc='scene-statistics read-back weight (0: off)')
    contrastive_weight: float = setting(0.0, low=0.0, high=1000.0, doc='instance-contrastive weight (0: off)')
    contrastive_temperature: float = setting(0.2, low=0.0, high=100.0, low_open=True, doc='NT-Xent temperature')
    contrastive_drop: float = setting(0.2, low=0.0, high=1.0, high_open=True, doc='rows dropped in the view')

    def validate(self) -> None:
        if not self.margin_pos < self.margin_neg:
            raise ConfigError(f'{self.SOURCE}: need margin_pos < margin_neg, got {self.margin_pos}, {self.margin_neg}')


@dataclass(frozen=True)
class FeatureConfig(Config):
    SOURCE: ClassVar[str] = 'encoder config: features'

    iterations: tuple[int, ...] = setting((0, 10, 20, 30), low=0, high=100_000, doc='iterations per scenario')

    def validate(self) -> None:
        if not self.iterations:
            raise ConfigError(f'{self.SOURCE}: iterations must be a non-empty list')


@dataclass(frozen=True)
class TrainingConfig(Config):
    SOURCE: ClassVar[str] = 'encoder config: training'

    seed: int = setting(0, low=0, high=2**32 - 1, doc='torch and data-split seed')
    epochs: int = setting(60, low=1, high=100_000, doc='maximum epochs (early stopping usually ends sooner)')
    batch_size: int = setting(64, low=1, high=1_000_000, doc='frames per batch')
    learning_rate: float = setting(0.002, low=0.0, high=10.0, low_open=True, doc='AdamW learning rate')
    weight_decay: float = setting(0.0001, low=0.0, high=10.0, doc='AdamW weight decay')
    val_fraction: float = setting(0.2, low=0.0, high=1.0, low_open=True, high_open=True, doc='held-out scenarios')
    patience: int = setting(8, low=1, high=100_000, doc='epochs without improvement before stopping')
    threads: int = setting(1, low=1, high=256, doc='torch CPU threads')


@dataclass(frozen=True)
class EvaluationConfig(Config):
    SOURCE: ClassVar[str] = 'encoder config: evaluation'

    knn_k: int = setting(5, low=1, high=10_000, doc='neighbours for the kNN accuracy')
    dbscan_min_samples: int = setting(5, low=1, high=10_000, doc='DBSCAN min_samples')
    dbscan_eps: float | None = setting(None, low=0.0, high=2.0, low_open=True, doc='None: the k-distance knee')
    projection: str = setting('pca', choices=('pca', 'tsne'), doc='2-D projection of the report figure')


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

    def class_order(self, labels) -> list[str]:
        """The classifier's class order for these labels: the config's order, then any other labels, sorted."""
        present = set(labels)
        known = [t for t in self.scenario_types if t in present]
        return known + sorted(present - set(known))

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
        for key, names in (('scenario_types', types), ('lifelong_types', lifelong)):
            bad = [t for t in names if not isinstance(t, str) or not t or t != t.strip()]  # .nan, 3, '', ' x'
            if bad:
                raise ConfigError(f'{source}: {key} must be names (non-empty strings), got {bad[0]!r}')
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
