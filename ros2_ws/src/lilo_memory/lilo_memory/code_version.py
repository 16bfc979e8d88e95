"""The code version a cached simulation result belongs to: a hash of the source that decides a CLS-NR.

A result is reused only for the same (scenario, behavior values, code version); changing the simulator,
the metrics, the planner or the shared core gives a new version, so stale scores are never served.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from importlib import import_module
from pathlib import Path

#: packages whose source decides a closed-loop score
SCORED_PACKAGES = ('lilo_common', 'lilo_planner', 'lilo_sim_bridge')


@lru_cache(maxsize=1)
def code_version() -> str:
    digest = hashlib.sha256()
    for name in SCORED_PACKAGES:
        root = Path(import_module(name).__file__).parent
        for path in sorted(root.rglob('*')):
            if path.suffix in ('.py', '.yaml') and path.is_file():
                digest.update(f'{name}/{path.relative_to(root).as_posix()}\n'.encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]
