"""The code version a cached result belongs to: a hash of the source that decides it.

A simulation result is reused only for the same (scenario, behavior values, code version); changing the
simulator, the metrics, the planner or the shared core gives a new version, so stale scores are never served.
A LiloDriver evaluation is keyed by :func:`decision_version` too: the memory's rule, the reasoner, the encoder
and perception decide which behavior it drives, so a change there is a new result even with the same memory.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from importlib import import_module
from pathlib import Path

#: packages whose source decides a closed-loop score
SCORED_PACKAGES = ('lilo_common', 'lilo_planner', 'lilo_sim_bridge')
#: packages (and the bringup's LiloDriver package) whose source decides LiloDriver's choice of behavior
DECISION_PACKAGES = ('lilo_memory', 'lilo_reasoner', 'lilo_encoder', 'lilo_perception', 'lilo_bringup.lilodriver')


@lru_cache(maxsize=2)
def _source_hash(packages: tuple[str, ...]) -> str:
    digest = hashlib.sha256()
    for name in packages:
        root = Path(import_module(name).__file__).parent
        for path in sorted(root.rglob('*')):
            if path.suffix in ('.py', '.yaml') and path.is_file():
                digest.update(f'{name}/{path.relative_to(root).as_posix()}\n'.encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def code_version() -> str:
    return _source_hash(SCORED_PACKAGES)


def decision_version() -> str:
    return _source_hash(SCORED_PACKAGES + DECISION_PACKAGES)
