"""Iso-probability curves: the Monte Carlo builder, its defining properties and the cache."""

import dataclasses
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from wisar_coordinator import isoprob
from wisar_coordinator.curves import IsoCurves
from wisar_coordinator.isoprob import (build_curves, cache_key, curves_for_scenario,
                                       pool_size, time_grid)
from wisar_coordinator.motion import simulate_paths
from wisar_msgs_py.scenario import CurveSpec, MotionModel, TerrainSpec, load_scenario
from wisar_msgs_py.terrain import Terrain, generate_terrain

MODEL = MotionModel(speed_mean_mps=0.7, speed_std_mps=0.23, sigma_theta_rad=math.pi / 3,
                    d_max_m=100.0)
P = np.array([10.0, 25.0, 50.0, 75.0, 90.0])


def loop_walk_distances(model, n, t_end_s, rng):
    """Independent plain-Python Monte Carlo of eq. 1 on flat open ground: distances from the
    LKP at ``t_end_s`` of ``n`` targets, one at a time, one segment at a time."""
    out = np.empty(n)
    for i in range(n):
        v = -1.0
        while v <= 0.0:
            v = rng.normal(model.speed_mean_mps, model.speed_std_mps)
        x = y = 0.0
        h = rng.uniform(0.0, 2.0 * math.pi)
        left = t_end_s
        while True:
            d = rng.uniform(0.0, model.d_max_m)
            if d >= v * left:
                x += v * left * math.cos(h)
                y += v * left * math.sin(h)
                break
            x += d * math.cos(h)
            y += d * math.sin(h)
            left -= d / v
            h = math.atan2(y, x) + rng.normal(0.0, model.sigma_theta_rad)
        out[i] = math.hypot(x, y)
    return out


@pytest.fixture(scope='module')
def reference_1200():
    return np.percentile(loop_walk_distances(MODEL, 20000, 1200.0, np.random.default_rng(1)),
                         P)


def test_flat_curves_are_circles_of_the_reference_radii(reference_1200):
    """Default 20,000 samples: each curve's mean radius within 2 % of the loop Monte Carlo;
    200,000 samples: every bearing within 2 % (the per-bearing error is sampling noise)."""
    c = build_curves(MODEL, Terrain.flat(), t_max_s=1200.0,
                     spec=CurveSpec(samples=20000, dt_s=600.0), rng=np.random.default_rng(2))
    assert c.radius_m.shape == (3, 101, 360)
    assert_allclose(c.mean_radius(1200.0, P), reference_1200, rtol=0.02)
    c = build_curves(MODEL, None, t_max_s=1200.0, spec=CurveSpec(samples=200000, dt_s=600.0),
                     rng=np.random.default_rng(3))
    R = c.radius(c.bearings_rad[None, :], 1200.0, P[:, None])
    assert_allclose(R[1:], np.broadcast_to(reference_1200[1:, None], R[1:].shape), rtol=0.02)
    assert_allclose(R[0], reference_1200[0], rtol=0.03)
    # the curve length of a circle
    assert_allclose(c.length(1200.0, 50.0), 2 * math.pi * reference_1200[2], rtol=0.02)


def _terrain():
    spec = TerrainSpec(kind='generated', size_m=8000, resolution_m=20, obstacle_count=20,
                       obstacle_radius_m=150, tree_fraction=0.2)
    return generate_terrain(spec, np.random.default_rng(4))


def test_monotone_in_percentile_and_time_on_terrain():
    c = build_curves(MODEL, _terrain(), t_max_s=1800.0,
                     spec=CurveSpec(samples=4000, bearings=90, dt_s=300.0),
                     rng=np.random.default_rng(0))
    assert_allclose(c.times_s, np.arange(0.0, 1801.0, 300.0))
    assert np.all(np.diff(c.radius_m, axis=1) >= 0)
    assert np.all(np.diff(c.radius_m, axis=0) >= 0)
    assert_allclose(c.radius_m[0], 0.0)
    # continuous interpolation is monotone too, between grid points
    th = np.linspace(0, 2 * math.pi, 37)[:, None, None]
    r = c.radius(th, np.linspace(0, 1800, 23)[None, :, None], np.linspace(0, 100, 41))
    assert np.all(np.diff(r, axis=2) >= -1e-9) and np.all(np.diff(r, axis=1) >= -1e-9)


def test_0_and_100_percent_enclose_every_sample():
    """100 % is the outer edge of the sampled search area: every simulated target lies
    inside it at every grid time, at any bearing; 0 % is the LKP."""
    terr = _terrain()
    spec = CurveSpec(samples=3000, bearings=120, dt_s=600.0)
    c = build_curves(MODEL, terr, t_max_s=2400.0, spec=spec, rng=np.random.default_rng(5))
    pos = simulate_paths(MODEL, terr, 3000, c.times_s, np.random.default_rng(5))
    th = c.bearing_of(pos)
    r = np.hypot(pos[..., 0], pos[..., 1])
    t = np.broadcast_to(c.times_s, r.shape)
    assert np.all(r <= c.radius(th, t, 100.0) + 1e-6)
    assert_allclose(c.radius(th, t, 0.0), 0.0)
    inside = (r[:, -1] <= c.radius(th[:, -1], 2400.0, 50.0)).mean()
    assert 0.45 < inside < 0.55


def test_percentiles_pool_the_samples_nearest_in_bearing():
    """Step 1 of the builder, unsmoothed, against a plain computation: at each bearing the
    p-th percentile (numpy's default) of the K samples about it in bearing, K/2 on either
    side.  The samples reach far further east than west, so a window off its bearing by a
    few degrees would read other radii."""
    from wisar_coordinator.isoprob import radial_table
    rng = np.random.default_rng(12)
    n, K, nb = 20000, 1000, 72
    theta = rng.uniform(0.0, 2 * math.pi, n)
    r = 1000.0 * (1.0 + 0.6 * np.cos(theta)) * rng.uniform(0.5, 1.5, n)
    ps = np.array([10.0, 50.0, 90.0])
    got = radial_table(r, theta, ps, nb, K, smooth_bins=0.0)
    centres = 2 * math.pi * np.arange(nb) / nb
    expect = np.empty((ps.size, nb))
    for k, c in enumerate(centres):
        off = (theta - c + math.pi) % (2 * math.pi) - math.pi  # signed, in [-pi, pi)
        below = np.flatnonzero(off < 0)[np.argsort(-off[off < 0])][:K // 2]
        above = np.flatnonzero(off >= 0)[np.argsort(off[off >= 0])][:K - K // 2]
        expect[:, k] = np.percentile(r[np.concatenate([below, above])], ps)
    assert_allclose(got, expect, rtol=1e-12)


def test_trees_slow_the_curves_on_their_side():
    """Forest everywhere west of the LKP: the western curves are about the forest factor
    (0.8) of the eastern ones, since the targets keep drifting outward."""
    n = 400
    xs = -4000 + (np.arange(n) + 0.5) * 20.0
    trees = np.broadcast_to(xs[None, :] < -50.0, (n, n))
    terr = Terrain((-4000.0, -4000.0), 20.0, np.zeros((n, n)), trees, np.zeros((n, n), bool))
    c = build_curves(MODEL, terr, t_max_s=1800.0, spec=CurveSpec(samples=8000, dt_s=900.0),
                     rng=np.random.default_rng(6))
    east = c.radius(0.0, 1800.0, 50.0)
    west = c.radius(math.pi, 1800.0, 50.0)
    assert 0.75 < west / east < 0.87


def test_same_seed_same_curves():
    spec = CurveSpec(samples=2000, bearings=60, percentiles=21, dt_s=600.0)
    a = build_curves(MODEL, _terrain(), t_max_s=1800.0, spec=spec, rng=np.random.default_rng(8))
    b = build_curves(MODEL, _terrain(), t_max_s=1800.0, spec=spec, rng=np.random.default_rng(8))
    d = build_curves(MODEL, _terrain(), t_max_s=1800.0, spec=spec, rng=np.random.default_rng(9))
    assert_allclose(a.radius_m, b.radius_m, rtol=0, atol=0)
    assert not np.allclose(a.radius_m, d.radius_m)


def test_time_grid_and_pool():
    assert_allclose(time_grid(7200.0, 60.0), np.arange(0.0, 7201.0, 60.0))
    assert_allclose(time_grid(130.0, 60.0), [0.0, 60.0, 120.0, 130.0])
    assert pool_size(20000, 360) == 1000
    assert pool_size(1000, 360) == 100
    with pytest.raises(ValueError):
        time_grid(0.0, 60.0)


SMALL = """
name: small
seed: 5
time: {start_s: 600, end_s: 1800}
lkp: [100, -200]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0, d_max_m: 100}
terrain: {kind: flat, size_m: 8000, resolution_m: 40}
team: {uavs: {count: 1, speed_mps: 50, radius_m: 30}}
curves: {samples: 2000, bearings: 72, percentiles: 11, dt_s: 300}
"""


def test_scenario_curves_are_cached_and_keyed(tmp_path, monkeypatch):
    f = tmp_path / 'small.yaml'
    f.write_text(SMALL)
    sc = load_scenario(f)
    cache = tmp_path / 'cache'
    a = curves_for_scenario(sc, cache_dir=cache)
    files = list(cache.glob('curves-*.npz'))
    assert len(files) == 1
    assert_allclose(a.lkp, [100.0, -200.0])
    assert_allclose(a.times_s, np.arange(0.0, 1801.0, 300.0))
    assert_allclose(a.radius(0.0, 0.0, 50.0), 0.0)

    def boom(*args, **kw):
        raise AssertionError('rebuilt although cached')

    monkeypatch.setattr(isoprob, 'build_curves', boom)
    b = curves_for_scenario(sc, cache_dir=cache)
    assert_allclose(a.radius_m, b.radius_m, rtol=0, atol=0)
    # on flat ground the table does not depend on where the LKP is
    moved = load_scenario(f)
    moved = dataclasses.replace(moved, lkp=(-3000.0, 40.0))
    assert_allclose(curves_for_scenario(moved, cache_dir=cache).radius_m, a.radius_m)
    monkeypatch.undo()
    # a clue restarts the model at its place and time
    c = curves_for_scenario(sc, cache_dir=cache, lkp=(500.0, 500.0), t0_s=900.0)
    assert_allclose(c.lkp, [500.0, 500.0])
    assert_allclose(c.times_s, 900.0 + np.arange(0.0, 901.0, 300.0))
    assert_allclose(c.radius(0.0, 900.0, 90.0), 0.0)
    assert_allclose(c.mean_radius(1800.0, 50.0), a.mean_radius(900.0, 50.0), rtol=0.08)
    assert len(list(cache.glob('curves-*.npz'))) == 2

    # every input is in the key
    terr = Terrain.flat(8000, 40)
    base = dict(lkp=(0.0, 0.0), start_xy=(0.0, 0.0), t_max_s=1800.0, spec=sc.curves, seed=5)
    k0 = cache_key(sc.target.model, terr, **base)
    variants = [
        cache_key(MotionModel(speed_mean_mps=0.71), terr, **base),
        cache_key(sc.target.model, _terrain(), **base),
        cache_key(sc.target.model, terr, **{**base, 'seed': 6}),
        cache_key(sc.target.model, terr, **{**base, 't_max_s': 1790.0}),
        cache_key(sc.target.model, terr, **{**base, 'start_xy': (10.0, 0.0)}),
        cache_key(sc.target.model, terr, **{**base, 'spec': CurveSpec(samples=2001)}),
    ]
    assert len(set(variants + [k0])) == len(variants) + 1
    t2 = _terrain()
    t3 = _terrain()
    t3.trees[0, 0] = not t3.trees[0, 0]
    assert cache_key(sc.target.model, t2, **base) != cache_key(sc.target.model, t3, **base)
    # a corrupt cache file is rebuilt, not trusted
    files[0].write_bytes(b'not an npz')
    d = curves_for_scenario(sc, cache_dir=cache)
    assert_allclose(d.radius_m, a.radius_m)
    assert isinstance(IsoCurves.from_npz(files[0]), IsoCurves)


def test_cli_json_and_plot(tmp_path, capsys):
    from wisar_coordinator.isoprob_cli import main

    f = tmp_path / 'small.yaml'
    f.write_text(SMALL)
    png = tmp_path / 'curves.png'
    args = ['--scenario', str(f), '--times', '600', '1800', '--percentiles', '10', '50', '90',
            '--bearings', '8', '--json', '--cache-dir', str(tmp_path / 'cache'),
            '--plot', str(png)]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['times_s'] == [600.0, 1800.0] and out['percentiles'] == [10.0, 50.0, 90.0]
    assert_allclose(out['bearings_rad'], 2 * np.pi * np.arange(8) / 8)
    R = np.array(out['radius_m'])
    assert R.shape == (2, 3, 8)
    c = curves_for_scenario(load_scenario(f), cache_dir=tmp_path / 'cache')
    assert_allclose(R, c.radius(np.array(out['bearings_rad'])[None, None, :],
                                np.array([600.0, 1800.0])[:, None, None],
                                np.array([10.0, 50.0, 90.0])[None, :, None]), atol=1e-3)
    assert png.stat().st_size > 10000
    assert main(['--scenario', str(f), '--times', '99999']) == 2
    assert '--times' in capsys.readouterr().err
    assert main(['--scenario', str(f), '--percentiles', '120']) == 2
    assert main(['--scenario', str(f), '--cache-dir', str(tmp_path / 'cache')]) == 0
    assert 'mean r (m)' in capsys.readouterr().out


def _analytic():
    """r(theta, t, p) = t (1 + p / 100) (1 + 0.2 cos theta) on a coarse grid."""
    times = np.array([0.0, 100.0, 200.0])
    pct = np.array([0.0, 50.0, 100.0])
    nb = 36
    th = 2 * np.pi * np.arange(nb) / nb
    R = (times[:, None, None] * (1 + pct[None, :, None] / 100)
         * (1 + 0.2 * np.cos(th))[None, None, :])
    return IsoCurves(times, pct, th, R, lkp=(10.0, -5.0)), th


def test_curve_table_queries():
    c, th = _analytic()
    # exact at grid points, linear in t and p between them, periodic in bearing
    assert_allclose(c.radius(th[3], 100.0, 50.0), 150 * (1 + 0.2 * np.cos(th[3])))
    assert_allclose(c.radius(th[3], 150.0, 75.0), 150 * 1.75 * (1 + 0.2 * np.cos(th[3])))
    assert_allclose(c.radius(th[3] + 2 * np.pi, 100.0, 50.0), c.radius(th[3], 100.0, 50.0))
    mid = (th[35] + 2 * np.pi) / 2 + th[0] / 2
    assert_allclose(c.radius(mid, 200.0, 100.0),
                    0.5 * (c.radius(th[35], 200.0, 100.0) + c.radius(0.0, 200.0, 100.0)))
    assert_allclose(c.radius(0.0, 500.0, 100.0), c.radius(0.0, 200.0, 100.0))  # clamped
    xy = c.point(0.0, 200.0, 100.0)
    assert_allclose(xy, [10.0 + 400 * 1.2, -5.0])
    assert_allclose(c.bearing_of([[10.0, 0.0], [9.0, -5.0]]), [np.pi / 2, np.pi])
    # percentile_of inverts radius along p
    pts = c.point(np.array([0.3, 2.0, 4.0]), 150.0, np.array([10.0, 60.0, 95.0]))
    assert_allclose(c.percentile_of(pts, 150.0), [10.0, 60.0, 95.0], atol=1e-9)
    assert_allclose(c.percentile_of([[10.0, -5.0], [1e5, 0.0]], 150.0), [0.0, 100.0])
    # the length of a circle through the polygon of 36 chords
    circle = IsoCurves([0.0, 1.0], [0.0, 100.0], th, np.full((2, 2, 36), 100.0))
    assert_allclose(circle.length(0.5, 50.0), 36 * 2 * 100 * np.sin(np.pi / 36))
    assert_allclose(circle.mean_radius(0.5, [0.0, 100.0]), [100.0, 100.0])
    moved = c.with_origin((0.0, 0.0), 1000.0)
    assert_allclose(moved.radius(1.0, 1150.0, 50.0), c.radius(1.0, 150.0, 50.0))
    with pytest.raises(ValueError, match='radius_m'):
        IsoCurves([0.0], [0.0, 100.0], th, np.full((1, 2, 36), np.nan))


def test_curve_files(tmp_path):
    c, _ = _analytic()
    c.to_npz(tmp_path / 'c.npz')
    d = IsoCurves.from_npz(tmp_path / 'c.npz')
    assert_allclose(d.radius_m, c.radius_m)
    assert_allclose(d.lkp, c.lkp)
    assert_allclose(d.times_s, c.times_s)
