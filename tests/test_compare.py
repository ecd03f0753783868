"""The comparison tool: task splitting, seeding, pooling, aggregation, outputs, bad input."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wisar_sim import compare, paper
from wisar_sim.tasks import MissionTask, default_chunk, split_tasks

ROOT = Path(__file__).resolve().parents[1]

# Probabilities of the fake outcome per method (UAV->UGV, UGV only) and the radius effect.
_FAKE_P = {'proposed': (0.35, 0.1), 'am1': (0.12, 0.05), 'am2': (0.1, 0.03)}


def fake_outcome(method: str, ugv_radius_m: float, ss: np.random.SeedSequence):
    """A stand-in for one mission: a deterministic function of the target's seed."""
    rng = np.random.default_rng(ss)
    u = rng.random()
    ic = float(rng.uniform(30.0, 200.0))
    pa, pb = _FAKE_P[method]
    pb = pb * ugv_radius_m / 5.0
    if u < pa:
        return 'uav_then_ugv', ic, 4000.0 + 3000.0 * u
    if u < pa + pb:
        return 'ugv_only', None, 5000.0 + 1000.0 * u
    return None, None, None


def fake_run(task: MissionTask) -> dict:
    """Same record shape as wisar_sim.tasks.run_task, without the engine (test double)."""
    r = 5.0 if task.ugv_radius_m is None else task.ugv_radius_m
    outs = [fake_outcome(task.method, r, ss) for ss in task.seeds()]
    return {'task': task.to_dict(), 'uav_radius_m': 30.0, 'ugv_radius_m': r,
            'index': list(range(task.start, task.stop)),
            'how': [o[0] for o in outs], 'intercept_s': [o[1] for o in outs],
            'found_time_s': [o[2] for o in outs]}


def square(x):
    return x * x


def minus(x, r):
    """A dependent task: its own record and the result of the task it waits for."""
    return r - x


def failing_run(task: MissionTask) -> dict:
    if task.start > 0:
        raise RuntimeError('mission failed')
    return fake_run(task)


# ----------------------------------------------------------------------------- seeding


def test_task_seeds_are_the_spawned_children_of_the_root_seed():
    root = np.random.SeedSequence(1234).spawn(30)
    task = MissionTask('table1', 'proposed', 5.0, 1234, 10, 30)
    mine = task.seeds()
    assert len(mine) == 20
    for a, b in zip(mine, root[10:30]):
        np.testing.assert_array_equal(a.generate_state(8), b.generate_state(8))
    # and distinct targets get distinct streams
    assert mine[0].generate_state(1)[0] != mine[1].generate_state(1)[0]


@pytest.mark.parametrize('chunk', [1, 7, 20, 1000])
def test_split_tasks_covers_every_mission_once(chunk):
    tasks = split_tasks('table1', ('proposed', 'am1'), (5, 15, 30), 53, 9, chunk)
    seen = [(t.method, t.ugv_radius_m, i) for t in tasks for i in range(t.start, t.stop)]
    assert len(seen) == len(set(seen)) == 2 * 3 * 53
    assert all(t.size <= chunk for t in tasks)
    assert {t.seed for t in tasks} == {9}


def test_default_chunk_gives_each_worker_several_tasks():
    for targets, groups, jobs in [(1000, 9, 2), (20, 9, 2), (1000, 1, 4), (5, 1, 8)]:
        c = default_chunk(targets, groups, jobs)
        n_tasks = groups * math.ceil(targets / c)
        assert 1 <= c <= targets
        assert n_tasks >= min(4 * jobs, groups * targets)


def test_bad_task_is_refused():
    with pytest.raises(ValueError, match='start < stop'):
        MissionTask('table1', 'proposed', 5.0, 1, 5, 5)


# ----------------------------------------------------------------------------- aggregation


def _independent_counts(methods, radii, n, seed):
    """The expected table, computed straight from the per-target streams."""
    children = np.random.SeedSequence(seed).spawn(n)
    rows = []
    for r in radii:
        for m in methods:
            outs = [fake_outcome(m, r, ss) for ss in children]
            a = sum(o[0] == 'uav_then_ugv' for o in outs)
            b = sum(o[0] == 'ugv_only' for o in outs)
            ic = [o[1] for o in outs if o[0] == 'uav_then_ugv']
            rows.append((m, r, a, b, a + b, np.mean(ic)))
    return rows


def test_comparison_counts_match_an_independent_computation():
    res, _ = compare.run_comparison('table1', targets=40, seed=5, jobs=1, run_fn=fake_run,
                                    progress=False, chunk=7)
    assert res['scenario'] == 'table1' and res['targets'] == 40 and res['seed'] == 5
    exp = _independent_counts(('proposed', 'am1', 'am2'), (5.0, 15.0, 30.0), 40, 5)
    assert len(res['runs']) == len(exp)
    for row, (m, r, a, b, tot, ic) in zip(res['runs'], exp):
        assert (row['method'], row['ugv_radius_m'], row['uav_radius_m']) == (m, r, 30.0)
        assert (row['uav_then_ugv'], row['ugv_only'], row['total']) == (a, b, tot)
        np.testing.assert_allclose(row['mean_intercept_s'], ic, atol=1e-3)


def test_same_seed_same_results_whatever_the_jobs_count_and_split():
    kw = dict(targets=30, seed=11, run_fn=fake_run, progress=False)
    one, _ = compare.run_comparison('table3', jobs=1, **kw)
    two, _ = compare.run_comparison('table3', jobs=2, start_method='spawn', chunk=4, **kw)
    three, _ = compare.run_comparison('table3', jobs=3, chunk=11, **kw)
    assert one['runs'] == two['runs'] == three['runs']
    other, _ = compare.run_comparison('table3', jobs=1, **{**kw, 'seed': 12})
    assert other['runs'] != one['runs']


def test_the_default_seed_is_the_scenario_seed():
    res, _ = compare.run_comparison('table3', targets=5, run_fn=fake_run, progress=False,
                                    methods=('am1',))
    assert res['seed'] == 3  # table3.yaml: seed 3
    assert [r['method'] for r in res['runs']] == ['am1'] * 3


def test_a_failing_worker_stops_the_comparison():
    with pytest.raises(RuntimeError, match='mission failed'):
        compare.run_comparison('table1', targets=20, seed=1, jobs=2, chunk=5,
                               run_fn=failing_run, progress=False, start_method='spawn')


def test_aggregate_refuses_a_target_run_twice():
    t = MissionTask('table1', 'am1', 5.0, 1, 0, 3)
    r = fake_run(t)
    with pytest.raises(ValueError, match='run twice'):
        compare.aggregate([r, r], ('am1',), (5.0,))


# ----------------------------------------------------------------------------- outputs


def test_outputs_json_csv_png(tmp_path):
    res, tr = compare.run_comparison('table1', targets=20, seed=2, run_fn=fake_run,
                                     progress=False)
    sc, _ = compare._load('table1')
    table = paper.paper_table(sc)
    paths = compare.write_outputs(res, tmp_path, table=table, task_results=tr)
    doc = json.loads(paths['json'].read_text())
    assert set(doc) == {'scenario', 'source', 'settings', 'targets', 'seed', 'wall_s', 'runs'}
    assert (doc['source'], doc['settings']) == ('table1', [])
    assert doc['runs'] == res['runs']
    for row in doc['runs']:
        assert set(row) == {'method', 'uav_radius_m', 'ugv_radius_m', 'uav_then_ugv',
                            'ugv_only', 'total', 'mean_intercept_s'}
    rows = list(csv.DictReader(paths['csv'].open()))
    assert len(rows) == 9
    first = rows[0]
    assert first['method'] == 'proposed' and float(first['ugv_radius_m']) == 5.0
    assert int(first['total']) == res['runs'][0]['total']
    assert int(first['paper_total']) == 399 and int(first['paper_uav_then_ugv']) == 322
    missions = list(csv.DictReader(paths['missions'].open()))
    assert len(missions) == 9 * 20
    assert sum(m['how'] == 'uav_then_ugv' for m in missions) == sum(
        r['uav_then_ugv'] for r in res['runs'])
    assert paths['png'].read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_results_name_a_file_scenario_and_its_settings_so_it_loads_again(tmp_path):
    from wisar_sim import tasks
    path = tmp_path / 'mine.yaml'
    path.write_text(_shipped_text('table1'))
    ref = tasks.ScenarioRef.of(str(path), [('team.ugvs.count', 4)])
    res, _ = compare.run_comparison(ref, targets=4, seed=2, run_fn=fake_run, progress=False,
                                    methods=('am1',))
    assert res['source'] == str(path.resolve())
    assert res['settings'] == [['team.ugvs.count', 4]]
    again = tasks.load_source(tasks.ScenarioRef.of(res['source'], res['settings']))
    assert again.name == 'table1' and len(again.team.vehicles) == 1 + 4


def _shipped_text(name):
    from wisar_msgs_py.scenario import scenario_text
    return scenario_text(name)[0]


def test_table_puts_ours_beside_the_papers():
    res, _ = compare.run_comparison('table3', targets=1000, seed=2, run_fn=fake_run,
                                    progress=False, methods=('proposed', 'am1', 'am2'))
    sc, _ = compare._load('table3')
    text = compare.format_table(res, paper.paper_table(sc))
    p = res['runs'][0]
    assert f"{p['uav_then_ugv']} / 650" in text  # proposed, 30-5 m, paper Table 3
    assert '/ 707' in text and '/ 163' in text and '/ 136' in text
    assert 'Tables 3 and 4' in text
    # without a paper table, no paper figures
    assert '/ 650' not in compare.format_table(res, None)


def test_table_scales_ours_to_1000_targets():
    res, _ = compare.run_comparison('table1', targets=20, seed=2, run_fn=fake_run,
                                    progress=False, methods=('proposed',))
    sc, _ = compare._load('table1')
    text = compare.format_table(res, paper.paper_table(sc))
    t = res['runs'][0]['total']
    assert f'{t * 50} / 399' in text
    assert 'scaled to 1000 from 20' in text


# ----------------------------------------------------------------------------- paper data


def test_paper_margins_are_the_mean_column_ratios_stated_in_the_text():
    for name in ('table1', 'table3'):
        t = paper.paper_table_by_name(name)
        for metric, stated in t.stated_margins_pct.items():
            for other, pct in stated.items():
                # the paper rounds to 5 % steps
                assert abs(t.mean_margin_pct(metric, other) - pct) <= 5.0, (name, metric, other)
        for m in paper.PAPER_METHODS:
            for j in range(3):
                assert (t.counts['uav_then_ugv'][m][j] + t.counts['ugv_only'][m][j]
                        == t.counts['total'][m][j])


def test_paper_table_matches_only_the_papers_team():
    from wisar_msgs_py.scenario import load_scenario
    sc = load_scenario('table1')
    t = paper.paper_table(sc)
    assert t is not None and t.uav_count == 1
    assert t.cell('am2', 30.0, 15.0) == {'uav_then_ugv': 110, 'ugv_only': 57, 'total': 167,
                                         'mean_intercept_s': 124.0}
    assert t.cell('am2', 30.0, 20.0) is None
    assert paper.paper_table(load_scenario('example1')) is None
    import dataclasses
    two = dataclasses.replace(sc, team=dataclasses.replace(sc.team, uavs=sc.team.uavs * 2))
    assert paper.paper_table(two) is None


# ----------------------------------------------------------------------------- bad input


def _bad_yaml(tmp_path, text, name='bad.yaml'):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize('argv,key', [
    (['--scenario', 'table1', '--targets', '0'], '--targets'),
    (['--scenario', 'table1', '--targets', 'many'], '--targets'),
    (['--scenario', 'table1', '--jobs', '0'], '--jobs'),
    (['--scenario', 'table1', '--seed', '-1'], '--seed'),
    (['--scenario', 'table1', '--methods', 'proposed,am9'], '--methods'),
    (['--scenario', 'table1', '--methods', 'am1,am1'], '--methods'),
    (['--scenario', 'table1', '--bogus', '1'], '--bogus'),
    (['--scenario', 'no_such_scenario'], 'no_such_scenario'),
    (['--targets', '5'], '--scenario'),
])
def test_bad_options_are_refused_in_one_line(argv, key, tmp_path, capsys):
    if '--out' not in argv and key != '--out':
        argv = argv + ['--out', str(tmp_path / 'o')]
    assert compare.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert key in err[0] and err[0].startswith('wisar_compare: ')
    assert not (tmp_path / 'o').exists()


def test_bad_scenario_file_is_refused_naming_the_key(tmp_path, capsys):
    text = (ROOT / 'ros2_ws/src/wisar_msgs_py/wisar_msgs_py/data/table1.yaml').read_text()
    bad = _bad_yaml(tmp_path, text.replace('speed_mps: 50', 'speed_mps: -50'))
    assert compare.main(['--scenario', bad, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'team.uavs.speed_mps' in err[0] and 'positive' in err[0]
    bad2 = _bad_yaml(tmp_path, text + 'colour: red\n', 'bad2.yaml')
    assert compare.main(['--scenario', bad2, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'colour' in err[0] and 'unknown key' in err[0]


def test_out_must_be_a_directory(tmp_path, capsys):
    f = tmp_path / 'file'
    f.write_text('x')
    assert compare.main(['--scenario', 'table1', '--out', str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--out' in err[0]


def test_script_refuses_bad_input_with_exit_code_2(tmp_path):
    p = subprocess.run([str(ROOT / 'scripts/compare.sh'), '--scenario', 'table1', '--targets',
                        '-3', '--out', str(tmp_path)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "wisar_compare: --targets: must be between 1 and 1000000, got -3"]


# ----------------------------------------------------------------------------- real engine

SMALL = """
name: small_sweep
seed: 7
time: {start_s: 900, end_s: 1800}
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100}
terrain: {kind: flat, size_m: 12000, resolution_m: 20}
team:
  uavs: {count: 1, speed_mps: 50, radius_m: 30}
  ugvs: {count: 6, speed_mps: 5, radius_m: 5}
curves: {samples: 2000, bearings: 72, percentiles: 21, dt_s: 60}
sweep: {ugv_radius_m: [5, 30]}
"""


@pytest.fixture
def small_scenario(tmp_path, monkeypatch):
    monkeypatch.setenv('WISAR_CACHE_DIR', str(tmp_path / 'cache'))
    p = tmp_path / 'small.yaml'
    p.write_text(SMALL)
    return str(p)


@pytest.mark.slow
def test_real_engine_same_seed_same_results_across_jobs(small_scenario, monkeypatch):
    from wisar_sim import tasks
    kw = dict(targets=20, seed=4, progress=False)
    monkeypatch.setenv('WISAR_PLAN_CACHE', '0')
    one, tr1 = compare.run_comparison(small_scenario, jobs=1, **kw)
    monkeypatch.delenv('WISAR_PLAN_CACHE')
    tasks.clear_caches()
    two, tr2 = compare.run_comparison(small_scenario, jobs=2, chunk=3, **kw)
    assert list((Path(tasks.plan_cache_dir())).glob('plan-*.pkl')), 'plans were cached'
    tasks.clear_caches()
    spawn, _ = compare.run_comparison(small_scenario, jobs=2, chunk=7, start_method='spawn',
                                      **kw)
    assert one['runs'] == two['runs'] == spawn['runs']
    assert compare.mission_rows(tr1) == compare.mission_rows(tr2)
    assert len(one['runs']) == 3 * 2
    assert {r['ugv_radius_m'] for r in one['runs']} == {5.0, 30.0}
    for r in one['runs']:
        assert r['total'] == r['uav_then_ugv'] + r['ugv_only'] <= 20
    # an eventful sample: both kinds of finds, so the comparison above means something
    assert sum(r['uav_then_ugv'] for r in one['runs']) > 20
    assert sum(r['ugv_only'] for r in one['runs']) > 10
    # and every mission is the reference loop's: check a few against run_mission
    from wisar_sim.engine import run_mission
    rows = [m for m in compare.mission_rows(tr1) if m['method'] == 'proposed'
            and m['ugv_radius_m'] == 30.0][:4]
    ctx = tasks.mission_context(small_scenario, 30.0)
    for m in rows:
        ref = run_mission(ctx, rng=np.random.SeedSequence(4, spawn_key=(m['target'],)),
                          method='proposed')
        assert (ref.how or '') == m['how']


def test_variants_are_planner_methods_with_other_options():
    from wisar_coordinator.planning.am1 import Am1Options
    from wisar_coordinator.planning.team import TeamPlanOptions
    from wisar_sim import tasks
    names = compare.available_methods()
    assert names[:3] == ('proposed', 'am1', 'am2')
    assert {'proposed_noskip', 'proposed_noskip5', 'am1_edge'} <= set(names)
    o = tasks.VariantPlanner(tasks.VARIANTS['am1_edge']).options()
    assert isinstance(o, Am1Options) and o.ugv_extent_fractions == (1.0,)
    o = tasks.VariantPlanner(tasks.VARIANTS['proposed_noskip5']).options()
    assert type(o) is TeamPlanOptions and o.max_curves == 5 and o.skip_halfwidth_m == 0.0
    assert tasks.method_base('proposed_noskip') == 'proposed'
    assert tasks.method_base('am2') == 'am2'
    assert compare.build_parser().parse_args(
        ['--scenario', 'table1', '--out', 'x', '--methods', 'proposed,am1_edge']).methods == (
        'proposed', 'am1_edge')


def test_plan_keys_differ_by_radius_and_variant():
    from wisar_sim import tasks
    keys = {tasks.plan_key(tasks.mission_context('table1', r, m), tasks.method_base(m))
            for r in (5.0, 30.0) for m in ('proposed', 'proposed_noskip', 'am1', 'am1_edge')}
    assert len(keys) == 8
    # and the same inputs give the same key
    a = tasks.plan_key(tasks.mission_context('table1', 5.0, 'am1'), 'am1')
    assert a == tasks.plan_key(tasks.mission_context('table1', 5.0, 'am1'), 'am1')


@pytest.mark.parametrize('jobs', [1, 2])
def test_pool_runs_dependent_tasks_after_theirs_in_order(jobs):
    seen = []
    with compare.LocalPool(jobs, 'spawn') as pool:
        out = pool.map_after(square, [1, 2, 3], minus, {0: [10, 11], 2: [30]},
                             on_first=lambda t, r: seen.append((t, r)))
    # each dependent got the result of its own first task
    assert out == [1 - 10, 1 - 11, 9 - 30]
    assert sorted(seen) == [(1, 1), (2, 4), (3, 9)]
