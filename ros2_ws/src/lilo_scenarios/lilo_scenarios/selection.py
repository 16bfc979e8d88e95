"""Hard-split selection as planTF built Test14-hard: score a candidate pool with PDM-Closed, keep the worst.

Per scenario type, ``pool_factor`` x the wanted count of candidates are generated (into ``DIR/pools/<split>``,
outside the split folder), every candidate is scored by the ``pdm_closed`` scorer at its default behavior
only, and the lowest-scoring ones (ties broken by candidate index) are moved into ``DIR/splits/<split>``.
``DIR/splits/<split>/selection.json`` records every candidate (log name, anchor token, seed sequence,
score, whether it was kept) and the cut per type; the rest of the pool is deleted.

The scorer lives in lilo_sim_bridge (the evaluation runner), which sits above this package: it is found
through the ``lilo.scorers`` entry point, never imported by name. A scorer is a function
``score(db_paths, maps_root, workers) -> {log_name: score or None}`` (None: the simulation failed; such a
candidate is never selected).
"""

from __future__ import annotations

import json
import shutil
from importlib.metadata import entry_points
from pathlib import Path

from lilo_common.atomic import write_text_atomic
from lilo_common.dataset import MAPS_DIR, SPLITS_DIR
from lilo_common.errors import ConfigError

SELECTION_FILE = 'selection.json'
POOLS_DIR = 'pools'
#: Candidates generated per wanted scenario (the issue asks for at least 5).
POOL_FACTOR = 5
SCORER = 'pdm_closed'


def find_scorer(name: str = SCORER):
    """The scorer function registered under ``name`` in the ``lilo.scorers`` entry-point group."""
    found = entry_points(group='lilo.scorers', name=name)
    if not found:
        raise ConfigError(
            f'hard-split selection needs the {name!r} scorer (lilo.scorers entry point of lilo_sim_bridge: '
            'pip install -e ros2_ws/src/lilo_sim_bridge)'
        )
    return next(iter(found)).load()


def select_lowest(candidates: list[dict], per_type: int) -> tuple[list[dict], dict[str, float | None]]:
    """Mark the ``per_type`` lowest-scoring candidates of each type ``selected``; returns them and the cut
    (per type: the highest selected score). Failed candidates (score None) are never selected."""
    by_type: dict[str, list[dict]] = {}
    for c in candidates:
        c['selected'] = False
        by_type.setdefault(c['scenario_type'], []).append(c)
    cut: dict[str, float | None] = {}
    for name, group in sorted(by_type.items()):
        scored = sorted((c for c in group if c['score'] is not None), key=lambda c: (c['score'], c['index']))
        keep = scored[:per_type]
        for c in keep:
            c['selected'] = True
        cut[name] = keep[-1]['score'] if keep else None
    return [c for c in candidates if c['selected']], cut


def write_selection(split_folder: Path, record: dict) -> Path:
    path = split_folder / SELECTION_FILE
    write_text_atomic(path, json.dumps(record, indent=1, sort_keys=True) + '\n')
    return path


def read_selection(split_folder) -> dict:
    return json.loads((Path(split_folder) / SELECTION_FILE).read_text())


def _keep_other_types(folder: Path, record: dict) -> dict:
    """A run of some types (``generate_split(types=...)``) leaves the other types' logs in the folder; their
    records are kept when the earlier selection was made with the same seed, per-type count and pool."""
    try:
        old = read_selection(folder)
    except (OSError, ValueError):
        return record
    if any(old.get(k) != record[k] for k in ('seed', 'per_type', 'pool_per_type', 'scorer')):
        return record
    run = set(record['cut'])
    others = [c for c in old.get('candidates', []) if c['scenario_type'] not in run]
    cut = {**{t: v for t, v in old.get('cut', {}).items() if t not in run}, **record['cut']}
    return {**record, 'cut': dict(sorted(cut.items())), 'candidates': others + record['candidates']}


def pool_dir(out_dir, split: str) -> Path:
    return Path(out_dir) / POOLS_DIR / split


def select_split(
    split: str,
    out_dir,
    candidates: list[dict],
    per_type: int,
    seed: int,
    workers: int,
    scorer=None,
) -> list[Path]:
    """Score the pool's candidates (dicts with log_name, scenario_type, index, seed, path), move the
    selected logs into the split folder, write selection.json, delete the pool; returns the kept paths."""
    from lilo_common.nuplan_db.scenario_builder import discover_scenarios

    score = scorer or find_scorer()
    out = Path(out_dir)
    paths = [Path(c['path']) for c in candidates]
    scores = score(paths, out / MAPS_DIR, workers)
    tokens = {r.log_name: r.token for r in discover_scenarios(paths)}
    for c in candidates:
        c['score'] = scores.get(c['log_name'])
        c['token'] = tokens.get(c['log_name'])
    selected, cut = select_lowest(candidates, per_type)
    folder = out / SPLITS_DIR / split
    kept = []
    for c in selected:
        target = folder / Path(c['path']).name
        Path(c['path']).replace(target)
        kept.append(target)
    record = {
        'split': split,
        'seed': seed,
        'per_type': per_type,
        'pool_per_type': len(candidates) // max(len(cut), 1),
        'scorer': SCORER,
        'cut': cut,
        'candidates': [{k: v for k, v in c.items() if k != 'path'} for c in candidates],
    }
    write_selection(folder, _keep_other_types(folder, record))
    shutil.rmtree(pool_dir(out, split), ignore_errors=True)
    if not any((out / POOLS_DIR).iterdir()):
        (out / POOLS_DIR).rmdir()
    return sorted(kept)
