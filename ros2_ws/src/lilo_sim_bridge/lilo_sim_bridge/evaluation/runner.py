"""Runs one planner over scenarios on a local process pool (default) or on Ray, with a progress bar.

Each task loads its scenario from the log, simulates, scores and returns a plain dict (a record of
:mod:`~lilo_sim_bridge.evaluation.results`); the parent writes it to ``OUT/scenarios/<planner>/<token>.json``
as soon as it arrives (atomically), so an interrupted run keeps every finished scenario and ``resume=True``
skips the ones that finished ``ok`` (a failed one runs again, its cause may be fixed). Results are keyed and
sorted by token, so the summary is the same whatever the worker kind or the completion order.

Nothing outlives or hangs the run: OUT is locked for the run (:class:`OutputLock`), pool workers watch their
parent and exit when it dies (even by SIGKILL, which no handler sees), SIGTERM stops the run as Ctrl-C
does and an interrupted run kills its workers instead of waiting for them (:mod:`lilo_common.stopping`), and ``--ray ADDRESS`` gives up after :data:`RAY_CONNECT_TIMEOUT_S` instead of retrying forever.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from concurrent.futures import FIRST_COMPLETED, wait
from contextlib import nullcontext
from importlib.metadata import entry_points
from pathlib import Path

from tqdm import tqdm

from lilo_common.atomic import remove_stale_temps
from lilo_common.cli import describe_os_error
from lilo_common.errors import ConfigError, LiloError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, load_scenario
from lilo_common.stopping import terminate_as_interrupt, worker_pool
from lilo_sim_bridge.evaluation.results import (
    SUMMARY,
    OutputLock,
    build_summary,
    check_one_planner,
    drive_record,
    failed_record,
    load_finished,
    ok_record,
    scenario_dir,
    write_json_atomic,
    write_result,
)

#: Seconds ``--ray ADDRESS`` waits for the cluster (TCP reach, then ``ray.init``) before giving up.
RAY_CONNECT_TIMEOUT_S = 30.0
#: Seconds a local Ray cluster (``--ray`` without an address) may take to start on a busy machine.
RAY_START_TIMEOUT_S = 180.0

log = logging.getLogger(__name__)


def graph_runner():
    """The graph runner module of lilo_bringup, found through the ``lilo.graph`` entry point.

    lilo_bringup sits above every package (it wires the nodes), so this package never imports it by name.
    """
    found = entry_points(group='lilo.graph', name='runner')
    if not found:
        raise ConfigError('--graph needs the lilo_bringup package (pip install -e ros2_ws/src/lilo_bringup)')
    return next(iter(found)).load()


def scenario_task(
    planner: str,
    ref: ScenarioRef,
    maps_root,
    graph: bool = False,
    planner_options: dict | None = None,
    drive_cache=None,
) -> dict:
    """A plain-dict task (picklable for any worker kind); ``graph``: run it through the node graph;
    ``planner_options``: keyword options of an entry-point planner (LiloDriver's memory, reasoner, model);
    ``drive_cache``: a folder of reusable drives (:mod:`~lilo_sim_bridge.evaluation.drives`)."""
    return {
        'planner': planner,
        'planner_options': dict(planner_options or {}),
        'maps_root': str(maps_root),
        'db_path': ref.db_path,
        'token': ref.token,
        'scenario_type': ref.scenario_type,
        'log_name': ref.log_name,
        'map_name': ref.map_name,
        'timestamp_us': ref.timestamp_us,
        'graph': graph,
        'drive_cache': str(drive_cache) if drive_cache is not None else None,
    }


def run_task(task: dict) -> dict:
    """Simulate and score one scenario; any failure becomes a 'failed' result with its reason.

    BLAS runs single-threaded inside: the controller's small dense solves are 20-100x slower with
    OpenBLAS threads on a busy 2-core machine, and the parallelism is across scenarios anyway.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_task(task)


def _run_task(task: dict) -> dict:
    from lilo_sim_bridge.planner_registry import build_planner

    base = {k: task[k] for k in ('planner', 'token', 'scenario_type', 'log_name', 'map_name')}
    t0 = time.perf_counter()
    try:
        ref = ScenarioRef(
            task['db_path'],
            task['token'],
            task['scenario_type'],
            task['log_name'],
            task['map_name'],
            task['timestamp_us'],
        )
        scenario = load_scenario(ref, task['maps_root'])
        options = task.get('planner_options') or {}
        if task.get('graph'):
            history = graph_runner().simulate_through_graph(
                task['db_path'], task['token'], task['maps_root'], task['planner'], **options
            )
            return _record(task, scenario, history, getattr(history, 'decisions', None), t0)
        planner = build_planner(task['planner'], scenario, options)
        return _drive(task, scenario, planner, t0)
    except LiloError as exc:
        return failed_record(base, str(exc))
    except Exception as exc:
        return failed_record(base, f'{type(exc).__name__}: {exc}')


def _drive(task: dict, scenario, planner, t0: float) -> dict:
    """Simulate ``planner`` on ``scenario``, or reuse the drive of a planner that fixes its behavior on the first
    tick (``fixed_drive``) from the task's drive cache."""
    from lilo_sim_bridge.evaluation.drives import DriveCache
    from lilo_sim_bridge.simulation import finish_simulation, planner_failure, start_simulation

    loop = start_simulation(scenario, planner)
    cache = DriveCache(task['drive_cache']) if task.get('drive_cache') and hasattr(planner, 'fixed_drive') else None
    key = None
    if cache is not None:
        try:
            key = planner.fixed_drive(loop.planner_input(), loop.last_planning_us)
        except Exception as exc:
            raise planner_failure(loop, planner, exc) from exc
    drive = cache.get(scenario.token, scenario.log_name, key) if key is not None else None
    if drive is not None:
        timing = {'simulation_s': time.perf_counter() - t0, 'metrics_s': 0.0, 'drive': 'reused'}
        extra = _extra(task, getattr(planner, 'decisions', None))
        return drive_record(task['planner'], scenario, drive, timing=timing, **extra)
    history = finish_simulation(loop, planner)
    record = _record(task, scenario, history, getattr(planner, 'decisions', None), t0)
    if key is not None:
        try:
            cache.put(scenario.token, scenario.log_name, {key: record})
        except OSError as err:  # the drive is still this run's result; only its reuse is lost
            log.warning('scenario %s: cannot keep its drive: %s', scenario.token, describe_os_error(err))
    return record


def _record(task: dict, scenario, history, decisions, t0: float) -> dict:
    from lilo_sim_bridge.metrics import compute_metrics

    t1 = time.perf_counter()
    metrics = compute_metrics(history, scenario)
    t2 = time.perf_counter()
    timing = {'simulation_s': t1 - t0, 'metrics_s': t2 - t1, **history.timing}
    return ok_record(task['planner'], scenario, history, metrics, timing=timing, **_extra(task, decisions))


def _extra(task: dict, decisions) -> dict:
    # a planner that reasons (LiloDriver) keeps its decisions in ``decisions``; recorded with the result
    extra = {'decisions': [d.to_dict() for d in decisions]} if decisions is not None else {}
    return {'planner_options': task.get('planner_options') or {}, **extra}


def run_local(tasks, workers, on_result, fn=run_task):
    """``fn`` over plain-dict tasks on a local process pool (in this process for one worker)."""
    if workers <= 1:
        for task in tasks:
            on_result(fn(task))
        return
    with worker_pool(workers) as pool:
        pending = {pool.submit(fn, t) for t in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                on_result(fut.result())


def run_on_ray(tasks, address, on_result, fn=run_task):
    """``fn`` over plain-dict tasks on Ray at ``address`` (None or 'local': a local 2-CPU cluster)."""
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    os.environ.setdefault('RAY_DEDUP_LOGS', '0')
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(f'--ray needs the ray package: {exc}') from None
    started = not ray.is_initialized()
    if started:
        kwargs = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR, configure_logging=True)
        if address in (None, 'local'):
            _ray_init(ray, None, RAY_START_TIMEOUT_S, num_cpus=min(2, os.cpu_count() or 1), **kwargs)
        else:
            _probe(address)
            _ray_init(ray, address, RAY_CONNECT_TIMEOUT_S, **kwargs)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=1.0)  # short: signals get through
            for ref in done:
                on_result(ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def _probe(address: str) -> None:
    """A cluster address that no TCP connection reaches fails at once, naming it (ray.init would retry)."""
    host, sep, port = address.rpartition(':')
    if not sep or not port.isdigit() or address.startswith(('ray://', 'auto')):
        return  # ray:// client addresses and 'auto' are Ray's to resolve (still bounded by _ray_init)
    try:
        socket.create_connection((host.strip('[]') or '127.0.0.1', int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise LiloError(f'cannot reach Ray at {address}: {err.strerror or err}') from None


class _RayTimeout(BaseException):
    """The timer's signal inside ``ray.init``: a BaseException, because Ray's connect loop retries after any
    ``Exception`` (a LiloError raised there was swallowed, and ``ray.init`` on an address that accepts TCP but
    is no Ray cluster went on for minutes)."""


def _ray_init(ray, address: str | None, timeout_s: float, **kwargs) -> None:
    """``ray.init(address=address, **kwargs)`` bounded by ``timeout_s``, in the calling thread.

    Ray's driver must start in the thread that later shuts it down: one started from a helper thread is
    terminated by Ray's core worker a minute after ``ray.shutdown()`` ("Failed to connect to GCS"). So the
    bound is a timer signal, which (like SIGINT, and SIGTERM under
    :func:`~lilo_common.stopping.terminate_as_interrupt`) interrupts the wait in the main thread the next time
    Ray's connect loop is back in Python (each of its GCS attempts may block up to about 30 s in C++). Off the
    main thread there are no signals; :func:`_probe` still fails an unreachable address at once.
    """
    where = f'cannot start or reach Ray ({address or "local"})'

    def expire(signum, frame):
        raise _RayTimeout

    on_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGALRM, expire) if on_main else None
    if on_main:
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        ray.init(address=address, **kwargs)
    except _RayTimeout:
        ray.shutdown()  # whatever the cut-off init had started
        raise LiloError(f'{where}: no answer in {timeout_s:g} s') from None
    except Exception as exc:
        raise LiloError(f'{where}: {exc}') from None
    finally:
        if on_main:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def evaluate(
    planner_name: str,
    refs: list[ScenarioRef],
    maps_root,
    workers: int | None = None,
    out=None,
    *,
    ray_address: str | None = None,
    use_ray: bool = False,
    resume: bool = False,
    split: str | None = None,
    progress: bool = True,
    graph: bool = False,
    planner_options: dict | None = None,
    drive_cache=None,
) -> dict:
    """Simulate ``planner_name`` on every scenario of ``refs`` and return the summary dict.

    With ``out``, per-scenario results go to ``out/scenarios/<token>.json`` as they finish, the summary to
    ``out/summary.json``; ``resume`` reuses finished results found there. ``workers``: local processes
    (default: CPU count; 1 = in this process); ``use_ray``: run the same tasks on Ray at ``ray_address``
    (None or 'local' = a local 2-CPU cluster); ``graph``: drive each scenario through the node graph on the
    lockstep host (lilo_bringup's graph runner, see :func:`graph_runner`) instead of calling the planner directly;
    ``planner_options``: passed to an entry-point planner's factory (and to the graph runner) in every task,
    with what names its inputs by content (:func:`~lilo_sim_bridge.planner_registry.planner_identity`);
    ``drive_cache``: a folder where the drives of a planner that fixes its behavior on the first tick are kept
    and reused (:mod:`~lilo_sim_bridge.evaluation.drives`; the direct run only, not ``graph``).
    """
    from lilo_sim_bridge.planner_registry import check_planner, planner_identity

    check_planner(planner_name, planner_options)
    planner_options = planner_identity(planner_name, planner_options)
    if graph:
        graph_runner().graph_planner(planner_name)
    out = Path(out) if out is not None else None
    refs = sorted(refs, key=lambda r: r.token)
    with OutputLock(out, f'planner {planner_name}') if out is not None else nullcontext():
        if out is not None:
            check_one_planner(out, planner_name)
            for folder in (out, scenario_dir(out, planner_name)):
                remove_stale_temps(folder)

        def make_task(ref: ScenarioRef) -> dict:
            return scenario_task(planner_name, ref, maps_root, graph, planner_options, drive_cache)

        def run(tasks: list[dict], on_result) -> None:
            if use_ray:
                run_on_ray(tasks, ray_address, on_result)
            else:
                run_local(tasks, workers or os.cpu_count() or 1, on_result)

        return _evaluate(planner_name, refs, out, resume, split, progress, planner_options, make_task, run)


def _evaluate(planner_name, refs, out, resume, split, progress, planner_options, make_task, run):
    """The body of :func:`evaluate`, run while OUT is locked: ``make_task`` makes a scenario's task, ``run``
    runs tasks on the chosen workers."""
    results: dict[str, dict] = {}
    if resume and out is not None:
        wanted = {r.token for r in refs}
        finished = load_finished(out, planner_name, dict(planner_options or {})).items()
        results = {t: r for t, r in finished if t in wanted and r['status'] == 'ok'}
    tasks = [make_task(r) for r in refs if r.token not in results]
    bar = tqdm(
        total=len(refs),
        initial=len(results),
        desc=f'eval {planner_name}',
        unit='scenario',
        disable=not progress,
        dynamic_ncols=True,
    )

    def on_result(result: dict) -> None:
        if out is not None:
            try:
                write_result(out, result)
            except OSError as err:  # e.g. a folder where the record goes: this scenario fails, the run goes on
                result = failed_record(result, f'cannot write its result: {describe_os_error(err)}')
                log.error('scenario %s: %s', result['token'], result['reason'])
        results[result['token']] = result
        bar.update(1)
        failed = sum(r['status'] != 'ok' for r in results.values())
        if failed:
            bar.set_postfix(failed=failed)

    try:
        if tasks:
            with terminate_as_interrupt():
                run(tasks, on_result)
    finally:
        bar.close()
    summary = build_summary(planner_name, split, list(results.values()))
    if out is not None:
        write_json_atomic(out / SUMMARY, summary)
    return summary
