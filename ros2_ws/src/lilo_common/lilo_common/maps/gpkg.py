"""GeoPackage (OGC GPKG 1.3) writer and reader on plain sqlite3, with nuPlan's map layout.

Each map layer is a feature table named as in nuPlan (``maps.map_data.LAYER_COLUMNS``) with the FID as its
integer primary key, a geometry column ``geom`` and the attribute columns; ``meta`` (key, value) is an
attributes table. Geometries are GeoPackage binary blobs: the 'GP' header (version, flags, srs_id,
envelope) followed by ISO WKB, which shapely reads and writes.

The reader also loads real nuPlan maps: it keeps extra columns, returns NULL as None, accepts any envelope
kind and geometry type, and reprojects layers whose CRS differs from ``meta['projectedCoordSystem']`` (real
maps store lon/lat in EPSG:4326) with pyproj, which is then required.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import sqlite3
import struct
from pathlib import Path

import numpy as np
import shapely

from lilo_common.atomic import atomic_path, write_text_atomic
from lilo_common.errors import DataError
from lilo_common.maps.map_api import MAPS_JSON, clear_map_cache
from lilo_common.maps.map_data import LAYER_COLUMNS, LAYER_GEOMETRY, Feature, MapData

GPKG_APPLICATION_ID = 0x47504B47  # 'GPKG'
GPKG_USER_VERSION = 10300  # GeoPackage 1.3
GEOMETRY_COLUMN = 'geom'
#: Fixed gpkg_contents.last_change so that the same map gives a byte-identical file.
LAST_CHANGE = '2021-01-01T00:00:00.000Z'
_CUSTOM_SRS_ID = 100000

_WGS84_GEOGCS = (
    'GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,'
    'AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,'
    'AUTHORITY["EPSG","8901"]],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],'
    'AUTHORITY["EPSG","4326"]]'
)
_SQL_TYPE = {int: 'INTEGER', float: 'REAL', str: 'TEXT', bool: 'INTEGER', bytes: 'BLOB'}
# envelope contents indicator (flags bits 1-3) -> number of doubles in the envelope
_ENVELOPE_DOUBLES = {0: 0, 1: 4, 2: 6, 3: 6, 4: 8}


# ---------------------------------------------------------------------------------------- CRS helpers
def epsg_code(crs: str | None) -> int | None:
    """The EPSG code of a CRS string such as 'epsg:32619' / 'EPSG:32619' (None for other forms)."""
    m = re.fullmatch(r'\s*epsg:(\d+)\s*', str(crs or ''), flags=re.IGNORECASE)
    return int(m.group(1)) if m else None


def _epsg_wkt(code: int) -> str:
    """OGC WKT of EPSG:4326 and the WGS 84 UTM zones; other codes through pyproj when installed."""
    if code == 4326:
        return _WGS84_GEOGCS
    if 32601 <= code <= 32660 or 32701 <= code <= 32760:
        zone, south = code % 100, code >= 32701
        return (
            f'PROJCS["WGS 84 / UTM zone {zone}{"S" if south else "N"}",{_WGS84_GEOGCS},'
            'PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],'
            f'PARAMETER["central_meridian",{6 * zone - 183}],PARAMETER["scale_factor",0.9996],'
            f'PARAMETER["false_easting",500000],PARAMETER["false_northing",{10000000 if south else 0}],'
            'UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],'
            f'AUTHORITY["EPSG","{code}"]]'
        )
    try:
        import pyproj
    except ImportError:
        return 'undefined'
    return pyproj.CRS.from_epsg(code).to_wkt('WKT1_GDAL')


def _srs_rows(crs: str | None) -> tuple[int, list[tuple]]:
    """(srs_id of the map CRS, gpkg_spatial_ref_sys rows): the three the spec requires plus the map's."""
    rows = [
        ('Undefined cartesian SRS', -1, 'NONE', -1, 'undefined', 'undefined cartesian coordinate system'),
        ('Undefined geographic SRS', 0, 'NONE', 0, 'undefined', 'undefined geographic coordinate system'),
        ('WGS 84 geodetic', 4326, 'EPSG', 4326, _WGS84_GEOGCS, 'longitude/latitude on the WGS 84 ellipsoid'),
    ]
    code = epsg_code(crs)
    if code is None and not crs:
        return -1, rows
    if code == 4326:
        return 4326, rows
    if code is not None:
        rows.append((f'EPSG:{code}', code, 'EPSG', code, _epsg_wkt(code), str(crs)))
        return code, rows
    definition = crs if re.match(r'\s*(PROJCS|GEOGCS|PROJCRS|GEOGCRS)\[', crs) else 'undefined'
    rows.append(('map CRS', _CUSTOM_SRS_ID, 'NONE', _CUSTOM_SRS_ID, definition, crs))
    return _CUSTOM_SRS_ID, rows


# ----------------------------------------------------------------------------------- geometry blobs
def _encode_geometries(geoms: list, srs_id: int) -> list[bytes]:
    """GeoPackage binary blobs: little-endian header with an xy envelope ([minx, maxx, miny, maxy])."""
    arr = np.empty(len(geoms), dtype=object)
    arr[:] = geoms
    wkbs = shapely.to_wkb(arr, byte_order=1, flavor='iso', output_dimension=3)
    bounds = shapely.bounds(arr)
    empty = shapely.is_empty(arr)
    out = []
    for wkb, (minx, miny, maxx, maxy), is_empty in zip(wkbs, bounds, empty):
        if is_empty:  # flags: little endian, no envelope, empty-geometry bit
            out.append(struct.pack('<2sBBi', b'GP', 0, 0x11, srs_id) + wkb)
        else:  # flags: little endian, envelope indicator 1 (xy)
            out.append(struct.pack('<2sBBi4d', b'GP', 0, 0x03, srs_id, minx, maxx, miny, maxy) + wkb)
    return out


def _decode_geometries(blobs: list, where: str) -> np.ndarray:
    """Shapely geometries of GeoPackage blobs (any envelope kind, either byte order); NULL -> empty."""
    wkbs = []
    for i, blob in enumerate(blobs):
        if blob is None:
            wkbs.append(None)
            continue
        blob = bytes(blob)
        if len(blob) < 8 or blob[:2] != b'GP':
            raise DataError(f'{where}: row {i} is not a GeoPackage geometry blob (no "GP" magic)')
        flags = blob[3]
        if flags & 0x20:
            raise DataError(f'{where}: row {i} uses the ExtendedGeoPackageBinary format, which is not supported')
        envelope = _ENVELOPE_DOUBLES.get((flags >> 1) & 0x07)
        if envelope is None:
            raise DataError(f'{where}: row {i} has an invalid envelope indicator in its header')
        wkbs.append(blob[8 + 8 * envelope :])
    geoms = np.empty(len(wkbs), dtype=object)
    try:
        decoded = shapely.from_wkb(np.array(wkbs, dtype=object))
    except shapely.errors.GEOSException as exc:
        raise DataError(f'{where}: invalid WKB geometry: {exc}') from None
    geoms[:] = [g if g is not None else shapely.GeometryCollection() for g in decoded]
    return geoms


# ------------------------------------------------------------------------------------------- writer
def _python_type(values) -> type:
    for v in values:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        if isinstance(v, np.generic):
            v = v.item()
        for t in (bool, int, float, str, bytes):
            if isinstance(v, t):
                return t
        return str
    return str


def _sql_value(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    if v is None or isinstance(v, (int, float, str, bytes)):
        return v
    return str(v)


def _fid_int(fid: str, layer: str) -> int:
    try:
        return int(fid)
    except (TypeError, ValueError):
        raise DataError(f'map layer {layer}: feature id {fid!r} is not an integer (GeoPackage FIDs are)') from None


def _write_layer(con: sqlite3.Connection, name: str, features: list[Feature], srs_id: int) -> None:
    columns = dict(LAYER_COLUMNS.get(name, {}))
    for f in features:
        for key in f.properties:
            if key not in columns:
                columns[key] = _python_type(g.properties.get(key) for g in features)
    geoms = [f.geometry for f in features]
    geom_type = LAYER_GEOMETRY.get(name, 'GEOMETRY')
    if any(g.geom_type.upper() != geom_type for g in geoms if not g.is_empty):
        geom_type = 'GEOMETRY'
    has_z = any(shapely.has_z(g) for g in geoms)
    col_sql = ''.join(f', "{c}" {_SQL_TYPE.get(t, "TEXT")}' for c, t in columns.items())
    con.execute(
        f'CREATE TABLE "{name}" (fid INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, '
        f'"{GEOMETRY_COLUMN}" {geom_type}{col_sql})'
    )
    blobs = _encode_geometries(geoms, srs_id)
    placeholders = ', '.join('?' * (len(columns) + 2))
    con.executemany(
        f'INSERT INTO "{name}" VALUES ({placeholders})',
        [
            (_fid_int(f.fid, name), blob, *(_sql_value(f.properties.get(c)) for c in columns))
            for f, blob in zip(features, blobs)
        ],
    )
    nonempty = [g for g in geoms if not g.is_empty]
    bounds = shapely.total_bounds(np.array(nonempty, dtype=object)) if nonempty else [None] * 4
    con.execute(
        'INSERT INTO gpkg_contents (table_name, data_type, identifier, description, last_change, '
        'min_x, min_y, max_x, max_y, srs_id) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)',
        (name, 'features', name, '', LAST_CHANGE, *(None if b is None else float(b) for b in bounds), srs_id),
    )
    con.execute(
        'INSERT INTO gpkg_geometry_columns VALUES (?, ?, ?, ?, ?, ?)',
        (name, GEOMETRY_COLUMN, geom_type, srs_id, 2 if has_z else 0, 0),
    )


def _create_core_tables(con: sqlite3.Connection) -> None:
    con.execute(
        'CREATE TABLE gpkg_spatial_ref_sys (srs_name TEXT NOT NULL, srs_id INTEGER PRIMARY KEY, '
        'organization TEXT NOT NULL, organization_coordsys_id INTEGER NOT NULL, '
        'definition TEXT NOT NULL, description TEXT)'
    )
    con.execute(
        'CREATE TABLE gpkg_contents (table_name TEXT NOT NULL PRIMARY KEY, data_type TEXT NOT NULL, '
        "identifier TEXT UNIQUE, description TEXT DEFAULT '', last_change DATETIME NOT NULL "
        "DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ','now')), min_x DOUBLE, min_y DOUBLE, max_x DOUBLE, "
        'max_y DOUBLE, srs_id INTEGER, '
        'CONSTRAINT fk_gc_r_srs_id FOREIGN KEY (srs_id) REFERENCES gpkg_spatial_ref_sys(srs_id))'
    )
    con.execute(
        'CREATE TABLE gpkg_geometry_columns (table_name TEXT NOT NULL, column_name TEXT NOT NULL, '
        'geometry_type_name TEXT NOT NULL, srs_id INTEGER NOT NULL, z TINYINT NOT NULL, '
        'm TINYINT NOT NULL, CONSTRAINT pk_geom_cols PRIMARY KEY (table_name, column_name), '
        'CONSTRAINT fk_gc_tn FOREIGN KEY (table_name) REFERENCES gpkg_contents(table_name), '
        'CONSTRAINT fk_gc_srs FOREIGN KEY (srs_id) REFERENCES gpkg_spatial_ref_sys (srs_id))'
    )


def write_gpkg(map_data: MapData, path) -> Path:
    """Write ``map_data`` as a GeoPackage at ``path`` (temp file + rename; same map -> same bytes)."""
    path = Path(path)
    srs_id, srs_rows = _srs_rows(map_data.meta.get('projectedCoordSystem'))
    with atomic_path(path) as tmp, contextlib.closing(sqlite3.connect(tmp)) as con:
        # A map is written once and then only read: no journal is needed while writing (an interrupted
        # write leaves only the temp file), and rollback-journal mode keeps the result one self-contained
        # file that read-only readers (GDAL, ours) open without -wal/-shm files.
        con.execute('PRAGMA journal_mode=OFF')
        con.execute('PRAGMA synchronous=OFF')
        con.execute(f'PRAGMA application_id={GPKG_APPLICATION_ID}')
        con.execute(f'PRAGMA user_version={GPKG_USER_VERSION}')
        with con:
            _create_core_tables(con)
            con.executemany('INSERT INTO gpkg_spatial_ref_sys VALUES (?, ?, ?, ?, ?, ?)', srs_rows)
            for name, features in map_data.layers.items():
                _write_layer(con, name, features, srs_id)
            con.execute('CREATE TABLE meta (fid INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, key TEXT, value TEXT)')
            con.executemany(
                'INSERT INTO meta (key, value) VALUES (?, ?)', [(str(k), str(v)) for k, v in map_data.meta.items()]
            )
            con.execute(
                'INSERT INTO gpkg_contents (table_name, data_type, identifier, description, last_change)'
                ' VALUES (?, ?, ?, ?, ?)',
                ('meta', 'attributes', 'meta', '', LAST_CHANGE),
            )
    return path


def write_maps_root(maps_root, maps) -> list[Path]:
    """Write each map to ``maps_root/<location>/<version>/map.gpkg`` and merge them into the maps json."""
    root = Path(maps_root)
    root.mkdir(parents=True, exist_ok=True)
    written = [write_gpkg(m, root / m.name / m.version / 'map.gpkg') for m in maps]
    json_path = root / MAPS_JSON
    index: dict = {}
    if json_path.is_file():
        try:
            index = json.loads(json_path.read_text())
        except ValueError as exc:
            raise DataError(f'{json_path}: not valid JSON ({exc}); fix or remove it') from None
        if not isinstance(index, dict):
            raise DataError(f'{json_path}: expected an object {{location: {{"version": ...}}}}')
    for m in maps:
        entry = index.get(m.name) if isinstance(index.get(m.name), dict) else {}
        index[m.name] = {**entry, 'version': m.version}
    write_text_atomic(json_path, json.dumps(index, indent=2, sort_keys=True) + '\n')
    clear_map_cache()
    return written


# ------------------------------------------------------------------------------------------- reader
def _connect_ro(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f'{path.resolve().as_uri()}?mode=ro', uri=True)


def _reprojector(path: Path, layer: str, srs: tuple | None, target: str | None):
    """A function (N, 2) -> (N, 2) taking the layer's coordinates to the map CRS, or None when they match."""
    if srs is None or target is None:
        return None
    srs_id, org, org_code, definition = srs
    if srs_id in (-1, 0):
        return None
    source_code = int(org_code) if str(org).upper() == 'EPSG' else None
    target_code = epsg_code(target)
    if source_code is not None and source_code == target_code:
        return None
    if source_code is None and definition == target:
        return None
    try:
        import pyproj
    except ImportError:
        raise DataError(
            f'{path}: layer {layer} is stored in {org}:{org_code}, not in the map CRS {target} '
            '(meta projectedCoordSystem); reading it needs pyproj (pip install pyproj)'
        ) from None
    source = pyproj.CRS.from_epsg(source_code) if source_code is not None else pyproj.CRS.from_user_input(definition)
    transformer = pyproj.Transformer.from_crs(source, pyproj.CRS.from_user_input(target), always_xy=True)
    return lambda xy: np.column_stack(transformer.transform(xy[:, 0], xy[:, 1]))


def read_gpkg(path, layers=None) -> MapData:
    """Read a nuPlan-layout GeoPackage into a :class:`MapData` (name and version from its folder path).

    ``layers`` defaults to nuPlan's layers (LAYER_COLUMNS); each must exist with at least its columns.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f'{path}: map file not found')
    layers = list(LAYER_COLUMNS) if layers is None else list(layers)
    try:
        con = _connect_ro(path)
    except sqlite3.Error as exc:
        raise DataError(f'{path}: cannot open map file: {exc}') from None
    try:
        try:
            con.execute('SELECT table_name FROM gpkg_contents LIMIT 1').fetchall()
        except sqlite3.DatabaseError as exc:
            raise DataError(f'{path}: not a GeoPackage map file ({exc})') from None
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")}
        missing = [name for name in layers + ['meta'] if name not in tables]
        if missing:
            raise DataError(f'{path}: GeoPackage lacks layer(s) {", ".join(missing)}')
        meta = {str(k): str(v) for k, v in con.execute('SELECT key, value FROM meta')}
        target = meta.get('projectedCoordSystem')
        geom_cols = {
            r[0]: (r[1], r[2]) for r in con.execute('SELECT table_name, column_name, srs_id FROM gpkg_geometry_columns')
        }
        srs = {
            r[0]: r
            for r in con.execute(
                'SELECT srs_id, organization, organization_coordsys_id, definition FROM gpkg_spatial_ref_sys'
            )
        }
        out = {}
        for name in layers:
            if name not in geom_cols:
                raise DataError(f'{path}: layer {name} has no geometry column (gpkg_geometry_columns)')
            geom_col, srs_id = geom_cols[name]
            info = con.execute(f'PRAGMA table_info("{name}")').fetchall()
            names = [r[1] for r in info]
            lacking = [c for c in LAYER_COLUMNS.get(name, {}) if c not in names]
            if lacking:
                raise DataError(f'{path}: layer {name} lacks column(s) {", ".join(lacking)}')
            pk = [r[1] for r in info if r[5] == 1]
            fid_col = pk[0] if len(pk) == 1 else 'rowid'
            attrs = [c for c in names if c not in (fid_col, geom_col)]
            select = ', '.join(f'"{c}"' for c in [fid_col, geom_col] + attrs)
            rows = con.execute(f'SELECT {select} FROM "{name}" ORDER BY "{fid_col}"').fetchall()
            geoms = _decode_geometries([r[1] for r in rows], f'{path} layer {name}')
            transform = _reprojector(path, name, srs.get(srs_id), target)
            if transform is not None and len(geoms):
                geoms = shapely.transform(geoms, transform)
            out[name] = [Feature(str(r[0]), g, dict(zip(attrs, r[2:]))) for r, g in zip(rows, geoms)]
    except sqlite3.DatabaseError as exc:
        raise DataError(f'{path}: corrupt GeoPackage ({exc})') from None
    finally:
        con.close()
    return MapData(name=path.parent.parent.name, version=path.parent.name, layers=out, meta=meta)
