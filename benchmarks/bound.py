"""A space-time upper bound on what any search by a scenario's team can find.

Usage: .venv/bin/python benchmarks/bound.py [scenario ...] [--ugv-radius M ...] [--n N ...]
       [--test-n M] [--cell-m C ...] [--slot-s S ...] [--no-parts] [--json FILE]

Over ``N`` sampled paths of the scenario's lost-person model (a stream of their own,
independent of the planners' samples and of the targets a comparison meets), an LP
relaxation (``scipy.optimize.linprog``, HiGHS) of the most that *any* search by the team could
detect:

* space-time cells: squares of ``cell_m`` by slots of ``slot_s``; a path is in the cell that
  holds it at the middle of the slot.  ``x^a_{c,k}``, ``x^g_{c,k}`` in [0, 1] are the shares of
  cell ``c`` the UAVs and the UGVs sweep during slot ``k``;
* the team's sweep rate: ``sum_c x_{c,k} area_c <= sum_v 2 r_v (s_v + u) slot_s`` for the
  UAVs and the UGVs apart, ``u`` the fastest walker's speed (what a footprint sweeps in the
  frame of a target walking against it; ``--no-relative`` drops ``u``);
* reach: a cell gets no effort of a kind before a vehicle of that kind could be there (top
  speed on a straight line from its start, to the cell's nearest corner);
  UAV effort counts only where the path is visible from the air, UGV effort only where the
  ground is traversable;
* a path ``i`` counts ``z_i <= min(1, sum over its slots of x^a + x^g)``: a target spread
  evenly over its cell is found in a slot with the probability of the share swept, and the
  union over slots is at most the sum;
* objective: the mean of ``z_i``.

Every search gives feasible ``x`` (the shares it sweeps), so the LP's value over the *true*
distribution bounds the search's expected detections, up to the evenness within cells (a
search can favour the denser part of a cell: the value rises as cells shrink and levels off
once the density is smooth at the cell's scale).  The LP picks its cells on the paths it is
scored on, so on ``N`` paths its value is biased *upwards* (it fits the paths' chance
bunching); the same effort scored on ``--test-n`` independent paths is biased downwards.
The two close in on the true value as ``N`` grows: both are printed (``bound`` and
``holdout``), and the bound is only as trustworthy as their gap is small.  Joint
identification and the vehicles' need to fly continuous paths are relaxed away (so it is
loose where the team is strong: near 1 for three UAVs).

Status: the value of that relaxation, estimated from both sides (``bound`` above, ``holdout``
below); docs/results.md gives its convergence in cells, slots and ``N``: for ``table1`` at
5 m the two meet at 0.57 with 400 m cells and 50,000 paths, and the midpoints agree within
0.002 for 200 m cells and for 120 s slots, so the evenness within cells costs little there.
It bounds a real search only under that evenness (and with a path counted in the cell it
is in at the middle of a slot): assumed, not proven.

The figures print as one line per scenario, UGV radius, slot, cell and ``N`` (several
values of each make the convergence study); ``--json`` also writes them, after every line.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

#: spawn key of the bound's own stream of paths ('BOUN'); the holdout paths use key + 1.
BOUND_STREAM = 0x424F554E


def bound_paths(scenario, curves, terrain, n: int, slot_s: float, rng):
    """``n`` model paths at the middle of every slot of ``slot_s`` from ``start_s`` to
    ``end_s``: ``(xy (n, K, 2), visible (n, K) bool, traversable (n, K) bool)``."""
    from wisar_coordinator.motion import simulate_paths

    t0, t1 = float(scenario.start_s), float(scenario.end_s)
    K = int(math.ceil((t1 - t0) / slot_s - 1e-9))
    tk = np.minimum(t0 + slot_s * (np.arange(K) + 0.5), t1)
    c0 = float(curves.times_s[0])
    xy = simulate_paths(scenario.target.model, terrain, int(n), tk - c0, rng,
                        start_xy=tuple(curves.lkp), lkp=tuple(curves.lkp))
    if terrain is None:
        vis = np.ones(xy.shape[:2], bool)
        trav = vis.copy()
    else:
        vis = np.asarray(terrain.visible_from_air(xy), bool)
        trav = np.asarray(terrain.traversable(xy), bool) if terrain.has_obstacles else \
            np.ones(xy.shape[:2], bool)
    return xy, vis, trav


class SpaceTimeLP:
    """The LP of the module docstring for one team, cell and slot, built on paths
    ``(xy, visible, traversable)`` from :func:`bound_paths`.  :meth:`solve` returns its value
    and keeps the effort ``x``; :meth:`score` evaluates that effort on other paths."""

    def __init__(self, scenario, cell_m: float, slot_s: float, *, relative: bool = True,
                 kinds=('uav', 'ugv')):
        self.sc = scenario
        self.cell = float(cell_m)
        self.slot = float(slot_s)
        self.relative = bool(relative)
        self.kinds = tuple(kinds)
        t0, t1 = float(scenario.start_s), float(scenario.end_s)
        self.t0 = t0
        self.K = int(math.ceil((t1 - t0) / self.slot - 1e-9))
        self.keys = {}  # kind -> sorted cell-slot keys of the variables
        self.x = {}     # kind -> effort share per key

    def _vehicles(self, kind):
        team = self.sc.team
        return list(team.uavs if kind == 'uav' else team.ugvs)

    def rate_m2(self, kind) -> float:
        """Area the vehicles of ``kind`` sweep in one slot."""
        u = float(self.sc.target.model.speed_max_mps) if self.relative else 0.0
        return sum(2.0 * v.radius_m * (v.speed_mps + u) for v in self._vehicles(kind)) \
            * self.slot

    def _cells(self, xy):
        c = np.floor(xy / self.cell).astype(np.int64)
        return c[..., 0], c[..., 1]

    def _key(self, cx, cy, k):
        return ((cx + 2 ** 20) * 2 ** 21 + (cy + 2 ** 20)) * (self.K + 1) + k

    def _usable(self, kind, xy, vis, trav):
        """Where effort of ``kind`` can count: reach, visibility, traversability."""
        vs = self._vehicles(kind)
        starts = np.array([v.start for v in vs], float)
        speed = max(v.speed_mps for v in vs)
        cx, cy = self._cells(xy)
        # Distance from the nearest start to the nearest point of the cell.
        lo_x, lo_y = cx * self.cell, cy * self.cell
        dx = np.maximum(np.maximum(lo_x[..., None] - starts[:, 0],
                                   starts[:, 0] - (lo_x[..., None] + self.cell)), 0.0)
        dy = np.maximum(np.maximum(lo_y[..., None] - starts[:, 1],
                                   starts[:, 1] - (lo_y[..., None] + self.cell)), 0.0)
        d = np.min(np.hypot(dx, dy), axis=-1)
        t_slot_end = self.slot * (np.arange(self.K) + 1.0)
        use = d <= speed * t_slot_end[None, :]
        return use & (vis if kind == 'uav' else trav)

    def solve(self, xy, vis, trav) -> float:
        from scipy.optimize import linprog
        from scipy.sparse import coo_matrix

        n = xy.shape[0]
        cx, cy = self._cells(xy)
        kk = np.broadcast_to(np.arange(self.K), cx.shape)
        blocks, nx = [], 0
        for kind in self.kinds:
            if not self._vehicles(kind):
                continue
            use = self._usable(kind, xy, vis, trav)
            ii, jj = np.nonzero(use)
            key = self._key(cx[ii, jj], cy[ii, jj], kk[ii, jj])
            uniq, inv = np.unique(key, return_inverse=True)
            blocks.append((kind, uniq, ii, nx + inv))
            nx += uniq.size
        if not blocks:
            return 0.0
        r_i, c_i, v_i = [np.arange(n)], [nx + np.arange(n)], [np.ones(n)]
        for _, _, ii, col in blocks:  # z_i - sum x <= 0
            r_i.append(ii)
            c_i.append(col)
            v_i.append(-np.ones(ii.size))
        row = n
        off = 0
        for kind, uniq, _, _ in blocks:  # sum_c x area / rate <= 1 per slot
            slot = (uniq % (self.K + 1)).astype(np.int64)
            r_i.append(row + slot)
            c_i.append(off + np.arange(uniq.size))
            v_i.append(np.full(uniq.size, self.cell ** 2 / self.rate_m2(kind)))
            row += self.K
            off += uniq.size
        A = coo_matrix((np.concatenate(v_i), (np.concatenate(r_i), np.concatenate(c_i))),
                       shape=(row, nx + n)).tocsr()
        b = np.concatenate([np.zeros(n), np.ones(row - n)])
        c = np.concatenate([np.zeros(nx), -np.ones(n) / n])
        res = linprog(c, A_ub=A, b_ub=b, bounds=(0.0, 1.0), method='highs-ipm')
        if res.status != 0:
            raise RuntimeError(f'linprog: {res.message}')
        off = 0
        for kind, uniq, _, _ in blocks:
            self.keys[kind] = uniq
            self.x[kind] = res.x[off:off + uniq.size]
            off += uniq.size
        self.nvar, self.nnz = nx, A.nnz
        return float(-res.fun)

    def score(self, xy, vis, trav) -> float:
        """Mean ``min(1, sum x)`` of the solved effort over other paths."""
        cx, cy = self._cells(xy)
        kk = np.broadcast_to(np.arange(self.K), cx.shape)
        tot = np.zeros(xy.shape[0])
        for kind, uniq in self.keys.items():
            use = self._usable(kind, xy, vis, trav)
            key = self._key(cx, cy, kk)
            j = np.clip(np.searchsorted(uniq, key), 0, uniq.size - 1)
            hit = use & (uniq[j] == key)
            tot += np.sum(np.where(hit, self.x[kind][j], 0.0), axis=1)
        return float(np.mean(np.minimum(tot, 1.0)))

    def effort_by_slot(self):
        """Swept area (m^2) per kind and slot, ``{kind: (K,)}``: where in time the LP spends."""
        out = {}
        for kind, uniq in self.keys.items():
            slot = (uniq % (self.K + 1)).astype(np.int64)
            out[kind] = np.bincount(slot, weights=self.x[kind] * self.cell ** 2,
                                    minlength=self.K)
        return out


def space_time_bound(scenario, curves, terrain, *, n: int = 20000, test_n: int = 20000,
                     cell_m: float = 200.0, slot_s: float = 120.0, relative: bool = True,
                     seed=None, parts: bool = True) -> dict:
    """The LP bound for ``scenario``'s team (see the module docstring): a record with
    ``success``, ``message``, ``bound`` (the LP's value on its ``n`` paths), ``holdout``
    (its effort scored on ``test_n`` independent paths), ``uav_only`` and ``ugv_only`` (the
    LP for one kind of vehicle, on the same paths), sizes and timings."""
    seed = int(scenario.seed if seed is None else seed)
    clock = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOUND_STREAM,)))
    train = bound_paths(scenario, curves, terrain, n, slot_s, rng)
    test = None
    if test_n:
        rng_t = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOUND_STREAM + 1,)))
        test = bound_paths(scenario, curves, terrain, test_n, slot_s, rng_t)
    t_paths = time.perf_counter() - clock
    out = {'scenario': scenario.name, 'n': int(n), 'test_n': int(test_n), 'cell_m': cell_m,
           'slot_s': slot_s, 'relative': relative,
           'ugv_radius_m': max((v.radius_m for v in scenario.team.ugvs), default=None)}
    lp = SpaceTimeLP(scenario, cell_m, slot_s, relative=relative)
    out['bound'] = lp.solve(*train)
    out['holdout'] = lp.score(*test) if test is not None else None
    out['variables'], out['nonzeros'] = lp.nvar, lp.nnz
    eff = lp.effort_by_slot()
    out['effort_share_by_slot'] = {k: (v / max(lp.rate_m2(k), 1e-12)).round(3).tolist()
                                   for k, v in eff.items()}
    if parts:
        for kind in ('uav', 'ugv'):
            one = SpaceTimeLP(scenario, cell_m, slot_s, relative=relative, kinds=(kind,))
            out[f'{kind}_only'] = one.solve(*train)
    out.update(paths_s=round(t_paths, 2), seconds=round(time.perf_counter() - clock, 2),
               success=True, message='ok')
    return out


def main(argv=None):
    from wisar_sim.tasks import mission_context

    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('scenarios', nargs='*', default=['table1', 'table3'])
    ap.add_argument('--ugv-radius', type=float, nargs='*', default=None,
                    help="UGV radii to bound (default: the scenario's sweep, else its own)")
    ap.add_argument('--n', type=int, nargs='+', default=[20000],
                    help='paths the LP is solved on')
    ap.add_argument('--test-n', type=int, default=20000, help='independent paths it is scored on')
    ap.add_argument('--cell-m', type=float, nargs='+', default=[200.0])
    ap.add_argument('--slot-s', type=float, nargs='+', default=[120.0])
    ap.add_argument('--no-relative', action='store_true',
                    help="sweep rate 2 r s (without the walker's speed)")
    ap.add_argument('--no-parts', action='store_true', help='skip the UAV-only and UGV-only LPs')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    if min(args.n) < 1 or args.test_n < 0:
        ap.error(f'--n: must be positive and --test-n not negative, got {args.n}, '
                 f'{args.test_n}')
    if min(args.cell_m) <= 0 or min(args.slot_s) <= 0:
        ap.error('--cell-m and --slot-s: must be positive')
    rows = []
    for name in args.scenarios:
        base = mission_context(name, None)
        radii = args.ugv_radius or list(base.scenario.sweep_ugv_radius_m or [None])
        for r in radii:
            ctx = mission_context(name, r)
            for slot in args.slot_s:
                for cell in args.cell_m:
                    for n in args.n:
                        rec = space_time_bound(ctx.scenario, ctx.curves, ctx.terrain, n=n,
                                               test_n=args.test_n, cell_m=cell, slot_s=slot,
                                               relative=not args.no_relative,
                                               parts=not args.no_parts)
                        rows.append(rec)
                        ho = 'n/a' if rec['holdout'] is None else f"{rec['holdout']:.3f}"
                        parts = ('' if args.no_parts else
                                 f"  UAVs alone {rec['uav_only']:.3f}  UGVs alone "
                                 f"{rec['ugv_only']:.3f}")
                        print(f"{name:11s} r_ugv {rec['ugv_radius_m']!s:>5}  slot {slot:4g} s  "
                              f"cell {cell:5g} m  n {n:6d}  bound {rec['bound']:.3f}  holdout "
                              f"{ho}{parts}  ({rec['variables']} cells x slots, "
                              f"{rec['seconds']} s)", flush=True)
                        if args.json:
                            with open(args.json, 'w') as f:
                                json.dump(rows, f, indent=1)


if __name__ == '__main__':
    main()
