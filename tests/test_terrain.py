"""Terrain grid: queries against hand-computed values, the generator, and files."""

import math

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose
from scipy import ndimage

from wisar_msgs_py.scenario import TerrainSpec
from wisar_msgs_py.terrain import (FOREST_WALK_FACTOR, UGV_MIN_FACTOR, Terrain, TerrainError,
                                   generate_terrain, terrain_from_spec, tobler_factor,
                                   ugv_slope_factor)


def plane(a=0.1, b=-0.05, n=50, res=10.0):
    """z = a x + b y on an n x n grid with its south-west corner at (-250, -250)."""
    x0 = -n * res / 2
    xs = x0 + (np.arange(n) + 0.5) * res
    z = a * xs[None, :] + b * xs[:, None]
    trees = np.zeros((n, n), bool)
    trees[:, : n // 2] = True  # west half under trees
    obst = np.zeros((n, n), bool)
    obst[10, 40] = True  # the cell x in [150, 160), y in [-150, -140)
    return Terrain((x0, x0), res, z, trees, obst)


def test_tobler_by_hand():
    # Tobler (1993): W = 6 exp(-3.5 |s + 0.05|) km/h, divided by W(0) = 6 exp(-0.175)
    assert_allclose(tobler_factor(0.0), 1.0)
    assert_allclose(tobler_factor(-0.05), math.exp(0.175))  # the optimum, 5 % downhill
    assert_allclose(tobler_factor(0.1), math.exp(-3.5 * 0.15 + 0.175))
    assert_allclose(tobler_factor(-0.3), math.exp(-3.5 * 0.25 + 0.175))
    assert_allclose(6 * math.exp(-3.5 * 0.05) * tobler_factor(0.2), 6 * math.exp(-3.5 * 0.25))


def test_walk_speed_factor_by_hand():
    t = plane()
    for (x, y), h in [((100.0, 30.0), 0.0), ((100.0, 30.0), math.pi / 2),
                      ((120.0, -200.0), 2.0), ((-100.0, 50.0), 0.0), ((-100.0, 50.0), 4.0)]:
        s = 0.1 * math.cos(h) - 0.05 * math.sin(h)
        f = math.exp(-3.5 * abs(s + 0.05)) / math.exp(-3.5 * 0.05)
        if x < 0:
            f *= FOREST_WALK_FACTOR
        assert_allclose(t.walk_speed_factor([x, y], h), f, rtol=1e-12)
        assert_allclose(t.slope_along([x, y], h), s, rtol=1e-12)
    # vectorised: shape (..., 2) points, broadcast headings
    pts = np.array([[[100.0, 30.0], [-100.0, 50.0]]])
    assert t.walk_speed_factor(pts, np.array([0.0, 1.0])).shape == (1, 2)
    # outside the grid: flat and open
    assert_allclose(t.walk_speed_factor([1e5, 0.0], 0.3), 1.0)
    assert_allclose(t.gradient([[1e5, 0.0]]), [[0.0, 0.0]])


def test_ugv_speed_factor_by_hand():
    for s, f in [(0.0, 1.0), (0.1, math.exp(-0.4)), (-0.1, 1.0), (-0.15, 1.0),
                 (-0.3, math.exp(-2 * 0.15)), (2.0, UGV_MIN_FACTOR)]:
        assert_allclose(ugv_slope_factor(s), f, rtol=1e-12)
    s = np.linspace(0.01, 1.0, 50)
    assert np.all(ugv_slope_factor(s) < ugv_slope_factor(-s))  # uphill slower than downhill
    t = plane()
    # along +x the slope is 0.1 uphill, along -x 0.1 downhill
    assert_allclose(t.ugv_speed_factor([100.0, 30.0], 0.0), math.exp(-0.4), rtol=1e-12)
    assert_allclose(t.ugv_speed_factor([100.0, 30.0], math.pi), 1.0)
    assert t.ugv_speed_factor([155.0, -145.0], 0.0) == 0.0  # inside the obstacle


def test_ugv_speed_factors_are_the_factor_along_each_heading():
    t = plane()
    rng = np.random.default_rng(5)
    xy = rng.uniform(-300.0, 300.0, (40, 7, 2))  # some outside the grid
    xy[0, 0] = (155.0, -145.0)  # in the obstacle
    hs = [0.0, math.pi / 4, 2.0, -math.pi / 2, math.pi]
    many = t.ugv_speed_factors(xy, hs)
    assert len(many) == len(hs)
    for h, f in zip(hs, many):
        np.testing.assert_array_equal(f, t.ugv_speed_factor(xy, h))
    assert many[0][0, 0] == 0.0 and np.unique(np.round(many[0], 9)).size == 3  # 0, uphill, flat


def test_traversable_and_visible():
    t = plane()
    pts = np.array([[155.0, -145.0], [150.0, -150.0], [159.99, -140.01], [160.0, -145.0],
                    [-100.0, 0.0], [100.0, 0.0], [1e4, 1e4]])
    assert t.traversable(pts).tolist() == [False, False, False, True, True, True, True]
    assert t.visible_from_air(pts).tolist() == [True, True, True, True, False, True, True]
    iy, ix, inside = t.cell_index(pts)
    assert (iy[0], ix[0], inside[0]) == (10, 40, True) and not inside[-1]


def test_elevation_and_gradient():
    t = plane()
    xs, ys = t.cell_centres()
    assert_allclose(t.elevation(np.stack([xs[3:6], ys[7:10]], -1)),
                    0.1 * xs[3:6] - 0.05 * ys[7:10])
    assert_allclose(t.elevation([12.3, -45.6]), 0.1 * 12.3 - 0.05 * -45.6)  # bilinear
    assert_allclose(t.gradient([[12.3, -45.6]]), [[0.1, -0.05]])
    assert t.extent == (-250.0, 250.0, -250.0, 250.0)
    assert Terrain.flat(1000, 20).is_flat and not t.is_flat


def _spec(**kw):
    base = dict(kind='generated', size_m=8000, resolution_m=20, relief_m=150,
                relief_scale_m=1200, tree_fraction=0.2, tree_scale_m=250, obstacle_count=7,
                obstacle_radius_m=150)
    base.update(kw)
    return TerrainSpec(**base)


def test_generator_makes_fig_11_wilderness():
    spec = _spec()
    a = generate_terrain(spec, np.random.default_rng(3))
    b = generate_terrain(spec, np.random.default_rng(3))
    c = generate_terrain(spec, np.random.default_rng(4))
    for name in ('elevation_m', 'trees', 'obstacles'):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.elevation_m, c.elevation_m)
    assert a.shape == (400, 400) and a.extent == (-4000.0, 4000.0, -4000.0, 4000.0)
    # smooth relief spanning relief_m: slopes stay a few times relief / scale
    assert_allclose(np.ptp(a.elevation_m), 150.0)
    g = np.hypot(*np.gradient(a.elevation_m, 20.0))
    assert g.max() < 5 * 150 / 1200
    # stands of trees: about the asked share, in a few large clumps, not scattered cells
    assert 0.17 < a.trees.mean() < 0.21
    lab, k = ndimage.label(a.trees)
    assert k < 200 and np.bincount(lab.ravel())[1:].max() > 500
    # a few blob-shaped obstacles: at most obstacle_count clumps, each a sizeable blob
    lab, k = ndimage.label(a.obstacles)
    assert 1 <= k <= 7 * 2
    sizes = np.bincount(lab.ravel())[1:]
    assert sizes.max() * 400 > math.pi * (0.4 * 150) ** 2
    assert not np.any(a.trees & a.obstacles)
    # the LKP is in the open
    assert a.traversable([0.0, 0.0]) and a.visible_from_air([0.0, 0.0])
    near = np.stack(np.meshgrid(np.linspace(-400, 400, 41), np.linspace(-400, 400, 41)), -1)
    assert np.all(a.traversable(near))
    # centred on the LKP given
    d = generate_terrain(spec, np.random.default_rng(3), centre_xy=(1000.0, -500.0))
    assert d.extent == (-3000.0, 5000.0, -4500.0, 3500.0)
    assert d.traversable([1000.0, -500.0])


def test_terrain_from_spec_each_kind(tmp_path):
    flat = terrain_from_spec(TerrainSpec(kind='flat', size_m=2000, resolution_m=25), seed=1)
    assert flat.is_flat and flat.shape == (80, 80)
    g1 = terrain_from_spec(_spec(), seed=1)
    g2 = terrain_from_spec(_spec(), seed=2)
    g3 = terrain_from_spec(_spec(seed=9), seed=1)
    g4 = terrain_from_spec(_spec(seed=9), seed=2)
    assert not np.array_equal(g1.elevation_m, g2.elevation_m)
    assert np.array_equal(g3.elevation_m, g4.elevation_m)  # its own seed wins
    g1.save(tmp_path / 'g1')
    back = terrain_from_spec(TerrainSpec(kind='file', path=str(tmp_path / 'g1.npz')), seed=0)
    assert np.array_equal(back.obstacles, g1.obstacles)


def test_files_round_trip_and_errors(tmp_path):
    t = plane()
    p = t.save(tmp_path / 'land.npz')
    meta = yaml.safe_load((tmp_path / 'land.yaml').read_text())
    assert meta['frame_id'] == 'map' and meta['origin_xy'] == [-250.0, -250.0]
    assert meta['resolution_m'] == 10.0 and meta['shape'] == [50, 50]
    u = Terrain.load(p)
    for name in ('elevation_m', 'trees', 'obstacles'):
        assert np.array_equal(getattr(u, name), getattr(t, name))
    assert u.origin_xy == t.origin_xy and u.resolution_m == t.resolution_m
    assert_allclose(u.walk_speed_factor([100.0, 30.0], 0.0), t.walk_speed_factor([100.0, 30.0],
                                                                                   0.0))
    with pytest.raises(TerrainError, match='no such file'):
        Terrain.load(tmp_path / 'other.npz')
    meta['shape'] = [50, 49]
    (tmp_path / 'land.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(TerrainError, match='shape'):
        Terrain.load(p)
    meta['shape'] = [50, 50]
    meta['resolution_m'] = -1
    (tmp_path / 'land.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(TerrainError, match='resolution_m: must be a positive number'):
        Terrain.load(p)
    meta['resolution_m'] = 10.0
    (tmp_path / 'land.yaml').write_text(yaml.safe_dump(meta))
    p.write_bytes(b'garbage')
    with pytest.raises(TerrainError, match='not a terrain array file') as exc:
        Terrain.load(p)
    assert '\n' not in str(exc.value)
    with pytest.raises(TerrainError, match='NaN'):
        Terrain((0, 0), 1.0, np.full((3, 3), np.nan), np.zeros((3, 3), bool),
                np.zeros((3, 3), bool))
