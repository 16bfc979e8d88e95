"""Perception configuration: tensor shapes, query radius and motion-description thresholds.

Defaults live in ``config/perception.yaml`` (the paper's shapes); :func:`load_config` reads that file or an
override and rejects unknown keys and out-of-range values with a :class:`ConfigError`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path

import yaml

from lilo_common.errors import ConfigError

#: Channels of each tensor's last axis (documented in docs/encoder.md).
LANE_CHANNELS = ('x', 'y', 'heading', 'tl_green', 'tl_yellow', 'tl_red', 'tl_unknown')
POLYLINE_CHANNELS = ('x', 'y', 'heading')
AGENT_CHANNELS = (
    'x',
    'y',
    'heading',
    'vx',
    'vy',
    'yaw_rate',
    'length',
    'width',
    'is_vehicle',
    'is_pedestrian',
    'is_bicycle',
)
EGO_CHANNELS = ('x', 'y', 'heading', 'vx', 'vy', 'ax', 'ay', 'yaw_rate')


@dataclass(frozen=True)
class PerceptionConfig:
    radius_m: float = 80.0
    max_lanes: int = 40
    lane_points: int = 50
    max_crosswalks: int = 5
    crosswalk_points: int = 30
    max_route_lanes: int = 10
    route_lane_points: int = 50
    max_agents: int = 20
    history_steps: int = 21
    dense_spacing_m: float = 1.0
    lead_lateral_m: float = 1.8
    lead_range_m: float = 60.0
    nearby_range_m: float = 30.0
    max_nearby: int = 6
    crosswalk_near_m: float = 3.0
    light_range_m: float = 60.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            kind = int if f.type in ('int', int) else float
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or (kind is int and not float(value).is_integer())
            ):
                raise ConfigError(f'perception config: {f.name} must be a {kind.__name__}, got {value!r}')
            if value <= 0:
                raise ConfigError(f'perception config: {f.name} must be positive, got {value!r}')
            object.__setattr__(self, f.name, kind(value))
        if self.lane_points < 2 or self.crosswalk_points < 2 or self.route_lane_points < 2:
            raise ConfigError('perception config: polylines need at least 2 points')

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict, source: str = 'perception config') -> PerceptionConfig:
        if not isinstance(data, dict):
            raise ConfigError(f'{source}: expected a mapping of keys, got {type(data).__name__}')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) {", ".join(unknown)} (known: {", ".join(sorted(known))})')
        return cls(**data)


def default_config_path() -> Path:
    return Path(str(resources.files('lilo_perception') / 'config' / 'perception.yaml'))


def load_config(path: str | Path | None = None) -> PerceptionConfig:
    """Read a perception YAML (the packaged defaults when ``path`` is None)."""
    path = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as err:
        raise ConfigError(f'cannot read perception config {path}: {err}') from err
    except yaml.YAMLError as err:
        raise ConfigError(f'perception config {path} is not valid YAML: {err}') from err
    return PerceptionConfig.from_dict(data, source=str(path))
