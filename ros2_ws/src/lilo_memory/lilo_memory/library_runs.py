"""Every library behavior on every scenario of a split, simulated once and kept in a folder.

What the rivals' table (:mod:`lilo_memory.rivals`) is computed from. One task per scenario carries all the
behaviors still missing for it (:mod:`lilo_sim_bridge.evaluation.behaviors`), so the scenario's loading,
route and drivable area are built once and shared. Each scenario's scores are written to
``OUT/<token>.json`` (temporary file + rename) as soon as its task returns, so an interrupted run resumes
where it stopped and a rerun simulates nothing it already has. A file is trusted only for the same log and
the same code version (:func:`lilo_memory.code_version.code_version`); results of older code are
simulated again.

``cache_from``: memory files whose simulation caches are read (never written) first, for the same
scenario (token and log name) and code version, as ``lilo memory evolve --cache-from`` does: an experiment
that has evolved its memories on a learning split pays only for the behaviors the grid search skipped.

``drives``: a drive folder (:mod:`lilo_sim_bridge.evaluation.drives`, ``lilo eval --drive-cache``) read
before simulating and filled with every drive simulated here. An experiment's evaluations of PDM-Closed and
LiloDriver on a scored split keep their drives there, so the library takes those behaviors from them, and an
evaluation after the library (a LiloDriver rerun) simulates none of the library's behaviors again.

``rivals``: resolve each scenario only to its oracle (:mod:`lilo_memory.rivals`) plus the behaviors the
rivals' table scores there (best fixed, the type's best per type): the library order is searched until the
first behavior at the ceiling (CLS-NR 100), inside the scenario's task, so the behaviors after it are never
driven. The scores returned then hold those behaviors only; the oracle, the oracle's behavior and the rivals'
scores are those of the full library, to the digit. A later call without ``rivals`` fills in the rest.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Mapping
from pathlib import Path

from lilo_common.atomic import write_text_atomic
from lilo_common.dataset import maps_root
from lilo_common.errors import DataError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef
from lilo_memory.code_version import code_version
from lilo_memory.rivals import CEILING, needed_behaviors
from lilo_planner.behavior import BehaviorParameters
from lilo_sim_bridge.evaluation.results import SCORE_SCALE, to_percent

FORMAT = 1


def _load(path: Path, ref: ScenarioRef, code: str) -> dict[str, dict]:
    """The stored results of ``ref`` by value hash, or {} when the file is absent or of other code."""
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DataError(
            f'{path}: not a library result file ({exc}); delete it to simulate the scenario again'
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get('results'), dict):
        raise DataError(f'{path}: not a library result file (no results object)')
    if data.get('code_version') != code or data.get('log_name') != ref.log_name:
        return {}
    return data['results']


def _save(path: Path, ref: ScenarioRef, code: str, results: dict[str, dict]) -> None:
    payload = {
        'format': FORMAT,
        'token': ref.token,
        'log_name': ref.log_name,
        'scenario_type': ref.scenario_type,
        'code_version': code,
        'results': results,
    }
    write_text_atomic(path, json.dumps(payload, indent=1, sort_keys=True))


def _borrow(banks, ref: ScenarioRef, todo: list[BehaviorParameters], code: str, results: dict) -> None:
    """Move what the ``cache_from`` memories hold for ``ref`` from ``todo`` into ``results``."""
    for bank in banks:
        row = bank.row_of.get(ref.token)
        if row is None or bank.refs[row][0] != ref.log_name:
            continue
        for b in list(todo):
            hit = bank.cached(ref.token, b, code)
            if hit is not None:
                results[b.value_hash] = {'identity': b.identity, 'status': hit.status, 'score': hit.score}
                todo.remove(b)


def library_scores(
    refs: list[ScenarioRef],
    data_dir,
    behaviors: tuple[BehaviorParameters, ...],
    out: Path,
    workers: int = 1,
    cache_from: tuple[str, ...] = (),
    progress: bool = True,
    use_ray: bool = False,
    ray_address: str | None = None,
    drives=None,
    rivals: Mapping[str, Collection[str]] | None = None,
) -> dict[str, dict[str, float]]:
    """{token: {behavior identity: CLS-NR 0-100}} for every ref and behavior (a failed simulation scores 0),
    simulating only what ``out``, ``cache_from`` and ``drives`` lack; with ``rivals`` ({token: identities}),
    only as far as each scenario's oracle and those behaviors need (module doc)."""
    from tqdm import tqdm

    from lilo_memory.bank import MemoryBank
    from lilo_sim_bridge.evaluation.behaviors import behaviors_task, evaluate_behaviors, task_drive_key
    from lilo_sim_bridge.evaluation.drives import DriveCache

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    code = code_version()
    stored: dict[str, dict[str, dict]] = {}
    todo: dict[str, list[BehaviorParameters]] = {}
    by_token = {r.token: r for r in refs}
    banks = [MemoryBank.open(p, readonly=True) for p in cache_from]
    cache = DriveCache(drives) if drives is not None else None
    try:
        for ref in refs:
            results = _load(out / f'{ref.token}.json', ref, code)
            missing = [b for b in behaviors if b.value_hash not in results]
            before = len(missing)
            if missing and banks:
                _borrow(banks, ref, missing, code, results)
            if missing and cache is not None:
                _reuse_drives(cache, ref, missing, results)
            if len(missing) < before:
                _save(out / f'{ref.token}.json', ref, code, results)
            stored[ref.token] = results
            if missing:
                todo[ref.token] = missing
    finally:
        for bank in banks:
            bank.close()
    always: dict[str, list[int]] = {}
    if rivals is not None:
        for token in list(todo):
            todo[token], always[token] = _to_oracle(behaviors, stored[token], todo[token], rivals.get(token, ()))
            if not todo[token]:
                del todo[token]
    root = maps_root(data_dir)
    tasks = [
        behaviors_task(
            by_token[t],
            root,
            bs,
            drives=cache is not None,
            until=(CEILING / SCORE_SCALE, always[t]) if t in always else None,
        )
        for t, bs in todo.items()
    ]
    bar = tqdm(total=len(tasks), desc=f'library x{len(behaviors)}', unit='scenario', disable=not progress)

    def on_result(results: list[dict]) -> None:
        token = results[0]['token']
        for r in results:
            b = BehaviorParameters.from_dict(r['behavior'])
            ok = r['status'] == 'ok'
            stored[token][b.value_hash] = {
                'identity': b.identity,
                'status': r['status'],
                'score': to_percent(r['score']) if ok else None,
                **({} if ok else {'reason': r.get('reason', '')}),
            }
        _save(out / f'{token}.json', by_token[token], code, stored[token])
        if cache is not None:
            kept = {
                task_drive_key(BehaviorParameters.from_dict(r['behavior'])): r['drive'] for r in results if 'drive' in r
            }
            cache.put(token, by_token[token].log_name, kept)
        bar.update(1)

    try:
        if tasks:
            evaluate_behaviors(tasks, on_result, workers, use_ray, ray_address)
    finally:
        bar.close()
    return {
        ref.token: {
            b.identity: _score(stored[ref.token][b.value_hash]) for b in behaviors if b.value_hash in stored[ref.token]
        }
        for ref in refs
    }


def _to_oracle(behaviors, results: dict, missing: list, required) -> tuple[list, list[int]]:
    """(the behaviors to drive, in library order; the positions among them of the ``required`` ones): the
    missing ones before the first known score at the ceiling, which the task searches in order until one is
    at the ceiling, and the required ones still missing, which it drives whatever it finds."""
    known = {r['identity']: _score(r) for r in results.values()}
    search = set(needed_behaviors(known, [b.identity for b in behaviors]))
    todo = [b for b in missing if b.identity in search or b.identity in required]
    return todo, [i for i, b in enumerate(todo) if b.identity in required]


def _reuse_drives(cache, ref: ScenarioRef, todo: list[BehaviorParameters], results: dict) -> None:
    """Move the behaviors whose drive of ``ref`` the drive folder holds from ``todo`` into ``results``."""
    from lilo_sim_bridge.evaluation.behaviors import task_drive_key

    for b in list(todo):
        drive = cache.get(ref.token, ref.log_name, task_drive_key(b))
        if drive is not None:
            results[b.value_hash] = {'identity': b.identity, 'status': 'ok', 'score': to_percent(drive['score'])}
            todo.remove(b)


def _score(result: dict) -> float:
    return float(result['score']) if result['status'] == 'ok' and result['score'] is not None else 0.0


def stored_scores(folder: Path) -> dict[str, dict[str, float]]:
    """{token: {behavior identity: CLS-NR 0-100}} of the result files in ``folder`` (one split's, as
    :func:`library_scores` keeps them) that this code wrote; a failed simulation scores 0."""
    code, out = code_version(), {}
    for path in sorted(Path(folder).glob('*.json')):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DataError(f'{path}: not a library result file ({exc})') from None
        if isinstance(data, dict) and data.get('code_version') == code and isinstance(data.get('results'), dict):
            out[data.get('token', path.stem)] = {r['identity']: _score(r) for r in data['results'].values()}
    return out


def library_table(
    data_dir,
    split: str,
    out: Path,
    grid: str | None = None,
    fixed_from: tuple[str, ...] = (),
    types=None,
    per_type: int | None = None,
    workers: int = 1,
    cache_from: tuple[str, ...] = (),
    progress: bool = True,
    drives=None,
):
    """The rivals' table of ``split`` (:func:`lilo_memory.rivals.rival_table`), every split's scores kept
    under ``out/<split>/``. ``fixed_from``: the splits best fixed and the best per type are chosen on (their
    scenarios pooled); empty, they are chosen on ``split`` itself, in hindsight. ``drives``: the drive folder
    ``split``'s runs share (:func:`library_scores`)."""
    from lilo_common.dataset import load_split
    from lilo_memory.library import behavior_library
    from lilo_memory.rivals import best_fixed, best_per_type, rival_table

    behaviors = behavior_library(grid)
    order = [b.identity for b in behaviors]

    def scores_of(name: str, drive_folder=None):
        refs = load_split(data_dir, name, types=types, per_type=per_type)
        if not refs:
            raise DataError(
                f'{data_dir}: split {name!r} holds no scenarios' + (f' of {", ".join(types)}' if types else '')
            )
        scores = library_scores(
            refs, data_dir, behaviors, Path(out) / name, workers, cache_from, progress, drives=drive_folder
        )
        return scores, {r.token: r.scenario_type for r in refs}

    fixed = per_type_choice = None
    if fixed_from:
        pooled, pooled_types = {}, {}
        for name in fixed_from:
            s, t = scores_of(name)
            pooled |= s
            pooled_types |= t
        fixed = best_fixed(pooled, order)
        per_type_choice = best_per_type(pooled, pooled_types, order)
    scores, scenario_types = scores_of(split, drives)
    chosen_on = ' + '.join(fixed_from) if fixed_from else 'hindsight'
    return rival_table(scores, scenario_types, order, fixed, per_type_choice, chosen_on)
