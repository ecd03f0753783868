"""Small geo-referenced inputs the geo and export tests make for themselves: GeoTIFFs in a
projected (UTM) or a geographic CRS, GeoJSON obstacles and scenario files about an LKP.

Positions are placed with pyproj's geodesic code (``Geod.fwd`` from the LKP), not with the
project's map projection, so that the tests check that projection independently: a point
``(x, y)`` of an azimuthal equidistant plane centred on the LKP is the point at geodesic
distance ``hypot(x, y)`` and azimuth ``atan2(x, y)`` (clockwise from north) from it.
"""

from __future__ import annotations

import numpy as np
import yaml

LAT0 = 44.27
LON0 = -71.30
UTM = 'EPSG:32619'  # the LKP's UTM zone (19N)


def geod():
    import pyproj
    return pyproj.Geod(ellps='WGS84')


def lonlat_of(x, y, lat0=LAT0, lon0=LON0):
    """Longitude/latitude of map-frame points, by geodesics from the LKP."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    az = np.degrees(np.arctan2(x, y))
    d = np.hypot(x, y)
    lon, lat, _ = geod().fwd(np.full(d.shape, lon0), np.full(d.shape, lat0), az, d)
    return np.asarray(lon), np.asarray(lat)


def map_of(lon, lat, lat0=LAT0, lon0=LON0):
    """Map-frame points of longitudes/latitudes, by geodesics from the LKP."""
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    az, _, d = geod().inv(np.full(lon.shape, lon0), np.full(lat.shape, lat0), lon, lat)
    a = np.radians(az)
    return d * np.sin(a), d * np.cos(a)


def utm_of(lon, lat):
    import pyproj
    t = pyproj.Transformer.from_crs('EPSG:4326', UTM, always_xy=True)
    return t.transform(lon, lat)


def write_raster(path, array, transform, crs, nodata=None, dtype=None):
    import rasterio
    a = np.asarray(array)
    dtype = dtype or a.dtype
    kw = dict(driver='GTiff', width=a.shape[1], height=a.shape[0], count=1, dtype=dtype,
              transform=transform)
    if crs is not None:
        kw['crs'] = crs
    if nodata is not None:
        kw['nodata'] = nodata
    if np.issubdtype(np.dtype(dtype), np.integer):
        a = np.round(a)
    with rasterio.open(path, 'w', **kw) as dst:
        dst.write(a.astype(dtype), 1)
    return path


def utm_raster(path, z_of_en, *, half_m=5000.0, cell_m=30.0, centre=None, nodata=None,
               crs=UTM, dtype='float32'):
    """A raster in UTM of ``z_of_en(E - E0, N - N0)`` (metres from the LKP's UTM point),
    ``2 half_m`` square about ``centre`` (``(dE, dN)`` from the LKP; default the LKP)."""
    from affine import Affine
    e0, n0 = utm_of(LON0, LAT0)
    ce, cn = (0.0, 0.0) if centre is None else centre
    n = int(round(2 * half_m / cell_m))
    west = e0 + ce - half_m
    north = n0 + cn + half_m
    E = west + (np.arange(n) + 0.5) * cell_m - e0
    N = north - (np.arange(n) + 0.5) * cell_m - n0
    EE, NN = np.meshgrid(E, N)
    z = z_of_en(EE, NN)
    return write_raster(path, z, Affine(cell_m, 0, west, 0, -cell_m, north), crs,
                        nodata=nodata, dtype=dtype)


def lonlat_raster(path, v_of_lonlat, *, half_deg=0.06, cell_deg=0.0003, nodata=None,
                  dtype='float32'):
    """A raster in EPSG:4326 of ``v_of_lonlat(lon, lat)`` about the LKP."""
    from affine import Affine
    n = int(round(2 * half_deg / cell_deg))
    west = LON0 - half_deg
    north = LAT0 + half_deg
    lon = west + (np.arange(n) + 0.5) * cell_deg
    lat = north - (np.arange(n) + 0.5) * cell_deg
    LON, LAT = np.meshgrid(lon, lat)
    return write_raster(path, v_of_lonlat(LON, LAT),
                        Affine(cell_deg, 0, west, 0, -cell_deg, north), 'EPSG:4326',
                        nodata=nodata, dtype=dtype)


def square_m(x0, y0, x1, y1, n=8):
    """A closed [lon, lat] ring of the map-frame rectangle, ``n`` points a side."""
    t = np.linspace(0, 1, n, endpoint=False)
    xs = np.concatenate([x0 + (x1 - x0) * t, np.full(n, x1), x1 - (x1 - x0) * t,
                         np.full(n, x0)])
    ys = np.concatenate([np.full(n, y0), y0 + (y1 - y0) * t, np.full(n, y1),
                         y1 - (y1 - y0) * t])
    lon, lat = lonlat_of(xs, ys)
    ring = [[float(a), float(b)] for a, b in zip(lon, lat)]
    return ring + ring[:1]


def write_geojson(path, geometries):
    import json
    doc = {'type': 'FeatureCollection',
           'features': [{'type': 'Feature', 'properties': {}, 'geometry': g}
                        for g in geometries]}
    path.write_text(json.dumps(doc))
    return path


def scenario(tmp_path, name='geo_test', **over):
    """Write a small geo-referenced scenario (a flat-ish DEM must exist as ``dem.tif`` in
    ``tmp_path`` unless ``terrain`` is overridden) and return its path."""
    doc = {
        'name': name, 'seed': 5,
        'time': {'start_s': 600, 'end_s': 1200, 'step_s': 2.0,
                 'lkp_utc': '2024-05-01T12:00:00Z'},
        'lkp': {'lat': LAT0, 'lon': LON0},
        'target': {'speed_mean_mps': 0.7, 'speed_std_mps': 0.2, 'sigma_theta_rad': 1.047,
                   'd_max_m': 100, 'true_count': 1, 'false_count': 0},
        'terrain': {'kind': 'geotiff', 'path': 'dem.tif', 'size_m': 4000,
                    'resolution_m': 20},
        'team': {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30},
                 'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5, 'curves_pct': [50],
                          'per_curve': [1]}},
        'curves': {'samples': 1000, 'bearings': 72, 'percentiles': 11, 'dt_s': 60},
    }
    for k, v in over.items():
        if v is None:
            doc.pop(k, None)
        else:
            doc[k] = v
    p = tmp_path / f'{name}.yaml'
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def flat_dem(tmp_path, z=300.0, **kw):
    return utm_raster(tmp_path / 'dem.tif', lambda e, n: np.full(e.shape, z), **kw)
