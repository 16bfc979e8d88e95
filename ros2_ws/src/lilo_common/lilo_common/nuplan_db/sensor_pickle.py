"""nuPlan's pickled sensor columns (``lidar.translation``/``rotation``): written as the devkit expects, read safely.

The devkit stores these columns with ``pickle.dumps`` (``SimplePickleType`` in ``common/sql_types.py``) and its
queries ``pickle.loads`` them (``get_sensor_transform_matrix_for_sensor_data_token_from_db``). A pickle can run
any code on load, so this module is the project's one place that touches pickle: it writes plain lists of
floats (which any devkit and numpy version read), and reads with an unpickler that resolves only the
globals nuPlan's values need — numpy arrays and scalars, and the devkit's ``Translation``/``Rotation`` list
types — and then accepts only a flat, finite, numeric vector. Anything else raises :class:`DataError`.
"""

from __future__ import annotations

import io
import pickle

import numpy as np

from lilo_common.errors import DataError

#: The protocol the writer uses (Python >= 3.4 reads it; the devkit's own files use 2-4).
PROTOCOL = 4


class _DevkitVector(list):
    """Stands in for ``nuplan.database.common.data_types.Translation``/``Rotation`` (plain list subclasses)."""


def _numpy_globals() -> dict[tuple[str, str], object]:
    # The reconstructors numpy's own pickles name, under numpy 1's and numpy 2's module paths alike.
    reconstruct = np.zeros(1).__reduce__()[0]
    scalar = np.float64(0.0).__reduce__()[0]
    out: dict[tuple[str, str], object] = {('numpy', 'ndarray'): np.ndarray, ('numpy', 'dtype'): np.dtype}
    for module in ('numpy.core.multiarray', 'numpy._core.multiarray'):
        out[module, '_reconstruct'] = reconstruct
        out[module, 'scalar'] = scalar
    return out


def _latin1(text: str, encoding: str) -> bytes:
    # Protocol 2 has no bytes opcode: it pickles a numpy array's buffer as _codecs.encode(text, 'latin1').
    if encoding not in ('latin1', 'latin-1'):
        raise pickle.UnpicklingError(f'_codecs.encode with encoding {encoding!r} is not allowed')
    return text.encode('latin1')


_ALLOWED = {
    **_numpy_globals(),
    ('_codecs', 'encode'): _latin1,
    ('nuplan.database.common.data_types', 'Translation'): _DevkitVector,
    ('nuplan.database.common.data_types', 'Rotation'): _DevkitVector,
}


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[module, name]
        except KeyError:
            raise pickle.UnpicklingError(f'global {module}.{name} is not allowed') from None

    def persistent_load(self, pid):
        raise pickle.UnpicklingError('persistent ids are not allowed')


def dump_vector(values) -> bytes:
    """The pickled column value of a translation (x, y, z) or rotation (w, x, y, z), as the devkit reads it."""
    return pickle.dumps([float(v) for v in values], protocol=PROTOCOL)


def load_vector(blob, where: str, length: int) -> np.ndarray:
    """The ``length`` floats pickled in ``blob``; ``where`` (file, table, row, column) names it in errors."""
    if not isinstance(blob, bytes | bytearray | memoryview):
        raise DataError(f'{where}: expected a pickled vector, found {type(blob).__name__}')
    try:
        value = _RestrictedUnpickler(io.BytesIO(bytes(blob))).load()
    except Exception as exc:  # any malformed or refused pickle: the message names why
        raise DataError(f'{where}: not a pickled vector nuPlan stores ({type(exc).__name__}: {exc})') from None
    if isinstance(value, np.ndarray):
        ok = value.dtype.kind in 'fiu' and value.ndim == 1
    else:
        ok = isinstance(value, list | tuple) and all(
            isinstance(v, float | int | np.floating | np.integer) and not isinstance(v, bool) for v in value
        )
    vector = np.asarray(value, dtype=float) if ok else None
    if vector is None or vector.shape != (length,) or not np.all(np.isfinite(vector)):
        raise DataError(f'{where}: expected {length} finite numbers, found {_describe(value)}')
    return vector


def _describe(value) -> str:
    text = repr(value)
    return f'{type(value).__name__} {text[:60]}{"..." if len(text) > 60 else ""}'
