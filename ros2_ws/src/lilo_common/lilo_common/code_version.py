"""The code version a cached result belongs to: a hash of the source that decides it.

A simulation result is reused only for the same (scenario, behavior values, code version); changing the
simulator, the metrics, the planner or the shared core gives a new version, so stale scores are never served.
lilo_memory adds the decision code on top (:func:`lilo_memory.code_version.decision_version`).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from importlib import import_module
from pathlib import Path

#: packages whose source decides a closed-loop score
SCORED_PACKAGES = ('lilo_common', 'lilo_planner', 'lilo_sim_bridge')


@lru_cache(maxsize=8)
def source_hash(packages: tuple[str, ...]) -> str:
    """12 hex digits over the ``.py`` and ``.yaml`` files of ``packages`` (names and contents, sorted)."""
    digest = hashlib.sha256()
    for name in packages:
        root = Path(import_module(name).__file__).parent
        for path in sorted(root.rglob('*')):
            if path.suffix in ('.py', '.yaml') and path.is_file():
                digest.update(f'{name}/{path.relative_to(root).as_posix()}\n'.encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def code_version() -> str:
    return source_hash(SCORED_PACKAGES)
