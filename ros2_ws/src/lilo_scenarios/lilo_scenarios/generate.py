"""Generate a benchmark split into a dataset folder: DIR/maps (every town) and DIR/splits/<split>/*.db.

Scenario ``k`` of type ``t`` in split ``p`` with seed ``S`` draws from ``numpy.random.default_rng([S,
split_id(p), type_id(t), k])``: the four splits use disjoint seed streams, so they never share a scenario,
and a run is reproducible file for file. Each log is written by the data layer (temp file + rename).
``train`` and ``val14`` are random draws; ``test14-hard`` and ``learn14-hard`` are selected from a pool of
candidates scored by PDM-Closed (:mod:`lilo_scenarios.selection`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilo_common.atomic import remove_stale_temps, write_text_atomic
from lilo_common.dataset import IN_PROGRESS, MAPS_DIR, SPLITS_DIR
from lilo_common.errors import ConfigError, DataError
from lilo_common.maps.gpkg import write_maps_root
from lilo_common.nuplan_db.log_data import LogData
from lilo_common.nuplan_db.writer import write_log
from lilo_common.stopping import worker_pool
from lilo_scenarios.log_builder import build_log, ego_columns
from lilo_scenarios.map_export import network_to_map
from lilo_scenarios.quality import expert_problems
from lilo_scenarios.selection import POOL_FACTOR, pool_dir, read_selection, select_split
from lilo_scenarios.situations import SCENARIO_TYPES, Situation, build_situation, simulate_situation
from lilo_scenarios.towns import TOWNS, build_town
from lilo_scenarios.traffic import Rollout

#: Split name -> (seed-stream id, hard variant, default scenarios per type, selected from a scored pool).
#: ``learn14-hard`` is the hard pool the memory may learn from; ``test14-hard`` is for scoring only.
SPLITS = {
    'train': (0, False, 100, False),
    'val14': (1, False, 20, False),
    'test14-hard': (2, True, 20, True),
    'learn14-hard': (3, True, 20, True),
}


@dataclass(frozen=True, slots=True)
class Job:
    split: str
    seed: int
    scenario_type: str
    index: int
    db_dir: str

    @property
    def log_name(self) -> str:
        return f'lilo-{self.split}-s{self.seed}-{self.scenario_type}-{self.index:05d}'


def write_maps(data_dir) -> list[Path]:
    """Write the GeoPackage of every town under DIR/maps (the towns do not depend on seeds or splits)."""
    return write_maps_root(Path(data_dir) / MAPS_DIR, [network_to_map(build_town(name)) for name in TOWNS])


def seed_sequence(split: str, seed: int, scenario_type: str, index: int) -> list[int]:
    """The entropy of scenario ``index`` of a type in a split (recorded in selection.json)."""
    return [seed, SPLITS[split][0], SCENARIO_TYPES.index(scenario_type), index]


def scenario_rng(split: str, seed: int, scenario_type: str, index: int) -> np.random.Generator:
    return np.random.default_rng(seed_sequence(split, seed, scenario_type, index))


MAX_DRAWS = 30


def accepted_draw(job: Job) -> tuple[Situation, Rollout]:
    """Draw situations from the job's stream until the expert passes :func:`expert_problems`."""
    rng = scenario_rng(job.split, job.seed, job.scenario_type, job.index)
    problems: list[str] = []
    for _ in range(MAX_DRAWS):
        situation = build_situation(job.scenario_type, rng, hard=SPLITS[job.split][1])
        rollout = simulate_situation(situation)
        problems = expert_problems(situation, rollout, ego_columns(rollout))
        if not problems:
            return situation, rollout
    raise RuntimeError(f'{job.log_name}: no acceptable draw in {MAX_DRAWS} ({problems[0]})')


def build_scenario_log(job: Job) -> LogData:
    return build_log(*accepted_draw(job), job.log_name)


def run_job(job: Job) -> tuple[str, str]:
    write_log(build_scenario_log(job), Path(job.db_dir) / f'{job.log_name}.db')
    return job.log_name, job.scenario_type


def jobs_for(split: str, out_dir, per_type: int, seed: int, types=SCENARIO_TYPES, db_dir=None) -> list[Job]:
    if split not in SPLITS:
        raise ConfigError(f'unknown split {split!r} (choose from {", ".join(SPLITS)})')
    if per_type < 1:
        raise ConfigError(f'--per-type must be at least 1, got {per_type}')
    if seed < 0:
        raise ConfigError(f'--seed must be non-negative, got {seed}')
    unknown = [t for t in types if t not in SCENARIO_TYPES]
    if unknown:
        raise ConfigError(f'unknown scenario type(s): {", ".join(unknown)}')
    db_dir = str(db_dir or Path(out_dir) / SPLITS_DIR / split)
    return [Job(split, seed, t, k, db_dir) for k in range(per_type) for t in types]


def _log_pattern(split: str, types) -> re.Pattern:
    kinds = '|'.join(re.escape(t) for t in types)
    return re.compile(rf'^lilo-{re.escape(split)}-s(\d+)-({kinds})-(\d+)\.db$')


def existing_draw(
    split: str, out_dir, per_type: int, seed: int = 0, types=SCENARIO_TYPES, pool_factor: int = POOL_FACTOR
) -> list[Path] | None:
    """The split's logs when its folder already holds what :func:`generate_split` would write with these
    arguments; None when it must be generated (absent, empty, or an interrupted generation).

    A random split may hold more scenarios a type of the same seed: scenario ``k`` does not depend on the
    count, and a loader's per-type limit keeps the first ones. A selected split must match its record
    (selection.json) exactly, since the lowest ``n`` of a larger pool are other scenarios. A folder whose logs
    this generator did not write (real nuPlan logs) is used as it is. Any other draw (another seed, size, pool
    or set of types) raises :class:`DataError` naming the folder: its logs, and whatever was learned or scored
    from them, are not silently mixed with this run's."""
    jobs = jobs_for(split, out_dir, per_type, seed, types)
    folder = Path(out_dir) / SPLITS_DIR / split
    if not folder.is_dir() or (folder / IN_PROGRESS).is_file():
        return None
    logs = sorted(folder.glob('*.db'))
    if not logs:
        return None
    pattern = _log_pattern(split, SCENARIO_TYPES)
    if not any(pattern.match(p.name) for p in logs):
        return logs
    wanted = f'{per_type} a type of seed {seed}'
    if SPLITS[split][3]:
        try:
            record = read_selection(folder)
        except (OSError, ValueError) as e:
            raise DataError(f'{folder}: no readable generator record ({e}); remove the folder to generate it') from e
        found = (record.get('seed'), record.get('per_type'), record.get('pool_per_type'))
        if found != (seed, per_type, per_type * pool_factor) or not set(types) <= set(record.get('cut', {})):
            raise DataError(
                f'{folder}: holds {found[1]} a type of seed {found[0]} (pool {found[2]}, '
                f'{len(record.get("cut", {}))} types), not {wanted} (pool {per_type * pool_factor}, '
                f'{len(types)} types); remove it or use another dataset folder'
            )
        kept = {c['log_name'] for c in record.get('candidates', []) if c.get('selected')}
        missing = sorted(kept - {p.stem for p in logs})
        if missing:
            raise DataError(
                f'{folder}: {len(missing)} selected log(s) missing ({missing[0]}.db, ...); remove the '
                'folder to generate it again'
            )
        return logs
    # each log this generator wrote: its (seed, type)
    ours = {m.group(0): (int(m.group(1)), m.group(2)) for p in logs if (m := pattern.match(p.name))}
    others = sorted({s for s, t in ours.values() if t in types and s != seed})
    absent = sorted({f'{j.log_name}.db' for j in jobs} - set(ours))
    if others or absent:
        held = f'seed {others[0]}' if others else f'{len(absent)} of the {len(jobs)} scenarios missing'
        raise DataError(f'{folder}: holds another draw ({held}), not {wanted}; remove it or use another dataset folder')
    return logs


def generate_split(
    split: str,
    out_dir,
    per_type: int | None = None,
    seed: int = 0,
    workers: int = 1,
    types=SCENARIO_TYPES,
    progress: bool = False,
    pool_factor: int = POOL_FACTOR,
    scorer=None,
    reuse: bool = False,
) -> list[Path]:
    """Write maps and the split's logs; returns the log paths. Earlier generated logs of the same split and
    types that this run does not write (another seed, a larger per-type count) are removed. A selected
    split first generates ``pool_factor`` x ``per_type`` candidates per type into its pool folder, then keeps
    the ``per_type`` that ``scorer`` (default: the ``pdm_closed`` entry point) scores lowest. ``reuse``: a
    folder that already holds this draw is kept as it is, and another draw is an error
    (:func:`existing_draw`).

    The split folder holds :data:`IN_PROGRESS` from the start until the last log is written (and selected),
    so a run that is interrupted leaves a split that ``lilo data info`` reports as incomplete, never as valid."""
    per_type = SPLITS[split][2] if split in SPLITS and per_type is None else per_type
    if reuse and (logs := existing_draw(split, out_dir, per_type, seed, types, pool_factor)) is not None:
        return logs
    jobs = jobs_for(split, out_dir, per_type, seed, types)
    if workers < 1:
        raise ConfigError(f'--workers must be at least 1, got {workers}')
    if pool_factor < 1:
        raise ConfigError(f'--pool-factor must be at least 1, got {pool_factor}')
    out = Path(out_dir)
    write_maps(out)
    db_dir = out / SPLITS_DIR / split
    db_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(db_dir)
    marker = db_dir / IN_PROGRESS
    write_text_atomic(marker, json.dumps({'split': split, 'per_type': per_type, 'seed': seed, 'pid': os.getpid()}))
    selected = SPLITS[split][3]
    if selected:
        pool = pool_dir(out, split)
        shutil.rmtree(pool, ignore_errors=True)
        pool.mkdir(parents=True)
        jobs = jobs_for(split, out_dir, per_type * pool_factor, seed, types, db_dir=pool)
    wanted = {f'{j.log_name}.db' for j in jobs}
    pattern = _log_pattern(split, types)
    for old in db_dir.glob('*.db'):
        if pattern.match(old.name) and (selected or old.name not in wanted):
            old.unlink()
    _run_jobs(jobs, workers, progress, split)
    if not selected:
        marker.unlink()
        return [db_dir / name for name in sorted(wanted)]
    candidates = [
        {
            'log_name': j.log_name,
            'scenario_type': j.scenario_type,
            'index': j.index,
            'seed': seed_sequence(split, seed, j.scenario_type, j.index),
            'path': str(Path(j.db_dir) / f'{j.log_name}.db'),
        }
        for j in jobs
    ]
    kept = select_split(split, out, candidates, per_type, seed, workers, scorer)
    marker.unlink()
    return kept


def _run_jobs(jobs: list[Job], workers: int, progress: bool, split: str) -> None:
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f'generate {split}', unit='scenario')
    try:
        if workers == 1:
            for job in jobs:
                run_job(job)
                if bar is not None:
                    bar.update()
        else:
            for town in TOWNS:  # build once before forking, so workers inherit the networks
                build_town(town)
            with worker_pool(workers, 'fork') as pool:  # killed, not waited for, when interrupted
                for _ in pool.map(run_job, jobs, chunksize=4):
                    if bar is not None:
                        bar.update()
    finally:
        if bar is not None:
            bar.close()
