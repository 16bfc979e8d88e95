"""What the CLI and the node do with a memory, as plain functions: create it for an encoder, add the
scenarios of a dataset split (embedded, then driven once with the default behavior, which is the
experience), and look a dataset scenario up."""

from __future__ import annotations

from pathlib import Path

from lilo_common.dataset import load_split
from lilo_common.errors import DataError
from lilo_encoder.encoder_node import file_hash
from lilo_memory.bank import MemoryBank
from lilo_memory.config import MemoryConfig
from lilo_memory.experiences import embed_refs
from lilo_memory.lock import writing
from lilo_memory.retrieval import Retrieval
from lilo_planner.behavior import get_preset


def init_memory(path, encoder: Path, config: MemoryConfig | None = None) -> MemoryBank:
    """A new, empty memory bound to the encoder checkpoint ``encoder`` (its file hash is the identity)."""
    from lilo_encoder.checkpoint import load_checkpoint

    encoder = Path(encoder).resolve()
    ckpt = load_checkpoint(encoder)
    return MemoryBank.create(path, file_hash(encoder), ckpt.config.model.embed_dim, config, str(encoder))


def check_encoder(bank: MemoryBank) -> Path:
    """The memory's encoder checkpoint, or a DataError if it is missing or changed since the memory was made
    (without loading it: a caller may fork workers afterwards)."""
    path = Path(bank.encoder_path)
    if not path.is_file():
        raise DataError(f'encoder checkpoint {path} of memory {bank.path} does not exist')
    if file_hash(path) != bank.encoder_hash:
        raise DataError(
            f'encoder checkpoint {path} changed since memory {bank.path} was made (hash {file_hash(path)}, '
            f'memory {bank.encoder_hash}); its embeddings would not be comparable'
        )
    return path


def embedder_for(bank: MemoryBank, threads: int = 1):
    """The memory's own encoder (refused if the checkpoint file changed since the memory was made)."""
    from lilo_encoder.inference import SceneEmbedder

    return SceneEmbedder(check_encoder(bank), threads=threads)


def add_from_dataset(
    bank: MemoryBank,
    data_dir,
    split: str,
    types=None,
    per_type: int | None = None,
    simulate: bool = True,
    workers: int = 1,
    cache_from: tuple[str, ...] = (),
) -> dict:
    """Add the split's scenarios not yet in the memory; with ``simulate`` each is also driven with the
    default behavior first (cached, so evolve reuses it; ``cache_from``: see :class:`CachedSimulator`).
    Returns counts, the logs skipped as unreadable and the clustering events.

    The new records are committed together, before the drives, so an add killed in between leaves records
    without their default drive: a rerun drives those of the split too (``driven_again``), not only the new
    ones.
    A log that cannot be read is skipped with a warning and listed in ``skipped``, as an evaluation fails
    that log alone. The memory's writer lock is held throughout (:mod:`lilo_memory.lock`)."""
    from lilo_memory.evolve import CachedSimulator, update_clusters

    with writing(bank, f'lilo memory add --split {split}'):
        refs = load_split(data_dir, split, types=types, per_type=per_type)
        undriven = set(bank.undriven())
        again = [r.token for r in refs if r.token in undriven]
        new, skipped = [r for r in refs if r.token not in bank.row_of], []
        exps = embed_refs(new, data_dir, embedder_for(bank), bank.config.embed_iteration, split, skipped)
        if exps:
            bank.add_many(exps, bank.encoder_hash)  # one transaction: every new record or none
        simulated = 0
        todo = again + [e.token for e in exps]
        if simulate and todo:
            sim = CachedSimulator(bank, str(data_dir), workers, cache_from=tuple(cache_from))
            sim.scores([get_preset('default')], todo)
            simulated = sim.stats.simulated
        events = update_clusters(bank)
    return {
        'added': len(exps),
        'records': len(bank),
        'simulated': simulated,
        'driven_again': len(again) if simulate else 0,
        'skipped': skipped,
        'without_default_drive': len(bank.undriven()),
        'cluster_events': [{'kind': k, **d} for k, d in events],
    }


def undriven_warning(bank: MemoryBank) -> str | None:
    """The warning ``lilo memory info`` and ``search`` print for records without their default drive."""
    missing = bank.undriven()
    if not missing:
        return None
    return (
        f'memory {bank.path}: {len(missing)} record(s) have no default drive (e.g. {missing[0]}; an add was '
        'cut off or ran with --no-simulate): their neighbours show no default score; rerun `lilo memory add` '
        'on their split to drive them'
    )


def search_scenario(bank: MemoryBank, data_dir, token: str, split: str | None, k: int | None) -> Retrieval:
    """Embed one dataset scenario with the memory's encoder and look it up (it is not added)."""
    from lilo_memory.experiences import resolve_ref

    if split is not None:
        refs = load_split(data_dir, split, tokens=[token])
    elif token in bank.row_of:
        refs = [resolve_ref(bank, token, data_dir)]
    else:
        raise DataError(f'scenario {token} is not in memory {bank.path}; name its --split in {data_dir}')
    if not refs:
        raise DataError(f'no scenario {token} in split {split} of {data_dir}')
    exp = embed_refs(refs[:1], data_dir, embedder_for(bank), bank.config.embed_iteration, split or '')[0]
    return bank.search(exp.embedding, k, bank.encoder_hash)
