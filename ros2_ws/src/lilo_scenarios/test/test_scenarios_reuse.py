"""`generate --reuse` (and every experiment's data step) keeps a split only when it holds the requested draw:
the same seed and size (a random split may hold more of the same seed), a hard split's record matching
exactly, foreign logs as they are; another draw is a DataError naming the folder, and nothing is rewritten."""

from __future__ import annotations

import pytest

from lilo_common.cli import main
from lilo_common.dataset import SPLITS_DIR
from lilo_common.errors import DataError
from lilo_scenarios.generate import existing_draw, generate_split

TYPE = 'stationary_in_traffic'


def _index_scorer(db_paths, maps_root, workers):
    """The candidate index as its score (no simulation): the lowest indices are selected."""
    return {p.stem: float(p.stem.rsplit('-', 1)[1]) for p in db_paths}


def _stamps(folder):
    return {p.name: p.stat().st_mtime_ns for p in folder.glob('*.db')}


def test_a_random_split_is_reused_for_its_draw_or_a_smaller_one_and_refused_for_another(tmp_path):
    folder = tmp_path / SPLITS_DIR / 'val14'
    assert existing_draw('val14', tmp_path, 2, seed=3, types=(TYPE,)) is None  # absent: generate
    written = generate_split('val14', tmp_path, per_type=2, seed=3, types=(TYPE,))
    before = _stamps(folder)
    assert generate_split('val14', tmp_path, per_type=2, seed=3, types=(TYPE,), reuse=True) == written
    assert generate_split('val14', tmp_path, per_type=1, seed=3, types=(TYPE,), reuse=True) == written
    assert _stamps(folder) == before  # nothing rewritten
    with pytest.raises(DataError, match=rf'{folder}: holds another draw \(seed 3\), not 2 a type of seed 4'):
        existing_draw('val14', tmp_path, 2, seed=4, types=(TYPE,))
    with pytest.raises(DataError, match=r'1 of the 3 scenarios missing\), not 3 a type of seed 3'):
        existing_draw('val14', tmp_path, 3, seed=3, types=(TYPE,))
    with pytest.raises(DataError, match='1 of the 2 scenarios missing'):  # a type the folder lacks
        existing_draw('val14', tmp_path, 1, seed=3, types=(TYPE, 'changing_lane'))
    assert _stamps(folder) == before


def test_a_hard_split_is_reused_only_for_its_recorded_size_seed_and_pool(tmp_path):
    folder = tmp_path / SPLITS_DIR / 'test14-hard'
    kept = generate_split(
        'test14-hard', tmp_path, per_type=1, seed=2, types=(TYPE,), pool_factor=2, scorer=_index_scorer
    )
    assert [p.name for p in kept] == [f'lilo-test14-hard-s2-{TYPE}-00000.db']
    assert existing_draw('test14-hard', tmp_path, 1, seed=2, types=(TYPE,), pool_factor=2) == kept
    # the lowest one of a pool of 4 is another scenario than the lowest of 2: not a reuse
    with pytest.raises(
        DataError,
        match=r'holds 1 a type of seed 2 \(pool 2, 1 types\), not 1 a type of seed 2 '
        r'\(pool 4, 1 types\)',
    ):
        existing_draw('test14-hard', tmp_path, 1, seed=2, types=(TYPE,), pool_factor=4)
    with pytest.raises(DataError, match='not 1 a type of seed 5'):
        existing_draw('test14-hard', tmp_path, 1, seed=5, types=(TYPE,), pool_factor=2)
    kept[0].replace(folder / f'lilo-test14-hard-s2-{TYPE}-00003.db')  # a candidate the record did not keep
    with pytest.raises(DataError, match=rf'{folder}: 1 selected log\(s\) missing'):
        existing_draw('test14-hard', tmp_path, 1, seed=2, types=(TYPE,), pool_factor=2)
    (folder / 'selection.json').write_text('{')
    with pytest.raises(DataError, match=rf'{folder}: no readable generator record'):
        existing_draw('test14-hard', tmp_path, 1, seed=2, types=(TYPE,), pool_factor=2)


def test_logs_the_generator_did_not_write_are_used_as_they_are(tmp_path):
    folder = tmp_path / SPLITS_DIR / 'val14'
    folder.mkdir(parents=True)
    nuplan = folder / '2021.05.12.22.00.38_veh-35_01008_01518.db'
    nuplan.write_bytes(b'')
    assert existing_draw('val14', tmp_path, 20, seed=0) == [nuplan]


def test_the_cli_reuses_quietly_and_refuses_another_draw_with_exit_2(tmp_path, capsys):
    argv = ['data', 'generate', '--split', 'val14', '--out', str(tmp_path), '--types', TYPE, '--per-type', '1']
    assert main([*argv, '--seed', '1']) == 0
    before = _stamps(tmp_path / SPLITS_DIR / 'val14')
    assert main([*argv, '--seed', '1', '--reuse']) == 0
    assert _stamps(tmp_path / SPLITS_DIR / 'val14') == before
    assert main([*argv, '--seed', '7', '--reuse']) == 2
    assert 'holds another draw (seed 1), not 1 a type of seed 7' in capsys.readouterr().err
    assert _stamps(tmp_path / SPLITS_DIR / 'val14') == before
