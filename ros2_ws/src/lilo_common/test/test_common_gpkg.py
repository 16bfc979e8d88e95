"""GeoPackage writer/reader: round trip, GDAL (pyogrio) reads our files, maps root + map loading, bad input."""

import json
import sqlite3
import struct
import sys

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely

from lilo_common.errors import DataError
from lilo_common.maps.gpkg import read_gpkg, write_gpkg, write_maps_root
from lilo_common.maps.map_api import MAPS_JSON, get_map_api
from lilo_common.maps.map_data import LAYER_COLUMNS, Feature


def test_common_gpkg_round_trip_identical(tmp_path, two_lane_map):
    two_lane_map.layers['crosswalks'].append(
        Feature('41', shapely.MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 2, 3, 3)]), {'note': 'x'})
    )
    path = write_gpkg(two_lane_map, tmp_path / 'us-test-town' / '1.0.0' / 'map.gpkg')
    back = read_gpkg(path)
    assert (back.name, back.version, back.meta) == ('us-test-town', '1.0.0', two_lane_map.meta)
    assert list(back.layers) == list(LAYER_COLUMNS)
    for name, features in two_lane_map.layers.items():
        got = back.layers[name]
        assert [f.fid for f in got] == sorted((f.fid for f in features), key=int), name
        by_fid = {f.fid: f for f in got}
        for f in features:
            g = by_fid[f.fid]
            assert shapely.equals_exact(g.geometry, f.geometry, tolerance=0.0), (name, f.fid)
            expected = {c: f.properties.get(c) for c in set(LAYER_COLUMNS[name]) | set(f.properties)}
            extra = {k for f2 in features for k in f2.properties} - set(expected)
            expected.update({k: None for k in extra})
            assert g.properties == expected, (name, f.fid)
    # the same map gives the same bytes, and no temp file is left behind
    again = write_gpkg(two_lane_map, tmp_path / 'again.gpkg')
    assert again.read_bytes() == path.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['again.gpkg', 'us-test-town']


def test_common_gpkg_read_by_pyogrio(tmp_path, two_lane_map):
    path = write_gpkg(two_lane_map, tmp_path / 'map.gpkg')
    listed = {name: kind for name, kind in pyogrio.list_layers(path)}
    for name, geom_type in (
        ('lanes_polygons', 'Polygon'),
        ('baseline_paths', 'LineString'),
        ('lane_connectors', 'LineString'),
        ('lane_group_connectors', 'Polygon'),
    ):
        assert listed[name] == geom_type
    assert set(LAYER_COLUMNS) | {'meta'} <= set(listed)
    info = pyogrio.read_info(path, layer='lanes_polygons')
    assert info['features'] == 4 and info['crs'] == 'EPSG:32619'
    assert set(LAYER_COLUMNS['lanes_polygons']) <= set(info['fields'])
    _, fids, wkbs, fields = pyogrio.raw.read(path, layer='lanes_polygons', return_fids=True)
    assert list(fids) == [1, 2, 3, 4]
    names = list(info['fields'])
    lane_group = fields[names.index('lane_group_fid')]
    assert list(lane_group) == [100, 100, 101, 101]
    speed = fields[names.index('speed_limit_mps')]
    assert speed[0] == 13.0 and np.isnan(speed[3])
    for wkb, f in zip(wkbs, two_lane_map.layers['lanes_polygons']):
        assert shapely.from_wkb(wkb).equals(f.geometry)
    meta = pyogrio.raw.read(path, layer='meta')
    meta_names = list(meta[0]['fields'])
    keys = list(meta[3][meta_names.index('key')])
    assert keys == ['projectedCoordSystem']


def test_common_gpkg_maps_root_and_cached_loading(tmp_path, two_lane_map):
    root = tmp_path / 'maps'
    root.mkdir()
    (root / MAPS_JSON).write_text(json.dumps({'other-town': {'version': '2.0', 'layers': {}}}))
    write_maps_root(root, [two_lane_map])
    assert (root / 'us-test-town' / '1.0.0' / 'map.gpkg').is_file()
    index = json.loads((root / MAPS_JSON).read_text())
    assert index == {'other-town': {'version': '2.0', 'layers': {}}, 'us-test-town': {'version': '1.0.0'}}
    api = get_map_api(root, 'us-test-town')
    assert get_map_api(str(root), 'us-test-town') is api  # loaded once per process
    assert api.edges_containing([[55, 1]]) == [['10']]
    with pytest.raises(DataError, match=r"unknown map 'us-nowhere'.*other-town, us-test-town"):
        get_map_api(root, 'us-nowhere')
    with pytest.raises(DataError, match='map file not found'):  # listed in the json, no file on disk
        get_map_api(root, 'other-town')


def test_common_gpkg_bad_inputs(tmp_path, two_lane_map):
    missing = tmp_path / 'none.gpkg'
    with pytest.raises(DataError, match=f'{missing}.*not found'):
        read_gpkg(missing)
    garbage = tmp_path / 'garbage.gpkg'
    garbage.write_bytes(b'this is not sqlite at all' * 100)
    with pytest.raises(DataError, match=f'{garbage}.*not a GeoPackage'):
        read_gpkg(garbage)
    plain = tmp_path / 'plain.gpkg'
    sqlite3.connect(plain).execute('CREATE TABLE t (a INTEGER)').connection.close()
    with pytest.raises(DataError, match=f'{plain}.*not a GeoPackage'):
        read_gpkg(plain)

    path = write_gpkg(two_lane_map, tmp_path / 'map.gpkg')
    con = sqlite3.connect(path)
    con.execute('DROP TABLE walkways')
    con.execute('ALTER TABLE lanes_polygons DROP COLUMN lane_index')
    con.commit()
    con.close()
    with pytest.raises(DataError, match=f'{path}.*lacks layer.*walkways'):
        read_gpkg(path)
    with pytest.raises(DataError, match=f'{path}: layer lanes_polygons lacks column.*lane_index'):
        read_gpkg(path, layers=['lanes_polygons'])
    with pytest.raises(DataError, match='not an integer'):
        two_lane_map.layers['crosswalks'].append(Feature('cw-a', shapely.box(0, 0, 1, 1)))
        write_gpkg(two_lane_map, tmp_path / 'bad.gpkg')
    assert not (tmp_path / 'bad.gpkg').exists()


def _put_layer_in_wgs84(path, layer):
    """Rewrite one layer as a real nuPlan map stores it: lon/lat, srs 4326, big-endian xyz envelope."""
    con = sqlite3.connect(path)
    rows = con.execute(f'SELECT fid, geom FROM {layer}').fetchall()
    for fid, blob in rows:
        geom = shapely.from_wkb(bytes(blob)[40:])
        lonlat = shapely.transform(geom, lambda xy: np.column_stack([-71.0 + xy[:, 0] * 1e-5, 42.0 + xy[:, 1] * 1e-5]))
        minx, miny, maxx, maxy = lonlat.bounds
        header = struct.pack('>2sBBi6d', b'GP', 0, 0x04, 4326, minx, maxx, miny, maxy, 0.0, 0.0)
        con.execute(f'UPDATE {layer} SET geom = ? WHERE fid = ?', (header + shapely.to_wkb(lonlat), fid))
    con.execute('UPDATE gpkg_geometry_columns SET srs_id = 4326 WHERE table_name = ?', (layer,))
    con.commit()
    con.close()


def test_common_gpkg_layer_in_other_crs(tmp_path, two_lane_map, monkeypatch):
    path = write_gpkg(two_lane_map, tmp_path / 'map.gpkg')
    _put_layer_in_wgs84(path, 'crosswalks')
    pyproj = pytest.importorskip('pyproj')
    back = read_gpkg(path)
    to_utm = pyproj.Transformer.from_crs(4326, 32619, always_xy=True)
    poly = back.layers['crosswalks'][0].geometry
    x, y = to_utm.transform(-71.0 + 52e-5, 42.0 - 4.5e-5)
    assert np.min(np.hypot(*(shapely.get_coordinates(poly) - [x, y]).T)) < 1e-6
    assert shapely.equals_exact(back.layers['walkways'][0].geometry, two_lane_map.layers['walkways'][0].geometry, 0)
    monkeypatch.setitem(sys.modules, 'pyproj', None)  # as on a machine without pyproj
    with pytest.raises(DataError, match=f'{path}: layer crosswalks .*EPSG:4326.*needs pyproj'):
        read_gpkg(path)
