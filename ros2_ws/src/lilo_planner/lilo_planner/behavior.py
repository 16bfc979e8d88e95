"""Behavior parameters of the PDM-Closed planner: the paper's ``DrivingBehaviorPlanner(lo, s0, a_m, b, th)``.

A :class:`BehaviorParameters` is what the memory stores and the reasoner chooses: the lateral offsets of the
proposal paths (``lo``), the IDM minimum gap (``s0``), maximum acceleration (``a_m``) and deceleration
(``b``), the emergency-brake time-to-collision threshold (``th``), plus the IDM headway time, a scale on the
lane speed limit and the speed-limit fractions of the longitudinal policies.

It is a :class:`lilo_common.config.Config` (the one loader: bounds and finiteness in the field metadata, a
bad value raises :class:`ConfigError` naming the field and the value), and it has a stable identity ``name@hash`` where the hash covers the values only, so two presets
with the same values but different names still compare equal by :attr:`value_hash`.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar

import yaml

from lilo_common.atomic import write_text_atomic
from lilo_common.config import Config, setting
from lilo_common.errors import ConfigError

PRESETS_FILE = Path(__file__).with_name('presets.yaml')

_MAX_OFFSETS = 6
_MAX_FRACTIONS = 8


@dataclass(frozen=True)
class BehaviorParameters(Config):
    """One behavior planner. Defaults are PDM-Closed's upstream config (pdm_closed_planner.yaml)."""

    SOURCE: ClassVar[str] = 'behavior parameters'

    name: str = setting('default', doc='preset name (not part of the hash)')
    lateral_offsets: tuple[float, ...] = setting((-1.0, 1.0), low=-3.0, high=3.0, doc='lo [m], besides the centerline')
    min_gap: float = setting(1.0, low=0.1, high=10.0, doc='s0 [m]')
    accel_max: float = setting(1.5, low=0.1, high=5.0, doc='a_m [m/s^2]')
    decel_max: float = setting(3.0, low=0.5, high=10.0, doc='b [m/s^2]')
    ttc_brake_time: float = setting(2.0, low=0.0, high=5.0, doc='th [s]: emergency brake trigger')
    emergency_brake_speed: float = setting(5.0, low=0.0, high=30.0, doc='brake only at or below [m/s]')
    headway_time: float = setting(1.5, low=0.0, high=5.0, doc='T [s]')
    target_speed_scale: float = setting(1.0, low=0.1, high=2.0, doc='v0 = scale * fraction * limit')
    speed_limit_fractions: tuple[float, ...] = setting(
        (0.2, 0.4, 0.6, 0.8, 1.0), low=0.01, high=1.5, doc='fractions of the limit, one proposal set each'
    )
    fallback_target_velocity: float = setting(15.0, low=1.0, high=40.0, doc='when a lane has no limit [m/s]')

    def validate(self) -> None:
        where = self.SOURCE
        if not self.name.strip():
            raise ConfigError(f'{where}: name must be a non-empty string, got {self.name!r}')
        if not self.speed_limit_fractions:
            raise ConfigError(f'{where}: speed_limit_fractions must not be empty')
        for key, limit in (('lateral_offsets', _MAX_OFFSETS), ('speed_limit_fractions', _MAX_FRACTIONS)):
            items = getattr(self, key)
            if len(items) > limit:
                raise ConfigError(f'{where}: {key} has {len(items)} values, at most {limit} allowed')
            if len(set(items)) != len(items):
                raise ConfigError(f'{where}: {key} has duplicate values: {list(items)}')
        if 0.0 in self.lateral_offsets:
            raise ConfigError(f'{where}: lateral_offsets must not contain 0 (the centerline is always proposal path 0)')

    # -- identity ---------------------------------------------------------------------------------------
    def values(self) -> dict[str, Any]:
        """The parameter values without the name, as plain JSON types (lists for tuples)."""
        d = self.to_dict()
        d.pop('name')
        return d

    @property
    def value_hash(self) -> str:
        """Short stable hash of the values (8 hex chars of SHA-256 over canonical JSON, 6-decimal floats)."""
        canon = json.dumps(_rounded(self.values()), sort_keys=True, separators=(',', ':'))
        return hashlib.sha256(canon.encode()).hexdigest()[:8]

    @property
    def identity(self) -> str:
        """``name@hash``: what memory records and messages refer to."""
        return f'{self.name}@{self.value_hash}'

    @property
    def num_proposals(self) -> int:
        return (1 + len(self.lateral_offsets)) * len(self.speed_limit_fractions)

    def path_offsets(self) -> tuple[float, ...]:
        """Offsets of the proposal paths, centerline first (upstream order: 0, then ``lateral_offsets``)."""
        return (0.0,) + self.lateral_offsets

    def with_values(self, **changes) -> BehaviorParameters:
        return replace(self, **changes)

    # -- serialisation ----------------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | os.PathLike) -> BehaviorParameters:
        """Load one parameter set from a YAML or JSON file (JSON is valid YAML)."""
        return cls.from_yaml(path)

    def to_file(self, path: str | os.PathLike) -> None:
        """Write as YAML (or JSON for a ``.json`` suffix), atomically."""
        path = Path(path)
        text = (
            json.dumps(self.to_dict(), indent=2) + '\n'
            if path.suffix == '.json'
            else yaml.safe_dump(self.to_dict(), sort_keys=False)
        )
        write_text_atomic(path, text)


def _rounded(obj):
    if isinstance(obj, float):
        return round(obj, 6)
    if isinstance(obj, list):
        return [_rounded(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _rounded(v) for k, v in obj.items()}
    return obj


def _read_mapping(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f'cannot read behavior parameters file {path}: {err.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'{path} is not valid YAML/JSON: {err}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping at the top level')
    return data


def load_presets(path: str | os.PathLike | None = None) -> dict[str, BehaviorParameters]:
    """Named presets from a YAML file ``{name: {field: value}}`` (default: the packaged presets.yaml)."""
    if path is None:
        return dict(_packaged_presets())
    return _parse_presets(_read_mapping(Path(path)), str(path))


@lru_cache(maxsize=1)
def _packaged_presets() -> dict[str, BehaviorParameters]:
    return _parse_presets(_read_mapping(PRESETS_FILE), str(PRESETS_FILE))


def _parse_presets(data: dict, source: str) -> dict[str, BehaviorParameters]:
    presets = {}
    for name, values in data.items():
        if values is not None and not isinstance(values, dict):
            raise ConfigError(f'{source}: preset {name!r} must be a mapping of behavior parameters, got {values!r}')
        values = dict(values or {})
        if 'name' in values and values['name'] != name:
            raise ConfigError(f'{source}: preset {name!r} carries a different name {values["name"]!r}')
        values['name'] = str(name)
        presets[str(name)] = BehaviorParameters.from_dict(values, source=f'{source}: preset {name!r}')
    if 'default' not in presets:
        raise ConfigError(f'{source}: no preset named default')
    return presets


def get_preset(name: str) -> BehaviorParameters:
    presets = _packaged_presets()
    if name not in presets:
        raise ConfigError(f'unknown behavior preset {name!r} (have: {", ".join(presets)})')
    return presets[name]


def resolve_behavior(spec: str | None) -> BehaviorParameters:
    """A preset name, or a path to a YAML/JSON file; ``None`` is the default preset."""
    if spec is None:
        return get_preset('default')
    if spec in _packaged_presets():
        return get_preset(spec)
    if Path(spec).suffix in ('.yaml', '.yml', '.json'):
        return BehaviorParameters.from_file(spec)
    return get_preset(spec)
