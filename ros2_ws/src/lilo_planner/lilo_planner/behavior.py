"""Behavior parameters of the PDM-Closed planner: the paper's ``DrivingBehaviorPlanner(lo, s0, a_m, b, th)``.

A :class:`BehaviorParameters` is what the memory stores and the reasoner chooses: the lateral offsets of the
proposal paths (``lo``), the IDM minimum gap (``s0``), maximum acceleration (``a_m``) and deceleration
(``b``), the emergency-brake time-to-collision threshold (``th``), plus the IDM headway time, a scale on the
lane speed limit and the speed-limit fractions of the longitudinal policies.

It is frozen and validated on construction (a bad value raises :class:`ConfigError` naming the field and the
value), and it has a stable identity ``name@hash`` where the hash covers the values only, so two presets
with the same values but different names still compare equal by :attr:`value_hash`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from lilo_common.atomic import write_text_atomic
from lilo_common.errors import ConfigError

PRESETS_FILE = Path(__file__).with_name('presets.yaml')

#: field -> (low, high) inclusive bounds; tuple fields are bounded per element.
_RANGES: dict[str, tuple[float, float]] = {
    'lateral_offsets': (-3.0, 3.0),
    'min_gap': (0.1, 10.0),
    'accel_max': (0.1, 5.0),
    'decel_max': (0.5, 10.0),
    'ttc_brake_time': (0.0, 5.0),
    'emergency_brake_speed': (0.0, 30.0),
    'headway_time': (0.0, 5.0),
    'target_speed_scale': (0.1, 2.0),
    'speed_limit_fractions': (0.01, 1.5),
    'fallback_target_velocity': (1.0, 40.0),
}
_MAX_OFFSETS = 6
_MAX_FRACTIONS = 8


@dataclass(frozen=True)
class BehaviorParameters:
    """One behavior planner. Defaults are PDM-Closed's upstream config (pdm_closed_planner.yaml)."""

    name: str = 'default'
    lateral_offsets: tuple[float, ...] = (-1.0, 1.0)  # lo [m], besides the centerline
    min_gap: float = 1.0  # s0 [m]
    accel_max: float = 1.5  # a_m [m/s^2]
    decel_max: float = 3.0  # b [m/s^2]
    ttc_brake_time: float = 2.0  # th [s]: emergency brake trigger
    emergency_brake_speed: float = 5.0  # brake only at or below [m/s]
    headway_time: float = 1.5  # T [s]
    target_speed_scale: float = 1.0  # v0 = scale * fraction * limit
    speed_limit_fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    fallback_target_velocity: float = 15.0  # when a lane has no limit [m/s]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f'behavior parameter name must be a non-empty string, got {self.name!r}')
        for f in fields(self):
            if f.name == 'name':
                continue
            value = getattr(self, f.name)
            low, high = _RANGES[f.name]
            if f.name in ('lateral_offsets', 'speed_limit_fractions'):
                items = _as_float_tuple(f.name, value)
                object.__setattr__(self, f.name, items)
                limit = _MAX_OFFSETS if f.name == 'lateral_offsets' else _MAX_FRACTIONS
                if f.name == 'speed_limit_fractions' and not items:
                    raise ConfigError('behavior parameter speed_limit_fractions must not be empty')
                if len(items) > limit:
                    raise ConfigError(f'behavior parameter {f.name} has {len(items)} values, at most {limit} allowed')
                if len(set(items)) != len(items):
                    raise ConfigError(f'behavior parameter {f.name} has duplicate values: {list(items)}')
                if f.name == 'lateral_offsets' and 0.0 in items:
                    raise ConfigError(
                        'behavior parameter lateral_offsets must not contain 0 '
                        '(the centerline is always proposal path 0)'
                    )
                for item in items:
                    if not low <= item <= high:
                        raise ConfigError(f'behavior parameter {f.name} value {item} is outside [{low}, {high}]')
            else:
                number = _as_float(f.name, value)
                object.__setattr__(self, f.name, number)
                if not low <= number <= high:
                    raise ConfigError(f'behavior parameter {f.name} = {number} is outside [{low}, {high}]')

    # -- identity ---------------------------------------------------------------------------------------
    def values(self) -> dict[str, Any]:
        """The parameter values without the name, as plain JSON types (lists for tuples)."""
        d = asdict(self)
        d.pop('name')
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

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
    def to_dict(self) -> dict[str, Any]:
        return {'name': self.name, **self.values()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = 'behavior parameters') -> BehaviorParameters:
        if not isinstance(data, dict):
            raise ConfigError(f'{source}: expected a mapping of behavior parameters, got {type(data).__name__}')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(
                f'{source}: unknown behavior parameter(s) {", ".join(unknown)} (known: {", ".join(sorted(known))})'
            )
        return cls(**data)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> BehaviorParameters:
        """Load one parameter set from a YAML or JSON file (JSON is valid YAML)."""
        data = _read_mapping(Path(path))
        return cls.from_dict(data, source=str(path))

    def to_file(self, path: str | os.PathLike) -> None:
        """Write as YAML (or JSON for a ``.json`` suffix), atomically."""
        path = Path(path)
        text = (
            json.dumps(self.to_dict(), indent=2) + '\n'
            if path.suffix == '.json'
            else yaml.safe_dump(self.to_dict(), sort_keys=False)
        )
        write_text_atomic(path, text)


def _as_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'behavior parameter {name} must be a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f'behavior parameter {name} must be finite, got {value!r}')
    return number


def _as_float_tuple(name: str, value) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'behavior parameter {name} must be a list of numbers, got {value!r}')
    return tuple(_as_float(name, v) for v in value)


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
