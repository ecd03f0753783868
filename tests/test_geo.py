"""Geo-referenced scenarios: the map projection against geodesics, the new scenario keys,
GeoTIFF elevation and land cover from projected and geographic CRSs, GeoJSON obstacles, one
clear line for each bad input, terrain that shapes the curves and the UGV paths, and the
shipped example's data reproduced by its script."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

import geo_fixtures as F

ROOT = Path(__file__).resolve().parents[1]


def _load(path):
    from wisar_msgs_py.scenario import load_scenario
    return load_scenario(path)


def _terrain(sc):
    from wisar_msgs_py.terrain import terrain_from_spec
    return terrain_from_spec(sc.terrain, sc.seed, centre_xy=sc.lkp)


# ------------------------------------------------------------------------------- projection
def test_map_frame_keeps_geodesic_distances_within_half_a_metre_over_20_km():
    """Random pairs in the 20 km square about the LKP: planar distances in the map frame
    against the ellipsoidal geodesic between the same points (pyproj's Geod, placed by
    geodesics too), and the round trip map -> lon/lat -> map."""
    from wisar_msgs_py.geo import GeoOrigin
    proj = GeoOrigin(F.LAT0, F.LON0).projection()
    rng = np.random.default_rng(7)
    xy = rng.uniform(-10000, 10000, size=(400, 2))
    lon, lat = proj.to_lonlat(xy[:, 0], xy[:, 1])
    # the projection's points are the geodesic ones (distance and azimuth from the LKP)
    glon, glat = F.lonlat_of(xy[:, 0], xy[:, 1])
    _, _, off = F.geod().inv(lon, lat, glon, glat)
    assert np.max(off) < 0.01
    a, b = xy[:200], xy[200:]
    planar = np.hypot(*(a - b).T)
    _, _, geodesic = F.geod().inv(lon[:200], lat[:200], lon[200:], lat[200:])
    assert np.max(np.abs(planar - geodesic)) < 0.5
    x2, y2 = proj.to_map(lon, lat)
    np.testing.assert_allclose(np.stack([x2, y2], 1), xy, atol=1e-6)
    # axes: +x is east, +y is north, origin at the LKP
    lon_n, lat_n = proj.to_lonlat(0.0, 1000.0)
    assert lon_n == pytest.approx(F.LON0, abs=1e-9) and lat_n > F.LAT0
    lon_e, lat_e = proj.to_lonlat(1000.0, 0.0)
    assert lon_e > F.LON0
    assert proj.to_map(F.LON0, F.LAT0)[0] == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------------------------- scenario keys
def test_geo_keys_parse(tmp_path):
    F.flat_dem(tmp_path)
    lon, lat = F.lonlat_of(300.0, -400.0)
    p = F.scenario(tmp_path, clues=[{'t_s': 900, 'position': {'lat': float(lat),
                                                              'lon': float(lon)}}],
                   team={'uavs': {'speed_mps': 20, 'radius_m': 30,
                                  'vehicles': [{}, {'altitude_m': 95}]},
                         'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5,
                                  'start': [10, 20]}})
    sc = _load(p)
    assert sc.geo.lat_deg == F.LAT0 and sc.geo.lon_deg == F.LON0
    assert sc.lkp == (0.0, 0.0)
    assert sc.clues[0].position == pytest.approx((300.0, -400.0), abs=0.01)
    assert [v.altitude_m for v in sc.team.uavs] == [60.0, 95.0]
    assert sc.team.ugvs[0].altitude_m is None and sc.team.ugvs[0].start == (10, 20)
    assert sc.lkp_utc.isoformat() == '2024-05-01T12:00:00+00:00'
    assert sc.terrain.kind == 'geotiff' and Path(sc.terrain.path) == tmp_path / 'dem.tif'


@pytest.mark.parametrize('over, expect', [
    ({'lkp': {'lat': 95, 'lon': 0}}, 'lkp.lat: must be at most 90'),
    ({'lkp': {'lat': 44, 'lon': 0, 'alt': 3}}, 'lkp.alt: unknown key'),
    ({'lkp': [0, 0]}, 'terrain.kind: geotiff needs lkp as {lat, lon}'),
    ({'terrain': {'kind': 'flat'}, 'lkp': [0, 0], 'trees': {'path': 'dem.tif'}},
     'trees: needs lkp as {lat, lon}'),
    ({'terrain': {'kind': 'geotiff', 'path': 'nothere.tif'}}, 'terrain.path: no such file'),
    ({'terrain': {'kind': 'geotiff', 'path': 'dem.tif', 'fill_nodata': 'yes'}},
     'terrain.fill_nodata: must be true or false'),
    ({'terrain': {'kind': 'geotiff', 'path': 'dem.tif', 'size_m': 100000,
                  'resolution_m': 10}},
     'terrain.resolution_m: 10 m over size_m 100000 m makes 10,000 x 10,000 cells'),
    ({'team': {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30, 'altitude_m': -5}}},
     'team.uavs.altitude_m: must be positive'),
    ({'team': {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30},
               'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5, 'altitude_m': 5}}},
     'team.ugvs.altitude_m: belongs under team.uavs'),
    ({'time': {'start_s': 600, 'end_s': 1200, 'lkp_utc': 'yesterday'}},
     'time.lkp_utc: must be an ISO 8601 time'),
])
def test_bad_geo_keys_are_refused_with_one_line(tmp_path, over, expect):
    from wisar_msgs_py.scenario import ScenarioError
    F.flat_dem(tmp_path)
    with pytest.raises(ScenarioError) as err:
        _load(F.scenario(tmp_path, **over))
    msg = str(err.value)
    assert expect in msg and '\n' not in msg and msg.startswith(str(tmp_path))


def test_latlon_position_needs_a_geo_lkp():
    from wisar_msgs_py.scenario import ScenarioError, parse_scenario
    doc = {'name': 'x', 'seed': 1, 'time': {'start_s': 10, 'end_s': 20},
           'target': {'speed_mean_mps': 1, 'speed_std_mps': 0, 'sigma_theta_rad': 1,
                      'd_max_m': 10, 'start': {'lat': 1, 'lon': 2}},
           'team': {'uavs': {'count': 1, 'speed_mps': 5, 'radius_m': 5}}}
    with pytest.raises(ScenarioError, match=r'target\.start: a \{lat, lon\} position needs'):
        parse_scenario(doc, 'x.yaml')


# ------------------------------------------------------------------------------- rasters
def _cell_lonlat(terrain):
    xs, ys = terrain.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    return F.lonlat_of(X, Y)


def test_dem_in_utm_is_resampled_onto_the_grid(tmp_path):
    """A tilted plane in UTM metres (30 m cells) read onto the 20 m grid: each cell's
    elevation is the plane's at the cell centre, located by geodesics and a separate
    lon/lat -> UTM transform."""
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: 800.0 + 0.05 * e - 0.02 * n)
    tr = _terrain(_load(F.scenario(tmp_path)))
    assert tr.shape == (200, 200)
    lon, lat = _cell_lonlat(tr)
    e, n = F.utm_of(lon, lat)
    e0, n0 = F.utm_of(F.LON0, F.LAT0)
    want = 800.0 + 0.05 * (np.asarray(e) - e0) - 0.02 * (np.asarray(n) - n0)
    np.testing.assert_allclose(tr.elevation_m, want, atol=0.05)
    assert not tr.trees.any() and not tr.obstacles.any()


def test_dem_in_lonlat_with_scale_is_read(tmp_path):
    """A geographic raster (EPSG:4326) of int16 decimetres with a 0.1 scale: metres on the
    grid, equal to the function of lon/lat at the cell centres."""
    import rasterio

    def z(lon, lat):
        return 5000.0 + 40000.0 * (lat - F.LAT0) + 20000.0 * (lon - F.LON0)  # decimetres
    F.lonlat_raster(tmp_path / 'dem.tif', z, dtype='int16')
    with rasterio.open(tmp_path / 'dem.tif', 'r+') as ds:
        ds.scales = (0.1,)
    tr = _terrain(_load(F.scenario(tmp_path)))
    lon, lat = _cell_lonlat(tr)
    np.testing.assert_allclose(tr.elevation_m, 0.1 * z(lon, lat), atol=0.07)  # 5 cm rounding


def test_land_cover_classes_give_tree_cover(tmp_path):
    """WorldCover-like classes in lon/lat: 10 (trees) west of the LKP, 30 east of it, and
    95 (mangroves, also trees when listed) in the far north-east."""
    F.flat_dem(tmp_path)

    def classes(lon, lat):
        c = np.where(lon < F.LON0, 10, 30)
        c = np.where((lon > F.LON0 + 0.015) & (lat > F.LAT0 + 0.01), 95, c)
        return c
    F.lonlat_raster(tmp_path / 'lc.tif', classes, dtype='uint8', nodata=0)
    tr = _terrain(_load(F.scenario(tmp_path, trees={'path': 'lc.tif'})))
    xs, ys = tr.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    lon, lat = F.lonlat_of(X, Y)
    want = classes(lon, lat) == 10
    edge = np.abs(lon - F.LON0) < 0.0006  # within a raster cell of the class border
    assert np.mean(tr.trees[~edge] == want[~edge]) > 0.999
    tr2 = _terrain(_load(F.scenario(tmp_path, trees={'path': 'lc.tif', 'values': [10, 95]})))
    ne = (lon > F.LON0 + 0.017) & (lat > F.LAT0 + 0.012)
    assert tr2.trees[ne].all() and not tr.trees[ne].any()


def test_obstacles_are_rasterised_and_markers_skipped(tmp_path):
    F.flat_dem(tmp_path)
    lake = {'type': 'Polygon', 'coordinates': [F.square_m(500, 500, 900, 800)]}
    lon, lat = F.lonlat_of(np.array([-1500.0, -1100.0]), np.array([-1000.0, -10.0]))
    cliff = {'type': 'LineString', 'coordinates': [[float(a), float(b)]
                                                   for a, b in zip(lon, lat)]}
    marker = {'type': 'Point', 'coordinates': [F.LON0, F.LAT0]}
    F.write_geojson(tmp_path / 'ob.geojson', [lake, cliff, marker])
    tr = _terrain(_load(F.scenario(tmp_path, obstacles={'path': 'ob.geojson'})))
    inside = np.array([[520, 520], [880, 780], [700, 650]], float)
    outside = np.array([[460, 650], [950, 650], [700, 850], [0, 0], [-1500, 200],
                        [-1300, -1000]], float)
    assert not tr.traversable(inside).any()
    assert tr.traversable(outside).all()
    # the line blocks every cell it crosses: no gap a UGV could slip through
    f = np.linspace(0.0, 0.99, 400)  # the end point lies on a cell corner
    along = np.stack([-1500.0 + 400.0 * f, -1000.0 + 990.0 * f], 1)
    assert not tr.traversable(along).any()
    # the polygon's cells (all touched: up to a cell more each side) and the line's
    line_cells = tr.obstacles[:, :tr.shape[1] // 2].sum()
    assert 990 / 20 <= line_cells <= 3 * 1070 / 20
    lake_m2 = tr.obstacles[:, tr.shape[1] // 2:].sum() * tr.resolution_m ** 2
    assert 400 * 300 <= lake_m2 <= 440 * 340


def _fails(tmp_path, capsys, expect, **over):
    from wisar_sim.export import main
    p = F.scenario(tmp_path, **over)
    rc = main(['--scenario', str(p), '--times', '900', '--out', str(tmp_path / 'out')])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert expect in err, err
    assert len(err.splitlines()) == 1, err
    return err


def test_raster_without_crs(tmp_path, capsys):
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: e * 0 + 10, crs=None)
    _fails(tmp_path, capsys, 'terrain.path: ')
    err = _fails(tmp_path, capsys, 'has no coordinate reference system')
    assert 'dem.tif' in err


def test_lkp_outside_the_raster(tmp_path, capsys):
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: e * 0 + 10, centre=(20000, 0))
    _fails(tmp_path, capsys, 'terrain.path: the LKP (44.27, -71.3) lies outside')


def test_window_past_the_raster_edge(tmp_path, capsys):
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: e * 0 + 10, centre=(0, 4000))
    _fails(tmp_path, capsys, 'terrain.path: the 4000 m window about the LKP reaches past '
                             'the south edge')


def test_land_cover_window_past_its_edge(tmp_path, capsys):
    F.flat_dem(tmp_path)
    F.lonlat_raster(tmp_path / 'lc.tif', lambda lon, lat: (lon * 0 + 10), half_deg=0.01,
                    dtype='uint8')
    _fails(tmp_path, capsys, 'trees.path: the 4000 m window', trees={'path': 'lc.tif'})


def test_unreadable_raster(tmp_path, capsys):
    (tmp_path / 'dem.tif').write_bytes(b'II*\x00 not really a tiff' * 10)
    _fails(tmp_path, capsys, 'terrain.path: cannot read')


def test_nodata_holes_are_refused_unless_filled(tmp_path, capsys):
    def z(e, n):
        out = 400.0 + 0.01 * e
        out[(np.abs(e - 500) < 100) & (np.abs(n + 300) < 100)] = -9999.0
        return out
    F.utm_raster(tmp_path / 'dem.tif', z, nodata=-9999.0)
    _fails(tmp_path, capsys, 'fall on nodata', )
    _fails(tmp_path, capsys, 'set terrain.fill_nodata: true')
    sc = _load(F.scenario(tmp_path, terrain={'kind': 'geotiff', 'path': 'dem.tif',
                                             'size_m': 4000, 'resolution_m': 20,
                                             'fill_nodata': True}))
    tr = _terrain(sc)
    hole = tr.elevation(np.array([500.0, -300.0]))
    assert 400.0 + 0.01 * 380 < hole < 400.0 + 0.01 * 620  # from a neighbour of the hole
    assert tr.elevation_m.min() > 300


def test_undeclared_nodata_value_is_refused(tmp_path, capsys):
    def z(e, n):
        out = 400.0 + 0 * e
        out[:10, :10] = -32768.0  # a void in the window's corner, not declared as nodata
        return out
    F.utm_raster(tmp_path / 'dem.tif', z, half_m=2100)
    _fails(tmp_path, capsys, 'an undeclared nodata value')


def test_bad_obstacle_files(tmp_path, capsys):
    F.flat_dem(tmp_path)
    ob = tmp_path / 'ob.geojson'
    ob.write_text('{"type": "FeatureCollection", "features": [')
    _fails(tmp_path, capsys, 'obstacles.path: ', obstacles={'path': 'ob.geojson'})
    swapped = [[F.LAT0, F.LON0], [F.LAT0 + 0.01, F.LON0], [F.LAT0, F.LON0 + 0.01],
               [F.LAT0, F.LON0]]
    F.write_geojson(ob, [{'type': 'Polygon', 'coordinates': [swapped]}])
    _fails(tmp_path, capsys, 'reaches the grid about the LKP (are the positions [lon, lat]?)',
           obstacles={'path': 'ob.geojson'})
    F.write_geojson(ob, [{'type': 'LineString', 'coordinates': [[-71.3, 44.2], [44.2, 95.0]]}])
    _fails(tmp_path, capsys, 'GeoJSON puts the longitude first', obstacles={'path': 'ob.geojson'})
    F.write_geojson(ob, [{'type': 'Polygon', 'coordinates': [F.square_m(-50, -50, 50, 50)]}])
    _fails(tmp_path, capsys, 'obstacles.path: an obstacle covers the LKP',
           obstacles={'path': 'ob.geojson'})
    F.write_geojson(ob, [{'type': 'Polygon',
                          'coordinates': [F.square_m(9000, 9000, 9500, 9500)]}])
    _fails(tmp_path, capsys, 'none of the 1 obstacles', obstacles={'path': 'ob.geojson'})


def test_a_bad_geo_scenario_exits_2_through_the_script(tmp_path):
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: e * 0 + 10, crs=None)
    p = F.scenario(tmp_path)
    r = subprocess.run([str(ROOT / 'scripts' / 'isoprob.sh'), '--scenario', str(p)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith('setup.sh')]
    assert len(lines) == 1 and 'terrain.path:' in lines[0] and 'no coordinate' in lines[0]


# ------------------------------------------------------------------------------- terrain matters
def _sector_mean(curves, t, p, centre_rad, half_rad=math.radians(30)):
    th = curves.bearings_rad
    d = np.abs((th - centre_rad + math.pi) % (2 * math.pi) - math.pi)
    return float(curves.radius(th[d <= half_rad], t, p).mean())


def test_curves_are_shorter_toward_a_steep_ridge(tmp_path):
    """A ridge rising 300 m over about 200 m, 600 m east of the LKP (in a UTM DEM): the
    lost person slows on its flank (Tobler), so the curves east of the LKP are clearly
    shorter than west of it; on the same DEM without the ridge they are not."""
    from wisar_coordinator.isoprob import curves_for_scenario
    F.utm_raster(tmp_path / 'dem.tif',
                 lambda e, n: 500.0 + 300.0 / (1.0 + np.exp(-(e - 600.0) / 50.0)))
    flat = tmp_path / 'flat'
    flat.mkdir()
    F.flat_dem(flat, z=500.0)
    curves_spec = {'samples': 3000, 'bearings': 72, 'percentiles': 11, 'dt_s': 60}
    out = {}
    for name, folder in (('ridge', tmp_path), ('flat', flat)):
        sc = _load(F.scenario(folder, curves=curves_spec,
                              time={'start_s': 1800, 'end_s': 2400}))
        c = curves_for_scenario(sc, cache_dir=False, terrain=_terrain(sc))
        out[name] = [(_sector_mean(c, 2400, p, 0.0), _sector_mean(c, 2400, p, math.pi))
                     for p in (50, 90)]
    for east, west in out['ridge']:
        assert east < 0.8 * west, out
    for east, west in out['flat']:
        assert abs(east - west) < 0.1 * west, out


def test_ugv_paths_detour_round_the_geojson_obstacles(tmp_path):
    """A wall across the UGV's 50 % curve, north of the LKP: the planned path never enters
    an obstacle cell (checked densely along every segment), and without the wall the same
    plan runs straight through where it stands."""
    from wisar_coordinator.context import MissionContext
    F.flat_dem(tmp_path)
    wall = {'type': 'Polygon', 'coordinates': [F.square_m(-60, 300, 60, 1600)]}
    F.write_geojson(tmp_path / 'wall.geojson', [wall])
    team = {'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5, 'curves_pct': [50],
                     'per_curve': [1]}}
    paths = {}
    for name, over in (('wall', {'obstacles': {'path': 'wall.geojson'}}), ('open', {})):
        sc = _load(F.scenario(tmp_path, name=name, team=team, **over))
        ctx = MissionContext.from_scenario(sc)
        plan = ctx.team_plan()
        assert plan.success, plan.message
        tr = plan.trajectories['ugv_1']
        dense = tr.resample(0.5)
        paths[name] = (ctx.terrain, dense)
    terrain, dense = paths['wall']
    assert terrain.has_obstacles
    assert terrain.traversable(dense.xy).all()
    open_xy = paths['open'][1].xy
    assert not terrain.traversable(open_xy).all(), 'precondition: the wall is in the way'


# ------------------------------------------------------------------------------- the example
def test_shipped_example_is_reproduced_by_its_script(tmp_path):
    import rasterio
    from wisar_msgs_py.geo_example import write_example
    data = ROOT / 'ros2_ws/src/wisar_msgs_py/wisar_msgs_py/data'
    made = write_example(tmp_path)
    for name, path in made.items():
        shipped = data / name
        assert shipped.stat().st_size < 200_000
        if name.endswith('.tif'):
            with rasterio.open(path) as a, rasterio.open(shipped) as b:
                assert a.crs == b.crs and a.transform == b.transform
                assert a.scales == b.scales and a.nodata == b.nodata
                np.testing.assert_array_equal(a.read(1), b.read(1))
        else:
            assert path.read_text() == shipped.read_text()
    sc = _load('geo_example')
    tr = _terrain(sc)
    assert sc.geo.lat_deg == 47.25 and tr.has_trees and tr.has_obstacles
    assert 600 < tr.elevation_m.min() < tr.elevation_m.max() < 1400


@pytest.mark.parametrize('tool', ['replay', 'compare', 'plan', 'isoprob'])
def test_every_tool_refuses_bad_cells_with_one_line(tmp_path, capsys, tool):
    """Nodata inside the window is found when the cells are read: each tool still refuses
    it with exit 2 and one line naming terrain.path."""
    from wisar_coordinator import isoprob_cli, plan_cli
    from wisar_sim import compare, replay

    def z(e, n):
        out = 400.0 + 0 * e
        out[(np.abs(e) < 200) & (np.abs(n - 900) < 200)] = -9999.0
        return out
    F.utm_raster(tmp_path / 'dem.tif', z, nodata=-9999.0)
    p = str(F.scenario(tmp_path))
    out = str(tmp_path / 'out')
    main, args = {'replay': (replay.main, ['--scenario', p, '--out', out]),
                  'compare': (compare.main, ['--scenario', p, '--out', out, '--targets', '10']),
                  'plan': (plan_cli.main, ['--scenario', p]),
                  'isoprob': (isoprob_cli.main, ['--scenario', p])}[tool]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'terrain.path: ' in err[0] and 'fall on nodata' in err[0], err
