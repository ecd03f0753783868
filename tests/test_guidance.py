"""Parallel-navigation guidance (paper eqs. 20-26) and the minimum-time interception."""

import math

import numpy as np
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from wisar_agents.guidance import (intercept_point, intercept_time, navigation_step,
                                   parallel_navigation)


def _brute_intercept(d, v, s):
    """Smallest T > 0 with |d + v T| = s T, by bracketing on a fine grid and brentq."""
    f = lambda T: math.hypot(d[0] + v[0] * T, d[1] + v[1] * T) - s * T  # noqa: E731
    grid = np.linspace(0.0, 1e4, 200001)
    vals = np.hypot(d[0] + v[0] * grid, d[1] + v[1] * grid) - s * grid
    sign = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))
    if sign.size == 0:
        return math.inf
    i = int(sign[0])
    return brentq(f, grid[i], grid[i + 1], xtol=1e-12)


def test_intercept_time_matches_root_finding():
    rng = np.random.default_rng(7)
    for _ in range(200):
        d = tuple(rng.uniform(-800, 800, 2))
        v = tuple(rng.normal(0, 1.0, 2))
        s = float(rng.uniform(1.5, 10))
        assert_allclose(intercept_time(d, v, s), _brute_intercept(d, v, s), rtol=1e-9)


def test_intercept_time_target_faster_cases():
    # Faster target running away: never; faster target coming head-on: meets at d/(s+|v|).
    assert intercept_time((100.0, 0.0), (5.0, 0.0), 2.0) == math.inf
    assert_allclose(intercept_time((100.0, 0.0), (-5.0, 0.0), 2.0), 100.0 / 7.0)
    assert_allclose(intercept_time((100.0, 0.0), (-2.0, 0.0), 2.0), 25.0)  # equal speeds


def test_parallel_navigation_satisfies_eqs_23_to_26():
    rng = np.random.default_rng(3)
    for _ in range(200):
        g = rng.uniform(-500, 500, 2)
        x_t = rng.uniform(-500, 500, 2)
        v_t = rng.normal(0, 1.0, 2)
        s = float(rng.uniform(2, 10)) + float(np.hypot(*v_t))  # faster than the target
        (ux, uy), ttg = parallel_navigation(tuple(g), tuple(x_t), tuple(v_t), s)
        d = x_t - g  # eq. 21
        dd = v_t - np.array([ux, uy])  # eq. 22
        assert_allclose(math.hypot(ux, uy), s, rtol=1e-12)  # |v_g| is the UGV's speed
        assert abs(d[0] * dd[1] - d[1] * dd[0]) <= 1e-9 * np.linalg.norm(d) * s  # eq. 23
        assert d @ dd < 0  # eq. 24
        alpha = -(dd @ d) / (d @ d)  # eq. 25: d' = -alpha d
        assert_allclose(dd, -alpha * d, atol=1e-9)
        assert_allclose(ttg, 1.0 / alpha, rtol=1e-12)
        # The time to go is the analytic minimum interception time.
        assert_allclose(ttg, intercept_time(tuple(d), tuple(v_t), s), rtol=1e-9)


def test_navigation_meets_constant_velocity_target_at_minimum_time():
    g = (0.0, 0.0)
    x_t = np.array([600.0, 250.0])
    v_t = np.array([-0.4, 0.9])
    s = 5.0
    T = intercept_time(tuple(x_t), tuple(v_t), s)
    dt = 1.0
    t = 0.0
    pos = g
    while True:
        p = x_t + v_t * t
        nxt, _, ttg = navigation_step(pos, tuple(p), tuple(v_t), s, dt)
        if ttg < dt:
            t_meet = t + ttg
            break
        pos = nxt
        t += dt
    assert_allclose(t_meet, T, rtol=1e-9)
    (px, py), T2 = intercept_point(g, tuple(x_t), tuple(v_t), s)
    assert_allclose((px, py), x_t + v_t * T, rtol=1e-9)
    assert_allclose(nxt, x_t + v_t * (t + dt), atol=1e-9)  # then it stays on the target


def test_uncatchable_target_is_pursued():
    (ux, uy), ttg = parallel_navigation((0.0, 0.0), (100.0, 0.0), (6.0, 0.0), 5.0)
    assert ttg == math.inf
    assert_allclose((ux, uy), (5.0, 0.0))


def test_at_target():
    assert intercept_time((0.0, 0.0), (1.0, 0.0), 5.0) == 0.0
    (ux, uy), ttg = parallel_navigation((3.0, 4.0), (3.0, 4.0), (1.0, 0.0), 5.0)
    assert ttg == 0.0 and (ux, uy) == (1.0, 0.0)


def test_faster_closing_target_is_met_at_the_earlier_time():
    """A target faster than the UGV but coming its way can be met at two times; eq. 25 then
    has two positive alphas and parallel navigation takes the larger, the earlier meeting
    (the minimum-time interception), still satisfying eqs. 23-26."""
    rng = np.random.default_rng(11)
    n = 0
    while n < 40:
        d = rng.uniform(-600, 600, 2)
        s = float(rng.uniform(1.0, 5.0))
        v_t = -d / np.linalg.norm(d) * rng.uniform(1.05, 3.0) * s
        v_t = v_t + rng.normal(0.0, 0.3 * s, 2)  # mostly closing, a little across
        if np.hypot(*v_t) <= s * 1.01 or d @ v_t >= 0:
            continue
        T = _brute_intercept(tuple(d), tuple(v_t), s)
        if not math.isfinite(T):
            continue
        n += 1
        (ux, uy), ttg = parallel_navigation((0.0, 0.0), tuple(d), tuple(v_t), s)
        assert_allclose(ttg, T, rtol=1e-9)
        assert_allclose(math.hypot(ux, uy), s, rtol=1e-12)
        dd = v_t - np.array([ux, uy])
        assert abs(d[0] * dd[1] - d[1] * dd[0]) <= 1e-9 * np.linalg.norm(d) * np.linalg.norm(dd)
        assert d @ dd < 0
        assert_allclose(intercept_time(tuple(d), tuple(v_t), s), T, rtol=1e-9)
