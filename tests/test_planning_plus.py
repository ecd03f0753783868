"""proposed_plus: Stone's allocation, the sector serpentines, the sample scorer, the plans."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planning_fixtures import analytic_curves
from wisar_coordinator.coverage import first_contacts_reference
from wisar_coordinator.planning import METHODS, plan_team
from wisar_coordinator.planning.curveops import ops_for
from wisar_coordinator.planning.evaluate import EvalSet, make_eval_set
from wisar_coordinator.planning.plus import (PlanScorer, PlusOptions, SerpentineSpec,
                                             band_areas, effort_quantiles,
                                             simulate_serpentines, stone_allocation,
                                             uav_groups)
from wisar_msgs_py.scenario import VehicleSpec, load_scenario
from wisar_msgs_py.terrain import Terrain
from wisar_msgs_py.types import Trajectory

TWO_PI = 2 * math.pi
FAST = PlusOptions(samples=200, eval_dt_s=10.0, band_starts_pct=(10.0, 30.0))


@pytest.fixture(scope='module')
def curves():
    return analytic_curves(t_max_s=6000.0, ellipticity=0.1)


# ------------------------------------------------------------------------------- Stone

def _detect(m, A, phi):
    return float(np.sum(m * (1.0 - np.exp(-phi))))


@pytest.mark.parametrize('seed', range(6))
def test_stone_allocation_is_the_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.01, 1.0, 3)
    A = rng.uniform(0.5, 3.0, 3)
    E = float(rng.uniform(0.2, 6.0))
    phi, lam = stone_allocation(m, A, E)
    assert_allclose(np.sum(phi * A), E, rtol=1e-9)
    assert np.all(phi >= 0)
    # Brute force over the budget simplex: phi_1, phi_2 on a grid, phi_3 from the budget.
    best = -1.0
    g = np.linspace(0.0, E / A[0], 401)
    for p1 in g:
        p2 = np.linspace(0.0, (E - p1 * A[0]) / A[1], 401)
        p3 = (E - p1 * A[0] - p2 * A[1]) / A[2]
        val = m[0] * (1 - np.exp(-p1)) + m[1] * (1 - np.exp(-p2)) + m[2] * (1 - np.exp(-p3))
        best = max(best, float(val.max()))
    ours = _detect(m, A, phi)
    assert ours >= best - 1e-9
    assert ours <= best + 2e-3  # the grid's resolution
    # KKT: cells with effort share the marginal return lam; the others' is below it.
    marg = m / A * np.exp(-phi)
    assert_allclose(marg[phi > 0], lam, rtol=1e-6)
    assert np.all(m[phi == 0] / A[phi == 0] <= lam * (1 + 1e-9))


def test_stone_allocation_edges():
    phi, lam = stone_allocation([0.0, 0.0], [1.0, 1.0], 5.0)
    assert np.all(phi == 0) and lam == math.inf
    phi, _ = stone_allocation([0.5, 0.5], [1.0, 1.0], 0.0)
    assert np.all(phi == 0)
    # Equal cells share equally; a much denser cell gets everything first.
    phi, _ = stone_allocation([0.5, 0.5], [1.0, 1.0], 2.0)
    assert_allclose(phi, [1.0, 1.0])
    phi, _ = stone_allocation([0.9, 0.01], [1.0, 1.0], 1.0)
    assert_allclose(phi, [1.0, 0.0])


def test_effort_quantiles():
    # Equal effort in two bands: two UGVs at the middles of the bands.
    assert_allclose(effort_quantiles([0, 10, 20], [1.0, 1.0], 2), [5.0, 15.0])
    # All effort in the second band: quantiles spread evenly through it.
    assert_allclose(effort_quantiles([0, 10, 20], [0.0, 3.0], 3), [10 + 10 / 6, 15, 20 - 10 / 6])


# ------------------------------------------------------------------------- geometry

def test_lane_steps_and_band_areas_match_the_analytic_curves(curves):
    ops = ops_for(curves)
    th = np.array([0.3, 2.0])
    t = np.array([4000.0, 5000.0])
    p = np.array([30.0, 70.0])
    # r = (0.15 + 0.009 p) t (1 + e cos theta): dr/dp = 0.009 t (1 + e cos theta).
    drdp = 0.009 * t * (1 + 0.1 * np.cos(th))
    # The curve 60 m out on the same bearing (a lane's next lane), by inverting the table;
    # linear in p, so 60 / (dr/dp) percent out (the table is linear in bearing between its
    # 1 degree nodes: 1e-5 of cos).
    out = ops.percentile_at(th, ops.radius(th, t, p) + 60.0, t)
    assert_allclose(out - p, 60.0 / drdp, rtol=1e-5)
    assert_allclose(ops.percentile_at(th, ops.radius(th, t, p), t), p, rtol=1e-12)
    assert_allclose(ops.percentile_at(th, np.array([0.0, 1e7]), t), [0.0, 100.0])
    # Area between two curves of the same shape: integral of r^2/2 over the bearings.
    c0 = analytic_curves(t_max_s=6000.0)
    r = lambda q: (0.15 + 0.009 * q) * 4000.0  # noqa: E731
    a = band_areas(c0, 4000.0, [20.0, 40.0, 60.0])
    exact = math.pi * np.array([r(40) ** 2 - r(20) ** 2, r(60) ** 2 - r(40) ** 2])
    assert_allclose(a, exact, rtol=2e-4)


# ------------------------------------------------------------------------- serpentines

def _spec(curves, band=(30.0, 50.0), n=4, width=TWO_PI / 8, spacing=1.0, t1=4600.0,
          start=(0.0, 0.0), prog=1):
    sec = np.array([(k * width, (k + 1) * width) for k in range(n)])
    if prog < 0:
        sec = sec[::-1]
    return SerpentineSpec(start, 3600.0, t1, 50.0, 30.0, band, sec, prog, spacing)


def test_serpentine_lanes_abut_and_are_flown_at_full_speed(curves):
    res = simulate_serpentines(curves, [_spec(curves), _spec(curves, prog=-1, spacing=0.8)])
    for r, sp in zip(res, (1.0, 0.8)):
        tr = r.trajectory
        step = np.hypot(*np.diff(tr.xy, axis=0).T)
        v = step / np.diff(tr.t)
        # Every step at full speed, but for the lane flown back to a sector's shared edge
        # and the first lane of the next sector, which start where the UAV is (eq. 11 to
        # a point micrometres away: the curve has grown that much).
        assert_allclose(v[1:][step[1:] > 1e-3], 50.0, rtol=1e-6)
        assert np.sum(step[1:] <= 1e-3) <= 2 * len(_spec(curves).sectors_rad)
        rows = r.path
        lane = rows[1:][rows[1:, 5] == 0]
        # Every lane point lies on its curve at its time (IsoCurves, not the planner's ops).
        rc = curves.radius(lane[:, 3], lane[:, 0], lane[:, 4])
        assert_allclose(np.hypot(lane[:, 1], lane[:, 2]), rc, rtol=1e-9, atol=1e-6)
        # Each move to the next lane puts it `spacing` footprint widths (60 m) out or in
        # along that bearing at that time, except the last lane of a sector, which stops
        # on the band's edge.
        hop = rows[rows[:, 5] == 1]
        prev = rows[np.flatnonzero(rows[:, 5] == 1) - 1]
        gap = np.abs(curves.radius(prev[:, 3], prev[:, 0], hop[:, 4])
                     - curves.radius(prev[:, 3], prev[:, 0], prev[:, 4]))
        on_edge = (np.abs(hop[:, 4] - 30.0) < 1e-9) | (np.abs(hop[:, 4] - 50.0) < 1e-9)
        moved = np.abs(hop[:, 4] - prev[:, 4]) > 0
        assert np.sum(moved & ~on_edge) > 10
        assert_allclose(gap[moved & ~on_edge], sp * 60.0, rtol=1e-6)
        assert np.all(gap[moved] <= sp * 60.0 * (1 + 1e-6))
        assert np.all((rows[:, 4] >= 30.0 - 1e-9) & (rows[:, 4] <= 50.0 + 1e-9))


def noisy_curves(seed=0, nb=90, t_max_s=6000.0, dt_s=60.0):
    """Curves as a Monte Carlo table makes them: radii proportional to time, but the
    radius added by each percent differs at random (0.4-1.6 times the analytic one)
    from percent to percent and from bearing to bearing."""
    from planning_fixtures import rate_mps
    from wisar_coordinator.curves import IsoCurves
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, t_max_s + 1e-9, dt_s)
    pcts = np.linspace(0.0, 100.0, 101)
    rate = rate_mps(pcts, 0.15)
    inc = np.diff(rate)[:, None] * rng.uniform(0.4, 1.6, (100, nb))
    per_s = np.concatenate([np.full((1, nb), rate[0]), rate[0] + np.cumsum(inc, axis=0)])
    return IsoCurves(times, pcts, 2 * np.pi * np.arange(nb) / nb,
                     times[:, None, None] * per_s[None])


@pytest.mark.parametrize('kind', ['lopsided', 'noisy'])
def test_serpentine_lanes_abut_along_the_sector(kind):
    """On curves whose percentile spacing changes with bearing (an ellipse), or from one
    percent to the next and one bearing to the next (as a Monte Carlo table's does),
    consecutive lanes stay ``spacing`` footprints apart (radially, on the moving curves)
    at every bearing of the lane, not only where the lane starts.  (Lanes one local
    footprint width in percent apart, the rule before, were 34-109 m apart on the noisy
    table, and left a twentieth of the band unswept on table3's curves.)"""
    lop = (analytic_curves(t_max_s=6000.0, ellipticity=0.5) if kind == 'lopsided'
           else noisy_curves())
    spec = _spec(lop, band=(30.0, 60.0), n=1, width=TWO_PI / 4, t1=4200.0)
    r = simulate_serpentines(lop, [spec], dtheta_rad=TWO_PI / 80)[0]
    rows = r.path[r.path[:, 0] < r.t_first_pass_s]
    lanes = np.split(rows, np.flatnonzero(rows[:, 5] != 0))
    lanes = [ln[ln[:, 5] == 0] for ln in lanes]
    lanes = [ln for ln in lanes if ln.shape[0] >= 5]
    assert len(lanes) >= 4
    checked = 0
    for l0, l1 in zip(lanes, lanes[1:]):
        if l0.shape == l1.shape and np.allclose(l0[:, 4], l1[:, 4]):
            # the lane flown back to the shared edge
            continue
        # Match bearings, then compare radii at the later lane's times.
        for row in l1:
            j = int(np.argmin(np.abs(l0[:, 3] - row[3])))
            if abs(l0[j, 3] - row[3]) > 1e-9 or row[4] >= 60.0 - 1e-9:
                continue
            gap = (curves_radius(lop, row[3], row[0], row[4])
                   - curves_radius(lop, row[3], row[0], l0[j, 4]))
            assert abs(abs(gap) - 60.0) < 1.5, (gap, row)
            checked += 1
    assert checked > 50


def curves_radius(c, th, t, p):
    return float(c.radius(np.array([th]), t, np.array([p]))[0])


def test_serpentine_covers_still_targets_of_its_band(curves):
    """Targets that stay on their curve (the percentile coordinates in which the lanes
    abut) are all met inside the swept sectors, by a plain per-step check."""
    spec = _spec(curves, band=(30.0, 45.0), n=2, spacing=0.9, t1=5400.0)
    r = simulate_serpentines(curves, [spec])[0]
    assert math.isfinite(r.t_first_pass_s) and r.progress > 1.0
    rng = np.random.default_rng(3)
    n = 300
    th = rng.uniform(0.02, 2 * TWO_PI / 8 - 0.02, n)
    p = rng.uniform(30.5, 44.5, n)
    ts = np.arange(3600.0, r.t_first_pass_s, 0.5)
    txy = curves.point(th[:, None], ts[None, :], p[:, None])
    vxy = r.trajectory.position_at(ts)[None]
    k, _ = first_contacts_reference(vxy, txy, [30.0])
    assert np.all(k[:, 0] >= 0)
    # Outside the band nothing near its edge is met.
    p_out = rng.uniform(55.0, 60.0, n)
    k2, _ = first_contacts_reference(vxy, curves.point(th[:, None], ts[None, :],
                                                       p_out[:, None]), [30.0])
    assert np.all(k2[:, 0] < 0)


@pytest.mark.parametrize('seed', range(4))
def test_compiled_serpentines_equal_the_numpy_reference(seed):
    """The compiled loop flies what the numpy loop flies: the same rows (to rounding), lane
    counts, first-pass times and progress, on random batches of specs: both directions,
    several sectors (adjacent or with transits between them), narrow and wide bands, early
    ends, lopsided curves and starts off the curves."""
    from wisar_coordinator.planning.plus import simulate_serpentines_reference
    rng = np.random.default_rng(seed)
    c = analytic_curves(t_max_s=6000.0, ellipticity=float(rng.uniform(0.0, 0.5)))
    specs = []
    for _ in range(int(rng.integers(3, 9))):
        n = int(rng.integers(1, 5))
        width = float(rng.uniform(0.2, 1.2))
        lo0 = float(rng.uniform(0, TWO_PI))
        gap = float(rng.choice([0.0, 0.3]))  # 0: adjacent sectors; else transits
        sec = np.array([(lo0 + k * (width + gap), lo0 + k * (width + gap) + width)
                        for k in range(n)])
        prog = int(rng.choice([1, -1]))
        if prog < 0:
            sec = sec[::-1]
        a = float(rng.uniform(0, 60))
        b = min(100.0, a + float(rng.uniform(0.5, 30)))
        t1 = 3600.0 + float(rng.uniform(300, 2400))
        start = tuple(rng.uniform(-2000, 2000, 2))
        specs.append(SerpentineSpec(start, 3600.0, t1, float(rng.uniform(30, 70)),
                                    float(rng.uniform(15, 40)), (a, b), sec, prog,
                                    float(rng.uniform(0.6, 1.2))))
    dth = float(rng.uniform(TWO_PI / 120, TWO_PI / 40))
    got = simulate_serpentines(c, specs, dtheta_rad=dth)
    ref = simulate_serpentines_reference(c, specs, dtheta_rad=dth)
    assert len(got) == len(ref) == len(specs)
    for g, r in zip(got, ref):
        assert g.path.shape == r.path.shape
        assert_allclose(g.path, r.path, rtol=1e-12, atol=1e-9)
        assert g.lanes == r.lanes
        assert g.t_first_pass_s == pytest.approx(r.t_first_pass_s, rel=1e-12)
        assert g.progress == pytest.approx(r.progress, rel=1e-12)
        assert_allclose(g.trajectory.xy, r.trajectory.xy, rtol=1e-12, atol=1e-9)
    # A cycle cap stops both at the same lane.
    got = simulate_serpentines(c, specs[:2], dtheta_rad=dth, max_cycles=3)
    ref = simulate_serpentines_reference(c, specs[:2], dtheta_rad=dth, max_cycles=3)
    assert [g.lanes for g in got] == [r.lanes for r in ref] == [3, 3]
    assert [g.progress for g in got] == [r.progress for r in ref]


def test_uav_groups_share_the_circle():
    c = analytic_curves(t_max_s=6000.0)
    uavs = [('uav_1', 50.0, 30.0), ('uav_2', 50.0, 30.0), ('uav_3', 100.0, 30.0)]
    at = {n: (0.0, 0.0) for n, _, _ in uavs}
    g = uav_groups(c, uavs, at, 3600.0, 20.0, 12)
    widths = {n: float(np.sum(s[:, 1] - s[:, 0])) for n, (s, _) in g.items()}
    assert_allclose(sum(widths.values()), TWO_PI)
    assert_allclose(widths['uav_3'], 2 * widths['uav_1'])  # twice the sweep rate
    # Scattered UAVs: the longest transit to a group is no longer than the best of every
    # assignment of the UAVs to the three thirds of the circle (brute force).
    pos = {'uav_1': (2000.0, 100.0), 'uav_2': (-1000.0, 1700.0), 'uav_3': (-900.0, -1800.0)}
    same = [(n, 50.0, 30.0) for n, _, _ in uavs]
    g = uav_groups(c, same, pos, 3600.0, 30.0, 12)
    ops = ops_for(c)

    def tt(n, th):
        return float(ops.intercept_time(np.array([th]), np.array([30.0]),
                                        np.array([pos[n][0]]), np.array([pos[n][1]]),
                                        np.array([3600.0]), np.array([50.0]))[0])

    chosen = max(min(tt(n, s[0, 0] if prog > 0 else s[0, 1]), tt(n, s[-1, 1] if prog > 0
                                                                   else s[-1, 0]))
                 for n, (s, prog) in g.items())
    thirds = [TWO_PI * k / 3 for k in range(3)]
    brute = min(max(min(tt(n, lo), tt(n, lo + TWO_PI / 3)) for n, lo in zip(perm, thirds))
                for perm in itertools.permutations(pos))
    assert chosen <= brute + 1e-6


# ------------------------------------------------------------------------------ scorer

def test_scorer_uav_times_equal_a_fine_swept_check(curves):
    sc = load_scenario('table1')
    ev = make_eval_set(sc.target.model, None, curves, 3600.0, 4600.0, 300, 5.0,
                       np.random.default_rng(4))
    # Samples walk the model from the LKP; add still ones on the band so that many are met.
    rng = np.random.default_rng(5)
    th, p = rng.uniform(0, TWO_PI / 4, 300), rng.uniform(30, 50, 300)
    xy = np.concatenate([ev.xy, curves.point(th[:, None], ev.times[None, :], p[:, None])])
    vis = np.ones(xy.shape[:2], bool)
    vis[::7] = False  # some never visible from the air
    ev = EvalSet(ev.times, xy, vis)
    r = simulate_serpentines(curves, [_spec(curves)])[0]
    t_ours = PlanScorer(ev, 4600.0).uav_times(r.trajectory, 30.0, 50.0, 1.5)
    # Reference: both sampled every 0.1 s, the plain per-interval check.
    ts = np.arange(3600.0, 4600.0 + 1e-9, 0.1)
    fine = np.stack([np.interp(ts, ev.times, xy[:, :, 0][i]) for i in range(len(xy))])
    fine = np.stack([fine, np.stack([np.interp(ts, ev.times, xy[:, :, 1][i])
                                     for i in range(len(xy))])], axis=-1)
    k, fr = first_contacts_reference(r.trajectory.position_at(ts)[None], fine, [30.0])
    t_ref = np.where(k[:, 0] >= 0, ts[np.maximum(k[:, 0], 0)] + 0.1 * np.nan_to_num(fr[:, 0]),
                     np.inf)
    t_ref[~vis[:, 0]] = np.inf
    hit = np.isfinite(t_ref)
    assert hit.sum() > 100
    assert np.array_equal(np.isfinite(t_ours), hit)
    assert_allclose(t_ours[hit], t_ref[hit], atol=0.2)
    # The compiled loop (which stops each sample at its first sighting) gives exactly the
    # numpy version's minimum over every pair, here and on a wandering random flight.
    scorer = PlanScorer(ev, 4600.0)
    assert_array_equal(t_ours, scorer.uav_times(r.trajectory, 30.0, 50.0, 1.5,
                                                compiled=False))
    # and with samples that come and go under trees
    scorer = PlanScorer(EvalSet(ev.times, xy, rng.uniform(size=vis.shape) < 0.6), 4600.0)
    tt = np.sort(rng.uniform(3550.0, 4650.0, 400))
    # random hops across the band where the still samples are
    wander = Trajectory(tt, curves.point(rng.uniform(0, TWO_PI / 4, 400), tt,
                                         rng.uniform(25, 55, 400)))
    for radius in (10.0, 30.0, 80.0):
        fast = scorer.uav_times(wander, radius, 60.0, 1.5)
        assert np.isfinite(fast).sum() > 20
        assert_array_equal(fast, scorer.uav_times(wander, radius, 60.0, 1.5, compiled=False))


# ------------------------------------------------------------------------------- plans

def _scenario(n_uav=2, n_ugv=4, t0=3600.0, t1=4800.0):
    sc = load_scenario('table1')
    uavs = tuple(VehicleSpec(f'uav_{i + 1}', 'uav', i + 1, 50.0, 30.0, (0.0, 0.0))
                 for i in range(n_uav))
    ugvs = tuple(VehicleSpec(f'ugv_{i + 1}', 'ugv', i + 1, 5.0, 5.0, (0.0, 0.0))
                 for i in range(n_ugv))
    team = dataclasses.replace(sc.team, uavs=uavs, ugvs=ugvs)
    return dataclasses.replace(sc, team=team, start_s=t0, end_s=t1, method='proposed_plus')


def test_plans_respect_speeds_and_obstacles(curves):
    assert 'proposed_plus' in METHODS
    sc = _scenario()
    base = Terrain.flat(16000, 20)
    xs, ys = base.cell_centres()
    obs = np.zeros((ys.size, xs.size), bool)
    for cx, cy in ((1500.0, 0.0), (-800.0, 1300.0), (0.0, -1700.0)):
        obs |= np.hypot(xs[None, :] - cx, ys[:, None] - cy) < 250
    ter = Terrain(base.origin_xy, 20, np.zeros(obs.shape), np.zeros(obs.shape, bool), obs)
    plan = plan_team(sc, curves, ter, options=FAST)
    again = plan_team(sc, curves, ter, options=FAST)
    assert plan.success, plan.message
    assert plan.method == 'proposed_plus'
    assert set(plan.trajectories) == {'uav_1', 'uav_2', 'ugv_1', 'ugv_2', 'ugv_3', 'ugv_4'}
    for name, tr in plan.trajectories.items():
        assert tr.t_start == 3600.0 and tr.t_end == 4800.0
        assert np.array_equal(tr.xy, again.trajectories[name].xy)
        v = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
        vmax = 50.0 if name.startswith('uav') else 5.0
        assert v.max() <= vmax * (1 + 1e-6), name
        if name.startswith('ugv'):
            assert ter.traversable(tr.resample(1.0).xy).all(), name
    # A re-plan from scattered positions, later, for a subset.
    pos = {'uav_1': (1200.0, -300.0), 'ugv_2': (-400.0, 900.0)}
    re = plan_team(sc, curves, ter, t_start_s=4200.0, positions=pos,
                   vehicles=['uav_1', 'ugv_2'], options=FAST)
    assert set(re.trajectories) == {'uav_1', 'ugv_2'}
    for name, tr in re.trajectories.items():
        assert tr.t_start == 4200.0 and tr.t_end == 4800.0
        assert_allclose(tr.xy[0], pos[name])


def test_a_re_plan_on_the_same_curves_takes_on_the_plans_model_samples(curves):
    """A lost-vehicle re-plan (the same curves) carries on the samples of the plan it
    replaces, from its own start on: the same paths at the same times, the first row
    interpolated at a start between two sample times.  A re-plan after a clue (the curves
    moved) or with other sample settings, or without the plan replaced, draws fresh ones."""
    sc = _scenario()
    keep_all = dataclasses.replace(FAST, unfound_only=False)  # every sample carried on
    plan = plan_team(sc, curves, None, options=keep_all)
    ev0 = plan.state.ev
    assert plan.info['samples'] == 'fresh' and ev0.n == FAST.samples
    pos = {'uav_1': (1200.0, -300.0), 'ugv_2': (-400.0, 900.0)}
    for t in (4200.0, 4205.0):  # on a sample time, and between two
        re = plan_team(sc, curves, None, t_start_s=t, positions=pos,
                       vehicles=['uav_1', 'ugv_2'], options=keep_all, previous=plan)
        assert re.success and re.info['samples'] == 'carried'
        ev = re.state.ev
        later = ev0.times > t + 1e-9
        assert ev.times[0] == t
        assert_array_equal(ev.times[1:], ev0.times[later])
        assert_array_equal(ev.xy[:, 1:], ev0.xy[:, later])
        k = int(np.searchsorted(ev0.times, t))
        if ev0.times[k] == t:
            assert_array_equal(ev.xy[:, 0], ev0.xy[:, k])
        else:  # halfway: the mean of the two sample times around it
            assert_allclose(ev.xy[:, 0], 0.5 * (ev0.xy[:, k - 1] + ev0.xy[:, k]), atol=1e-9)
    # the re-plan's own plan carries them on again
    again = plan_team(sc, curves, None, t_start_s=4400.0, positions=pos,
                      vehicles=['uav_1', 'ugv_2'], options=FAST, previous=re)
    assert again.info['samples'] == 'carried'
    moved = curves.with_origin((300.0, -200.0), 0.0)
    other = dataclasses.replace(FAST, samples=150)
    for kw in ({'previous': None}, {'previous': plan, 'options': other},
               {'previous': plan, 'curves': moved}):
        args = {'options': FAST, 'curves': curves, **kw}
        c = args.pop('curves')
        re = plan_team(sc, c, None, t_start_s=4200.0, positions=pos,
                       vehicles=['uav_1', 'ugv_2'], **args)
        assert re.info['samples'] == 'fresh', kw


def test_a_re_plan_scores_only_the_samples_the_plan_replaced_did_not_sweep(curves):
    """The posterior: after a lost vehicle, the carried samples less those any vehicle of
    the plan replaced swept before the re-plan (a swept-disk reference check); after a clue,
    fresh samples from the clue's time less those swept since, as many as an independent
    dense check of other walkers gives."""
    from wisar_coordinator.motion import simulate_paths

    sc = _scenario()
    plan = plan_team(sc, curves, None, options=FAST)
    ev0 = plan.state.ev
    t = 4205.0
    pos = {'uav_1': (1200.0, -300.0), 'ugv_2': (-400.0, 900.0)}
    re = plan_team(sc, curves, None, t_start_s=t, positions=pos, vehicles=['uav_1', 'ugv_2'],
                   options=FAST, previous=plan)
    early = ev0.times < t
    k = int(np.searchsorted(ev0.times, t))
    times = np.append(ev0.times[early], t)
    xy = np.concatenate([ev0.xy[:, early], 0.5 * (ev0.xy[:, k - 1:k] + ev0.xy[:, k:k + 1])],
                        axis=1)
    names = sorted(plan.trajectories)
    radii = np.array([30.0 if n.startswith('uav') else 5.0 for n in names])
    # Dense reference: 0.1 s samples of the vehicles (their own paths) and of the samples
    # (straight between their sample times).
    fine = np.arange(times[0], t + 1e-9, 0.1)
    j = np.clip(np.searchsorted(times, fine, side='right') - 1, 0, times.size - 2)
    f = ((fine - times[j]) / (times[j + 1] - times[j]))[None, :, None]
    dense = ((1.0 - f) * xy[:, j] + f * xy[:, j + 1]).astype(np.float32)
    swept = np.zeros(ev0.n, bool)
    for n, r in zip(names, radii):
        v = plan.trajectories[n].position_at(fine).astype(np.float32)
        swept |= (np.hypot(dense[..., 0] - v[:, 0], dense[..., 1] - v[:, 1]) <= r).any(axis=1)
    assert 10 < swept.sum() < 150
    assert re.info['samples_swept_before'] == swept.sum()
    ev = re.state.ev
    assert ev.n == ev0.n - swept.sum()
    assert_array_equal(ev.xy[:, 1:], ev0.xy[~swept][:, ev0.times > t])
    # After a clue on uav_1's path, 60 s before the plan's start: the walks from then, less
    # what the plan swept up to the re-plan.
    many = dataclasses.replace(FAST, samples=1000)
    big = plan_team(sc, curves, None, options=many)
    spot = tuple(float(c) for c in big.trajectories['uav_1'].position_at(3750.0))
    moved = curves.with_origin(spot, 3540.0)
    t = 3900.0
    clue = plan_team(sc, moved, None, t_start_s=t, positions=pos, vehicles=['uav_1', 'ugv_2'],
                     options=many, previous=big)
    assert clue.info['samples'] == 'fresh'
    share = clue.info['samples_swept_before'] / 1000.0
    assert clue.state.ev.n == 1000 - clue.info['samples_swept_before']
    fine = np.arange(3600.0, t + 1e-9, 0.2)
    walk = simulate_paths(sc.target.model, None, 3000, fine - 3540.0, np.random.default_rng(4),
                          start_xy=spot, lkp=spot).astype(np.float32)
    hit = np.zeros(3000, bool)
    for n, r in zip(names, radii):
        v = big.trajectories[n].position_at(fine).astype(np.float32)
        hit |= (np.hypot(walk[..., 0] - v[:, 0], walk[..., 1] - v[:, 1]) <= r).any(axis=1)
    assert hit.mean() > 0.05
    assert share == pytest.approx(hit.mean(), abs=0.04)


def test_finds_more_than_the_paper_method_on_fixed_targets():
    """Common random numbers: the same 300 targets, the mission engine, Table 1's search."""
    from wisar_coordinator.context import MissionContext
    from wisar_sim.engine import run_targets

    sc = load_scenario('table1')
    ctx = MissionContext.from_scenario(sc)
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(300)]
    found = {}
    for m in ('proposed', 'proposed_plus'):
        res = run_targets(ctx, m, seeds)
        found[m] = sum(r.found for r in res)
    assert found['proposed_plus'] > found['proposed'] + 10, found
    # The joint choice: the chosen candidate scores at most one paired standard error
    # (sqrt(samples the two score differently) / N, unit weights) below the best, and the
    # candidates differ by far more than that.
    plan = ctx.team_plan('proposed_plus')
    cands = plan.info['candidates']
    scores = [c['score'] for c in cands]
    n = PlusOptions().samples
    assert max(scores) - min(scores) > 3.0 / math.sqrt(n)
    chosen, = [c for c in cands if c['chosen']]
    assert chosen['score'] == plan.info['score']
    assert max(scores) - chosen['score'] <= math.sqrt(chosen['discordant']) / n + 1e-4


@pytest.mark.parametrize('passes', [(), (0,), (1, 2.0), (True,), 2, (11,)])
def test_bad_pass_counts_are_refused_with_one_line(passes):
    with pytest.raises(ValueError, match=r'^PlusOptions\.passes: must list pass counts '
                                         r'from 1 to 10, got '):
        PlusOptions(passes=passes).validate()
    PlusOptions(passes=(1, 2, 3)).validate()


@pytest.mark.parametrize('seed', range(3))
def test_a_find_counts_only_while_the_sample_stays_in_the_open(seed):
    """PlanScorer.confirmable against a sample-by-sample check: with hidden_breaks_track a
    UAV find at ``ta`` counts when ``ta + eta <= t_end`` and the sample is visible at every
    sample time from the one nearest ``ta`` to the last one before ``ta + eta``; without it,
    the time alone decides.  Also on carried sample times (the first interval shorter)."""
    rng = np.random.default_rng(seed)
    for times in (np.arange(0.0, 1001.0, 10.0),
                  np.concatenate([[3.0], np.arange(10.0, 1001.0, 10.0)])):
        n = 400
        vis = rng.random((n, times.size)) > 0.08
        ev = EvalSet(times, np.zeros((n, times.size, 2)), vis)
        idx = np.arange(n)
        ta = rng.uniform(times[0], 900.0, n)
        eta = rng.uniform(0.0, 200.0, n)
        with_h = PlanScorer(ev, 1000.0, hidden_breaks_track=True).confirmable(idx, ta, eta)
        without = PlanScorer(ev, 1000.0).confirmable(idx, ta, eta)
        assert_array_equal(without, ta + eta <= 1000.0)
        want = np.zeros(n, bool)
        for i in range(n):
            if ta[i] + eta[i] > 1000.0:
                continue
            k0 = int(np.argmin(np.abs(times - ta[i])))
            k1 = max(k0, int(np.flatnonzero(times <= ta[i] + eta[i])[-1]))
            want[i] = bool(vis[i, k0:k1 + 1].all())
        assert_array_equal(with_h, want)
        assert 0 < want.sum() < without.sum()  # the rule bites, and not everywhere
    # Where every sample is visible the rule changes nothing.
    ev = EvalSet(times, np.zeros((5, times.size, 2)), np.ones((5, times.size), bool))
    s = PlanScorer(ev, 1000.0, hidden_breaks_track=True)
    assert_array_equal(s.confirmable(np.arange(5), np.full(5, 100.0), np.full(5, 50.0)),
                       np.ones(5, bool))


def _check_found(plan, sc, curves, n=3000, seed=99):
    """Share of ``n`` independent model samples (a stream of their own) the plan finds,
    by the planner's own rule (a UAV find counts when a UGV can still confirm it)."""
    ev = make_eval_set(sc.target.model, None, curves, plan.t_start_s, plan.t_end_s, n, 10.0,
                       np.random.default_rng(seed))
    s = PlanScorer(ev, plan.t_end_s)
    specs = {v.name: v for v in sc.team.vehicles}
    vt = float(sc.target.model.speed_max_mps)
    t_u = np.full(ev.n, np.inf)
    for name, tr in plan.trajectories.items():
        if specs[name].kind == 'uav':
            t_u = np.minimum(t_u, s.uav_times(tr, specs[name].radius_m,
                                              specs[name].speed_mps, vt))
    g = [name for name in plan.trajectories if specs[name].kind == 'ugv']
    trs = [plan.trajectories[name] for name in g]
    t_g = s.ugv_times(trs, [specs[name].radius_m for name in g])
    return float(np.mean(s.team_found(t_u, t_g, trs, [specs[name].speed_mps for name in g])))


def _strong(n_uav):
    """``n_uav`` fast UAVs (80 m/s, 40 m) called early: one pass can cover the whole
    distribution before the end."""
    sc = _scenario(n_uav=n_uav, t0=1800.0, t1=3600.0)
    uavs = tuple(dataclasses.replace(u, speed_mps=80.0, radius_m=40.0) for u in sc.team.uavs)
    return dataclasses.replace(sc, team=dataclasses.replace(sc.team, uavs=uavs))


@pytest.mark.parametrize('n_uav', [2, 3])
def test_a_team_that_finishes_early_sweeps_a_narrower_band_again(curves, n_uav):
    """Where a band start's single pass covers the whole distribution (to 100 %), the
    joint choice also tries a narrower band swept twice; for a team whose single pass ends
    early, that plan finds more of independent samples than the best single pass.  A team
    whose bands stop short of 100 % tries no second pass (the same candidates, the same
    plan)."""
    o = dataclasses.replace(FAST, samples=300, band_starts_pct=(5.0, 20.0))
    sc = _strong(n_uav)
    one = plan_team(sc, curves, None, options=dataclasses.replace(o, passes=(1,)))
    two = plan_team(sc, curves, None, options=o)
    assert o.passes == (1, 2)
    whole = {c['band_pct'][0] for c in one.info['candidates'] if c['band_pct'][1] == 100.0}
    # the premise: some band start's single pass covers the whole distribution and ends early
    assert any(c['band_pct'][1] == 100.0 and c['progress'] > 1.0
               for c in one.info['candidates'])
    twice = [c for c in two.info['candidates'] if c['passes'] == 2]
    assert {c['band_pct'][0] for c in twice} == whole
    for c in twice:
        assert c['band_pct'][1] < 100.0 and c['progress'] <= 2.0
    assert two.info['uav_band_pct'][1] < 100.0
    assert max(two.info['uav_progress'].values()) > 1.0
    got1, got2 = _check_found(one, sc, curves), _check_found(two, sc, curves)
    assert got2 > got1 + 0.005, (got1, got2)
    # A team whose bands stop short of 100 %: no second-pass candidates, the same plan.
    weak = _scenario()
    a = plan_team(weak, curves, None, options=dataclasses.replace(o, passes=(1,)))
    b = plan_team(weak, curves, None, options=o)
    assert all(c['band_pct'][1] < 100.0 for c in a.info['candidates'])
    assert all(c['passes'] == 1 for c in b.info['candidates'])
    for name in a.trajectories:
        assert_array_equal(a.trajectories[name].xy, b.trajectories[name].xy)


# ------------------------------------------------------------------------------ closers

def test_pursue_keeps_to_speed_and_ground_and_reaches_the_goal():
    from wisar_coordinator.planning.plus import pursue
    from wisar_msgs_py.types import Trajectory

    goal_path = Trajectory(np.array([0.0, 600.0]), np.array([[1500.0, 0.0], [1500.0, 900.0]]))
    goal = goal_path.position_at
    # Flat: straight steps at full speed until it is on the (slower) goal, then with it.
    tr = pursue(None, (0.0, 0.0), 0.0, 600.0, 5.0, goal, step_s=10.0)
    v = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
    assert v.max() <= 5.0 + 1e-9
    assert tr.t[0] == 0.0 and tr.t[-1] == 600.0
    assert np.hypot(*(tr.position_at(600.0) - goal(600.0))) < 1.0
    # An obstacle wall between the start and the goal: around it, never through it.
    base = Terrain.flat(6000, 20)
    xs, ys = base.cell_centres()
    obs = (np.abs(xs[None, :] - 700.0) < 60) & (np.abs(ys[:, None]) < 1200)
    ter = Terrain(base.origin_xy, 20, np.zeros(obs.shape), np.zeros(obs.shape, bool), obs)
    tr = pursue(ter, (0.0, 0.0), 0.0, 900.0, 5.0, lambda t: np.array([1500.0, 0.0]),
                step_s=20.0)
    assert ter.traversable(tr.resample(1.0).xy).all()
    v = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
    assert v.max() <= 5.0 * (1 + 1e-6)
    # The detour (about 2 x 1270 m + 200 m) takes longer than the straight 300 s ...
    d = np.hypot(*(tr.xy - np.array([1500.0, 0.0])).T)
    arrive = tr.t[np.argmax(d < 25.0)]
    assert d.min() < 25.0 and arrive > 450.0


def test_closers_confirm_late_finds(curves):
    """A UAV sweeping far from every UGV near the end: UGVs sent to it are chosen, because
    on the samples they confirm finds that would otherwise come too late."""
    from wisar_coordinator.planning.plus import _closers
    from wisar_coordinator.planning.ugv import UgvSpec
    from wisar_msgs_py.types import Trajectory

    # Still samples on the band's curves, so that the UAV finds many all along its sweep.
    rng = np.random.default_rng(8)
    times = np.arange(3600.0, 4600.0 + 1e-9, 5.0)
    th, p = rng.uniform(0.0, math.pi, 400), rng.uniform(30.0, 50.0, 400)
    xy = curves.point(th[:, None], times[None, :], p[:, None])
    ev = EvalSet(times, xy, np.ones(xy.shape[:2], bool))
    sim = simulate_serpentines(curves, [_spec(curves, t1=4600.0)])[0]
    far = (-4000.0, -4000.0)
    u_late = sim.trajectory.position_at(4200.0)
    near = tuple(u_late * (1.0 + 1500.0 / np.hypot(*u_late)))  # 1.5 km further out
    ugvs = [UgvSpec('ugv_1', 5.0, 5.0, far), UgvSpec('ugv_2', 5.0, 5.0, near)]
    trajs = {'uav_1': sim.trajectory,
             'ugv_1': Trajectory(np.array([3600.0, 4600.0]), np.array([far, far])),
             'ugv_2': Trajectory(np.array([3600.0, 4600.0]), np.array([near, near]))}
    o = PlusOptions(closing_s=(600.0,), closers_per_uav=(1,))
    scorer = PlanScorer(ev, 4600.0)
    out, rec = _closers(scorer, None, None, trajs, {'uav_1': 50.0}, {'uav_1': 30.0}, 1.5,
                        ugvs, 4600.0, o)
    assert rec['chosen'] is not None
    (m, n), = rec['chosen']['ugvs'].items()
    assert m == 'ugv_2' and n == 'uav_1'  # the nearer UGV
    assert rec['tried'][1]['score'] > rec['tried'][0]['score']
    # Before leaving, the closer is where it was; afterwards it heads for the UAV.
    assert_allclose(out['ugv_2'].position_at(3999.0), near)
    ts = np.arange(4400.0, 4600.0, 10.0)
    u = sim.trajectory.position_at(ts)
    d_new = np.hypot(*(u - out['ugv_2'].position_at(ts)).T)
    d_old = np.hypot(*(u - np.asarray(near)).T)
    assert np.mean(d_new) < 0.5 * np.mean(d_old)
    assert out['ugv_1'] is trajs['ugv_1']


def test_candidate_scoring_counts_the_late_finds_closers_confirm(curves):
    """A candidate's late UAV finds count when a UGV at the UAV's coming centroid (the
    closers of the final plan) could reach them by the end: checked on samples still in
    percentile against the same rule evaluated from a 1 s sampling of the UAV's path."""
    from wisar_coordinator.planning.plus import _closer_confirms

    rng = np.random.default_rng(9)
    times = np.arange(3600.0, 4600.0 + 1e-9, 5.0)
    th, p = rng.uniform(0.0, math.pi, 500), rng.uniform(30.0, 50.0, 500)
    xy = curves.point(th[:, None], times[None, :], p[:, None])
    scorer = PlanScorer(EvalSet(times, xy, np.ones(xy.shape[:2], bool)), 4600.0)
    sim = simulate_serpentines(curves, [_spec(curves, t1=4600.0)])[0]
    t_u = scorer.uav_times(sim.trajectory, 30.0, 50.0, 1.5)
    cand = {'sims': {'uav_1': sim}, 'uav_t': t_u, 'uav_each': {'uav_1': t_u}}
    got = _closer_confirms(scorer, cand, 600.0, 240.0, 5.0)
    late = np.isfinite(t_u) & (t_u >= 4000.0)
    assert not got[~late].any()
    # Reference: the UAV's mean position over [t, t + 240] from 1 s samples; the target
    # where it is at the sighting; ETA twice the straight line at 5 m/s plus 60 s.
    ref = np.zeros_like(got)
    for i in np.flatnonzero(late):
        ts = np.minimum(t_u[i] + np.arange(0.0, 240.0 + 1e-9, 1.0), 4600.0)
        g = sim.trajectory.position_at(ts).mean(axis=0)
        pos = np.array([np.interp(t_u[i], times, xy[i, :, k]) for k in (0, 1)])
        ref[i] = t_u[i] + 2.0 * np.hypot(*(g - pos)) / 5.0 + 60.0 <= 4600.0
    assert 20 < ref.sum() < late.sum()  # some confirmed, some too late
    assert np.mean(got[late] != ref[late]) < 0.03


def test_shared_groups_split_the_circle_tightest_against_brute_force():
    """UAVs grouped for fewer closing UGVs: contiguous in bearing, sizes within one, and the
    least total angular span, against every placement of the cuts between neighbours."""
    from wisar_coordinator.planning.plus import shared_groups

    rng = np.random.default_rng(21)
    for trial in range(60):
        n = int(rng.integers(2, 8))
        g = int(rng.integers(1, n + 1))
        ang = rng.uniform(0.0, TWO_PI, n)
        r = rng.uniform(500.0, 3000.0, n)
        centre = (100.0, -50.0)
        pts = np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], axis=1)
        got = shared_groups(pts, g, centre)
        assert sorted(i for grp in got for i in grp) == list(range(n))
        sizes = sorted(len(grp) for grp in got)
        assert sizes[-1] - sizes[0] <= 1 and len(got) == g

        def span(grp):
            return sum(float(np.mod(ang[b] - ang[a], TWO_PI)) for a, b in zip(grp, grp[1:]))

        # Brute force: the n gaps between neighbours in bearing; cutting g of them gives
        # contiguous groups whose total span is the full turn less the cut gaps.
        order = np.argsort(ang)
        gaps = np.mod(np.roll(ang[order], -1) - ang[order], TWO_PI)  # after order[i]
        if n == 1 or g == 1:
            best = min(TWO_PI - gaps[i] for i in range(n))
        else:
            best = np.inf
            for cuts in itertools.combinations(range(n), g):
                lens = np.diff(np.append(cuts, cuts[0] + n))
                if lens.max() - lens.min() <= 1:
                    best = min(best, TWO_PI - gaps[list(cuts)].sum())
        assert sum(span(grp) for grp in got) == pytest.approx(best, abs=1e-9)
    with pytest.raises(ValueError, match='3 groups of 2 points'):
        shared_groups(pts[:2], 3, centre)


def _two_uav_team(curves):
    """Two UAVs on neighbouring sectors of the 30-50 % band and samples still on it."""
    rng = np.random.default_rng(8)
    times = np.arange(3600.0, 4600.0 + 1e-9, 5.0)
    th, p = rng.uniform(0.0, math.pi / 2, 400), rng.uniform(30.0, 50.0, 400)
    xy = curves.point(th[:, None], times[None, :], p[:, None])
    ev = EvalSet(times, xy, np.ones(xy.shape[:2], bool))
    spec_b = dataclasses.replace(_spec(curves, n=2), sectors_rad=np.array(
        [(TWO_PI / 8, 3 * TWO_PI / 16), (3 * TWO_PI / 16, TWO_PI / 4)]))
    sims = simulate_serpentines(curves, [_spec(curves, n=2), spec_b])
    return ev, {'uav_1': sims[0], 'uav_2': sims[1]}


def test_fewer_ugvs_than_uavs_close_on_a_group_of_uavs(curves):
    """One UGV for two UAVs far from it near the end: no closer per UAV is possible, so the
    UGV closes on the pair (the mean of their centroids), chosen because on the samples it
    confirms late finds that would otherwise come too late."""
    from wisar_coordinator.planning.plus import _closers, pursue, uav_centroid
    from wisar_coordinator.planning.ugv import UgvSpec

    ev, sims = _two_uav_team(curves)
    mid = np.mean([s.trajectory.position_at(4200.0) for s in sims.values()], axis=0)
    far = tuple(mid * (1.0 + 1500.0 / np.hypot(*mid)))  # 1.5 km further out
    ugvs = [UgvSpec('ugv_1', 5.0, 5.0, far)]
    trajs = {n: s.trajectory for n, s in sims.items()}
    trajs['ugv_1'] = Trajectory(np.array([3600.0, 4600.0]), np.array([far, far]))
    o = PlusOptions(closing_s=(600.0, 900.0), closers_per_uav=(1,))
    scorer = PlanScorer(ev, 4600.0)
    out, rec = _closers(scorer, None, None, trajs, {'uav_1': 50.0, 'uav_2': 50.0},
                        {'uav_1': 30.0, 'uav_2': 30.0}, 1.5, ugvs, 4600.0, o,
                        centre=tuple(ops_for(curves).lkp))
    assert [t.get('shared', False) for t in rec['tried']] == [False, True, True]
    assert rec['chosen'] is not None and rec['chosen']['ugvs'] == {
        'ugv_1': ['uav_1', 'uav_2']}
    assert max(t['score'] for t in rec['tried'][1:]) > rec['tried'][0]['score']
    t_c = 4600.0 - rec['chosen']['closing_s']
    assert_allclose(out['ugv_1'].position_at(t_c - 1.0), far)
    # Afterwards it pursues the pair's mean centroid: nearer it at the end than it was, and
    # the very ride pursue() makes of that goal.
    goal = [uav_centroid(trajs[n], 240.0) for n in ('uav_1', 'uav_2')]
    mean_goal = np.mean([g(4600.0) for g in goal], axis=0)
    assert np.hypot(*(out['ugv_1'].position_at(4600.0) - mean_goal)) < 0.5 * np.hypot(
        *(np.asarray(far) - mean_goal))
    ref = pursue(None, far, t_c, 4600.0, 5.0, lambda t: np.mean([g(t) for g in goal], axis=0),
                 step_s=o.ugv_step_s)
    ts = np.linspace(t_c, 4600.0, 37)
    assert_allclose(out['ugv_1'].position_at(ts), ref.position_at(ts), atol=1e-6)
    assert out['uav_1'] is trajs['uav_1']


def test_shared_closers_go_to_the_groups_they_reach_soonest(curves):
    """Three UAVs (two neighbours and one across the circle) and two UGVs, one near each
    side: the neighbours form one group, and each UGV closes on the group beside it."""
    from wisar_coordinator.planning.plus import _closers
    from wisar_coordinator.planning.ugv import UgvSpec

    ev, sims = _two_uav_team(curves)
    spec_c = dataclasses.replace(_spec(curves, n=2), sectors_rad=np.array(
        [(math.pi, 9 * math.pi / 8), (9 * math.pi / 8, 5 * math.pi / 4)]))
    sims['uav_3'] = simulate_serpentines(curves, [spec_c])[0]
    rng = np.random.default_rng(3)
    th, p = rng.uniform(math.pi, 5 * math.pi / 4, 200), rng.uniform(30.0, 50.0, 200)
    xy = np.concatenate([ev.xy, curves.point(th[:, None], ev.times[None, :], p[:, None])])
    ev = EvalSet(ev.times, xy, np.ones(xy.shape[:2], bool))

    def beyond(names):
        m = np.mean([sims[n].trajectory.position_at(4200.0) for n in names], axis=0)
        return tuple(m * (1.0 + 1500.0 / np.hypot(*m)))
    starts = {'ugv_a': beyond(['uav_3']), 'ugv_b': beyond(['uav_1', 'uav_2'])}
    ugvs = [UgvSpec(n, 5.0, 5.0, xy0) for n, xy0 in starts.items()]
    trajs = {n: s.trajectory for n, s in sims.items()}
    for n, xy0 in starts.items():
        trajs[n] = Trajectory(np.array([3600.0, 4600.0]), np.array([xy0, xy0]))
    o = PlusOptions(closing_s=(600.0,), closers_per_uav=(1,))
    _, rec = _closers(PlanScorer(ev, 4600.0), None, None, trajs,
                      {n: 50.0 for n in sims}, {n: 30.0 for n in sims}, 1.5, ugvs, 4600.0,
                      o, centre=tuple(ops_for(curves).lkp))
    assert rec['chosen'] is not None
    assert rec['chosen']['ugvs'] == {'ugv_a': ['uav_3'], 'ugv_b': ['uav_1', 'uav_2']}


def test_candidate_scoring_of_shared_closers_uses_the_group_centroid(curves):
    """With one UGV for two UAVs, a late UAV find counts when a UGV at the mean of the two
    UAVs' centroids could reach it by the end: against that rule from 1 s samplings."""
    from wisar_coordinator.planning.plus import _closer_confirms

    ev, sims = _two_uav_team(curves)
    scorer = PlanScorer(ev, 4600.0)
    each = {n: scorer.uav_times(s.trajectory, 30.0, 50.0, 1.5) for n, s in sims.items()}
    t_u = np.minimum(each['uav_1'], each['uav_2'])
    cand = {'sims': sims, 'uav_t': t_u, 'uav_each': each}
    lkp = tuple(ops_for(curves).lkp)
    got = _closer_confirms(scorer, cand, 600.0, 240.0, 5.0, n_ugvs=1, centre=lkp)
    own = _closer_confirms(scorer, cand, 600.0, 240.0, 5.0, n_ugvs=2, centre=lkp)
    late = np.isfinite(t_u) & (t_u >= 4000.0)
    assert not got[~late].any()
    ref = np.zeros_like(got)
    for i in np.flatnonzero(late):
        ts = np.minimum(t_u[i] + np.arange(0.0, 240.0 + 1e-9, 1.0), 4600.0)
        g = np.mean([s.trajectory.position_at(ts).mean(axis=0) for s in sims.values()],
                    axis=0)
        pos = np.array([np.interp(t_u[i], ev.times, ev.xy[i, :, k]) for k in (0, 1)])
        ref[i] = t_u[i] + 2.0 * np.hypot(*(g - pos)) / 5.0 + 60.0 <= 4600.0
    assert 10 < ref.sum() < late.sum()
    assert np.mean(got[late] != ref[late]) < 0.03
    # A UGV per UAV (at its own centroid) confirms more of them than one for the pair.
    assert own.sum() > got.sum()


def test_ugvs_alone_early_in_a_search_spiral_out_from_the_lkp(curves):
    """No UAV, and a search called a minute after the person was lost: the mass is a few
    tens of metres across and spreading, so UGVs spiralling out from the LKP (AM-1's arms)
    find more of the model samples than UGVs on curves, and the plan takes them; each UGV
    still starts where it is (one away from the LKP drives there first), keeps to its speed
    and the window, and has no curve."""
    from wisar_coordinator.planning.am1 import ugv_arms

    sc = _scenario(n_uav=0, n_ugv=3, t0=60.0, t1=1860.0)
    away = (400.0, -300.0)
    ugvs = tuple(dataclasses.replace(v, start=away) if v.name == 'ugv_3' else v
                 for v in sc.team.ugvs)
    sc = dataclasses.replace(sc, team=dataclasses.replace(sc.team, ugvs=ugvs))
    plan = plan_team(sc, curves, None, options=FAST)
    assert plan.success, plan.message
    cands = plan.info['candidates']
    spiral = [c for c in cands if c['ugv_spiral_m'] is not None]
    on_curves = [c for c in cands if c['ugv_spiral_m'] is None]
    assert len(spiral) == 1 and on_curves
    assert spiral[0]['chosen'] and spiral[0]['score'] > max(c['score'] for c in on_curves)
    assert plan.ugv_curves_pct == {}
    r = plan.info['ugv_spiral_m']
    assert r == pytest.approx(spiral[0]['ugv_spiral_m'], abs=0.06)
    want = ugv_arms(tuple(curves.lkp), ugvs, r, 60.0, 1860.0, None,
                    {v.name: v.start for v in ugvs})
    for v in ugvs:
        tr = plan.trajectories[v.name]
        assert tr.t_start == 60.0 and tr.t_end == 1860.0
        assert_allclose(tr.xy[0], v.start)
        speed = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
        assert speed.max() <= v.speed_mps * (1 + 1e-6)
        ts = np.linspace(60.0, 1860.0, 50)
        assert_allclose(tr.position_at(ts), want[v.name].position_at(ts), atol=1e-6)
    # Round an obstacle on their way out (a wall 200 m east of the LKP): no step through it.
    base = Terrain.flat(16000, 20)
    xs, ys = base.cell_centres()
    obs = (np.abs(xs[None, :] - 200.0) < 30) & (np.abs(ys[:, None]) < 150)
    ter = Terrain(base.origin_xy, 20, np.zeros(obs.shape), np.zeros(obs.shape, bool), obs)
    walled = plan_team(sc, curves, ter, options=FAST)
    assert walled.success and walled.info.get('ugv_spiral_m')
    for v in ugvs:
        tr = walled.trajectories[v.name]
        assert ter.traversable(tr.resample(1.0).xy).all(), v.name
        speed = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
        assert speed.max() <= v.speed_mps * (1 + 1e-6)
    # Without the option, curves only: the same candidates less the spiral.
    plain = plan_team(sc, curves, None, options=dataclasses.replace(FAST, ugv_spiral_extents=()))
    assert [c['score'] for c in plain.info['candidates']] == [c['score'] for c in on_curves]
    assert plain.ugv_curves_pct
    with pytest.raises(ValueError, match='ugv_spiral_extents'):
        plan_team(sc, curves, None, options=dataclasses.replace(FAST, ugv_spiral_extents=(1.5,)))


def test_with_uavs_late_in_a_search_the_curves_beat_the_spirals(curves):
    """An hour into the search, with UAVs: the UGVs on curves (Stone's allocation of what
    the UAVs leave) score above the spiral candidates, which are tried and not chosen."""
    plan = plan_team(_scenario(), curves, None, options=FAST)
    cands = plan.info['candidates']
    spiral = [c for c in cands if c['ugv_spiral_m'] is not None]
    assert spiral and not any(c['chosen'] for c in spiral)
    assert max(c['score'] for c in cands if c['ugv_spiral_m'] is None) > max(
        c['score'] for c in spiral)
    assert plan.ugv_curves_pct
