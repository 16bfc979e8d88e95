"""One writer at a time for a memory's multi-step updates (``lilo memory add``, ``evolve``).

Each SQLite write is one transaction, but an add or an evolve reads the memory, decides (the density
parameters, the next cluster id, which records to drive) and writes in several steps. Two such writers
interleaved: the second died with ``UNIQUE constraint failed: clusters.id`` and the stored eps no longer
matched the clusters. The lock is the evaluation's :class:`OutputLock` (``flock``, released by the kernel
when the holder dies, even by SIGKILL) on ``.<memory name>.lock`` beside the memory; a second writer is
refused at once, naming the holder. Readers (search, info, a planner) never take it.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import ClassVar

from lilo_sim_bridge.evaluation.results import OutputLock


class MemoryWriterLock(OutputLock):
    BUSY: ClassVar[str] = (
        'memory {target} is being written by another process ({holder}); wait for it to finish '
        '(two writers would each cluster only the records they saw)'
    )

    def __init__(self, memory: Path, what: str):
        memory = Path(memory)
        super().__init__(memory, what, memory.with_name(f'.{memory.name}.lock'))


@contextmanager
def writing(bank, what: str):
    """Hold the memory's writer lock, with the bank's view brought up to date first: what another writer
    committed before the lock was ours is read, not overwritten."""
    with MemoryWriterLock(bank.path, what):
        bank.refresh()
        yield bank
