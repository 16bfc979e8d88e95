"""`lilo memory report`: the embedding space (2-D PCA) coloured by cluster, and a table per cluster."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from lilo_common.atomic import atomic_path, write_text_atomic
from lilo_memory.bank import NOISE, MemoryBank


def pca_2d(vectors: np.ndarray) -> np.ndarray:
    centred = vectors - vectors.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return centred @ vt[:2].T


def write_report(bank: MemoryBank, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    labels = bank.labels
    rows = [
        '| cluster | size | types (reports only) | proven behavior | gain (CLS-NR points) | validation |',
        '|---|---|---|---|---|---|',
    ]
    for cid in sorted(set(labels.tolist())):
        members = np.flatnonzero(labels == cid)
        types = Counter(bank.types[i] for i in members).most_common(3)
        info = bank.clusters.get(cid)
        proven = info.proven.identity if info and info.proven else 'default'
        gain = f'{info.proven_gain:+.2f}' if info and info.proven else ''
        val = f'{len(info.validation_tokens)}' if info else ''
        name = 'noise' if cid == NOISE else str(cid)
        rows.append(
            f'| {name} | {len(members)} | {", ".join(f"{t} ({n})" for t, n in types)} | {proven} | {gain} | {val} |'
        )
    table = write_text_atomic(out / 'clusters.md', '\n'.join(rows) + '\n')
    png = out / 'clusters.png'
    fig, ax = plt.subplots(figsize=(7, 6))
    if len(bank):
        xy = pca_2d(bank.embeddings().astype(np.float64)) if len(bank) > 2 else np.zeros((len(bank), 2))
        noise = labels == NOISE
        ax.scatter(xy[noise, 0], xy[noise, 1], c='lightgrey', s=12, label='noise')
        ax.scatter(xy[~noise, 0], xy[~noise, 1], c=labels[~noise], cmap='tab20', s=16)
        for cid in sorted(set(labels[~noise].tolist())):
            cx, cy = xy[labels == cid].mean(axis=0)
            ax.annotate(str(cid), (cx, cy), fontsize=9, weight='bold')
    ax.set_title(f'{bank.path.name}: {len(bank)} records, {len(bank.clusters)} clusters (PCA of embeddings)')
    with atomic_path(png) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return [png, table]
