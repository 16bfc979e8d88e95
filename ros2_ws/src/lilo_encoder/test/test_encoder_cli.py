"""End to end on the generated val14 sample (1 scenario per type): features, cache, `lilo encoder train|eval`."""

import json

import numpy as np
import pytest
import yaml

from lilo_common.cli import main as lilo_main
from lilo_encoder.checkpoint import load_checkpoint
from lilo_encoder.config import default_config_path
from lilo_encoder.features import load_or_extract
from lilo_perception.config import load_config as load_perception

RARE = ['waiting_for_pedestrian_to_cross', 'near_multiple_vehicles', 'changing_lane', 'traversing_pickup_dropoff']


@pytest.fixture(scope='module')
def tiny_config(tmp_path_factory):
    cfg = yaml.safe_load(default_config_path().read_text())
    cfg['model'].update(
        d_model=16, embed_dim=8, lstm_hidden=16, polyline_hidden=16, num_layers=1, num_heads=2, ff_dim=32
    )
    cfg['features']['iterations'] = [0, 30]
    cfg['training'].update(epochs=2, threads=1, val_fraction=0.3)
    cfg['evaluation'].update(dbscan_min_samples=2, knn_k=1)
    path = tmp_path_factory.mktemp('cfg') / 'encoder.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_features_of_generated_scenarios_are_cached(small_dataset, tmp_path):
    pcfg = load_perception()
    a = load_or_extract(small_dataset, 'val14', pcfg, (0, 30), cache_dir=tmp_path)
    assert len(set(a.labels.tolist())) == 14 and len(a) == 28
    assert a.arrays['lanes'].shape[1:] == (40, 50, 7) and a.arrays['agents'].shape[1:] == (20, 21, 11)
    assert a.arrays['lanes_mask'][:, 0].any(axis=1).all()  # every frame sees lanes
    assert a.arrays['route_lanes_mask'][:, 0].any(axis=1).all()  # and its route
    assert a.arrays['ego_mask'].all()  # 2 s of history at iteration 0
    cached = list(tmp_path.glob('val14-*.npz'))
    assert len(cached) == 1
    b = load_or_extract(small_dataset, 'val14', pcfg, (0, 30), cache_dir=tmp_path)
    assert np.array_equal(a.labels, b.labels)
    assert all(np.array_equal(a.arrays[k], b.arrays[k]) for k in a.arrays)
    load_or_extract(small_dataset, 'val14', pcfg, (0,), cache_dir=tmp_path)
    assert len(list(tmp_path.glob('val14-*.npz'))) == 2  # other iterations: other cache file


def test_train_and_eval_commands(small_dataset, tiny_config, tmp_path, capsys, monkeypatch):
    ckpt = tmp_path / 'enc.pt'
    rc = lilo_main(
        [
            'encoder',
            'train',
            '--data',
            str(small_dataset),
            '--split',
            'val14',
            '--out',
            str(ckpt),
            '--config',
            str(tiny_config),
            '--exclude-types',
            *RARE,
            '--cache',
            str(tmp_path / 'c'),
        ]
    )
    assert rc == 0 and ckpt.is_file()
    loaded = load_checkpoint(ckpt)
    assert len(loaded.classes) == 10 and not set(RARE) & set(loaded.classes)
    assert loaded.excluded_types == sorted(RARE) and loaded.metrics['epochs_run'] == 2
    capsys.readouterr()
    rc = lilo_main(
        [
            'encoder',
            'eval',
            '--ckpt',
            str(ckpt),
            '--data',
            str(small_dataset),
            '--split',
            'val14',
            '--json',
            '--report',
            str(tmp_path / 'rep'),
            '--cache',
            str(tmp_path / 'c'),
        ]
    )
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ('accuracy', 'knn_accuracy', 'dbscan_ari', 'noise_fraction', 'per_type_accuracy'):
        assert key in metrics
    assert 0.0 <= metrics['accuracy'] <= 1.0 and 0.0 <= metrics['noise_fraction'] <= 1.0
    assert sorted(metrics['focus']['types']) == sorted(RARE)
    assert (tmp_path / 'rep' / 'embeddings.png').stat().st_size > 10_000
    assert (tmp_path / 'rep' / 'report.md').read_text().startswith('# Scene-encoder evaluation')
    # A report write that fails half-way leaves the earlier report whole (written to a temp file, then renamed).
    from lilo_encoder import evaluate as evaluate_module

    before = (tmp_path / 'rep' / 'report.md').read_text()
    monkeypatch.setattr(evaluate_module, 'format_report', lambda *a: before + '\ud800 not encodable')
    with pytest.raises(UnicodeEncodeError):
        evaluate_module.evaluate_from_dataset(
            small_dataset, ckpt, 'val14', report_dir=tmp_path / 'rep', cache_dir=tmp_path / 'c'
        )
    assert (tmp_path / 'rep' / 'report.md').read_text() == before


def test_bad_inputs_exit_with_a_message(small_dataset, tmp_path, capsys):
    rc = lilo_main(
        [
            'encoder',
            'train',
            '--data',
            str(small_dataset),
            '--split',
            'val14',
            '--out',
            str(tmp_path / 'x.pt'),
            '--exclude-types',
            'flying',
        ]
    )
    assert rc == 2 and 'flying' in capsys.readouterr().err
    rc = lilo_main(['encoder', 'eval', '--ckpt', str(tmp_path / 'none.pt'), '--data', str(small_dataset)])
    assert rc == 2 and 'does not exist' in capsys.readouterr().err
