"""The planners' optimised kernels against plain reference versions of themselves, on random
inputs (seeded), and the behaviours the speed work relies on."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planning_fixtures import analytic_curves
from wisar_coordinator.curves import IsoCurves
from wisar_coordinator.planning.uav_range import (EffortMap, LaneSpec, UavRangeOptions,
                                                  plan_uav_range, simulate_lanes,
                                                  simulate_lanes_reference)


def ragged_curves(rng, *, uniform=True, nt=40, npc=21, nb=72, lkp=(120.0, -80.0)):
    """A random curve table, monotone in time and percentile, ragged across bearing, like
    the Monte Carlo's; non-uniform time and percentile grids when ``uniform`` is False."""
    if uniform:
        times = 600.0 + 60.0 * np.arange(nt)
        pcts = np.linspace(0.0, 100.0, npc)
    else:
        times = 600.0 + np.cumsum(rng.uniform(20.0, 100.0, nt))
        pcts = np.concatenate([[0.0], np.sort(rng.uniform(1.0, 99.0, npc - 2)), [100.0]])
    bear = 2 * np.pi * np.arange(nb) / nb
    rate = 0.1 + 1.2 * pcts / 100.0
    noise = rng.uniform(0.8, 1.25, (1, npc, nb))
    r = rate[None, :, None] * times[:, None, None] * noise
    r = np.maximum.accumulate(np.maximum.accumulate(r, axis=1), axis=0)
    return IsoCurves(times, pcts, bear, r, lkp)


def random_lanes(rng, curves, L):
    t0 = float(curves.times_s[0])
    th = rng.uniform(-3.0, 9.0, L)
    t = rng.uniform(t0 + 100.0, t0 + 1200.0, L)
    p0 = rng.uniform(0.0, 60.0, L)
    r = curves.radius(th, t, p0)
    # Some lanes skip UGV curves (bands), some do not, some start off their curve.
    bands = [((25.0, 27.0), (55.0, 58.5)) if i % 3 == 1 else ((40.0, 41.0),) if i % 3 == 2
             else () for i in range(L)]
    em = EffortMap(bands)
    e0 = em.e_of(p0)
    e_end = em.e_of(np.minimum(p0 + rng.uniform(3.0, 40.0, L), 100.0))
    off = rng.uniform(0.9, 1.1, L)
    return LaneSpec(x=curves.lkp[0] + off * r * np.cos(th), y=curves.lkp[1] + off * r * np.sin(th),
                    t=t, theta=th, e=e0, e_end=e_end, C=rng.uniform(0.05, 3.0, L),
                    speed=rng.uniform(30.0, 100.0, L), radius=rng.uniform(10.0, 40.0, L),
                    vt_max=rng.uniform(0.5, 2.0, L), emap=em)


@pytest.mark.parametrize('uniform', [True, False])
@pytest.mark.parametrize('constraint', [True, False])
def test_compiled_sweep_equals_the_numpy_reference(uniform, constraint):
    rng = np.random.default_rng(20 + 2 * uniform + constraint)
    curves = ragged_curves(rng, uniform=uniform)
    lanes = random_lanes(rng, curves, 9)
    t_limit = rng.uniform(2000.0, float(curves.times_s[-1]) + 300.0, 9)
    for record in (False, True):
        kw = dict(dtheta=0.07, t_limit=t_limit, constraint=constraint, record=record)
        a = simulate_lanes(curves, lanes, **kw)
        b = simulate_lanes_reference(curves, lanes, **kw)
        assert_array_equal(a['steps'], b['steps'])
        assert a['steps'].min() > 5
        for key in ('t_finish', 'x', 'y', 't', 'theta', 'e', 'e_at_limit'):
            assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-9, err_msg=key)
        if record:
            assert len(a['path']) == len(b['path']) == 9
            for pa, pb in zip(a['path'], b['path']):
                assert_allclose(pa, pb, rtol=1e-12, atol=1e-9)
    # The lanes are independent: one lane alone gives what it gives in the batch.
    one = simulate_lanes(curves, lanes.take(np.array([4])), dtheta=0.07, t_limit=t_limit[4],
                         constraint=constraint)
    assert_allclose(one['e_at_limit'][0], a['e_at_limit'][4], rtol=1e-12)
    if constraint:
        assert any(p[:, 5].any() for p in a['path'])  # eq. 14 did bind somewhere


def test_effort_at_the_limit_is_interpolated_within_the_last_step():
    curves = analytic_curves()
    lanes = random_lanes(np.random.default_rng(5), curves, 6)
    lanes.emap = EffortMap([()] * 6)  # no bands: the effort coordinate is the percentile
    lanes.e = np.maximum(lanes.e_end - 30.0, 0.0)
    lanes.C = np.full(6, 0.05)  # too slow to finish by t_limit
    for fn in (simulate_lanes, simulate_lanes_reference):
        r = fn(curves, lanes, dtheta=0.07, t_limit=3000.0, record=True, constraint=False)
        crossing = 0
        for m, path in enumerate(r['path']):
            if path[-1, 0] > 3000.0:
                crossing += 1
                assert_allclose(r['e_at_limit'][m], np.interp(3000.0, path[:, 0], path[:, 4]),
                                rtol=1e-12)
                assert r['e_at_limit'][m] < path[-1, 4]
        assert crossing >= 3


def test_a_sweep_that_ends_early_rides_its_end_curve():
    # Small young curves: eq. 14 pushes the sweep out so fast that it is done at once
    # whatever C, and the UAV then rides its end curve at full speed until t_end.
    curves = analytic_curves(t0_s=0.0)
    o = UavRangeOptions(speed_mps=60.0, radius_m=30.0, t_end_s=2400.0, p_start_pct=0.0,
                        p_end_pct=30.0, target_speed_max_mps=1.2)
    r = plan_uav_range(curves, (0.0, 0.0), 600.0, o)
    assert r.success and 'rides the 30% curve' in r.message
    tr = r.trajectory
    ride = tr.t > r.t_finish_s + 1.0
    assert ride.sum() > 50
    xy = tr.xy[ride]
    # On its curve, going round, at its speed.
    rad = np.hypot(xy[:, 0], xy[:, 1])
    assert_allclose(rad, curves.radius(np.arctan2(xy[:, 1], xy[:, 0]), tr.t[ride], 30.0),
                    rtol=0.01)
    turn = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
    assert turn[-1] - turn[0] > 2 * math.pi
    seg = np.hypot(*np.diff(xy, axis=0).T) / np.diff(tr.t[ride])
    assert_allclose(np.median(seg), 60.0, rtol=0.02)
