"""A space-time upper bound on what any search by a scenario's team can find.

Usage: .venv/bin/python benchmarks/bound.py [scenario ...] [--ugv-radius M ...] [--n N]
       [--cell-m C] [--slot-s S] [--json FILE]

Over ``N`` sampled paths of the scenario's lost-person model (their own seed, independent of
the targets the comparison meets), an LP relaxation (``scipy.optimize.linprog``, HiGHS) of the
most that *any* search could detect:

* space-time cells: squares of ``cell_m`` by slots of ``slot_s``; ``x^a_{c,k}``, ``x^g_{c,k}``
  in [0, 1] are the shares of cell ``c`` the UAVs and the UGVs sweep during slot ``k``;
* the team's sweep rate: ``sum_c x_{c,k} area_c <= sum_v 2 r_v s_v slot_s`` for the UAVs and
  for the UGVs apart;
* reach: a cell gets no effort before a vehicle of the kind could be there, flying (UAVs) or
  driving at top speed on a straight line (UGVs) from its start;
* a path ``i`` counts ``z_i <= min(1, sum over its slots of x^a (where visible from the air)
  + x^g)``: a target spread evenly over a cell is found in a slot with the probability of the
  share swept, and the union of the slots is at most the sum;
* objective: the mean of ``z_i``.

Every real search gives feasible ``x`` (the swept areas), so the LP's value bounds its
expected detections, up to the evenness within cells and the sampling of ``N`` paths (the LP
picks cells on the very samples it is scored on, which only raises the bound).  Joint
identification and the UAVs' need to fly continuous paths are relaxed away.

The figures print as one line per scenario and UGV radius; ``--json`` also writes them.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np


def space_time_bound(scenario, curves, terrain, *, n: int = 3000, cell_m: float = 200.0,
                     slot_s: float = 120.0, rng=None) -> dict:
    """The LP bound for ``scenario``'s team (see the module docstring); a record with
    ``success``, ``message``, ``bound`` (share of the paths), ``uav_only`` and ``ugv_only``
    (the same LP for one kind of vehicle), sizes and timings."""
    from scipy.optimize import linprog
    from scipy.sparse import coo_matrix

    from wisar_coordinator.planning.evaluate import make_eval_set

    t0, t1 = float(scenario.start_s), float(scenario.end_s)
    rng = rng if rng is not None else np.random.default_rng(
        np.random.SeedSequence(int(scenario.seed), spawn_key=(0x424F554E,)))  # 'BOUN'
    clock = time.perf_counter()
    ev = make_eval_set(scenario.target.model, terrain, curves, t0, t1, n, slot_s / 4.0, rng)
    K = int(math.ceil((t1 - t0) / slot_s - 1e-9))
    # A path's cell in a slot: at the middle of the slot.
    tk = t0 + slot_s * (np.arange(K) + 0.5)
    j = np.clip(np.rint((tk - ev.times[0]) / (ev.times[1] - ev.times[0])).astype(int), 0,
                ev.times.size - 1)
    xy = ev.xy[:, j]  # (n, K, 2)
    vis = ev.visible[:, j]
    cx = np.floor(xy[..., 0] / cell_m).astype(np.int64)
    cy = np.floor(xy[..., 1] / cell_m).astype(np.int64)
    team = scenario.team
    out = {'scenario': scenario.name, 'n': n, 'cell_m': cell_m, 'slot_s': slot_s,
           'ugv_radius_m': max((v.radius_m for v in team.ugvs), default=None)}

    def solve(kinds):
        # Variables: one per (kind, cell, slot) any path visits, then z.
        cols = []
        for kind in kinds:
            vs = team.uavs if kind == 'uav' else team.ugvs
            if not vs:
                continue
            rate = sum(2.0 * v.radius_m * v.speed_mps for v in vs) * slot_s
            # Reach: cell centre within (speed * time since t0 + half a cell diagonal).
            starts = np.array([v.start for v in vs], float)
            speed = max(v.speed_mps for v in vs)
            centre = (np.stack([cx, cy], axis=-1) + 0.5) * cell_m
            d = np.min(np.hypot(centre[..., None, 0] - starts[:, 0],
                                centre[..., None, 1] - starts[:, 1]), axis=-1)
            t_slot_end = t0 + slot_s * (np.arange(K) + 1.0)
            reach = d <= speed * (t_slot_end - t0)[None, :] + cell_m * math.sqrt(0.5)
            use = reach & (vis if kind == 'uav' else True)
            if kind == 'ugv' and terrain is not None and terrain.has_obstacles:
                use &= terrain.traversable(xy)
            cols.append((kind, rate, use))
        if not cols:
            return 0.0, 0, 0
        keys, rows_i, slot_of, var_kind = [], [], [], []
        base = 0
        var_ids = []
        for q, (kind, rate, use) in enumerate(cols):
            ii, kk = np.nonzero(use)
            key = (cx[ii, kk] * 1_000_003 + cy[ii, kk]) * (K + 1) + kk
            uniq, inv = np.unique(key, return_inverse=True)
            var_ids.append((base, uniq.size, rate, (uniq % (K + 1)).astype(int)))
            keys.append((ii, base + inv))
            base += uniq.size
        nx = base
        # Coverage rows: z_i - sum x <= 0 (one row per path).
        r_i = [np.arange(n)]
        c_i = [nx + np.arange(n)]
        v_i = [np.ones(n)]
        for ii, col in keys:
            r_i.append(ii)
            c_i.append(col)
            v_i.append(-np.ones(ii.size))
        # Budget rows: sum_c x_{c,k} area <= rate, per kind and slot.
        brow = []
        r0 = n
        for q, (start, size, rate, slot) in enumerate(var_ids):
            r_i.append(r0 + q * K + slot)
            c_i.append(start + np.arange(size))
            v_i.append(np.full(size, cell_m * cell_m / rate))
            brow.append(np.ones(K))
        A = coo_matrix((np.concatenate(v_i), (np.concatenate(r_i), np.concatenate(c_i))),
                       shape=(n + K * len(var_ids), nx + n)).tocsr()
        b = np.concatenate([np.zeros(n)] + brow)
        c = np.concatenate([np.zeros(nx), -np.ones(n) / n])
        res = linprog(c, A_ub=A, b_ub=b, bounds=(0.0, 1.0), method='highs')
        if not res.success:
            raise RuntimeError(f'linprog: {res.message}')
        return float(-res.fun), nx, A.nnz

    bound, nvar, nnz = solve(('uav', 'ugv'))
    out['bound'] = bound
    out['uav_only'] = solve(('uav',))[0]
    out['ugv_only'] = solve(('ugv',))[0]
    out.update(variables=nvar, nonzeros=nnz, seconds=round(time.perf_counter() - clock, 2),
               success=True, message='ok')
    return out


def main(argv=None):
    from wisar_coordinator.isoprob import curves_for_scenario
    from wisar_msgs_py.scenario import load_scenario
    from wisar_msgs_py.terrain import terrain_from_spec

    ap = argparse.ArgumentParser()
    ap.add_argument('scenarios', nargs='*', default=['table1', 'table3'])
    ap.add_argument('--ugv-radius', type=float, nargs='*', default=None,
                    help='UGV radii to bound (default: the scenario\'s sweep, else its own)')
    ap.add_argument('--n', type=int, default=3000)
    ap.add_argument('--cell-m', type=float, default=200.0)
    ap.add_argument('--slot-s', type=float, default=120.0)
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    rows = []
    for name in args.scenarios:
        sc = load_scenario(name)
        ter = terrain_from_spec(sc.terrain, sc.seed, centre_xy=sc.lkp)
        cv = curves_for_scenario(sc, terrain=ter)
        radii = args.ugv_radius or list(sc.sweep_ugv_radius_m or [None])
        for r in radii:
            s2 = sc if r is None else sc.with_ugv_radius(r)
            rec = space_time_bound(s2, cv, ter, n=args.n, cell_m=args.cell_m,
                                   slot_s=args.slot_s)
            rows.append(rec)
            print(f"{name:9s} r_ugv {rec['ugv_radius_m']!s:>5}  bound {rec['bound']:.3f}  "
                  f"UAVs alone {rec['uav_only']:.3f}  UGVs alone {rec['ugv_only']:.3f}  "
                  f"({rec['variables']} cells x slots, {rec['seconds']} s)", flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(rows, f, indent=1)


if __name__ == '__main__':
    main()
