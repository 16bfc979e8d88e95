"""The "without scene encoder" ablation: scenes keyed by a hand-made statistics vector, not a learned one.

:class:`StatisticsEmbedder` has the ``SceneEmbedder`` interface (``perception``, ``embed_batch``) but returns
lilo_encoder's label-free scene statistics (ego speed and accelerations, nearby vehicles and pedestrians,
lead gap, pedestrian-to-crosswalk gap, ...; each already scaled to order one), L2-normalised so that the
memory's cosine distance applies unchanged. :func:`build_statistics_memory` fills a lilo_memory bank with it,
through the memory's own building blocks (record add, default-behavior simulation in the cache, DBSCAN
update); ``lilo memory evolve`` then proves behaviors on its clusters like on any other memory.
"""

from __future__ import annotations

from pathlib import Path

from lilo_encoder.scene_statistics import StatisticsEmbedder

#: The encoder identity such a memory stores (no checkpoint file: nothing is learned).
STATISTICS_HASH = 'scene-statistics-v1'


def is_statistics_memory(bank) -> bool:
    return bank.encoder_hash == STATISTICS_HASH


def build_statistics_memory(
    path: Path, data_dir, splits: dict[str, list], workers: int = 1, cache_from: tuple[str, ...] = ()
) -> Path:
    """A memory of the given refs (``split -> refs``) keyed by scene statistics; reused if it exists
    (``cache_from``: other memories whose simulations are reused, lilo_memory's CachedSimulator)."""
    from lilo_encoder.scene_statistics import STATISTICS
    from lilo_memory.bank import MemoryBank
    from lilo_memory.evolve import CachedSimulator, update_clusters
    from lilo_memory.experiences import embed_refs
    from lilo_planner.behavior import get_preset

    path = Path(path)
    if path.exists():
        return path
    embedder = StatisticsEmbedder()
    with MemoryBank.create(path, STATISTICS_HASH, len(STATISTICS)) as bank:
        for split, refs in splits.items():
            for experience in embed_refs(refs, data_dir, embedder, bank.config.embed_iteration, split):
                bank.add(experience, STATISTICS_HASH)
        CachedSimulator(bank, str(data_dir), workers, cache_from=tuple(cache_from)).scores(
            [get_preset('default')], list(bank.tokens)
        )
        update_clusters(bank)
    return path
