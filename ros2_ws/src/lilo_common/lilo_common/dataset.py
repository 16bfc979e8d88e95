"""Dataset folders: ``DIR/maps/`` (a nuPlan maps root) and ``DIR/splits/<split>/*.db`` (log databases).

This is nuPlan's own layout (``nuplan-v1.1/splits/<split>/*.db`` next to a separate maps root), so a real
nuPlan download works too: pass ``$NUPLAN_DATA_ROOT/nuplan-v1.1`` as the data dir (its split folders are
``mini``, ``trainval``, ``test``, ...) and give the maps root separately — as the ``maps`` argument, or in
``$NUPLAN_MAPS_ROOT`` when the data dir has no ``maps/``. A split may also be a path to any folder of .db files.
"""

from __future__ import annotations

import os
from pathlib import Path

from lilo_common.errors import DataError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, discover_scenarios

SPLITS_DIR = 'splits'
MAPS_DIR = 'maps'
MAPS_ROOT_ENV = 'NUPLAN_MAPS_ROOT'
#: Present in a split folder while `lilo data generate` writes it; removed when the last log is written.
IN_PROGRESS = '.lilo-generating.json'


def split_dir(data_dir, split: str) -> Path:
    """The folder of a split: ``DIR/splits/<split>``, or ``split`` itself when it is a folder path."""
    direct = Path(split)
    if (direct.is_absolute() or os.sep in split) and direct.is_dir():
        return direct
    folder = Path(data_dir) / SPLITS_DIR / split
    if not folder.is_dir():
        splits_root = Path(data_dir) / SPLITS_DIR
        known = sorted(p.name for p in splits_root.iterdir() if p.is_dir()) if splits_root.is_dir() else []
        raise DataError(f'{folder}: no such split folder (splits in {splits_root}: {", ".join(known) or "none"})')
    return folder


def is_incomplete(folder) -> bool:
    """Whether a split folder is still being generated, or its generation was cut off (:data:`IN_PROGRESS`)."""
    return (Path(folder) / IN_PROGRESS).is_file()


def split_db_paths(data_dir, split: str) -> list[Path]:
    """The split's log databases, sorted by path (searched recursively when the folder has none at its top).

    A split that `lilo data generate` has not finished is refused: part of its logs, or a hard split's
    logs before its selection, would be scored or learned from as if they were the split."""
    folder = split_dir(data_dir, split)
    if is_incomplete(folder):
        raise DataError(
            f'{folder}: split {split!r} is incomplete (a `lilo data generate` was interrupted or is still '
            f'running; {IN_PROGRESS} is there); run it again to finish it'
        )
    paths = sorted(folder.glob('*.db')) or sorted(folder.rglob('*.db'))
    if not paths:
        raise DataError(f'{folder}: split {split!r} holds no .db log databases')
    return paths


def maps_root(data_dir, maps=None) -> Path:
    """The maps root: ``maps`` if given, else ``DIR/maps``, else ``$NUPLAN_MAPS_ROOT``."""
    candidates = [Path(maps)] if maps is not None else [Path(data_dir) / MAPS_DIR]
    if maps is None and os.environ.get(MAPS_ROOT_ENV):
        candidates.append(Path(os.environ[MAPS_ROOT_ENV]))
    for root in candidates:
        if root.is_dir():
            return root
    raise DataError(
        f'no maps root: {" nor ".join(str(c) for c in candidates)} is a folder'
        + ('' if maps is not None else f' (set ${MAPS_ROOT_ENV} for a separate nuPlan maps root)')
    )


def load_split(data_dir, split: str, types=None, per_type=None, tokens=None) -> list[ScenarioRef]:
    """The scenarios of a split, filtered by type, count per type and anchor token (nuPlan's filter).

    A log of the split that cannot be read (truncated, random bytes, a table missing) does not refuse the
    split: it becomes one entry whose loading raises the reason, so an evaluation fails that entry alone.
    """
    return discover_scenarios(
        split_db_paths(data_dir, split), types=types, per_type=per_type, tokens=tokens, keep_unreadable=True
    )
