"""Write-then-rename: every file the project writes appears complete or not at all.

An interrupted run (Ctrl-C, a crash, a full disk) leaves at most a hidden temp file beside the target, never
a half-written log, map, checkpoint or report that later reads as valid. The temp file is fsynced before the
rename and the folder after it, so a power loss cannot turn a committed file into an empty one either. A
process killed with SIGKILL cannot delete its temp file; :func:`remove_stale_temps` removes the ones whose
writer is gone (the evaluation and the generator call it on their output folders when they start).
"""

from __future__ import annotations

import os
import re
import secrets
from contextlib import contextmanager
from pathlib import Path

#: ``.<name>.<pid>-<8 hex>.tmp<suffix>``: the temp-file names :func:`atomic_path` makes.
TEMP_NAME = re.compile(r'^\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp(\.[^.]*)?$')


def _fsync(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, 'O_DIRECTORY', 0) if directory else 0))
    try:
        os.fsync(fd)
    except OSError:
        if not directory:  # some file systems cannot fsync a folder; the file itself must reach the disk
            raise
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path):
    """Yield a temp path beside ``path`` (same suffix, so writers that infer the format from it work);
    fsync it and rename it onto ``path`` when the block succeeds, delete it when the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The writer creates the file itself (not mkstemp), so it gets the usual permissions under the umask.
    tmp = path.with_name(f'.{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}')
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync(path.parent, directory=True)


def write_text_atomic(path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_stale_temps(folder, recursive: bool = False) -> list[Path]:
    """Delete the temp files of :func:`atomic_path` in ``folder`` whose writing process no longer runs.

    A live writer's temp file is kept (another evaluation may be writing beside us). Returns what was removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for p in sorted(folder.rglob('.*') if recursive else folder.glob('.*')):
        m = TEMP_NAME.match(p.name)
        if m and p.is_file() and not _alive(int(m['pid'])):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed
