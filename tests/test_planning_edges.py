"""Searches at the edges of what the planners meet: a vehicle slower than the walkers' curves,
and a search that starts the moment the person is lost (every curve still at the LKP)."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from planning_fixtures import analytic_curves, rate_mps
from wisar_coordinator.planning import plan_team
from wisar_coordinator.planning.curveops import ops_for
from wisar_coordinator.planning.plus import PlusOptions
from wisar_coordinator.planning.sweep_kernel import _intercept
from wisar_msgs_py.scenario import VehicleSpec, load_scenario
from wisar_msgs_py.terrain import Terrain

T_MAX = 6000.0


@pytest.fixture(scope='module')
def curves():
    return analytic_curves(t_max_s=T_MAX, dt_s=60.0, ellipticity=0.3)


def _first_meeting(curves, th, p, x0, y0, t0, v):
    """Brute force: the first time the vehicle, flying straight from ``(x0, y0)`` at ``t0``,
    can be where the ``p`` curve's point at bearing ``th`` is (a 2 s scan of
    ``v (t - t0) - |x_c(t) - x0|`` for its first sign change, refined by brentq)."""
    def gap(t):
        xy = curves.point(np.full(np.shape(t), th), t, np.full(np.shape(t), p))
        return v * (t - t0) - np.hypot(xy[..., 0] - x0, xy[..., 1] - y0)

    r_far = float(np.max(curves.radius(np.array([th]), T_MAX, np.array([p]))))
    horizon = t0 + 2.0 * (r_far + np.hypot(x0, y0)) / v + 10.0
    ts = np.arange(t0, horizon, 2.0)
    g = gap(ts)
    if g[0] >= 0.0:
        return 0.0
    k = int(np.argmax(g >= 0.0))
    assert g[k] >= 0.0
    return brentq(gap, ts[k - 1], ts[k], xtol=1e-9) - t0


def _cases(seed, n):
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.0, 2 * np.pi, n)
    p = rng.uniform(5.0, 95.0, n)
    t0 = rng.uniform(200.0, 5000.0, n)
    r0 = rng.uniform(0.0, 6000.0, n)  # inside the curves and outside them
    b0 = rng.uniform(0.0, 2 * np.pi, n)
    v = rng.choice([0.3, 0.6, 0.9, 1.5, 5.0, 50.0], n)  # the curves grow at 0.15-1.37 m/s
    return th, p, r0 * np.cos(b0), r0 * np.sin(b0), t0, v


def test_curve_interception_is_the_first_meeting_even_for_a_slower_vehicle(curves):
    ops = ops_for(curves)
    th, p, x0, y0, t0, v = _cases(7, 48)
    dt = ops.intercept_time(th, p, x0, y0, t0, v)
    slow = v < ops.growth_max_mps
    assert slow.sum() >= 20 and (~slow).sum() >= 10
    for i in range(th.size):
        want = _first_meeting(curves, th[i], p[i], x0[i], y0[i], t0[i], v[i])
        assert dt[i] >= 0.0, i
        assert_allclose(dt[i], want, rtol=1e-6, atol=1e-3, err_msg=f'case {i}')
    # A slow vehicle behind curves that grow away from it meets its curve only once the
    # table's curves stand still (past its last time).
    growth = rate_mps(p) * (1.0 + 0.3 * np.cos(th))
    inside = (v < growth) & (np.hypot(x0, y0) < 0.5 * ops.radius(th, t0, p))
    assert inside.any()
    assert np.all(t0[inside] + dt[inside] >= T_MAX - 1e-6)


def test_the_compiled_interception_is_the_numpy_one(curves):
    ops = ops_for(curves)
    flat, _, _, times, pcts, nb, t_step, p_step, lkp0, lkp1 = ops.kernel_tables()
    th, p, x0, y0, t0, v = _cases(8, 60)
    want = ops.intercept_time(th, p, x0, y0, t0, v)
    got = [_intercept(flat, times, pcts, nb, 2 * np.pi / nb, p_step, lkp0, lkp1, th[i], p[i],
                      x0[i], y0[i], t0[i], v[i])[0] for i in range(th.size)]
    assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def _scenario(method, t0, t1, ugv_speed=5.0, start=(0.0, 0.0)):
    sc = load_scenario('table1')
    uavs = tuple(VehicleSpec(f'uav_{i + 1}', 'uav', i + 1, 50.0, 30.0, start)
                 for i in range(2))
    ugvs = tuple(VehicleSpec(f'ugv_{i + 1}', 'ugv', i + 1, ugv_speed, 5.0, start)
                 for i in range(3))
    team = dataclasses.replace(sc.team, uavs=uavs, ugvs=ugvs, uav_ranges_pct=None,
                               ugv_curves_pct=None, ugv_per_curve=None)
    return dataclasses.replace(sc, team=team, start_s=t0, end_s=t1, method=method)


FAST = {'proposed_plus': PlusOptions(samples=200, eval_dt_s=10.0,
                                     band_starts_pct=(10.0, 30.0))}


def _check(plan, t0, t1, ugv_speed):
    assert plan.success, plan.message
    assert set(plan.trajectories) == {'uav_1', 'uav_2', 'ugv_1', 'ugv_2', 'ugv_3'}
    for name, tr in plan.trajectories.items():
        assert tr.t_start == t0 and tr.t_end == t1, name
        assert np.all(np.isfinite(tr.xy)), name
        speed = np.hypot(*np.diff(tr.xy, axis=0).T) / np.diff(tr.t)
        assert speed.max() <= (50.0 if name.startswith('uav') else ugv_speed) * (1 + 1e-6), name
    # The UAVs fly for most of the search: a plan that stood still at the LKP would pass
    # the checks above.
    for name in ('uav_1', 'uav_2'):
        assert plan.trajectories[name].length_m() > 0.5 * 50.0 * (t1 - t0), name


@pytest.mark.parametrize('method', ['proposed', 'proposed_plus', 'am1', 'am2'])
def test_a_search_that_starts_when_the_person_is_lost(curves, method):
    sc = _scenario(method, 0.0, 900.0)
    plan = plan_team(sc, curves, Terrain.flat(16000, 40), options=FAST.get(method))
    _check(plan, 0.0, 900.0, 5.0)


@pytest.mark.parametrize('method', ['proposed', 'proposed_plus'])
def test_ugvs_slower_than_the_walkers(curves, method):
    # 0.5 m/s: most curves grow faster (0.15-1.37 m/s), so a UGV cannot ride them.
    sc = _scenario(method, 3600.0, 4200.0, ugv_speed=0.5)
    plan = plan_team(sc, curves, Terrain.flat(16000, 40), options=FAST.get(method))
    _check(plan, 3600.0, 4200.0, 0.5)


@pytest.mark.parametrize('method', ['proposed', 'proposed_plus'])
def test_a_uav_slower_than_the_curves_is_held_and_named(curves, method):
    sc = _scenario(method, 3600.0, 4500.0)
    uavs = (dataclasses.replace(sc.team.uavs[0], speed_mps=1.0), sc.team.uavs[1])
    sc = dataclasses.replace(sc, team=dataclasses.replace(sc.team, uavs=uavs))
    plan = plan_team(sc, curves, Terrain.flat(16000, 40), options=FAST.get(method))
    assert not plan.success
    assert 'uav_1' in plan.message and 'growth rate' in plan.message
    assert 'uav_2' not in plan.message
    held = plan.trajectories['uav_1']
    assert held.t_start == 3600.0 and held.t_end == 4500.0
    assert np.allclose(held.xy, 0.0)
    assert plan.trajectories['uav_2'].length_m() > 0.5 * 50.0 * 900.0


def test_a_ugv_starting_inside_an_obstacle_is_refused_with_one_line(tmp_path, capsys):
    import copy

    import yaml
    from planning_fixtures import SMALL_SCENARIO
    from wisar_coordinator import plan_cli
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario as load
    from wisar_msgs_py.terrain import TerrainError, terrain_from_spec
    from wisar_sim import compare

    doc = copy.deepcopy(SMALL_SCENARIO)
    doc['terrain'] = {'kind': 'generated', 'seed': 5, 'size_m': 12000, 'resolution_m': 40,
                      'relief_m': 40, 'relief_scale_m': 1500, 'tree_fraction': 0.0,
                      'tree_scale_m': 250, 'obstacle_count': 6, 'obstacle_radius_m': 200}
    path = tmp_path / 'walled.yaml'
    path.write_text(yaml.safe_dump(doc))
    sc = load(str(path))
    ter = terrain_from_spec(sc.terrain, sc.seed, centre_xy=sc.lkp)
    iy, ix = np.argwhere(ter.obstacles)[0]
    xs, ys = ter.cell_centres()
    inside = [float(xs[ix]), float(ys[iy])]
    ugvs = doc['team']['ugvs']
    ugvs['vehicles'] = [{'start': [0.0, 0.0]}, {'start': inside}]
    ugvs.pop('count', None)
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(TerrainError, match=r'^team\.ugvs: ugv_2 starts at .*inside an obstacle'):
        MissionContext.from_scenario(load(str(path)))
    capsys.readouterr()
    assert plan_cli.main(['--scenario', str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'team.ugvs: ugv_2' in err[0], err
    assert compare.main(['--scenario', str(path), '--targets', '2', '--out',
                         str(tmp_path / 'out'), '--no-progress']) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'team.ugvs: ugv_2' in err[0], err


@pytest.mark.parametrize('method', ['proposed', 'proposed_plus', 'am1', 'am2'])
def test_every_vehicle_starts_its_plan_where_it_is(curves, method):
    """Vehicles scattered away from the LKP at the start of a search: every method's plan
    begins each one at its own start (AM-1 once began its UGVs' arms at the LKP, so they
    jumped there), and no step is faster than the vehicle."""
    sc = _scenario(method, 3600.0, 4500.0)
    starts = {'uav_1': (2500.0, -1800.0), 'uav_2': (-3000.0, 400.0),
              'ugv_1': (2364.0, 1682.0), 'ugv_2': (-1500.0, -2500.0), 'ugv_3': (600.0, 0.0)}
    team = dataclasses.replace(
        sc.team, uavs=tuple(dataclasses.replace(v, start=starts[v.name]) for v in sc.team.uavs),
        ugvs=tuple(dataclasses.replace(v, start=starts[v.name]) for v in sc.team.ugvs))
    sc = dataclasses.replace(sc, team=team)
    plan = plan_team(sc, curves, Terrain.flat(16000, 40), options=FAST.get(method))
    _check(plan, 3600.0, 4500.0, 5.0)
    for name, xy in starts.items():
        assert_allclose(plan.trajectories[name].xy[0], xy, atol=1e-6, err_msg=name)
