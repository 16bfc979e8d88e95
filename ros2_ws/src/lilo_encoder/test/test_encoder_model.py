"""Scene encoder: the loss on a hand-made case, training lowers the loss, checkpoints round-trip and refuse
mismatches, evaluation measures on known clusterings."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from lilo_common.errors import ConfigError, DataError
from lilo_encoder.checkpoint import EncoderCheckpoint, load_checkpoint, save_checkpoint
from lilo_encoder.config import ModelConfig, load_config
from lilo_encoder.evaluate import cluster_scores, knee_eps, knn_predict
from lilo_encoder.features import FeatureSet
from lilo_encoder.inference import SceneEmbedder
from lilo_encoder.loss import prototype_distances, prototype_loss, total_loss
from lilo_encoder.model import SceneEncoder
from lilo_encoder.train import split_by_scenario, train_model, train_step
from lilo_perception.config import PerceptionConfig

TINY = ModelConfig(
    d_model=16, embed_dim=8, lstm_hidden=16, polyline_hidden=16, num_layers=1, num_heads=2, ff_dim=32, dropout=0.0
)
PCFG = PerceptionConfig(
    max_lanes=6,
    lane_points=5,
    max_crosswalks=2,
    crosswalk_points=4,
    max_route_lanes=3,
    route_lane_points=5,
    max_agents=4,
    history_steps=5,
)


def _config(**training):
    cfg = load_config()
    return replace(cfg, model=TINY, training=replace(cfg.training, threads=1, **training))


def _features(n_per_class=6, classes=('a', 'b', 'c'), seed=0):
    """Random scenes whose lane geometry and ego speed depend on the class."""
    rng = np.random.default_rng(seed)
    rows = n_per_class * len(classes)
    p = PCFG
    lanes = rng.normal(size=(rows, p.max_lanes, p.lane_points, 7)).astype(np.float32)
    ego = rng.normal(size=(rows, p.history_steps, 8)).astype(np.float32)
    labels = np.repeat(np.array(classes), n_per_class)
    for k, c in enumerate(classes):
        m = labels == c
        lanes[m, :, :, 0] += 20.0 * k
        ego[m, :, 3] += 10.0 * k
    arrays = {
        'lanes': lanes,
        'lanes_mask': np.ones(lanes.shape[:3], bool),
        'crosswalks': rng.normal(size=(rows, p.max_crosswalks, p.crosswalk_points, 3)).astype(np.float32),
        'crosswalks_mask': np.zeros((rows, p.max_crosswalks, p.crosswalk_points), bool),
        'route_lanes': rng.normal(size=(rows, p.max_route_lanes, p.route_lane_points, 3)).astype(np.float32),
        'route_lanes_mask': np.ones((rows, p.max_route_lanes, p.route_lane_points), bool),
        'agents': rng.normal(size=(rows, p.max_agents, p.history_steps, 11)).astype(np.float32),
        'agents_mask': rng.random((rows, p.max_agents, p.history_steps)) < 0.7,
        'ego': ego,
        'ego_mask': np.ones((rows, p.history_steps), bool),
    }
    tokens = np.array([f'{c}{i // 2}' for c, i in zip(labels, np.tile(np.arange(n_per_class), len(classes)))])
    return FeatureSet(arrays, labels, tokens, np.zeros(rows, dtype=np.int64))


def test_prototype_loss_by_hand():
    # 2-D embeddings, 2 prototypes: P0 = (1, 0), P1 = (0, 1).
    protos = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    z = torch.tensor(
        [
            [1.0, 1.0],  # D to P0 = 1 - 1/sqrt2 = 0.2929, to P1 = 0.2929
            [0.0, -3.0],
        ]
    )  # D to P0 = 1, to P1 = 2
    labels = torch.tensor([0, 1])
    d = prototype_distances(z, protos)
    np.testing.assert_allclose(d.numpy(), [[1 - 2**-0.5, 1 - 2**-0.5], [1.0, 2.0]], atol=1e-6)
    # m_p = 0.1, m_n = 0.8, C - 1 = 1 negative per sample:
    # sample 0: pos max(0.2929 - 0.1, 0) = 0.1929, neg max(0.8 - 0.2929, 0) = 0.5071 -> 0.7
    # sample 1: pos max(2 - 0.1, 0) = 1.9,          neg max(0.8 - 1, 0) = 0         -> 1.9
    loss = prototype_loss(z, protos, labels, 0.1, 0.8)
    assert float(loss) == pytest.approx((0.7 + 1.9) / 2, abs=1e-6)


def test_negative_terms_are_averaged_over_the_other_classes():
    protos = torch.eye(3)
    z = torch.tensor([[1.0, 0.0, 0.0]])  # on its own prototype, orthogonal (D = 1) to the others
    assert float(prototype_loss(z, protos, torch.tensor([0]), 0.1, 1.5)) == pytest.approx(0.5, abs=1e-6)


def test_total_loss_adds_weighted_cross_entropy():
    cfg = replace(load_config().loss, lambda_cls=2.0)
    z = torch.tensor([[1.0, 0.0]])
    logits = torch.tensor([[0.0, 0.0]])
    loss, parts = total_loss(z, logits, torch.eye(2), torch.tensor([0]), cfg)
    assert parts['l_cls'] == pytest.approx(np.log(2.0), abs=1e-6)
    assert float(loss) == pytest.approx(parts['l_pro'] + 2.0 * np.log(2.0), abs=1e-6)


def test_model_shapes_and_padding_invariance():
    torch.manual_seed(0)
    model = SceneEncoder(TINY, 3).eval()
    fs = _features()
    batch = fs.batch([0, 1])
    z, logits = model(batch)
    assert z.shape == (2, 8) and logits.shape == (2, 3)
    # values under a False mask must not matter
    noisy = {k: v.clone() for k, v in batch.items()}
    noisy['agents'][~noisy['agents_mask']] = 1e3
    noisy['crosswalks'][:] = -50.0
    z2, _ = model(noisy)
    torch.testing.assert_close(z2, z, atol=1e-5, rtol=1e-5)


def test_train_steps_lower_the_loss():
    cfg = _config()
    torch.manual_seed(0)
    fs = _features()
    model = SceneEncoder(TINY, 3)
    opt = torch.optim.AdamW(model.parameters(), lr=5e-3)
    y = torch.from_numpy(np.repeat(np.arange(3), 6))
    batch = fs.batch()
    first = train_step(model, batch, y, opt, cfg)['loss']
    for _ in range(30):
        last = train_step(model, batch, y, opt, cfg)['loss']
    assert last < 0.7 * first


def test_split_keeps_scenarios_together_and_is_seeded():
    fs = _features()
    a = split_by_scenario(fs.tokens, fs.labels, 0.34, np.random.default_rng(1))
    b = split_by_scenario(fs.tokens, fs.labels, 0.34, np.random.default_rng(1))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    train_tok, val_tok = set(fs.tokens[a[0]]), set(fs.tokens[a[1]])
    assert not train_tok & val_tok and val_tok
    assert set(fs.labels[a[1]]) == {'a', 'b', 'c'}


def test_train_model_is_deterministic_and_learns():
    cfg = _config(epochs=12, patience=20, batch_size=8, val_fraction=0.34, learning_rate=0.005)
    fs = _features(n_per_class=8)
    m1, info1 = train_model(fs, ['a', 'b', 'c'], cfg, progress=False)
    m2, info2 = train_model(fs, ['a', 'b', 'c'], cfg, progress=False)
    assert info1['history'] == info2['history']
    assert info1['best']['val_accuracy'] > 0.5  # chance is 1/3
    assert info1['history'][-1]['loss'] < 0.6 * info1['history'][0]['loss']


def test_checkpoint_round_trip_and_refusals(tmp_path):
    cfg = _config()
    torch.manual_seed(0)
    model = SceneEncoder(TINY, 3).eval()
    path = tmp_path / 'enc.pt'
    save_checkpoint(path, EncoderCheckpoint(model, cfg, PCFG, ['a', 'b', 'c'], ['d'], {'val_accuracy': 0.5}))
    loaded = load_checkpoint(path)
    assert loaded.classes == ['a', 'b', 'c'] and loaded.excluded_types == ['d']
    assert loaded.perception == PCFG and loaded.config == cfg and loaded.metrics == {'val_accuracy': 0.5}
    batch = _features().batch([0, 3])
    torch.testing.assert_close(loaded.model(batch)[0], model(batch)[0])
    emb = SceneEmbedder(loaded, threads=1).embed_batch(batch)[0]
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    # the same weights give the same bytes (a memory identifies its encoder by the file hash)
    save_checkpoint(tmp_path / 'again.pt', EncoderCheckpoint(model, cfg, PCFG, ['a', 'b', 'c'], ['d'], loaded.metrics))
    assert (tmp_path / 'again.pt').read_bytes() == path.read_bytes()

    blob = torch.load(path, weights_only=True)
    blob['schema_version'] = 0
    torch.save(blob, tmp_path / 'old.pt')
    with pytest.raises(ConfigError, match='schema_version'):
        load_checkpoint(tmp_path / 'old.pt')

    blob = torch.load(path, weights_only=True)
    blob['config']['model']['d_model'] = 32
    torch.save(blob, tmp_path / 'wide.pt')
    with pytest.raises(ConfigError, match='weights do not match'):
        load_checkpoint(tmp_path / 'wide.pt')

    blob = torch.load(path, weights_only=True)
    blob['config']['model']['attention'] = 'linear'
    torch.save(blob, tmp_path / 'extra.pt')
    with pytest.raises(ConfigError, match='attention'):
        load_checkpoint(tmp_path / 'extra.pt')

    with pytest.raises(DataError, match='does not exist'):
        load_checkpoint(tmp_path / 'missing.pt')


def test_feature_cache_round_trip(tmp_path):
    fs = _features()
    fs.save(tmp_path / 'f.npz')
    back = FeatureSet.load(tmp_path / 'f.npz')
    assert np.array_equal(back.labels, fs.labels) and np.array_equal(back.tokens, fs.tokens)
    for k, v in fs.arrays.items():
        assert np.array_equal(back.arrays[k], v) and back.arrays[k].dtype == v.dtype


def test_knn_leaves_out_the_own_scenario_and_cluster_scores():
    emb = np.array([[1.0, 0.0], [1.0, 0.0], [0.99, 0.14], [0.0, 1.0], [0.14, 0.99], [0.0, 1.0]])
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    labels = np.array(['a', 'a', 'a', 'b', 'b', 'b'])
    groups = np.array(['s0', 's0', 's1', 's2', 's3', 's3'])
    pred = knn_predict(emb, labels, groups, k=1)
    assert list(pred) == list(labels)
    # a frame whose only close neighbour is its own scenario's twin gets the other class
    groups2 = np.array(['s0', 's0', 's0', 's2', 's3', 's3'])
    assert knn_predict(emb, labels, groups2, k=1)[0] == 'b'
    s, majority = cluster_scores(labels, np.array([0, 0, 0, 1, 1, -1]))
    assert majority == {0: 'a', 1: 'b'}
    assert s['noise_fraction'] == pytest.approx(1 / 6) and s['dbscan_purity'] == 1.0 and s['n_clusters'] == 2
    assert cluster_scores(labels, np.array([0, 0, 0, 1, 1, 1]))[0]['dbscan_ari'] == pytest.approx(1.0)
    assert cluster_scores(labels, np.array([0, 0, 0, 0, 1, 1]))[0]['dbscan_purity'] == pytest.approx(5 / 6)
    # two tight groups far apart: the knee eps lies between the within- and between-group distances
    pts = np.concatenate(
        [
            np.random.default_rng(0).normal(0, 0.01, (20, 2)) + [1, 0],
            np.random.default_rng(1).normal(0, 0.01, (20, 2)) + [0, 1],
        ]
    )
    assert 0.0 < knee_eps(pts, 3) < 0.5


def test_scene_statistics_by_hand():
    from lilo_encoder.scene_statistics import STATISTICS, scene_statistics

    fs = _features(n_per_class=1, classes=('a',))
    b = {k: torch.zeros_like(v) for k, v in fs.batch().items()}
    b['ego'][0, -1, 3] = 8.0  # 8 m/s
    b['ego'][0, 0, 1] = 2.5  # 2.5 m to the left 2 s ago
    b['ego_mask'][:] = True
    # a vehicle 12 m ahead at 5 m/s, a stopped 9 m bus to the left, a pedestrian 1 m from a crosswalk point
    rows = [
        [12, 0.5, 0, 5, 0, 0, 4.5, 2, 1, 0, 0],
        [5, 6, 0, 0, 0, 0, 9, 2.5, 1, 0, 0],
        [20, -3, 0, 0, 1, 0, 0.6, 0.6, 0, 1, 0],
    ]
    b['agents'][0, :3, -1] = torch.tensor(rows)
    b['agents_mask'][0, :3, -1] = True
    b['crosswalks'][0, 0, :, :2] = torch.tensor([21.0, -3.0])
    b['crosswalks_mask'][0, 0] = True
    s = dict(zip(STATISTICS, scene_statistics(b)[0].tolist()))
    assert s['ego_speed'] == pytest.approx(0.8) and s['ego_lateral_shift'] == pytest.approx(0.5)
    assert s['vehicles_30m'] == pytest.approx(np.log(3)) and s['pedestrians_30m'] == pytest.approx(np.log(2))
    assert s['stopped_vehicles_30m'] == pytest.approx(np.log(2))
    assert s['pedestrian_crosswalk_gap'] == pytest.approx(1 / 20)
    assert s['lead_gap'] == pytest.approx(12 / 60) and s['lead_speed_delta'] == pytest.approx(-0.3)
    assert s['longest_vehicle'] == pytest.approx(0.9) and s['crosswalks'] == pytest.approx(0.2)


def test_aux_loss_is_added_when_weighted():
    cfg = _config()
    cfg = replace(cfg, loss=replace(cfg.loss, aux_weight=2.0))
    from lilo_encoder.train import batch_loss

    torch.manual_seed(0)
    model = SceneEncoder(TINY, 3)
    fs = _features()
    y = torch.from_numpy(np.repeat(np.arange(3), 6))
    loss, parts, _, _ = batch_loss(model, fs.batch(), y, cfg)
    assert parts['l_aux'] > 0
    expected = parts['l_pro'] + cfg.loss.lambda_cls * parts['l_cls'] + 2.0 * parts['l_aux']
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-5)
    _, plain, _, _ = batch_loss(model, fs.batch(), y, _config())
    assert 'l_aux' not in plain


def test_packaged_checkpoints_load_and_embed():
    """The committed checkpoints: the default one is pre-trained on the common types only."""
    from lilo_encoder.checkpoint import default_checkpoint_path

    cfg = load_config()
    common = load_checkpoint()
    assert sorted(common.excluded_types) == sorted(cfg.lifelong_types)
    assert set(common.classes) == set(cfg.scenario_types) - set(cfg.lifelong_types)
    full = load_checkpoint(default_checkpoint_path().with_name('scene_encoder_all.pt'))
    assert full.classes == list(cfg.scenario_types) and not full.excluded_types
    p = common.perception
    zeros = {
        'lanes': (p.max_lanes, p.lane_points, 7),
        'crosswalks': (p.max_crosswalks, p.crosswalk_points, 3),
        'route_lanes': (p.max_route_lanes, p.route_lane_points, 3),
        'agents': (p.max_agents, p.history_steps, 11),
        'ego': (p.history_steps, 8),
    }
    batch = {k: torch.zeros((1, *s)) for k, s in zeros.items()}
    batch.update({f'{k}_mask': torch.ones((1, *s[:-1]), dtype=torch.bool) for k, s in zeros.items()})
    emb, probs = SceneEmbedder(common, threads=1).embed_batch(batch)
    assert emb.shape == (1, cfg.model.embed_dim) and probs.shape == (1, 10)
    assert np.isclose(np.linalg.norm(emb), 1.0, atol=1e-5) and np.isclose(probs.sum(), 1.0, atol=1e-5)


def test_drop_rows_masks_and_zeroes_whole_rows_and_keeps_the_ego():
    from lilo_encoder.contrastive import drop_rows

    torch.manual_seed(0)
    batch = _features().batch()
    out = drop_rows(batch, 0.5)
    for key, mkey in (('agents', 'agents_mask'), ('lanes', 'lanes_mask')):
        kept, was = out[mkey].any(dim=-1), batch[mkey].any(dim=-1)
        assert (kept <= was).all() and 0 < int(kept.sum()) < int(was.sum())
        # a dropped row is exactly padding (mask off, values zero); a kept row keeps its mask
        assert not out[mkey][~kept].any() and not out[key][~kept].any()
        assert torch.equal(out[mkey][kept], batch[mkey][kept])
    assert torch.equal(out['ego'], batch['ego']) and torch.equal(out['ego_mask'], batch['ego_mask'])
    same = drop_rows(batch, 0.0)
    assert torch.equal(same['lanes_mask'], batch['lanes_mask']) and torch.equal(same['lanes'], batch['lanes'])


def test_nt_xent_by_hand():
    from lilo_encoder.contrastive import nt_xent

    z = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    t = 0.5
    # view 0 sees cosine (view 1, view 2, view 3) = (0, 1, 0), divided by t; its positive is view 2
    expected = -np.log(np.exp(2.0) / (np.exp(0.0) + np.exp(2.0) + np.exp(0.0)))
    assert float(nt_xent(z, z.clone(), t)) == pytest.approx(expected, abs=1e-6)
    assert float(nt_xent(z, z.flip(0), t)) > float(nt_xent(z, z, t))  # swapped views score worse


def test_contrastive_term_enters_the_train_step_only_when_weighted():
    fs = _features()
    y = torch.from_numpy(np.repeat(np.arange(3), 6))
    cfg = _config()
    on = replace(cfg, loss=replace(cfg.loss, contrastive_weight=0.5))
    torch.manual_seed(0)
    model = SceneEncoder(TINY, 3)
    opt = torch.optim.SGD(model.parameters(), lr=0.0)
    parts = train_step(model, fs.batch(), y, opt, on)
    assert parts['l_con'] > 0
    assert parts['loss'] == pytest.approx(
        parts['l_pro'] + cfg.loss.lambda_cls * parts['l_cls'] + 0.5 * parts['l_con'], rel=1e-5
    )
    assert 'l_con' not in train_step(model, fs.batch(), y, opt, cfg)


@pytest.mark.parametrize(
    'bad', [{'contrastive_weight': -1.0}, {'contrastive_temperature': 0.0}, {'contrastive_drop': 1.0}]
)
def test_contrastive_config_is_validated(bad):
    data = load_config().to_dict()
    data['loss'].update(bad)
    with pytest.raises(ConfigError, match='loss'):
        type(load_config()).from_dict(data)


def test_config_without_the_contrastive_keys_means_the_term_is_off():
    """Checkpoints written before the contrastive term existed still load, with the term off."""
    data = load_config().to_dict()
    for k in ('contrastive_weight', 'contrastive_temperature', 'contrastive_drop'):
        del data['loss'][k]
    assert type(load_config()).from_dict(data).loss.contrastive_weight == 0.0
    del data['loss']['margin_pos']  # the original keys stay required
    with pytest.raises(ConfigError, match='margin_pos'):
        type(load_config()).from_dict(data)
