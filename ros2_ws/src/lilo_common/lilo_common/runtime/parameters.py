"""Typed node parameters: a schema in the node class, the values in the package's ``config/<node>.param.yaml``.

As in Autoware's guideline, no parameter has a default in code: a value missing from the YAML (and from the
overrides) is refused with the parameter's name, and so is a value of the wrong type or out of range. Both
hosts use :func:`resolve_parameters`; the rclpy host additionally declares each parameter with its
``Parameter.Type`` and range so that ``ros2 param describe`` shows the same schema.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from lilo_common.ament import package_share
from lilo_common.config import check_value
from lilo_common.errors import ConfigError

#: Parameters the hosts own (rclpy declares it itself); allowed in a param file, never in a node schema.
HOST_PARAMETERS = ('use_sim_time',)
PARAM_TYPES = (bool, int, float, str)


@dataclass(frozen=True)
class ParamSpec:
    """One typed parameter. ``minimum``/``maximum`` bound numbers (inclusive); ``choices`` bound strings."""

    name: str
    type: type
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.type not in PARAM_TYPES:
            raise ConfigError(f'parameter {self.name}: type must be one of bool, int, float, str')

    def check(self, value: Any, node: str) -> Any:
        """The value converted to the parameter's type; ConfigError naming the parameter otherwise.

        Type, finiteness and bounds are :func:`lilo_common.config.check_value`'s (the one validation); on
        top, as strict as rclpy, a DOUBLE parameter refuses an integer and an INTEGER one a float."""
        where = f'{node}: parameter {self.name!r}'
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            raise ConfigError(f'{where} must be a floating-point number (write {value}.0), got {value!r}')
        if self.type is int and isinstance(value, float):
            raise ConfigError(f'{where} must be an integer, got {value!r}')
        return check_value(self.type, value, where, low=self.minimum, high=self.maximum, choices=self.choices)


class Parameters:
    """Read-only, attribute-style access to a node's resolved parameters."""

    def __init__(self, values: dict[str, Any]):
        object.__setattr__(self, '_values', MappingProxyType(dict(values)))

    def __getattr__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        raise AttributeError('parameters are read-only')

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)


def load_param_file(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` for ``node_name`` (or the ``/**`` wildcard) of a ROS 2 parameter file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ConfigError(f'cannot read parameter file {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise ConfigError(f'parameter file {path} is not valid YAML: {err}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'parameter file {path} must map node names to ros__parameters')
    values: dict[str, Any] = {}
    for key in ('/**', node_name, '/' + node_name):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ConfigError(f'parameter file {path}: section {key!r} must hold a ros__parameters mapping')
        values.update(section['ros__parameters'])
    if not values:
        raise ConfigError(f'parameter file {path} has no ros__parameters for node {node_name!r}')
    return values


def resolve_parameters(specs: tuple[ParamSpec, ...], values: dict[str, Any], node_name: str) -> Parameters:
    """Validate ``values`` against ``specs``: every parameter present, typed and in range, none unknown."""
    known = {s.name for s in specs}
    unknown = sorted(set(values) - known - set(HOST_PARAMETERS))
    if unknown:
        raise ConfigError(f'{node_name}: unknown parameter(s) {unknown}; known: {sorted(known)}')
    missing = [s.name for s in specs if s.name not in values]
    if missing:
        raise ConfigError(
            f'{node_name}: parameter(s) {missing} missing (no defaults in code: set them in the '
            f'param file or as overrides)'
        )
    return Parameters({s.name: s.check(values[s.name], node_name) for s in specs})


def package_config_file(package: str, filename: str) -> Path:
    """``config/<filename>`` of a lilo package: its ROS share folder, an installed share, or the source tree."""
    candidates = []
    share = package_share(package)
    if share is not None:
        candidates.append(share / 'config' / filename)
    module = sys.modules.get(package) or __import__(package)
    candidates.append(Path(module.__file__).resolve().parents[1] / 'config' / filename)
    candidates.append(Path(sys.prefix) / 'share' / package / 'config' / filename)
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(f'cannot find {filename} of {package}; looked in: ' + ', '.join(map(str, candidates)))
