"""``wisar_plan``: plan a scenario's team and print (or draw) the plan.

    wisar_plan --scenario example1 --plot plan.png
    wisar_plan --scenario table3 --method am1 --json

prints each vehicle's range or curve, the trajectory length and the planning time; with
``--json`` a document ``{"method", "t_start_s", "t_end_s", "success", "message",
"uav_ranges_pct", "ugv_curves_pct", "trajectories": {name: {"t": [...], "xy": [[x, y],
...]}}, "info"}``.  ``--plot FILE.png`` draws every vehicle's trajectory over the terrain and
the curves.  A bad scenario or argument: one line on stderr, exit status 2; a plan that
fails: exit status 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _parser():
    p = argparse.ArgumentParser(prog='wisar_plan', description='Plan the search of a '
                                'scenario\'s team (UAV ranges, UGV curves, or a baseline).')
    p.add_argument('--scenario', required=True, metavar='NAME|FILE',
                   help='a shipped scenario name or a scenario YAML file')
    p.add_argument('--method', metavar='NAME', help='proposed, am1, am2 or proposed_plus (default: the '
                   'scenario\'s)')
    p.add_argument('--plot', metavar='FILE.png', help='draw the plan over the terrain')
    p.add_argument('--json', action='store_true', help='print the plan as JSON')
    p.add_argument('--ugv-radius', type=float, metavar='M',
                   help='set every UGV\'s detection radius (m)')
    p.add_argument('--seed', type=int, metavar='N',
                   help='seed of the planners\' samples (default: from the scenario seed)')
    return p


def _fail(msg: str) -> int:
    print(f'wisar_plan: {msg}', file=sys.stderr)
    return 2


def _plain(v):
    import numpy as np

    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (np.floating, float)):
        return round(float(v), 3)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from wisar_msgs_py.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
        if args.method:
            sc = sc.with_method(args.method)
        if args.ugv_radius is not None:
            if not args.ugv_radius > 0:
                return _fail(f'--ugv-radius: must be positive, got {args.ugv_radius:g}')
            sc = sc.with_ugv_radius(args.ugv_radius)
    except ScenarioError as exc:
        return _fail(str(exc))
    if args.plot and not args.plot.lower().endswith('.png'):
        return _fail(f'--plot: must name a .png file, got {args.plot!r}')
    import numpy as np

    from wisar_msgs_py.terrain import TerrainError, check_ground_starts, terrain_from_spec

    from .isoprob import curves_for_scenario
    from .planning import plan_team

    try:
        terrain = terrain_from_spec(sc.terrain, sc.seed, centre_xy=sc.lkp)
        check_ground_starts(terrain, sc)
    except TerrainError as exc:
        return _fail(str(exc))
    curves = curves_for_scenario(sc, terrain=terrain)
    rng = np.random.default_rng(args.seed) if args.seed is not None else None
    t0 = time.perf_counter()
    plan = plan_team(sc, curves, terrain, rng=rng)
    elapsed = time.perf_counter() - t0
    if args.json:
        doc = {'scenario': sc.name, 'method': plan.method, 't_start_s': plan.t_start_s,
               't_end_s': plan.t_end_s, 'success': plan.success, 'message': plan.message,
               'planning_s': elapsed, 'uav_ranges_pct': plan.uav_ranges_pct,
               'ugv_curves_pct': plan.ugv_curves_pct,
               'trajectories': {n: {'t': tr.t, 'xy': tr.xy}
                                for n, tr in plan.trajectories.items()},
               'info': plan.info}
        print(json.dumps(_plain(doc)))
    else:
        print(f'{sc.name}: {plan.method} plan, {plan.t_start_s:g}-{plan.t_end_s:g} s, '
              f'{len(plan.trajectories)} vehicles, planned in {elapsed:.2f} s: {plan.message}')
        for n, tr in plan.trajectories.items():
            if n in plan.uav_ranges_pct:
                a, b = plan.uav_ranges_pct[n]
                what = f'range {a:g}-{b:g} %'
            elif n in plan.ugv_curves_pct:
                what = f'curve {plan.ugv_curves_pct[n]:g} %'
            else:
                what = 'pattern'
            print(f'  {n:8s} {what:18s} {len(tr):6d} points  {tr.length_m() / 1000:8.1f} km')
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        from .viz import plan_figure
        fig = plan_figure(plan, curves, terrain, title=f'{sc.name}: {plan.method}')
        try:
            fig.savefig(args.plot, dpi=120)
        finally:
            plt.close(fig)
        if not args.json:
            print(f'  plot: {args.plot}')
    return 0 if plan.success else 1


if __name__ == '__main__':
    sys.exit(main())
