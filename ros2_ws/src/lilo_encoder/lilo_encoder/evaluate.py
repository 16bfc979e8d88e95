"""How good are the embeddings? Classification accuracy, kNN accuracy, DBSCAN recovery of the types, and
the same measures restricted to types the encoder was never trained on (the lifelong precondition).

Definitions (also in docs/encoder.md):
- accuracy: top-1 of the classification head over frames whose type the model was trained on.
- knn_accuracy: majority vote of the k nearest embeddings (cosine), leaving out every frame of the query's
  own scenario (its other frames are near-copies), over all frames (trained and unseen types).
- DBSCAN runs on the L2-normalised embeddings with Euclidean distance (|a-b|^2 = 2(1-cos)); eps is the
  knee of the sorted k-distance curve (k = min_samples) unless the config fixes it. dbscan_ari is the
  adjusted Rand index of the clusters against the types, noise points counted as one extra cluster;
  purity is the fraction of clustered (non-noise) frames whose cluster's majority type is their own.
- focus types (by default the checkpoint's excluded types): per type, kNN accuracy, the fraction of its
  frames that fall in a cluster it dominates (own_cluster_fraction), its cosine silhouette, and the ARI
  over the focus frames alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from sklearn.cluster import DBSCAN
from sklearn.metrics import adjusted_rand_score, silhouette_samples
from sklearn.neighbors import NearestNeighbors

from lilo_common.atomic import atomic_path, write_text_atomic
from lilo_common.errors import DataError
from lilo_encoder.checkpoint import EncoderCheckpoint, load_checkpoint
from lilo_encoder.features import FeatureSet, load_or_extract


@torch.inference_mode()
def embed_features(model, features: FeatureSet, batch_size: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """L2-normalised embeddings (S, D) and class probabilities (S, C)."""
    model.eval()
    zs, ps = [], []
    for start in range(0, len(features), batch_size):
        idx = np.arange(start, min(len(features), start + batch_size))
        z, logits = model(features.batch(idx))
        zs.append(F.normalize(z, dim=-1).numpy())
        ps.append(torch.softmax(logits, dim=-1).numpy())
    return np.concatenate(zs), np.concatenate(ps)


def knee_eps(emb: np.ndarray, k: int) -> float:
    """The knee of the ascending k-distance curve: the point farthest below the chord of the curve."""
    k = min(k, len(emb) - 1)
    dist, _ = NearestNeighbors(n_neighbors=k + 1).fit(emb).kneighbors(emb)
    d = np.sort(dist[:, k])
    if d[-1] - d[0] < 1e-12:
        return float(max(d[-1], 1e-6))
    x = np.linspace(0.0, 1.0, len(d))
    y = (d - d[0]) / (d[-1] - d[0])
    return float(d[int(np.argmax(x - y))])


def knn_predict(emb: np.ndarray, labels: np.ndarray, groups: np.ndarray, k: int) -> np.ndarray:
    """Leave-one-group-out kNN majority vote (ties go to the nearest neighbour's label)."""
    sim = emb @ emb.T
    sim[groups[:, None] == groups[None, :]] = -np.inf
    nn = np.argsort(-sim, axis=1)[:, :k]
    pred = np.empty(len(emb), dtype=labels.dtype)
    for i, row in enumerate(nn):
        votes = labels[row[np.isfinite(sim[i, row])]]
        if len(votes) == 0:
            pred[i] = ''
            continue
        names, counts = np.unique(votes, return_counts=True)
        top = names[counts == counts.max()]
        pred[i] = votes[0] if votes[0] in top else top[0]
    return pred


def cluster(emb: np.ndarray, eps: float | None, min_samples: int) -> tuple[np.ndarray, float]:
    eps = knee_eps(emb, min_samples) if eps is None else float(eps)
    return DBSCAN(eps=eps, min_samples=min_samples).fit_predict(emb), eps


def cluster_scores(labels: np.ndarray, clusters: np.ndarray) -> tuple[dict, dict]:
    """(ARI, purity, noise share, cluster count) and each cluster's majority type; label -1 is noise."""
    noise = clusters < 0
    majority = {}
    for c in set(clusters[~noise].tolist()):
        names, counts = np.unique(labels[clusters == c], return_counts=True)
        majority[c] = names[np.argmax(counts)]
    own = np.array([not n and majority[c] == t for t, c, n in zip(labels, clusters, noise)])
    scores = {
        'dbscan_ari': float(adjusted_rand_score(labels, clusters)),
        'noise_fraction': float(noise.mean()),
        'n_clusters': len(majority),
        'dbscan_purity': float(own[~noise].mean()) if (~noise).any() else 0.0,
    }
    return scores, majority


def evaluate(ckpt: EncoderCheckpoint, features: FeatureSet, focus_types=()) -> tuple[dict, dict]:
    """(metrics, arrays for plotting). ``focus_types`` default to the checkpoint's excluded types."""
    ev = ckpt.config.evaluation
    emb, probs = embed_features(ckpt.model, features)
    labels = features.labels.astype(str)
    known = np.isin(labels, ckpt.classes)
    pred = np.array(ckpt.classes)[np.argmax(probs, axis=1)]
    per_type = {t: float(np.mean(pred[labels == t] == t)) for t in ckpt.classes if (labels == t).any()}
    metrics: dict = {
        'n_frames': int(len(labels)),
        'n_scenarios': int(len(set(features.tokens.tolist()))),
        'accuracy': float(np.mean(pred[known] == labels[known])) if known.any() else float('nan'),
        'per_type_accuracy': per_type,
    }
    its = sorted(set(features.iterations.tolist()))
    metrics['accuracy_by_iteration'] = {
        str(i): float(np.mean(pred[known & (features.iterations == i)] == labels[known & (features.iterations == i)]))
        for i in its
        if (known & (features.iterations == i)).any()
    }
    knn = knn_predict(emb, labels, features.tokens.astype(str), ev.knn_k)
    metrics['knn_accuracy'] = float(np.mean(knn == labels))
    clusters, eps = cluster(emb, ev.dbscan_eps, ev.dbscan_min_samples)
    scores, majority = cluster_scores(labels, clusters)
    metrics.update(scores, dbscan_eps=eps, dbscan_eps_cosine=eps**2 / 2.0)
    sil = silhouette_samples(emb, labels, metric='cosine') if len(set(labels.tolist())) > 1 else np.zeros(len(labels))
    focus = [t for t in (focus_types or ckpt.excluded_types) if (labels == t).any()]
    if focus:
        fmask = np.isin(labels, focus)
        noise = clusters < 0
        rows = {}
        for t in focus:
            m = labels == t
            own = np.array([not n and majority.get(c) == t for c, n in zip(clusters[m], noise[m])])
            rows[t] = {
                'frames': int(m.sum()),
                'knn_accuracy': float(np.mean(knn[m] == t)),
                'own_cluster_fraction': float(own.mean()),
                'noise_fraction': float(noise[m].mean()),
                'silhouette': float(sil[m].mean()),
                'predicted_as': _top_counts(pred[m]),
            }
        metrics['focus'] = {
            'types': focus,
            'knn_accuracy': float(np.mean(knn[fmask] == labels[fmask])),
            'dbscan_ari': float(adjusted_rand_score(labels[fmask], clusters[fmask])),
            'own_cluster_fraction': float(np.mean([rows[t]['own_cluster_fraction'] for t in focus])),
            'silhouette': float(sil[fmask].mean()),
            'per_type': rows,
        }
    metrics['silhouette'] = float(sil.mean())
    return metrics, {'emb': emb, 'labels': labels, 'clusters': clusters, 'focus': focus}


def _top_counts(values: np.ndarray, n: int = 3) -> dict:
    names, counts = np.unique(values, return_counts=True)
    order = np.argsort(-counts, kind='stable')[:n]
    return {str(names[i]): int(counts[i]) for i in order}


def projection_plot(arrays: dict, path: Path, method: str = 'pca', title: str = '', seed: int = 0) -> None:
    """2-D projection of the embeddings coloured by type (focus types as stars), and the DBSCAN clusters."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    emb, labels, clusters, focus = arrays['emb'], arrays['labels'], arrays['clusters'], arrays['focus']
    if method == 'tsne':
        from sklearn.manifold import TSNE

        xy = TSNE(
            n_components=2, init='pca', random_state=seed, perplexity=min(30.0, max(5.0, len(emb) / 10))
        ).fit_transform(emb)
    else:
        from sklearn.decomposition import PCA

        xy = PCA(n_components=2, random_state=seed).fit_transform(emb)
    fig, axes = plt.subplots(1, 2, figsize=(16, 7))
    types = sorted(set(labels.tolist()))
    cmap = plt.get_cmap('tab20')
    for i, t in enumerate(types):
        m = labels == t
        star = t in focus
        axes[0].scatter(
            xy[m, 0],
            xy[m, 1],
            s=40 if star else 10,
            marker='*' if star else 'o',
            color=cmap(i % 20),
            label=t + (' (unseen)' if star else ''),
            alpha=0.8,
            edgecolors='k' if star else 'none',
            linewidths=0.3,
        )
    axes[0].legend(fontsize=7, loc='best', markerscale=1.5)
    axes[0].set_title(f'embeddings by scenario type ({method.upper()})')
    noise = clusters < 0
    axes[1].scatter(xy[noise, 0], xy[noise, 1], s=6, color='lightgrey', label='noise')
    for c in sorted(set(clusters[~noise].tolist())):
        m = clusters == c
        axes[1].scatter(xy[m, 0], xy[m, 1], s=10, color=cmap(c % 20))
    axes[1].set_title(f'DBSCAN clusters ({len(set(clusters[~noise].tolist()))}; grey = noise)')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def format_report(metrics: dict, ckpt_path: str, data: str) -> str:
    lines = [
        '# Scene-encoder evaluation',
        '',
        f'- checkpoint: `{ckpt_path}`',
        f'- data: `{data}`',
        f'- frames: {metrics["n_frames"]} from {metrics["n_scenarios"]} scenarios',
        '',
        '| measure | value |',
        '|---|---|',
    ]
    for k in (
        'accuracy',
        'knn_accuracy',
        'dbscan_ari',
        'dbscan_purity',
        'noise_fraction',
        'n_clusters',
        'dbscan_eps',
        'silhouette',
    ):
        v = metrics[k]
        lines.append(f'| {k} | {v:.3f} |' if isinstance(v, float) else f'| {k} | {v} |')
    lines += ['', '| type | top-1 accuracy |', '|---|---|']
    lines += [f'| {t} | {a:.3f} |' for t, a in metrics['per_type_accuracy'].items()]
    if 'focus' in metrics:
        f = metrics['focus']
        lines += [
            '',
            f'## Types not trained on: {", ".join(f["types"])}',
            '',
            f'kNN accuracy {f["knn_accuracy"]:.3f}, ARI among them {f["dbscan_ari"]:.3f}, '
            f'own-cluster fraction {f["own_cluster_fraction"]:.3f}, silhouette {f["silhouette"]:.3f}',
            '',
            '| type | frames | kNN acc | own cluster | noise | silhouette | head predicts |',
            '|---|---|---|---|---|---|---|',
        ]
        for t, r in f['per_type'].items():
            lines.append(
                f'| {t} | {r["frames"]} | {r["knn_accuracy"]:.3f} | {r["own_cluster_fraction"]:.3f} | '
                f'{r["noise_fraction"]:.3f} | {r["silhouette"]:.3f} | '
                f'{", ".join(f"{k} ({v})" for k, v in r["predicted_as"].items())} |'
            )
    return '\n'.join(lines) + '\n'


def evaluate_from_dataset(
    data_dir: Path,
    ckpt: Path | None = None,
    split: str = 'val14',
    per_type: int | None = None,
    report_dir: Path | None = None,
    as_json: bool = False,
    cache_dir: Path | None = None,
    focus_types=(),
) -> dict:
    """`lilo encoder eval`: embed a split, print (and write) the report; the JSON line comes last."""
    loaded = load_checkpoint(ckpt)
    torch.set_num_threads(loaded.config.training.threads)
    features = load_or_extract(
        data_dir, split, loaded.perception, loaded.config.features.iterations, per_type=per_type, cache_dir=cache_dir
    )
    if len(features) < 2:
        raise DataError(f'{data_dir} split {split}: need at least 2 frames to evaluate, got {len(features)}')
    metrics, arrays = evaluate(loaded, features, focus_types)
    ckpt_name = str(ckpt) if ckpt else 'default (packaged)'
    report = format_report(metrics, ckpt_name, f'{data_dir} split {split}')
    if report_dir is not None:
        report_dir = Path(report_dir)
        report_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(report_dir / 'report.md', report)
        write_text_atomic(report_dir / 'metrics.json', json.dumps(metrics, indent=2, sort_keys=True))
        projection_plot(
            arrays,
            report_dir / 'embeddings.png',
            loaded.config.evaluation.projection,
            title=f'{ckpt_name} on {split}',
            seed=loaded.config.training.seed,
        )
    print(report)
    if as_json:
        print(json.dumps(metrics, sort_keys=True))
    return metrics
