"""The lost-person motion model (eq. 1) on flat and generated terrain."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import stats

from wisar_coordinator.motion import TargetWalker, sample_speeds, simulate_paths
from wisar_msgs_py.scenario import MotionModel, TerrainSpec
from wisar_msgs_py.terrain import FOREST_WALK_FACTOR, Terrain, generate_terrain, tobler_factor

MODEL = MotionModel(speed_mean_mps=0.7, speed_std_mps=0.23, sigma_theta_rad=math.pi / 3,
                    d_max_m=100.0)


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def test_speeds_are_a_positive_truncated_normal():
    m = MotionModel(speed_mean_mps=0.3, speed_std_mps=0.3)
    v = sample_speeds(m, 40000, np.random.default_rng(1))
    assert v.shape == (40000,) and np.all(v > 0)
    tn = stats.truncnorm(-1.0, np.inf, loc=0.3, scale=0.3)
    assert_allclose(v.mean(), tn.mean(), rtol=0.01)
    assert_allclose(v.std(), tn.std(), rtol=0.02)
    assert stats.kstest(v, tn.cdf).pvalue > 1e-3
    assert_allclose(sample_speeds(MotionModel(speed_std_mps=0.0), 5, None), 0.7)


def test_same_seed_same_paths():
    times = np.arange(0, 3601, 300.0)
    a = simulate_paths(MODEL, Terrain.flat(), 500, times, np.random.default_rng(7))
    b = simulate_paths(MODEL, Terrain.flat(), 500, times, np.random.default_rng(7))
    c = simulate_paths(MODEL, Terrain.flat(), 500, times, np.random.default_rng(8))
    assert a.shape == (500, times.size, 2)
    assert_allclose(a, b, rtol=0, atol=0)
    assert not np.allclose(a, c)
    assert_allclose(a[:, 0], 0.0)


@pytest.mark.parametrize('kind', ['flat', 'generated'])
def test_reporting_times_do_not_change_a_walk(kind):
    """Event-driven and exact: a single target's walk is the same whether its position is
    reported once or every second (segments carry over exactly between steps)."""
    terr = Terrain.flat() if kind == 'flat' else _generated()
    once = simulate_paths(MODEL, terr, 1, [4000.0], np.random.default_rng(3))
    dense = simulate_paths(MODEL, terr, 1, np.arange(0.0, 4000.5, 1.0),
                           np.random.default_rng(3))
    late = simulate_paths(MODEL, terr, 1, [1234.5, 4000.0], np.random.default_rng(3))
    assert_allclose(dense[:, -1], once[:, -1], atol=1e-6)
    assert_allclose(late[:, -1], once[:, -1], atol=1e-6)


def test_segments_follow_eq_1():
    """Segment lengths U(0, d_max), first heading uniform, later headings N(bearing of the
    current position from the LKP, sigma_theta); positions are the straight walk."""
    lkp = (30.0, -20.0)
    times = np.array([0.0, 1000.0, 3000.0])
    pos, seg = simulate_paths(MODEL, Terrain.flat(), 400, times, np.random.default_rng(11),
                              start_xy=lkp, lkp=lkp, return_segments=True)
    n = 400
    assert np.all(seg.count >= 2)
    assert stats.kstest(seg.heading_rad[:, 0] % (2 * math.pi) / (2 * math.pi),
                        'uniform').pvalue > 1e-3
    lengths = np.concatenate([seg.length_m[i, :seg.count[i] - 1] for i in range(n)])
    assert stats.kstest(lengths / MODEL.d_max_m, 'uniform').pvalue > 1e-3
    resid = []
    for i in range(n):
        k = seg.count[i]
        xy, h, ln, t0 = (seg.start_xy[i, :k], seg.heading_rad[i, :k], seg.length_m[i, :k],
                         seg.start_t_s[i, :k])
        # consecutive starts are one full segment apart along its heading
        step = xy[:-1] + ln[:-1, None] * np.stack([np.cos(h[:-1]), np.sin(h[:-1])], 1)
        assert_allclose(step, xy[1:], atol=1e-6)
        assert_allclose(np.diff(t0), ln[:-1] / seg.speed_mps[i], rtol=1e-9)
        bearing = np.arctan2(xy[1:, 1] - lkp[1], xy[1:, 0] - lkp[0])
        resid.append(wrap(h[1:] - bearing))
        # the reported position at 3000 s lies on the segment active then
        j = np.searchsorted(t0, 3000.0, side='right') - 1
        p = xy[j] + seg.speed_mps[i] * (3000.0 - t0[j]) * np.array([np.cos(h[j]), np.sin(h[j])])
        assert_allclose(pos[i, 2], p, atol=1e-6)
    resid = np.concatenate(resid)
    assert abs(resid.mean()) < 0.03
    assert_allclose(resid.std(), MODEL.sigma_theta_rad, rtol=0.03)


def test_walk_matches_a_plain_loop_reference():
    """Distances at 1800 s against an independent scalar loop of the same model."""
    rng = np.random.default_rng(5)
    ref = []
    for _ in range(3000):
        v = -1.0
        while v <= 0:
            v = rng.normal(MODEL.speed_mean_mps, MODEL.speed_std_mps)
        x = y = 0.0
        h = rng.uniform(0, 2 * math.pi)
        left = 1800.0
        while True:
            d = rng.uniform(0, MODEL.d_max_m)
            if d >= v * left:
                x += v * left * math.cos(h)
                y += v * left * math.sin(h)
                break
            x += d * math.cos(h)
            y += d * math.sin(h)
            left -= d / v
            h = math.atan2(y, x) + rng.normal(0.0, MODEL.sigma_theta_rad)
        ref.append(math.hypot(x, y))
    pos = simulate_paths(MODEL, Terrain.flat(), 20000, [1800.0], np.random.default_rng(6))
    r = np.hypot(pos[:, 0, 0], pos[:, 0, 1])
    assert stats.ks_2samp(r, ref).pvalue > 1e-3
    assert_allclose(np.median(r), np.median(ref), rtol=0.04)


def test_slope_and_trees_scale_the_speed_by_hand():
    """sigma_theta = 0: every target walks straight out along its first heading, so on a
    plane of slope a (dh/dx) its distance is v t W(a cos(theta)) / W(0) (Tobler)."""
    a = 0.1
    res = 10.0
    xs = -2000 + (np.arange(400) + 0.5) * res
    elev = np.broadcast_to(a * xs[None, :], (400, 400))
    plane = Terrain((-2000.0, -2000.0), res, elev, np.zeros((400, 400), bool),
                    np.zeros((400, 400), bool))
    m = MotionModel(speed_mean_mps=0.8, speed_std_mps=0.0, sigma_theta_rad=0.0, d_max_m=50.0)
    t = 1500.0
    pos, seg = simulate_paths(m, plane, 300, [t], np.random.default_rng(2), return_segments=True)
    th = seg.heading_rad[:, 0]
    r = np.hypot(pos[:, 0, 0], pos[:, 0, 1])
    expect = 0.8 * t * np.exp(-3.5 * np.abs(a * np.cos(th) + 0.05)) / math.exp(-3.5 * 0.05)
    assert_allclose(r, expect, rtol=1e-6)
    assert_allclose(expect, 0.8 * t * tobler_factor(a * np.cos(th)))
    # flat ground all under trees: the forest factor
    z = np.zeros((200, 200))
    forest = Terrain((-2000.0, -2000.0), 20.0, z, np.ones((200, 200), bool),
                     np.zeros((200, 200), bool))
    pos = simulate_paths(m, forest, 50, [t], np.random.default_rng(2))
    assert_allclose(np.hypot(pos[:, 0, 0], pos[:, 0, 1]), 0.8 * t * FOREST_WALK_FACTOR,
                    rtol=1e-9)


def _generated(obstacles=40, radius=120.0):
    spec = TerrainSpec(kind='generated', size_m=8000, resolution_m=20, obstacle_count=obstacles,
                       obstacle_radius_m=radius, tree_fraction=0.2)
    return generate_terrain(spec, np.random.default_rng(4))


def test_no_target_is_ever_inside_an_obstacle():
    terr = _generated()
    assert terr.obstacles.mean() > 0.02
    times = np.arange(0.0, 3600.5, 1.0)  # every second: reports cost little
    pos = simulate_paths(MODEL, terr, 500, times, np.random.default_rng(9))
    assert np.all(terr.traversable(pos))


def test_a_ring_of_obstacles_is_never_crossed():
    """A closed wall (ring 300-340 m about the LKP) keeps every target inside it: no target
    slips through a cell corner, whatever its heading."""
    res = 10.0
    n = 200
    c = -1000 + (np.arange(n) + 0.5) * res
    rr = np.hypot(c[None, :], c[:, None])
    wall = (rr > 300) & (rr < 340)
    terr = Terrain((-1000.0, -1000.0), res, np.zeros((n, n)), np.zeros((n, n), bool), wall)
    times = np.arange(0.0, 3000.5, 2.0)
    pos = simulate_paths(MODEL, terr, 400, times, np.random.default_rng(10))
    r = np.hypot(pos[..., 0], pos[..., 1])
    assert r.max() < 300 + res * math.sqrt(2)
    assert np.all(terr.traversable(pos))
    assert np.percentile(r[:, -1], 50) > 250  # they do press against the wall


def test_start_inside_an_obstacle_is_refused():
    terr = _generated()
    iy, ix = np.argwhere(terr.obstacles)[0]
    xs, ys = terr.cell_centres()
    with pytest.raises(ValueError, match='start_xy'):
        simulate_paths(MODEL, terr, 3, [10.0], np.random.default_rng(0),
                       start_xy=(xs[ix], ys[iy]))


def test_chunks_speeds_and_walker():
    times = [0.0, 600.0]
    pos = simulate_paths(MODEL, Terrain.flat(), 23, times, np.random.default_rng(0), chunk=5,
                         speeds=np.full(23, 0.5))
    assert pos.shape == (23, 2, 2)
    assert np.all(np.hypot(pos[:, 1, 0], pos[:, 1, 1]) <= 0.5 * 600 + 1e-9)
    w = TargetWalker(MODEL, Terrain.flat(), 4, np.random.default_rng(0), start_xy=(5.0, 5.0))
    w.advance(100.0)
    w.advance(50.0)
    assert w.t_s == 150.0 and w.xy.shape == (4, 2)
    assert np.all(np.hypot(*(w.xy - 5.0).T) <= w.speed_mps * 150 + 1e-9)
    with pytest.raises(ValueError, match='times_s'):
        simulate_paths(MODEL, None, 2, [10.0, 5.0], np.random.default_rng(0))


def _twin_walks(terrain, n, start, lkp, runs, seed=21, max_turns=32, record=False):
    """The same walk by the compiled passes and by the numpy passes: for each walker, the
    positions of every run of ``runs`` (lists of report times, one after the other), its
    state afterwards (with ``record``, its segments too) and the generator's next draw."""
    out = []
    for compiled in (True, False):
        rng = np.random.default_rng(seed)
        w = TargetWalker(MODEL, terrain, n, rng, start_xy=start, lkp=lkp, max_turns=max_turns,
                         record_segments=record)
        assert w.compiled
        pos = []
        for times in runs:
            times = np.asarray(times, float)
            if compiled:
                pos.append(w.run(times))
            else:
                p = np.empty((n, times.size, 2))
                w._run_numpy(times, p)
                w.t_s = float(times[-1])
                pos.append(p)
        state = {f: getattr(w, f).copy() for f in ('xy', 'heading_rad', 'remaining_m',
                                                   'speed_mps', '_cos', '_sin', '_turns',
                                                   '_wait')}
        if record:
            sg = w.segments()
            state.update(seg_t=sg.start_t_s, seg_xy=sg.start_xy, seg_h=sg.heading_rad,
                         seg_l=sg.length_m, seg_n=sg.count)
        out.append((pos, state, w.t_s, rng.random()))
    return out


def _assert_same_walk(a, b):
    for pa, pb in zip(a[0], b[0]):
        assert pa.tobytes() == pb.tobytes()
    for f in a[1]:
        assert a[1][f].tobytes() == b[1][f].tobytes(), f
    assert a[2] == b[2] and a[3] == b[3]  # the clock, and the generator where numpy left it


def test_compiled_walk_is_the_numpy_walk_bit_for_bit():
    """The compiled passes (walk_kernel) move every target exactly as the numpy passes do,
    draw the same segments (recorded alike) and leave the generator in the same state: on
    flat ground, on generated ground with
    slopes, trees and obstacles, on a small wooded hill the targets walk off, from the LKP
    (uniform first headings) and from elsewhere, over several runs (a walk continued), with repeated report times."""
    terr = _generated()
    runs = [[0.0, 0.0, 7.5, 7.5, 400.0], np.arange(400.0, 2400.0, 5.0), [2400.0, 3600.0]]
    # a small wooded hill that the targets walk off (outside the grid: flat and open)
    m = 20
    cc = -200 + (np.arange(m) + 0.5) * 20.0
    hill = Terrain((-200.0, -200.0), 20.0, 30.0 - 1e-4 * (cc[None, :] ** 2 + cc[:, None] ** 2),
                   np.ones((m, m), bool), np.zeros((m, m), bool))
    cases = [(Terrain.flat(), (0.0, 0.0), (0.0, 0.0)), (None, (40.0, -30.0), (0.0, 0.0)),
             (terr, (0.0, 0.0), (0.0, 0.0)), (terr, (300.0, -200.0), (0.0, 0.0)),
             (hill, (10.0, 10.0), (0.0, 0.0))]
    for j, (terrain, start, lkp) in enumerate(cases):
        a, b = _twin_walks(terrain, 300, start, lkp, runs, record=j == 3)
        _assert_same_walk(a, b)
        assert np.ptp(a[0][1][:, -1], axis=0).min() > 500  # they did walk apart


def test_compiled_walk_with_per_target_streams_is_the_numpy_walk(monkeypatch):
    """The world's walker, which serves each target's draws from its own stream, walks the
    same paths with the compiled passes as with the numpy passes."""
    from wisar_sim.world import sample_target_paths

    terr = _generated()
    times = np.arange(0.0, 3600.0, 1.0)
    streams = lambda: [np.random.default_rng(s) for s in range(7)]  # noqa: E731
    a = sample_target_paths(MODEL, terr, times, streams(), start_xy=(300.0, -200.0))
    monkeypatch.setattr(TargetWalker, 'compiled', False)
    b = sample_target_paths(MODEL, terr, times, streams(), start_xy=(300.0, -200.0))
    assert a.tobytes() == b.tobytes()
    assert np.ptp(a[:, -1], axis=0).min() > 100


def test_compiled_walk_of_walled_in_targets_pauses_as_the_numpy_walk():
    """Targets in a pocket of one free cell, their headings drifting into its corner: the
    blocked steps, the retreats, the count of headings into obstacles and the pauses of the
    compiled passes are the numpy passes' (the pauses do happen)."""
    res, n = 10.0, 60
    c = -300 + (np.arange(n) + 0.5) * res
    wall = np.ones((n, n), bool)
    wall[45, 45] = False  # the cell centred on (155, 155)
    terr = Terrain((-300.0, -300.0), res, np.zeros((n, n)), np.zeros((n, n), bool), wall)
    assert terr.traversable(np.array([155.0, 155.0]))
    w = TargetWalker(MODEL, terr, 20, np.random.default_rng(21), start_xy=(155.0, 155.0),
                     lkp=(0.0, 0.0), max_turns=4)
    w.run(np.arange(0.0, 40.0, 1.0))
    assert (w._wait > 0).any() or (w._turns > 0).any()
    runs = [np.arange(0.0, 200.0, 1.0), [200.0, 203.5, 900.0]]
    a, b = _twin_walks(terr, 20, (155.0, 155.0), (0.0, 0.0), runs, max_turns=4)
    _assert_same_walk(a, b)
    xy = np.concatenate([p.reshape(-1, 2) for p in a[0]])
    assert np.all(np.abs(xy - 155.0) <= 5.0)  # never out of the cell
