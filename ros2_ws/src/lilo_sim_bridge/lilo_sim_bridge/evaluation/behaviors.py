"""Several PDM-Closed behaviors on one scenario: the planner-generation task of the memory's grid search.

A task names one scenario and a list of :class:`BehaviorParameters` (as dicts, so it crosses process and
Ray boundaries). The scenario is loaded once, and what does not depend on the behavior is built once and
shared by every candidate: the map API (cached per process), the repaired route with its red-light
geometry, the drivable-area raster and the forecast of every object of every replayed frame
(:class:`~lilo_planner.pdm.planner.PDMShared`; the scores are those of each candidate alone, pinned by
``tests/test_pdm_pinned_scores.py``); a process keeps the last scenario it ran with that work, so
one-behavior tasks on the same scenario share it too. Each candidate then
runs the same closed loop and metrics as :func:`lilo_sim_bridge.evaluation.runner.run_task`, and returns the
same result fields plus the behavior; a task that asks for ``drives`` also returns each drive's record fields
(:func:`~lilo_sim_bridge.evaluation.results.drive_fields`), which an evaluation of any planner that drives
the whole scenario with that behavior can reuse (:mod:`lilo_sim_bridge.evaluation.drives`).

A task may also be an ordered search (``until``): its behaviors run in order only until one scores at least
a threshold, and those after it are skipped (no result), except the ones it names to run anyway. That is how
the library resolves a scenario to its oracle (:mod:`lilo_memory.rivals`): nothing scores above a perfect
drive, so the behaviors after the first perfect one cannot change it.
"""

from __future__ import annotations

import time
from collections.abc import Collection

from lilo_common.errors import LiloError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, load_scenario
from lilo_sim_bridge.evaluation.runner import run_local, run_on_ray

#: The last (task key, (scenario, PDMShared)) this process ran: the memory sends one behavior per task, so
#: that each result is committed as it arrives, and a worker's consecutive candidates on one scenario still
#: load it and build the shared work once.
_LAST: list = [None, None]


def behaviors_task(
    ref: ScenarioRef,
    maps_root,
    behaviors,
    share: bool = True,
    drives: bool = False,
    until: tuple[float, Collection[int]] | None = None,
) -> dict:
    """A plain-dict task; ``share=False`` rebuilds the behavior-independent work per candidate (to measure);
    ``drives``: each result also carries its drive's record fields under ``drive``; ``until`` (score 0-1,
    indices): once a behavior has scored at least ``score``, the later ones are skipped but those at
    ``indices`` (of ``behaviors``)."""
    if until is not None and any(not 0 <= i < len(behaviors) for i in until[1]):
        raise ValueError(f'until: indices {sorted(until[1])} outside the {len(behaviors)} behaviors')
    return {
        'maps_root': str(maps_root),
        'db_path': str(ref.db_path),
        'token': ref.token,
        'scenario_type': ref.scenario_type,
        'log_name': ref.log_name,
        'map_name': ref.map_name,
        'timestamp_us': ref.timestamp_us,
        'behaviors': [b.to_dict() for b in behaviors],
        'share': share,
        'drives': drives,
        'until': None if until is None else {'score': float(until[0]), 'always': sorted(int(i) for i in until[1])},
    }


def _task_options():
    """The PDM-Closed variant every task drives: the default one."""
    from lilo_planner.pdm.planner import PDMOptions

    return PDMOptions()


def task_drive_key(behavior) -> str:
    """The drive key of ``behavior``'s run in a task (:func:`lilo_planner.pdm.planner.drive_key`)."""
    from lilo_planner.pdm.planner import drive_key

    return drive_key(_task_options(), behavior)


def run_behaviors_task(task: dict) -> list[dict]:
    """One result dict per behavior: status, score (0-1), metrics, timing; a failure names its reason."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run(task)


def _run(task: dict) -> list[dict]:
    from lilo_planner.behavior import BehaviorParameters
    from lilo_planner.pdm.planner import PDMClosedPlanner, PDMShared
    from lilo_sim_bridge.evaluation.results import drive_fields
    from lilo_sim_bridge.metrics import compute_metrics
    from lilo_sim_bridge.simulation import run_simulation

    base = {k: task[k] for k in ('token', 'scenario_type', 'log_name', 'map_name')}
    ref = ScenarioRef(
        task['db_path'], task['token'], task['scenario_type'], task['log_name'], task['map_name'], task['timestamp_us']
    )
    t0 = time.perf_counter()
    share = task.get('share', True)
    key = (task['maps_root'], task['db_path'], task['token'], task['timestamp_us'])
    if share and _LAST[0] == key:
        scenario, shared = _LAST[1]
    else:
        try:
            scenario = load_scenario(ref, task['maps_root'])
        except LiloError as exc:
            return [{**base, 'behavior': b, 'status': 'failed', 'reason': str(exc)} for b in task['behaviors']]
        shared = PDMShared() if share else None
        if share:
            _LAST[:] = [key, (scenario, shared)]
    load_s = time.perf_counter() - t0
    out = []
    until = task.get('until')
    always = set(until['always']) if until else set()
    found = False
    for i, data in enumerate(task['behaviors']):
        if found and i not in always:
            continue  # the ordered search has its result
        t1 = time.perf_counter()
        try:
            planner = PDMClosedPlanner(
                BehaviorParameters.from_dict(data), _task_options(), shared=shared or PDMShared()
            )
            history = run_simulation(scenario, planner)
            metrics = compute_metrics(history, scenario)
        except LiloError as exc:
            out.append({**base, 'behavior': data, 'status': 'failed', 'reason': str(exc)})
            continue
        except Exception as exc:
            out.append({**base, 'behavior': data, 'status': 'failed', 'reason': f'{type(exc).__name__}: {exc}'})
            continue
        out.append(
            {
                **base,
                'behavior': data,
                'status': 'ok',
                'score': metrics['score'],
                'metrics': metrics['scores'],
                'timing': {'load_s': load_s, 'run_s': time.perf_counter() - t1},
                **({'drive': drive_fields(history, metrics)} if task.get('drives') else {}),
            }
        )
        found = found or (until is not None and metrics['score'] >= until['score'])
        load_s = 0.0  # paid once per task
    return out


def evaluate_behaviors(tasks: list[dict], on_result, workers: int = 1, use_ray: bool = False, ray_address=None):
    """Run tasks on the runner's local pool (or Ray); ``on_result`` gets each task's list as it finishes."""
    if use_ray:
        run_on_ray(tasks, ray_address, on_result, fn=run_behaviors_task)
    else:
        run_local(tasks, workers, on_result, fn=run_behaviors_task)
