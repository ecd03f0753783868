"""Benchmark of the sweep tool: the same sweep with one job, two local jobs, and on a Dask
LocalCluster of two worker processes.

    .venv/bin/python benchmarks/bench_sweep.py [--scenario table1] [--targets 200]
                                                [--set KEY=V1,V2 ...] [--methods am1,am2]
    .venv/bin/python benchmarks/bench_sweep.py --per-task 5

Each run is ``scripts/sweep.sh`` as a user starts it (one process, from interpreter start to
the last file written), into a fresh output directory.  The team plans are built in every
run (``WISAR_PLAN_CACHE=0``); the iso-probability curves come from the disk cache, which a
first, untimed run fills.  The LocalCluster (``n_workers=2, threads_per_worker=1``) is
started before its run and not timed.  Prints, per run, the process's wall time, the
``wall_s`` the sweep reports and the workers' seconds summed over the rows, and checks that
the three runs found the same targets.  ``--per-task N`` times instead one plan task and one
mission task of table1, N times, alternately in a local pool worker and in a Dask worker:
the wall and CPU seconds (the whole worker process's, its own threads included).  The
figures go into docs/scale.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_task(_=None):
    """One plan task and one mission task of table1 (AM-2, r_UGV 15 m, 200 targets), from a
    cold context; (wall s, CPU s of the whole process) spent on them."""
    from wisar_sim import tasks
    t0, c0 = time.perf_counter(), time.process_time()
    rec = tasks.prepare_task(tasks.PlanTask('table1', 'am2', 15.0))
    tasks.run_task(tasks.MissionTask('table1', 'am2', 15.0, 1, 0, 200), rec)
    tasks.clear_caches()
    return time.perf_counter() - t0, time.process_time() - c0


def per_task(rounds: int):
    """The same task, alternately in a local pool worker and in a Dask worker (one each)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from distributed import Client, LocalCluster
    os.environ['WISAR_PLAN_CACHE'] = '0'
    got = {'local worker': [], 'Dask worker': []}
    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1,
                      dashboard_address=None, host='127.0.0.1') as cl, Client(cl) as c, \
            ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('fork')) as ex:
        ex.submit(one_task).result()
        c.submit(one_task, pure=False).result()  # both warm (imports, curve cache)
        for _ in range(rounds):
            got['local worker'].append(ex.submit(one_task).result())
            got['Dask worker'].append(c.submit(one_task, pure=False).result())
    for name, v in got.items():
        w = sorted(x[0] for x in v)
        cpu = sorted(x[1] for x in v)
        print(f'one task in a {name:>12}: wall median {w[len(w) // 2]:.2f} s, CPU median '
              f'{cpu[len(cpu) // 2]:.2f} s (min {cpu[0]:.2f}, max {cpu[-1]:.2f}) over {rounds}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='table1')
    ap.add_argument('--targets', type=int, default=200)
    ap.add_argument('--set', dest='settings', action='append', default=None)
    ap.add_argument('--methods', default='am1,am2')
    ap.add_argument('--per-task', type=int, default=0, metavar='N',
                    help='instead: time one task N times in a local worker and in a Dask '
                         'worker, alternately')
    args = ap.parse_args(argv)
    if args.per_task:
        per_task(args.per_task)
        return 0
    settings = args.settings or ['team.uavs.count=1,2', 'team.ugvs.speed_mps=5,10']

    tmp = Path(tempfile.mkdtemp(prefix='bench_sweep_'))
    env = dict(os.environ, WISAR_CACHE_DIR=str(tmp / 'cache'), WISAR_PLAN_CACHE='0')
    base = [str(ROOT / 'scripts' / 'sweep.sh'), '--scenario', args.scenario,
            '--methods', args.methods, '--targets', str(args.targets), '--no-progress']
    for s in settings:
        base += ['--set', s]

    def run(name, extra):
        out = tmp / ''.join(c if c.isalnum() else '_' for c in name)
        t0 = time.perf_counter()
        p = subprocess.run(base + extra + ['--out', str(out)], env=env, capture_output=True,
                           text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            print(p.stdout + p.stderr, file=sys.stderr)
            raise SystemExit(1)
        doc = json.loads((out / 'sweep.json').read_text())
        work = sum(r['wall_s'] for r in doc['rows'])
        missions = sum(r['targets'] for r in doc['rows'])
        print(f'{name:>22}: {doc["combinations"]} combinations, {missions} missions, process '
              f'{wall:6.1f} s, sweep wall_s {doc["wall_s"]:6.1f} s, worker seconds '
              f'{work:6.1f} s', flush=True)
        return doc

    try:
        run('warm-up (curves)', ['--jobs', '2', '--targets', '1'])
        docs = {'--jobs 1': run('--jobs 1', ['--jobs', '1']),
                '--jobs 2': run('--jobs 2', ['--jobs', '2'])}
        from distributed import LocalCluster
        os.environ['WISAR_CACHE_DIR'] = env['WISAR_CACHE_DIR']
        os.environ['WISAR_PLAN_CACHE'] = '0'
        with LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                          dashboard_address=None, host='127.0.0.1') as cluster:
            docs['LocalCluster 2x1'] = run('LocalCluster 2x1',
                                           ['--scheduler', cluster.scheduler_address])
        found = {k: [(r['combination'], r['method'], r['ugv_radius_m'], r['total'])
                     for r in d['rows']] for k, d in docs.items()}
        same = len({json.dumps(v) for v in found.values()}) == 1
        print(f'same targets found by all three runs: {same}')
        load = os.getloadavg()
        print(f'{os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / '
              f'{load[2]:.1f}, Python {platform.python_version()}')
        return 0 if same else 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
