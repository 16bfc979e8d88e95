"""The memory operations an experiment runs, through lilo_memory's documented commands.

``lilo memory init|add|evolve|outcomes|info`` are the memory's public contract (issue 10); calling them in process
(``lilo_common.cli.main``) keeps the experiments on that contract and gives them the memory's own
simulation cache, pool and Ray options. Every token added goes through the experiment's ledger first.
"""

from __future__ import annotations

import contextlib
import io
import json
import sqlite3
from pathlib import Path

from lilo_bringup.experiments.common import Experiment
from lilo_common.atomic import atomic_path
from lilo_common.errors import LiloError


def lilo(*argv: str) -> str:
    """Run one ``lilo`` command in this process; its stdout, or LiloError naming the command.

    A command stopped by Ctrl-C or SIGTERM raises KeyboardInterrupt again: the CLI turned it into exit 130
    there, and the experiment around it must stop as interrupted (exit 130), not report a failed step (exit 2)
    or go on."""
    from lilo_common.cli import INTERRUPTED, main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([str(a) for a in argv])
    if code == INTERRUPTED:
        raise KeyboardInterrupt
    if code != 0:
        raise LiloError(f'`lilo {" ".join(map(str, argv))}` failed (exit {code})')
    return buf.getvalue()


def _workers(exp: Experiment) -> list[str]:
    return ['--workers', str(exp.workers)] if exp.workers else []


def _parallel(exp: Experiment) -> list[str]:
    if exp.ray is not None:
        return ['--ray'] + (['--ray-address', exp.ray] if exp.ray != 'local' else [])
    return _workers(exp)


def other_memories(exp: Experiment, path: Path) -> list[str]:
    """The experiment's other memories: their simulations of the same scenarios are reused (CachedSimulator)."""
    return sorted(str(p) for p in Path(exp.out).glob('*.db') if p.resolve() != Path(path).resolve())


def _cache_from(exp: Experiment, path: Path) -> list[str]:
    others = other_memories(exp, path)
    return ['--cache-from', *others] if others else []


def init(exp: Experiment, path: Path, encoder: str | Path | None = None) -> Path:
    """A new memory for ``encoder`` (default: the packaged encoder); an existing one is reused as it is."""
    from lilo_encoder.checkpoint import default_checkpoint_path

    if not Path(path).exists():
        lilo('memory', 'init', '--out', path, '--encoder', encoder or default_checkpoint_path())
    return Path(path)


def phase(exp: Experiment, path: Path, previous: Path | None, encoder: str | Path | None = None) -> Path:
    """The memory of one phase of an experiment: a file of its own, made the first time as a copy of the
    previous phase's memory (``previous`` None: a new memory for ``encoder``).

    Why one file per phase: a rerun resumes. Had the phases shared one file, a rerun would score an early
    phase with a memory that already holds the later phases' records. Adding and evolving a finished phase
    again change nothing (known tokens are skipped, every simulation is in the cache).
    """
    path = Path(path)
    if previous is None:
        return init(exp, path, encoder)
    if not path.exists():
        src = sqlite3.connect(f'file:{previous}?mode=ro', uri=True)
        try:
            with atomic_path(path) as tmp:
                dst = sqlite3.connect(tmp)
                try:
                    src.backup(dst)  # a consistent copy, the WAL's committed pages included
                finally:
                    dst.close()
        finally:
            src.close()
    return path


def add(exp: Experiment, path: Path, split: str, types=None) -> int:
    """Add the split's scenarios of ``types`` (at the experiment's size) to the memory; how many.

    The ledger records exactly the scenarios ``lilo memory add`` selects (the same ``load_split`` filter)."""
    types = list(types) if types is not None else exp.sizes.types
    refs = exp.learned(split, exp.refs(split, types))
    if refs:
        per_type = exp.sizes.per_type.get(split)
        with exp.timed('memory add'):
            lilo(
                'memory',
                'add',
                '--memory',
                path,
                '--data',
                exp.data,
                '--split',
                split,
                *(['--types', *types] if types else []),
                *(['--per-type', str(per_type)] if per_type else []),
                *_workers(exp),
                *_cache_from(exp, path),
            )
    return len(refs)


def evolve(exp: Experiment, path: Path) -> None:
    """Evolve (the grid search fills the tuning members' outcome vectors), then every record's whole outcome
    vector over the library (``lilo memory outcomes --top all``): the evidence rule anchors at the memory's best
    fixed behavior, which only complete vectors name without bias, and the rivals' best fixed is chosen from the
    same simulations (they read the memory's cache), so the full vectors cost the experiment nothing extra.
    Filling is deterministic: a rerun finds every pair in the cache and simulates nothing."""
    halving = ['--halving'] if exp.sizes.halving else []
    _grid_step(exp, 'evolve', path, *halving, *_parallel(exp))
    _grid_step(exp, 'outcomes', path, '--top', 'all', *_workers(exp))


def _grid_step(exp: Experiment, command: str, path: Path, *extra: str) -> None:
    """``lilo memory COMMAND`` on the memory with the experiment's data, grid and the other memories' caches."""
    with exp.timed(f'memory {command}'):
        lilo(
            'memory', command, '--memory', path, '--data', exp.data, '--grid', exp.sizes.grid, *extra,
            *_cache_from(exp, path),
        )  # fmt: skip


def info(path: Path) -> dict:
    return json.loads(lilo('memory', 'info', '--memory', path, '--json'))
