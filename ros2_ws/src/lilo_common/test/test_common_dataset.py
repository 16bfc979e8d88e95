"""Dataset folders: our layout, nuPlan's layout with a separate maps root, and bad folders."""

import pytest

from lilo_common.dataset import load_split, maps_root, split_db_paths
from lilo_common.errors import DataError
from lilo_common.maps.gpkg import write_maps_root
from lilo_common.nuplan_db.log_data import ScenarioTag
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.nuplan_db.writer import write_log


@pytest.fixture
def dataset(tmp_path, two_lane_map, make_small_log):
    data = tmp_path / 'data'
    write_maps_root(data / 'maps', [two_lane_map])
    for i, split in enumerate(('val14', 'val14', 'test14-hard')):
        log = make_small_log(log_name=f'2021.06.01.1{i}.00.00_log', tag_frames=(1000,))
        log.tags.append(ScenarioTag(1050, 'changing_lane'))
        write_log(log, data / 'splits' / split / f'{log.log_name}.db')
    return data


def test_common_dataset_layout_and_scenario_map(dataset):
    paths = split_db_paths(dataset, 'val14')
    assert [p.name for p in paths] == ['2021.06.01.10.00.00_log.db', '2021.06.01.11.00.00_log.db']
    refs = load_split(dataset, 'val14')
    assert [(r.scenario_type, r.log_name[-10:]) for r in refs] == [
        ('changing_lane', '.00.00_log'),
        ('changing_lane', '.00.00_log'),
        ('following_lane_with_lead', '.00.00_log'),
        ('following_lane_with_lead', '.00.00_log'),
    ]
    assert len(load_split(dataset, 'val14', types=['changing_lane'], per_type=1)) == 1
    assert len(load_split(dataset, 'test14-hard', per_type=5)) == 2
    sc = load_scenario(refs[0], maps_root(dataset))
    assert sc.map_api.name == 'us-test-town'
    assert sc.map_api.edges_containing([[10.0, 1.0]]) == [['1']]


def test_common_dataset_nuplan_layout_with_separate_maps(dataset, tmp_path, monkeypatch):
    """nuPlan: DATA/nuplan-v1.1/splits/<split>/*.db, maps in $NUPLAN_MAPS_ROOT; or a plain folder of logs."""
    nuplan = tmp_path / 'nuplan-v1.1'
    (nuplan / 'splits').mkdir(parents=True)
    (dataset / 'splits' / 'val14').rename(nuplan / 'splits' / 'mini')
    monkeypatch.delenv('NUPLAN_MAPS_ROOT', raising=False)
    with pytest.raises(DataError, match='NUPLAN_MAPS_ROOT'):
        maps_root(nuplan)
    monkeypatch.setenv('NUPLAN_MAPS_ROOT', str(dataset / 'maps'))
    assert maps_root(nuplan) == dataset / 'maps'
    assert maps_root(nuplan, maps=dataset / 'maps') == dataset / 'maps'
    assert len(load_split(nuplan, 'mini')) == 4
    assert len(load_split(None, str(nuplan / 'splits' / 'mini'))) == 4


def test_common_dataset_bad_folders(dataset, tmp_path):
    with pytest.raises(DataError, match=r'splits/train: no such split folder.*test14-hard, val14'):
        split_db_paths(dataset, 'train')
    (dataset / 'splits' / 'empty').mkdir()
    with pytest.raises(DataError, match=r'holds no \.db'):
        load_split(dataset, 'empty')
    with pytest.raises(DataError, match='no maps root'):
        maps_root(tmp_path, maps=tmp_path / 'nope')
