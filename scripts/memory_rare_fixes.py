"""Offline comparison of fixes for rare types merging with common ones (common-only encoder).
Train records (10 common types + W, N, C, T) are the memory; val14 rare scenarios are held-out queries.
w (statistics weight) is chosen on train leave-one-out kNN of the rare types only.

Run after scripts/memory_rare.sh's data exists: .venv/bin/python scripts/memory_rare_fixes.py (writes
out/rare/fixes.json). Variants: z = the embedding at iteration 0; multi = z(-1 s) + z(0) (two frames of
context); z + w * standardised label-free scene statistics (lilo_encoder.scene_statistics) appended.
"""

import json
from collections import Counter

import numpy as np
import torch
from sklearn.cluster import HDBSCAN

from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_encoder.inference import SceneEmbedder, stack_tensors
from lilo_encoder.scene_statistics import scene_statistics
from lilo_memory.clustering import batch_dbscan, density_rule
from lilo_memory.index import unit
from lilo_memory.measure import purity
from lilo_perception.scene_tensors import scenario_tensors

torch.set_num_threads(1)
D = 'data/r'
RARE = ['waiting_for_pedestrian_to_cross', 'near_multiple_vehicles', 'changing_lane', 'traversing_pickup_dropoff']
emb = SceneEmbedder('ros2_ws/src/lilo_encoder/lilo_encoder/checkpoints/scene_encoder_common.pt', threads=1)


def feats(split, types=None):
    refs = load_split(D, split, types=types)
    Z = {it: [] for it in (-10, 0)}
    S = []
    T = []
    for ref in refs:
        sc = load_scenario(ref, maps_root(D))
        for it in (-10, 0):
            b = stack_tensors([scenario_tensors(sc, it, emb.perception)])
            Z[it].append(emb.embed_batch(b)[0][0])
            if it == 0:
                S.append(scene_statistics(b)[0].numpy())
        T.append(ref.scenario_type)
    return {k: np.array(v) for k, v in Z.items()}, np.array(S), T


tr = feats('train')
va = feats('val14', RARE)
mu, sd = tr[1].mean(0), tr[1].std(0) + 1e-6


def key(f, variant, w):
    z = f[0][0]
    if variant == 'multi':
        z = unit(f[0][0] + f[0][-10])
    if w:
        z = np.hstack([z, w * (f[1] - mu) / sd / np.sqrt(f[1].shape[1])])
    return unit(z)


def knn(X, T, Q, QT, k=8, loo=False):
    hits = {}
    for i, (q, t) in enumerate(zip(Q, QT)):
        s = X @ q
        if loo:
            s[i] = -np.inf
        nb = np.argsort(-s)[:k]
        hits.setdefault(t, []).append(Counter(T[j] for j in nb).most_common(1)[0][0] == t)
    return {t[:6]: round(float(np.mean(h)), 2) for t, h in hits.items() if t in RARE}, round(
        float(np.mean([x for t, h in hits.items() if t in RARE for x in h])), 3
    )


def own(pp):
    """Mean share of a rare type's records that sit in a cluster whose majority is that type."""
    return round(float(np.mean([pp['types'][t]['own_majority_cluster'] for t in RARE])), 2)


rows = []
for variant, w in [('z', 0), ('multi', 0), ('z', 0.5), ('z', 1.0), ('z', 2.0)]:
    X = key(tr, variant, w)
    Q = key(va, variant, w)
    eps, ms = density_rule(X)
    lab, core = batch_dbscan(X, eps, ms)
    p = purity(lab, tr[2], RARE)
    h = HDBSCAN(min_cluster_size=5, metric='cosine').fit(X.astype(np.float64)).labels_
    ph = purity(h, tr[2], RARE)
    loo = knn(X, tr[2], X, tr[2], loo=True)
    held = knn(X, tr[2], Q, va[2])
    rows.append(
        dict(
            variant=variant,
            w=w,
            eps=round(eps, 4),
            ms=ms,
            dbscan_clusters=p['clusters'],
            dbscan_purity=round(p['purity'], 3),
            dbscan_rare_own=own(p),
            hdbscan_clusters=ph['clusters'],
            hdbscan_purity=round(ph['purity'] or 0, 3),
            hdbscan_rare_own=own(ph),
            hdbscan_noise=round(1 - ph['clustered_share'], 2),
            loo_rare_knn=loo[1],
            loo_per_type=loo[0],
            heldout_rare_knn=held[1],
            heldout_per_type=held[0],
        )
    )
    print(json.dumps(rows[-1]), flush=True)
with open('out/rare/fixes.json', 'w') as f:
    json.dump(rows, f, indent=1)
