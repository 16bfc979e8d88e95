"""Planner names for ``lilo eval`` and the runner: ``build_planner(name, scenario, options) -> AbstractPlanner``.

Add a planner of this package by adding one line to :data:`PLANNERS` (a factory taking the scenario). The
scenario is passed so that baselines that read the log (log replay) can; other planners ignore it.
Packages above this one (LiloDriver in lilo_bringup) add theirs through the ``lilo.planners`` entry-point
group: ``name = module:factory`` with ``factory(scenario, **options)``, so this package never imports them.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from importlib.metadata import entry_points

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
    """``pdm_closed`` (default preset, quirks fixed), ``pdm_closed_faithful`` (every upstream quirk),
    ``pdm_closed_lookahead`` (quirks fixed, objects seen out to the braking distance) and
    ``pdm_closed:<preset>`` for each behavior preset of lilo_planner/presets.yaml."""
    from lilo_planner.behavior import load_presets

    names = [*VARIANTS, *(preset_planner_name(p) for p in load_presets())]
    return {name: _pdm_closed(name) for name in names}


PLANNERS: dict[str, Callable[[Scenario], AbstractPlanner]] = {
    'log_replay': _log_replay,
    'idm': _idm,
    **_pdm_presets(),
}


ENTRY_POINT_GROUP = 'lilo.planners'


def _entry_point(name: str):
    found = entry_points(group=ENTRY_POINT_GROUP, name=name)
    return next(iter(found)) if found else None


def planner_identity(name: str, options: dict | None = None) -> dict:
    """The options a result is recorded with and ``--resume`` compares: ``options`` plus what an entry-point
    planner adds to name its inputs by content (the factory's module's ``planner_identity(options)``; LiloDriver adds
    its memory's digest). Why: a memory is named by its path, and a memory changed since under the same path
    must not have its old results reused."""
    options = dict(options or {})
    ep = None if name in PLANNERS else _entry_point(name)
    module = inspect.getmodule(ep.load()) if ep is not None else None
    hook = getattr(module, 'planner_identity', None)
    return hook(options) if hook is not None else options


def planner_names() -> list[str]:
    """Every planner name: this package's and those registered under the ``lilo.planners`` entry points."""
    return sorted(set(PLANNERS) | {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})


def check_planner(name: str, options: dict | None = None) -> None:
    """ConfigError for an unknown name, or for options given to a planner that takes none."""
    if name not in PLANNERS and _entry_point(name) is None:
        raise ConfigError(f'unknown planner {name!r}; available: {", ".join(planner_names())}')
    if options and name in PLANNERS:
        raise ConfigError(f'planner {name!r} takes no options, got {", ".join(sorted(options))}')


def build_planner(name: str, scenario: Scenario, options: dict | None = None) -> AbstractPlanner:
    check_planner(name, options)
    if name in PLANNERS:
        return PLANNERS[name](scenario)
    return _entry_point(name).load()(scenario, **(options or {}))
