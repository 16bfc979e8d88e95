"""Point the Jazzy wheels' exported CMake files at this environment's Python and numpy headers.

The ``ros-*`` wheels are built in a manylinux container, and each message package's
``share/<pkg>/cmake/*__rosidl_generator_pyExport.cmake`` names that container's include folders (for example
``/opt/python/cp311-cp311/include/python3.11``) in ``INTERFACE_INCLUDE_DIRECTORIES``. CMake refuses an
imported target with a missing include folder, so an interface package that depends on those messages
(lilo_msgs on std_msgs, geometry_msgs, builtin_interfaces) does not configure. This replaces every missing
Python or numpy include folder by the running interpreter's (``sysconfig``) and numpy's (``numpy.get_include()``)
and leaves existing folders alone, so a second run changes nothing and an apt install, whose files name
real folders, is never touched.

    python scripts/repoint_ros_cmake.py PREFIX     # prints how many files it rewrote
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

_INCLUDES = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')


def replacement(entry: str, python_include: str, numpy_include: str) -> str:
    """The folder that stands for ``entry``: itself when it exists or is not a Python/numpy header folder."""
    if Path(entry).exists():
        return entry
    normalized = entry.rstrip('/')
    if re.search(r'/numpy/(_core/|core/)?include$', normalized):
        return numpy_include
    if re.search(r'/include/python3\.\d+$', normalized):
        return python_include
    return entry


def repoint_text(text: str, python_include: str, numpy_include: str) -> str:
    def fix(match: re.Match) -> str:
        entries = [replacement(e, python_include, numpy_include) for e in match.group(2).split(';')]
        return match.group(1) + ';'.join(entries) + match.group(3)

    return _INCLUDES.sub(fix, text)


def repoint(prefix: Path, python_include: str, numpy_include: str) -> list[Path]:
    """Rewrite the generator_py export files under ``prefix/share``; the files changed."""
    changed = []
    for path in sorted(prefix.glob('share/*/cmake/*__rosidl_generator_pyExport.cmake')):
        text = path.read_text()
        fixed = repoint_text(text, python_include, numpy_include)
        if fixed != text:
            path.write_text(fixed)
            changed.append(path)
    return changed


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print('usage: repoint_ros_cmake.py PREFIX (a folder holding share/<pkg>/cmake)', file=sys.stderr)
        return 2
    import numpy

    changed = repoint(Path(argv[0]), sysconfig.get_paths()['include'], numpy.get_include())
    print(f'repoint_ros_cmake: {len(changed)} exported CMake file(s) now name this Python and numpy')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
