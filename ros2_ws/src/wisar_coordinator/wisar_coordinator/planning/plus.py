"""``proposed_plus``: the paper's team and roles, with effort placed where it finds the most.

The paper's UAVs sweep a range of iso-probability curves with *equal* effort on every curve
(eq. 10) and its UGVs ride a few fixed curves (eqs. 15-16).  This planner keeps the roles
(UAVs search; UGVs search, intercept and confirm every find) and the same lost-person model
(the curves and the planners' model samples; never the true target), but decides where and
when each vehicle spends its effort from the target's distribution, after optimal search for
moving targets (Stone's allocation, Brown's forward-and-backward reasoning about where the
undetected mass is when the searcher arrives) in receding-horizon form:

* **Percentile coordinates.**  A target's percentile on the curves changes slowly: it is its
  walking speed more than its luck, so the lost-person distribution is nearly *still* in
  (bearing, percentile) coordinates while it spreads in the plane.  Sweeping a thin band of
  percentiles at time ``t`` costs its area at ``t``, which grows like ``t^2`` for every
  percentile alike; so the order of the bands hardly matters and the best use of a sweep is
  the bands of least area per percent: the densest, the middle of the distribution.  The
  equal-effort sweep instead spends most of its time on the far curves (their length grows
  with the percentile), where the density is low.
* **UAVs: sector serpentines.**  Each UAV covers one band ``[a, b]`` of percentiles
  completely, sector by sector: in each sector of bearing (lanes of about
  ``lane_length_m``) it flies arcs of constant percentile on the propagating curve (eq. 11
  for every step, at full speed), back and forth, each lane ``spacing`` sensor widths
  (``2 r``) out from the last along every bearing of the lane, at the time it is planned,
  and held at the percentile found there (the curve table inverted at that radius), so
  that lanes abut on the moving distribution rather than on the ground.  (A Monte Carlo
  table's percent steps are uneven, so a width in percent taken from the local slope, the
  earlier rule, put lanes 45-76 m apart for a 60 m footprint on table3's curves.)  A sector
  is swept up the band and the next one down it, so no time goes on transit.  Short lanes revisit
  their neighbourhood within tens of seconds, before the walkers drift across the gap (a
  full turn of the curve takes minutes, and a spiral of abutting turns loses a quarter of
  the targets between its turns).  The UAVs share the circle in contiguous groups of
  sectors, in proportion to their sweep rates ``2 r v``, the groups placed so that the longest
  transit to them is least (bottleneck).  ``b`` is solved so that every UAV ends its last
  sector at ``t_end``.
* **UGVs: Stone's allocation of what the UAVs leave.**  UGVs ride curves as in the paper
  (their planner, with terrain speeds and obstacle detours), but which curves is decided by
  the density of the samples the UAV plan does *not* detect: with an exponential detection
  law (a UGV's narrow swath is re-mixed by the walkers' drift between its laps) the effort
  density that maximises the detections is ``phi = max(0, ln(g / lambda))`` (Stone), ``g`` the
  undetected mass per area of a percentile band, ``lambda`` set by the UGVs' total sweep
  ``sum 2 r v T``; UGVs sit at the quantiles of that effort.
* **Two passes where the band reaches 100 %.**  For a team strong enough to sweep the whole
  distribution, the far tail (kilometres wide) costs much of the pass; for those band starts
  a narrower band solved for two passes is tried too, and the scores decide.
* **Joint choice.**  The UAV band's start ``a`` (with its solved end) is chosen among
  ``band_starts_pct`` by the team's score on the planners' model samples: a sample counts
  when a UGV detects it, or when a UAV detects it and some UGV can still reach it by
  ``t_end`` (joint identification) while it stays in the open (under trees the UAV loses
  its track).  With many strong UGVs the best band moves out and the
  UGVs take the dense middle; with few, the UAVs take it.

Re-plans (clues, lost vehicles) run the same steps from the vehicles' positions on the curves
in force.  Plans are deterministic: the only randomness is the model samples, drawn from the
``rng`` passed in.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from wisar_msgs_py.types import Trajectory

from .am1 import outer_edge_m, ugv_arms
from .curveops import TWO_PI, ops_for
from .evaluate import (EvalSet, ModelSamples, carried_history, carried_samples,
                       swept_since, sweeps_from)
from .team import TeamPlan, TeamPlanOptions, eval_set, fit_window, setup
from .uav_range import strictly_timed, sweep_start


@dataclass
class PlusOptions(TeamPlanOptions):
    """Options of :func:`plan_plus` (plus the shared :class:`TeamPlanOptions`).

    ``lane_length_m``: length of a UAV lane (a sector's arc at the middle of the band and of
    the search); ``lane_spacing``: lane spacing in sensor widths, measured in percentile
    (1: abutting lanes); ``band_starts_pct``: candidate starts ``a`` of the UAV band;
    ``dtheta_rad``: bearing step within a lane; ``effort_bin_pct``: width of the percentile
    bands of the UGV allocation; ``min_band_pct``: narrowest UAV band tried; ``passes``: pass
    counts the UAV band is solved for (more than one only for band starts whose band for one
    pass fewer reaches 100 %); ``hidden_breaks_track``: a UAV find counts only if the sample
    stays visible from the air until a UGV can be there (:meth:`PlanScorer.confirmable`);
    ``unfound_only``: a re-plan scores only the model samples that the plan it replaces did
    not sweep before the re-plan (after a clue: since the clue's time), the posterior given
    that the person has not been found; ``ugv_spiral_extents``: extents, as fractions of the
    100 % curve's farthest point at the end, of the UGV spirals (AM-1's arms) tried instead
    of curves (empty: none)."""

    samples: int = 1000
    lane_length_m: float = 1500.0
    lane_spacing: float = 1.0
    band_starts_pct: tuple = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0)
    dtheta_rad: float = TWO_PI / 60
    effort_bin_pct: float = 2.0
    min_band_pct: float = 0.5
    closing_s: tuple = (300.0, 600.0, 1200.0, 1800.0)
    closers_per_uav: tuple = (1, 2, 3, 5)
    closer_window_s: float = 240.0
    passes: tuple = (1, 2)
    hidden_breaks_track: bool = True
    unfound_only: bool = True
    ugv_spiral_extents: tuple = (0.15, 0.25, 0.35, 0.5, 0.65, 0.8, 1.0)

    def validate(self):
        def bad(key, problem):
            raise ValueError(f'PlusOptions.{key}: {problem}')
        for key in ('lane_length_m', 'lane_spacing', 'dtheta_rad', 'effort_bin_pct',
                    'min_band_pct'):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(key, f'must be a positive number, got {v!r}')
        if not self.band_starts_pct or not all(0.0 <= float(a) < 100.0
                                               for a in self.band_starts_pct):
            bad('band_starts_pct', f'must list percentiles in [0, 100), got '
                                   f'{self.band_starts_pct!r}')
        if self.dtheta_rad > math.pi / 4:
            bad('dtheta_rad', f'must be at most pi/4, got {self.dtheta_rad!r}')
        if not (isinstance(self.ugv_spiral_extents, (tuple, list)) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 < x <= 1.0
                for x in self.ugv_spiral_extents)):
            bad('ugv_spiral_extents', f'must list fractions in (0, 1], got '
                                      f'{self.ugv_spiral_extents!r}')
        if not (isinstance(self.passes, (tuple, list)) and self.passes and all(
                isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 10
                for x in self.passes)):
            bad('passes', f'must list pass counts from 1 to 10, got {self.passes!r}')


# ---------------------------------------------------------------------------------------------
# Percentile geometry

def band_areas(curves, t_s: float, edges_pct) -> np.ndarray:
    """Area (m^2) between consecutive curves ``edges_pct`` at time ``t_s`` (polygon areas
    through the table's bearings), shape ``(len(edges) - 1,)``."""
    th = curves.bearings_rad
    r = np.maximum.accumulate(curves.radius(th[None, :], float(t_s),
                                            np.asarray(edges_pct, float)[:, None]), axis=0)
    area = 0.5 * np.sin(TWO_PI / th.size) * np.sum(r * np.roll(r, -1, axis=1), axis=1)
    return np.maximum(np.diff(area), 0.0)


# ---------------------------------------------------------------------------------------------
# Sector serpentines (UAVs)

@dataclass
class SerpentineSpec:
    """One UAV's sweep: from ``start_xy`` at ``t_start_s`` it covers the percentile band
    ``band_pct = (a, b)`` of each sector of ``sectors_rad`` (shape ``(n, 2)``: ``(lo, hi)``
    bearings, in the order swept; consecutive sectors share an edge: ``hi`` of one is ``lo``
    of the next when ``progression`` is +1, the other way round when -1) in lanes of constant
    percentile ``spacing`` footprint widths apart, at ``speed_mps``, until ``t_end_s``.  The
    first sector is swept up the band (from ``a``), the next down it, and so on; after the
    last sector the sweep starts over from the first."""

    start_xy: tuple
    t_start_s: float
    t_end_s: float
    speed_mps: float
    radius_m: float
    band_pct: tuple
    sectors_rad: np.ndarray
    progression: int = 1
    spacing: float = 1.0


@dataclass
class SerpentineResult:
    """``trajectory`` from the start to ``t_end_s`` (or the end of the path);
    ``t_first_pass_s``: when the last sector was finished (``inf``: not by ``t_end_s``);
    ``progress``: sectors covered by ``t_end_s`` (fractions for the current one) over the
    sector count, more than 1 when the first pass ended early (by the share of the search
    left); ``lanes``: number of lanes flown; ``path``: rows ``(t, x, y, theta, p, kind)``, kind
    0 lane step, 1 move to the next lane, 2 transit."""

    trajectory: Trajectory
    t_first_pass_s: float
    progress: float
    lanes: int
    path: np.ndarray


def simulate_serpentines(curves, specs, *, dtheta_rad: float = TWO_PI / 90,
                         max_cycles: int = 100_000, compiled: bool = True
                         ) -> list[SerpentineResult]:
    """Fly every :class:`SerpentineSpec` (see the class).

    Each spec flies one lane per cycle.  A sector is crossed in ``K`` lane
    steps of equal bearing (``K`` from the widest sector and ``dtheta_rad``), so a lane is
    ``K + 1`` points at fixed bearings of the sector, each with its own percentile.  A cycle
    is a *move* step, then the lane:

    * the move: to the next lane, whose percentile at each of the ``K + 1`` bearings is
      that of the curve ``spacing`` footprints (``spacing * 2 r`` metres) out from (or in
      from) the previous lane's there, at the current time (:meth:`CurveOps.percentile_at`;
      clipped to the band), so that consecutive lanes abut all along the sector on the
      moving distribution, however unevenly the table's percents are spaced; or, when the
      band of the sector is done, to the entry of the next sector (no move when it is
      adjacent, a straight transit otherwise), whose first lane keeps the percentile
      reached; or, when the band ended on the far edge, nowhere: the lane that follows is
      flown back to the edge shared with the next sector;
    * the lane: ``K`` steps across the sector, away from the edge the UAV is on.

    Every step is eq. 11: the UAV flies straight at full speed to intercept the propagating
    curve point it aims at, solved exactly by :meth:`CurveOps.intercept_time`.

    ``compiled`` (default) flies them in the compiled loop of :mod:`.serpentine_kernel`;
    ``False`` in :func:`simulate_serpentines_reference`'s numpy loop, which the tests compare
    it with (the two agree to rounding)."""
    if not compiled:
        return simulate_serpentines_reference(curves, specs, dtheta_rad=dtheta_rad,
                                              max_cycles=max_cycles)
    from .serpentine_kernel import run_serpentines
    ops = ops_for(curves)
    if len(specs) == 0:
        return []
    z = _serpentine_inputs(ops, specs, dtheta_rad)
    flat, table, _, times, pcts, nb, t_step, p_step, lkp0, lkp1 = ops.kernel_tables()
    rows, counts, t_first, lanes, progress_end, s_idx = run_serpentines(
        flat, table, times, pcts, nb, t_step, p_step, lkp0, lkp1, z['sec'], z['nsec'], z['v'],
        z['rad'], z['kap'], z['t_end'], z['t_beg'], z['prog'], z['a'], z['b'], z['x'],
        z['y'], z['K'], int(max_cycles))
    paths = np.split(rows, np.cumsum(counts)[:-1])
    return _serpentine_results(paths, t_first, progress_end, s_idx, z['nsec'], lanes)


def _serpentine_inputs(ops, specs, dtheta_rad):
    """The specs as arrays (checked), and ``K``, the lane steps per sector."""
    L = len(specs)
    sects = [np.asarray(sp.sectors_rad, float).reshape(-1, 2) for sp in specs]
    smax = max(sc.shape[0] for sc in sects)
    sec = np.zeros((L, smax, 2))
    nsec = np.zeros(L, np.intp)
    for i, sc in enumerate(sects):
        if sc.shape[0] == 0:
            raise ValueError('SerpentineSpec.sectors_rad: needs at least one sector')
        if np.any(sc[:, 1] <= sc[:, 0]):
            raise ValueError('SerpentineSpec.sectors_rad: each sector needs lo < hi')
        sec[i, :sc.shape[0]] = sc
        nsec[i] = sc.shape[0]

    def f(name):
        return np.array([float(getattr(sp, name)) for sp in specs])

    v, rad, kap, t_end, t_beg = (f('speed_mps'), f('radius_m'), f('spacing'), f('t_end_s'),
                                 f('t_start_s'))
    prog = np.array([1.0 if sp.progression >= 0 else -1.0 for sp in specs])
    a = np.array([float(sp.band_pct[0]) for sp in specs])
    b = np.array([float(sp.band_pct[1]) for sp in specs])
    if np.any(b <= a) or np.any(a < 0) or np.any(b > 100):
        raise ValueError('SerpentineSpec.band_pct: needs 0 <= a < b <= 100')
    if np.any(v <= ops.growth_max_mps):
        raise ValueError(f"SerpentineSpec.speed_mps: must exceed the curves' growth rate "
                         f'{ops.growth_max_mps:.3g} m/s')
    if np.any(kap <= 0) or np.any(rad <= 0):
        raise ValueError('SerpentineSpec: spacing and radius_m must be positive')
    K = max(1, int(math.ceil(float(np.max(sec[:, :, 1] - sec[:, :, 0])) / dtheta_rad - 1e-9)))
    return {'sec': sec, 'nsec': nsec, 'v': v, 'rad': rad, 'kap': kap, 't_end': t_end,
            't_beg': t_beg, 'prog': prog, 'a': a, 'b': b, 'K': K,
            'x': np.array([float(sp.start_xy[0]) for sp in specs]),
            'y': np.array([float(sp.start_xy[1]) for sp in specs])}


def _serpentine_results(paths, t_first, progress_end, s_idx, nsec, lanes):
    out = []
    for i, path in enumerate(paths):
        pth = strictly_timed(path, tol=1e-6)
        pr = float(progress_end[i]) if np.isfinite(progress_end[i]) else float(
            s_idx[i] / nsec[i])
        out.append(SerpentineResult(Trajectory(pth[:, 0], pth[:, 1:3]), float(t_first[i]),
                                    pr, int(lanes[i]), pth))
    return out


def simulate_serpentines_reference(curves, specs, *, dtheta_rad: float = TWO_PI / 90,
                                   max_cycles: int = 100_000) -> list[SerpentineResult]:
    """:func:`simulate_serpentines` in numpy, vectorised over the specs, which advance in
    lockstep, one lane per cycle (the reference of the compiled loop)."""
    ops = ops_for(curves)
    L = len(specs)
    if L == 0:
        return []
    z = _serpentine_inputs(ops, specs, dtheta_rad)
    sec, nsec, v, rad, kap = z['sec'], z['nsec'], z['v'], z['rad'], z['kap']
    t_end, t_beg, prog, a, b, K = z['t_end'], z['t_beg'], z['prog'], z['a'], z['b'], z['K']
    frac_k = np.arange(K + 1) / K
    rows_ = np.arange(L)
    x, y = z['x'].copy(), z['y'].copy()
    t = t_beg.copy()
    s_idx = np.zeros(L, np.intp)
    lo, hi = sec[:, 0, 0].copy(), sec[:, 0, 1].copy()
    th = np.where(prog > 0, lo, hi)  # the entry edge of the first sector
    P = a.copy()                                 # percentile where the UAV is
    LP = np.repeat(a[:, None], K + 1, axis=1)    # the current lane, at the sector's bearings
    d_p = np.ones(L)
    w_last = np.zeros(L)  # mean footprint width (percent) of the last lane step
    started = np.zeros(L, bool)
    closing = np.zeros(L, bool)
    passes = np.zeros(L, np.intp)
    t_first = np.full(L, np.inf)
    lanes = np.zeros(L, np.intp)
    progress_end = np.full(L, np.nan)
    rec_i = [rows_]
    rec_rows = [np.stack([t, x, y, th, P, np.full(L, 2.0)], axis=1)]

    def move(idx, th1, p1, kind):
        """Eq. 11 from the current state of lanes ``idx`` to ``(th1, p1)``; records."""
        dt, r1 = ops.intercept_time(th1, p1, x[idx], y[idx], t[idx], v[idx],
                                    return_radius=True)
        ok = np.isfinite(dt) & (dt > 1e-6)
        if ok.any():
            j = idx[ok]
            t1 = t[j] + dt[ok]
            x1 = ops.lkp[0] + r1[ok] * np.cos(th1[ok])
            y1 = ops.lkp[1] + r1[ok] * np.sin(th1[ok])
            rec_i.append(j)
            kk = np.broadcast_to(np.asarray(kind, float), ok.shape)[ok]
            rec_rows.append(np.stack([t1, x1, y1, th1[ok], p1[ok], kk], axis=1))
            x[j], y[j], t[j] = x1, y1, t1
        th[idx], P[idx] = th1, p1

    def grid_index(j):
        """Index of the UAV's bearing on the lane grid of its sector (0: ``lo``)."""
        u = np.mod(th[j] - lo[j] + 1e-9, TWO_PI) / np.maximum(hi[j] - lo[j], 1e-12)
        return np.clip(np.rint(u * K).astype(np.intp), 0, K)

    def finish(idx):
        frac = np.clip(np.where(d_p[idx] > 0, LP[idx].mean(axis=1) - a[idx],
                                b[idx] - LP[idx].mean(axis=1)) / (b[idx] - a[idx]), 0.0, 1.0)
        progress_end[idx] = np.where(
            passes[idx] > 0,
            1.0 + (t_end[idx] - t_first[idx]) / np.maximum(t_end[idx] - t_beg[idx], 1e-9),
            (s_idx[idx] + frac) / nsec[idx])

    active = np.flatnonzero(t < t_end)
    cycles = 0
    while active.size and cycles < max_cycles:
        cycles += 1
        A_ = active
        # -- the move step
        th1, p1 = th[A_].copy(), P[A_].copy()
        kind = np.full(A_.size, 1.0)
        adv = ~started[A_]  # the first cycle enters the first sector
        was_closing = started[A_] & closing[A_]
        st = np.flatnonzero(started[A_] & ~was_closing)
        if st.size:
            j = A_[st]
            # Done when the lane lies, on average over the sector, within half a lane of
            # the band's edge (the last lanes would mostly sweep what is already swept).
            gap = np.where(d_p[j, None] > 0, b[j, None] - LP[j], LP[j] - a[j, None]).mean(axis=1)
            done = gap <= 0.5 * kap[j] * w_last[j] + 1e-9
            go = st[~done]
            if go.size:
                jg = A_[go]
                thg = lo[jg, None] + (hi[jg] - lo[jg])[:, None] * frac_k[None, :]
                tg = np.repeat(t[jg], K + 1)
                # The next lane one sensor width (times ``kap``) out, in metres on each
                # bearing of the lane grid: ``w``, its step in percent over ``kap``.
                thf, pf = thg.reshape(-1), LP[jg].reshape(-1)
                r_new = np.maximum(ops.radius(thf, tg, pf) + np.repeat(
                    d_p[jg] * kap[jg] * 2.0 * rad[jg], K + 1), 0.0)
                p_new = ops.percentile_at(np.mod(thf, TWO_PI), r_new, tg).reshape(jg.size,
                                                                                   K + 1)
                w = np.abs(p_new - LP[jg]) / kap[jg, None]
                LP[jg] = np.clip(p_new, a[jg, None], b[jg, None])
                w_last[jg] = w.mean(axis=1)
                p1[go] = LP[jg, grid_index(jg)]
            out = st[done]
            if out.size:
                jo = A_[out]
                shared = np.where(prog[jo] > 0, hi[jo], lo[jo])
                at = np.abs(th[jo] - shared) < 1e-9
                adv[out[at]] = True
                closing[jo[~at]] = True  # the next lane goes back to the shared edge
        adv[was_closing] = True
        closing[A_[was_closing]] = False
        ai = np.flatnonzero(adv)
        if ai.size:
            j = A_[ai]
            go = started[j]
            jg = j[go]
            if jg.size:
                s_new = s_idx[jg] + 1
                wrapped = s_new >= nsec[jg]
                first_end = wrapped & (passes[jg] == 0)
                t_first[jg[first_end]] = t[jg[first_end]]
                passes[jg[wrapped]] += 1
                s_new = np.where(wrapped, 0, s_new)
                s_idx[jg] = s_new
                lo[jg], hi[jg] = sec[jg, s_new, 0], sec[jg, s_new, 1]
                d_p[jg] *= -1.0
            LP[j] = P[j, None]  # the next sector's first lane: the percentile reached
            entry = np.where(prog[j] > 0, lo[j], hi[j])
            gap = np.abs(np.mod(entry - th[j] + math.pi, TWO_PI) - math.pi)
            adjacent = go & (gap < 1e-9)
            th[j[adjacent]] = entry[adjacent]
            th1[ai] = entry
            kind[ai[~adjacent]] = 2.0
            started[j] = True
        move(A_, th1, p1, kind)
        lanes[A_] += 1
        # -- the lane: K steps across the sector, away from the edge the UAV is on
        at_lo = np.abs(th[A_] - lo[A_]) <= np.abs(th[A_] - hi[A_])
        th0 = np.where(at_lo, lo[A_], hi[A_])
        th_end = np.where(at_lo, hi[A_], lo[A_])
        for k in range(1, K + 1):
            live = t[A_] < t_end[A_]
            if not live.any():
                break
            j = A_[live]
            g = np.where(at_lo[live], k, K - k)
            move(j, (th0 + (th_end - th0) * (k / K))[live], LP[j, g], 0.0)
        done = t[A_] >= t_end[A_]
        if done.any():
            finish(A_[done])
        active = A_[~done]
    rows_i = np.concatenate(rec_i)
    rows = np.concatenate(rec_rows)
    order = np.argsort(rows_i, kind='stable')
    counts = np.bincount(rows_i, minlength=L)
    paths = np.split(rows[order], np.cumsum(counts)[:-1])
    return _serpentine_results(paths, t_first, progress_end, s_idx, nsec, lanes)


# ---------------------------------------------------------------------------------------------
# Scoring on the planners' model samples

class PlanScorer:
    """First detection times of the planners' model samples (an :class:`~.evaluate.EvalSet`)
    by planned trajectories, and the team's score.

    UAV trajectories are checked at their own vertex times (the samples, which walk at
    about 1 m/s, are interpolated there), so that a fast UAV's turns are not cut by the
    samples' time step; UGV trajectories, slower than their vertex spacing, on the samples'
    own times.  ``weights`` ``(N,)``: each sample's weight (default 1).  A UAV's find counts
    when a UGV can get there by ``t_end`` in ``eta_factor`` times its straight-line time
    plus ``eta_extra_s`` (the dispatch, the target's walk, the approach), and, with
    ``hidden_breaks_track``, when the sample stays visible from the air until then."""

    def __init__(self, ev, t_end_s: float, weights=None, eta_factor: float = 2.0,
                 eta_extra_s: float = 60.0, hidden_breaks_track: bool = False):
        self.ev = ev
        self.t_end = float(t_end_s)
        self.w = np.ones(ev.n) if weights is None else np.asarray(weights, float)
        self.eta_factor = float(eta_factor)
        self.eta_extra_s = float(eta_extra_s)
        self.hidden_breaks_track = bool(hidden_breaks_track)
        self._hidden = None
        if self.hidden_breaks_track and not np.all(ev.visible):
            self._hidden = np.cumsum(~np.asarray(ev.visible, bool), axis=1, dtype=np.int32)

    def confirmable(self, idx, ta, eta_s) -> np.ndarray:
        """``(len(idx),)`` bool: a UAV find of samples ``idx`` at ``ta`` is confirmed when a
        UGV arriving ``eta_s`` later is still before ``t_end``; with ``hidden_breaks_track``,
        only if the sample also stays visible from the air until then (a target under trees
        loses the UAV's track, and most such interceptions are aborted)."""
        ta = np.asarray(ta, float)
        t1 = ta + np.asarray(eta_s, float)
        ok = t1 <= self.t_end
        if self._hidden is not None and ok.any():
            T = self.ev.times
            # the sample time nearest the find (where the find was seen), to the last
            # sample time before the UGV's arrival
            j = np.clip(np.searchsorted(T, ta, side='right') - 1, 0, T.size - 1)
            up = np.minimum(j + 1, T.size - 1)
            k0 = np.where(np.abs(T[up] - ta) < np.abs(ta - T[j]), up, j)
            k1 = np.clip(np.searchsorted(T, t1, side='right') - 1, 0, T.size - 1)
            k1 = np.maximum(k1, k0)
            h = self._hidden[idx, k1] - np.where(k0 > 0, self._hidden[idx, k0 - 1], 0)
            ok &= h == 0
        return ok

    def uav_times(self, traj: Trajectory, radius_m: float, speed_mps: float,
                  target_speed_max_mps: float, *, compiled: bool = True) -> np.ndarray:
        """``(N,)`` first time (s) a UAV on ``traj`` sees each sample (``inf``: never).

        Exact swept-disk contacts (:func:`~wisar_coordinator.coverage.segment_contact`) of
        the UAV's own segments with the samples' linear motion, on the candidate pairs only:
        a contact inside the window of sample time ``T_k`` needs the UAV to pass within
        ``r + (v + v_t) dt`` of the sample's position at ``T_k``.  The pairs are tested in
        a compiled loop (:func:`~wisar_coordinator.contact_kernel.first_sightings`) that
        stops a sample at its first sighting; ``compiled=False`` tests every pair with
        numpy and takes the minimum (the reference the tests compare it with)."""
        from wisar_coordinator.contact_kernel import first_sightings
        from wisar_coordinator.coverage import segment_contact

        ev = self.ev
        T = ev.times
        out = np.full(ev.n, np.inf)
        m = (traj.t > T[0]) & (traj.t < T[-1])
        tt = np.concatenate([[T[0]], traj.t[m], [T[-1]]])
        vxy = traj.position_at(tt)
        gx = traj.position_at(T)  # the UAV at the sample times
        dt = float(np.max(np.diff(T))) if T.size > 1 else 0.0
        reach = float(radius_m) + (float(speed_mps) + float(target_speed_max_mps)) * dt + 1.0
        # UAV segments overlapping [T_(k-1), T_(k+1)], for each sample time k.
        ks = np.arange(T.size)
        m0k = np.maximum(np.searchsorted(tt, T[np.maximum(ks - 1, 0)], side='right') - 1, 0)
        m1k = np.minimum(np.searchsorted(tt, T[np.minimum(ks + 1, T.size - 1)], side='left'),
                         tt.size - 1)
        if compiled:  # (the candidate times found in the loop, as ``near`` below)
            if T.size < 2:
                return out
            jv, wv = self._interval_of(tt)
            first_sightings(np.ascontiguousarray(tt), np.ascontiguousarray(vxy), T,
                            np.ascontiguousarray(ev.xy), np.ascontiguousarray(gx), reach,
                            m0k, m1k, jv, wv, np.ascontiguousarray(ev.visible),
                            float(radius_m), dt, out)
            return out
        d2 = ((ev.xy[:, :, 0] - gx[None, :, 0]) ** 2 + (ev.xy[:, :, 1] - gx[None, :, 1]) ** 2)
        near = d2 <= reach * reach
        ci, ck = np.nonzero(near)
        if ci.size == 0:
            return out
        m0, m1 = m0k[ck], m1k[ck]
        # Each (sample, segment) pair once: the candidates come sample by sample, in time
        # order, so a sample's segment ranges [m0, m1) move forward; each range starts
        # where the last one of the same sample ended, if that is later.
        same = np.zeros(ci.size, bool)
        same[1:] = ci[1:] == ci[:-1]
        m0 = np.where(same, np.maximum(m0, np.concatenate([[0], m1[:-1]])), m0)
        cnt = np.maximum(m1 - m0, 0)
        ii = np.repeat(ci, cnt)
        mm = np.repeat(m0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        if ii.size == 0:
            return out
        s0, s1 = self._sample_at(ii, tt[mm]), self._sample_at(ii, tt[mm + 1])
        hit, frac = segment_contact(vxy[mm], vxy[mm + 1], s0, s1, float(radius_m))
        tc = tt[mm] + np.nan_to_num(frac) * (tt[mm + 1] - tt[mm])
        # Seen from the air at the sample time nearest the contact.
        kk = np.clip(np.rint((tc - T[0]) / max(dt, 1e-9)).astype(np.intp), 0, T.size - 1)
        hit &= ev.visible[ii, kk]
        if hit.any():
            np.minimum.at(out, ii[hit], tc[hit])
        return out

    def ugv_times(self, trajs, radii_m) -> np.ndarray:
        """``(N, V)`` first time (s) each UGV meets each sample (``inf``: never)."""
        from wisar_coordinator.coverage import detection_times, first_contacts, \
            sample_trajectories

        if not trajs:
            return np.full((self.ev.n, 0), np.inf)
        vxy = sample_trajectories(trajs, self.ev.times)
        k, frac = first_contacts(vxy, self.ev.xy, np.asarray(radii_m, float),
                                 target_boxes=self.ev.boxes())
        return detection_times(k, frac, self.ev.times)

    def team_score(self, uav_t, ugv_t, ugv_trajs, ugv_speeds_mps) -> float:
        """Weighted share of the samples the team finds (:meth:`team_found`)."""
        found = self.team_found(uav_t, ugv_t, ugv_trajs, ugv_speeds_mps)
        return float(np.sum(self.w * found) / max(np.sum(self.w), 1e-12))

    def team_found(self, uav_t, ugv_t, ugv_trajs, ugv_speeds_mps) -> np.ndarray:
        """``(N,)`` bool: the samples the team finds: a UGV meets them before ``t_end``, or
        a UAV sees them first and some UGV can still get to them by ``t_end`` (straight line
        at its speed: joint identification)."""
        t_g = ugv_t.min(axis=1) if ugv_t.size else np.full(self.ev.n, np.inf)
        t_a = uav_t
        found = t_g <= self.t_end
        first_uav = (t_a < t_g) & (t_a <= self.t_end)
        if first_uav.any() and ugv_trajs:
            i = np.flatnonzero(first_uav)
            ta = t_a[i]
            pos = self._sample_at(i, ta)
            best = np.full(i.size, np.inf)
            for tr, sp in zip(ugv_trajs, ugv_speeds_mps):
                g = tr.position_at(ta)
                d = np.hypot(g[:, 0] - pos[:, 0], g[:, 1] - pos[:, 1]) / float(sp)
                best = np.minimum(best, d)
            found[i] |= self.confirmable(i, ta, self.eta_factor * best + self.eta_extra_s)
        return found

    def _interval_of(self, t):
        """The samples' time interval ``j`` of each time ``t`` and its weight (linear
        interpolation between the positions at ``T_j`` and ``T_(j+1)``)."""
        T = self.ev.times
        j = np.clip(np.searchsorted(T, t, side='right') - 1, 0, T.size - 2)
        return j, np.clip((t - T[j]) / (T[j + 1] - T[j]), 0.0, 1.0)

    def _sample_at(self, idx, t):
        j, w = self._interval_of(t)
        xy = self.ev.xy
        return xy[idx, j] * (1.0 - w)[:, None] + xy[idx, j + 1] * w[:, None]


# ---------------------------------------------------------------------------------------------
# Stone's allocation of the UGVs' effort

def stone_allocation(mass, area_m2, effort_m2):
    """Effort density ``phi`` (coverage factor, swept area per unit area) over cells of
    ``mass`` (probability) and ``area_m2`` that maximises the detection probability
    ``sum mass_j (1 - exp(-phi_j))`` for a total swept area ``sum phi_j area_j = effort_m2``
    (an exponential detection law).  Stone's solution: ``phi_j = max(0, ln(g_j / lam))``
    with ``g_j = mass_j / area_j``, ``lam`` solved by root finding on the total.
    Returns ``(phi, lam)``; cells of no mass or no area get no effort."""
    from scipy.optimize import brentq

    m = np.asarray(mass, float)
    A = np.asarray(area_m2, float)
    E = float(effort_m2)
    phi = np.zeros(m.shape)
    ok = (m > 0) & (A > 0)
    if E <= 0 or not ok.any():
        return phi, float('inf')
    g = m[ok] / A[ok]
    lg = np.log(g)

    def excess(log_lam):
        return float(np.sum(A[ok] * np.maximum(lg - log_lam, 0.0))) - E

    hi = float(lg.max())
    lo = hi - 1.0
    while excess(lo) < 0:
        lo = hi - 2.0 * (hi - lo)
    log_lam = brentq(excess, lo, hi, xtol=1e-12, rtol=1e-12)
    phi[ok] = np.maximum(lg - log_lam, 0.0)
    return phi, float(math.exp(log_lam))


def effort_quantiles(edges_pct, effort, n: int) -> np.ndarray:
    """The ``n`` percentiles that split the effort of bands ``edges_pct`` (``(B+1,)``
    edges, ``effort`` ``(B,)``, spread evenly within each band) into equal shares, each at
    the middle of its share: ``(n,)``, increasing."""
    e = np.asarray(effort, float)
    edges = np.asarray(edges_pct, float)
    total = float(e.sum())
    if n <= 0:
        return np.zeros(0)
    if total <= 0:
        return 0.5 * (edges[0] + edges[-1]) + np.zeros(n)
    cum = np.concatenate([[0.0], np.cumsum(e)]) / total
    q = (np.arange(n) + 0.5) / n
    return np.interp(q, cum, edges)


def sketch_rides(curves, starts, t0_s: float, t_end_s: float, pcts, bearings, speeds,
                 step_s: float = 20.0) -> list[Trajectory]:
    """Quick UGV rides for scoring candidates: straight to the curve point at the slot
    bearing (eq. 11's interception), then counter-clockwise along the propagating curve at
    full speed (terrain and obstacles ignored; the final rides are :mod:`.ugv`'s)."""
    ops = ops_for(curves)
    n = len(pcts)
    if n == 0:
        return []
    p = np.asarray(pcts, float)
    th = np.asarray(bearings, float).copy()
    v = np.asarray(speeds, float)
    sx = np.array([float(s[0]) for s in starts])
    sy = np.array([float(s[1]) for s in starts])
    dt, r = ops.intercept_time(th, p, sx, sy, np.full(n, float(t0_s)), v, return_radius=True)
    dt = np.where(np.isfinite(dt), dt, t_end_s - t0_s)
    tj = np.minimum(t0_s + dt, t_end_s)
    ts = [np.full(n, t0_s), tj]
    xs = [np.stack([sx, sy], axis=1), np.stack([ops.lkp[0] + r * np.cos(th),
                                                ops.lkp[1] + r * np.sin(th)], axis=1)]
    t = tj.copy()
    while np.any(t < t_end_s - 1e-9):
        t1 = np.minimum(t + step_s, t_end_s)
        rho = np.maximum(ops.radius(th, t, p), 1.0)
        th = th + v * (t1 - t) / rho
        x, y = ops.point(th, t1, p)
        ts.append(t1)
        xs.append(np.stack([x, y], axis=1))
        t = t1
    T = np.stack(ts, axis=1)
    X = np.stack(xs, axis=1)
    out = []
    for i in range(n):
        keep = np.concatenate([[True], np.diff(T[i]) > 1e-6])
        out.append(Trajectory(T[i][keep], X[i][keep]))
    return out


# ---------------------------------------------------------------------------------------------
# UGVs that close on a UAV at the end of the search

def uav_centroid(traj: Trajectory, window_s: float):
    """``goal(t)``: the mean planned position of a UAV over ``[t, t + window_s]`` (where it
    will be finding targets next), sampled every 10 s; ``t`` a time or an array of times
    (shape ``t.shape + (2,)``)."""
    offs = np.linspace(0.0, float(window_s), max(2, int(window_s // 10) + 1))

    def goal(t):
        ts = np.asarray(t, float)[..., None] + offs
        return traj.position_at(np.minimum(ts, traj.t_end)).mean(axis=-2)
    return goal


def _memo_goal(goal):
    """``goal`` remembered at each scalar time it is asked for: the closers of one UAV (up
    to ``closers_per_uav`` UGVs, for every ``closing_s``) pursue it over the same time steps."""
    seen: dict = {}

    def at(t):
        if np.ndim(t):
            return goal(t)
        key = float(t)
        if key not in seen:
            seen[key] = goal(key)
        return seen[key].copy()
    return at


#: :func:`pursue` searches the grid up to this many times the straight-line travel time to
#: its goal, plus :data:`PURSUE_LIMIT_EXTRA_S`, before it searches the whole window.
PURSUE_LIMIT_FACTOR = 1.5
PURSUE_LIMIT_EXTRA_S = 30.0


def pursue(terrain, start_xy, t0_s: float, t_end_s: float, speed_mps: float, goal, *,
           step_s: float = 20.0, grids=None) -> Trajectory:
    """A UGV's path from ``start_xy`` at ``t0_s`` that keeps heading for the moving point
    ``goal(t)`` until ``t_end_s``: straight steps of ``step_s`` at ``speed_mps`` on flat open
    ground (stopping on the point); elsewhere, every ``step_s`` the fastest grid path
    (:class:`.gridpath.GridPlanner` searched by A*: the terrain's speed factors, no obstacle
    crossed) to ``goal(t + step_s)``, followed for ``step_s``."""
    p = np.array([float(start_xy[0]), float(start_xy[1])])
    t = float(t0_s)
    ts, xs = [t], [p.copy()]
    flat = terrain is None or terrain.is_flat
    if not flat and grids is None:
        from .ugv import ApproachGrids
        grids = ApproachGrids(terrain)
    while t < t_end_s - 1e-9:
        dt = min(step_s, t_end_s - t)
        g = np.asarray(goal(t + dt), float)
        if flat:
            d = g - p
            n = float(np.hypot(*d))
            if n > 1e-6:
                p = p + d * min(1.0, speed_mps * dt / n)
            t += dt
            ts.append(t)
            xs.append(p.copy())
            continue
        m = 1500.0
        box = (min(p[0], g[0]) - m, max(p[0], g[0]) + m, min(p[1], g[1]) - m,
               max(p[1], g[1]) + m)
        planner = grids.grid(speed_mps, box)
        # The search (A*, goal-directed) gives up on paths slower than one that is not a
        # long detour (exact within it); only a goal beyond that needs the whole window.
        near_s = PURSUE_LIMIT_FACTOR * float(np.hypot(*(g - p))) / speed_mps \
            + PURSUE_LIMIT_EXTRA_S
        try:
            try:
                xy, tt = planner.path(p, g, limit_s=near_s, until_s=dt, goal_directed=True)
            except ValueError:
                xy, tt = planner.path(p, g, until_s=dt, goal_directed=True)
        except ValueError:  # the goal is walled off: wait
            xy, tt = p[None], np.zeros(1)
        if tt.size < 2 or tt[-1] <= 1e-9:
            t += dt
            ts.append(t)
            xs.append(p.copy())
            continue
        cut = min(dt, float(tt[-1]))
        inside = tt < cut - 1e-9
        seg_t = np.concatenate([tt[inside], [cut]])
        seg_xy = np.concatenate([xy[inside], [np.array([np.interp(cut, tt, xy[:, 0]),
                                                       np.interp(cut, tt, xy[:, 1])])]])
        ts += list(t + seg_t[1:])
        xs += list(seg_xy[1:])
        p = seg_xy[-1].copy()
        t += cut
        if cut < dt - 1e-9:  # arrived early: wait there for the rest of the step
            t += dt - cut
            ts.append(t)
            xs.append(p.copy())
    T = np.asarray(ts)
    X = np.asarray(xs)
    keep = np.concatenate([[True], np.diff(T) > 1e-6])
    return Trajectory(T[keep], X[keep])


# ---------------------------------------------------------------------------------------------
# UAV sectors

def uav_groups(curves, uavs, positions, t0_s: float, a_pct: float, n_sectors: int):
    """Contiguous groups of ``n_sectors`` equal sectors of bearing, one per UAV, sized in
    proportion to the UAVs' sweep rates ``r v``, placed and assigned so that the longest
    transit to a group's entry (its nearer end, on the ``a_pct`` curve) is least (ties: the
    least total).  ``uavs``: ``(name, speed_mps, radius_m)``; ``positions``: name -> xy.
    Returns name -> ``(sectors (n, 2) in sweep order, progression)``."""
    import itertools

    ops = ops_for(curves)
    nu = len(uavs)
    rate = np.array([float(r) * float(v) for _, v, r in uavs])
    n_total = max(int(n_sectors), nu)
    if np.allclose(rate, rate[0]):  # equal UAVs: equal groups
        n_total = nu * max(1, int(round(n_total / nu)))
    share = n_total * rate / rate.sum()
    counts = np.maximum(np.floor(share).astype(int), 1)
    while counts.sum() > n_total:
        k = int(np.argmax(np.where(counts > 1, counts - share, -np.inf)))
        counts[k] -= 1
    while counts.sum() < n_total:
        counts[int(np.argmax(share - counts))] += 1
    alpha = TWO_PI / n_total
    # Transit time of every UAV to the a_pct curve at a grid of bearings.
    nb = 8 * n_total
    grid = alpha * np.arange(nb) / 8.0
    tt = np.empty((nu, nb))
    for i, (name, v, _) in enumerate(uavs):
        px, py = positions[name]
        tt[i] = ops.intercept_time(grid, np.full(nb, float(a_pct)), np.full(nb, float(px)),
                                   np.full(nb, float(py)), np.full(nb, float(t0_s)),
                                   np.full(nb, float(v)))
    tt = np.where(np.isfinite(tt), tt, 1e12)
    same = all(np.allclose(positions[n], positions[uavs[0][0]]) for n, _, _ in uavs)
    perms = ([tuple(range(nu))] if same else
             list(itertools.permutations(range(nu))) if nu <= 5 else
             [tuple(np.roll(np.argsort([curves.bearing_of(np.asarray(positions[n]))
                                       for n, _, _ in uavs]), s)) for s in range(nu)])
    offsets = [0] if same else range(8)
    best = None
    for off in offsets:
        for perm in perms:
            start = off
            cost, plan = [], []
            for j, i in enumerate(perm):
                lo_k = start
                hi_k = start + 8 * int(counts[i])
                t_lo = tt[i, lo_k % nb]
                t_hi = tt[i, hi_k % nb]
                prog = 1 if t_lo <= t_hi else -1
                cost.append(min(t_lo, t_hi))
                plan.append((i, lo_k, hi_k, prog))
                start = hi_k
            key = (round(max(cost), 6), round(sum(cost), 6))
            if best is None or key < best[0]:
                best = (key, plan)
    out = {}
    for i, lo_k, hi_k, prog in best[1]:
        ks = np.arange(lo_k, hi_k, 8)
        sec = np.stack([grid[0] + alpha * ks / 8.0, grid[0] + alpha * (ks + 8) / 8.0], axis=1)
        sec = sec if prog > 0 else sec[::-1]
        out[uavs[i][0]] = (sec, prog)
    return out


# ---------------------------------------------------------------------------------------------
# The planner

def _closer_confirms(scorer, cand, closing_s, window_s, ugv_speed, n_ugvs=None,
                     centre=(0.0, 0.0)):
    """``(N,)`` bool: samples a UAV of candidate ``cand`` (its ``sims`` and per-UAV first
    sightings ``uav_each``) sees first within ``closing_s`` of the end that a UGV at that
    UAV's :func:`uav_centroid` would confirm by the end.  With ``n_ugvs`` fewer than the
    UAVs, the UGV is at the mean of the centroids of the UAV's group
    (:func:`shared_groups` of the UAVs where they are ``closing_s`` before the end, about
    ``centre``), as the shared closers of :func:`_closers` are."""
    t_end = scorer.t_end
    out = np.zeros(scorer.ev.n, bool)
    late = np.isfinite(cand['uav_t']) & (cand['uav_t'] >= t_end - closing_s) & (
        cand['uav_t'] <= t_end)
    if not late.any():
        return out
    goal = {n: uav_centroid(sim.trajectory, window_s) for n, sim in cand['sims'].items()}
    group = {n: (n,) for n in goal}
    if n_ugvs is not None and 0 < n_ugvs < len(goal):
        names = list(goal)
        t_c = t_end - closing_s
        for g in shared_groups([goal[n](t_c) for n in names], n_ugvs, centre):
            for i in g:
                group[names[i]] = tuple(names[j] for j in g)
    for n, sim in cand['sims'].items():
        tu = cand['uav_each'][n]
        i = np.flatnonzero(late & (tu <= cand['uav_t'] + 1e-9))
        if i.size == 0:
            continue
        ta = tu[i]
        g = np.mean([goal[m](ta) for m in group[n]], axis=0)
        pos = scorer._sample_at(i, ta)
        d = np.hypot(*(g - pos).T) / float(ugv_speed)
        out[i] |= scorer.confirmable(i, ta, scorer.eta_factor * d + scorer.eta_extra_s)
    return out


def shared_groups(points, n_groups: int, centre) -> list[list[int]]:
    """Indices of ``points`` (UAV positions) in ``n_groups`` contiguous groups by bearing
    about ``centre``, as equal in size as can be (sizes differ by at most one): of the
    splits of the circular order, the one whose groups span the least total angle (each
    group from its first member to its last, counter-clockwise; ties: the first found)."""
    import itertools

    pts = np.asarray(points, float).reshape(-1, 2)
    ang = np.mod(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]), TWO_PI)
    order = np.argsort(ang, kind='stable')
    n = order.size
    if not 1 <= n_groups <= n:
        raise ValueError(f'shared_groups: {n_groups} groups of {n} points')
    q, extra = divmod(n, n_groups)
    best = None
    for big in itertools.combinations(range(n_groups), extra):
        sizes = [q + (j in big) for j in range(n_groups)]
        for r in range(n):
            seq = np.roll(order, -r)
            groups, span, k = [], 0.0, 0
            for size in sizes:
                g = seq[k:k + size]
                k += size
                span += float(np.mod(ang[g[-1]] - ang[g[0]], TWO_PI))
                groups.append([int(i) for i in g])
            if best is None or span < best[0] - 1e-12:
                best = (span, groups)
    return best[1]


def _closers(scorer, terrain, grids, trajectories, uav_speeds, uav_radii, vt_max, ugvs,
             t_end, o, centre=(0.0, 0.0)):
    """UGVs that leave their curves ``closing_s`` before the end and stay near a UAV
    (:func:`pursue` of :func:`uav_centroid`), so that its last finds are confirmed in time.
    Among ``closing_s`` x ``closers_per_uav`` (and none), the choice that finds the most
    model samples.  A team with fewer UGVs than UAVs also tries, for every ``closing_s``,
    each UGV closing on a group of neighbouring UAVs (:func:`shared_groups` about
    ``centre``, the LKP): the mean of their centroids, the UGVs matched to the groups by the
    least total time to get there.  Returns the trajectories and a record of the choice."""
    from scipy.optimize import linear_sum_assignment

    uavs = list(uav_speeds)
    t_u = np.min(np.stack([scorer.uav_times(trajectories[n], uav_radii[n], uav_speeds[n],
                                            vt_max) for n in uavs]), axis=0)
    names = [u.name for u in ugvs]
    speed = {u.name: u.speed_mps for u in ugvs}
    radius = {u.name: u.radius_m for u in ugvs}

    base = scorer.ugv_times([trajectories[n] for n in names], [radius[n] for n in names])
    col = {n: j for j, n in enumerate(names)}
    goals = {n: _memo_goal(uav_centroid(trajectories[n], o.closer_window_s)) for n in uavs}
    rides = {}  # (UGV, UAV or UAVs, t_c) -> the UGV's closing ride, and its contact times

    def group_goal(members):
        """The goal of a UGV closing on several UAVs: the mean of their goals."""
        key = tuple(members)
        if key not in goals:
            parts = [goals[n] for n in members]
            goals[key] = _memo_goal(lambda t: np.mean([g(t) for g in parts], axis=0))
        return goals[key]

    def closing_ride(m, n, t_c):
        """UGV ``m``'s ride with a tail from ``t_c`` on that follows UAV ``n`` (a name, or a
        tuple of names: their mean), and the first time it meets each sample (each UGV's
        contacts are its own, so the same closer of another option is not planned and
        checked again)."""
        key = (m, n, t_c)
        if key not in rides:
            tail = pursue(terrain, trajectories[m].position_at(t_c), t_c, t_end, speed[m],
                          group_goal(n) if isinstance(n, tuple) else goals[n],
                          step_s=o.ugv_step_s, grids=grids)
            head = trajectories[m]
            keep = head.t < t_c - 1e-9
            tr = Trajectory(np.concatenate([head.t[keep], tail.t]),
                            np.concatenate([head.xy[keep], tail.xy]))
            rides[key] = (tr, scorer.ugv_times([tr], [radius[m]])[:, 0])
        return rides[key]

    def score(trs, gt):
        return scorer.team_score(t_u, gt, [trs[n] for n in names], [speed[n] for n in names])

    best = (score(trajectories, base), None, trajectories)
    tried = [{'closing_s': 0.0, 'per_uav': 0, 'score': round(best[0], 4)}]
    for tc in o.closing_s:
        t_c = t_end - float(tc)
        if t_c <= scorer.ev.times[0]:
            continue
        for k in o.closers_per_uav:
            if k * len(uavs) > len(names) or k <= 0:
                continue
            trs = dict(trajectories)
            free = list(names)
            chosen = {}
            for _ in range(k):
                for n in uavs:
                    g = goals[n](t_c)
                    d = [math.hypot(*(trajectories[m].position_at(t_c) - g)) / speed[m]
                         for m in free]
                    m = free.pop(int(np.argmin(d)))
                    chosen[m] = n
            gt = base.copy()
            for m, n in chosen.items():
                trs[m], gt[:, col[m]] = closing_ride(m, n, t_c)
            sc = score(trs, gt)
            tried.append({'closing_s': float(tc), 'per_uav': int(k), 'score': round(sc, 4)})
            if sc > best[0]:
                best = (sc, {'closing_s': float(tc), 'per_uav': int(k),
                             'ugvs': dict(chosen)}, trs)
        if 0 < len(names) < len(uavs):
            # Fewer UGVs than UAVs: each UGV closes on a group of neighbouring UAVs.
            groups = [tuple(uavs[i] for i in g) for g in shared_groups(
                [goals[n](t_c) for n in uavs], len(names), centre)]
            cost = np.array([[math.hypot(*(trajectories[m].position_at(t_c)
                                           - group_goal(g)(t_c))) / speed[m]
                              for g in groups] for m in names])
            rows, cols = linear_sum_assignment(cost)
            chosen = {names[r]: groups[c] for r, c in zip(rows, cols)}
            trs, gt = dict(trajectories), base.copy()
            for m, g in chosen.items():
                trs[m], gt[:, col[m]] = closing_ride(m, g, t_c)
            sc = score(trs, gt)
            tried.append({'closing_s': float(tc), 'per_uav': 0, 'shared': True,
                          'score': round(sc, 4)})
            if sc > best[0]:
                best = (sc, {'closing_s': float(tc), 'per_uav': 0,
                             'ugvs': {m: list(g) for m, g in chosen.items()}}, trs)
    return best[2], {'chosen': best[1], 'tried': tried}


def _band_ends(curves, a, t0, t_end, t_mid, sweep_m2_s, etas, min_band):
    """UAV band ends ``b`` for start ``a`` at the sweep efficiencies ``etas``: the band's
    area at ``t_mid`` equals what the team sweeps, ``eta * S * t_mid^2 (1/t0 - 1/t_end)``
    (the area of every band grows like ``t^2``).  A search that starts when the person is
    lost (``t0 = 0``: everyone is still at the LKP) is counted from a thousandth of its
    window, where that sum is already more than any band: the whole distribution."""
    edges = np.arange(a, 100.0 + 1e-9, 0.5)
    if edges[-1] < 100.0:
        edges = np.append(edges, 100.0)
    cum = np.concatenate([[0.0], np.cumsum(band_areas(curves, t_mid, edges))])
    t0 = max(float(t0), 1e-3 * float(t_end))
    need = np.asarray(etas, float) * sweep_m2_s * t_mid ** 2 * (1.0 / t0 - 1.0 / t_end)
    b = np.interp(need, cum, edges, right=100.0)
    return np.clip(b, a + min_band, 100.0)


def plan_plus(scenario, curves, terrain, *, t_start_s=None, positions=None, vehicles=None,
              rng=None, options=None, previous=None) -> TeamPlan:
    """Plan (or re-plan) the team by ``proposed_plus`` (see the module docstring).
    ``previous``: the plan a re-plan replaces, whose model samples it takes on when the
    curves are the same (:func:`carried_samples`)."""
    from .ugv import (ApproachGrids, UgvCurveOptions, UgvSpec, assign_slots, plan_ugv_curves,
                      SLOT_STAGGER)

    o = options if isinstance(options, PlusOptions) else PlusOptions(
        **(vars(options) if options is not None else {}))
    o.validate()
    s = setup(scenario, curves, method='proposed_plus', t_start_s=t_start_s,
              positions=positions, vehicles=vehicles, rng=rng, options=o)
    clock = time.perf_counter()
    info: dict = {'timings_s': {}, 'messages': {}}
    ops = ops_for(curves)
    t0, t_end = s.t0, s.t_end
    t_mid = 0.5 * (t0 + t_end)
    vt_max = float(scenario.target.model.speed_max_mps)
    ev = carried_samples(previous, curves, t0, t_end, terrain, o)
    info['samples'] = 'fresh' if ev is None else 'carried'
    past = None
    t_from = sweeps_from(curves, previous, t0) if o.unfound_only else None
    if ev is not None:
        past = carried_history(previous, t0)
    elif t_from is not None:
        # A clue's fresh model: the samples' walks from the clue's time, to leave out those
        # the replaced plan swept since then.
        ev, past = eval_set(scenario, curves, terrain, s, history_from_s=t_from)
    else:
        ev = eval_set(scenario, curves, terrain, s)
    if o.unfound_only and past is not None:
        # The person was not found by the plan replaced: score only the samples it did not
        # sweep (the posterior), unless it swept nearly all of them.
        gone = np.isfinite(swept_since(scenario, previous, past[0], past[1], terrain))
        info['samples_swept_before'] = int(gone.sum())
        if (~gone).sum() >= max(50, ev.n // 20) and gone.any():
            ev = EvalSet(ev.times, ev.xy[~gone], ev.visible[~gone])
    scorer = PlanScorer(ev, t_end, hidden_breaks_track=o.hidden_breaks_track)
    info['timings_s']['samples'] = time.perf_counter() - clock
    uavs = [(v.name, float(v.speed_mps), float(v.radius_m)) for v in s.uavs]
    # A UAV no faster than the curves grow cannot follow them (eq. 11): it is held at its
    # start and the plan fails with a message naming it, as the paper's method does.
    slow = {n: f'speed_mps {v:g} does not exceed the curves\' growth rate '
               f'{ops.growth_max_mps:.3g} m/s' for n, v, _ in uavs if v <= ops.growth_max_mps}
    uavs = [u for u in uavs if u[0] not in slow]
    ugvs = [UgvSpec(v.name, float(v.speed_mps), float(v.radius_m), s.positions[v.name])
            for v in s.ugvs]
    # Percentile of every sample at mid-search, for the UGV allocation.
    k_mid = int(np.argmin(np.abs(ev.times - t_mid)))
    p_mid = ops.percentile_of(ev.xy[:, k_mid, 0], ev.xy[:, k_mid, 1],
                              np.full(ev.n, ev.times[k_mid]))
    edges = np.arange(0.0, 100.0 + 1e-9, o.effort_bin_pct)
    areas = band_areas(curves, ev.times[k_mid], edges)
    bins = np.clip(np.searchsorted(edges, p_mid, side='right') - 1, 0, edges.size - 2)
    T_left = t_end - t0
    effort = sum(2.0 * u.radius_m * u.speed_mps * max(0.0, T_left - math.hypot(
        u.start[0] - ops.lkp[0], u.start[1] - ops.lkp[1]) / u.speed_mps) for u in ugvs)

    def ugv_layout(uav_t, band, n_near):
        """``n_near`` UGVs spread over the UAVs' band (to confirm their finds soon), the
        others by Stone's allocation on what the UAVs leave: (pcts, counts)."""
        if not ugvs:
            return (), ()
        n_far = len(ugvs) - n_near
        left = scorer.w * ~(uav_t <= t_end)
        mass = np.bincount(bins, weights=left, minlength=edges.size - 1) / scorer.w.sum()
        mass = np.convolve(np.pad(mass, 1, mode='edge'), [0.25, 0.5, 0.25], mode='valid')
        phi, _ = stone_allocation(mass, areas, effort * n_far / len(ugvs))
        q = effort_quantiles(edges, phi * areas, n_far)
        if n_near:
            a_, b_ = band
            q = np.concatenate([q, a_ + (b_ - a_) * (np.arange(n_near) + 0.5) / n_near])
        q = np.clip(np.round(q * 2.0) / 2.0, 0.5, 100.0)
        pcts, counts = np.unique(q, return_counts=True)
        return tuple(float(p) for p in pcts), tuple(int(c) for c in counts)

    def slots_sketch(pcts, counts):
        sl = []
        for j, (p, c) in enumerate(zip(pcts, counts)):
            off = TWO_PI * ((j * SLOT_STAGGER) % 1.0)
            sl += [(p, off + TWO_PI * k / c) for k in range(c)]
        return sl

    # ---- candidates: UAV band starts, each with a few band ends, swept together
    t1 = time.perf_counter()
    cands = []
    if uavs:
        sweep = sum(2.0 * r * v / o.lane_spacing for _, v, r in uavs)
        t_uav = sweep_start(curves, t0, t_end, max(r for _, _, r in uavs))
        spd = {name: v for name, v, _ in uavs}
        rad = {name: r for name, _, r in uavs}
        groups = {}

        def fly(bands):
            """Serpentine candidates for the ``(a, b)`` bands, flown together, scored."""
            specs, owner = [], []
            for a, b, P in bands:
                for name, v, r in uavs:
                    sec, prog = groups[a, P][name]
                    specs.append(SerpentineSpec(s.positions[name], t_uav, t_end, v, r, (a, b),
                                                sec, prog, o.lane_spacing))
                    owner.append((a, b, P, name))
            by = {}
            for (a, b, P, name), sim in zip(owner, simulate_serpentines(
                    curves, specs, dtheta_rad=o.dtheta_rad)):
                by.setdefault((a, b, P), {})[name] = sim
            out = []
            for (a, b, P), team in by.items():
                each = {n: scorer.uav_times(team[n].trajectory, rad[n], spd[n], vt_max)
                        for n in team}
                t_u = np.min(np.stack(list(each.values())), axis=0)
                out.append({'a': a, 'b': b, 'passes': P, 'sims': team, 'uav_t': t_u,
                            'uav_each': each,
                            'uav_score': float(np.sum(scorer.w * (t_u <= t_end))
                                               / scorer.w.sum()),
                            'progress': max(sim.progress for sim in team.values())})
            return out

        def round_of(P, starts):
            """Every start's best band for ``P`` passes: candidate ends from the area the
            team sweeps in ``1 / P`` of the search, and per start the end at which the
            ``P``-th pass ends at ``t_end`` (interpolated between the ends tried that
            bracket it, and flown): a sweep that ends early starts over on ground it has
            just swept, one that ends short leaves sectors unswept."""
            first = []
            for a in starts:
                bs = _band_ends(curves, a, t0, t_end, t_mid, sweep / P, (0.8, 0.9, 1.0, 1.1),
                                o.min_band_pct)
                bs = sorted(set(round(float(b), 2) for b in bs if b > a))
                rho = float(curves.mean_radius(t_mid, 0.5 * (a + bs[-1])))
                n_sec = max(len(uavs), int(round(TWO_PI * rho / o.lane_length_m)))
                groups[a, P] = uav_groups(curves, uavs, s.positions, t_uav, a, n_sec)
                first += [(a, b, P) for b in bs]
            flown = fly(first)
            more = []
            for a in starts:
                mine = sorted((c for c in flown if c['a'] == a), key=lambda c: c['b'])
                for c0, c1 in zip(mine, mine[1:]):
                    p0, p1 = c0['progress'], c1['progress']
                    if p0 > P >= p1 and p0 - p1 > 1e-6:
                        b = c0['b'] + (c1['b'] - c0['b']) * (p0 - (P - 0.005)) / (p0 - p1)
                        if c0['b'] + 0.05 < b < c1['b'] - 0.05:
                            more.append((a, round(float(b), 2), P))
            if more:
                flown += fly(more)
            best = {}
            for a in starts:
                mine = [c for c in flown if c['a'] == a]
                fit = [c for c in mine if c['progress'] <= P]
                best[a] = (max(fit, key=lambda c: c['progress']) if fit
                           else min(mine, key=lambda c: c['progress']))
            return best

        # One pass over the widest band the team can sweep; where that band is the whole
        # distribution (its far tail is kilometres wide), also a narrower band swept P
        # times, for each P of ``passes`` in turn: a target under trees, or missed between
        # two lanes, gets another chance on the ground where the mass is densest.
        best_b = {}
        starts = sorted(set(float(x) for x in o.band_starts_pct))
        for P in sorted(set(int(x) for x in o.passes) | {1}):
            if not starts:
                break
            got = round_of(P, starts)
            best_b.update({(a, P): c for a, c in got.items()})
            starts = [a for a, c in got.items() if c['b'] >= 100.0 - 1e-9]
        cands = list(best_b.values())
    else:
        cands = [{'a': None, 'b': None, 'sims': {}, 'uav_t': np.full(ev.n, np.inf),
                  'uav_score': 0.0}]
    info['timings_s']['uav_sweeps'] = time.perf_counter() - t1

    # ---- the UGVs for every candidate, and the team's score
    t2 = time.perf_counter()
    lanes, ref = [], []
    near = sorted({0} | ({int(math.ceil(len(ugvs) / 5)), int(math.ceil(len(ugvs) / 3))}
                         if ugvs and uavs else set()))
    cands = [dict(c, n_near=n) for c in cands for n in near]
    for ci, c in enumerate(cands):
        c['ugv'] = ugv_layout(c['uav_t'], (c['a'], c['b']), c['n_near'])
        sl = slots_sketch(*c['ugv'])
        for u, (p, bb) in zip(sorted(ugvs, key=lambda u: u.name), sl):
            lanes.append((u, p, bb))
            ref.append(ci)
    if lanes:
        # Candidates often share a UGV's slot (the same curve and join bearing): each ride
        # is sketched and checked against the samples once (rides are independent, lane by
        # lane, so the times are the same), and its column repeated.
        index: dict = {}  # (UGV, curve, join bearing) -> its place in ``uniq``
        uniq, col = [], []
        for lane in lanes:
            key = (lane[0].name, float(lane[1]), float(lane[2]))
            if key not in index:
                index[key] = len(uniq)
                uniq.append(lane)
            col.append(index[key])
        col = np.asarray(col)
        rides_u = sketch_rides(curves, [u.start for u, _, _ in uniq], t0, t_end,
                               [p for _, p, _ in uniq], [bb for _, _, bb in uniq],
                               [u.speed_mps for u, _, _ in uniq], o.ugv_step_s)
        gt = scorer.ugv_times(rides_u, [u.radius_m for u, _, _ in uniq])[:, col]
        rides = [rides_u[c] for c in col]
        ref = np.asarray(ref)
    wsum = float(scorer.w.sum())

    def finish(c, g, trs, speeds):
        """The team's finds ``found``, ``score`` and the UAVs' confirmed share ``uav_found``
        of candidate ``c`` with the UGVs' trajectories ``trs`` (their first contacts ``g``,
        samples x UGVs, and speeds)."""
        if trs:
            c['found'] = scorer.team_found(c['uav_t'], g, trs, speeds)
            if c['sims'] and o.closing_s:
                # The closers the final plan may add (_closers): a UAV's late find counts
                # when a UGV at the UAV's centroid (or its group's) would confirm it.
                c['found'] |= _closer_confirms(scorer, c, max(o.closing_s),
                                               o.closer_window_s,
                                               min(u.speed_mps for u in ugvs),
                                               n_ugvs=len(ugvs), centre=ops_for(curves).lkp)
        else:
            c['found'] = c['uav_t'] <= t_end
        c['score'] = float(np.sum(scorer.w * c['found']) / wsum)
        first = c['uav_t'] < (g.min(axis=1) if trs else np.inf)
        c['uav_found'] = float(np.sum(scorer.w * (c['found'] & first)) / wsum)
        return c

    for ci, c in enumerate(cands):
        if lanes:
            cols = np.flatnonzero(ref == ci)
            finish(c, gt[:, cols], [rides[j] for j in cols],
                   [lanes[j][0].speed_mps for j in cols])
        else:
            finish(c, None, [], [])
    if ugvs and o.ugv_spiral_extents:
        # The UGVs on spirals out from the LKP instead (AM-1's interleaved arms, each UGV
        # driving there first): early in a search, or without UAVs, the mass is near the
        # LKP and spreading, and a spiral sweeps new ground all along.  The extent is chosen
        # with the best candidate's UAVs, from the smallest up until two in a row score
        # below the best so far (the score rises, then falls, with the extent), and the
        # spirals of that extent are then tried with every band.
        r_edge = outer_edge_m(curves, t_end)
        speeds = [u.speed_mps for u in ugvs]
        top0 = max(cands, key=lambda c: (c['score'], -(c['a'] or 0.0)))
        tried, worse = [], 0
        for frac in sorted(float(f) for f in o.ugv_spiral_extents):
            arms = ugv_arms(tuple(ops.lkp), ugvs, frac * r_edge, t0, t_end, terrain,
                            {u.name: u.start for u in ugvs})
            trs = [fit_window(arms[u.name], t0, t_end) for u in ugvs]
            g = scorer.ugv_times(trs, [u.radius_m for u in ugvs])
            sc = finish(dict(top0), g, trs, speeds)['score']
            worse = worse + 1 if tried and sc < max(x[0] for x in tried) else 0
            tried.append((sc, -frac, frac * r_edge, trs, g))
            if worse >= 2:
                break
        _, _, r_spiral, trs, g = max(tried, key=lambda x: (x[0], x[1]))
        info['ugv_spiral_scores'] = [(round(-f, 3), round(sc, 4)) for sc, f, *_ in tried]
        cands += [finish(dict(c, ugv=((), ()), spiral=(r_spiral, trs)), g, trs, speeds)
                  for c in cands if c['n_near'] == 0]
    # The best team score; among the candidates within one paired standard error of it
    # (sqrt(discordant samples) / N: the scores share their samples), the one whose UAVs
    # find (and UGVs confirm) the most: the UGVs' own share was scored on sketched rides.
    top = max(cands, key=lambda c: (c['score'], -(c['a'] or 0.0)))
    near = [c for c in cands if top['score'] - c['score'] <= math.sqrt(
        np.sum(scorer.w * (top['found'] != c['found'])) * scorer.w.max()) / wsum]
    best = max(near, key=lambda c: (c['uav_found'], c['score']))
    info['candidates'] = [{'band_pct': (c['a'], c['b']), 'passes': c.get('passes', 1),
                           'progress': round(float(c.get('progress', 0.0)), 3),
                           'near_ugvs': c['n_near'],
                           'score': round(c['score'], 4),
                           'uav_score': round(c['uav_score'], 4),
                           'discordant': int(np.sum(top['found'] != c['found'])),
                           'chosen': c is best,
                           'ugv_curves_pct': c['ugv'][0],
                           'ugv_spiral_m': (round(c['spiral'][0], 1) if c.get('spiral')
                                            else None)} for c in cands]
    info['timings_s']['ugv_allocation'] = time.perf_counter() - t2

    # ---- the final plan: the chosen sweeps; the UGVs' rides by the UGV planner
    t3 = time.perf_counter()
    trajectories, ugv_curve, ok, failed = {}, {}, not slow, sorted(slow)
    info['messages'].update(slow)
    for name in slow:
        trajectories[name] = Trajectory([t0, t_end], [s.positions[name]] * 2)
    for name, sim in best['sims'].items():
        trajectories[name] = fit_window(sim.trajectory, t0, t_end)
    grids = None if (terrain is None or terrain.is_flat) else ApproachGrids(terrain)
    if ugvs and best.get('spiral'):
        info['ugv_spiral_m'] = best['spiral'][0]
        info['ugv_curves'] = {'curves_pct': [], 'per_curve': []}
        for u, tr in zip(ugvs, best['spiral'][1]):
            trajectories[u.name] = tr
    elif ugvs:
        pcts, counts = best['ugv']
        slots, _ = assign_slots(curves, terrain, ugvs, t0, pcts, counts, grids=grids)
        probs = [(u.start, t0, UgvCurveOptions(speed_mps=u.speed_mps, radius_m=u.radius_m,
                                               curve_pct=slots[u.name][0], t_end_s=t_end,
                                               join_bearing_rad=slots[u.name][1],
                                               step_s=o.ugv_step_s)) for u in ugvs]
        for u, r in zip(ugvs, plan_ugv_curves(curves, terrain, probs, grids=grids)):
            trajectories[u.name] = fit_window(r.trajectory, t0, t_end)
            ugv_curve[u.name] = float(slots[u.name][0])
            if not r.success:
                ok = False
                failed.append(u.name)
                info['messages'][u.name] = r.message
        info['ugv_curves'] = {'curves_pct': list(pcts), 'per_curve': list(counts)}
    if ugvs and best['sims'] and ok:
        trajectories, info['closers'] = _closers(
            scorer, terrain, grids, trajectories, {n: spd[n] for n in best['sims']},
            {n: rad[n] for n in best['sims']}, vt_max, ugvs, t_end, o,
            centre=ops_for(curves).lkp)
    info['timings_s']['final'] = time.perf_counter() - t3
    info['timings_s']['total'] = time.perf_counter() - clock
    if best['a'] is not None:
        info['uav_band_pct'] = (best['a'], best['b'])
        info['uav_progress'] = {n: round(sim.progress, 3) for n, sim in best['sims'].items()}
    info['score'] = best['score']
    msg = 'ok' if ok else f'plans failed for {", ".join(failed)}: ' + '; '.join(
        info['messages'].get(n, '') for n in failed)
    state = ModelSamples.of(curves, o, ev)
    return TeamPlan('proposed_plus', t0, t_end, trajectories, {}, ugv_curve, ok, msg, info,
                    state)
