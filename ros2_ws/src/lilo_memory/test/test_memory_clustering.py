"""DBSCAN over embeddings: incremental = batch on core points in any insertion order; stable ids; the rule."""

from __future__ import annotations

import numpy as np

from lilo_memory.clustering import IncrementalDBSCAN, batch_dbscan, density_rule, stable_labels
from lilo_memory.index import unit


def _blobs(seed: int, n_per=25, centres=4, dim=16, spread=0.12):
    rng = np.random.default_rng(seed)
    c = unit(rng.standard_normal((centres, dim)))
    pts = [c[i] + spread * rng.standard_normal((n_per, dim)) for i in range(centres)]
    noise = rng.standard_normal((10, dim))
    return unit(np.vstack([*pts, noise]))


def _core_partition(labels, core):
    groups = {}
    for i in np.flatnonzero(core):
        groups.setdefault(int(labels[i]), set()).add(int(i))
    return sorted(sorted(g) for g in groups.values())


def test_incremental_equals_batch_on_core_points_in_random_orders():
    for seed in range(3):
        x = _blobs(seed)
        eps, min_samples = density_rule(x)
        labels, core = batch_dbscan(x, eps, min_samples)
        assert len(set(labels[core])) >= 2  # the data has structure for the test to bite
        for order_seed in range(3):
            order = np.random.default_rng(100 + order_seed).permutation(len(x))
            inc = IncrementalDBSCAN(eps, min_samples, x.shape[1])
            for i in order:
                inc.insert(x[i])
            back = np.empty(len(x), np.int64)
            back[order] = np.arange(len(x))  # row of original point i in the incremental state
            inc_labels, inc_core = inc.labels[back], inc.core[back]
            assert np.array_equal(inc_core, core)
            assert _core_partition(inc_labels, inc_core) == _core_partition(labels, core)
            # every border point sits in the cluster of a core point within eps
            for i in np.flatnonzero(~inc_core & (inc_labels >= 0)):
                near = (1.0 - x @ x[i] <= eps) & inc_core
                assert inc_labels[i] in set(inc_labels[near])


def test_cluster_ids_stay_stable_and_merges_are_logged():
    rng = np.random.default_rng(5)
    dim = 8
    a, b = unit(rng.standard_normal(dim)), unit(rng.standard_normal(dim))
    inc = IncrementalDBSCAN(0.02, 3, dim)
    for _ in range(6):
        inc.insert(unit(a + 0.01 * rng.standard_normal(dim)))
    first = int(inc.labels[0])
    for _ in range(4):
        inc.insert(unit(b + 0.01 * rng.standard_normal(dim)))
    assert set(inc.labels[:6]) == {first} and inc.labels[6] != first
    # a bridge of points from a to b joins the clusters: the larger (a, grown by the bridge) keeps its id
    for t in np.linspace(1.0, 0.0, 60):
        inc.insert(unit((1 - t) * b + t * a))
    assert set(inc.labels[:10]) == {first}
    assert any(kind == 'merge' and d['into'] == first for kind, d in inc.events)
    resumed = IncrementalDBSCAN.from_state(inc.vectors, inc.labels, inc.core, inc.eps, inc.min_samples)
    assert np.array_equal(resumed.counts, inc.counts)


def test_stable_labels_keep_old_ids_and_report_splits():
    old = np.array([7, 7, 7, 7, 9, 9, -1])
    new = np.array([0, 0, 1, 1, 2, 2, 2])
    out, events = stable_labels(new, old, next_id=10)
    assert out[4] == 9 and out[0] != out[2]
    assert {out[0], out[2]} == {7, 10}
    assert ('split', {'cluster': 7, 'into': [7, 10]}) in events


def test_density_rule_finds_the_gap_between_blob_and_between_blob_distances():
    x = _blobs(0, spread=0.05)
    eps, min_samples = density_rule(x)
    within = 1.0 - np.sum(x[0] * x[1:25], axis=1)
    between = 1.0 - np.sum(x[0] * x[25:100], axis=1)
    assert min_samples == max(3, round(np.log(len(x))))
    assert np.median(within) < eps < between.min()
