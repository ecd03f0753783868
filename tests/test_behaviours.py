"""The world's sensors, the vehicle behaviours and the coordinator's decisions, driven through
the control-step pipeline (paper Sections 2.1, 4.2 and 4.3)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from engine_fixtures import (HandPlan, circle, context, hold, ring_plan, small_scenario,
                             static_paths, straight_paths, tree_terrain)
from wisar_agents.guidance import intercept_time
from wisar_agents.uav import UavBehaviour, rejoin_plan
from wisar_agents.ugv import UgvBehaviour
from wisar_coordinator.coverage import first_contacts, segment_contact
from wisar_coordinator.decisions import Coordinator
from wisar_msgs_py.mission import Command, Identification, Observation, Report, Sighting
from wisar_msgs_py.types import Trajectory
from wisar_sim.engine import run_mission
from wisar_sim.world import World, contact_pair


def _types(result):
    return [e.type for e in result.events]


# ----------------------------------------------------------------------------- world


def test_swept_detection_catches_what_a_point_check_misses():
    ctx = context(small_scenario(uavs=1, ugvs=1))
    target = (1000.0, 20.0)
    world = World(ctx, target_paths=static_paths(ctx, [target]))
    a0, a1 = (880.0, 0.0), (1120.0, 0.0)  # a fast UAV passes 20 m from the target
    for p in (a0, a1):  # neither end of the step is within the 30 m disk
        assert math.hypot(p[0] - target[0], p[1] - target[1]) > 30.0
    obs = world.observe(5, {'uav_1': a0, 'ugv_1': (0.0, 0.0)},
                        {'uav_1': a1, 'ugv_1': (0.0, 0.0)})
    assert len(obs['uav_1'].sightings) == 1
    assert_allclose(obs['uav_1'].sightings[0].position, target)
    assert obs['ugv_1'].identifications == ()
    # The bulk check agrees: interval 4 (steps 4 -> 5) is the contact.
    vxy = np.array([[a0] * 5 + [a1] * (ctx.n_steps - 4)])
    k, _ = first_contacts(vxy, world.paths, [30.0])
    assert k[0, 0] == 4


def test_uavs_are_blind_under_trees_ugvs_are_not():
    sc = small_scenario(uavs=1, ugvs=1)
    ctx = context(sc, terrain=tree_terrain(900, 1100, -100, 100))
    world = World(ctx, target_paths=static_paths(ctx, [(1000.0, 0.0)]))
    here = {'uav_1': (1000.0, 0.0), 'ugv_1': (1000.0, 0.0)}
    obs = world.observe(3, here, here)
    assert obs['uav_1'].sightings == ()
    assert len(obs['ugv_1'].identifications) == 1 and obs['ugv_1'].identifications[0].sought


def test_scalar_contact_is_segment_contact_bit_for_bit():
    rng = np.random.default_rng(0)
    n = 20000
    a0, a1, b0, b1 = (rng.uniform(-60, 60, (n, 2)) for _ in range(4))
    r = rng.uniform(1, 30, n)
    a1[:500] = a0[:500]  # some with no relative motion
    b1[:500] = b0[:500] + (a1[:500] - a0[:500])
    hit, frac = segment_contact(a0, a1, b0, b1, r)
    for i in range(n):
        h, f = contact_pair(*a0[i], *a1[i], *b0[i], *b1[i], r[i])
        assert h == hit[i]
        assert (math.isnan(f) and math.isnan(frac[i])) or f == frac[i]


# ----------------------------------------------------------------------------- UGV


def test_interception_time_is_the_analytic_minimum():
    """A UGV sent after a constant-velocity target meets it at the minimum time of parallel
    navigation (within 1 %; the discrete pipeline adds at most a step)."""
    sc = small_scenario(uavs=1, ugvs=1, ugv_radius=0.5)
    ctx = context(sc)
    start = (0.0, 0.0)
    p0, v = np.array([900.0, 1100.0]), np.array([0.6, -0.5])
    paths = straight_paths(ctx, [p0], [v])
    world = World(ctx, target_paths=paths)
    ugv = UgvBehaviour(ctx.spec('ugv_1'), ctx)
    ugv.step(Observation('ugv_1', 0, ctx.time_of(0)),
             [Command('ugv_1', 0, 'plan', plan=hold(ctx, start))])
    # Intercept command issued at step 10 with the target's estimate at t_10; the UGV moves
    # from step 11 on.
    k0 = 10
    cmd = Command('ugv_1', k0, 'intercept', uav='uav_1',
                  sighting=Sighting(tuple(paths[0, k0]), tuple(v)))
    pos_prev = pos = start
    t_meet = None
    cmds = [cmd]
    for k in range(k0 + 1, ctx.n_steps):
        obs = world.observe(k, {'ugv_1': pos_prev}, {'ugv_1': pos})
        rep = ugv.step(obs['ugv_1'], cmds)
        if rep.identification is not None:
            assert rep.identification.sought and rep.reached
            t_meet = rep.t
            break
        cmds = [Command('ugv_1', k, 'intercept', uav='uav_1',
                        sighting=Sighting(tuple(paths[0, k]), tuple(v)))]
        pos_prev, pos = pos, rep.next_position
    t_start = ctx.time_of(k0 + 1)
    T = intercept_time(tuple(paths[0, k0 + 1] - np.asarray(start)), tuple(v), 5.0)
    assert T > 200
    assert t_meet is not None
    assert abs((t_meet - t_start) - T) / T < 0.01


def test_interceptor_is_slowed_by_the_slope_along_its_heading():
    """Eq. 17's speed model in the interception (Section 4.2.1): on the plane h = 0.12 x the
    UGV heading for a target up the slope moves v exp(-4 s) per second, s the slope along
    its heading; heading down a gentle slope it keeps its full speed."""
    from wisar_msgs_py.terrain import Terrain
    base = Terrain.flat(12000, 20)
    xs, _ = base.cell_centres()
    elev = np.broadcast_to(0.12 * xs[None, :], base.elevation_m.shape)
    plane = Terrain(base.origin_xy, 20, elev, base.trees, base.obstacles)
    ctx = context(small_scenario(uavs=1, ugvs=1), terrain=plane)
    for goal, uphill in (((1500.0, 400.0), True), ((-1500.0, 400.0), False)):
        ugv = UgvBehaviour(ctx.spec('ugv_1'), ctx)
        ugv.step(Observation('ugv_1', 0, ctx.time_of(0)),
                 [Command('ugv_1', 0, 'plan', plan=hold(ctx, (0.0, 0.0)))])
        cmds = [Command('ugv_1', 0, 'intercept', uav='uav_1',
                        sighting=Sighting(goal, (0.0, 0.0)))]
        for k in range(1, 20):
            rep = ugv.step(Observation('ugv_1', k, ctx.time_of(k)), cmds)
            cmds = []
            step = np.asarray(rep.next_position) - np.asarray(rep.position)
            slope = 0.12 * step[0] / np.hypot(*step)
            f = math.exp(-4.0 * slope) if uphill else 1.0
            assert (slope > 0) == uphill
            assert_allclose(np.hypot(*step), 5.0 * f * ctx.dt_s, rtol=1e-9)


def test_ugv_search_mode_follows_its_plan_exactly():
    ctx = context(small_scenario(uavs=1, ugvs=1))
    plan = circle(ctx, 2000.0, 5.0)
    ugv = UgvBehaviour(ctx.spec('ugv_1'), ctx)
    cmds = [Command('ugv_1', 0, 'plan', plan=plan)]
    xy = ctx.sample(plan)
    for k in range(0, 50):
        rep = ugv.step(Observation('ugv_1', k, ctx.time_of(k)), cmds)
        cmds = []
        assert rep.next_position == tuple(xy[k + 1])


# ----------------------------------------------------------------------------- UAV


def _uav_with_plan(ctx, plan):
    uav = UavBehaviour(ctx.spec('uav_1'), ctx)
    uav.step(Observation('uav_1', 0, ctx.time_of(0)),
             [Command('uav_1', 0, 'plan', plan=plan, range_pct=(0.0, 100.0))])
    return uav


def test_uav_keeps_the_target_in_view_then_resumes_by_rejoining():
    ctx = context(small_scenario(uavs=1, ugvs=1))
    plan = circle(ctx, 1500.0, 50.0)
    uav = _uav_with_plan(ctx, plan)
    v = np.array([0.5, 0.3])
    p0 = ctx.sample(plan)[20] + np.array([10.0, 0.0])
    paths = straight_paths(ctx, [p0 - v * 20.0], [v])
    world = World(ctx, target_paths=paths)
    pos_prev = pos = tuple(ctx.sample(plan)[1])
    cmds = []
    modes = []
    for k in range(1, 80):
        obs = world.observe(k, {'uav_1': pos_prev}, {'uav_1': pos})['uav_1']
        rep = uav.step(obs, cmds)
        modes.append(rep.mode)
        cmds = []
        if rep.new_detection and 'track' not in modes:
            cmds = [Command('uav_1', k, 'track', uav='uav_1', sighting=rep.sighting)]
        if k == 60:
            cmds = [Command('uav_1', k, 'resume')]
        if rep.mode == 'track' and k > 25:
            # hovering over the target: within a step's walk of it
            assert math.hypot(*(np.asarray(rep.next_position) - paths[0, k + 1])) < 2.0
        pos_prev, pos = pos, rep.next_position
    assert modes[:18] == ['search'] * 18 and 'track' in modes and modes[-1] == 'search'
    # After the rejoin the UAV is back on its original plan.
    assert uav.plan.t[1] > ctx.time_of(61)
    assert_allclose(uav.plan.position_at(uav.plan.t[1:]),
                    plan.position_at(uav.plan.t[1:]), atol=1e-9)


def test_rejoin_plan_reaches_the_first_reachable_point():
    times = np.arange(0.0, 101.0)
    plan_xy = np.stack([times * 10.0, np.zeros_like(times)], axis=1)  # 10 m/s along x
    tr = rejoin_plan(plan_xy, times, 20, (100.0, 300.0), 20.0)
    j = tr.t[1]
    # First step time at which the plan point is within 20 m/s of flight.
    d = np.hypot(plan_xy[21:, 0] - 100.0, 300.0)
    expected = times[21:][d <= 20.0 * (times[21:] - 20.0)][0]
    assert j == expected
    assert_allclose(tr.xy[1], plan_xy[int(j)])


# ----------------------------------------------------------------------------- pipeline


@pytest.fixture(scope='module')
def false_positive():
    """One UAV sweeping a range with the real planner, two UGVs on curves, a false target on
    the UAV's path and the true one far away."""
    from wisar_coordinator.planning.uav_range import UavRangeOptions, plan_uav_range
    from wisar_coordinator.planning.ugv import UgvCurveOptions, plan_ugv_curve

    sc = small_scenario(uavs=1, ugvs=2, false_count=1, method='proposed', end_s=7200)
    ctx = context(sc)
    uo = UavRangeOptions(speed_mps=50.0, radius_m=30.0, t_end_s=ctx.t_end_s, p_start_pct=0.0,
                         p_end_pct=100.0, target_speed_max_mps=ctx.target_speed_max_mps)
    uav_plan = plan_uav_range(ctx.curves, (0.0, 0.0), ctx.t_start_s, uo)
    assert uav_plan.success
    trajs = {'uav_1': uav_plan.trajectory}
    for i, p in enumerate((40.0, 80.0)):
        go = UgvCurveOptions(speed_mps=5.0, radius_m=5.0, curve_pct=p, t_end_s=ctx.t_end_s)
        trajs[f'ugv_{i + 1}'] = plan_ugv_curve(ctx.curves, ctx.terrain, (0.0, 0.0),
                                               ctx.t_start_s, go).trajectory
    plan = HandPlan(trajs, {'uav_1': (0.0, 100.0)}, {'ugv_1': 40.0, 'ugv_2': 80.0})
    k_det = 900
    false_xy = ctx.sample(uav_plan.trajectory)[k_det] + np.array([0.0, 12.0])
    paths = static_paths(ctx, [(9.0e4, 9.0e4), false_xy])
    return ctx, plan, paths, uav_plan


def test_false_positive_both_resume_and_uav_still_ends_on_its_last_curve(false_positive):
    ctx, plan, paths, uav_plan = false_positive
    res = run_mission(ctx, target_paths=paths, record=True, plan=plan, method='proposed')
    types = _types(res)
    assert not res.found
    assert types.count('detection') == 1  # the rejected target is not tracked again
    i = types.index('intercept')
    assert res.events[i].fields['target'] is False
    rep = res.events[types.index('replan')]
    assert sorted(rep.fields['vehicles']) == sorted(['uav_1', res.events[i].fields['ugv']])
    h = res.history
    names = h['names']
    modes_uav = h['modes'][names.index('uav_1')]
    ugv = res.events[i].fields['ugv']
    modes_ugv = h['modes'][names.index(ugv)]
    assert 'track' in modes_uav and modes_uav[-1] == 'search'
    assert 'intercept' in modes_ugv and modes_ugv[-1] in ('search', 'return')
    # The UAV lost time tracking but its re-plan still ends on the 100 % curve at t_end.
    assert_allclose(h['t'][-1], ctx.t_end_s)
    end = h['vehicles'][names.index('uav_1'), -1]
    th = math.atan2(end[1], end[0])
    r_curve = float(ctx.curves.radius(th, ctx.t_end_s, 100.0))
    assert abs(math.hypot(*end) - r_curve) / r_curve < 0.01
    # ...whereas simply carrying on along the old plan would not have (it was late).
    k_res = ctx.step_of(res.events[types.index('replan')].t)
    assert k_res > ctx.step_of(res.events[types.index('detection')].t) + 5


def test_resumed_sweep_restarts_at_the_percentile_left_with_equal_effort(false_positive):
    """Section 4.2.3: after tracking a false target the UAV's whole remaining search is
    re-planned: the new sweep starts on the curve of the percentile it left (that of its
    plan position when it began tracking), advances the percentile in proportion to the
    bearing (constant dP/dtheta, eq. 10) over the rest of its range, and ends on 100 % at
    t_end.  Percentiles and bearings from the curves, not from the planner."""
    ctx, _, paths, uav_plan = false_positive
    curves = ctx.curves
    uav = _uav_with_plan(ctx, uav_plan.trajectory)
    world = World(ctx, target_paths=paths)
    plan_xy = ctx.sample(uav_plan.trajectory)
    pos_prev = pos = tuple(plan_xy[1])
    cmds, k_track, k_resume = [], None, None
    for k in range(1, 1000):
        obs = world.observe(k, {'uav_1': pos_prev}, {'uav_1': pos})['uav_1']
        rep = uav.step(obs, cmds)
        cmds = []
        if rep.new_detection and k_track is None:
            cmds = [Command('uav_1', k, 'track', uav='uav_1', sighting=rep.sighting)]
            k_track = k + 1  # the step at which the UAV leaves its plan
        if k_track is not None and k == k_track + 40:
            cmds = [Command('uav_1', k, 'resume')]
            k_resume = k + 1
        pos_prev, pos = pos, rep.next_position
        if k_resume is not None and k > k_resume:
            break
    assert k_track is not None and uav.mode == 'search'
    p_left = float(curves.percentile_of(plan_xy[k_track], ctx.time_of(k_track)))
    new = uav.plan
    assert new.t_start == ctx.time_of(k_resume)
    # A straight transit to the curve it left, then the sweep.
    xy, t = new.xy[1:], new.t[1:]
    p = curves.percentile_of(xy, t)
    th = np.unwrap(curves.bearing_of(xy))
    assert abs(p[0] - p_left) < 0.01
    assert_allclose(np.hypot(*(xy[0] - new.xy[0])) / (t[0] - new.t[0]), 50.0, rtol=1e-6)
    rate = np.diff(p) / np.diff(th)
    C = (p[-1] - p[0]) / (th[-1] - th[0])
    assert_allclose(rate, C, rtol=0.05)
    assert abs(p[-1] - 100.0) < 0.5 and abs(t[-1] - ctx.t_end_s) <= 0.01 * (t[-1] - t[0])
    # It searches faster than the original plan did, having lost time: a larger C.
    assert C > uav_plan.C * 1.001


def test_false_positive_with_a_plan_rejoining_method(false_positive):
    ctx, plan, paths, _ = false_positive
    res = run_mission(ctx, target_paths=paths, record=True, plan=plan, method='am1')
    types = _types(res)
    assert types.count('detection') == 1 and 'replan' in types
    assert res.history['modes'][0][-1] == 'search'


def _tree_setup(turn: bool):
    """A UAV tracks a target walking east at 0.8 m/s into tree cover while a UGV comes from
    2.5 km away.  Without ``turn`` the target crosses a 40 m strip of trees (x 1300-1340) on
    a 60 m leg, as the model allows (d_max 100 m), and comes out where expected; with
    ``turn`` it turns north inside a 200 m stand (x 1300-1500) and stays hidden."""
    sc = small_scenario(uavs=1, ugvs=1)
    x0 = 1280.0 if not turn else 1250.0
    ctx = context(sc, terrain=tree_terrain(1300, 1340 if not turn else 1500, -400, 400))
    v = np.array([0.8, 0.0])
    paths = straight_paths(ctx, [(x0, 0.0)], [v])
    if turn:
        k_turn = int(np.flatnonzero(paths[0, :, 0] >= 1400.0)[0])
        dt = (ctx.times[k_turn:] - ctx.times[k_turn])[:, None]
        paths[0, k_turn:] = paths[0, k_turn] + dt * np.array([0.0, 0.8])
        paths[0, k_turn:, 1] = np.minimum(paths[0, k_turn:, 1], 300.0)
    # The UAV flies over the target at step 4 and on east.
    t0 = ctx.t_start_s
    plan = HandPlan({'uav_1': Trajectory([t0, t0 + 4, ctx.t_end_s],
                                         [(x0 - 200.0, 0.0), (x0, 0.0),
                                          (x0 + 50.0 * (ctx.n_steps - 4), 0.0)]),
                     'ugv_1': hold(ctx, (1000.0, -2500.0))})
    return ctx, plan, paths


def test_track_lost_under_trees_then_redetected():
    ctx, plan, paths = _tree_setup(turn=False)
    res = run_mission(ctx, target_paths=paths, plan=plan, method='am1')
    types = _types(res)
    assert types[:2] == ['detection', 'dispatch']
    assert 'track_lost' in types and 'redetected' in types
    assert types.index('track_lost') < types.index('redetected')
    assert res.found and res.how == 'uav_then_ugv' and res.found_by == {'uav': 'uav_1',
                                                                        'ugv': 'ugv_1'}


def test_track_lost_under_trees_then_aborted():
    ctx, plan, paths = _tree_setup(turn=True)
    res = run_mission(ctx, target_paths=paths, plan=plan, method='am1', record=True)
    types = _types(res)
    assert 'track_lost' in types and 'abort' in types
    assert types.index('track_lost') < types.index('abort')
    reason = res.events[types.index('abort')].fields['reason']
    assert reason in ('nothing_at_estimate', 'not_emerged', 'leg_end')
    i = types.index('abort')
    assert sorted(res.events[i + 1].fields['vehicles']) == ['uav_1', 'ugv_1']
    modes = res.history['modes'][res.history['names'].index('uav_1')]
    assert 'virtual' in modes
    assert modes[modes.index('virtual'):].count('search') > 0  # it went back to searching


def test_virtual_target_is_extrapolated_at_the_last_velocity():
    ctx, plan, paths = _tree_setup(turn=True)
    res = run_mission(ctx, target_paths=paths, plan=plan, method='am1', record=True)
    h = res.history
    modes = h['modes'][0]
    k0 = modes.index('virtual')
    xy = h['vehicles'][0]
    # While following the virtual target the UAV moves east at the target's 0.8 m/s.
    seg = [k for k in range(k0 + 1, len(modes)) if modes[k] == 'virtual']
    assert len(seg) >= 3
    assert_allclose(np.diff(xy[seg], axis=0), [[0.8, 0.0]] * (len(seg) - 1), atol=1e-6)


# ----------------------------------------------------------------------------- coordinator


def _report(ctx, name, k, pos, nxt=None, **kw):
    return Report(name, k, ctx.time_of(k), pos, pos if nxt is None else nxt, kw.pop('mode',
                                                                                   'search'),
                  **kw)


def test_dispatch_picks_the_closest_ugv_by_travel_time_not_distance():
    sc = small_scenario(uavs=1, ugvs=2)
    ctx = context(sc)
    plan = HandPlan({'uav_1': hold(ctx, (0.0, 0.0)), 'ugv_1': hold(ctx, (-400.0, 0.0)),
                     'ugv_2': hold(ctx, (560.0, 0.0))})
    co = Coordinator(ctx, plan=plan)
    # The target at the origin runs east at 3 m/s, away from ugv_1 and towards ugv_2.
    s = Sighting((0.0, 0.0), (3.0, 0.0))
    reps = [_report(ctx, 'uav_1', 5, (0.0, 0.0), sighting=s, sightings=(s,), new_detection=True),
            _report(ctx, 'ugv_1', 5, (-400.0, 0.0)), _report(ctx, 'ugv_2', 5, (560.0, 0.0))]
    cmds, ev = co.step(5, ctx.time_of(5), reps)
    assert [e.type for e in ev] == ['detection', 'dispatch']
    assert ev[1].fields['ugv'] == 'ugv_2'
    p1 = (3.0, 0.0)  # the estimate at the next step
    assert_allclose(ev[1].fields['eta_s'], intercept_time((p1[0] - 560.0, 0.0), (3.0, 0.0), 5.0))
    kinds = {(c.vehicle, c.kind) for c in cmds}
    assert kinds == {('uav_1', 'track'), ('ugv_2', 'intercept')}


def test_rejected_targets_are_ignored_and_the_true_one_ends_the_search():
    sc = small_scenario(uavs=1, ugvs=1)
    ctx = context(sc)
    plan = HandPlan({'uav_1': hold(ctx, (0.0, 0.0)), 'ugv_1': hold(ctx, (100.0, 0.0))})
    co = Coordinator(ctx, plan=plan)
    s = Sighting((10.0, 0.0), (0.5, 0.0))
    rep = _report(ctx, 'uav_1', 3, (0.0, 0.0), sighting=s, sightings=(s,), new_detection=True)
    co.step(3, ctx.time_of(3), [rep])
    assert 'uav_1' in co.tracks
    # The interceptor reaches it: a false positive.
    idn = Identification((12.0, 0.0), False)
    cmds, ev = co.step(9, ctx.time_of(9), [
        _report(ctx, 'ugv_1', 9, (12.0, 0.0), mode='intercept', identification=idn, reached=True)])
    assert [e.type for e in ev] == ['intercept', 'identified', 'replan']
    assert {c.kind for c in cmds} == {'resume'}
    # The same target seen again a little later is ignored...
    s2 = Sighting((14.0, 0.0), (0.5, 0.0))
    cmds, ev = co.step(15, ctx.time_of(15), [
        _report(ctx, 'uav_1', 15, (0.0, 0.0), sighting=s2, sightings=(s2,), new_detection=True)])
    assert ev == [] and cmds == []
    # ...a UGV meeting the true target on its own ends the search as a UGV-only find.
    cmds, ev = co.step(20, ctx.time_of(20), [
        _report(ctx, 'ugv_1', 20, (500.0, 0.0), identification=Identification((501.0, 0.0), True))])
    assert co.done and co.found['how'] == 'ugv_only' and co.found['uav'] is None
    assert [e.type for e in ev] == ['identified', 'found', 'search_end']
    assert ev[-1].fields == {'reason': 'found', 'found': True}
    assert {c.kind for c in cmds} == {'end'}


def test_clue_replans_everyone_not_intercepting():
    sc = small_scenario(uavs=2, ugvs=2, clues=[{'t_s': 3700.0, 'position': [500.0, 200.0],
                                                'age_s': 100.0}])
    ctx = context(sc)
    plan = ring_plan(ctx)
    calls = []

    def planner(ctx_, method, curves, t_start_s, positions, vehicles, previous=None):
        calls.append((curves, t_start_s, dict(positions), list(vehicles)))
        assert previous is plan  # the re-planner is handed the plan being replaced
        return HandPlan({n: hold(ctx_, positions[n]) for n in vehicles})

    co = Coordinator(ctx, plan=plan, planner=planner)
    ctx._cache[('curves', 1)] = ctx.curves.with_origin((500.0, 200.0), 3600.0)
    s = Sighting((1800.0, 0.0), (0.0, 0.0))
    k_det = 50
    co.step(k_det, ctx.time_of(k_det), [
        _report(ctx, 'uav_1', k_det, (1800.0, 0.0), sighting=s, sightings=(s,),
                new_detection=True)])
    busy = {'uav_1', co.tracks['uav_1'].ugv}
    k_clue = ctx.step_of(3700.0)
    assert co.clue_steps == [k_clue]
    cmds, ev = co.step(k_clue, ctx.time_of(k_clue), [])
    assert [e.type for e in ev] == ['clue', 'replan']
    (curves, t0, positions, vehicles), = calls
    assert set(vehicles) == set(ctx.uav_names + ctx.ugv_names) - busy
    assert t0 == ctx.time_of(k_clue + 1)
    assert_allclose(curves.lkp, (500.0, 200.0))
    plans = [c for c in cmds if c.kind == 'plan']
    assert {c.vehicle for c in plans} == set(vehicles) and all(c.epoch == 1 for c in plans)


def test_vehicle_lost_hands_the_interception_on():
    sc = small_scenario(uavs=1, ugvs=2)
    ctx = context(sc)
    plan = HandPlan({'uav_1': hold(ctx, (0.0, 0.0)), 'ugv_1': hold(ctx, (100.0, 0.0)),
                     'ugv_2': hold(ctx, (900.0, 0.0))})
    replans = []
    co = Coordinator(ctx, plan=plan, planner=lambda c, m, cv, t, pos, veh, previous: replans
                     .append(veh) or HandPlan({n: hold(ctx, pos[n]) for n in veh}))
    s = Sighting((10.0, 0.0), (0.0, 0.0))
    co.step(3, ctx.time_of(3), [_report(ctx, 'uav_1', 3, (0.0, 0.0), sighting=s, sightings=(s,),
                                        new_detection=True)])
    assert co.tracks['uav_1'].ugv == 'ugv_1'
    cmds, ev = co.vehicle_lost('ugv_1', 4, ctx.time_of(4))
    assert [e.type for e in ev] == ['agent_lost', 'replan'] and replans == [['ugv_2']]
    cmds, ev = co.step(5, ctx.time_of(5), [_report(ctx, 'uav_1', 5, (10.0, 0.0),
                                                   mode='track', sighting=s)])
    assert co.tracks['uav_1'].ugv == 'ugv_2'
    assert [e.type for e in ev] == ['dispatch']


@pytest.mark.parametrize('kind', ['uav', 'ugv'])
def test_end_command_idles(kind):
    ctx = context(small_scenario(uavs=1, ugvs=1))
    name = f'{kind}_1'
    cls = UavBehaviour if kind == 'uav' else UgvBehaviour
    b = cls(ctx.spec(name), ctx)
    b.step(Observation(name, 0, ctx.time_of(0)), [Command(name, 0, 'plan',
                                                          plan=circle(ctx, 900.0, 5.0))])
    r = b.step(Observation(name, 1, ctx.time_of(1)), [Command(name, 0, 'end')])
    assert r.mode == 'idle' and r.next_position == r.position
    assert_array_equal(b.step(Observation(name, 2, ctx.time_of(2))).next_position, r.position)


def test_true_target_met_on_the_way_is_not_credited_to_the_track():
    ctx = context(small_scenario(uavs=1, ugvs=1))
    plan = HandPlan({'uav_1': hold(ctx, (0.0, 0.0)), 'ugv_1': hold(ctx, (900.0, 0.0))})
    co = Coordinator(ctx, plan=plan)
    s = Sighting((10.0, 0.0), (0.0, 0.0))
    co.step(3, ctx.time_of(3), [_report(ctx, 'uav_1', 3, (0.0, 0.0), sighting=s, sightings=(s,),
                                        new_detection=True)])
    assert co.tracks['uav_1'].ugv == 'ugv_1'
    # On its way the interceptor meets the lost person far from the tracked target.
    cmds, ev = co.step(40, ctx.time_of(40), [
        _report(ctx, 'uav_1', 40, (10.0, 0.0), mode='track', sighting=s),
        _report(ctx, 'ugv_1', 40, (500.0, 0.0), mode='intercept',
                identification=Identification((501.0, 2.0), True))])
    assert co.found['how'] == 'ugv_only' and co.found['uav'] is None
    assert [e.type for e in ev] == ['identified', 'found', 'search_end']


def test_interceptor_reports_reached_only_at_its_target():
    ctx = context(small_scenario(uavs=1, ugvs=1))
    ugv = UgvBehaviour(ctx.spec('ugv_1'), ctx)
    ugv.step(Observation('ugv_1', 0, ctx.time_of(0)),
             [Command('ugv_1', 0, 'plan', plan=hold(ctx, (0.0, 0.0)))])
    far = Identification((3.0, 0.0), True)
    cmd = Command('ugv_1', 0, 'intercept', uav='uav_1', sighting=Sighting((400.0, 0.0), (0.0, 0.0)))
    r = ugv.step(Observation('ugv_1', 1, ctx.time_of(1), identifications=(far,)), [cmd])
    assert r.identification == far and not r.reached
    near = Identification((401.0, 0.0), False)
    ugv.position = ugv._next = (399.0, 0.0)
    r = ugv.step(Observation('ugv_1', 2, ctx.time_of(2), identifications=(near,)))
    assert r.identification == near and r.reached
