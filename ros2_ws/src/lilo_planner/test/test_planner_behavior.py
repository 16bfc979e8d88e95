import json

import pytest

from lilo_common.errors import ConfigError
from lilo_planner.behavior import BehaviorParameters, get_preset, load_presets, resolve_behavior


def test_planner_behavior_defaults_are_pdm_closed_upstream():
    b = get_preset('default')
    assert b == BehaviorParameters()
    assert b.lateral_offsets == (-1.0, 1.0)
    assert (b.min_gap, b.headway_time, b.accel_max, b.decel_max) == (1.0, 1.5, 1.5, 3.0)
    assert b.speed_limit_fractions == (0.2, 0.4, 0.6, 0.8, 1.0)
    assert (b.ttc_brake_time, b.emergency_brake_speed, b.fallback_target_velocity) == (2.0, 5.0, 15.0)
    assert b.num_proposals == 15
    assert b.path_offsets() == (0.0, -1.0, 1.0)


@pytest.mark.parametrize(
    'field, value',
    [
        ('min_gap', -1.0),
        ('accel_max', 0.0),
        ('decel_max', 50.0),
        ('ttc_brake_time', 9.0),
        ('headway_time', float('nan')),
        ('target_speed_scale', 'fast'),
        ('lateral_offsets', [0.5, 7.0]),
        ('speed_limit_fractions', []),
        ('lateral_offsets', [1.0, 1.0]),
        ('lateral_offsets', [0.0]),
        ('min_gap', True),
    ],
)
def test_planner_behavior_bad_value_is_refused_with_its_name(field, value):
    with pytest.raises(ConfigError, match=field):
        BehaviorParameters(**{field: value})


def test_planner_behavior_error_names_the_value():
    with pytest.raises(ConfigError, match=r'min_gap = -1\.0'):
        BehaviorParameters(min_gap=-1)
    with pytest.raises(ConfigError, match='unknown key'):
        BehaviorParameters.from_dict({'min_gapp': 2.0})


def test_planner_behavior_is_frozen():
    with pytest.raises(AttributeError):
        get_preset('default').min_gap = 3.0


def test_planner_behavior_hash_is_stable_and_ignores_the_name():
    b = BehaviorParameters()
    # The identity is what memory stores: it must not change between versions for the same values.
    assert b.value_hash == '30b40b43'
    assert b.identity == 'default@30b40b43'
    renamed = b.with_values(name='other')
    assert renamed.value_hash == b.value_hash and renamed.identity != b.identity
    assert b.with_values(min_gap=1.0000001).value_hash == b.value_hash  # 6-decimal canonical form
    assert b.with_values(min_gap=1.1).value_hash != b.value_hash
    assert BehaviorParameters(min_gap=1).value_hash == b.value_hash  # int and float alike


@pytest.mark.parametrize('suffix', ['.yaml', '.json'])
def test_planner_behavior_file_round_trip(tmp_path, suffix):
    b = get_preset('cautious')
    path = tmp_path / f'b{suffix}'
    b.to_file(path)
    if suffix == '.json':
        assert json.loads(path.read_text())['name'] == 'cautious'
    back = BehaviorParameters.from_file(path)
    assert back == b and back.identity == b.identity
    assert BehaviorParameters.from_dict(b.to_dict()) == b


def test_planner_behavior_presets_yaml_round_trip(tmp_path):
    presets = load_presets()
    assert {'default', 'cautious', 'assertive', 'wide_offsets'} <= set(presets)
    assert len({p.value_hash for p in presets.values()}) == len(presets)
    import yaml

    path = tmp_path / 'presets.yaml'
    path.write_text(yaml.safe_dump({k: v.values() for k, v in presets.items()}))
    again = load_presets(path)
    assert {k: v.identity for k, v in again.items()} == {k: v.identity for k, v in presets.items()}


def test_planner_behavior_bad_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        BehaviorParameters.from_file(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('cautious: {min_gap: -3}\n')
    with pytest.raises(ConfigError, match='min_gap'):
        load_presets(bad)
    bad.write_text('other: {}\n')
    with pytest.raises(ConfigError, match='default'):
        load_presets(bad)
    with pytest.raises(ConfigError, match='unknown behavior preset'):
        resolve_behavior('no_such_preset')


def test_planner_behavior_preset_that_is_not_a_mapping_is_a_config_error(tmp_path):
    bad = tmp_path / 'presets.yaml'
    bad.write_text('default: {}\na: 5\n')
    with pytest.raises(ConfigError, match=r"preset 'a' must be a mapping of behavior parameters, got 5"):
        load_presets(bad)
    bad.write_text('default: {min_gap: .nan}\n')
    with pytest.raises(ConfigError, match=r"preset 'default'.*min_gap must be finite"):
        load_presets(bad)
