"""The code versions cached results belong to (:mod:`lilo_common.code_version`), and the decision code.

A LiloDriver evaluation is keyed by :func:`decision_version` too: the memory's rule, the reasoner, the encoder
and perception decide which behavior it drives, so a change there is a new result even with the same memory.
"""

from __future__ import annotations

from lilo_common.code_version import SCORED_PACKAGES, code_version, source_hash

__all__ = ['DECISION_PACKAGES', 'SCORED_PACKAGES', 'code_version', 'decision_version']

#: packages (and the bringup's LiloDriver package) whose source decides LiloDriver's choice of behavior
DECISION_PACKAGES = ('lilo_memory', 'lilo_reasoner', 'lilo_encoder', 'lilo_perception', 'lilo_bringup.lilodriver')


def decision_version() -> str:
    return source_hash(SCORED_PACKAGES + DECISION_PACKAGES)
