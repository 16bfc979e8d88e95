"""An interrupted `lilo data generate` (issue 25): the split is refused by name until it is finished, and an
experiment interrupted during a hard split's selection regenerates that split on its rerun; a split of another
draw (seed, size) is refused rather than reused."""

from __future__ import annotations

import pytest

from lilo_bringup.experiments.common import Experiment, Sizes
from lilo_common.cli import main
from lilo_common.dataset import IN_PROGRESS, load_split
from lilo_common.errors import DataError
from lilo_scenarios.generate import generate_split

TYPE = 'stationary_in_traffic'


def _interrupted(paths, maps_root, workers):
    raise KeyboardInterrupt  # Ctrl-C while the pool's candidates are scored


def test_a_split_cut_off_during_selection_is_refused_by_name_and_an_experiment_regenerates_it(tmp_path, capsys):
    data = tmp_path / 'data'
    with pytest.raises(KeyboardInterrupt):
        generate_split('test14-hard', data, per_type=1, types=(TYPE,), pool_factor=2, scorer=_interrupted)
    folder = data / 'splits' / 'test14-hard'
    assert (folder / IN_PROGRESS).is_file() and not list(folder.glob('*.db'))
    with pytest.raises(DataError, match=rf"{folder}: split 'test14-hard' is incomplete"):
        load_split(data, 'test14-hard')
    argv = ['eval', '--planner', 'log_replay', '--data', str(data), '--split', 'test14-hard']
    assert main([*argv, '--out', str(tmp_path / 'eval'), '--workers', '1']) == 2
    assert "split 'test14-hard' is incomplete" in capsys.readouterr().err

    exp = Experiment('main', tmp_path / 'out', data, Sizes({'test14-hard': 1}, types=[TYPE], pool_factor=2), workers=1)
    exp.ensure_splits(['test14-hard'])  # the rerun of the experiment
    assert not (folder / IN_PROGRESS).exists()
    (ref,) = exp.refs('test14-hard')
    assert ref.scenario_type == TYPE


def test_an_experiment_keeps_its_own_draw_and_refuses_another_seeds_split(tmp_path):
    data = tmp_path / 'data'
    (log,) = generate_split('train', data, per_type=1, seed=3, types=(TYPE,))
    stamp = log.stat().st_mtime_ns
    same = Experiment('main', tmp_path / 'out', data, Sizes({'train': 1}, types=[TYPE]), seed=3, workers=1)
    same.ensure_splits(['train'])
    assert log.stat().st_mtime_ns == stamp and [r.log_name for r in same.refs('train')] == [log.stem]
    other = Experiment('main', tmp_path / 'out', data, Sizes({'train': 1}, types=[TYPE]), seed=4, workers=1)
    with pytest.raises(DataError, match=r'splits/train: holds another draw \(seed 3\), not 1 a type of seed 4'):
        other.ensure_splits(['train'])
    assert log.stat().st_mtime_ns == stamp
