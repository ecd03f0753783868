"""The data of the shipped geo-referenced example scenario (``geo_example``), made here.

    python -m wisar_msgs_py.geo_example --out DIR

writes the three files ``data/geo_example.yaml`` reads, seeded so that every run writes the
same cells:

* ``geo_example_dem.tif``: a 16 km square elevation raster in UTM zone 10N (EPSG:32610),
  50 m cells, int16 decimetres with the GeoTIFF scale 0.1 (so metres once read), deflate
  compressed.  The relief is synthetic (smooth random hills 600-1000 m, and a steep ridge
  that rises 350 m north-east of the LKP): it is *not* the real ground at that place;
* ``geo_example_landcover.tif``: ESA WorldCover classes (10 tree cover, 30 grassland, 80
  permanent water) on a WGS84 longitude/latitude grid (EPSG:4326) of 0.0005 degree cells,
  as WorldCover tiles are, so that the two rasters show reprojection from both a projected
  and a geographic CRS;
* ``geo_example_obstacles.geojson``: a lake (a Polygon, also water in the land cover), a
  cliff line (a LineString) and the LKP as a Point marker (which obstacle reading skips).

The LKP is at 47.25 N, 121.4 W (in the Cascade foothills of Washington).  Only the
placement is real; replace the three files by your own to search a real area (docs/geo.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

LKP_LAT = 47.25
LKP_LON = -121.4
SEED = 20240714
DEM_NAME = 'geo_example_dem.tif'
LANDCOVER_NAME = 'geo_example_landcover.tif'
OBSTACLES_NAME = 'geo_example_obstacles.geojson'
DEM_CRS = 'EPSG:32610'
DEM_CELL_M = 50.0
DEM_SIZE_M = 16000.0
LANDCOVER_CELL_DEG = 0.0005
#: (lon, lat) offsets of the lake's outline from the LKP, metres east/north.
LAKE_M = [(1500, -2600), (2300, -2300), (2600, -1700), (2100, -1300), (1300, -1500),
          (1100, -2100)]
CLIFF_M = [(-3200, 600), (-2600, 1400), (-1900, 1900), (-1100, 2300)]


def _smooth(rng, shape, sigma_px):
    from scipy import ndimage
    f = ndimage.gaussian_filter(rng.standard_normal(shape), sigma_px, mode='reflect')
    return (f - f.min()) / max(np.ptp(f), 1e-12)


def dem_array(e, n, rng):
    """Elevation (m) at UTM points ``(e, n)`` relative to the LKP's, shape of ``e``."""
    hills = 600.0 + 400.0 * _smooth(rng, e.shape, 1500.0 / DEM_CELL_M)
    # A ridge along a NW-SE line 2.5 km north-east of the LKP: 350 m high, 300 m wide flanks.
    u = (e + n) / math.sqrt(2.0) - 2500.0
    ridge = 350.0 / (1.0 + np.exp(-u / 150.0))
    return hills + ridge


def _offsets_lonlat(points_m):
    from wisar_msgs_py.geo import GeoOrigin
    proj = GeoOrigin(LKP_LAT, LKP_LON).projection()
    x, y = np.asarray(points_m, float).T
    lon, lat = proj.to_lonlat(x, y)
    return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lon, lat)]


def write_example(out_dir) -> dict:
    """Write the three files into ``out_dir``; returns ``{name: path}``."""
    import pyproj
    import rasterio
    from affine import Affine
    from rasterio.features import rasterize

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)

    # --- DEM in UTM 10N, rows from the north
    to_utm = pyproj.Transformer.from_crs('EPSG:4326', DEM_CRS, always_xy=True)
    e0, n0 = to_utm.transform(LKP_LON, LKP_LAT)
    e0 = round(e0 / DEM_CELL_M) * DEM_CELL_M
    n0 = round(n0 / DEM_CELL_M) * DEM_CELL_M
    npx = int(round(DEM_SIZE_M / DEM_CELL_M))
    half = npx * DEM_CELL_M / 2.0
    west, north = e0 - half, n0 + half
    ce = west + (np.arange(npx) + 0.5) * DEM_CELL_M
    cn = north - (np.arange(npx) + 0.5) * DEM_CELL_M
    E, N = np.meshgrid(ce - e0, cn - n0)
    z = dem_array(E, N, rng)
    dem_t = Affine(DEM_CELL_M, 0.0, west, 0.0, -DEM_CELL_M, north)
    paths = {}
    p = out / DEM_NAME
    with rasterio.open(p, 'w', driver='GTiff', width=npx, height=npx, count=1, dtype='int16',
                       crs=DEM_CRS, transform=dem_t, nodata=-32768, compress='deflate',
                       predictor=2) as dst:
        dst.write(np.round(z * 10.0).astype(np.int16), 1)
        dst.scales = (0.1,)
        dst.offsets = (0.0,)
    paths[DEM_NAME] = p

    # --- land cover on a lon/lat grid covering the DEM
    to_ll = pyproj.Transformer.from_crs(DEM_CRS, 'EPSG:4326', always_xy=True)
    lon_c, lat_c = to_ll.transform([west, west + 2 * half, west, west + 2 * half],
                                   [north, north, north - 2 * half, north - 2 * half])
    c = LANDCOVER_CELL_DEG
    lon0 = math.floor(min(lon_c) / c) * c
    lat1 = math.ceil(max(lat_c) / c) * c
    nx = int(math.ceil((max(lon_c) - lon0) / c))
    ny = int(math.ceil((lat1 - min(lat_c)) / c))
    lc_t = Affine(c, 0.0, lon0, 0.0, -c, lat1)
    stands = _smooth(rng, (ny, nx), 4.0)
    classes = np.where(stands > np.quantile(stands, 0.7), 10, 30).astype(np.uint8)
    lake = {'type': 'Polygon', 'coordinates': [_offsets_lonlat(LAKE_M + LAKE_M[:1])]}
    water = rasterize([(lake, 1)], out_shape=(ny, nx), transform=lc_t, fill=0,
                      dtype='uint8').astype(bool)
    classes[water] = 80
    # the LKP stands in a clearing
    lon_g = lon0 + (np.arange(nx) + 0.5) * c
    lat_g = lat1 - (np.arange(ny) + 0.5) * c
    LON, LAT = np.meshgrid(lon_g, lat_g)
    near = np.hypot((LON - LKP_LON) * 111320.0 * math.cos(math.radians(LKP_LAT)),
                    (LAT - LKP_LAT) * 110540.0) < 200.0
    classes[near] = 30
    p = out / LANDCOVER_NAME
    with rasterio.open(p, 'w', driver='GTiff', width=nx, height=ny, count=1, dtype='uint8',
                       crs='EPSG:4326', transform=lc_t, nodata=0, compress='deflate') as dst:
        dst.write(classes, 1)
    paths[LANDCOVER_NAME] = p

    # --- obstacles
    doc = {'type': 'FeatureCollection', 'features': [
        {'type': 'Feature', 'properties': {'title': 'lake'}, 'geometry': lake},
        {'type': 'Feature', 'properties': {'title': 'cliff'},
         'geometry': {'type': 'LineString', 'coordinates': _offsets_lonlat(CLIFF_M)}},
        {'type': 'Feature', 'properties': {'title': 'LKP', 'marker-symbol': 'cross'},
         'geometry': {'type': 'Point', 'coordinates': [LKP_LON, LKP_LAT]}},
    ]}
    p = out / OBSTACLES_NAME
    p.write_text(json.dumps(doc, indent=1) + '\n')
    paths[OBSTACLES_NAME] = p
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m wisar_msgs_py.geo_example',
                                 description='Write the geo_example scenario\'s data files.')
    ap.add_argument('--out', required=True, metavar='DIR', help='folder to write them into')
    args = ap.parse_args(argv)
    for name, p in write_example(args.out).items():
        print(f'{p} ({p.stat().st_size / 1024:.0f} KiB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
