"""Planning times and sample detection rates of the team planners.

Usage: .venv/bin/python benchmarks/bench_planning.py [scenario ...] [--methods a,b]
       [--ugv-radius M ...] [--n N] [--set KEY=VALUE ...] [--json FILE]

For each scenario, UGV radius and method: wall and CPU time of the initial team plan (the
plan the comparison builds: the same random stream), and the fraction of ``N`` fresh model
samples (a stream of their own, independent of the planners' samples and of the comparison's
targets) that the planned trajectories would find before the end of the search:

* ``uav``: first seen by a UAV (where the sample is visible from the air), and some UGV can
  still reach it by the end (twice its straight-line time plus 60 s: joint identification);
* ``lost``: first seen by a UAV too late for any UGV to confirm;
* ``ugv-only``: met by a UGV first;
* ``total``: ``uav`` + ``ugv-only``, the plan's estimate of what the engine finds.

``--set`` overrides options of the methods' options dataclasses (``--set lane_spacing=0.9``)
while trying settings. Figures go into docs/planners.md and docs/results.md.
"""

from __future__ import annotations

import argparse
import ast
import json
import time

import numpy as np

#: spawn key of the fresh samples ('CHEK').
CHECK_STREAM = 0x4348454B


def check_plan(plan, scenario, ev, *, eta_factor=2.0, eta_extra_s=60.0) -> dict:
    """Shares of the samples ``ev`` that ``plan`` finds (see the module docstring)."""
    from wisar_coordinator.planning.plus import PlanScorer

    vt = float(scenario.target.model.speed_max_mps)
    scorer = PlanScorer(ev, float(plan.t_end_s), eta_factor=eta_factor,
                        eta_extra_s=eta_extra_s)
    specs = {v.name: v for v in scenario.team.vehicles}
    uavs = [n for n in plan.trajectories if specs[n].kind == 'uav']
    ugvs = [n for n in plan.trajectories if specs[n].kind == 'ugv']
    t_u = np.full(ev.n, np.inf)
    for n in uavs:
        t_u = np.minimum(t_u, scorer.uav_times(plan.trajectories[n], specs[n].radius_m,
                                               specs[n].speed_mps, vt))
    trajs = [plan.trajectories[n] for n in ugvs]
    t_g = scorer.ugv_times(trajs, [specs[n].radius_m for n in ugvs])
    found = scorer.team_found(t_u, t_g, trajs, [specs[n].speed_mps for n in ugvs])
    tg = t_g.min(axis=1) if t_g.size else np.full(ev.n, np.inf)
    first_uav = (t_u < tg) & (t_u <= plan.t_end_s)
    return {'uav': float(np.mean(found & first_uav)),
            'lost': float(np.mean(first_uav & ~found)),
            'ugv_only': float(np.mean(found & ~first_uav)),
            'total': float(np.mean(found))}


def main(argv=None):
    from wisar_coordinator.planning.evaluate import make_eval_set
    from wisar_sim.tasks import mission_context

    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('scenarios', nargs='*', default=['table1', 'table3', 'example1'])
    ap.add_argument('--methods', default='proposed,am1,am2,proposed_plus')
    ap.add_argument('--ugv-radius', type=float, nargs='*', default=None,
                    help="UGV radii (default: the scenario's sweep, else its own)")
    ap.add_argument('--n', type=int, default=2000)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    overrides = {}
    for item in args.set:
        key, sep, val = item.partition('=')
        if not sep:
            ap.error(f'--set: expected KEY=VALUE, got {item!r}')
        try:
            overrides[key] = ast.literal_eval(val)
        except (ValueError, SyntaxError):
            overrides[key] = val
    rows = []
    for name in args.scenarios:
        base = mission_context(name, None)
        radii = args.ugv_radius or list(base.scenario.sweep_ugv_radius_m or [None])
        sc0 = base.scenario
        ev = make_eval_set(sc0.target.model, base.terrain, base.curves, sc0.start_s,
                           sc0.end_s, args.n, 2.0, np.random.default_rng(
                               np.random.SeedSequence(int(sc0.seed),
                                                      spawn_key=(CHECK_STREAM,))))
        for r in radii:
            for method in args.methods.split(','):
                ctx = mission_context(name, r, method)
                opts = None
                if overrides:
                    from wisar_sim.tasks import VariantPlanner, MethodVariant, method_base
                    vp = VariantPlanner(MethodVariant(method_base(method),
                                                      tuple(overrides.items()), ''))
                    opts = vp.options()
                w0, c0 = time.perf_counter(), time.process_time()
                positions = {v.name: tuple(v.start) for v in ctx.vehicles}
                from wisar_sim.tasks import method_base
                plan = ctx.planner()(ctx.scenario, ctx.curves, ctx.terrain,
                                     method=method_base(method), t_start_s=ctx.t_start_s,
                                     positions=positions, rng=ctx.plan_rng(method),
                                     **({'options': opts} if opts is not None else {}))
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                rec = check_plan(plan, ctx.scenario, ev)
                rec.update(scenario=name, ugv_radius_m=r, method=method, wall_s=round(wall, 2),
                           cpu_s=round(cpu, 2), set=overrides)
                rows.append(rec)
                extra = ''
                if 'uav_band_pct' in plan.info:
                    extra = (f"  band {tuple(round(x, 1) for x in plan.info['uav_band_pct'])}"
                             f"  ugv curves {plan.info.get('ugv_curves', {}).get('curves_pct')}")
                print(f"{name:11s} r_ugv {r!s:>5} {method:14s} cpu {cpu:6.2f} s (wall "
                      f"{wall:6.1f})  uav {rec['uav']:.3f}  lost {rec['lost']:.3f}  ugv-only "
                      f"{rec['ugv_only']:.3f}  total {rec['total']:.3f}{extra}", flush=True)
                if args.json:
                    with open(args.json, 'w') as f:
                        json.dump(rows, f, indent=1)


if __name__ == '__main__':
    main()
