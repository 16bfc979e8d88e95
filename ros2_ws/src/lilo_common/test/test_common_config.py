"""The one config loader refuses bad types, NaN/inf, out-of-bounds values and unknown keys, naming the key."""

from dataclasses import dataclass
from typing import ClassVar

import pytest

from lilo_common.config import Config, setting
from lilo_common.errors import ConfigError


@dataclass(frozen=True)
class Example(Config):
    SOURCE: ClassVar[str] = 'example config'
    radius: float = setting(80.0, low=0.0, low_open=True)
    epochs: int = setting(10, low=1)
    seed: int = setting(0)
    eps: float | None = setting(None, low=0.0, high=2.0, low_open=True)
    offsets: tuple[float, ...] = setting((-1.0, 1.0), low=-5.0, high=5.0)
    backend: str = setting('llama_cpp', choices=('llama_cpp', 'openai'))
    fast: bool = setting(False)


def test_defaults_and_coercion():
    cfg = Example.from_dict({'epochs': 3.0, 'offsets': [1, 2]})
    assert cfg.epochs == 3 and isinstance(cfg.epochs, int)
    assert cfg.offsets == (1.0, 2.0) and cfg.eps is None
    assert Example.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize(
    ('data', 'message'),
    [
        ({'radius': float('nan')}, 'radius must be finite'),
        ({'radius': float('inf')}, 'radius must be finite'),
        ({'radius': 0.0}, r'radius = 0.0 is below its minimum 0.0 \(exclusive\)'),
        ({'epochs': 2.5}, 'epochs must be a whole number'),
        ({'seed': 'abc'}, 'seed must be a number'),
        ({'epochs': True}, 'epochs must be a number'),
        ({'eps': 3.0}, 'eps = 3.0 is above its maximum 2.0'),
        ({'offsets': 5}, 'offsets must be a list'),
        ({'offsets': [1.0, 9.0]}, r'offsets\[1\] = 9.0 is above'),
        ({'backend': 'gpt'}, 'backend must be one of llama_cpp, openai'),
        ({'fast': 1}, 'fast must be true or false'),
        ({'radiuss': 1.0}, 'unknown key'),
        ({'radius': None}, 'radius must be set'),
    ],
)
def test_bad_values_are_refused_with_the_key(data, message):
    with pytest.raises(ConfigError, match=f'^cfg.yaml: .*{message}'):
        Example.from_dict(data, source='cfg.yaml')


def test_yaml_files(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('example:\n  epochs: 4\n')
    assert Example.from_yaml(good, section='example').epochs == 4
    bad = tmp_path / 'bad.yaml'
    bad.write_text('[1, 2]\n')
    with pytest.raises(ConfigError, match=r'bad.yaml: expected a mapping'):
        Example.from_yaml(bad)
    with pytest.raises(ConfigError, match='cannot read'):
        Example.from_yaml(tmp_path / 'missing.yaml')
    (tmp_path / 'broken.yaml').write_text('a: [\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        Example.from_yaml(tmp_path / 'broken.yaml')
