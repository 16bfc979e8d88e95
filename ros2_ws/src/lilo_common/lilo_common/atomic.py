"""Write-then-rename: every file the project writes appears complete or not at all.

An interrupted run (Ctrl-C, a crash, a full disk) leaves at most a hidden temp file beside the target, never
a half-written log, map, checkpoint or report that later reads as valid.
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path):
    """Yield a temp path beside ``path`` (same suffix, so writers that infer the format from it work);
    rename it onto ``path`` when the block succeeds, delete it when the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The writer creates the file itself (not mkstemp), so it gets the usual permissions under the umask.
    tmp = path.with_name(f'.{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}')
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)
