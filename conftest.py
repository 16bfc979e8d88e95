"""Fixtures shared by the tests of every package.

``small_dataset``: a synthetic benchmark folder (``DIR/maps``, ``DIR/splits/val14/*.db``) with one val14
scenario of each of the 14 types, generated once per test session (a few seconds). Treat it as read-only.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope='session')
def small_dataset(tmp_path_factory):
    from lilo_scenarios.generate import generate_split

    root = tmp_path_factory.mktemp('small_dataset')
    generate_split('val14', root, per_type=1, seed=0, workers=1)
    return root
