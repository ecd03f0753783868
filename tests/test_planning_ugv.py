"""UGV planning: eq. 16, the eq. 18 curve ride, obstacle detours on the grid."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planning_fixtures import analytic_curves, tilted_plane
from wisar_coordinator.planning.gridpath import GridPlanner
from wisar_coordinator.planning.ugv import (UgvCurveOptions, balance_counts, curve_slots,
                                            mid_quantiles, plan_ugv_curve, plan_ugv_curves,
                                            ugvs_per_curve)
from wisar_msgs_py.terrain import Terrain, ugv_slope_factor


@pytest.fixture(scope='module')
def circles():
    return analytic_curves(ellipticity=0.2)


def _deviation(curves, traj, p, t0):
    tr = traj.resample(1.0, t0, traj.t_end)
    th = curves.bearing_of(tr.xy)
    r = np.hypot(*(tr.xy - curves.lkp).T)
    rc = curves.radius(th, tr.t, p)
    return tr, np.abs(r - rc), rc


def test_ugvs_per_curve_is_eq16():
    rng = np.random.default_rng(3)
    for _ in range(100):
        n_g = int(rng.integers(1, 30))
        lengths = rng.uniform(100, 20000, int(rng.integers(1, 8)))
        expect = [math.floor(n_g * l / lengths.sum() + 0.5) for l in lengths]
        assert_array_equal(ugvs_per_curve(n_g, lengths), expect)
        bal = balance_counts(n_g, lengths)
        assert bal.sum() == n_g and np.all(bal >= 0)
        assert np.all(np.abs(bal - np.asarray(expect)) <= 1)
    # The paper's example: lengths in proportion 1:2:2:2:3 give 1, 2, 2, 2, 3 of 10 UGVs.
    assert_array_equal(ugvs_per_curve(10, [1, 2, 2, 2, 3]), [1, 2, 2, 2, 3])
    assert_allclose(mid_quantiles(5), [10, 30, 50, 70, 90])
    slots = curve_slots([10, 50], [1, 3])
    assert [s[0] for s in slots] == [10, 50, 50, 50]
    b = np.sort([s[1] for s in slots[1:]])
    assert_allclose(np.diff(b), 2 * np.pi / 3)


def test_unobstructed_ugv_stays_on_its_curve(circles):
    flat = Terrain.flat(16000, 20)
    o = UgvCurveOptions(speed_mps=5, radius_m=5, curve_pct=50, t_end_s=7200)
    res = plan_ugv_curve(circles, flat, (0.0, 0.0), 3600.0, o)
    assert res.success, res.message
    tr, dev, rc = _deviation(circles, res.trajectory, 50, res.t_join_s)
    assert np.all(dev <= np.maximum(5.0, 0.01 * rc))
    # It moves at its full speed, counter-clockwise, and ends at t_end.
    full = res.trajectory
    speed = np.hypot(*np.diff(full.xy, axis=0).T) / np.diff(full.t)
    assert_allclose(speed, 5.0, rtol=1e-6)
    th = np.unwrap(circles.bearing_of(full.xy[1:]))
    assert np.all(np.diff(th) > 0)
    assert full.t_end == 7200.0
    # Approach: a straight leg at full speed to the soonest point of the curve.
    assert abs(float(circles.percentile_of(np.asarray(res.join_xy), res.t_join_s)) - 50) < 0.1


def test_eq18_arrives_just_in_time(circles):
    flat = Terrain.flat(16000, 20)
    o = UgvCurveOptions(speed_mps=8, radius_m=5, curve_pct=30, t_end_s=5000, step_s=10.0,
                        join_bearing_rad=1.0)
    res = plan_ugv_curve(circles, flat, (0.0, 0.0), 4000.0, o)
    tr = res.trajectory
    k = np.flatnonzero(res.on_curve)
    pct = circles.percentile_of(tr.xy[k], tr.t[k])
    assert_allclose(pct, 30.0, atol=1e-3)
    assert abs(float(circles.bearing_of(np.asarray(res.join_xy))) - 1.0) < 1e-6
    steps = np.diff(tr.t[k])
    assert_allclose(steps[:-1], 10.0)


def _obstacle_on_the_ride(circles):
    """Flat ground with a 150 m obstacle where the 50 % ride from the LKP at 3600 s is at
    5000 s: ``(terrain, options, obstacle centre)``."""
    base = Terrain.flat(12000, 20)
    o = UgvCurveOptions(speed_mps=5, radius_m=5, curve_pct=50, t_end_s=7200,
                        join_bearing_rad=0.0)
    clear = plan_ugv_curve(circles, base, (0.0, 0.0), 3600.0, o)
    c = clear.trajectory.position_at(5000.0)
    xs, ys = base.cell_centres()
    obs = np.hypot(xs[None, :] - c[0], ys[:, None] - c[1]) < 150
    ter = Terrain(base.origin_xy, 20, np.zeros(obs.shape), np.zeros(obs.shape, bool), obs)
    return ter, o, c


def test_detour_round_an_obstacle(circles):
    ter, o, c = _obstacle_on_the_ride(circles)
    res = plan_ugv_curve(circles, ter, (0.0, 0.0), 3600.0, o)
    assert res.success, res.message
    assert len(res.detours) == 1
    tr = res.trajectory.resample(1.0)
    assert ter.traversable(tr.xy).all()
    speed = np.hypot(*np.diff(res.trajectory.xy, axis=0).T) / np.diff(res.trajectory.t)
    assert speed.max() <= 5.0 * (1 + 1e-3)
    # Back on its curve right after the obstacle, and on it before.
    d0, d1 = res.detours[0]
    assert d1 - d0 < 2 * (np.pi * 150 + 300) / 5.0
    tr, dev, rc = _deviation(circles, res.trajectory, 50, res.t_join_s)
    t = tr.t
    away = (t < d0 - 1) | (t > d1 + 1)
    assert np.all(dev[away] <= np.maximum(5.0, 0.01 * rc[away]))
    assert dev[~away].max() > 100  # it did go round


def test_grid_edges_cost_their_travel_time_by_hand():
    """Every edge of the grid costs its length over the UGV's speed times eq. 17's factor for
    the slope along the edge, worked out here from the plane's own coefficients; no edge
    enters the obstacle cell or cuts past its corners.  The window sticks out of the terrain
    on the west and south, where the ground is flat and open."""
    from scipy.sparse import find

    a, b, res, speed = 0.08, -0.05, 10.0, 3.0
    n = 30
    x0 = -n * res / 2
    xs = x0 + (np.arange(n) + 0.5) * res
    z = a * xs[None, :] + b * xs[:, None]
    obst = np.zeros((n, n), bool)
    obst[12, 20] = True  # x in [50, 60), y in [-30, -20): centre (55, -25)
    ter = Terrain((x0, x0), res, z, np.zeros((n, n), bool), obst)
    g = GridPlanner(ter, speed, (-200.0, 140.0, -190.0, 130.0))
    src, dst, w = find(g.graph)
    p, q = g.centre(src), g.centre(dst)
    d = q - p
    heading = np.arctan2(d[:, 1], d[:, 0])
    inside = (p[:, 0] > x0) & (p[:, 1] > x0)  # the edge starts on the terrain's grid
    slope = np.where(inside, a * np.cos(heading) + b * np.sin(heading), 0.0)
    assert_allclose(w, np.hypot(d[:, 0], d[:, 1]) / (speed * ugv_slope_factor(slope)),
                    rtol=1e-12)
    assert (~inside).sum() > 100 and np.ptp(slope) > 0.1  # both kinds of ground were checked
    assert ter.traversable(p).all() and ter.traversable(q).all()
    assert g.blocked.sum() == 1 and not g.free(np.array([55.0, -25.0]))

    def edge(p0, p1):
        return g.graph[int(g.cell_of(np.array(p0))[0]), int(g.cell_of(np.array(p1))[0])]

    assert edge((45.0, -25.0), (55.0, -15.0)) == 0  # past the obstacle's north-west corner
    assert edge((55.0, -35.0), (65.0, -25.0)) == 0  # past its south-east corner
    assert edge((45.0, -25.0), (55.0, -25.0)) == 0  # into it
    assert edge((45.0, -45.0), (55.0, -35.0)) > 0  # clear of it
    assert edge((45.0, -15.0), (55.0, -15.0)) > 0


def test_grid_shortest_path_is_dijkstra():
    ter = Terrain.flat(2000, 20)
    xs, ys = ter.cell_centres()
    obs = (np.abs(xs[None, :]) < 30) & (ys[:, None] > -600)  # a wall with a gap at the south
    ter = Terrain(ter.origin_xy, 20, np.zeros(obs.shape), np.zeros(obs.shape, bool), obs)
    g = GridPlanner(ter, 4.0, ter.extent)
    corners = np.array([[-30.0, -600.0], [30.0, -600.0]])
    ideal = (np.hypot(*(corners[0] - [-300.0, 0.0])) + 60.0
             + np.hypot(*(corners[1] - [300.0, 0.0]))) / 4.0
    raw_xy, raw_dt = g.path((-300.0, 0.0), (300.0, 0.0), smooth=False)
    xy, dt = g.path((-300.0, 0.0), (300.0, 0.0))
    for p, t in ((raw_xy, raw_dt), (xy, dt)):
        assert GridPlanner(ter, 4.0, ter.extent).free(p[1:-1]).all()
        assert p[:, 1].min() < -590  # through the gap
        # Travel time equals the polyline length at 4 m/s (flat ground).
        assert_allclose(t[-1], np.hypot(*np.diff(p, axis=0).T).sum() / 4.0, rtol=1e-9)
    # The 8-neighbour grid path is within the octile bound of the true shortest path, and
    # the line-of-sight shortcuts bring it close to it.
    assert ideal <= raw_dt[-1] <= 1.15 * ideal
    assert ideal <= dt[-1] <= 1.03 * ideal
    assert dt[-1] <= raw_dt[-1]
    sampled = np.concatenate([np.linspace(a, b, 50) for a, b in zip(xy[:-1], xy[1:])])
    assert ter.traversable(sampled).all()
    # A search stopped at a travel time beyond the goal's gives the same path; one stopped
    # short of it finds no path.
    lim_xy, lim_dt = g.path((-300.0, 0.0), (300.0, 0.0), limit_s=raw_dt[-1] + 5.0)
    assert_array_equal(lim_xy, xy)
    assert_array_equal(lim_dt, dt)
    with pytest.raises(ValueError, match='unreachable'):
        g.path((-300.0, 0.0), (300.0, 0.0), limit_s=0.5 * raw_dt[-1])
    # Only the first until_s of it: the whole path's vertices up to the first one at or
    # after until_s, smoothed or not.
    for smooth, (full_xy, full_dt) in ((True, (xy, dt)), (False, (raw_xy, raw_dt))):
        for until in (0.3 * full_dt[-1], full_dt[2], full_dt[2] + 0.5, 2.0 * full_dt[-1]):
            px, pt = g.path((-300.0, 0.0), (300.0, 0.0), smooth=smooth, until_s=until)
            k = int(np.searchsorted(full_dt, until, side='left'))
            assert_array_equal(px, full_xy[:k + 1])
            assert_array_equal(pt, full_dt[:k + 1])
            assert pt[-1] >= min(until, full_dt[-1])


def _rough_terrain(seed=7, n=60, res=25.0):
    """Hills, woods and scattered walls on an ``n`` x ``n`` grid of ``res`` m cells."""
    rng = np.random.default_rng(seed)
    from scipy.ndimage import gaussian_filter
    z = 400.0 * gaussian_filter(rng.normal(size=(n, n)), 4.0)
    trees = gaussian_filter(rng.normal(size=(n, n)), 2.0) > 0.15
    obs = gaussian_filter(rng.normal(size=(n, n)), 1.5) > 0.22
    half = n * res / 2
    return Terrain((-half, -half), res, z, trees, obs)


def test_compiled_leg_times_are_the_numpy_leg_times():
    """segment_time's compiled loop gives numpy's leg times bit for bit (the same samples,
    cells, eq. 17 factors and mean): on rough ground with woods and walls, legs inside it,
    across walls (inf) and out of the grid (flat beyond), short and long, given a sample
    count or a step; and on flat ground."""
    from wisar_coordinator.planning.gridpath import segment_time, segment_time_reference

    ter = _rough_terrain(seed=5)
    rng = np.random.default_rng(8)
    a = rng.uniform(-1000.0, 1000.0, (300, 2))
    b = a + rng.normal(0.0, 1.0, (300, 2)) * rng.choice([5.0, 40.0, 400.0], (300, 1))
    t = segment_time(ter, a, b, 3.0)
    assert t.tobytes() == segment_time_reference(ter, a, b, 3.0).tobytes()
    assert np.isinf(t).sum() > 20 and np.isfinite(t).sum() > 100
    for kw in ({'samples': 3}, {'step_m': 7.0}):
        assert segment_time(ter, a[:40], b[:40], 2.5, **kw).tobytes() == \
            segment_time_reference(ter, a[:40], b[:40], 2.5, **kw).tobytes()
    flat = Terrain.flat(2000.0, 20.0)
    assert_array_equal(segment_time(flat, a, b, 3.0), np.hypot(*(b - a).T) / 3.0)


def test_predecessor_chain_by_hand():
    """The compiled chain walk: the cells from the source to the goal in path order, the
    source alone when it is the goal, and nothing when a predecessor is missing."""
    from wisar_coordinator.planning.astar_kernel import chain

    pred = np.array([-9, 0, 1, 1, 3, -9, 4], np.int32)  # 0 <- 1 <- 2, 1 <- 3 <- 4 <- 6
    assert chain(pred, 0, 6).tolist() == [0, 1, 3, 4, 6]
    assert chain(pred.astype(np.int64), 1, 2).tolist() == [1, 2]
    assert chain(pred, 3, 3).tolist() == [3]
    assert chain(pred, 2, 6).size == 0  # 6's chain reaches 0 and breaks before 2
    assert chain(pred, 0, 5).size == 0


def _dijkstra_and_astar(g, seed, count):
    """``count`` random pairs of free cells of the grid ``g``: the start and goal points,
    Dijkstra's times from the start and its source cell, the goal cell, and A*'s
    ``run_to`` result to it."""
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(~g.blocked.reshape(-1))
    for _ in range(count):
        a, b = g.centre(rng.choice(free, 2, replace=False))
        dist, _, src = g.run(a)
        goal = g.nearest_free_cell(b)
        yield a, b, dist, src, goal, g.run_to(a, goal)


def test_goal_directed_search_is_as_fast_as_dijkstra_and_searches_less():
    ter = _rough_terrain()
    assert ter.has_obstacles and not ter.is_flat
    g = GridPlanner(ter, 3.0, ter.extent)
    w = g.graph
    fewer = 0
    for a, b, dist, src, goal, (t_a, pred_a, src_a) in _dijkstra_and_astar(g, 3, 25):
        assert src_a == src
        if not np.isfinite(dist[goal]):  # walled off: A* finds nothing either
            assert not np.isfinite(t_a[goal])
            continue
        # the goal's travel time is Dijkstra's, and so is every settled cell's on the way
        assert t_a[goal] == pytest.approx(dist[goal], rel=1e-12)
        chain = [goal]
        while chain[-1] != src:
            chain.append(int(pred_a[chain[-1]]))
        chain = chain[::-1]
        assert_allclose(t_a[chain], dist[chain], rtol=1e-12)
        legs = [w[u, v] for u, v in zip(chain[:-1], chain[1:])]
        assert sum(legs) == pytest.approx(t_a[goal], rel=1e-12)
        fewer += np.isfinite(t_a).sum() < np.isfinite(dist).sum()
        # a limit below the goal's time finds nothing; one at it finds the same time
        assert not np.isfinite(g.run_to(a, goal, 0.99 * dist[goal])[0][goal])
        assert g.run_to(a, goal, 1.01 * dist[goal])[0][goal] == pytest.approx(dist[goal])
        # the path is as fast as Dijkstra's, raw and smoothed
        for smooth in (False, True):
            _, t_d = g.path(a, b, smooth=smooth)
            _, t_g = g.path(a, b, smooth=smooth, goal_directed=True)
            if not smooth:
                assert t_g[-1] == pytest.approx(t_d[-1], rel=1e-9)
            else:
                assert t_g[-1] <= g.path(a, b, smooth=False, goal_directed=True)[1][-1]
    assert fewer >= 20  # it searched fewer cells than Dijkstra nearly every time


def test_goal_directed_search_past_its_first_heap_is_as_fast_as_dijkstra():
    """A* on a large rough grid to far goals, reaching thousands of cells (its heap, which
    starts at 1024 entries, grows): the goal's time is Dijkstra's."""
    ter = _rough_terrain(seed=13, n=160, res=25.0)
    g = GridPlanner(ter, 3.0, ter.extent)
    grown = 0
    for _, _, dist_d, _, goal, (dist_a, _, _) in _dijkstra_and_astar(g, 2, 6):
        assert dist_a[goal] == pytest.approx(dist_d[goal], rel=1e-12)
        grown += np.isfinite(dist_a).sum() > 2048
    assert grown >= 3


def test_shortcut_tested_in_batches_or_compiled_is_the_shortcut_of_all_candidates(
        monkeypatch):
    """Testing a jump's candidates from the farthest in batches, stopping at the first that
    passes, gives the vertices and times of testing them all at once; so does the compiled
    loop, which tests them one by one (to rounding), also when it stops at ``until_s``."""
    import wisar_coordinator.planning.gridpath as gp
    ter = _rough_terrain(seed=11)
    rng = np.random.default_rng(5)
    # and single obstacle cells strewn about, which a sparser sampling of a leg can miss
    ter = Terrain(ter.origin_xy, ter.resolution_m, ter.elevation_m, ter.trees,
                  ter.obstacles | (rng.random(ter.shape) < 0.04))
    g = GridPlanner(ter, 3.0, ter.extent, resolution_m=2 * ter.resolution_m)
    free = np.flatnonzero(~g.blocked.reshape(-1))
    checked = 0
    for _ in range(30):
        a, b = g.centre(rng.choice(free, 2, replace=False))
        try:
            raw_xy, raw_dt = g.path(a, b, smooth=False)
        except ValueError:
            continue
        monkeypatch.setattr(gp, 'SHORTCUT_BATCH', 1 << 30)  # one batch: all at once
        xy1, dt1 = g.shortcut_reference(raw_xy, raw_dt)
        monkeypatch.setattr(gp, 'SHORTCUT_BATCH', 1)
        xy2, dt2 = g.shortcut_reference(raw_xy, raw_dt)
        monkeypatch.undo()
        assert_array_equal(xy2, xy1)
        assert_array_equal(dt2, dt1)
        xy3, dt3 = g.shortcut(raw_xy, raw_dt)
        assert_array_equal(xy3, xy1)  # the same vertices of the path
        assert_allclose(dt3, dt1, rtol=1e-12)
        until = float(raw_dt[raw_dt.size // 3])
        xy4, dt4 = g.shortcut(raw_xy, raw_dt, until)
        xy5, dt5 = g.shortcut_reference(raw_xy, raw_dt, until)
        assert_array_equal(xy4, xy5)
        assert_allclose(dt4, dt5, rtol=1e-12)
        checked += xy1.shape[0] > 2
    assert checked >= 5
    # a hand-made path whose legs cross an obstacle cell: the next vertex is taken anyway,
    # at the path's own time
    z = np.zeros((10, 10), bool)
    wall = z.copy()
    wall[4:6, 5] = True
    t = Terrain((0.0, 0.0), 20.0, np.zeros((10, 10)), z, wall)
    g = GridPlanner(t, 2.0, t.extent)
    raw_xy = np.array([[90.0, 90.0], [130.0, 90.0], [150.0, 110.0], [170.0, 90.0]])
    raw_dt = np.array([0.0, 30.0, 45.0, 60.0])
    xy1, dt1 = g.shortcut_reference(raw_xy, raw_dt)
    xy3, dt3 = g.shortcut(raw_xy, raw_dt)
    assert_array_equal(xy3, xy1)
    assert_allclose(dt3, dt1, rtol=1e-12)
    assert dt1[1] == 30.0  # the blocked first leg kept its own time
    # without obstacles (no leg is ever blocked) and on flat ground
    for t in (Terrain(ter.origin_xy, ter.resolution_m, ter.elevation_m, ter.trees,
                      np.zeros(ter.shape, bool)), Terrain.flat(2000.0, 20.0)):
        g = GridPlanner(t, 3.0, t.extent)
        raw_xy, raw_dt = g.path(g.centre(3), g.centre(g.shape[0] * g.shape[1] - 7),
                                smooth=False)
        xy1, dt1 = g.shortcut_reference(raw_xy, raw_dt)
        xy3, dt3 = g.shortcut(raw_xy, raw_dt)
        assert_array_equal(xy3, xy1)
        assert_allclose(dt3, dt1, rtol=1e-12)


def test_batched_ugvs_and_deterministic(circles):
    flat = Terrain.flat(16000, 20)
    probs = [((0.0, 0.0), 3600.0, UgvCurveOptions(speed_mps=5, radius_m=5, curve_pct=p,
                                                  t_end_s=4600, join_bearing_rad=b))
             for p, b in ((10, 0.0), (50, 2.0), (90, 4.0))]
    a = plan_ugv_curves(circles, flat, probs)
    b = plan_ugv_curves(circles, flat, probs)
    for ra, rb, (_, _, o) in zip(a, b, probs):
        assert ra.success
        assert_array_equal(ra.trajectory.xy, rb.trajectory.xy)
        single = plan_ugv_curve(circles, flat, (0.0, 0.0), 3600.0, o)
        assert_allclose(single.trajectory.xy, ra.trajectory.xy, atol=1e-6)


def _factor_by_hand(slope):
    """The UGV speed factor of eq. 17's model (docs/isoprob.md): 1 on level ground and gentle
    descents, exp(-4 s) uphill, exp(-2 (|s| - 0.15)) on descents steeper than 15 %."""
    s = np.asarray(slope, float)
    return np.where(s > 0, np.exp(-4.0 * s), np.where(s < -0.15, np.exp(-2.0 * (-s - 0.15)),
                                                       1.0))


def test_ride_on_a_tilted_plane_is_slowed_by_the_slope_along_the_heading(circles):
    """Eqs. 17-18 on the plane h = 0.18 x + 0.08 y: each step of the ride has length
    v f(slope along its heading) dt, and ends on the curve, so the UGV slows uphill and
    keeps its speed on gentle descents."""
    gx, gy = 0.18, 0.08
    plane = tilted_plane(gx, gy)
    t0, p, v, dt = 3600.0, 50.0, 5.0, 20.0
    start = tuple(circles.point(2.0, t0, p))
    o = UgvCurveOptions(speed_mps=v, radius_m=5, curve_pct=p, t_end_s=t0 + 3000, step_s=dt)
    res = plan_ugv_curve(circles, plane, start, t0, o)
    assert res.success, res.message
    assert res.approach_s == 0.0  # it starts on its curve
    tr = res.trajectory
    d = np.diff(tr.xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    slope = gx * np.cos(heading) + gy * np.sin(heading)
    f = _factor_by_hand(slope)
    ride = res.on_curve[1:] & (np.diff(tr.t) > 0)
    assert ride.sum() >= 100
    assert_allclose(np.hypot(d[:, 0], d[:, 1])[ride], (v * f * np.diff(tr.t))[ride], rtol=1e-6)
    assert_allclose(circles.percentile_of(tr.xy[1:][ride], tr.t[1:][ride]), p, atol=1e-6)
    # Going round the curve it meets every slope: uphill, level and steep downhill.
    assert slope[ride].max() > 0.15 and slope[ride].min() < -0.16
    assert f[ride].min() < 0.6 and np.any(f[ride] == 1.0)
    # On flat ground the same ride is at full speed: the slope is what slowed it.
    flat = plan_ugv_curve(circles, Terrain.flat(12000, 20), start, t0, o).trajectory
    assert_allclose(np.hypot(*np.diff(flat.xy, axis=0).T) / np.diff(flat.t), v, rtol=1e-6)


def test_secant_roots_find_the_roots_and_say_where_they_fail():
    """The ride's first root finder: the secant roots of a vectorised function are its
    roots (against scipy's brentq, one by one), and NaN where the iteration fails, for one
    lane and for many."""
    from scipy.optimize import brentq
    from wisar_coordinator.planning.ugv import _secant_roots

    rng = np.random.default_rng(3)
    a, b = rng.uniform(0.5, 2.0, 6), rng.uniform(-1.0, 1.0, 6)

    def f(x, a, b):
        return a * np.sinh(x - b) + 0.1 * (x - b) ** 3

    got = _secant_roots(f, b + rng.uniform(-0.3, 0.3, 6), (a, b))
    want = [brentq(f, -5.0, 5.0, args=(ai, bi), xtol=1e-14) for ai, bi in zip(a, b)]
    assert_allclose(got, want, atol=1e-9)
    one = _secant_roots(f, np.array([b[0] + 0.2]), (a[:1], b[:1]))
    assert one.shape == (1,) and one[0] == pytest.approx(want[0], abs=1e-9)
    # no root (x^2 + 1) in one lane: NaN there, the other lane's root found
    flat = _secant_roots(lambda x, c: x * x + c, np.array([0.3, 0.7]), (np.array([1.0, -0.25]),))
    assert np.isnan(flat[0]) and flat[1] == pytest.approx(0.5, abs=1e-9)


def test_ride_steps_are_the_same_when_every_secant_root_falls_back(circles, monkeypatch):
    """Where the secant iteration fails (or leaves the scan's bracket) the ride's step is
    solved by the bracketed root finder instead: with every lane falling back, the same
    ride, on flat ground and on a slope."""
    import wisar_coordinator.planning.ugv as ugv

    t0 = 3600.0
    o = UgvCurveOptions(speed_mps=5, radius_m=5, curve_pct=40, t_end_s=t0 + 1500, step_s=20.0)
    start = tuple(circles.point(0.5, t0, 40.0))
    grounds = (Terrain.flat(16000, 20), tilted_plane(0.12, -0.05))
    normal = [plan_ugv_curve(circles, g, start, t0, o).trajectory for g in grounds]
    monkeypatch.setattr(ugv, '_secant_roots', lambda f, x0, args: np.full(x0.size, np.nan))
    fallback = [plan_ugv_curve(circles, g, start, t0, o).trajectory for g in grounds]
    for a, b in zip(normal, fallback):
        assert a.t.size > 50
        assert_allclose(b.t, a.t)
        assert_allclose(b.xy, a.xy, atol=1e-4)


def test_approach_joins_the_curve_at_its_soonest_point(circles):
    """From off the curve the UGV joins it where it can get soonest (Section 4.2.3, 'as soon
    as possible'): the least of v T = |x_c(theta, t0 + T, p) - x0| over bearings, here by
    brentq on a finer grid than the planner's."""
    from scipy.optimize import brentq
    flat = Terrain.flat(16000, 20)
    t0, v = 4000.0, 5.0
    for start, p in (((-2500.0, 1200.0), 70.0), ((300.0, 150.0), 30.0)):
        o = UgvCurveOptions(speed_mps=v, radius_m=5, curve_pct=p, t_end_s=t0 + 1200)
        res = plan_ugv_curve(circles, flat, start, t0, o)
        assert res.success, res.message

        def T(b):
            f = lambda s: v * s - np.hypot(*(circles.point(b, t0 + s, p) - start))  # noqa
            return brentq(f, 0.0, 1e5)

        best = min(T(b) for b in np.linspace(0, 2 * np.pi, 1440, endpoint=False))
        assert best - 1e-6 <= res.approach_s <= best * 1.002 + 0.5
        assert abs(float(circles.percentile_of(np.asarray(res.join_xy), res.t_join_s)) - p) < 1e-6


def _hilly_with_a_wall(size_m=12000.0, res=20.0):
    """A tilted plane with a wall of obstacle cells across the 50 % curve's east side."""
    t = tilted_plane(-0.06, 0.08, size_m, res)
    xs, ys = t.cell_centres()
    wall = (np.abs(xs[None, :] - 1500.0) < 60.0) & (np.abs(ys[:, None]) < 900.0)
    return Terrain(t.origin_xy, res, t.elevation_m, np.zeros(wall.shape, bool), wall)


def test_grid_approach_times_are_each_targets_own_fixed_point(circles):
    """On the grid each target's approach time is the fixed point of its own iteration:
    computed in a batch or alone (on the same grid) it is the same, and it solves
    tau = T(x_c(bearing, t0 + tau, p)) to the 0.05 s tolerance (where it converged)."""
    from wisar_coordinator.planning.curveops import ops_for
    from wisar_coordinator.planning.ugv import ApproachGrids, approach_times

    ter = _hilly_with_a_wall()
    start, t0, v = (-700.0, 300.0), 3600.0, 5.0
    rng = np.random.default_rng(4)
    tg = np.stack([rng.choice([20.0, 50.0, 80.0], 40), rng.uniform(0, 2 * np.pi, 40)], -1)
    grids = ApproachGrids(ter)
    tau, pts = approach_times(circles, ter, start, t0, v, tg, grids=grids)
    fin = np.isfinite(tau)  # inf: the curve point lies in the wall when the UGV gets there
    assert 30 <= fin.sum() < len(tg)
    alone = np.array([approach_times(circles, ter, start, t0, v, tg[i:i + 1], grids=grids)[0][0]
                      for i in range(len(tg))])
    # the same to rounding (a batch's leg times are sampled as its longest leg needs)
    assert_allclose(alone, tau, rtol=0, atol=1e-9)
    assert len(grids._grids) == 1  # every call used the batch's grid
    g = next(iter(grids._grids.values()))
    x, y = ops_for(circles).point(tg[fin, 1], t0 + tau[fin], tg[fin, 0])
    assert_allclose(np.stack([x, y], -1), pts[fin])
    # the next iterate moves by less than the tolerance, but where the six iterations ran
    # out first
    assert np.mean(np.abs(g.time_to(start, pts[fin]) - tau[fin]) < 0.05) > 0.75


def test_slot_times_kept_across_candidates_give_the_same_slots(circles):
    """assign_slots with the approach times of every candidate's curves computed up front
    (select_curves' memo) gives the slots and costs it gives on its own."""
    from wisar_coordinator.planning.ugv import (ApproachGrids, UgvSpec, assign_slots,
                                                slot_approach_times)

    ter = _hilly_with_a_wall()
    ugvs = [UgvSpec(f'ugv_{i}', v, 5.0, s) for i, (v, s) in enumerate(
        [(5.0, (-700.0, 300.0)), (5.0, (-700.0, 300.0)), (5.0, (400.0, -900.0)),
         (5.5, (400.0, -900.0))])]
    t0 = 3600.0
    memo, grids = {}, ApproachGrids(ter)
    slot_approach_times(circles, ter, ugvs, t0, [25.0, 75.0, 12.5, 87.5], grids=grids,
                        memo=memo)
    assert len(memo) == 3 * 4  # three (start, speed) pairs: ugv_0 and ugv_1 share theirs
    for pcts, counts in (((50.0,), (4,)), ((25.0, 75.0), (2, 2)), ((12.5, 50.0, 87.5), (1, 2, 1))):
        with_memo = assign_slots(circles, ter, ugvs, t0, pcts, counts, grids=grids, memo=memo)
        alone = assign_slots(circles, ter, ugvs, t0, pcts, counts, grids=grids)
        assert with_memo[0] == alone[0]
        assert_array_equal(with_memo[1], alone[1])
    assert len(memo) == 3 * 5  # only the 50 % curve was new


def test_rides_passing_one_obstacle_share_its_detour_grid(circles):
    """UGVs riding into the same obstacle share one detour grid (windows rounded out to
    DETOUR_WINDOW_M), whose window holds the detour's; each ride is the one it has alone."""
    from wisar_coordinator.planning.ugv import DETOUR_WINDOW_M, ApproachGrids

    ter, o, c = _obstacle_on_the_ride(circles)
    grids = ApproachGrids(ter)
    probs = [((0.0, 0.0), 3600.0, o), ((0.0, 0.0), 3610.0, o)]
    both = plan_ugv_curves(circles, ter, probs, grids=grids)
    assert [len(r.detours) for r in both] == [1, 1]
    assert len(grids._detours) == 1
    g = next(iter(grids._detours.values()))
    x0, y0 = g.origin
    ny, nx = g.shape
    for v in (x0, y0, x0 + nx * g.res, y0 + ny * g.res):
        assert v % DETOUR_WINDOW_M == 0.0
    assert x0 < c[0] - 450 and x0 + nx * g.res > c[0] + 450  # the obstacle and 300 m round
    for r, (start, t, opt) in zip(both, probs):
        alone = plan_ugv_curve(circles, ter, start, t, opt)
        assert_array_equal(alone.trajectory.xy, r.trajectory.xy)
        assert_array_equal(alone.trajectory.t, r.trajectory.t)


def test_eq15_against_a_hand_computed_table():
    """B = w_T (0.5 T/T_max + 0.5 E/E_max) + w_S S/S_max for three curve counts:

    ==  ====  ===  ===  ==================================================
    n   T     E    S    B (w_T = w_S = 0.5)
    ==  ====  ===  ===  ==================================================
    1   0.90  300  0.8  0.5 (0.5 + 0.5) + 0.5 = 1
    2   0.80  200  0.6  0.5 (0.5 * 8/9 + 0.5 * 2/3) + 0.5 * 3/4 = 55/72
    3   0.85  100  0.7  0.5 (0.5 * 17/18 + 0.5 * 1/3) + 0.5 * 7/8 = 109/144
    ==  ====  ===  ===  ==================================================

    n = 3 has the least B.  With w_T = 0.8, w_S = 0.2: B = 1, 0.8 (4/9 + 1/3) + 0.2 * 3/4
    = 139/180 and 0.8 (17/36 + 1/6) + 0.2 * 7/8 = 247/360, so n = 3 again; with w_T = 0.2,
    w_S = 0.8 the success term rules: 0.2 (7/9) + 0.6 = 0.7556 against 0.2 (23/36) + 0.7
    = 0.8278, so n = 2."""
    from wisar_coordinator.planning.ugv import eq15_choice

    def rows():
        return [dict(n=1, T=0.90, E=300.0, S=0.8), dict(n=2, T=0.80, E=200.0, S=0.6),
                dict(n=3, T=0.85, E=100.0, S=0.7)]

    r = rows()
    assert eq15_choice(r, (0.5, 0.5)) == 2
    assert_allclose([x['B'] for x in r], [1.0, 55 / 72, 109 / 144], rtol=1e-12)
    r = rows()
    assert eq15_choice(r, (0.8, 0.2)) == 2
    assert_allclose([x['B'] for x in r], [1.0, 139 / 180, 247 / 360], rtol=1e-12)
    r = rows()
    assert eq15_choice(r, (0.2, 0.8)) == 1
    assert_allclose([x['B'] for x in r], [1.0, 0.2 * 7 / 9 + 0.6, 0.2 * 23 / 36 + 0.7],
                    rtol=1e-12)
    # Equal B: the fewer curves.
    assert eq15_choice([dict(n=1, T=1.0, E=1.0, S=1.0), dict(n=2, T=1.0, E=1.0, S=1.0)]) == 0


def _dense_contacts(veh_xy, tgt_xy, radius, sub=40):
    """First interval index (-1: none) at which each sample comes within ``radius`` of each
    vehicle, both moving linearly between the sample times, by dense sub-sampling:
    ``veh_xy`` (V, S+1, 2), ``tgt_xy`` (N, S+1, 2) -> (N, V)."""
    s = (np.arange(sub + 1) / sub)[None, None, None, :, None]
    rel0 = tgt_xy[:, None, :-1] - veh_xy[None, :, :-1]
    rel1 = tgt_xy[:, None, 1:] - veh_xy[None, :, 1:]
    d = np.hypot(*np.moveaxis(rel0[..., None, :] + s * (rel1 - rel0)[..., None, :], -1, 0))
    hit = (d.min(axis=-1) <= radius)  # (N, V, S)
    return np.where(hit.any(axis=2), np.argmax(hit, axis=2), -1)


def test_eq15_metrics_of_the_chosen_curves_and_the_choice(circles):
    """select_curves: the B of every candidate is eq. 15 of its metrics, the least B is
    chosen, and the chosen candidate's T_n, E_n, S_n are those of its rides, recomputed here
    from the samples (search time to the first UGV contact, nearest UGV's travel time every
    60 s as in eq. 8, fraction never met)."""
    from wisar_coordinator.planning.evaluate import make_eval_set
    from wisar_coordinator.planning.ugv import UgvSpec, select_curves
    from wisar_msgs_py.scenario import MotionModel

    t0, t1 = 3600.0, 4500.0
    model = MotionModel(speed_mean_mps=0.7, speed_std_mps=0.23, sigma_theta_rad=np.pi / 3,
                        d_max_m=100.0)
    ev = make_eval_set(model, None, circles, t0, t1, 300, 10.0, np.random.default_rng(9))
    ugvs = [UgvSpec(f'ugv_{i + 1}', 5.0, 15.0, (0.0, 0.0)) for i in range(4)]
    sel = select_curves(circles, None, ugvs, t0, t1, ev, max_curves=3)
    rows = sel.metrics
    assert len(rows) >= 2
    mx = {k: max(r[k] for r in rows) for k in 'TES'}
    B = [0.5 * (0.5 * r['T'] / mx['T'] + 0.5 * r['E'] / mx['E']) + 0.5 * r['S'] / mx['S']
         for r in rows]
    assert_allclose([r['B'] for r in rows], B, rtol=1e-12)
    best = rows[int(np.argmin(B))]
    assert sel.curves_pct == best['curves_pct'] and sel.per_curve == best['per_curve']
    # The chosen rides, against the samples.
    ts = ev.times
    veh = np.stack([np.stack([np.interp(ts, sel.plans[u.name].trajectory.t,
                                        sel.plans[u.name].trajectory.xy[:, c]) for c in (0, 1)],
                             axis=-1) for u in ugvs])
    k = _dense_contacts(veh, ev.xy, 15.0)
    met = (k >= 0).any(axis=1)
    first = np.where(k >= 0, k, ts.size).min(axis=1)
    t_det = np.where(met, ts[np.minimum(first, ts.size - 1)], t1)
    n = ev.n
    assert abs(best['S'] - (1.0 - met.mean())) <= 2.0 / n
    assert abs(best['T'] - np.mean((t_det - t0) / (t1 - t0))) <= 2.0 / n
    sub = slice(None, None, 6)  # every 60 s
    dist = np.hypot(ev.xy[:, None, sub, 0] - veh[None, :, sub, 0],
                    ev.xy[:, None, sub, 1] - veh[None, :, sub, 1]) / 5.0
    assert_allclose(best['E'], dist.min(axis=1).mean(), rtol=1e-9)
    assert 0.0 < best['S'] < 1.0
