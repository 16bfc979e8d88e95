"""Where a ROS install put a package: the ament index, read through ``ament_index_python``.

The one lookup every module uses (interface files, param files, installed node executables). It answers
None, rather than raising, where the package is not in the index, where there is no index at all (a venv
of ROS 2 Jazzy wheels sets no ``AMENT_PREFIX_PATH``, and ament_index_python then raises ``OSError``) and
where ament_index_python is not installed (no ROS): callers then fall back to the pip install's places.
"""

from __future__ import annotations

from pathlib import Path


def package_prefix(package: str) -> Path | None:
    """The install prefix of ``package`` (``<prefix>/share/<package>``, ``<prefix>/lib/<package>``) or None."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        return Path(get_package_prefix(package))
    except (PackageNotFoundError, OSError, ValueError):
        return None


def package_share(package: str) -> Path | None:
    """``<prefix>/share/<package>`` of an ament-indexed package, or None."""
    prefix = package_prefix(package)
    return None if prefix is None else prefix / 'share' / package
