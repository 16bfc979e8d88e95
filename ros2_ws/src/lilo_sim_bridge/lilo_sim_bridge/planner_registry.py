"""Planner names for ``lilo eval`` and the runner: ``build_planner(name, scenario) -> AbstractPlanner``.

Add a planner by adding one line to :data:`PLANNERS` (a factory taking the scenario). The scenario is
passed so that baselines that read the log (log replay) can; other planners ignore it.
"""

from __future__ import annotations

from collections.abc import Callable

from lilo_common.errors import ConfigError
from lilo_common.planning import AbstractPlanner
from lilo_common.scenario import Scenario
from lilo_planner.variants import VARIANTS, parse_planner_name, preset_planner_name


def _log_replay(scenario: Scenario) -> AbstractPlanner:
    from lilo_sim_bridge.baselines import LogReplayPlanner

    return LogReplayPlanner(scenario)


def _idm(scenario: Scenario) -> AbstractPlanner:
    from lilo_planner.idm_planner import IDMPlanner

    return IDMPlanner()


def _pdm_closed(name: str) -> Callable[[Scenario], AbstractPlanner]:
    variant, preset = parse_planner_name(name)

    def factory(scenario: Scenario) -> AbstractPlanner:
        from lilo_planner.behavior import get_preset
        from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions

        return PDMClosedPlanner(get_preset(preset), PDMOptions.for_variant(variant))

    return factory


def _pdm_presets() -> dict[str, Callable[[Scenario], AbstractPlanner]]:
    """``pdm_closed`` (default preset, quirks fixed), ``pdm_closed_faithful`` (every upstream quirk) and
    ``pdm_closed:<preset>`` for each behavior preset of lilo_planner/presets.yaml."""
    from lilo_planner.behavior import load_presets

    names = [*VARIANTS, *(preset_planner_name(p) for p in load_presets())]
    return {name: _pdm_closed(name) for name in names}


PLANNERS: dict[str, Callable[[Scenario], AbstractPlanner]] = {
    'log_replay': _log_replay,
    'idm': _idm,
    **_pdm_presets(),
}


def build_planner(name: str, scenario: Scenario) -> AbstractPlanner:
    try:
        factory = PLANNERS[name]
    except KeyError:
        raise ConfigError(f'unknown planner {name!r}; available: {", ".join(sorted(PLANNERS))}') from None
    return factory(scenario)
