"""Missions with an informative clue: how much each method gains from a clue that is true.

    .venv/bin/python benchmarks/bench_clue.py [--scenario table1] [--targets 200]
        [--clue-at 5400] [--age 1800] [--methods proposed_plus,am2] [--prior-only]

A scenario's own clues are fixed places, which say nothing about the random targets of a
comparison.  Here every mission gets one clue made from its own true target: at
``--clue-at`` s the team learns where the target was ``--age`` s before (its simulated
position then; at most the search's start).  The scenario's own clues and false targets are
dropped.  Each method flies the same targets with its initial plan and its own clue
re-plan (the coordinator's, as in every mission).  ``--prior-only`` re-plans
``proposed_plus`` on all its model samples instead of only those the replaced plan did not
sweep (``PlusOptions.unfound_only = False``), to measure what the posterior gives.  Prints
the finds of each method and, for two methods, the targets only one of them found.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='table1')
    ap.add_argument('--targets', type=int, default=200)
    ap.add_argument('--seed', type=int, default=77, help='seed of the missions\' targets')
    ap.add_argument('--clue-at', type=float, default=None,
                    help='clue time (s); default: the middle of the search')
    ap.add_argument('--age', type=float, default=1800.0)
    ap.add_argument('--methods', default='proposed_plus,am2')
    ap.add_argument('--prior-only', action='store_true')
    args = ap.parse_args(argv)

    from wisar_coordinator.context import MissionContext
    from wisar_coordinator.planning import plus
    from wisar_msgs_py.scenario import Clue, load_scenario
    from wisar_sim.engine import batch_target_paths, run_mission

    if args.prior_only:
        @dataclasses.dataclass
        class PriorOnly(plus.PlusOptions):
            unfound_only: bool = False
        plus.PlusOptions = PriorOnly  # what plan_plus builds when given no options

    sc0 = load_scenario(args.scenario)
    sc0 = dataclasses.replace(sc0, clues=(),
                              target=dataclasses.replace(sc0.target, false_count=0))
    t_c = 0.5 * (sc0.start_s + sc0.end_s) if args.clue_at is None else float(args.clue_at)
    if not sc0.start_s < t_c < sc0.end_s:
        print(f'--clue-at: must lie inside the search ({sc0.start_s:g}, {sc0.end_s:g})',
              file=sys.stderr)
        return 2
    age = min(float(args.age), t_c - sc0.start_s)
    methods = args.methods.split(',')
    seeds = np.random.SeedSequence(args.seed).spawn(args.targets)
    found = {}
    for method in methods:
        sc = dataclasses.replace(sc0, method=method)
        base = MissionContext.from_scenario(sc)
        plan = base.team_plan(method)
        flags, t1 = [], time.process_time()
        for s in seeds:
            paths = batch_target_paths(base, [s])[0]
            k = int(round((t_c - age - base.t_start_s) / base.dt_s))
            where = tuple(float(c) for c in paths[0, k])
            ctx = MissionContext.from_scenario(
                dataclasses.replace(sc, clues=(Clue(t_s=t_c, position=where, age_s=age),)),
                curves=base.curves, terrain=base.terrain)
            flags.append(bool(run_mission(ctx, target_paths=paths, method=method,
                                          plan=plan).found))
        found[method] = np.array(flags)
        print(f'{method:14s} found {int(found[method].sum()):4d} of {args.targets}  '
              f'(clue at {t_c:g} s, {age:g} s old{", prior only" if args.prior_only else ""};'
              f' {time.process_time() - t1:.0f} s of CPU)', flush=True)
    if len(methods) == 2:
        a, b = (found[m] for m in methods)
        print(f'only {methods[0]}: {int((a & ~b).sum())}, only {methods[1]}: '
              f'{int((b & ~a).sum())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
