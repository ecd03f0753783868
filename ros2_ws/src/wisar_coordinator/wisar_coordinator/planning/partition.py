"""Multi-UAV partition of the percentile range (paper Section 4.1.1).

The UAVs split 0-100 % into consecutive ranges, one each, so as to maximise the probability
of detection.  Candidates are scored on samples of the motion model (an
:class:`~.evaluate.EvalSet`), not on the true target: a candidate's score is the fraction of
samples that its UAV sweeps, or the team's UGVs (``already_detected``), would detect before
``t_end``.  UAVs may differ in speed, detection radius and start point: a slower UAV covers
fewer curves with equal effort, and one far from a range loses time reaching it.

Method (the paper does not give one):

1. Breakpoints on a grid of ``grid_pct``.  For every UAV class (speed, radius, start) and
   every grid start ``a`` a batch of sweeps with spread-out ``C`` is run to ``t_end``; the
   effort coordinate each reaches at ``t_end`` grows with ``C``, so for every range
   ``[a, b]`` the ``C`` that ends exactly on ``b`` at ``t_end`` is interpolated (in log C).
2. Every grid range is swept once with its ``C`` (all of them in one lane batch) and checked
   against the samples in bulk (:func:`~wisar_coordinator.coverage.first_contacts`).
3. Every partition of the grid is scored by the union of its sweeps' detections; the best
   is kept.  Which UAV sweeps which range of a partition is, by default
   (``assignment='bottleneck'``), the paper's rule (Sections 4.1.1 and 4.3): the linear
   bottleneck assignment of the times the UAVs need to reach the first curve of each range
   (:func:`~.assignment.bottleneck_assignment`, least total among the bottleneck-optimal
   ones, the team's order on ties).  ``assignment='detections'`` instead scores every
   distinct assignment of UAV classes to the ranges and keeps the one that detects most
   samples.  Beyond ``max_combinations`` a coordinate descent over the breakpoints replaces
   the enumeration.
4. The best partition is refined on a local lattice of ``refine_pct`` steps around each
   breakpoint (steps 1-3 again for the new ranges); beyond ``max_combinations`` lattice
   points (many UAVs), one breakpoint at a time.
5. Sample scores are noisy and the optimum is flat (with sparse coverage the detection
   probability is nearly linear in the effort, wherever it goes).  Among the candidates whose
   score is within ``tie_se`` paired standard errors of the best (the standard error of the
   difference of two partitions' detection fractions on the same samples), the one whose
   UAVs spend the most equal effort per curve (least spread of ``log C``) is chosen: the
   paper's equal-effort principle, extended across the team, breaks the statistical ties.

With ``assignment='detections'``, within a class of identical UAVs the ranges go to the
UAVs by the bottleneck assignment of their transit times (:mod:`.assignment`), so that equal
costs keep the team's order.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from wisar_msgs_py.types import Trajectory

from .assignment import BOTTLENECK_BATCH_MAX, bottleneck_assignment, bottleneck_columns
from .uav_range import (EffortMap, LaneSpec, estimate_C, simulate_lanes, skip_bands,
                        strictly_timed, transit)


@dataclass
class PartitionOptions:
    """``grid_pct``: breakpoint grid; ``refine_pct``/``refine_steps``: local refinement
    lattice (``refine_pct = 0`` turns it off); ``dtheta_rad``: angular step of the candidate
    sweeps (coarser than the final plans'); ``c_lanes``: sweeps per start used to find ``C``;
    ``max_combinations``: enumeration bound; ``tie_se``: paired standard errors within which
    candidates count as tied; ``assignment``: ``'bottleneck'`` (the paper's rule: each
    partition's ranges go to the UAVs by the bottleneck assignment of the times to reach
    them) or ``'detections'`` (every assignment of UAV classes to ranges scored on the
    samples)."""

    grid_pct: float = 5.0
    refine_pct: float = 1.0
    refine_steps: int = 4
    dtheta_rad: float = 2.0 * math.pi / 45
    c_lanes: int = 8
    max_combinations: int = 50_000
    tie_se: float = 1.0
    assignment: str = 'bottleneck'

    def validate(self):
        if self.assignment not in ASSIGNMENTS:
            raise ValueError(f"PartitionOptions.assignment: must be one of "
                             f"{', '.join(ASSIGNMENTS)}, got {self.assignment!r}")


#: Rules for giving the ranges of a partition to the UAVs (:class:`PartitionOptions`).
ASSIGNMENTS = ('bottleneck', 'detections')


@dataclass
class UavClass:
    speed_mps: float
    radius_m: float
    start: tuple


@dataclass
class PartitionResult:
    """``ranges``: UAV name -> ``(start_pct, end_pct)``; ``pod``: the team's sample detection
    fraction with that partition; ``pod_without_uavs``: with the UGVs alone; ``evaluated``:
    partitions scored; ``best``: the top candidates ``(pod, ((class, a, b), ...))``; ``C``:
    UAV name -> the ``C`` its candidate sweep used (a first guess for the final plan)."""

    success: bool
    message: str
    ranges: dict = field(default_factory=dict)
    pod: float = float('nan')
    pod_without_uavs: float = float('nan')
    evaluated: int = 0
    best: list = field(default_factory=list)
    C: dict = field(default_factory=dict)


class _Sweeps:
    """Candidate sweeps ``[a, b]`` per UAV class, computed on demand in lane batches."""

    def __init__(self, curves, classes, t0, t_end, evalset, skip_pct, skip_half_m, vt_max,
                 opts: PartitionOptions, constraint=True, max_normal_fraction=0.95):
        self.curves, self.classes, self.t0, self.t_end = curves, classes, t0, t_end
        self.ev, self.skip, self.half, self.vt = evalset, tuple(skip_pct), skip_half_m, vt_max
        self.o = opts
        self.constraint, self.mnf = constraint, max_normal_fraction
        self.t_mid = 0.5 * (t0 + t_end)
        self.transit: dict = {}  # (c, a) -> (t_r, xy_r, th_r)
        self.Cfor: dict = {}  # (c, a, b) -> C or None
        self.det: dict = {}  # (c, a, b) -> bool (N,)
        self.traj: dict = {}
        self.bands: dict = {}  # (a, b) -> skipped bands

    def _transit(self, c, a):
        key = (c, a)
        if key not in self.transit:
            k = self.classes[c]
            dt, th, xy = transit(self.curves, k.start, self.t0, a, k.speed_mps)
            if dt < 1e-6:
                xy, dt = k.start, 0.0
            self.transit[key] = (self.t0 + dt, xy, th)
        return self.transit[key]

    def _bands(self, c, a, b):
        key = (a, b)  # the bands do not depend on the UAV
        if key not in self.bands:
            self.bands[key] = skip_bands(self.curves, self.skip, self.half, self.t_mid, a, b)
        return self.bands[key]

    def ensure(self, needed):
        """Compute the sweeps of ``needed`` = iterable of (class, a, b)."""
        needed = [k for k in dict.fromkeys(needed) if k not in self.det]
        if not needed:
            return
        self._find_C([k for k in needed if k not in self.Cfor])
        self._sweep(needed)

    def _find_C(self, keys):
        starts = sorted({(c, a) for c, a, _ in keys})
        items = []
        for c, a in starts:
            k = self.classes[c]
            t_r, xy_r, th_r = self._transit(c, a)
            if t_r >= self.t_end:
                continue
            bands = self._bands(c, a, 100.0)
            em = EffortMap([bands])
            e_a = float(em.e_of(np.array([a]))[0])
            e_100 = float(em.e_of(np.array([100.0]))[0])
            widths = [b - a for cc, aa, b in keys if (cc, aa) == (c, a)]
            lo = estimate_C(self.curves, min(widths), a, a + min(widths), t_r, self.t_end,
                            k.speed_mps, k.radius_m, self.vt) * 0.3
            hi = estimate_C(self.curves, max(widths), a, a + max(widths), t_r, self.t_end,
                            k.speed_mps, k.radius_m, self.vt) * 3.0
            for C in np.geomspace(lo, max(hi, lo * 1.5), self.o.c_lanes):
                items.append((c, a, float(C), t_r, xy_r, th_r, bands, e_a, e_100))
        if items:
            res = self._run(items, [it[8] for it in items], self.t_end, record=False)
            E = res['e_at_limit']
        by_start: dict = {}
        for m, it in enumerate(items):
            by_start.setdefault((it[0], it[1]), []).append(m)
        for c, a, b in keys:
            rows = by_start.get((c, a), [])
            if not rows:
                self.Cfor[(c, a, b)] = None
                continue
            em = EffortMap([items[rows[0]][6]])
            e_b = float(em.e_of(np.array([b]))[0])
            e_a = items[rows[0]][7]
            Cs = np.array([items[m][2] for m in rows])
            Es = np.maximum.accumulate(E[rows])
            if e_b > Es[-1] + 1e-9:
                self.Cfor[(c, a, b)] = None  # cannot get that far by t_end
            elif e_b <= Es[0]:
                self.Cfor[(c, a, b)] = float(Cs[0] * (e_b - e_a) / max(Es[0] - e_a, 1e-9))
            else:
                # The effort swept by t_end grows about in proportion to C: interpolate
                # log C in log(effort).
                j = int(np.searchsorted(Es, e_b))
                e0, e1 = max(Es[j - 1] - e_a, 1e-12), max(Es[j] - e_a, 1e-12)
                w = (math.log(max(e_b - e_a, 1e-12)) - math.log(e0)) / max(
                    math.log(e1) - math.log(e0), 1e-12)
                w = min(max(w, 0.0), 1.0)
                self.Cfor[(c, a, b)] = float(np.exp((1 - w) * np.log(Cs[j - 1])
                                                    + w * np.log(Cs[j])))

    def _run(self, items, e_end, t_limit, record):
        n = len(items)
        lanes = LaneSpec(
            x=np.array([it[4][0] for it in items]), y=np.array([it[4][1] for it in items]),
            t=np.array([it[3] for it in items]), theta=np.array([it[5] for it in items]),
            e=np.array([it[7] for it in items]), e_end=np.asarray(e_end, float),
            C=np.array([it[2] for it in items]),
            speed=np.array([self.classes[it[0]].speed_mps for it in items]),
            radius=np.array([self.classes[it[0]].radius_m for it in items]),
            vt_max=np.full(n, self.vt), emap=EffortMap([it[6] for it in items]))
        return simulate_lanes(self.curves, lanes, dtheta=self.o.dtheta_rad, t_limit=t_limit,
                              constraint=self.constraint, max_normal_fraction=self.mnf,
                              record=record)

    def _sweep(self, keys):
        items, where = [], []
        for c, a, b in keys:
            C = self.Cfor.get((c, a, b))
            if C is None or not np.isfinite(C) or C <= 0:
                self.det[(c, a, b)] = None
                continue
            t_r, xy_r, th_r = self._transit(c, a)
            bands = self._bands(c, a, b)
            em = EffortMap([bands])
            e_a, e_b = (float(v) for v in em.e_of(np.array([a, b])))
            items.append((c, a, C, t_r, xy_r, th_r, bands, e_a, e_b))
            where.append((c, a, b))
        if not items:
            return
        res = self._run(items, [it[8] for it in items], self.t_end, record=True)
        trajs, radii = [], []
        for m, key in enumerate(where):
            c = key[0]
            path = res['path'][m]
            parts = []
            t_r = items[m][3]
            if t_r > self.t0 + 1e-9:
                parts.append(Trajectory([self.t0], [self.classes[c].start]))
            path = strictly_timed(path)
            parts.append(Trajectory(path[:, 0], path[:, 1:3]))
            tr = Trajectory.concatenate(parts)
            trajs.append(tr)
            radii.append(self.classes[c].radius_m)
            self.traj[key] = tr
        k = self.ev.detections(trajs, radii, np.ones(len(trajs), bool))
        for m, key in enumerate(where):
            self.det[key] = k[:, m] >= 0


def optimise_partition(curves, uavs, t_start_s: float, t_end_s: float, evalset, *,
                       already_detected=None, skip_curves_pct=(), skip_halfwidth_m=30.0,
                       target_speed_max_mps=0.0, options: PartitionOptions | None = None,
                       constraint=True) -> PartitionResult:
    """Best split of 0-100 % among ``uavs`` (list of ``(name, speed_mps, radius_m, start_xy)``)
    for a search from ``t_start_s`` to ``t_end_s`` (see the module docstring)."""
    o = options or PartitionOptions()
    o.validate()
    uavs = list(uavs)
    M = len(uavs)
    if M == 0:
        return PartitionResult(True, 'no UAVs')
    if M == 1:
        return PartitionResult(True, 'one UAV searches the whole range',
                               {uavs[0][0]: (0.0, 100.0)})
    base = (np.zeros(evalset.n, bool) if already_detected is None
            else np.asarray(already_detected, bool))
    # Classes of interchangeable UAVs.
    classes, label = [], []
    for name, v, r, start in uavs:
        key = UavClass(float(v), float(r), (float(start[0]), float(start[1])))
        if key not in classes:
            classes.append(key)
        label.append(classes.index(key))
    sw = _Sweeps(curves, classes, float(t_start_s), float(t_end_s), evalset, skip_curves_pct,
                 skip_halfwidth_m, target_speed_max_mps, o, constraint)
    by_detections = o.assignment == 'detections'
    seqs = sorted(set(itertools.permutations(label))) if by_detections else [None]
    owners: dict = {}  # bps -> UAV index of each range (bottleneck rule)

    def transit_to(starts):
        """Each UAV's time (s, from ``t_start_s``) to each range start: (UAVs, starts)."""
        return np.array([[sw._transit(label[i], a)[0] - t_start_s for a in starts]
                         for i in range(M)])

    def transit_costs(bps):
        return transit_to(bps[:M])

    def owner_of(ranges):
        """The UAV of each range, from ``(UAV, range)`` pairs (UAV 0 for a range with none)."""
        owner = [0] * M
        for i, m in ranges:
            owner[m] = int(i)
        return tuple(owner)

    def bottleneck_seq(bps):
        """The class of the UAV that the bottleneck assignment of transit times gives each
        range of ``bps``."""
        if bps not in owners:
            owners[bps] = owner_of(bottleneck_assignment(transit_costs(bps)).mapping().items())
        return tuple(label[i] for i in owners[bps])

    def assign_batch(bp_lists):
        """:func:`bottleneck_seq`'s assignments of many splits at once, solved together
        (:func:`.assignment.bottleneck_columns`) for up to ten UAVs of more than one class."""
        todo = [b for b in dict.fromkeys(bp_lists) if b not in owners]
        # The batch's fixed cost grows like 2^M (its subsets of ranges); a few splits are
        # cheaper one at a time (bottleneck_seq): about 2^(M-3) break even.
        if len(todo) < max(2, 2 ** (M - 3)) or M > BOTTLENECK_BATCH_MAX or len(classes) == 1:
            return
        # transit_costs of every split at once: each UAV's time to each range start
        # (the same values), gathered for the splits' starts.
        starts = sorted({b[m] for b in todo for m in range(M)})
        at = {a: k for k, a in enumerate(starts)}
        V = transit_to(starts)
        idx = np.array([[at[b[m]] for m in range(M)] for b in todo])  # (splits, ranges)
        cols = bottleneck_columns(V[:, idx].transpose(1, 0, 2))
        for b, col in zip(todo, cols):
            owners[b] = owner_of(enumerate(col) if col[0] >= 0 else ())

    def score(bps, seq):
        union = base.copy()
        for m in range(M):
            d = sw.det.get((seq[m], bps[m], bps[m + 1]))
            if d is None:
                return -1.0
            union |= d
        return float(union.mean())

    def evaluate(bp_lists, seq_list):
        if None in seq_list:
            assign_batch(bp_lists)
        pairs = [(bps, seq if seq is not None else bottleneck_seq(bps))
                 for bps in bp_lists for seq in seq_list]
        sw.ensure([(seq[m], bps[m], bps[m + 1]) for bps, seq in pairs for m in range(M)])
        return [(score(bps, seq), bps, seq) for bps, seq in pairs]

    g = float(o.grid_pct)
    grid = [round(x, 6) for x in np.arange(g, 100.0 - 1e-9, g)]
    n_comb = math.comb(len(grid), M - 1) * len(seqs)
    evaluated = []
    if n_comb <= o.max_combinations:
        bps_all = [(0.0,) + c + (100.0,) for c in itertools.combinations(grid, M - 1)]
        evaluated += evaluate(bps_all, seqs)
    else:
        # Coordinate descent from the equal split, one breakpoint at a time.
        cur = [0.0] + [grid[int(round((m + 1) * len(grid) / M)) - 1] for m in range(M - 1)] \
            + [100.0]
        seq = seqs[0]
        for _ in range(3):
            changed = False
            for m in range(1, M):
                opts = [tuple(cur[:m] + [x] + cur[m + 1:]) for x in grid
                        if cur[m - 1] < x < cur[m + 1]]
                res = evaluate(opts, [seq])
                evaluated += res
                best = max(res, key=lambda r: r[0])
                if best[1][m] != cur[m]:
                    cur[m] = best[1][m]
                    changed = True
            if not changed:
                break
    best = max(evaluated, key=lambda r: r[0])
    if best[0] < 0:
        return PartitionResult(False, 'no partition lets every UAV finish its range in time',
                               evaluated=len(evaluated))
    # Local refinement.
    if o.refine_pct > 0 and o.refine_steps > 0:
        bps, seq = best[1], (best[2] if by_detections else None)
        cand = []
        for m in range(1, M):
            lo_lim, hi_lim = bps[m - 1], bps[m + 1]
            cand.append(sorted({round(bps[m] + k * o.refine_pct, 6)
                                for k in range(-o.refine_steps, o.refine_steps + 1)
                                if lo_lim < bps[m] + k * o.refine_pct < hi_lim}))
        if math.prod(len(c) for c in cand) <= o.max_combinations:
            lattice = [(0.0,) + c + (100.0,) for c in itertools.product(*cand)
                       if all(x < y for x, y in zip(c[:-1], c[1:]))]
            evaluated += evaluate(lattice, [seq])
        else:
            # Too many lattice points to enumerate (many UAVs: 9 steps on each of M - 1
            # breakpoints): refine one breakpoint at a time on its lattice instead.
            cur = list(bps)
            for m in range(1, M):
                opts = [tuple(cur[:m] + [x] + cur[m + 1:]) for x in cand[m - 1]
                        if cur[m - 1] < x < cur[m + 1]]
                res = evaluate(opts, [seq])
                evaluated += res
                cur[m] = max(res, key=lambda r: r[0])[1][m]
        best = max(evaluated, key=lambda r: r[0])
    # Statistical ties with the best, broken by the most equal effort across the UAVs.
    def union(bps, seq):
        u = base.copy()
        for m in range(M):
            u |= sw.det[(seq[m], bps[m], bps[m + 1])]
        return u

    if o.tie_se > 0:
        ub = union(best[1], best[2])
        ties = []
        for r in evaluated:
            if r[0] < 0:
                continue
            u = union(r[1], r[2])
            disc = np.count_nonzero(u != ub)
            se = math.sqrt(disc) / evalset.n
            if best[0] - r[0] <= o.tie_se * se + 1e-12:
                logc = [math.log(sw.Cfor[(r[2][m], r[1][m], r[1][m + 1])]) for m in range(M)]
                ties.append((max(logc) - min(logc), -r[0], r))
        if ties:
            best = min(ties, key=lambda x: (x[0], x[1]))[2]
    pod, bps, seq = best
    ranges, c_of = {}, {}
    if not by_detections:
        # The bottleneck assignment the partition was scored with.
        for m, i in enumerate(owners[bps]):
            ranges[uavs[i][0]] = (float(bps[m]), float(bps[m + 1]))
            c_of[uavs[i][0]] = sw.Cfor.get((label[i], bps[m], bps[m + 1]))
    # Give each segment to a UAV of its class (bottleneck of transit times within the class).
    for c in (set(seq) if by_detections else ()):
        segs = [m for m in range(M) if seq[m] == c]
        members = [i for i in range(M) if label[i] == c]
        cost = np.array([[sw._transit(c, bps[m])[0] - t_start_s for m in segs]
                         for _ in members])
        asg = bottleneck_assignment(cost).mapping()
        for ri, ci in asg.items():
            m = segs[ci]
            ranges[uavs[members[ri]][0]] = (float(bps[m]), float(bps[m + 1]))
            c_of[uavs[members[ri]][0]] = sw.Cfor.get((c, bps[m], bps[m + 1]))
    ranked = sorted(evaluated, key=lambda r: -r[0])[:10]
    top = [(r[0], tuple((int(s), r[1][m], r[1][m + 1]) for m, s in enumerate(r[2])))
           for r in ranked]
    return PartitionResult(True, 'ok', ranges, float(pod), float(base.mean()), len(evaluated),
                           top, c_of)
