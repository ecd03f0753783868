"""How often missions use the motion-model estimates of eqs. 27-28 at all.

Usage: .venv/bin/python benchmarks/estimate_usage.py [--scenario table1,table3,example1,...]
       [--targets N] [--methods proposed]

A UAV estimates ``d_max`` (eq. 27) and ``sigma_theta`` (eq. 28) only when it loses a tracked
target (Section 4.2.2), and the estimates replace the planner's prior only when the track
holds at least ``UavOptions.min_lengths`` complete legs (``min_headings`` headings).  For
each scenario this runs N missions (the comparison's targets:
``SeedSequence(seed).spawn(N)``) and counts the track losses, how many had enough legs for
the estimates, and the legs and track durations seen; it also says how many losses would
have had an estimate with a floor of one leg.  Figures go into docs/engine.md.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np


def main(argv=None):
    import wisar_agents.uav as uav_mod
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim import engine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='table1,table3,example1,example2,example3')
    ap.add_argument('--targets', type=int, default=1000)
    ap.add_argument('--methods', default='proposed')
    args = ap.parse_args(argv)

    calls = []
    real = uav_mod.estimate_motion

    def recording(t, xy, *a, **kw):
        m = real(t, xy, *a, **kw)
        calls.append((float(t[-1] - t[0]) if len(t) else 0.0, m))
        return m

    uav_mod.estimate_motion = recording
    print('| scenario | method | missions | track losses | missions with one | d_max estimated '
          '| sigma estimated | complete legs seen (max) | track seen (median s) |')
    print('|---|---|---|---|---|---|---|---|---|')
    try:
        for name in args.scenario.split(','):
            sc = load_scenario(name)
            ctx = MissionContext.from_scenario(sc)
            seeds = np.random.SeedSequence(int(sc.seed)).spawn(args.targets)
            for method in args.methods.split(','):
                calls.clear()
                res = engine.run_targets(ctx, method, seeds)
                lost = [sum(e.type == 'track_lost' for e in r.events) for r in res]
                n_legs = [m.n_lengths for _, m in calls]
                legs = collections.Counter(n_legs)
                print(f'| {name} | {method} | {len(res)} | {len(calls)} | '
                      f'{sum(1 for x in lost if x)} | '
                      f'{sum(not m.d_from_prior for _, m in calls)} | '
                      f'{sum(not m.sigma_from_prior for _, m in calls)} | '
                      f'{max(n_legs) if n_legs else 0} '
                      f'({", ".join(f"{k}: {v}" for k, v in sorted(legs.items()))}) | '
                      f'{np.median([d for d, _ in calls]) if calls else float("nan"):.0f} |',
                      flush=True)
    finally:
        uav_mod.estimate_motion = real
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
