"""The one configuration loader: frozen dataclasses whose fields carry their type, bounds and finiteness.

Every configuration of the project (perception, encoder, behavior, memory, reasoner) is a frozen dataclass
that derives from :class:`Config` and declares its fields with :func:`setting`. The defaults live in one place
(the field), validation lives in one place (here), and every loader refuses the same way: a value of the
wrong type, a NaN or infinity, a number out of bounds, an unknown key or a file that is not a mapping gives a
:class:`ConfigError` that names the source and the key.

    @dataclass(frozen=True)
    class MemoryConfig(Config):
        SOURCE: ClassVar[str] = 'memory config'
        k: int = setting(8, low=1, high=256, doc='neighbours per look-up')
        eps: float | None = setting(None, low=0.0, high=2.0, low_open=True, doc='DBSCAN radius; None: k-distance knee')

    cfg = MemoryConfig.from_yaml(path)          # or MemoryConfig.from_dict({...}), MemoryConfig(k=4)
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, ClassVar

import yaml

from lilo_common.errors import ConfigError

_SCALARS = (bool, int, float, str)


def setting(
    default: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = '',
) -> Any:
    """A dataclass field with bounds (inclusive unless ``*_open``) or string ``choices``; tuples bound each item."""
    meta = {'low': low, 'high': high, 'low_open': low_open, 'high_open': high_open, 'choices': choices, 'doc': doc}
    if isinstance(default, (list, dict, set)):
        raise TypeError('setting(): use a tuple for sequence defaults (configs are immutable)')
    return dataclasses.field(default=default, metadata=meta)


def _resolve(annotation: Any) -> tuple[type, bool, bool]:
    """(scalar type, is_tuple, optional) of a field annotation such as ``float``, ``tuple[float, ...]``,
    ``int | None``."""
    optional = False
    args = typing.get_args(annotation)
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        rest = [a for a in args if a is not type(None)]
        optional = len(rest) < len(args)
        if len(rest) != 1:
            raise TypeError(f'unsupported config annotation {annotation!r}')
        annotation = rest[0]
        args = typing.get_args(annotation)
    if typing.get_origin(annotation) is tuple:
        if not args or args[0] not in _SCALARS:
            raise TypeError(f'unsupported config annotation {annotation!r}')
        return args[0], True, optional
    if annotation not in _SCALARS:
        raise TypeError(f'unsupported config annotation {annotation!r}')
    return annotation, False, optional


def _scalar(kind: type, value: Any, where: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'{where} must be true or false, got {value!r}')
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f'{where} must be a string, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{where} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ConfigError(f'{where} must be finite, got {value!r}')
    if kind is int:
        if not float(value).is_integer():
            raise ConfigError(f'{where} must be a whole number, got {value!r}')
        return int(value)
    return float(value)


def _bounded(value: Any, meta: dict, where: str) -> None:
    if meta.get('choices') is not None and value not in meta['choices']:
        raise ConfigError(f'{where} must be one of {", ".join(meta["choices"])}, got {value!r}')
    low, high = meta.get('low'), meta.get('high')
    if low is not None and (value <= low if meta.get('low_open') else value < low):
        raise ConfigError(
            f'{where} = {value!r} is below its minimum {low}{" (exclusive)" if meta.get("low_open") else ""}'
        )
    if high is not None and (value >= high if meta.get('high_open') else value > high):
        raise ConfigError(
            f'{where} = {value!r} is above its maximum {high}{" (exclusive)" if meta.get("high_open") else ""}'
        )


def check_value(kind: type, value: Any, where: str, **bounds: Any) -> Any:
    """One scalar converted to ``kind`` and checked against ``bounds`` (the keywords of :func:`setting`);
    the node parameters use it too, so bounds and finiteness are checked in one place."""
    out = _scalar(kind, value, where)
    _bounded(out, bounds, where)
    return out


def check_field(f: dataclasses.Field, value: Any, hints: dict[str, Any], source: str) -> Any:
    """The value of field ``f`` converted to its declared type; ConfigError naming ``source`` and the key."""
    kind, is_tuple, optional = _resolve(hints[f.name])
    where = f'{source}: {f.name}'
    if value is None:
        if optional:
            return None
        raise ConfigError(f'{where} must be set, got null')
    if is_tuple:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f'{where} must be a list, got {value!r}')
        items = tuple(_scalar(kind, item, f'{where}[{i}]') for i, item in enumerate(value))
        for i, item in enumerate(items):
            _bounded(item, f.metadata, f'{where}[{i}]')
        return items
    out = _scalar(kind, value, where)
    _bounded(out, f.metadata, where)
    return out


class Config:
    """Base of every frozen configuration dataclass; ``SOURCE`` names it in errors."""

    SOURCE: ClassVar[str] = 'config'

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = check_field(f, getattr(self, f.name), hints, self.SOURCE)
            object.__setattr__(self, f.name, value)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks of a subclass (raise ConfigError); single fields are checked already."""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML types: tuples become lists."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v for f in dataclasses.fields(self)
        }

    def replace(self, **changes: Any):
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None):
        """Refuse a non-mapping and unknown keys; missing keys take the field defaults."""
        source = source or cls.SOURCE
        if not isinstance(data, dict):
            raise ConfigError(f'{source}: expected a mapping of keys, got {type(data).__name__}')
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in set(data) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) {", ".join(unknown)}; known: {", ".join(sorted(known))}')
        try:
            return cls(**data)
        except ConfigError as err:
            raise ConfigError(str(err).replace(cls.SOURCE, source, 1)) from None

    @classmethod
    def from_yaml(cls, path: str | Path, section: str | None = None):
        """Load a YAML file (optionally one top-level ``section`` of it); an empty file gives the defaults."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as err:
            raise ConfigError(f'{path}: cannot read the config file ({err.strerror or err})') from None
        except yaml.YAMLError as err:
            raise ConfigError(f'{path}: not valid YAML ({err})') from None
        data = {} if data is None else data
        if section is not None:
            if not isinstance(data, dict) or section not in data:
                raise ConfigError(f'{path}: no section {section!r}')
            data = data[section] or {}
        return cls.from_dict(data, source=str(path))

    @classmethod
    def describe(cls) -> list[dict[str, Any]]:
        """Each field's name, type, default, bounds and doc (for parameter descriptors and docs tables)."""
        hints = typing.get_type_hints(cls)
        out = []
        for f in dataclasses.fields(cls):
            kind, is_tuple, optional = _resolve(hints[f.name])
            meta = dict(f.metadata)
            out.append(
                {
                    'name': f.name,
                    'type': kind.__name__,
                    'tuple': is_tuple,
                    'optional': optional,
                    'default': f.default,
                    **meta,
                }
            )
        return out
