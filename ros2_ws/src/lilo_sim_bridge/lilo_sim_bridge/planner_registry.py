"""Planner names for ``lilo eval`` and the runner: ``build_planner(name, scenario) -> AbstractPlanner``.

Add a planner by adding one line to :data:`PLANNERS` (a factory taking the scenario). The scenario is
passed so that baselines that read the log (log replay) can; other planners ignore it.
"""

from __future__ import annotations

from collections.abc import Callable

from lilo_common.errors import ConfigError
from lilo_common.planning import AbstractPlanner
from lilo_common.scenario import Scenario


def _log_replay(scenario: Scenario) -> AbstractPlanner:
    from lilo_sim_bridge.baselines import LogReplayPlanner

    return LogReplayPlanner(scenario)


def _idm(scenario: Scenario) -> AbstractPlanner:
    from lilo_planner.idm_planner import IDMPlanner

    return IDMPlanner()


def _pdm_closed(preset: str = 'default', faithful: bool = False) -> Callable[[Scenario], AbstractPlanner]:
    def factory(scenario: Scenario) -> AbstractPlanner:
        from lilo_planner.behavior import get_preset
        from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions

        options = PDMOptions.faithful() if faithful else PDMOptions()
        return PDMClosedPlanner(get_preset(preset), options)

    return factory


def _pdm_presets() -> dict[str, Callable[[Scenario], AbstractPlanner]]:
    """``pdm_closed`` (default preset, quirks fixed), ``pdm_closed_faithful`` (every upstream quirk) and
    ``pdm_closed:<preset>`` for each behavior preset of lilo_planner/presets.yaml."""
    from lilo_planner.behavior import load_presets

    out = {'pdm_closed': _pdm_closed(), 'pdm_closed_faithful': _pdm_closed(faithful=True)}
    out.update({f'pdm_closed:{name}': _pdm_closed(name) for name in load_presets()})
    return out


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
