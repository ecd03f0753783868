"""Team planning: registry, determinism, fixed splits, re-planning assignments, baselines."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planning_fixtures import analytic_curves, tilted_plane
from wisar_coordinator.planning import METHODS, TeamPlanOptions, plan_team
from wisar_coordinator.planning.am1 import annuli
from wisar_coordinator.planning.evaluate import make_eval_set
from wisar_coordinator.planning.partition import PartitionOptions, optimise_partition
from wisar_coordinator.planning.spiral import spiral_length, spiral_points
from wisar_coordinator.planning.uav_range import UavRangeOptions, plan_uav_range, transit
from wisar_coordinator.planning.ugv import ugvs_per_curve
from wisar_msgs_py.scenario import VehicleSpec, load_scenario
from wisar_msgs_py.terrain import Terrain

FAST = TeamPlanOptions(samples=200, eval_dt_s=10.0, max_curves=3,
                       partition=PartitionOptions(grid_pct=10.0, refine_pct=0.0))


@pytest.fixture(scope='module')
def curves():
    return analytic_curves(t_max_s=6000.0)


@pytest.fixture(scope='module')
def flat():
    return Terrain.flat(16000, 20)


def _scenario(n_uav=1, n_ugv=3, t0=3600.0, t1=4500.0, **team_kw):
    sc = load_scenario('table1')
    uavs = tuple(VehicleSpec(f'uav_{i + 1}', 'uav', i + 1, 50.0, 30.0, (0.0, 0.0))
                 for i in range(n_uav))
    ugvs = tuple(VehicleSpec(f'ugv_{i + 1}', 'ugv', i + 1, 5.0, 5.0, (0.0, 0.0))
                 for i in range(n_ugv))
    team = dataclasses.replace(sc.team, uavs=uavs, ugvs=ugvs, **team_kw)
    return dataclasses.replace(sc, team=team, start_s=t0, end_s=t1)


def _check_window(plan, names, t0, t1):
    assert set(plan.trajectories) == set(names)
    for tr in plan.trajectories.values():
        assert tr.t_start == t0 and tr.t_end == t1


def test_registry_and_determinism(curves, flat):
    assert set(METHODS) == {'proposed', 'am1', 'am2', 'proposed_plus'}
    sc = _scenario()
    a = plan_team(sc, curves, flat, options=FAST)
    b = plan_team(sc, curves, flat, options=FAST)
    c = plan_team(sc, curves, flat, options=FAST, rng=np.random.default_rng(99))
    assert a.success, a.message
    _check_window(a, ['uav_1', 'ugv_1', 'ugv_2', 'ugv_3'], 3600.0, 4500.0)
    for name in a.trajectories:
        assert_array_equal(a.trajectories[name].xy, b.trajectories[name].xy)
    assert a.ugv_curves_pct == b.ugv_curves_pct
    assert a.uav_ranges_pct == {'uav_1': (0.0, 100.0)}
    # A different stream draws other samples (the plan may or may not change); same seed, same plan.
    assert c.success
    for method in ('am1', 'am2'):
        p = plan_team(sc, curves, flat, method=method, options=FAST)
        q = plan_team(sc, curves, flat, method=method, options=FAST)
        _check_window(p, a.trajectories, 3600.0, 4500.0)
        for name in p.trajectories:
            assert_array_equal(p.trajectories[name].xy, q.trajectories[name].xy)
            tr = p.trajectories[name]
            v = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
            assert v.max() <= (50.0 if name.startswith('uav') else 5.0) * (1 + 1e-6)
    with pytest.raises(ValueError, match='method'):
        plan_team(sc, curves, flat, method='nope')


def test_fixed_split_and_bottleneck_replan(curves, flat):
    ranges = ((0.0, 40.0), (40.0, 75.0), (75.0, 100.0))
    sc = _scenario(n_uav=3, n_ugv=4, ugv_curves_pct=(20.0, 60.0), ugv_per_curve=None,
                   uav_ranges_pct=ranges)
    first = plan_team(sc, curves, flat, options=FAST)
    assert first.uav_ranges_pct == {'uav_1': ranges[0], 'uav_2': ranges[1], 'uav_3': ranges[2]}
    # Eq. 16 counts for the fixed curves, proportional to their lengths.
    lengths = curves.length(np.full(2, 0.5 * (3600 + 4500)), np.array([20.0, 60.0]))
    expect = ugvs_per_curve(4, lengths)
    got = [sum(1 for p in first.ugv_curves_pct.values() if p == c) for c in (20.0, 60.0)]
    assert got == list(expect) and sum(got) == 4
    # Re-plan at 4000 s with uav_1 out near the 80 % curve and uav_3 at the LKP.
    t = 4000.0
    pos = {'uav_1': tuple(curves.point(1.0, t, 85.0)), 'uav_2': tuple(curves.point(3.0, t, 45.0)),
           'uav_3': (0.0, 0.0)}
    re = plan_team(sc, curves, flat, t_start_s=t, positions=pos,
                   vehicles=['uav_1', 'uav_2', 'uav_3'], options=FAST)
    _check_window(re, pos, t, 4500.0)
    cost = np.array([[transit(curves, pos[n], t, a, 50.0)[0] for a, _ in ranges]
                     for n in ('uav_1', 'uav_2', 'uav_3')])
    best = min(max(cost[i, p[i]] for i in range(3)) for p in itertools.permutations(range(3)))
    chosen = [ranges.index(re.uav_ranges_pct[n]) for n in ('uav_1', 'uav_2', 'uav_3')]
    assert max(cost[i, chosen[i]] for i in range(3)) == pytest.approx(best)
    assert re.uav_ranges_pct['uav_1'] == ranges[2]
    for n in pos:
        assert_allclose(re.trajectories[n].xy[0], pos[n])


def test_fixed_ranges_replan_minimises_the_longest_reach_not_the_total(curves, flat):
    """Two UAVs out near the 80-85 % curves and one near the LKP: the least total reach
    time (uav_1 -> 40-75 %, uav_2 -> 75-100 %: 32.2 s for the longest) is not the least
    longest reach (uav_1 -> 75-100 %, uav_2 -> 40-75 %: 29.7 s), which is the paper's."""
    ranges = ((0.0, 40.0), (40.0, 75.0), (75.0, 100.0))
    sc = _scenario(n_uav=3, n_ugv=0, uav_ranges_pct=ranges)
    t = 4000.0
    pos = {'uav_1': tuple(curves.point(5.393, t, 85.2)),
           'uav_2': tuple(curves.point(2.872, t, 81.6)),
           'uav_3': tuple(curves.point(0.793, t, 13.6))}
    re = plan_team(sc, curves, flat, t_start_s=t, positions=pos, options=FAST)
    chosen, best = _bottleneck_check(curves, re, pos, t)
    assert chosen == pytest.approx(best, rel=1e-9)
    assert re.uav_ranges_pct == {'uav_1': ranges[2], 'uav_2': ranges[1], 'uav_3': ranges[0]}
    assert re.info['uav_assignment_bottleneck_s'] == pytest.approx(best, rel=1e-9)


def test_ugv_replan_goes_to_the_nearer_curve(curves, flat):
    sc = _scenario(n_uav=0, n_ugv=2, ugv_curves_pct=(20.0, 80.0), ugv_per_curve=(1, 1))
    t = 4000.0
    pos = {'ugv_1': tuple(curves.point(0.5, t, 85.0)), 'ugv_2': tuple(curves.point(2.0, t, 15.0))}
    re = plan_team(sc, curves, flat, t_start_s=t, positions=pos, options=FAST)
    assert re.ugv_curves_pct == {'ugv_1': 80.0, 'ugv_2': 20.0}
    for n, p in (('ugv_1', 80.0), ('ugv_2', 20.0)):
        tr = re.trajectories[n]
        assert abs(float(curves.percentile_of(tr.xy[-1], tr.t_end)) - p) < 0.5


def test_partition_maximises_sample_detections(curves):
    t0, t1 = 3600.0, 4800.0
    sc = _scenario()
    ev = make_eval_set(sc.target.model, None, curves, t0, t1, 300, 10.0,
                       np.random.default_rng(5))
    uavs = [('fast', 60.0, 30.0, (0.0, 0.0)), ('slow', 15.0, 30.0, (0.0, 0.0))]
    # The paper's rule: each split's ranges go by the bottleneck of the reach times, so the
    # slow UAV (which needs longer to reach any curve past the LKP) takes the inner range.
    opts = PartitionOptions(grid_pct=10.0, refine_pct=0.0, tie_se=0.0)
    paper = optimise_partition(curves, uavs, t0, t1, ev, target_speed_max_mps=1.39,
                               options=opts)
    assert paper.success and paper.evaluated == 9
    assert paper.ranges['slow'][0] == 0.0 and paper.ranges['fast'][1] == 100.0
    assert paper.pod >= max(p for p, _ in paper.best)
    # Scoring every assignment of every split on the samples (the option) does no worse.
    opts = dataclasses.replace(opts, assignment='detections')
    res = optimise_partition(curves, uavs, t0, t1, ev, target_speed_max_mps=1.39, options=opts)
    assert res.success
    (a1, b1), (a2, b2) = sorted(res.ranges.values())
    assert a1 == 0.0 and b1 == a2 and b2 == 100.0
    # The best score beats every other grid split it was compared with (tie_se = 0).
    assert res.pod >= max(p for p, _ in res.best) and res.pod >= paper.pod
    assert res.evaluated == 2 * 9

    def pod(ranges):
        trajs = []
        for name, v, r, start in uavs:
            a, b = ranges[name]
            o = UavRangeOptions(speed_mps=v, radius_m=r, t_end_s=t1, p_start_pct=a,
                                p_end_pct=b, target_speed_max_mps=1.39)
            plan = plan_uav_range(curves, start, t0, o)
            assert plan.success, plan.message
            trajs.append(plan.trajectory)
        k = ev.detections(trajs, [30.0, 30.0], [True, True])
        return float((k >= 0).any(axis=1).mean())

    # Its score is what the final planner's sweeps of those ranges detect, and it is at
    # least as good as either assignment of the equal split.
    found = pod(res.ranges)
    assert abs(found - res.pod) <= 0.05
    for ra in ({'fast': (0.0, 50.0), 'slow': (50.0, 100.0)},
               {'fast': (50.0, 100.0), 'slow': (0.0, 50.0)}):
        assert pod(ra) <= found + 0.03


def test_am1_spiral_spacing_matches_footprint(curves, flat):
    pts = spiral_points((0.0, 0.0), 0.0, 2000.0, 60.0)
    th = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))
    r = np.hypot(*pts.T)
    # One turn later the spiral is one footprint (2 r = 60 m) further out.
    turns = np.interp(th[th < th[-1] - 2 * np.pi] + 2 * np.pi, th, r) - r[th < th[-1] - 2 * np.pi]
    assert_allclose(turns, 60.0, atol=1e-6)
    assert_allclose(spiral_length(0.0, 2000.0, 60.0), np.hypot(*np.diff(pts, axis=0).T).sum(),
                    rtol=1e-3)
    # In the team plan: each UAV's turns are 2 r apart, and all finish together at t_end.
    sc = _scenario(n_uav=2, n_ugv=2)
    plan = plan_team(sc, curves, flat, method='am1', options=FAST)
    ann = plan.info['uav_annuli_m']
    assert ann['uav_1'][0] == 0.0 and ann['uav_1'][1] == pytest.approx(ann['uav_2'][0])
    for name in ('uav_1', 'uav_2'):
        tr = plan.trajectories[name]
        xy = tr.xy[tr.t > tr.t_start + 60]
        th = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
        r = np.hypot(*xy.T)
        sel = th < th[-1] - 2 * np.pi
        gap = np.interp(th[sel] + 2 * np.pi, th, r) - r[sel]
        assert_allclose(np.median(gap), 60.0, rtol=0.02)
        # At t_end the UAV is at the outer edge of its annulus.
        assert np.hypot(*tr.xy[-1]) == pytest.approx(ann[name][1], rel=0.02)
    R = annuli([50.0, 50.0], [30.0, 30.0], [0.0, 0.0], 900.0)
    assert spiral_length(0.0, R[0], 60.0) == pytest.approx(50.0 * 900.0)
    assert R[0] / 50.0 + spiral_length(R[0], R[1], 60.0) / 50.0 == pytest.approx(900.0)
    # UGV arms are offset by 2 pi / n.
    b0 = math.atan2(*plan.trajectories['ugv_1'].xy[2][::-1])
    b1 = math.atan2(*plan.trajectories['ugv_2'].xy[2][::-1])
    assert abs((b1 - b0) % (2 * np.pi) - np.pi) < 0.2


def test_am2_belief_steers_to_unsearched_mass(curves, flat):
    sc = _scenario(n_uav=1, n_ugv=1, t1=4000.0)
    plan = plan_team(sc, curves, flat, method='am2', options=FAST)
    assert plan.success
    assert 0.0 < plan.info['belief_mass_left'] < 1.0
    tr = plan.trajectories['uav_1']
    # It leaves the LKP for where the targets are (the curves are 0.15-1.05 m/s * t out).
    r = np.hypot(*tr.xy.T)
    assert np.median(r[len(r) // 2:]) > 0.15 * 3600


@pytest.mark.parametrize('method', METHODS)
def test_every_methods_ugvs_keep_to_their_speed_on_a_slope(curves, method):
    """On the plane h = -0.1 x + 0.12 y a UGV may go east (a gentle descent) at its full
    speed but north (uphill) at only exp(-0.48) of it (eq. 17): no step of any method's UGV
    plan is faster than its speed times the factor along the step's heading, and the UGVs
    do go uphill, at about that factor."""
    from wisar_msgs_py.terrain import ugv_slope_factor

    gx, gy = -0.1, 0.12
    plane = tilted_plane(gx, gy, size_m=16000.0, res=40.0)
    sc = _scenario(n_uav=1, n_ugv=2, t1=4200.0)
    plan = plan_team(sc, curves, plane, method=method, options=FAST)
    assert plan.success, plan.message
    climbs = 0
    for name in ('ugv_1', 'ugv_2'):
        tr = plan.trajectories[name]
        d = np.diff(tr.xy, axis=0)
        dt = np.diff(tr.t)
        moving = (dt > 0) & (np.hypot(d[:, 0], d[:, 1]) > 1e-6)
        heading = np.arctan2(d[:, 1], d[:, 0])
        f = ugv_slope_factor(gx * np.cos(heading) + gy * np.sin(heading))
        v = np.hypot(d[:, 0], d[:, 1]) / np.where(dt > 0, dt, 1.0)
        assert np.all(v[moving] <= 5.0 * f[moving] * (1 + 1e-9)), name
        climbs += int(np.sum(moving & (f < 0.8) & (v > 0.9 * 5.0 * f)))
    assert climbs > 0


def _bottleneck_check(curves, plan, pos, t, speed=50.0):
    """The plan's UAV-to-range assignment against brute force over every permutation of
    the same ranges: (its longest time to reach the first curve of its range, the best)."""
    names = sorted(pos)
    ranges = [plan.uav_ranges_pct[n] for n in names]
    cost = np.array([[transit(curves, pos[n], t, a, speed)[0] for a, _ in ranges]
                     for n in names])
    best = min(max(cost[i, p[i]] for i in range(len(names)))
               for p in itertools.permutations(range(len(names))))
    return float(np.max(np.diag(cost))), float(best)


def test_replan_of_planned_ranges_uses_the_bottleneck_assignment(curves, flat):
    """Section 4.3: UAVs halted mid-search are given the ranges of the re-planned partition
    so that the longest time any of them needs to reach its range is least (the linear
    bottleneck assignment), checked against brute force over all assignments of the same
    ranges.  Scattered UAVs, ranges not fixed by the scenario."""
    sc = _scenario(n_uav=3, n_ugv=0)
    assert sc.team.uav_ranges_pct is None
    t = 4000.0
    pos = {'uav_1': tuple(curves.point(0.4, t, 92.0)), 'uav_2': tuple(curves.point(2.5, t, 8.0)),
           'uav_3': tuple(curves.point(4.4, t, 55.0))}
    re = plan_team(sc, curves, flat, t_start_s=t, positions=pos, options=FAST)
    assert re.success, re.message
    _check_window(re, pos, t, 4500.0)
    spans = sorted(re.uav_ranges_pct.values())
    assert spans[0][0] == 0.0 and spans[-1][1] == 100.0
    assert all(a[1] == b[0] for a, b in zip(spans[:-1], spans[1:]))
    chosen, best = _bottleneck_check(curves, re, pos, t)
    assert chosen == pytest.approx(best, rel=1e-9, abs=1e-6)
    # The UAV out near the 92 % curve takes the outer range, the one near the LKP the inner.
    assert re.uav_ranges_pct['uav_1'][1] == 100.0 and re.uav_ranges_pct['uav_2'][0] == 0.0
    for n in pos:
        assert_allclose(re.trajectories[n].xy[0], pos[n])
    # The sample-detection rule remains an option; its assignment is checked the same way
    # only for being a valid split (it need not be bottleneck-optimal).
    det = dataclasses.replace(FAST, partition=dataclasses.replace(FAST.partition,
                                                                   assignment='detections'))
    alt = plan_team(sc, curves, flat, t_start_s=t, positions=pos, options=det)
    assert alt.success and sorted(alt.uav_ranges_pct.values())[-1][1] == 100.0
    with pytest.raises(ValueError, match='assignment'):
        bad = dataclasses.replace(FAST, partition=dataclasses.replace(FAST.partition,
                                                                       assignment='nearest'))
        plan_team(sc, curves, flat, t_start_s=t, positions=pos, options=bad)


def test_am2_heads_for_the_belief_mass_it_can_cover(flat):
    """AM-2 moves where its footprint covers the most belief mass: 600 s after the target
    left an LKP 1.5 km away (bearing 1 rad), the particles are within about 0.5 km of it, so
    of the 16 headings only those within about 16 degrees of the LKP's bearing sweep any of
    them over the 2 km look-ahead; the UAV's first move is one of them, and it then stays
    over the mass (the particles it covers lose their weight)."""
    lkp = (1500.0 * math.cos(1.0), 1500.0 * math.sin(1.0))
    curves = analytic_curves(t_max_s=2000.0).with_origin(lkp)
    sc = _scenario(n_uav=1, n_ugv=0, t0=600.0, t1=900.0)
    plan = plan_team(sc, curves, flat, method='am2', options=FAST)
    assert plan.success
    tr = plan.trajectories['uav_1']
    first = tr.position_at(sc.start_s + 10.0) - tr.xy[0]
    heading = math.atan2(first[1], first[0])
    assert abs(heading - 1.0) < math.radians(16.0)
    # Afterwards it searches about the LKP, where the particles are.
    late = tr.position_at(np.linspace(700.0, 900.0, 21))
    assert np.all(np.hypot(*(late - np.asarray(lkp)).T) < 900.0)
    assert plan.info['belief_mass_left'] < 0.9


def test_a_proposed_re_plan_on_the_same_curves_takes_on_the_plans_model_samples(
        curves, flat, monkeypatch):
    """The paper's method scores eq. 15's curve count and the partition on model samples; a
    re-plan on the same curves (a lost vehicle) scores on the plan's own samples from its
    start on, without walking new ones; a re-plan on a clue's curves draws fresh ones."""
    import wisar_coordinator.planning.team as team_mod
    from wisar_coordinator.planning.evaluate import ModelSamples

    sc = _scenario(n_uav=2, n_ugv=3)
    plan = plan_team(sc, curves, flat, options=FAST)
    assert plan.success and plan.info['samples'] == 'fresh'
    assert isinstance(plan.state, ModelSamples) and plan.state.ev.n == FAST.samples
    ev0 = plan.state.ev
    pos = {'uav_2': (1500.0, 400.0), 'ugv_1': (-300.0, 700.0), 'ugv_3': (200.0, -900.0)}
    fresh = plan_team(sc, curves, flat, t_start_s=3900.0, positions=pos, vehicles=list(pos),
                      options=FAST)
    assert fresh.info['samples'] == 'fresh'

    def no_walk(*a, **k):
        raise AssertionError('a re-plan on the same curves walked new samples')

    monkeypatch.setattr(team_mod, 'eval_set', no_walk)
    re = plan_team(sc, curves, flat, t_start_s=3900.0, positions=pos, vehicles=list(pos),
                   options=FAST, previous=plan)
    assert re.success and re.info['samples'] == 'carried'
    later = ev0.times >= 3900.0 - 1e-9
    assert_array_equal(re.state.ev.times, ev0.times[later])
    assert_array_equal(re.state.ev.xy, ev0.xy[:, later])
    for name, tr in re.trajectories.items():
        assert tr.t_start == 3900.0 and tr.t_end == 4500.0
        assert_allclose(tr.xy[0], pos[name])
    monkeypatch.undo()
    moved = curves.with_origin((300.0, -200.0), 0.0)
    clue = plan_team(sc, moved, flat, t_start_s=3900.0, positions=pos, vehicles=list(pos),
                     options=FAST, previous=plan)
    assert clue.info['samples'] == 'fresh'
