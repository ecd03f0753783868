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


def assert_table_at_its_nodes(rng, curves, radius):
    """``radius(theta, t, p)`` gives the table's own value at 50 random nodes of it."""
    i = rng.integers(0, curves.times_s.size, 50)
    j = rng.integers(0, curves.percentiles.size, 50)
    k = rng.integers(0, curves.bearings_rad.size, 50)
    assert_allclose(radius(curves.bearings_rad[k], curves.times_s[i], curves.percentiles[j]),
                    curves.radius_m[i, j, k], rtol=1e-12)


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
    out = {}
    for record, rule in ((False, 'batch'), (True, 'batch'), (False, 'interpolated')):
        kw = dict(dtheta=0.07, t_limit=t_limit, constraint=constraint, record=record,
                  limit_effort=rule)
        a = out[record, rule] = simulate_lanes(curves, lanes, **kw)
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
    # (with the interpolated effort at the limit).
    one = simulate_lanes(curves, lanes.take(np.array([4])), dtheta=0.07, t_limit=t_limit[4],
                         constraint=constraint, limit_effort='interpolated')
    assert_allclose(one['e_at_limit'][0], out[False, 'interpolated']['e_at_limit'][4],
                    rtol=1e-12)
    if constraint:
        assert any(p[:, 5].any() for p in out[True, 'batch']['path'])  # eq. 14 did bind somewhere


@pytest.mark.parametrize('uniform', [True, False])
def test_compiled_radius_equals_the_numpy_reference(uniform):
    from wisar_coordinator.planning.curveops import ops_for

    rng = np.random.default_rng(40 + uniform)
    for curves in (ragged_curves(rng, uniform=uniform),
                   ragged_curves(rng, uniform=uniform, nt=1)):
        ops = ops_for(curves)
        t0, t1 = float(curves.times_s[0]), float(curves.times_s[-1])
        n = 20000
        th = np.concatenate([rng.uniform(-20.0, 20.0, n), rng.integers(-80, 80, 200) * ops.dth])
        t = np.concatenate([rng.uniform(t0 - 300.0, t1 + 300.0, n), [np.inf, -np.inf],
                            curves.times_s[rng.integers(0, curves.times_s.size, 198)]])
        p = np.concatenate([rng.uniform(-10.0, 110.0, n), [np.inf, -np.inf],
                            curves.percentiles[rng.integers(0, curves.percentiles.size, 198)]])
        assert_array_equal(ops.radius(th, t, p), ops.radius_reference(th, t, p))
        # broadcasting (as the planners' bearing scans call it) and a single point
        a = ops.radius(th[:30, None], t[:30, None], p[None, :7])
        assert a.shape == (30, 7)
        assert_array_equal(a, ops.radius_reference(th[:30, None], t[:30, None], p[None, :7]))
        assert ops.radius(1.0, t0, 50.0) == ops.radius_reference(1.0, t0, 50.0)
        assert_table_at_its_nodes(rng, curves, ops.radius)
        assert np.isnan(ops.radius(np.array([np.nan, np.inf, 1.0, 1.0]),
                                   np.array([t0, t0, np.nan, t0]),
                                   np.array([50.0, 50.0, 50.0, np.nan]))).all()


def _curve_radius_by_hand(curves, theta, t, p):
    """One point of the curve table's trilinear look-up, written out with float64 scalars
    in the order of the formula: linear in bearing, then in percentile, then in time."""
    f64 = np.float64
    ts, ps, T = curves.times_s, curves.percentiles, curves.radius_m
    nb = curves.bearings_rad.size
    u = np.mod(f64(theta), f64(2 * np.pi)) / (f64(2 * np.pi) / nb)
    k = min(int(np.floor(u)), nb - 1)
    h = u - k

    def cell(grid, x):
        if grid.size == 1:
            return 0, 0, f64(0.0)
        x = min(max(f64(x), grid[0]), grid[-1])
        i = min(max(int(np.searchsorted(grid, x, side='right')) - 1, 0), grid.size - 2)
        return i, i + 1, (x - grid[i]) / (grid[i + 1] - grid[i])

    i0, i1, f = cell(ts, t)
    j0, j1, g = cell(ps, p)

    def at(i, j):
        return (1 - h) * T[i, j, k] + h * T[i, j, (k + 1) % nb]

    r0 = (1 - g) * at(i0, j0) + g * at(i0, j1)
    r1 = (1 - g) * at(i1, j0) + g * at(i1, j1)
    return (1 - f) * r0 + f * r1


@pytest.mark.parametrize('uniform', [True, False])
def test_curve_radius_of_broadcast_arguments_is_the_radius_of_each_element(uniform):
    """IsoCurves.radius works out each argument's indices on its own shape and broadcasts
    only the look-ups: bit for bit the formula worked out point by point, for broadcast and
    for full arguments, and the table's values at its nodes."""
    from wisar_coordinator.planning.curveops import ops_for

    rng = np.random.default_rng(60 + uniform)
    for curves in (ragged_curves(rng, uniform=uniform),
                   ragged_curves(rng, uniform=uniform, nt=1)):
        t0, t1 = float(curves.times_s[0]), float(curves.times_s[-1])
        th = np.concatenate([rng.uniform(-20.0, 20.0, 9), curves.bearings_rad[[0, 5, -1]]])
        t = np.concatenate([rng.uniform(t0 - 300.0, t1 + 300.0, 5), curves.times_s[[0, -1]]])
        p = np.concatenate([rng.uniform(-10.0, 110.0, 6), [0.0, 100.0]])
        a = curves.radius(th[:, None, None], t[None, :, None], p[None, None, :])
        assert a.shape == (12, 7, 8)
        one = np.array([[[_curve_radius_by_hand(curves, x, y, z) for z in p] for y in t]
                         for x in th])
        assert_array_equal(a, one)
        full = np.broadcast_arrays(th[:, None, None], t[None, :, None], p[None, None, :])
        assert_array_equal(curves.radius(*full), one)
        assert_array_equal(curves.radius(th, t[2], p[3]), one[:, 2, 3])
        assert curves.radius(th[1], t[2], p[3]) == one[1, 2, 3]
        # the same surface as the planners' look-up, and the table at its nodes
        assert_allclose(a, ops_for(curves).radius_reference(*full), rtol=1e-12, atol=1e-9)
        assert_table_at_its_nodes(rng, curves, curves.radius)


@pytest.mark.parametrize('uniform', [True, False])
def test_mean_radius_is_the_mean_of_the_radius_over_the_tables_bearings(uniform):
    """IsoCurves.mean_radius blends the table's means over bearing: the mean of the radius
    at every bearing of the table, for times and percentiles inside and outside the table,
    broadcast against each other."""
    rng = np.random.default_rng(70 + uniform)
    for curves in (ragged_curves(rng, uniform=uniform),
                   ragged_curves(rng, uniform=uniform, nt=1)):
        t0, t1 = float(curves.times_s[0]), float(curves.times_s[-1])
        t = np.concatenate([rng.uniform(t0 - 300.0, t1 + 300.0, 5), curves.times_s[[0, -1]]])
        p = np.concatenate([rng.uniform(-10.0, 110.0, 6), [0.0, 100.0]])
        got = curves.mean_radius(t[:, None], p[None, :])
        assert got.shape == (7, 8)
        want = [[np.mean([_curve_radius_by_hand(curves, th, y, z)
                          for th in curves.bearings_rad]) for z in p] for y in t]
        assert_allclose(got, want, rtol=1e-12)
        assert curves.mean_radius(t[1], p[2]) == pytest.approx(want[1][2], rel=1e-12)


def test_effort_at_the_limit_is_interpolated_within_the_last_step():
    curves = analytic_curves()
    lanes = random_lanes(np.random.default_rng(5), curves, 6)
    lanes.emap = EffortMap([()] * 6)  # no bands: the effort coordinate is the percentile
    lanes.e = np.maximum(lanes.e_end - 30.0, 0.0)
    lanes.C = np.full(6, 0.05)  # too slow to finish by t_limit
    for fn in (simulate_lanes, simulate_lanes_reference):
        r = fn(curves, lanes, dtheta=0.07, t_limit=3000.0, record=True, constraint=False,
               limit_effort='interpolated')
        crossing = 0
        for m, path in enumerate(r['path']):
            if path[-1, 0] > 3000.0:
                crossing += 1
                assert_allclose(r['e_at_limit'][m], np.interp(3000.0, path[:, 0], path[:, 4]),
                                rtol=1e-12)
                assert r['e_at_limit'][m] < path[-1, 4]
        assert crossing >= 3
        # The planners' rule: the lanes that stop first, while every lane is still stepping,
        # take the effort at the end of the step that crosses t_limit; the others interpolate.
        b = fn(curves, lanes, dtheta=0.07, t_limit=3000.0, record=True, constraint=False)
        first = b['steps'] == b['steps'].min()
        assert 0 < first.sum() < 6
        for m, path in enumerate(b['path']):
            if path[-1, 0] > 3000.0:
                want = path[-1, 4] if first[m] else np.interp(3000.0, path[:, 0], path[:, 4])
                assert_allclose(b['e_at_limit'][m], want, rtol=1e-12)
    with pytest.raises(ValueError, match='limit_effort'):
        simulate_lanes(curves, lanes, dtheta=0.07, t_limit=3000.0, limit_effort='linear')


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


# ---------------------------------------------------------------------------------------------
# AM-2 keeps its belief across a re-plan


def _am2_replan_case():
    from engine_fixtures import context, small_scenario
    from wisar_coordinator.planning import plan_team

    ctx = context(small_scenario(uavs=2, ugvs=2, method='am2', start_s=3600, end_s=5400))
    plan = ctx.team_plan('am2')
    t1 = 4200.0
    keep = ['uav_2', 'ugv_1', 'ugv_2']  # uav_1 is lost
    pos = {n: tuple(plan.trajectories[n].position_at(t1)) for n in keep}
    kw = dict(method='am2', t_start_s=t1, positions=pos, vehicles=keep,
              rng=ctx.plan_rng('am2'))
    kept = plan_team(ctx.scenario, ctx.curves, ctx.terrain, previous=plan, **kw)
    fresh = plan_team(ctx.scenario, ctx.curves, ctx.terrain, **kw)
    return ctx, plan, t1, kept, fresh


def test_am2_replan_carries_the_belief_on():
    ctx, plan, t1, kept, fresh = _am2_replan_case()
    b0 = plan.state
    assert kept.info['belief_kept'] and not fresh.info['belief_kept']
    w = b0.weights_at(t1)
    assert 0.0 < w.mean() < 0.98  # some mass was cleared by t1
    assert_allclose(kept.info['belief_mass_start'], w.mean())
    assert fresh.info['belief_mass_start'] == 1.0
    b1 = kept.state
    # The same particles, at the same places on the same grid from t1 on, and what was
    # swept before t1 is still swept (at the same times).
    assert b1.times_s[0] == t1 and np.all(np.isin(b1.times_s[1:], b0.times_s))
    j = np.searchsorted(b0.times_s, b1.times_s[1:])
    assert_array_equal(b1.paths[:, 1:], b0.paths[:, j])
    early = b0.swept_s <= t1
    assert_array_equal(b1.swept_s[early], b0.swept_s[early])
    assert np.all(b1.swept_s[~early] > t1)


def test_am2_replan_does_not_search_again_what_was_cleared():
    from wisar_coordinator.coverage import first_contacts, sample_trajectories

    ctx, plan, t1, kept, fresh = _am2_replan_case()
    b = plan.state
    cleared = b.swept_s <= t1
    cols = (b.times_s >= t1) & (b.times_s <= t1 + 600.0)
    times = b.times_s[cols]
    spec = {v.name: v for v in ctx.vehicles}

    def swept_share(p):
        """Share of the cleared particles and of the others that plan ``p`` sweeps in the
        600 s after the re-plan (on the previous belief's particles)."""
        names = list(p.trajectories)
        vxy = sample_trajectories([p.trajectories[n] for n in names], times)
        k, _ = first_contacts(vxy, b.paths[:, cols], np.array([spec[n].radius_m for n in names]),
                              target_visible=b.visible[:, cols],
                              visibility_applies=np.array([spec[n].kind == 'uav'
                                                           for n in names]))
        hit = (k >= 0).any(axis=1)
        return hit[cleared].mean(), hit[~cleared].mean()

    again_kept, new_kept = swept_share(kept)
    again_fresh, new_fresh = swept_share(fresh)
    # With the belief kept the team goes for the mass still there; a fresh belief sends it
    # back over what it has just cleared.
    assert again_kept < 0.5 * again_fresh
    assert new_kept > new_fresh


def test_swept_since_is_the_first_sweep_of_a_dense_check():
    from types import SimpleNamespace

    from engine_fixtures import small_scenario
    from wisar_coordinator.planning.evaluate import swept_since
    from wisar_msgs_py.types import Trajectory

    sc = small_scenario(uavs=1, ugvs=1, method='am2')
    rng = np.random.default_rng(11)
    ts = np.arange(0.0, 301.0, 10.0)
    # A UAV flying east at 50 m/s, a UGV standing still, particles wandering near either.
    prev = SimpleNamespace(t_start_s=0.0, trajectories={
        'uav_1': Trajectory([0.0, 300.0], [[-7500.0, 0.0], [7500.0, 0.0]]),
        'ugv_1': Trajectory([0.0, 300.0], [[300.0, 2000.0], [300.0, 2000.0]])})
    start = rng.uniform([-6000.0, -120.0], [6000.0, 260.0], (400, 2))
    vel = rng.normal(0.0, 1.5, (400, 2))
    # Five particles that walk past the UGV only, far from the UAV's line.
    start[:5] = [[300.0 + 40.0 * i, 2000.0 - 30.0] for i in range(5)]
    vel[:5] = [[-0.4 * i, 0.3] for i in range(5)]
    parts = start[:, None] + vel[:, None] * ts[None, :, None]
    got = swept_since(sc, prev, ts, parts, None)
    # Dense check: 0.05 s samples of every interval (both move linearly within it).
    fine = np.arange(0.0, 300.0 + 1e-9, 0.05)
    px = np.stack([np.interp(fine, ts, parts[i, :, 0]) for i in range(400)])
    py = np.stack([np.interp(fine, ts, parts[i, :, 1]) for i in range(400)])
    want = np.full(400, np.inf)
    for name, r in (('uav_1', 30.0), ('ugv_1', 5.0)):
        v = prev.trajectories[name].position_at(fine)
        inside = np.hypot(px - v[:, 0], py - v[:, 1]) <= r
        first = np.where(inside.any(axis=1), fine[inside.argmax(axis=1)], np.inf)
        want = np.minimum(want, first)
    hit = np.isfinite(want)
    assert 30 < hit.sum() < 370
    assert_array_equal(np.isfinite(got), hit)
    assert_allclose(got[hit], want[hit], atol=0.06)  # the first contact, within a dense step
    assert np.isfinite(got[:5]).sum() >= 3  # the UGV's


def test_am2_clue_replan_starts_without_what_the_team_swept_since_the_clue():
    from engine_fixtures import context, small_scenario
    from wisar_coordinator.motion import simulate_paths
    from wisar_coordinator.planning import plan_team

    base = context(small_scenario(uavs=2, ugvs=2, method='am2', start_s=3600, end_s=5400))
    plan = base.team_plan('am2')
    t_clue, age = 4200.0, 300.0
    spot = [float(c) for c in plan.trajectories['uav_1'].position_at(t_clue - 150.0)]
    ctx = context(small_scenario(uavs=2, ugvs=2, method='am2', start_s=3600, end_s=5400,
                                 clues=[{'t_s': t_clue, 'position': spot, 'age_s': age}]))
    curves = ctx.curves_at(1)
    names = list(plan.trajectories)
    pos = {n: tuple(plan.trajectories[n].position_at(t_clue)) for n in names}
    kw = dict(method='am2', t_start_s=t_clue, positions=pos, vehicles=names,
              rng=ctx.plan_rng('am2'))
    fresh = plan_team(ctx.scenario, curves, ctx.terrain, **kw)
    after = plan_team(ctx.scenario, curves, ctx.terrain, previous=plan, **kw)
    assert fresh.info['belief_mass_start'] == 1.0 and not after.info['belief_kept']
    # Independent estimate: other walkers from the clue, checked against the plan's vehicles
    # at 0.2 s samples over the clue's age (a UAV moves 10 m between them, 30 m wide).
    rng = np.random.default_rng(5)
    fine = np.arange(t_clue - age, t_clue + 1e-9, 0.2)
    walk = simulate_paths(ctx.scenario.target.model, None, 3000, fine - (t_clue - age), rng,
                          start_xy=tuple(spot), lkp=tuple(spot)).astype(np.float32)
    spec = {v.name: v for v in ctx.vehicles}
    swept = np.zeros(3000, bool)
    for n in names:
        v = plan.trajectories[n].position_at(fine).astype(np.float32)
        swept |= (np.hypot(walk[..., 0] - v[:, 0], walk[..., 1] - v[:, 1])
                  <= spec[n].radius_m).any(axis=1)
    assert swept.mean() > 0.1
    assert after.info["belief_mass_start"] == pytest.approx(1.0 - swept.mean(), abs=0.03)


# ---------------------------------------------------------------------------------------------
# numba's cache folder


def _numba_cache_dir(tmp_path, env_extra, deny_writes):
    import os
    import subprocess
    import sys

    code = ('import os\n'
            + ('os.access = lambda *a, **k: False\n' if deny_writes else '')
            + 'import wisar_coordinator.jit as j, numba\n'
            + 'print(os.environ.get("NUMBA_CACHE_DIR", "")); print(numba.config.CACHE_DIR)\n')
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env['WISAR_CACHE_DIR'] = str(tmp_path / 'wisar')
    env.update(env_extra)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True).stdout.split('\n')
    return out[0], out[1]


def test_numba_caches_in_the_project_cache_when_the_package_is_read_only(tmp_path):
    env_var, cfg = _numba_cache_dir(tmp_path, {}, deny_writes=True)
    assert env_var == cfg == str(tmp_path / 'wisar' / 'numba')
    # A writable package keeps numba's own choice (beside the source); a folder the user
    # set is left alone.
    assert _numba_cache_dir(tmp_path, {}, deny_writes=False) == ('', '')
    mine = str(tmp_path / 'mine')
    assert _numba_cache_dir(tmp_path, {'NUMBA_CACHE_DIR': mine}, deny_writes=True) == (mine, mine)


def test_am2_belief_drops_exactly_the_particles_a_footprint_swept():
    """Every particle's swept time in an AM-2 plan's belief, worked out here by sampling each
    decision step densely: the first step at whose end some vehicle's footprint has come
    within its radius of the particle (both moving linearly over the step), where a UAV only
    sees the particle outside the trees (judged at the end of the step nearer the contact).
    Particles within 1 % of a radius, or with a contact near the step's middle, are left
    out as too close to call by sampling."""
    from engine_fixtures import context, small_scenario, tree_terrain

    sc = small_scenario(uavs=2, ugvs=2, method='am2', start_s=3600, end_s=4200)
    ctx = context(sc, terrain=tree_terrain(-3000.0, 200.0, -3000.0, 3000.0))
    plan = ctx.team_plan('am2')
    b = plan.state
    spec = {v.name: v for v in ctx.vehicles}
    names = list(plan.trajectories)
    dec = b.times_s[b.times_s <= sc.end_s + 1e-9]
    s = np.linspace(0.0, 1.0, 401)
    want = np.full(b.paths.shape[0], np.inf)
    unsure = np.zeros(b.paths.shape[0], bool)
    for k in range(dec.size - 1):
        ta, tb = dec[k], dec[k + 1]
        step = b.paths[:, k + 1] - b.paths[:, k]
        p = b.paths[:, k][:, None] + s[None, :, None] * step[:, None]
        for n in names:
            tr = plan.trajectories[n]
            a = tr.position_at(ta) + s[:, None] * (tr.position_at(tb) - tr.position_at(ta))
            d = np.hypot(*(p - a[None]).transpose(2, 0, 1))  # (P, len(s))
            r = spec[n].radius_m
            close = d <= r
            hit = close.any(axis=1)
            first = np.where(hit, s[np.argmax(close, axis=1)], np.nan)
            unsure |= np.abs(d.min(axis=1) - r) < 0.01 * r
            if spec[n].kind == 'uav':
                unsure |= hit & (np.abs(first - 0.5) < 0.02)
                seen = np.where(first > 0.5, b.visible[:, k + 1], b.visible[:, k])
                hit &= seen
            want[hit & (want > tb)] = tb
    got = b.swept_s
    sure = ~unsure
    assert sure.sum() > 0.95 * got.size
    assert np.isfinite(want[sure]).sum() > 50  # a good many particles were swept
    hidden = ~b.visible[:, :dec.size].all(axis=1)
    assert (hidden & np.isfinite(want) & sure).sum() > 5  # some of them in and out of trees
    assert_array_equal(got[sure], want[sure])
