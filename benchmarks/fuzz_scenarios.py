"""Random scenarios through every planner and the mission engine.

    .venv/bin/python benchmarks/fuzz_scenarios.py [--first 0] [--count 50]
        [--methods proposed_plus,proposed,am1,am2] [--targets 3] [--keep DIR]

Scenario ``i`` is drawn from ``random.Random(i)``: 0-4 UAVs and 0-6 UGVs (at least one
vehicle), as a fleet or as a list of vehicles with their own speeds and scattered starts;
UAV speeds 15-100 m/s and radii 10-60 m, UGV speeds 1-10 m/s and radii 3-30 m; walkers at
0.3-1.2 m/s; a search from 0, 60, 600, 1800, 3600 or 8000 s after the person was lost,
lasting 300-3600 s; flat or generated terrain (trees, obstacles, relief); sometimes a clue and
false targets.  For each method it plans the team and flies ``--targets`` missions, and prints
one line per scenario and method: ``ok`` with the plan's success and the missions' finds,
``refused`` when the scenario is refused with its one-line message (a UGV whose random start
is inside an obstacle of the generated terrain), or ``ERROR`` with the exception.  The exit status is 1 when any pair raised.  The planners' edge
cases in docs/planners.md ("Deviations from the paper") were found this way.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import yaml


def scenario(i: int) -> dict:
    """The ``i``-th random scenario, as a YAML document (a dict)."""
    rnd = random.Random(i)
    t0 = rnd.choice([0, 60, 600, 1800, 3600, 8000])
    dur = rnd.choice([300, 900, 1800, 3600])
    speed = rnd.choice([0.3, 0.7, 1.2])
    sc = {'name': f'fuzz{i}', 'seed': i,
          'time': {'start_s': t0, 'end_s': t0 + dur, 'step_s': 1.0},
          'target': {'speed_mean_mps': speed, 'speed_std_mps': speed / 3.0,
                     'sigma_theta_rad': 1.047, 'd_max_m': 100, 'true_count': 1,
                     'false_count': rnd.choice([0, 0, 1, 2])},
          'terrain': {'kind': 'flat', 'size_m': 12000, 'resolution_m': 40},
          'curves': {'samples': 2000, 'bearings': 90, 'percentiles': 21, 'dt_s': 120},
          'method': 'proposed_plus'}
    n_uav, n_ugv = rnd.randint(0, 4), rnd.randint(0, 6)
    if n_uav + n_ugv == 0:
        n_ugv = 1
    team = {}
    if n_uav:
        team['uavs'] = {'count': n_uav, 'speed_mps': rnd.choice([15, 30, 50, 100]),
                        'radius_m': rnd.choice([10, 30, 60])}
    if n_ugv:
        team['ugvs'] = {'count': n_ugv, 'speed_mps': rnd.choice([1, 2, 5, 10]),
                        'radius_m': rnd.choice([3, 5, 15, 30])}
    if rnd.random() < 0.5:
        for fleet in team.values():
            n = fleet.pop('count')
            fleet['vehicles'] = [
                {'speed_mps': fleet['speed_mps'] * rnd.choice([0.5, 1.0, 1.5]),
                 'start': [rnd.uniform(-2500, 2500), rnd.uniform(-2500, 2500)]}
                for _ in range(n)]
    sc['team'] = team
    if rnd.random() < 0.4:
        sc['terrain'] = {'kind': 'generated', 'seed': i, 'size_m': 12000, 'resolution_m': 40,
                         'relief_m': 80, 'relief_scale_m': 1500,
                         'tree_fraction': rnd.choice([0.0, 0.2, 0.5]), 'tree_scale_m': 250,
                         'obstacle_count': rnd.choice([0, 4]), 'obstacle_radius_m': 150}
    if rnd.random() < 0.3:
        t_clue = t0 + dur // 3
        sc['clues'] = [{'t_s': t_clue, 'position': [300.0, -200.0],
                        'age_s': min(300, t_clue)}]
    return sc


def _summary(sc: dict) -> str:
    team = ' '.join(f'{k} {v.get("count", len(v.get("vehicles", ())))}'
                    for k, v in sc['team'].items())
    return (f'{sc["time"]["start_s"]}-{sc["time"]["end_s"]} s, {team}, '
            f'{sc["terrain"]["kind"]}{", clue" if "clues" in sc else ""}')


def main(argv=None) -> int:
    from wisar_msgs_py.scenario import ScenarioError
    from wisar_msgs_py.terrain import TerrainError
    from wisar_sim import tasks
    from wisar_sim.engine import run_mission

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--first', type=int, default=0)
    ap.add_argument('--count', type=int, default=50)
    ap.add_argument('--methods', default='proposed_plus,proposed,am1,am2')
    ap.add_argument('--targets', type=int, default=3)
    ap.add_argument('--keep', default=None, help='write the scenario files into DIR')
    args = ap.parse_args(argv)
    folder = Path(args.keep or tempfile.mkdtemp(prefix='wisar_fuzz_'))
    folder.mkdir(parents=True, exist_ok=True)
    raised = refused = pairs = 0
    for i in range(args.first, args.first + args.count):
        sc = scenario(i)
        path = folder / f'fuzz{i}.yaml'
        path.write_text(yaml.safe_dump(sc))
        for method in args.methods.split(','):
            pairs += 1
            t = time.process_time()
            try:
                ctx = tasks.mission_context(str(path), None, method)
                plan = tasks.team_plan(ctx, tasks.method_base(method))
                found = [run_mission(ctx, rng=s, method=tasks.method_base(method),
                                     plan=plan).found
                         for s in np.random.SeedSequence(i).spawn(args.targets)]
                print(f'{i:4d} {method:14s} ok    plan {"ok" if plan.success else "failed"}'
                      f'  found {sum(found)}/{len(found)}  {time.process_time() - t:5.1f} s'
                      f'  ({_summary(sc)})', flush=True)
            except (TerrainError, ScenarioError) as e:  # refused with one line
                refused += 1
                print(f'{i:4d} {method:14s} refused {str(e).splitlines()[0]}'
                      f'  ({_summary(sc)})', flush=True)
            except Exception as e:  # noqa: BLE001 - every failure is the finding
                raised += 1
                print(f'{i:4d} {method:14s} ERROR {type(e).__name__}: {str(e)[:200]}'
                      f'  ({_summary(sc)}; {path})', flush=True)
                traceback.print_exc(file=sys.stderr)
    print(f'{pairs} scenario-method pairs, {raised} raised, {refused} refused with one line; '
          f'scenarios in {folder}')
    return 1 if raised else 0


if __name__ == '__main__':
    sys.exit(main())
