"""Turn scenarios of a dataset into memory experiences: embedding (the memory's encoder) and motion description.

The scene is taken at ``embed_iteration`` of the memory's config (0: the frame at which the reasoner makes its
first decision). The stored log path is relative to the dataset folder when it lies inside it, so a memory
moves with its dataset; :func:`resolve_ref` turns it back into a :class:`ScenarioRef`.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from lilo_common.dataset import maps_root
from lilo_common.errors import DataError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef, load_scenario
from lilo_memory.bank import Experience, MemoryBank

EMBED_BATCH = 16

log = logging.getLogger('lilo_memory')


def stored_db_path(db_path, data_dir) -> str:
    db_path, data_dir = Path(db_path).resolve(), Path(data_dir).resolve()
    try:
        return db_path.relative_to(data_dir).as_posix()
    except ValueError:
        return str(db_path)


def resolve_ref(bank: MemoryBank, token: str, data_dir) -> ScenarioRef:
    """The ScenarioRef of a stored record, its log found under ``data_dir`` (or at its absolute path)."""
    row = bank.row_of.get(token)
    if row is None:
        raise DataError(f'memory {bank.path} holds no scenario {token}')
    log_name, db_path, map_name = bank.refs[row]
    path = Path(db_path) if os.path.isabs(db_path) else Path(data_dir) / db_path
    if not path.is_file():
        raise DataError(f'log {path} of memory record {token} does not exist (is --data the dataset it came from?)')
    return ScenarioRef(str(path), token, bank.types[row], log_name, map_name, 0)


def embed_refs(
    refs: list[ScenarioRef], data_dir, embedder, iteration: int, split: str, skipped: list[dict] | None = None
) -> list[Experience]:
    """Experiences of ``refs`` (loaded one at a time, embedded in small batches). With ``skipped``, a scenario
    whose log cannot be read is left out, logged as a warning and appended there (``{'log', 'token',
    'reason'}``): one bad log then costs its own scenarios, not the split's; without, its DataError is raised."""
    from lilo_encoder.inference import stack_tensors
    from lilo_perception.motion_description import describe_scene
    from lilo_perception.scene_tensors import scenario_tensors

    root = maps_root(data_dir)
    cfg = embedder.perception
    out: list[Experience] = []
    pending: list[tuple[ScenarioRef, object, str]] = []

    def flush() -> None:
        if not pending:
            return
        vectors, _ = embedder.embed_batch(stack_tensors([p[1] for p in pending]))
        for (ref, _tensors, text), v in zip(pending, vectors, strict=True):
            out.append(
                Experience(
                    ref.token,
                    ref.log_name,
                    stored_db_path(ref.db_path, data_dir),
                    ref.map_name,
                    ref.scenario_type,
                    split,
                    v,
                    text,
                )
            )
        pending.clear()

    for ref in refs:
        try:
            scenario = load_scenario(ref, root)
        except DataError as err:
            if skipped is None:
                raise
            log.warning('skipping %s: %s', ref.db_path, err)
            skipped.append({'log': str(ref.db_path), 'token': ref.token, 'reason': str(err)})
            continue
        it = min(iteration, scenario.num_iterations - 1)
        tensors = scenario_tensors(scenario, it, cfg)
        pending.append((ref, tensors, describe_scene(tensors, cfg)))
        if len(pending) >= EMBED_BATCH:
            flush()
    flush()
    return out
