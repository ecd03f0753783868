"""Scale: dotted scenario settings, sweeps (product, outputs, bad input, resume), and the
task graph on a Dask cluster (equal to one job, digit for digit, also when a worker dies)."""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import signal
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from wisar_msgs_py.scenario import ScenarioError, load_scenario, set_key, split_key
from wisar_sim import compare, sweep, tasks
from wisar_sim.tasks import MissionTask, ScenarioRef

import rosproc

ROOT = Path(__file__).resolve().parents[1]
SWEEP_SH = str(ROOT / 'scripts' / 'sweep.sh')
DASK = str(ROOT / '.venv' / 'bin' / 'dask')

#: A small, fast scenario for the real engine: the comparison tests' small scenario, shorter
#: (a 600 s search), with a coarser grid, fewer UGVs and fewer curve samples.
TINY_SETTINGS = (('name', 'tiny'), ('time.end_s', 1500), ('terrain.size_m', 8000),
                 ('terrain.resolution_m', 40), ('team.ugvs.count', 4), ('curves.samples', 1000))


def tiny_yaml() -> str:
    from test_compare import SMALL
    doc = yaml.safe_load(SMALL)
    for key, value in TINY_SETTINGS:
        set_key(doc, key, value)
    return yaml.safe_dump(doc, sort_keys=False)


# ----------------------------------------------------------------------------- settings


def test_split_key_reads_names_and_indices():
    assert split_key('team.uavs.count') == ['team', 'uavs', 'count']
    assert split_key('team.uavs.vehicles[1].speed_mps') == ['team', 'uavs', 'vehicles', 1,
                                                             'speed_mps']
    assert split_key('clues[0].t_s') == ['clues', 0, 't_s']
    for bad in ('', 'a..b', 'team.', '1abc', 'a[x]', 'a[-1]', 'a b'):
        with pytest.raises(ScenarioError, match='not a dotted scenario key'):
            split_key(bad)


def test_settings_are_applied_to_the_document_and_validated():
    sc = load_scenario('table1', (('team.ugvs.count', 6), ('team.ugvs.speed_mps', 2.5),
                                  ('curves.samples', 500), ('time.end_s', 5400)))
    assert len(sc.team.ugvs) == 6 and {v.speed_mps for v in sc.team.ugvs} == {2.5}
    assert sc.curves.samples == 500 and sc.end_s == 5400.0
    assert sc.source == ('table1.yaml with team.ugvs.count=6 team.ugvs.speed_mps=2.5 '
                         'curves.samples=500 time.end_s=5400')
    base = load_scenario('table1')
    assert len(base.team.ugvs) == 15 and base.curves.samples != 500  # the file is unchanged
    # a list item of a fleet written as a list
    doc = {'team': {'uavs': [{'speed_mps': 50, 'radius_m': 30}, {'speed_mps': 60,
                                                                'radius_m': 30}]}}
    set_key(doc, 'team.uavs[1].speed_mps', 80)
    assert doc['team']['uavs'][1] == {'speed_mps': 80, 'radius_m': 30}


@pytest.mark.parametrize('settings,needle', [
    ((('team.uavs.count', -1),), 'table1.yaml with team.uavs.count=-1: team.uavs.count: must '
                                 'not be negative'),
    ((('team.uavs.colour', 'red'),), 'team.uavs.colour: unknown key'),
    ((('team.uavs.count.x', 1),), 'team.uavs.count.x: team.uavs.count is an integer, not a '
                                  'mapping'),
    ((('clues[0].t_s', 1),), 'clues[0].t_s: clues has 0 items, no item [0]'),
    ((('time.end_s', 1e9),), 'time.end_s: the search of'),
    ((('team.ugvs.speed_mps', 'fast'),), 'team.ugvs.speed_mps: must be a number, got a string'),
])
def test_bad_settings_are_refused_in_one_line_naming_the_key(settings, needle):
    with pytest.raises(ScenarioError) as err:
        load_scenario('table1', settings)
    msg = str(err.value)
    assert '\n' not in msg and needle in msg, msg


def test_scenario_ref_is_a_hashable_picklable_record():
    import pickle
    ref = ScenarioRef.of('table1', (('team.ugvs.curves_pct', [10, 50]),
                                    ('team.ugvs.per_curve', [7, 8])))
    assert ref.values() == (('team.ugvs.curves_pct', [10, 50]), ('team.ugvs.per_curve', [7, 8]))
    assert pickle.loads(pickle.dumps(ref)) == ref and hash(ref) == hash(ScenarioRef.of(
        'table1', ref.values()))
    sc = tasks.load_source(ref)
    assert sc.team.ugv_curves_pct == (10.0, 50.0) and sc.team.ugv_per_curve == (7, 8)
    task = MissionTask(ref, 'am1', 5.0, 1, 0, 3)
    assert task.to_dict()['scenario'] == {'base': 'table1', 'settings': ref.settings}


# ----------------------------------------------------------------------------- sweep options


def test_set_values_are_yaml():
    assert sweep.parse_setting('team.uavs.count=1,2,3') == ('team.uavs.count', (1, 2, 3))
    assert sweep.parse_setting('target.speed_mean_mps=0.5, 0.7') == (
        'target.speed_mean_mps', (0.5, 0.7))
    assert sweep.parse_setting('time.end_s=7200,1e4,2.5E3') == ('time.end_s', (7200, 1e4, 2500.0))
    assert sweep.parse_setting('terrain.kind=flat,generated') == (
        'terrain.kind', ('flat', 'generated'))
    assert sweep.parse_setting('team.ugvs.curves_pct=[10,50],[30,70,90]') == (
        'team.ugvs.curves_pct', ([10, 50], [30, 70, 90]))


def _sweep_main(argv, tmp_path, capsys):
    out = tmp_path / 'out'
    rc = sweep.main(argv + ['--out', str(out), '--no-progress'])
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err, out


@pytest.mark.parametrize('sets,needle', [
    (['team.uavs.colour=1,2'], 'team.uavs.colour: unknown key'),
    (['team.uavs.count=1,-2'], 'with team.uavs.count=-2: team.uavs.count: must not be negative'),
    (['team.ugvs.speed_mps=5,10', 'time.end_s=7200,1e9'],
     'team.ugvs.speed_mps=5 time.end_s=1000000000.0: time.end_s: the search of'),
    (['team.ugvs.count=3,two'], 'team.ugvs.count=two: team.ugvs.count: must be a number'),
    (['a..b=1'], '--set: a..b: not a dotted scenario key'),
    (['team.uavs.count'], '--set: must be KEY=V1,V2,...'),
    (['team.uavs.count='], '--set: team.uavs.count: needs at least one value'),
    (['team.uavs.count=1,1'], '--set: team.uavs.count: the value 1 is given twice'),
    (['team.uavs.count=1,[2'], '--set: team.uavs.count: cannot read the values'),
    (['method=am1,am2'], '--set: method: the methods of a sweep are chosen with --methods'),
    (['team.uavs.count=1,2', 'team.uavs.count=3'], '--set: team.uavs.count: set twice'),
    (['description=a,b'], '--set: description: the values a and b give the same scenario'),
    (['team.ugvs.count=0,1'], 'team.ugvs.count=0: sweep.ugv_radius_m: the team has no UGVs'),
    ([f'time.end_s={",".join(str(7000 + i) for i in range(30))}',
      f'team.ugvs.speed_mps={",".join(str(1 + i) for i in range(30))}',
      'team.uavs.count=1,2,3,4,5,6,7,8,9,10,11,12'],
     '--set: 10,800 combinations, more than the limit of 10,000'),
])
def test_bad_set_is_refused_in_one_line_before_work_starts(sets, needle, tmp_path, capsys,
                                                          monkeypatch):
    def no_pool(*a, **k):
        raise AssertionError('an executor was opened before every combination was valid')
    monkeypatch.setattr(compare, 'open_pool_from_args', no_pool)
    argv = ['--scenario', 'table1', '--methods', 'am1', '--targets', '5']
    for s in sets:
        argv += ['--set', s]
    rc, err, out = _sweep_main(argv, tmp_path, capsys)
    assert rc == 2
    assert len(err) == 1, err
    assert err[0].startswith('wisar_sweep: ') and needle in err[0], err[0]
    assert not out.exists()


def test_sweep_script_refuses_a_bad_key_with_exit_code_2(tmp_path):
    import subprocess
    p = subprocess.run([SWEEP_SH, '--scenario', 'table1', '--set', 'team.uavs.colour=1',
                        '--out', str(tmp_path / 'o')], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1
    assert 'team.uavs.colour: unknown key' in p.stderr


# ----------------------------------------------------------------------------- sweep (fast)

#: Probabilities of the fake outcome: UAV->UGV per UAV, UGV only per UGV and 5 m of radius.
_P_UAV = {'am1': 0.05, 'am2': 0.03}
_P_UGV = {'am1': 0.004, 'am2': 0.002}


def fake_outcome(method, n_uavs, n_ugvs, ugv_radius_m, ss):
    """A stand-in for one mission: a deterministic function of the team and the target."""
    rng = np.random.default_rng(ss)
    u = rng.random()
    ic = float(rng.uniform(30.0, 200.0))
    pa = _P_UAV[method] * n_uavs
    pb = _P_UGV[method] * n_ugvs * ugv_radius_m / 5.0
    if u < pa:
        return 'uav_then_ugv', ic, 4000.0
    if u < pa + pb:
        return 'ugv_only', None, 5000.0
    return None, None, None


def fake_run(task: MissionTask) -> dict:
    """Same record shape as wisar_sim.tasks.run_task, from the task's own scenario."""
    sc = tasks.load_source(task.scenario)
    r = task.ugv_radius_m
    outs = [fake_outcome(task.method, len(sc.team.uavs), len(sc.team.ugvs), r, ss)
            for ss in task.seeds()]
    return {'task': task.to_dict(), 'uav_radius_m': 30.0, 'ugv_radius_m': r,
            'index': list(range(task.start, task.stop)), 'how': [o[0] for o in outs],
            'intercept_s': [o[1] for o in outs], 'found_time_s': [o[2] for o in outs],
            'seconds': 0.25}


SETTINGS = [('team.uavs.count', (1, 2, 3)), ('team.ugvs.count', (5, 15))]
COLUMNS = ['combination', 'team.uavs.count', 'team.ugvs.count', 'method', 'uav_radius_m',
           'ugv_radius_m', 'targets', 'root_seed', 'uav_then_ugv', 'ugv_only', 'total',
           'uav_then_ugv_rate', 'ugv_only_rate', 'total_rate', 'mean_intercept_s', 'wall_s',
           'combination_key']


def _run_fake_sweep(out, run_fn=fake_run, settings=SETTINGS, targets=40):
    return sweep.run_sweep('table1', settings, out_dir=out, methods=('am1', 'am2'),
                           targets=targets, seed=9, progress=False, run_fn=run_fn, chunk=15,
                           log=lambda line: None)


def test_sweep_runs_the_product_and_writes_tidy_rows(tmp_path):
    doc = _run_fake_sweep(tmp_path)
    # 3 x 2 combinations x 2 methods x table1's 3 UGV radii
    assert doc['combinations'] == 6 and doc['ran'] == 6 and doc['reused'] == 0
    assert len(doc['rows']) == 6 * 2 * 3
    rows = list(csv.DictReader((tmp_path / 'sweep.csv').open()))
    assert list(rows[0]) == COLUMNS
    assert len(rows) == 36
    assert json.loads((tmp_path / 'sweep.json').read_text())['rows'] == doc['rows']
    # the combinations in product order, the last key fastest
    combos = list(dict.fromkeys((r['team.uavs.count'], r['team.ugvs.count']) for r in rows))
    assert combos == [('1', '5'), ('1', '15'), ('2', '5'), ('2', '15'), ('3', '5'), ('3', '15')]
    # every figure from an independent computation over the spawned target streams
    children = np.random.SeedSequence(9).spawn(40)
    for row in doc['rows']:
        outs = [fake_outcome(row['method'], row['team.uavs.count'], row['team.ugvs.count'],
                             row['ugv_radius_m'], ss) for ss in children]
        a = sum(o[0] == 'uav_then_ugv' for o in outs)
        b = sum(o[0] == 'ugv_only' for o in outs)
        assert (row['uav_then_ugv'], row['ugv_only'], row['total']) == (a, b, a + b)
        assert row['total_rate'] == pytest.approx((a + b) / 40)
        assert row['uav_then_ugv_rate'] == pytest.approx(a / 40)
        ic = [o[1] for o in outs if o[0] == 'uav_then_ugv']
        assert row['mean_intercept_s'] == pytest.approx(np.mean(ic), abs=1e-3)
        # 40 targets in chunks of 15: three mission tasks of 0.25 s each, no plan task
        assert row['wall_s'] == pytest.approx(0.75)
        assert row['targets'] == 40 and row['root_seed'] == 9
    assert len({r['combination_key'] for r in doc['rows']}) == 6


def test_sweep_plot_has_a_panel_per_swept_key(tmp_path):
    _run_fake_sweep(tmp_path)
    png = (tmp_path / 'sweep.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n'
    width, height = struct.unpack('>II', png[16:24])
    assert width > 1.6 * height  # two panels side by side
    one = tmp_path / 'one'
    _run_fake_sweep(one, settings=SETTINGS[:1])
    w1, h1 = struct.unpack('>II', (one / 'sweep.png').read_bytes()[16:24])
    assert w1 < width * 0.7


class _Interrupt:
    """A fake run that is interrupted (as by Ctrl-C) on its ``at``-th call."""

    def __init__(self, at):
        self.at = at
        self.calls = 0

    def __call__(self, task):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return fake_run(task)


def test_an_interrupted_sweep_reuses_what_was_done(tmp_path):
    clean = _run_fake_sweep(tmp_path / 'clean')
    out = tmp_path / 'out'
    # 40 targets in chunks of 15 are 3 tasks per method and radius: 18 tasks a combination;
    # interrupted in the 3rd combination, after two were written
    stop = _Interrupt(2 * 18 + 5)
    with pytest.raises(KeyboardInterrupt):
        _run_fake_sweep(out, run_fn=stop)
    files = sorted((out / 'combinations').glob('*.json'))
    assert len(files) == 2
    assert not list((out / 'combinations').glob('.*'))  # no partial file left
    before = {f.name: f.read_text() for f in files}
    again = _Interrupt(0)
    doc = _run_fake_sweep(out, run_fn=again)
    assert (doc['reused'], doc['ran']) == (2, 4)
    assert again.calls == 4 * 18  # only the missing combinations ran
    assert {f.name: f.read_text() for f in files} == before
    assert doc['rows'] == clean['rows']
    # a third run has everything
    third = _Interrupt(0)
    doc = _run_fake_sweep(out, run_fn=third)
    assert (doc['reused'], doc['ran'], third.calls) == (6, 0, 0)
    # other arguments are other combinations
    doc = _run_fake_sweep(out, run_fn=third, targets=30)
    assert (doc['reused'], doc['ran']) == (0, 6)


def test_a_combination_file_from_other_code_or_damaged_is_not_reused(tmp_path):
    _run_fake_sweep(tmp_path)
    files = sorted((tmp_path / 'combinations').glob('*.json'))
    files[0].write_text('{"key": "')  # damaged
    d = json.loads(files[1].read_text())
    d['key'] = 'other'
    files[1].write_text(json.dumps(d))
    doc = _run_fake_sweep(tmp_path)
    assert (doc['reused'], doc['ran']) == (4, 2)


def test_result_key_covers_scenario_methods_targets_seed():
    a = load_scenario('table1')
    b = load_scenario('table1', (('team.uavs.count', 2),))
    k = sweep.result_key(a, ('am1',), 10, 1)
    assert k == sweep.result_key(a, ('am1',), 10, 1)
    others = {sweep.result_key(b, ('am1',), 10, 1), sweep.result_key(a, ('am2',), 10, 1),
              sweep.result_key(a, ('am1',), 11, 1), sweep.result_key(a, ('am1',), 10, 2)}
    assert k not in others and len(others) == 4
    # where the scenario was written does not matter
    import dataclasses
    assert sweep.result_key(dataclasses.replace(a, source='elsewhere.yaml'), ('am1',), 10,
                            1) == k


# ----------------------------------------------------------------------------- Dask


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp('tiny')
    p = d / 'tiny.yaml'
    p.write_text(tiny_yaml())
    return str(p)


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """A LocalCluster of 2 worker processes with one thread each, its own cache."""
    distributed = pytest.importorskip('distributed')
    cache = tmp_path_factory.mktemp('dask_cache')
    import dask
    mp = pytest.MonkeyPatch()
    mp.setenv('WISAR_CACHE_DIR', str(cache))  # the workers inherit it
    # The scheduler reads this when it starts: a task may see 3 workers die under it (the
    # default, said here because the killed-worker test depends on it).
    with dask.config.set({'distributed.scheduler.allowed-failures': ALLOWED_FAILURES}):
        cl = distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                      dashboard_address=None, host='127.0.0.1')
    try:
        yield cl
    finally:
        cl.close()
        mp.undo()


ALLOWED_FAILURES = 3


#: The cluster runs 12 targets in tasks of 3; the reference, in this process, in one task.
KW = dict(targets=12, seed=3, methods=('am1', 'am2'), progress=False)
CLUSTER_CHUNK = 3


@pytest.fixture(scope='module')
def reference(tiny, cluster, tmp_path_factory):
    """The comparison with one job, in this process, building everything itself."""
    mp = pytest.MonkeyPatch()
    mp.setenv('WISAR_CACHE_DIR', str(tmp_path_factory.mktemp('ref_cache')))
    mp.setenv('WISAR_PLAN_CACHE', '0')
    tasks.clear_caches()
    try:
        return compare.run_comparison(tiny, jobs=1, **KW)
    finally:
        tasks.clear_caches()
        mp.undo()


def _pids_with_work(client) -> list:
    return [pid for pid, n in client.run(_contexts_built).items() if n]


def _contexts_built() -> int:
    from wisar_sim import tasks as t
    return t.mission_context.cache_info().currsize


@pytest.mark.slow
def test_dask_cluster_equals_one_job_digit_for_digit(tiny, cluster, reference):
    from distributed import Client
    one, tr1 = reference
    two, tr2 = compare.run_comparison(tiny, scheduler=cluster.scheduler_address,
                                      chunk=CLUSTER_CHUNK, **KW)
    assert [len(r['index']) for r in tr1] == [12] * 4
    assert [len(r['index']) for r in tr2] == [3] * 16
    assert two['runs'] == one['runs']
    assert compare.mission_rows(tr2) == compare.mission_rows(tr1)
    # an eventful sample, spread over both workers
    assert sum(r['total'] for r in one['runs']) >= 10
    with Client(cluster.scheduler_address, set_as_default=False) as c:
        assert len(_pids_with_work(c)) == 2


def gated_run(gate_dir: str, task: MissionTask, prepared=None) -> dict:
    """run_task, but the first mission task of am1 at 5 m waits, once started, until the
    test opens the gate (so that the test can kill its worker while it runs)."""
    gate = Path(gate_dir)
    (gate / f'start-{task.method}-{task.ugv_radius_m:g}-{task.start}-{os.getpid()}').touch()
    if (task.method, task.ugv_radius_m, task.start) == ('am1', 5.0, 0):
        deadline = time.monotonic() + 600
        while not (gate / 'open').exists():
            if time.monotonic() > deadline:
                raise RuntimeError('the gate was never opened')
            time.sleep(0.05)
    return tasks.run_task(task, prepared)


@pytest.mark.slow
def test_a_killed_worker_has_its_tasks_rerun_with_identical_results(tiny, cluster, reference,
                                                                    tmp_path):
    one, tr1 = reference
    gate = tmp_path / 'gate'
    gate.mkdir()
    got = {}

    def run():
        try:
            got['result'] = compare.run_comparison(
                tiny, scheduler=cluster.scheduler_address, run_fn=functools.partial(
                    gated_run, str(gate)), plan_fn=tasks.prepare_task, chunk=CLUSTER_CHUNK,
                **KW)
        except BaseException as exc:  # handed to the test thread
            got['error'] = exc

    th = threading.Thread(target=run, daemon=True)
    th.start()
    marker = rosproc.wait_for(lambda: sorted(gate.glob('start-am1-5-0-*')), 600,
                              'the gated mission task to start on a worker')
    victim = int(marker[0].name.rsplit('-', 1)[1])
    assert victim != os.getpid()
    os.kill(victim, signal.SIGKILL)
    rosproc.wait_for(lambda: (rosproc._proc_stat(victim) or ('X',))[0] in ('Z', 'X'), 30,
                     'the worker to die')
    (gate / 'open').touch()
    th.join(900)
    assert not th.is_alive(), 'the comparison did not finish'
    assert 'error' not in got, got.get('error')
    two, tr2 = got['result']
    # the task the worker was running was run again, by another worker process
    starts = {int(p.name.rsplit('-', 1)[1]) for p in gate.glob('start-am1-5-0-*')}
    assert victim in starts and len(starts) >= 2
    assert two['runs'] == one['runs']
    assert compare.mission_rows(tr2) == compare.mission_rows(tr1)


# ----------------------------------------------------------------------------- the scripts


def _sweep_args(tiny, out):
    return ['--scenario', tiny, '--set', 'team.uavs.count=1,2', '--set',
            'team.ugvs.speed_mps=3,6', '--methods', 'am1', '--targets', '6', '--seed', '5',
            '--out', str(out), '--no-progress']


def _without_wall(rows):
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows]


@pytest.mark.slow
def test_sweep_script_on_a_dask_scheduler_and_workers(tiny, procs, tmp_path):
    """The commands of docs/scale.md: `dask scheduler`, `dask worker ADDRESS`, and
    `sweep.sh --scheduler ADDRESS`; the rows equal a one-job sweep's."""
    from distributed import Client
    cache = tmp_path / 'cache'
    sfile = tmp_path / 'scheduler.json'
    procs.spawn([DASK, 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                 '--scheduler-file', str(sfile)], name='dask-scheduler')
    rosproc.wait_for(lambda: sfile.exists() and sfile.read_text().strip(), 120,
                     'the scheduler file')
    address = json.loads(sfile.read_text())['address']
    procs.spawn([DASK, 'worker', address, '--nworkers', '2', '--nthreads', '1',
                 '--no-dashboard', '--host', '127.0.0.1'],
                extra_env={'WISAR_CACHE_DIR': str(cache)}, name='dask-worker')
    with Client(address, set_as_default=False, timeout=60) as c:
        c.wait_for_workers(2, timeout=300)
    out = tmp_path / 'cluster'
    run = procs.run([SWEEP_SH] + _sweep_args(tiny, out) + ['--scheduler', address],
                    600, extra_env={'WISAR_CACHE_DIR': str(tmp_path / 'client_cache')})
    assert run.returncode == 0, run.describe()
    assert '4 combinations (0 reused, 4 run)' in run.stdout()
    assert f'2 Dask workers at {address}' in run.stdout()
    cluster_doc = json.loads((out / 'sweep.json').read_text())
    # the same sweep with one job, in this process
    mp = pytest.MonkeyPatch()
    mp.setenv('WISAR_CACHE_DIR', str(tmp_path / 'local_cache'))
    tasks.clear_caches()
    try:
        local = sweep.run_sweep(tiny, [('team.uavs.count', (1, 2)),
                                       ('team.ugvs.speed_mps', (3, 6))],
                                out_dir=tmp_path / 'local', methods=('am1',), targets=6,
                                seed=5, progress=False, log=lambda line: None)
    finally:
        tasks.clear_caches()
        mp.undo()
    assert len(local['rows']) == 4 * 2
    assert _without_wall(cluster_doc['rows']) == _without_wall(local['rows'])
    assert all(r['wall_s'] > 0 for r in cluster_doc['rows'])


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_leaving_nothing_and_a_rerun_goes_on(tiny, procs, tmp_path):
    out = tmp_path / 'out'
    env = {'WISAR_CACHE_DIR': str(tmp_path / 'cache')}
    args = _sweep_args(tiny, out)
    args[args.index('team.uavs.count=1,2')] = 'team.uavs.count=1,2,3'
    child = procs.spawn([SWEEP_SH] + args + ['--jobs', '2'], extra_env=env, name='sweep')
    rosproc.wait_for(lambda: list((out / 'combinations').glob('*.json'))
                     if (out / 'combinations').is_dir() else None, 600,
                     f'a first finished combination\n{child.describe()}')
    assert child.running(), child.describe()
    child.signal_group(signal.SIGINT)  # what Ctrl-C in a terminal does
    rc = child.wait_exit(60)
    assert rc == 130, child.describe()
    rosproc.wait_for(lambda: not rosproc.live_group_members(child.pid), 30,
                     'every process of the sweep to exit')
    done = len(list((out / 'combinations').glob('*.json')))
    assert 1 <= done < 6
    assert 'run the same command again' in child.stderr()
    again = procs.run([SWEEP_SH] + args + ['--jobs', '2'], 600, extra_env=env)
    assert again.returncode == 0, again.describe()
    assert f'6 combinations ({done} reused, {6 - done} run)' in again.stdout()
    assert f'reusing {done} of 6 combinations' in again.stderr()
    rows = list(csv.DictReader((out / 'sweep.csv').open()))
    assert len(rows) == 6 * 2


def test_an_unreachable_scheduler_is_refused_in_one_line(tmp_path, capsys):
    import dask
    import socket
    with socket.socket() as s:  # a local port with nothing listening on it
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    with dask.config.set({'distributed.comm.timeouts.connect': '2s'}):
        rc = compare.main(['--scenario', 'table1', '--targets', '2', '--methods', 'am1',
                           '--scheduler', f'tcp://127.0.0.1:{port}', '--out',
                           str(tmp_path / 'o'), '--no-progress'])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f'wisar_compare: --scheduler: cannot connect to the Dask '
                             f'scheduler at tcp://127.0.0.1:{port}'), err[0]
    assert compare.main(['--scenario', 'table1', '--jobs', '2', '--scheduler', 'x:1',
                         '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['wisar_compare: --scheduler: not allowed with argument --jobs']
    assert not (tmp_path / 'o').exists()


def test_a_task_that_keeps_killing_workers_ends_the_run_in_one_line():
    import types
    from distributed.scheduler import KilledWorker
    exc = KilledWorker('run_task-abc', types.SimpleNamespace(address='tcp://127.0.0.1:1'), 3)
    line = compare.failure_line(exc)
    assert line == ('the Dask cluster gave up on task run_task-abc: 4 workers died running it '
                    '(distributed.scheduler.allowed-failures = 3); see the workers\' logs')
    from distributed.client import FutureCancelledError
    line = compare.failure_line(FutureCancelledError('run_task-abc', 'scheduler-disconnected'))
    assert line.startswith('the Dask cluster cancelled task run_task-abc (the scheduler went '
                           'away') and 'scheduler-disconnected' in line
    assert compare.failure_line(ValueError('x')) is None
