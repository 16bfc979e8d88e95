"""The one typestore every ROS-less part of LiloDriver uses: rosbags' Jazzy store plus lilo_msgs plus
std_srvs/Trigger (which rosbags' Jazzy store lacks, as it holds messages only).

Message classes, CDR encoding, message definitions (for bag schemas) and RIHS01 hashes all come from this
store, and the lilo_msgs part of it is parsed from the package's own ``.msg``/``.srv`` files. A service
``pkg/srv/Name`` is registered as its two ROS messages ``pkg/srv/Name_Request`` and ``pkg/srv/Name_Response``.
"""

from __future__ import annotations

from functools import cache, lru_cache

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lilo_common.errors import ConfigError, DataError
from lilo_common.messages.interfaces import interface_files

SERVICE_SEPARATOR = '---'

#: std_srvs/srv/Trigger.srv of ros2/common_interfaces (jazzy): an empty request, then success and message.
STD_SRVS_TRIGGER = 'std_srvs/srv/Trigger', f'{SERVICE_SEPARATOR}\nbool success\nstring message\n'


def _parse(text: str, typename: str) -> dict:
    # rosbags normalises every name to ``pkg/msg/Name``; a service part keeps its ``srv`` namespace.
    types = get_types_from_msg(text, typename)
    return {name.replace('/srv/msg/', '/srv/'): fields for name, fields in types.items()}


def _split_service(text: str, typename: str) -> dict:
    lines = text.splitlines()
    seps = [i for i, line in enumerate(lines) if line.strip() == SERVICE_SEPARATOR]
    if len(seps) != 1:
        raise ConfigError(f'service {typename} must have exactly one "{SERVICE_SEPARATOR}" line, found {len(seps)}')
    request, response = '\n'.join(lines[: seps[0]]), '\n'.join(lines[seps[0] + 1 :])
    return {**_parse(request, typename + '_Request'), **_parse(response, typename + '_Response')}


def definitions_to_types(definitions: dict[str, str]) -> dict:
    """Parse {ROS type name: .msg/.srv text} into rosbags' type dictionary."""
    types: dict = {}
    for typename, text in definitions.items():
        try:
            types.update(_split_service(text, typename) if '/srv/' in typename else _parse(text, typename))
        except ConfigError:
            raise
        except Exception as err:  # rosbags raises its own parser errors; name the interface instead
            raise ConfigError(f'cannot parse interface {typename}: {err}') from err
    return types


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The shared store (built once per process)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    definitions = {name: path.read_text() for name, path in interface_files().items()}
    definitions[STD_SRVS_TRIGGER[0]] = STD_SRVS_TRIGGER[1]
    store.register(definitions_to_types(definitions))
    return store


def message_class(typename: str):
    """The dataclass for ``pkg/msg/Name`` (or a service's ``_Request``/``_Response``)."""
    try:
        return typestore().types[typename]
    except KeyError:
        raise ConfigError(f'unknown message type {typename!r}') from None


def serialize(msg, typename: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, typename))


def deserialize(raw: bytes, typename: str):
    """The message of ``typename`` in CDR bytes ``raw``; DataError (never rosbags' own errors) if malformed."""
    store = typestore()
    if typename not in store.types:
        raise ConfigError(f'unknown message type {typename!r}')
    try:
        return store.deserialize_cdr(raw, typename)
    except Exception as err:  # rosbags' SerdeError, struct/numpy errors on short or garbled buffers
        raise DataError(f'malformed {typename} bytes ({len(raw)} B): {type(err).__name__}: {err}') from None


_NUMPY_DTYPES = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'octet': np.uint8,
    'float32': np.float32,
    'float64': np.float64,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
}


def _default(node) -> object:
    kind, detail = node
    if kind == Nodetype.BASE:
        base = detail[0]
        return '' if base in ('string', 'wstring') else False if base == 'bool' else 0.0 if 'float' in base else 0
    if kind == Nodetype.NAME:
        return make(detail)
    element, length = detail
    if element[0] == Nodetype.BASE and element[1][0] in _NUMPY_DTYPES:
        return np.zeros(length if kind == Nodetype.ARRAY else 0, dtype=_NUMPY_DTYPES[element[1][0]])
    return [_default(element) for _ in range(length)] if kind == Nodetype.ARRAY else []


@cache
def _layout(typename: str) -> tuple[type, tuple, frozenset]:
    fielddefs = typestore().fielddefs[typename][1] if typename in typestore().fielddefs else None
    if fielddefs is None:
        raise ConfigError(f'unknown message type {typename!r}')
    return message_class(typename), tuple(fielddefs), frozenset(name for name, _ in fielddefs)


def make(typename: str, **fields):
    """A message of ``typename`` with the given fields and ROS defaults (zeros, empty) for the others.

    rosbags' dataclasses need every field and numpy arrays for primitive arrays; this fills in the rest so
    codecs only name what they mean.
    """
    cls, layout, names = _layout(typename)
    if not fields.keys() <= names:
        raise ConfigError(f'{typename} has no field(s) {sorted(set(fields) - names)}')
    return cls(**{name: fields[name] if name in fields else _default(node) for name, node in layout})
