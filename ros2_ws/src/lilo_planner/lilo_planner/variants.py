"""THE PDM-Closed variant names, for the planner registry, the planner node and the graph runner alike.

A light module (no planner code imported), so that the registry and ``lilo --help`` stay fast. A planner
name is a variant, or ``pdm_closed:<preset>`` (a behavior preset on the fixed variant).
"""

from __future__ import annotations

from lilo_common.errors import ConfigError

PDM_CLOSED = 'pdm_closed'  # upstream quirks fixed
PDM_CLOSED_FAITHFUL = 'pdm_closed_faithful'  # every upstream quirk kept
PDM_CLOSED_LOOKAHEAD = 'pdm_closed_lookahead'  # quirks fixed, objects observed out to the braking distance
VARIANTS = (PDM_CLOSED, PDM_CLOSED_FAITHFUL, PDM_CLOSED_LOOKAHEAD)
PRESET_SEPARATOR = ':'


def preset_planner_name(preset: str) -> str:
    return f'{PDM_CLOSED}{PRESET_SEPARATOR}{preset}'


def parse_planner_name(name: str) -> tuple[str, str]:
    """``(variant, preset)`` of a PDM-Closed planner name; ConfigError for any other name."""
    variant, sep, preset = name.partition(PRESET_SEPARATOR)
    if variant not in VARIANTS or (sep and (variant != PDM_CLOSED or not preset)):
        raise ConfigError(
            f'{name!r} is not a PDM-Closed planner: {", ".join(VARIANTS)} or {preset_planner_name("<preset>")}'
        )
    return variant, preset or 'default'
