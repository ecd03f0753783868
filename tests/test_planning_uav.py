"""UAV range planner (eqs. 9-14) on analytic curves."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planning_fixtures import analytic_curves, curve_normal, rate_mps
from wisar_coordinator.planning.curveops import ops_for
from wisar_coordinator.planning.uav_range import (UavRangeOptions, plan_uav_range,
                                                  plan_uav_ranges, skip_bands, transit)


@pytest.fixture(scope='module')
def circles():
    return analytic_curves()


@pytest.fixture(scope='module')
def ellipses():
    return analytic_curves(ellipticity=0.3)


def test_curveops_match_isocurves(ellipses):
    rng = np.random.default_rng(0)
    ops = ops_for(ellipses)
    th = rng.uniform(-7, 14, 500)
    t = rng.uniform(-100, 13000, 500)
    p = rng.uniform(-5, 105, 500)
    assert_allclose(ops.radius(th, t, p), ellipses.radius(th, t, p), rtol=1e-12, atol=1e-9)
    tt = rng.uniform(100, 11000, 40)
    pp = rng.uniform(0, 100, 40)
    assert_allclose(ops.length(tt, pp), ellipses.length(tt, pp), rtol=2e-3)
    px, py = rng.uniform(-9000, 9000, (2, 500))
    assert_allclose(ops.percentile_of(px, py, t), ellipses.percentile_of(np.stack([px, py], -1), t),
                    atol=1e-9)
    # eq. 11 solved exactly: the UAV covers the distance to the destination in dt.
    x0 = rng.uniform(-3000, 3000, 500)
    y0 = rng.uniform(-3000, 3000, 500)
    v = rng.uniform(20, 100, 500)
    dt = ops.intercept_time(th, p, x0, y0, t, v)
    dest = ellipses.point(th, t + dt, p)
    assert_allclose(v * dt, np.hypot(dest[:, 0] - x0, dest[:, 1] - y0), rtol=1e-9, atol=1e-6)


def _reach(res, curves, t_end, p_end):
    tr = res.trajectory
    assert abs(tr.t_end - t_end) <= 0.01 * (t_end - tr.t_start)
    p_last = float(curves.percentile_of(tr.xy[-1], tr.t_end))
    assert abs(p_last - p_end) <= 1.0


def test_reaches_p_end_at_t_end(circles):
    o = UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=7200, target_speed_max_mps=1.39)
    res = plan_uav_range(circles, (0.0, 0.0), 3600.0, o)
    assert res.success, res.message
    _reach(res, circles, 7200.0, 100.0)
    assert abs(res.t_finish_s - 7200.0) < 1e-3 * 3600  # the tolerance it is built to
    # Constant speed along every leg (the UAV always flies at its maximum speed).
    tr = res.trajectory
    seg = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
    assert_allclose(seg, 50.0, rtol=1e-6)


def test_equal_effort_percentile_per_radian(ellipses):
    o = UavRangeOptions(speed_mps=60, radius_m=30, t_end_s=9000, p_start_pct=20,
                        p_end_pct=80, target_speed_max_mps=1.2)
    res = plan_uav_range(ellipses, (0.0, 0.0), 6000.0, o)
    assert res.success, res.message
    k0 = res.sweep_start_index
    xy, t = res.trajectory.xy[k0:], res.trajectory.t[k0:]
    # Percentile and bearing from the curves themselves, not from the planner's schedule.
    p = ellipses.percentile_of(xy, t)
    th = np.unwrap(ellipses.bearing_of(xy))
    free = ~res.constrained[1:]
    dp, dth = np.diff(p)[free], np.diff(th)[free]
    rate = dp / dth
    assert free.sum() > 100
    assert_allclose(rate, res.C, rtol=0.05)
    # Over whole revolutions the advance is C * 2 pi.
    assert_allclose((p[-1] - p[0]) / (th[-1] - th[0]), res.C, rtol=0.05)
    assert_allclose(p[-1] - p[0], 60.0, atol=1.0)


def test_pseudo_redundant_constraint_holds():
    # Early in the search the curves are short (and the 0 % curve is the LKP), so eq. 14
    # binds on the inner curves and not on the outer ones.
    circles = analytic_curves(rate0_mps=0.0)
    o = UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=2700, p_start_pct=0,
                        p_end_pct=100, target_speed_max_mps=1.39)
    res = plan_uav_range(circles, (0.0, 0.0), 900.0, o)
    assert res.success, res.message
    k0 = res.sweep_start_index
    xy, t = res.trajectory.xy[k0:], res.trajectory.t[k0:]
    cons = np.flatnonzero(res.constrained[1:]) + 1  # points reached by a constrained step
    assert cons.size >= 5
    x0, x1 = xy[cons - 1], xy[cons]
    vel = (x1 - x0) / (t[cons] - t[cons - 1])[:, None]
    th0 = np.unwrap(circles.bearing_of(xy))[cons - 1]
    th1 = th0 + np.diff(np.unwrap(circles.bearing_of(xy)))[cons - 1]
    p0 = circles.percentile_of(x0, t[cons - 1])
    # Normal to the chord of the UAV's current curve over the step, from IsoCurves.point.
    c0 = circles.point(th0, t[cons - 1], p0)
    c1 = circles.point(th1, t[cons - 1], p0)
    tang = (c1 - c0) / np.hypot(*(c1 - c0).T)[:, None]
    nx, ny = tang[:, 1], -tang[:, 0]
    # On these smooth curves that is within a step's turn of the normal at the point.
    px, py = curve_normal(circles, th0, t[cons - 1], p0)
    assert np.all(px * nx + py * ny > np.cos(0.06))
    v_perp = vel[:, 0] * nx + vel[:, 1] * ny
    length = circles.length(t[cons - 1], p0)
    v_min = 2 * 30 * 50 / length - 1.39
    bound = np.minimum(v_min, 0.95 * 50)
    assert np.all(v_perp >= bound - 0.02 * 50)
    # An unconstrained step would have moved out more slowly than the bound.
    assert np.all(np.nan_to_num(res.v_perp_min_mps[cons]) > 0)
    assert (~res.constrained).sum() > 100
    _reach(res, circles, 2700.0, 100.0)


def test_brentq_steps_match_exact(circles):
    base = dict(speed_mps=50, radius_m=30, t_end_s=4400, p_start_pct=30, p_end_pct=45,
                target_speed_max_mps=1.39)
    a = plan_uav_range(circles, (500.0, -200.0), 4000.0, UavRangeOptions(**base))
    b = plan_uav_range(circles, (500.0, -200.0), 4000.0,
                       UavRangeOptions(**base, step_solver='brentq'))
    assert a.success and b.success
    assert_allclose(a.C, b.C, rtol=1e-6)
    assert len(a.trajectory) == len(b.trajectory)
    assert_allclose(a.trajectory.xy, b.trajectory.xy, atol=1e-3)


def test_replan_from_anywhere_and_skip_curves(circles):
    o = UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=7200, p_start_pct=40,
                        p_end_pct=90, skip_curves_pct=(50, 70), skip_halfwidth_m=60,
                        target_speed_max_mps=1.39)
    start = (3000.0, -2500.0)
    res = plan_uav_range(circles, start, 5000.0, o)
    assert res.success, res.message
    tr = res.trajectory
    assert_allclose(tr.xy[0], start)
    assert tr.t_start == 5000.0
    # It reaches the 40 % curve first, by a straight leg at full speed.
    k0 = res.sweep_start_index
    assert k0 == 1
    assert abs(float(circles.percentile_of(tr.xy[k0], tr.t[k0])) - 40) < 0.2
    assert_allclose(np.hypot(*(tr.xy[k0] - tr.xy[0])) / (tr.t[k0] - tr.t[0]), 50.0, rtol=1e-6)
    # No sweep point dwells inside a skipped band.
    p = circles.percentile_of(tr.xy[k0:], tr.t[k0:])
    for lo, hi in res.skip_bands_pct:
        assert hi > lo
        inside = (p > lo + 0.05) & (p < hi - 0.05)
        assert inside.sum() == 0
    assert len(res.skip_bands_pct) == 2
    _reach(res, circles, 7200.0, 90.0)


def test_batched_equals_single(circles):
    opts = [UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=7200, p_start_pct=a,
                            p_end_pct=b, target_speed_max_mps=1.39)
            for a, b in ((0, 48), (48, 78), (78, 100))]
    many = plan_uav_ranges(circles, [((0.0, 0.0), 3600.0, o) for o in opts])
    one = plan_uav_range(circles, (0.0, 0.0), 3600.0, opts[1])
    assert all(r.success for r in many)
    assert_allclose(many[1].C, one.C, rtol=1e-3)
    for r, o in zip(many, opts):
        _reach(r, circles, 7200.0, o.p_end_pct)


def test_unreachable_range_fails_with_message(circles):
    o = UavRangeOptions(speed_mps=5, radius_m=30, t_end_s=3700, p_start_pct=90,
                        p_end_pct=100, target_speed_max_mps=1.39)
    res = plan_uav_range(circles, (0.0, 0.0), 3600.0, o)
    assert not res.success
    assert 'reached only' in res.message or 'cannot' in res.message
    with pytest.raises(ValueError, match='p_start_pct'):
        plan_uav_range(circles, (0, 0), 3600.0,
                       UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=7200,
                                       p_start_pct=60, p_end_pct=50))
    assert math.isfinite(res.trajectory.t_end)


def test_recorded_paths_with_repeated_times_still_make_a_trajectory():
    # A sweep standing on a curve that no longer grows (past the end of the curve table, as
    # after a clue late in the search) records zero-length steps that repeat a time.
    from wisar_coordinator.planning.uav_range import strictly_timed
    from wisar_msgs_py.types import Trajectory
    rows = np.array([[10.0, 0, 0], [11.0, 1, 0], [11.0, 1, 0], [10.5, 9, 9], [12.0, 2, 0]])
    kept = strictly_timed(rows)
    np.testing.assert_array_equal(kept[:, 0], [10.0, 11.0, 12.0])
    np.testing.assert_allclose(Trajectory(kept[:, 0], kept[:, 1:3]).position_at(11.5), [1.5, 0])


def _steps_against_eq14(curves, res, r, v, vt):
    """For every sweep step: the outward speed (along the normal of the chord of the UAV's
    current curve over the step, from IsoCurves.point), the eq. 14 bound computed here in
    closed form, the bearing advance and the planner's flag."""
    k0 = res.sweep_start_index
    xy, t = res.trajectory.xy[k0:], res.trajectory.t[k0:]
    th = np.unwrap(curves.bearing_of(xy))
    x0, x1, t0, dt = xy[:-1], xy[1:], t[:-1], np.diff(t)
    p0 = curves.percentile_of(x0, t0)
    c0 = curves.point(th[:-1], t0, p0)
    c1 = curves.point(th[1:], t0, p0)
    tang = (c1 - c0) / np.maximum(np.hypot(*(c1 - c0).T), 1e-12)[:, None]
    vel = (x1 - x0) / dt[:, None]
    v_perp = vel[:, 0] * tang[:, 1] - vel[:, 1] * tang[:, 0]
    # Eq. 14 with l the length of the UAV's current curve: a circle of radius rate(p) t.
    length = 2 * np.pi * rate_mps(p0, 0.0) * t0
    # The first step leaves the LKP itself (the 0 % curve, of no length): no normal there.
    ok = length > 1.0
    v_min = 2 * r * v / np.where(ok, length, 1.0) - vt
    return v_perp[ok], v_min[ok], np.diff(th)[ok], res.constrained[1:][ok], ok


def test_eq14_from_both_sides():
    """Eq. 14, v_perp_min = 2 r v / l - v_tmax: steps left as eq. 11 made them move out at
    least that fast, and every step the check adjusted moves out at exactly that speed
    (capped at 0.95 v) and holds its heading until the bearing theta0 + dtheta."""
    circles = analytic_curves(rate0_mps=0.0)
    r, v, vt = 30.0, 50.0, 1.39
    o = UavRangeOptions(speed_mps=v, radius_m=r, t_end_s=2700, target_speed_max_mps=vt)
    res = plan_uav_range(circles, (0.0, 0.0), 900.0, o)
    assert res.success, res.message
    v_perp, v_min, dth, cons, ok = _steps_against_eq14(circles, res, r, v, vt)
    assert (~ok).sum() <= 1
    bound = np.minimum(v_min, 0.95 * v)
    # The planner takes l from the polygon through 360 bearings, 1.3e-5 short of the circle.
    tol = 1e-4 * np.abs(bound) + 1e-6 * v
    # The bound the planner reports is eq. 14's.
    assert_allclose(res.v_perp_min_mps[1:][ok], v_min, rtol=1e-4, atol=1e-4)
    # Unconstrained steps: fast enough already.
    assert (~cons).sum() > 100
    assert np.all(v_perp[~cons] >= bound[~cons] - tol[~cons])
    # Constrained steps: exactly the bound, most of them below the 0.95 v cap.
    assert np.count_nonzero(cons & (v_min < 0.95 * v)) >= 5
    assert np.all(np.abs(v_perp[cons] - bound[cons]) <= tol[cons])
    # ...held to the next bearing of the schedule (the last step may be shortened).
    step = min(o.dtheta_rad, 1.0 / res.C)
    inner = cons.copy()
    inner[-1] = False
    assert_allclose(dth[inner], step, rtol=1e-6)


def test_transit_is_the_soonest_interception_of_the_start_curve(ellipses):
    """The UAV reaches its start curve at the bearing it can reach soonest: eq. 11 solved
    here by brentq on a finer grid of bearings than the planner's."""
    from scipy.optimize import brentq
    start, t0, v = (2500.0, -3200.0), 5000.0, 50.0
    for p in (10.0, 40.0, 90.0):
        dt, th, xy = transit(ellipses, start, t0, p, v)

        def T(b):
            f = lambda s: v * s - np.hypot(*(ellipses.point(b, t0 + s, p) - start))  # noqa
            return brentq(f, 0.0, 1e5)

        best = min(T(b) for b in np.linspace(0, 2 * np.pi, 1440, endpoint=False))
        assert best - 1e-6 <= dt <= best * 1.002 + 0.5
        assert_allclose(v * dt, np.hypot(*(np.asarray(xy) - start)), rtol=1e-9)
        assert abs(float(ellipses.percentile_of(np.asarray(xy), t0 + dt)) - p) < 1e-6


def test_skipped_band_is_the_half_width_either_side(circles):
    """A UGV curve p_g is skipped over the radial band +- h about it: on these curves
    dr/dp = 0.009 t m per percent, so the band is p_g +- h / (0.009 t_mid)."""
    bands = skip_bands(circles, (50.0, 70.0), 60.0, 5000.0, 0.0, 100.0)
    w = 60.0 / (0.009 * 5000.0)
    assert_allclose(np.asarray(bands), [[50 - w, 50 + w], [70 - w, 70 + w]], rtol=1e-6)
    o = UavRangeOptions(speed_mps=50, radius_m=30, t_end_s=7200, p_start_pct=40,
                        p_end_pct=90, skip_curves_pct=(50, 70), skip_halfwidth_m=60,
                        target_speed_max_mps=1.39)
    res = plan_uav_range(circles, (0.0, 0.0), 2800.0, o)  # the middle of the plan is 5000 s
    assert_allclose(np.asarray(res.skip_bands_pct), np.asarray(bands), rtol=1e-9)
