"""The ``map`` frame on the earth, and geo-referenced terrain layers read onto its grid.

**The local projection.**  A geo-referenced scenario gives the LKP in WGS84 degrees
(``lkp: {lat, lon}``).  The ``map`` frame is then the plane of the *azimuthal equidistant*
projection centred on the LKP (PROJ ``+proj=aeqd`` on the WGS84 ellipsoid, through pyproj):
x east, y north, metres, origin at the LKP.  Distances and bearings from the LKP are exact
(the projection's defining property, and iso-probability curves are radii about the LKP);
other distances differ from the ellipsoidal geodesic by less than 1 cm within 10 km of the
LKP (``tests/test_geo.py`` checks this against pyproj's geodesic code), far inside the
0.5 m the field formats need.  Grid north is true north at the LKP and turns by about
0.1 degree 10 km east or west of it (meridian convergence), which no planner notices.

**Rasters onto the grid** (rasterio, GDAL's warper).  A GeoTIFF (or any raster GDAL reads,
a VRT mosaic included) in any CRS, geographic or projected, is cut to the window the grid
needs, then reprojected and resampled onto the grid's cells:

* elevation (band 1, metres, the band's scale and offset applied): bilinear resampling,
  whose kernel GDAL widens when the grid is coarser than the raster;
* land cover (band 1, classes): each raster cell is 1 when its class is one of
  ``trees.values`` and 0 otherwise (nodata counts as 0, open ground); the share of tree cells
  is averaged onto each grid cell, which is under trees when at least half of it is.

A window larger than :data:`MAX_WINDOW_PIXELS` raster cells (a metre-resolution DEM under a
20 km grid) is read decimated by GDAL first (averaged for elevation, by majority for land
cover), so memory stays bounded whatever the raster.

**Obstacles** are GeoJSON (RFC 7946: ``[lon, lat]`` in WGS84) Polygons, MultiPolygons,
LineStrings and MultiLineStrings (a cliff edge, a river, a fence).  Their vertices are
projected into the ``map`` frame and every grid cell they touch is impassable (rasterio's
``all_touched``: a thin line or a narrow polygon always blocks).  Points and MultiPoints
(markers a map tool exports beside the shapes) are skipped.

**Refused** with a :class:`~wisar_msgs_py.terrain.TerrainError` whose one line names the key:
an unreadable file; a raster without a CRS; an LKP outside a raster; a window that reaches
past a raster's edge; elevation nodata inside the window (unless ``terrain.fill_nodata``:
then each hole takes the elevation of the nearest valid cell); elevations outside
[:data:`ELEVATION_MIN_M`, :data:`ELEVATION_MAX_M`] (an undeclared nodata value such as
-32768); malformed GeoJSON; obstacles none of which reaches the grid; an obstacle covering
the LKP.

rasterio and pyproj are imported only when a geo-referenced scenario needs them.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wisar_msgs_py.terrain import Terrain, TerrainError

#: Elevations outside this range are refused as an undeclared nodata value (the Dead Sea
#: shore is at -430 m, Everest at 8849 m).
ELEVATION_MIN_M = -500.0
ELEVATION_MAX_M = 9000.0
#: Raster cells read at full resolution for one window; larger windows are read decimated.
MAX_WINDOW_PIXELS = 16_000_000
#: Geometry types that make obstacles, and those that are skipped.
OBSTACLE_TYPES = ('Polygon', 'MultiPolygon', 'LineString', 'MultiLineString')
SKIPPED_TYPES = ('Point', 'MultiPoint')


@dataclass(frozen=True)
class GeoOrigin:
    """The LKP on the earth (WGS84 degrees): the origin of the ``map`` frame."""

    lat_deg: float
    lon_deg: float

    def projection(self) -> 'LocalProjection':
        return _projection(float(self.lat_deg), float(self.lon_deg))


class LocalProjection:
    """WGS84 longitude/latitude <-> ``map``-frame metres (see the module docstring).

    Arrays broadcast; ``to_map(lon, lat) -> (x, y)``, ``to_lonlat(x, y) -> (lon, lat)``."""

    def __init__(self, lat_deg: float, lon_deg: float):
        import pyproj

        self.lat_deg = lat_deg
        self.lon_deg = lon_deg
        self.proj4 = (f'+proj=aeqd +lat_0={lat_deg!r} +lon_0={lon_deg!r} +x_0=0 +y_0=0 '
                      f'+datum=WGS84 +units=m +no_defs +type=crs')
        self.crs = pyproj.CRS.from_proj4(self.proj4)
        self._fwd = pyproj.Transformer.from_crs('EPSG:4326', self.crs, always_xy=True)
        self._inv = pyproj.Transformer.from_crs(self.crs, 'EPSG:4326', always_xy=True)

    def to_map(self, lon, lat):
        x, y = self._fwd.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(x, float), np.asarray(y, float)

    def to_lonlat(self, x, y):
        lon, lat = self._inv.transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(lon, float), np.asarray(lat, float)

    def transformer_to(self, crs_wkt: str):
        """A pyproj transformer from the ``map`` frame to another CRS (x/y order)."""
        import pyproj
        return pyproj.Transformer.from_crs(self.crs, pyproj.CRS.from_wkt(crs_wkt),
                                           always_xy=True)


@functools.lru_cache(maxsize=16)
def _projection(lat_deg: float, lon_deg: float) -> LocalProjection:
    return LocalProjection(lat_deg, lon_deg)


# ============================================================================ grid windows
@dataclass(frozen=True)
class Grid:
    """The map grid a layer is read onto: south-west corner, cell size, ``(ny, nx)``."""

    origin_xy: tuple[float, float]
    resolution_m: float
    shape: tuple[int, int]

    @classmethod
    def of(cls, terrain: Terrain) -> 'Grid':
        return cls(terrain.origin_xy, terrain.resolution_m, terrain.shape)

    @classmethod
    def square(cls, size_m: float, resolution_m: float) -> 'Grid':
        """The square grid centred on the LKP that ``terrain.size_m`` describes (the same
        cells as :meth:`Terrain.flat`); nothing is allocated."""
        origin, n = Terrain.square_grid(size_m, resolution_m)
        return cls(origin, float(resolution_m), (n, n))

    def north_up_transform(self):
        """The rasterio affine transform of the grid written north row first."""
        from affine import Affine
        ny, _ = self.shape
        x0, y0 = self.origin_xy
        r = self.resolution_m
        return Affine(r, 0.0, x0, 0.0, -r, y0 + ny * r)

    def border(self):
        """Points along the grid's outer edge (every cell corner), map frame, ``(x, y)``."""
        ny, nx = self.shape
        x0, y0 = self.origin_xy
        r = self.resolution_m
        xs = x0 + r * np.arange(nx + 1)
        ys = y0 + r * np.arange(ny + 1)
        x = np.concatenate([xs, xs, np.full(ny + 1, xs[0]), np.full(ny + 1, xs[-1])])
        y = np.concatenate([np.full(nx + 1, ys[0]), np.full(nx + 1, ys[-1]), ys, ys])
        return x, y


def _open(path, key: str):
    import rasterio
    from rasterio.errors import RasterioError

    p = Path(path)
    if not p.is_file():
        raise TerrainError(f'{key}: no such file: {p}')
    try:
        src = rasterio.open(p)
    except (RasterioError, OSError) as exc:
        why = ' '.join(str(exc).split()) or exc.__class__.__name__
        raise TerrainError(f'{key}: cannot read {p} as a raster ({why})') from None
    if src.crs is None:
        src.close()
        raise TerrainError(f'{key}: {p} has no coordinate reference system (CRS); assign '
                           f'one, for example with gdal_edit.py -a_srs EPSG:...')
    return src


def _edges(cols, rows, width, height) -> str:
    sides = [name for bad, name in ((rows.min() < 0, 'north'), (rows.max() > height, 'south'),
                                    (cols.min() < 0, 'west'), (cols.max() > width, 'east'))
             if bad]
    return ' and '.join(sides) or 'outer'


def _window(src, key: str, proj: LocalProjection, grid: Grid):
    """The raster window that covers ``grid`` (checked to lie inside the raster), as
    ``(window, out_shape)``; ``out_shape`` is decimated past :data:`MAX_WINDOW_PIXELS`."""
    from rasterio.windows import Window

    tr = proj.transformer_to(src.crs.to_wkt())
    inv = ~src.transform
    lx, ly = tr.transform(0.0, 0.0)
    c0, r0 = inv @ (float(lx), float(ly))
    if not (0 <= c0 < src.width and 0 <= r0 < src.height):
        raise TerrainError(f'{key}: the LKP ({proj.lat_deg:g}, {proj.lon_deg:g}) lies '
                           f'outside {src.name}')
    bx, by = grid.border()
    sx, sy = tr.transform(bx, by)
    sx = np.asarray(sx, float)
    sy = np.asarray(sy, float)
    a, b, c, d, e, f = inv.a, inv.b, inv.c, inv.d, inv.e, inv.f
    cols = a * sx + b * sy + c
    rows = d * sx + e * sy + f
    tol = 1e-6
    if not (np.all(np.isfinite(cols)) and np.all(np.isfinite(rows))):
        raise TerrainError(f'{key}: the window about the LKP cannot be placed in the CRS of '
                           f'{src.name}')
    if (cols.min() < -tol or rows.min() < -tol or cols.max() > src.width + tol
            or rows.max() > src.height + tol):
        size = grid.shape[1] * grid.resolution_m
        raise TerrainError(f'{key}: the {size:g} m window about the LKP reaches past the '
                           f'{_edges(cols, rows, src.width, src.height)} edge of {src.name}; '
                           f'use a smaller terrain.size_m or a larger raster')
    c_lo = max(0, int(math.floor(cols.min())) - 2)
    r_lo = max(0, int(math.floor(rows.min())) - 2)
    c_hi = min(src.width, int(math.ceil(cols.max())) + 2)
    r_hi = min(src.height, int(math.ceil(rows.max())) + 2)
    win = Window(c_lo, r_lo, c_hi - c_lo, r_hi - r_lo)
    h, w = r_hi - r_lo, c_hi - c_lo
    k = max(1, int(math.ceil(math.sqrt(h * w / MAX_WINDOW_PIXELS))))
    return win, (max(1, h // k), max(1, w // k))


def check_raster(path, key: str, origin: GeoOrigin, grid: Grid) -> None:
    """The cheap checks of a raster layer (readable, has a CRS, holds the LKP and the whole
    window), without reading its cells; raises :class:`TerrainError`."""
    with _open(path, key) as src:
        _window(src, key, origin.projection(), grid)


def _read(src, key, proj, grid, resampling):
    """``(array, transform)`` of the window covering ``grid``: a masked array (nodata and
    internal masks masked)."""
    from affine import Affine

    win, (h, w) = _window(src, key, proj, grid)
    arr = src.read(1, window=win, out_shape=(h, w), resampling=resampling, masked=True)
    t = src.window_transform(win) @ Affine.scale(win.width / w, win.height / h)
    return arr, t


def _warp(arr, src_transform, src_crs, proj, grid, resampling):
    """Reproject a float array (NaN: nodata) onto ``grid``; returns it south row first."""
    from rasterio.crs import CRS
    from rasterio.warp import reproject

    dst = np.full(grid.shape, np.nan, dtype=np.float64)
    reproject(source=np.ascontiguousarray(arr, dtype=np.float64), destination=dst,
              src_transform=src_transform, src_crs=src_crs, src_nodata=np.nan,
              dst_transform=grid.north_up_transform(), dst_crs=CRS.from_wkt(proj.crs.to_wkt()),
              dst_nodata=np.nan, resampling=resampling, tolerance=0.0)
    return dst[::-1].copy()


def elevation_on_grid(path, origin: GeoOrigin, grid: Grid, *, fill_nodata: bool = False,
                      key: str = 'terrain.path') -> np.ndarray:
    """Elevation (m) of the raster at ``path`` on ``grid``, shape ``(ny, nx)``, south row
    first (the :class:`Terrain` layout); see the module docstring for the rules."""
    from rasterio.enums import Resampling

    proj = origin.projection()
    with _open(path, key) as src:
        arr, t = _read(src, key, proj, grid, Resampling.average)
        scale = float(src.scales[0] or 1.0)
        offset = float(src.offsets[0] or 0.0)
        vals = arr.astype(np.float64).filled(np.nan) * scale + offset
        z = _warp(vals, t, src.crs, proj, grid, Resampling.bilinear)
        name = src.name
    holes = ~np.isfinite(z)
    if holes.any():
        n = int(holes.sum())
        if not fill_nodata or n == holes.size:
            iy, ix = np.argwhere(holes)[0]
            xs, ys = _centre(grid, iy, ix)
            raise TerrainError(
                f'{key}: {n} cells of the window ({100.0 * n / holes.size:.1f} %) fall on '
                f'nodata in {name}, the first at ({xs:.0f}, {ys:.0f}) m from the LKP'
                + ('' if fill_nodata else '; set terrain.fill_nodata: true to fill them '
                                          'from the nearest valid cells'))
        from scipy import ndimage
        idx = ndimage.distance_transform_edt(holes, return_distances=False,
                                             return_indices=True)
        z = z[idx[0], idx[1]]
    lo, hi = float(z.min()), float(z.max())
    if lo < ELEVATION_MIN_M or hi > ELEVATION_MAX_M:
        bad = lo if lo < ELEVATION_MIN_M else hi
        raise TerrainError(f'{key}: elevation {bad:g} m in {name} lies outside '
                           f'[{ELEVATION_MIN_M:g}, {ELEVATION_MAX_M:g}] m: an undeclared '
                           f'nodata value? (declare it, for example with gdal_edit.py '
                           f'-a_nodata)')
    return z


def tree_cover_on_grid(path, values, origin: GeoOrigin, grid: Grid,
                       key: str = 'trees.path') -> np.ndarray:
    """Tree cover (bool, ``(ny, nx)``, south row first) from the land-cover raster at
    ``path``: the cells whose class is in ``values`` (see the module docstring)."""
    from rasterio.enums import Resampling

    proj = origin.projection()
    with _open(path, key) as src:
        arr, t = _read(src, key, proj, grid, Resampling.mode)
        share = np.isin(arr.filled(0) if np.ma.is_masked(arr) else np.asarray(arr),
                        np.asarray(values))
        if np.ma.is_masked(arr):
            share &= ~np.ma.getmaskarray(arr)
        frac = _warp(share.astype(np.float64), t, src.crs, proj, grid, Resampling.average)
    return np.nan_to_num(frac, nan=0.0) >= 0.5


# ============================================================================ obstacles
def _position(v, where: str, key: str):
    if (not isinstance(v, (list, tuple)) or len(v) < 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                       and math.isfinite(c) for c in v)):
        raise TerrainError(f'{key}: {where}: a position must be [lon, lat], got {v!r}')
    lon, lat = float(v[0]), float(v[1])
    if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        raise TerrainError(f'{key}: {where}: [{lon:g}, {lat:g}] is not [lon, lat] in degrees '
                           f'(GeoJSON puts the longitude first)')
    return lon, lat


def _line(v, where, key, *, ring: bool):
    if not isinstance(v, list):
        raise TerrainError(f'{key}: {where}: must be a list of positions, got '
                           f'{type(v).__name__}')
    pts = [_position(p, f'{where}[{i}]', key) for i, p in enumerate(v)]
    need = 3 if ring else 2
    if len(set(pts)) < need:
        raise TerrainError(f'{key}: {where}: needs at least {need} distinct positions, '
                           f'got {len(set(pts))}')
    if ring and pts[0] != pts[-1]:
        pts.append(pts[0])
    return pts


def _geometry(g, where: str, key: str, out: list):
    """Append ``(type, parts)`` of an obstacle geometry (lon/lat tuples) to ``out``."""
    if g is None:
        return
    if not isinstance(g, dict) or not isinstance(g.get('type'), str):
        raise TerrainError(f'{key}: {where}: not a GeoJSON geometry')
    typ = g['type']
    if typ == 'GeometryCollection':
        for i, sub in enumerate(g.get('geometries') or []):
            _geometry(sub, f'{where}.geometries[{i}]', key, out)
        return
    if typ in SKIPPED_TYPES:
        return
    if typ not in OBSTACLE_TYPES:
        raise TerrainError(f'{key}: {where}: geometry type {typ!r} is not an obstacle '
                           f'(use {", ".join(OBSTACLE_TYPES)})')
    coords = g.get('coordinates')
    w = f'{where}.coordinates'
    if not isinstance(coords, list):
        raise TerrainError(f'{key}: {w}: missing or not a list')
    if typ == 'LineString':
        out.append(('LineString', [_line(coords, w, key, ring=False)]))
    elif typ == 'MultiLineString':
        out.extend(('LineString', [_line(c, f'{w}[{i}]', key, ring=False)])
                   for i, c in enumerate(coords))
    else:
        polys = [coords] if typ == 'Polygon' else coords
        for i, rings in enumerate(polys):
            wp = w if typ == 'Polygon' else f'{w}[{i}]'
            if not isinstance(rings, list) or not rings:
                raise TerrainError(f'{key}: {wp}: a polygon must be a list of rings')
            out.append(('Polygon', [_line(r, f'{wp}[{j}]', key, ring=True)
                                    for j, r in enumerate(rings)]))


def load_obstacles(path, key: str = 'obstacles.path') -> list:
    """The obstacle geometries of a GeoJSON file: a list of ``(type, parts)`` where
    ``type`` is ``Polygon`` (parts: outer ring, then holes) or ``LineString`` (one part),
    and each part is a list of ``(lon, lat)``."""
    p = Path(path)
    if not p.is_file():
        raise TerrainError(f'{key}: no such file: {p}')
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise TerrainError(f'{key}: cannot read {p} ({exc.__class__.__name__})') from None
    except json.JSONDecodeError as exc:
        raise TerrainError(f'{key}: {p} is not valid JSON (line {exc.lineno}: '
                           f'{exc.msg})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('type'), str):
        raise TerrainError(f'{key}: {p} is not a GeoJSON object')
    crs = doc.get('crs')
    if crs is not None:
        name = str(((crs or {}).get('properties') or {}).get('name', ''))
        if not any(s in name.upper() for s in ('CRS84', 'EPSG::4326', 'EPSG:4326')):
            raise TerrainError(f'{key}: {p} declares the CRS {name!r}; GeoJSON obstacles '
                               f'must be WGS84 longitude/latitude (RFC 7946)')
    out: list = []
    if doc['type'] == 'FeatureCollection':
        feats = doc.get('features')
        if not isinstance(feats, list):
            raise TerrainError(f'{key}: {p}: features: must be a list')
        for i, ft in enumerate(feats):
            if not isinstance(ft, dict) or ft.get('type') != 'Feature':
                raise TerrainError(f'{key}: {p}: features[{i}]: not a Feature')
            _geometry(ft.get('geometry'), f'features[{i}].geometry', key, out)
    elif doc['type'] == 'Feature':
        _geometry(doc.get('geometry'), 'geometry', key, out)
    else:
        _geometry(doc, doc['type'], key, out)
    if not out:
        raise TerrainError(f'{key}: {p} holds no obstacle (no {", ".join(OBSTACLE_TYPES)})')
    return out


def obstacles_on_grid(path, origin: GeoOrigin, grid: Grid,
                      key: str = 'obstacles.path') -> np.ndarray:
    """Obstacle cells (bool, ``(ny, nx)``, south row first): every cell an obstacle of the
    GeoJSON file at ``path`` touches."""
    from rasterio.features import rasterize

    geoms = load_obstacles(path, key)
    proj = origin.projection()
    shapes = []
    for typ, parts in geoms:
        xy = []
        for part in parts:
            lon, lat = np.asarray(part, float).T
            x, y = proj.to_map(lon, lat)
            xy.append(np.stack([x, y], axis=1).tolist())
        shapes.append(({'type': typ, 'coordinates': xy if typ == 'Polygon' else xy[0]}, 1))
    out = rasterize(shapes, out_shape=grid.shape, transform=grid.north_up_transform(), fill=0,
                    all_touched=True, dtype='uint8')[::-1].astype(bool)
    if not out.any():
        raise TerrainError(f'{key}: none of the {len(geoms)} obstacles of {path} reaches the '
                           f'grid about the LKP (are the positions [lon, lat]?)')
    return out


# ============================================================================ terrain
def _centre(grid: Grid, iy, ix):
    r = grid.resolution_m
    return grid.origin_xy[0] + (ix + 0.5) * r, grid.origin_xy[1] + (iy + 0.5) * r


def geotiff_terrain(spec) -> Terrain:
    """The terrain of a ``kind: geotiff`` spec: the DEM on the square grid about the LKP,
    open and passable (the ``trees`` and ``obstacles`` layers come from
    :func:`apply_layers`)."""
    grid = Grid.square(spec.size_m, spec.resolution_m)
    z = elevation_on_grid(spec.path, spec.geo, grid, fill_nodata=spec.fill_nodata)
    return Terrain(grid.origin_xy, grid.resolution_m, z, np.zeros(grid.shape, bool),
                   np.zeros(grid.shape, bool))


def check_layers(scenario) -> None:
    """Read a geo-referenced scenario's layers once, so that a tool which builds its
    terrain later (in worker processes) refuses bad cells up front with the same one-line
    :class:`TerrainError`; nothing for a scenario without a geographic origin."""
    if scenario.geo is not None:
        from wisar_msgs_py.terrain import terrain_from_spec
        terrain_from_spec(scenario.terrain, scenario.seed, centre_xy=scenario.lkp)


def apply_layers(terrain: Terrain, spec) -> Terrain:
    """``terrain`` with the spec's geo-referenced layers: tree cover from ``spec.trees``
    (replacing the terrain's own) and obstacles from ``spec.obstacles`` (added to its
    own).  Unchanged when the spec has neither."""
    if spec.trees is None and spec.obstacles is None:
        return terrain
    grid = Grid.of(terrain)
    trees = terrain.trees
    obstacles = terrain.obstacles
    if spec.trees is not None:
        trees = tree_cover_on_grid(spec.trees.path, spec.trees.values, spec.geo, grid)
    if spec.obstacles is not None:
        obstacles = obstacles | obstacles_on_grid(spec.obstacles.path, spec.geo, grid)
        out = Terrain(terrain.origin_xy, terrain.resolution_m, terrain.elevation_m, trees,
                      obstacles)
        if not bool(out.traversable(np.zeros(2))):
            raise TerrainError(f'obstacles.path: an obstacle covers the LKP '
                               f'({spec.geo.lat_deg:g}, {spec.geo.lon_deg:g})')
        return out
    return Terrain(terrain.origin_xy, terrain.resolution_m, terrain.elevation_m, trees,
                   obstacles)
