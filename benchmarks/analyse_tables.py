"""Where the comparison's counts come from: plan coverage against interception.

    .venv/bin/python benchmarks/analyse_tables.py RESULTS_DIR [RESULTS_DIR ...]

Each RESULTS_DIR is the ``--out`` of a ``wisar_compare`` run (``results.json`` and
``missions.csv``).  For every method and UGV radius of the run this checks the same targets
(the same seeds) against the *initial team plan* in bulk
(:func:`wisar_coordinator.coverage.first_contacts`): which targets a UAV would meet first
(``plan_uav``), which a UGV would meet first (``plan_ugv``), and so the plan's ceiling
(``plan_uav + plan_ugv``: every target the plan meets before ``t_end``, as if every UAV
detection were intercepted at once).  Beside it the missions' outcomes: ``uav_then_ugv``,
``ugv_only``, and of the targets a UAV meets first how many the UGVs confirmed in time
(``confirmed``), how many were then found by a UGV alone (``then_ugv``) and how many were
never confirmed (``lost``).  Printed as a Markdown table (counts per 1000 targets).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np


def analyse(out_dir: Path) -> list[dict]:
    from wisar_coordinator.coverage import first_contacts
    from wisar_sim import tasks
    from wisar_sim.engine import batch_target_paths, plan_samples

    res = json.loads((out_dir / 'results.json').read_text())
    missions: dict = {}
    with (out_dir / 'missions.csv').open() as f:
        for row in csv.DictReader(f):
            missions.setdefault((row['method'], float(row['ugv_radius_m'])), {})[
                int(row['target'])] = row['how']
    n = res['targets']
    seeds = [np.random.SeedSequence(res['seed'], spawn_key=(i,)) for i in range(n)]
    # The scenario as the comparison loaded it (older results name a shipped one only).
    source = res.get('source', res['scenario'])
    if res.get('settings'):
        source = tasks.ScenarioRef.of(source, res['settings'])
    rows = []
    for run in res['runs']:
        m, r = run['method'], float(run['ugv_radius_m'])
        ctx = tasks.mission_context(source, r, m)
        plan = tasks.team_plan(ctx, tasks.method_base(m))
        P = plan_samples(ctx, plan)
        paths = batch_target_paths(ctx, seeds)[:, 0]  # the true target of each mission
        is_uav = np.array([v.kind == 'uav' for v in ctx.vehicles])
        radius = np.array([v.radius_m for v in ctx.vehicles], float)
        vis = ctx.terrain.visible_from_air(paths) if ctx.terrain.has_trees else None
        steps, _ = first_contacts(P, paths, radius, target_visible=vis,
                                  visibility_applies=is_uav if vis is not None else None)
        big = np.iinfo(np.int64).max
        st = np.where(steps >= 0, steps, big)
        k_uav = st[:, is_uav].min(axis=1) if is_uav.any() else np.full(n, big)
        k_ugv = st[:, ~is_uav].min(axis=1) if (~is_uav).any() else np.full(n, big)
        uav_first = (k_uav < big) & (k_uav <= k_ugv)
        ugv_first = (k_ugv < big) & (k_ugv < k_uav)
        how = missions[(m, r)]
        hw = np.array([how[i] for i in range(n)])
        rows.append({
            'scenario': res['scenario'], 'method': m, 'ugv_radius_m': r,
            'plan_uav': int(uav_first.sum()), 'plan_ugv': int(ugv_first.sum()),
            'plan_total': int((uav_first | ugv_first).sum()),
            'uav_then_ugv': run['uav_then_ugv'], 'ugv_only': run['ugv_only'],
            'total': run['total'],
            'confirmed': int((uav_first & (hw == 'uav_then_ugv')).sum()),
            'then_ugv': int((uav_first & (hw == 'ugv_only')).sum()),
            'lost': int((uav_first & (hw == '')).sum()),
            'scale': 1000.0 / n,
        })
    return rows


def main(argv=None) -> int:
    dirs = [Path(a) for a in (argv if argv is not None else sys.argv[1:])]
    if not dirs:
        print(__doc__)
        return 2
    cols = ('plan_uav', 'plan_ugv', 'plan_total', 'uav_then_ugv', 'ugv_only', 'total',
            'confirmed', 'then_ugv', 'lost')
    print('| scenario | method | r_ugv (m) | ' + ' | '.join(cols) + ' |')
    print('|' + '---|' * (3 + len(cols)))
    for d in dirs:
        for row in analyse(d):
            vals = ' | '.join(f'{row[c] * row["scale"]:.0f}' for c in cols)
            print(f'| {row["scenario"]} | {row["method"]} | {row["ugv_radius_m"]:g} | {vals} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
