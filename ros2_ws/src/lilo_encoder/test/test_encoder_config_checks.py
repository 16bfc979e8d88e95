"""The perception and encoder configs on the one loader (NaN, infinity, fractional counts, negative weights,
wrong types refused by key) and the checkpoint checks (a NaN perception config, reversed class names)."""

import math
from pathlib import Path

import pytest
import torch

from lilo_common.errors import ConfigError, DataError
from lilo_encoder.checkpoint import default_checkpoint_path, load_checkpoint
from lilo_encoder.config import EncoderConfig, load_config
from lilo_perception.config import PerceptionConfig


@pytest.mark.parametrize(
    ('key', 'value'), [('radius_m', math.nan), ('lead_range_m', math.inf), ('max_lanes', 2.5), ('radius_m', True)]
)
def test_perception_config_refuses_non_finite_and_mistyped_values(key, value):
    with pytest.raises(ConfigError, match=f'perception config: {key}'):
        PerceptionConfig.from_dict({key: value})


@pytest.mark.parametrize(
    ('section', 'key', 'value'),
    [
        ('training', 'learning_rate', math.nan),
        ('training', 'epochs', 2.5),
        ('training', 'weight_decay', -1.0),
        ('loss', 'lambda_cls', math.nan),
        ('training', 'seed', 'abc'),
        ('training', 'batch_size', math.inf),
        ('evaluation', 'dbscan_eps', math.nan),
    ],
)
def test_encoder_config_refuses_each_bad_value_by_key(section, key, value):
    data = load_config().to_dict()
    data[section][key] = value
    with pytest.raises(ConfigError, match=f'{section}: {key}'):
        EncoderConfig.from_dict(data)


def _tampered(tmp_path: Path, edit) -> Path:
    blob = torch.load(default_checkpoint_path(), map_location='cpu', weights_only=True)
    edit(blob)
    path = tmp_path / 'tampered.pt'
    torch.save(blob, path)
    return path


def test_packaged_checkpoints_pass_the_checks():
    for name in ('scene_encoder_common.pt', 'scene_encoder_all.pt'):
        ckpt = load_checkpoint(default_checkpoint_path().with_name(name))
        assert ckpt.classes == ckpt.config.class_order(ckpt.classes)


def test_a_checkpoint_with_a_nan_perception_config_is_refused(tmp_path):
    path = _tampered(tmp_path, lambda b: b['perception'].update(radius_m=math.nan))
    with pytest.raises(ConfigError, match=r'tampered\.pt: radius_m must be finite'):
        load_checkpoint(path)


def test_a_checkpoint_with_reversed_class_names_is_refused(tmp_path):
    path = _tampered(tmp_path, lambda b: b.update(classes=b['classes'][::-1]))
    with pytest.raises(DataError, match='not in the order training gives them'):
        load_checkpoint(path)


@pytest.mark.parametrize('name', [math.nan, '', 3])
def test_encoder_config_refuses_a_scenario_type_that_is_not_a_name(name):
    data = load_config().to_dict()
    data['scenario_types'] = [*data['scenario_types'], name]
    with pytest.raises(ConfigError, match='scenario_types must be names'):
        EncoderConfig.from_dict(data)


@pytest.mark.parametrize('value', [math.nan, math.inf])
def test_a_checkpoint_with_non_finite_prototypes_is_refused_naming_them(tmp_path, value):
    path = _tampered(tmp_path, lambda b: b['state_dict']['prototypes'][3].fill_(value))
    with pytest.raises(DataError, match=r'tampered\.pt: prototypes holds NaN or infinity'):
        load_checkpoint(path)
