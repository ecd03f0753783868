"""CPU cost of the initial team plan and of the coordinator's re-plans, for every method.

Usage: .venv/bin/python benchmarks/bench_replan.py [scenario ...] [--methods a,b]
                                                   [--repeat N] [--profile DIR]

For each scenario (shipped names or YAML paths; default example1-3, table1, table3 and
``benchmarks/clue_flat.yaml``) and method it prints the CPU seconds (``time.process_time``,
this process only; the median of ``--repeat`` runs) of

* ``plan``: the initial team plan (``MissionContext.team_plan``);
* ``clue``: the coordinator's re-plan at a clue (``Coordinator.step`` at the clue's step):
  every vehicle free, at its planned position.  A scenario without clues gets one
  (``bench_clue``): 40 s into the search, 600 s old, on the 30 % curve at bearing -60 deg;
* ``curves``: building the clue's curves (``MissionContext.curves_at``, without the disk
  cache), which the ``clue`` figure does not include (it is given them ready);
* ``lost uav`` / ``lost ugv``: the re-plan after ``uav_1`` / ``ugv_1`` is lost 600 s into
  the search (``Coordinator.vehicle_lost``), the others at their planned positions.

Every re-plan runs on a fresh context (no plan cached from an earlier run), through the
coordinator's own re-planner, so the figures are what a ROS coordinator spends.  With
``--profile DIR`` each measured call also writes a cProfile file there (the figures are
then slower).  The figures go into docs/planners.md ("Re-plan cost") and docs/ros.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT = ['example1', 'example2', 'example3', 'table1', 'table3', str(HERE / 'clue_flat.yaml')]


def with_clue(sc, curves):
    """``sc`` with one clue if it has none (see the module docstring)."""
    from wisar_msgs_py.scenario import Clue
    if sc.clues:
        return sc
    age = 600.0
    t_c = float(sc.start_s) + 40.0
    th = -math.pi / 3
    p = curves.point(th, t_c - age, 30.0)
    clue = Clue(t_s=t_c, position=(round(float(p[0]), 1), round(float(p[1]), 1)), age_s=age)
    return dataclasses.replace(sc, clues=(clue,), name=sc.name + '+bench_clue')


def cpu(fn, profile=None, tag=''):
    """(CPU seconds, result) of ``fn()``."""
    if profile is not None:
        import cProfile
        pr = cProfile.Profile()
        c0 = time.process_time()
        out = pr.runcall(fn)
        dt = time.process_time() - c0
        pr.dump_stats(str(Path(profile) / f'{tag}.prof'))
        return dt, out
    c0 = time.process_time()
    out = fn()
    return time.process_time() - c0, out


def measure(sc, terrain, curves, clue_curves, method, profile=None):
    from wisar_coordinator.context import MissionContext
    from wisar_coordinator.decisions import Coordinator

    def fresh():
        ctx = MissionContext.from_scenario(sc, curves=curves, terrain=terrain)
        ctx._cache[('curves', 1)] = clue_curves
        return ctx

    tag = f'{sc.name}-{method}'
    out = {}
    ctx = fresh()
    out['plan'], plan = cpu(lambda: ctx.team_plan(method), profile, tag + '-plan')

    def coordinator():
        c = fresh()
        c._cache[('plan', method)] = plan
        co = Coordinator(c, method=method, plan=plan)
        samples = {n: c.sample(plan.trajectories[n]) for n in plan.trajectories}
        co.position_source = lambda name, k: tuple(samples[name][min(k + 1, c.n_steps)])
        return c, co

    c, co = coordinator()
    k_clue = co.clue_steps[0]
    out['clue'], (cmds, ev) = cpu(lambda: co.step(k_clue, c.time_of(k_clue), []), profile,
                                  tag + '-clue')
    assert [e.type for e in ev] == ['clue', 'replan'], ev
    for who in ('uav_1', 'ugv_1'):
        c, co = coordinator()
        if who not in co.names:
            out[f'lost {who[:3]}'] = float('nan')
            continue
        k = c.step_of(c.t_start_s + 600.0)
        out[f'lost {who[:3]}'], (cmds, ev) = cpu(
            lambda: co.vehicle_lost(who, k, c.time_of(k)), profile, f'{tag}-lost-{who}')
        assert [e.type for e in ev] == ['agent_lost', 'replan'], ev
    return out


def main(argv=None):
    from wisar_coordinator.isoprob import curves_for_scenario
    from wisar_msgs_py.scenario import load_scenario
    from wisar_msgs_py.terrain import terrain_from_spec

    ap = argparse.ArgumentParser()
    ap.add_argument('scenarios', nargs='*', default=DEFAULT)
    ap.add_argument('--methods', default='proposed,am1,am2')
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--profile', default=None, help='write cProfile files into this folder')
    args = ap.parse_args(argv)
    if args.profile:
        Path(args.profile).mkdir(parents=True, exist_ok=True)
    cols = ('plan', 'clue', 'lost uav', 'lost ugv')
    print(f'{"scenario":22s} {"method":9s} ' + ' '.join(f'{c:>9s}' for c in cols)
          + f' {"curves":>8s}   (CPU s, median of {args.repeat})', flush=True)
    for name in args.scenarios:
        sc0 = load_scenario(name)
        terrain = terrain_from_spec(sc0.terrain, sc0.seed, centre_xy=sc0.lkp)
        curves = curves_for_scenario(sc0, terrain=terrain)
        sc = with_clue(sc0, curves)
        c = sc.clues[0]
        t_curves, clue_curves = cpu(lambda: curves_for_scenario(
            sc, lkp=tuple(c.position), t0_s=float(c.t_s - c.age_s), terrain=terrain,
            cache_dir=False))
        for method in args.methods.split(','):
            runs = [measure(sc, terrain, curves, clue_curves, method, args.profile)
                    for _ in range(max(1, args.repeat))]
            med = {k: statistics.median(r[k] for r in runs) for k in cols}
            print(f'{sc.name[:22]:22s} {method:9s} '
                  + ' '.join(f'{med[k]:9.2f}' for k in cols) + f' {t_curves:8.2f}', flush=True)


if __name__ == '__main__':
    main()
