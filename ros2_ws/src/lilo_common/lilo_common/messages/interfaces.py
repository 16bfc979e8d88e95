"""Find lilo_msgs' interface files (``msg/*.msg``, ``srv/*.srv``) wherever this lilo_common runs.

There is one copy of the definitions, in ``ros2_ws/src/lilo_msgs``. Lookup order:

1. a ROS install: ``ament_index_python`` knows ``share/lilo_msgs`` (rosidl installs the files there);
2. the copy that lilo_common's ``setup.py`` places next to this module at build time
   (``lilo_common/messages/interfaces/``; pip wheels and colcon installs without ROS);
3. the source tree (editable installs, the repository checkout);
4. ``<sys.prefix>/share/lilo_msgs``.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

from lilo_common.ament import package_share
from lilo_common.errors import ConfigError

PACKAGE = 'lilo_msgs'
PACKAGED_COPY = Path(__file__).resolve().parent / 'interfaces'


def candidate_dirs() -> list[Path]:
    source_tree = Path(__file__).resolve().parents[3] / PACKAGE
    found = [package_share(PACKAGE), PACKAGED_COPY, source_tree, Path(sys.prefix) / 'share' / PACKAGE]
    return [p for p in found if p is not None]


@lru_cache(maxsize=1)
def interface_dir() -> Path:
    """The first folder that holds ``msg/*.msg``; ConfigError naming every place tried if none does."""
    tried = candidate_dirs()
    for folder in tried:
        if any((folder / 'msg').glob('*.msg')):
            return folder
    raise ConfigError(
        f'cannot find the {PACKAGE} interface files (msg/*.msg); looked in: ' + ', '.join(str(p) for p in tried)
    )


def interface_files() -> dict[str, Path]:
    """ROS type name (``lilo_msgs/msg/EgoState``, ``lilo_msgs/srv/AddExperience``) -> file."""
    root = interface_dir()
    files = {}
    for kind, ext in (('msg', '.msg'), ('srv', '.srv')):
        for path in sorted((root / kind).glob('*' + ext)):
            files[f'{PACKAGE}/{kind}/{path.stem}'] = path
    return files
