"""UAV range planner (paper Section 4.1.1, eqs. 9-14).

A UAV searches the percentiles ``P_start -> P_end`` with equal effort on every curve: it
advances ``dP = C dtheta`` (eq. 10) per angular step, flying at its constant maximum speed,
and each step intercepts the propagating curve ``P0 + dP`` at ``theta0 + dtheta`` by solving
eq. 11 for ``dt``.  ``C`` is found by root finding so that the UAV reaches ``P_end`` exactly at
``t_end``.

Choices the paper leaves open (also in ``docs/planners.md``):

* **Transit.** From an arbitrary start the UAV first flies to the ``P_start`` curve at the
  bearing it can intercept soonest (eq. 11 solved for every bearing of a grid), and starts its
  equal-effort sweep there.  No effort is counted during the transit.
* **Eq. 11.** Along a fixed bearing and percentile the curve table is piecewise linear in
  time, so eq. 11 is a quadratic in ``dt`` inside each time cell; :meth:`CurveOps.
  intercept_time` takes its positive root exactly (``step_solver='exact'``, the default).
  ``step_solver='brentq'`` solves the same equation with :func:`scipy.optimize.brentq` on
  :meth:`IsoCurves.point` for every step (slower; the tests check the two agree).
* **C.** ``T(C)``, the time at which ``P_end`` is reached, decreases with ``C``.  A batch of
  lanes with ``C`` spread around an estimate brackets ``T(C) = t_end``, and
  :func:`scipy.optimize.brentq` then solves it; the last step is shortened so that the UAV
  lands exactly on ``P_end``.
* **Skipping UGV curves.** A band of half-width ``skip_halfwidth_m`` (radial metres, turned
  into percent at the middle of the plan) around each UGV curve is left out of the effort
  coordinate: when the scheduled percentile enters the band it jumps to the band's far edge,
  so the UAV crosses a UGV curve in a single step and spends no effort there.
* **Pseudo-redundant coverage (eqs. 13-14).** The perpendicular component is measured along
  the outward normal of the UAV's current curve over the step (normal to the chord of that
  curve, at the step's start time, between ``theta0`` and ``theta0 + dtheta``: the Monte
  Carlo curves are ragged at the scale of a bearing bin, so the normal at a single point would
  flag a step along the curve as inward); ``l`` is that curve's length.  If the eq. 11 step's component is below ``v_perp_min = 2 r v / l - v_tmax``, the
  heading is set so that it equals ``v_perp_min`` (capped at ``max_normal_fraction * v`` so
  that the UAV still turns) and held until the bearing ``theta0 + dtheta``; planning then
  resumes from the percentile the UAV has actually reached there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wisar_msgs_py.types import Trajectory

from .curveops import TWO_PI, ops_for


@dataclass
class UavRangeOptions:
    """Options of :func:`plan_uav_range`.

    ``speed_mps``: constant flight speed; ``radius_m``: ground detection radius;
    ``t_end_s``: time (s since the target left the LKP) at which ``p_end_pct`` must be
    reached; ``p_start_pct``/``p_end_pct``: the range (percent); ``skip_curves_pct``:
    percentiles searched by UGVs, crossed without effort; ``skip_halfwidth_m``: radial
    half-width of the skipped band (default ``radius_m``); ``target_speed_max_mps``: the
    fastest target speed ``v_tmax`` of eqs. 13-14; ``redundancy_constraint``: apply eq. 14;
    ``max_normal_fraction``: cap of ``v_perp_min / speed``; ``dtheta_rad``: angular step;
    ``transit_bearings``: bearings tried for the transit to ``P_start``; ``time_tol_s``:
    tolerance on reaching ``P_end`` at ``t_end`` (default 1e-3 of the planned duration);
    ``step_solver``: ``'exact'`` or ``'brentq'`` (see the module docstring);
    ``max_steps``: bound on the number of steps of one simulation; ``c_guess``: a prior
    estimate of ``C`` (e.g. from the partition), which narrows the first bracket.
    """

    speed_mps: float
    radius_m: float
    t_end_s: float
    p_start_pct: float = 0.0
    p_end_pct: float = 100.0
    skip_curves_pct: tuple = ()
    skip_halfwidth_m: float | None = None
    target_speed_max_mps: float = 0.0
    redundancy_constraint: bool = True
    max_normal_fraction: float = 0.95
    dtheta_rad: float = TWO_PI / 90
    transit_bearings: int = 180
    time_tol_s: float | None = None
    step_solver: str = 'exact'
    max_steps: int = 200_000
    c_guess: float | None = None

    def validate(self):
        def bad(key, problem):
            raise ValueError(f'UavRangeOptions.{key}: {problem}')
        for key in ('speed_mps', 'radius_m', 'dtheta_rad'):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(key, f'must be a positive number, got {v!r}')
        if not math.isfinite(self.t_end_s):
            bad('t_end_s', f'must be finite, got {self.t_end_s!r}')
        if not 0.0 <= self.p_start_pct < self.p_end_pct <= 100.0:
            bad('p_start_pct', f'must satisfy 0 <= p_start_pct < p_end_pct <= 100, got '
                               f'{self.p_start_pct!r}, {self.p_end_pct!r}')
        if self.target_speed_max_mps < 0:
            bad('target_speed_max_mps', f'must not be negative, got {self.target_speed_max_mps!r}')
        if not 0.0 < self.max_normal_fraction < 1.0:
            bad('max_normal_fraction', f'must lie in (0, 1), got {self.max_normal_fraction!r}')
        if self.step_solver not in ('exact', 'brentq'):
            bad('step_solver', f"must be 'exact' or 'brentq', got {self.step_solver!r}")
        if self.dtheta_rad > math.pi / 4:
            bad('dtheta_rad', f'must be at most pi/4, got {self.dtheta_rad!r}')


@dataclass
class UavRangeResult:
    """Result of :func:`plan_uav_range`.

    ``trajectory``: the timed path from the start (transit included) to ``P_end``;
    ``C``: percent per radian (eq. 10); ``t_reach_s``: arrival on the ``P_start`` curve;
    ``t_finish_s``: time ``P_end`` is reached (``t_end_s`` when the sweep stops at
    ``t_end_s`` within the tolerance short of it); ``theta_rad`` and ``p_pct``: unwrapped bearing
    and percentile of each sweep point (from ``t_reach_s`` on, shape ``(n,)``);
    ``constrained``: bool ``(n,)``, True for the points reached by an eq. 14 step;
    ``v_perp_mps``/``v_perp_min_mps``: the step's outward speed and the bound, ``(n,)``
    (NaN at the first point); ``sweep_start_index``: index in ``trajectory`` of the first
    sweep point; ``evaluations``: simulations run; ``skip_bands_pct``: the skipped bands.
    """

    success: bool
    message: str
    trajectory: Trajectory
    C: float = float('nan')
    t_reach_s: float = float('nan')
    t_finish_s: float = float('nan')
    theta_rad: np.ndarray = field(default_factory=lambda: np.empty(0))
    p_pct: np.ndarray = field(default_factory=lambda: np.empty(0))
    constrained: np.ndarray = field(default_factory=lambda: np.empty(0, bool))
    v_perp_mps: np.ndarray = field(default_factory=lambda: np.empty(0))
    v_perp_min_mps: np.ndarray = field(default_factory=lambda: np.empty(0))
    sweep_start_index: int = 0
    evaluations: int = 0
    skip_bands_pct: tuple = ()

    @property
    def duration_s(self) -> float:
        return self.trajectory.t_end - self.trajectory.t_start


# ---------------------------------------------------------------------------------------------
# Effort coordinate: the percentile axis with the skipped bands removed.

class EffortMap:
    """Maps percentiles to the effort coordinate ``e`` (percent of effort) and back, per lane.

    ``bands``: one tuple of sorted, disjoint ``(lo, hi)`` percent intervals per lane (the
    bands carry no effort).  ``e(P) = P - (skipped width below P)``; ``P(e)`` jumps over a
    band once ``e`` reaches it.  Methods take lane indices ``idx`` (default: all lanes).
    """

    def __init__(self, bands_per_lane):
        L = len(bands_per_lane)
        B = max([len(b) for b in bands_per_lane] + [0])
        self.lo = np.full((L, B), np.inf)
        self.w = np.zeros((L, B))
        for i, bands in enumerate(bands_per_lane):
            for k, (lo, hi) in enumerate(bands):
                self.lo[i, k], self.w[i, k] = lo, hi - lo
        below = np.concatenate([np.zeros((L, 1)), np.cumsum(self.w, axis=1)[:, :-1]], axis=1)
        self.e_at = self.lo - below
        self.empty = B == 0
        self._shared()

    def _shared(self):
        # When every lane has the same bands one sorted lookup serves all lanes.
        L = self.lo.shape[0]
        self.shared = bool(not self.empty and L > 0 and np.all(self.lo == self.lo[:1])
                           and np.all(self.w == self.w[:1]))
        if self.shared:
            self._lo1, self._w1, self._e1 = self.lo[0], self.w[0], self.e_at[0]
            self._cw = np.concatenate([[0.0], np.cumsum(self._w1)])

    def e_of(self, p, idx=slice(None)):
        p = np.asarray(p, float)
        if self.empty:
            return p
        if self.shared:
            w1 = np.where(self._w1 > 0, self._w1, 1.0)
            cov = np.minimum(np.maximum((p[:, None] - self._lo1) / w1, 0.0), 1.0)
            return p - cov @ np.where(self._w1 > 0, self._w1, 0.0)
        lo, w = self.lo[idx], self.w[idx]
        cov = np.minimum(np.maximum((p[:, None] - lo) / np.where(w > 0, w, 1.0), 0.0), 1.0)
        return p - np.sum(np.where(w > 0, cov * w, 0.0), axis=1)

    def p_of(self, e, idx=slice(None)):
        e = np.asarray(e, float)
        if self.empty:
            return e
        if self.shared:
            return e + self._cw[np.searchsorted(self._e1 - 1e-12, e, side='right')]
        return e + np.sum((e[:, None] >= self.e_at[idx] - 1e-12) * self.w[idx], axis=1)


def skip_bands(curves, skip_pct, halfwidth_m, t_mid, p_lo, p_hi):
    """Percent bands ``(lo, hi)`` of radial half-width ``halfwidth_m`` around each skipped
    percentile at time ``t_mid`` (mean over bearings), merged and clipped to
    ``(p_lo, p_hi)``; bands reaching ``p_lo`` or ``p_hi`` are dropped (there is nothing to
    skip to)."""
    bands = []
    # The half-widths in percent depend on the curve and the time only: computed once.
    memo = ops_for(curves).__dict__.setdefault('band_halfwidths', {})
    for pg in sorted(float(p) for p in skip_pct):
        if not p_lo < pg < p_hi:
            continue
        key = (pg, float(halfwidth_m), float(t_mid))
        if key not in memo:
            dp = 0.5
            pa, pb = max(pg - dp, 0.0), min(pg + dp, 100.0)
            drdp = (float(curves.mean_radius(t_mid, pb))
                    - float(curves.mean_radius(t_mid, pa))) / (pb - pa)
            memo[key] = halfwidth_m / drdp if drdp > 1e-9 else 0.0
        w = memo[key]
        lo, hi = pg - w, pg + w
        if hi - lo <= 1e-9 or lo <= p_lo or hi >= p_hi:
            continue
        if bands and lo <= bands[-1][1]:
            bands[-1] = (bands[-1][0], max(bands[-1][1], hi))
        else:
            bands.append((lo, hi))
    return tuple(bands)


# ---------------------------------------------------------------------------------------------
# Lane simulation: many (start, C) sweeps stepped together.

@dataclass
class LaneSpec:
    """Per-lane inputs of :func:`simulate_lanes` (1-D arrays of one length, the lanes), plus
    the lanes' :class:`EffortMap`."""

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    theta: np.ndarray  # unwrapped bearing at the sweep start
    e: np.ndarray  # effort coordinate at the sweep start
    e_end: np.ndarray
    C: np.ndarray
    speed: np.ndarray
    radius: np.ndarray
    vt_max: np.ndarray
    emap: EffortMap

    def take(self, idx) -> 'LaneSpec':
        """The lanes ``idx`` (an index array) as a new spec."""
        em = EffortMap.__new__(EffortMap)
        em.lo, em.w, em.e_at, em.empty = (self.emap.lo[idx], self.emap.w[idx],
                                          self.emap.e_at[idx], self.emap.empty)
        em._shared()
        return LaneSpec(*(getattr(self, f)[idx] for f in
                          ('x', 'y', 't', 'theta', 'e', 'e_end', 'C', 'speed', 'radius',
                           'vt_max')), emap=em)


def _brentq_step(curves, theta1, p1, x0, y0, t0, v):
    """Reference solution of eq. 11 for one lane with scipy's brentq on IsoCurves.point."""
    from scipy.optimize import brentq

    def f(dt):
        pt = curves.point(theta1, t0 + dt, p1)
        return v * dt - math.hypot(pt[0] - x0, pt[1] - y0)

    if f(0.0) >= 0:
        return 0.0
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
        if hi > 1e9:
            return float('nan')
    return brentq(f, 0.0, hi, xtol=1e-10, rtol=1e-12)


LIMIT_EFFORT_RULES = ('batch', 'interpolated')


def _check_limit_effort(rule):
    if rule not in LIMIT_EFFORT_RULES:
        raise ValueError(f"limit_effort: must be 'batch' or 'interpolated', got {rule!r}")


def simulate_lanes(curves, lanes: LaneSpec, *, dtheta: float, t_limit, constraint: bool = True,
                   max_normal_fraction: float = 0.95, record: bool = False,
                   checkpoints_e=None, step_solver: str = 'exact', max_steps: int = 200_000,
                   dp_max: float | None = 1.0, limit_effort: str = 'batch'):
    """Step every lane from its sweep start until it reaches ``e_end`` or ``t_limit``
    (arguments and result as :func:`simulate_lanes_reference`).

    The step loop runs compiled (:func:`.sweep_kernel.run_lanes`, the same arithmetic as the
    reference, lane by lane); the reference runs instead for ``step_solver='brentq'`` and
    for ``checkpoints_e``."""
    if step_solver != 'exact' or checkpoints_e is not None:
        return simulate_lanes_reference(
            curves, lanes, dtheta=dtheta, t_limit=t_limit, constraint=constraint,
            max_normal_fraction=max_normal_fraction, record=record,
            checkpoints_e=checkpoints_e, step_solver=step_solver, max_steps=max_steps,
            dp_max=dp_max, limit_effort=limit_effort)
    from .sweep_kernel import run_lanes

    ops = ops_for(curves)
    em = lanes.emap
    L = lanes.x.size
    f64 = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), (L,)))  # noqa: E731
    (t_finish, steps, x, y, t, th, e, e_limit, rows, counts) = run_lanes(
        *ops.kernel_tables(), f64(lanes.x), f64(lanes.y), f64(lanes.t), f64(lanes.theta),
        f64(lanes.e), f64(lanes.e_end), f64(lanes.C), f64(lanes.speed), f64(lanes.radius),
        f64(lanes.vt_max), f64(t_limit), np.ascontiguousarray(em.lo, float),
        np.ascontiguousarray(em.w, float), np.ascontiguousarray(em.e_at, float),
        not em.empty, float(dtheta), float(dp_max) if dp_max else 0.0, bool(constraint),
        float(max_normal_fraction), bool(record), int(max_steps))
    _check_limit_effort(limit_effort)
    if (limit_effort == 'batch' and L
            and np.all(np.asarray(lanes.e, float) < np.asarray(lanes.e_end, float) - 1e-12)):
        # The lanes that crossed t_limit at the batch's first stop: every lane was still
        # stepping then (see simulate_lanes_reference).
        first = ~np.isnan(e_limit) & (steps == steps.min())
        e_limit[first] = e[first]
    e_limit = np.where(np.isnan(e_limit), e, e_limit)
    out = {'t_finish': t_finish, 'steps': steps, 'x': x, 'y': y, 't': t, 'theta': th, 'e': e,
           'e_at_limit': e_limit}
    if record:
        out['path'] = np.split(rows, np.cumsum(counts)[:-1])
    return out


def simulate_lanes_reference(curves, lanes: LaneSpec, *, dtheta: float, t_limit,
                             constraint: bool = True, max_normal_fraction: float = 0.95,
                             record: bool = False, checkpoints_e=None,
                             step_solver: str = 'exact', max_steps: int = 200_000,
                             dp_max: float | None = 1.0, limit_effort: str = 'batch'):
    """Step every lane from its sweep start until it reaches ``e_end`` or ``t_limit``: the
    plain numpy loop, every lane stepped together (the reference of :func:`simulate_lanes`).

    Each step advances the bearing by ``dtheta`` (less when ``C * dtheta`` would exceed
    ``dp_max`` percent) and the effort coordinate by ``C`` times that (the last step is
    shortened to land on ``e_end``), intercepts the new
    curve point by eq. 11, and applies the eq. 14 check (see the module docstring).

    Returns a dict: ``t_finish`` (L,) time each lane reached ``e_end`` (``inf`` if it reached
    ``t_limit`` first); ``e_at_limit`` (L,) the effort coordinate at ``t_limit`` (``e_end``
    for lanes that finished before): interpolated within the step that crosses ``t_limit``,
    except, with ``limit_effort='batch'`` (the default), in a step that every lane of the
    batch is still taking, where it is the effort at that step's end (the rule the planners
    and the comparison figures were made with: docs/planners.md, "Deviations");
    ``limit_effort='interpolated'`` interpolates in every lane, so a lane gives the same
    alone as in any batch; ``steps`` (L,); with ``record`` also ``path``, a list per lane of
    arrays ``(n, 8)``: t, x, y, theta (unwrapped), p, constrained, v_perp, v_perp_min; with
    ``checkpoints_e`` (L, K) also ``t_cross`` (L, K), the time each lane's effort coordinate
    first reached each of its checkpoints (linear within the step; ``inf`` if never).
    """
    _check_limit_effort(limit_effort)
    ops = ops_for(curves)
    em = lanes.emap
    L = lanes.x.size
    x, y, t = (np.array(lanes.x, float), np.array(lanes.y, float), np.array(lanes.t, float))
    th, e = np.array(lanes.theta, float), np.array(lanes.e, float)
    e_end, C = np.asarray(lanes.e_end, float), np.asarray(lanes.C, float)
    v, rad, vt = (np.asarray(lanes.speed, float), np.asarray(lanes.radius, float),
                  np.asarray(lanes.vt_max, float))
    t_limit = np.broadcast_to(np.asarray(t_limit, float), (L,))
    t_finish = np.full(L, np.inf)
    steps = np.zeros(L, np.int64)
    fin0 = e >= e_end - 1e-12
    t_finish[fin0] = t[fin0]
    active = np.flatnonzero(~fin0)
    t_cross = None
    if checkpoints_e is not None:
        ck = np.asarray(checkpoints_e, float).reshape(L, -1)
        t_cross = np.where(e[:, None] >= ck, t[:, None], np.inf)
    rec_lane, rec_rows = [], []
    if record:
        rec_lane.append(np.arange(L))
        rec_rows.append(np.stack([t, x, y, th, em.p_of(e), np.zeros(L), np.full(L, np.nan),
                                  np.full(L, np.nan)], axis=1))
    nsteps = 0
    all_idx = np.arange(L)
    e_limit = np.full(L, np.nan)
    while active.size and nsteps < max_steps:
        nsteps += 1
        a = active
        full = a.size == L
        sel = slice(None) if full else a
        # Copies: the state arrays are overwritten below while ta and ea are still needed.
        xa, ya, ta, tha, ea = (x[sel].copy(), y[sel].copy(), t[sel].copy(), th[sel].copy(),
                               e[sel].copy())
        Ca, va, eend = C[sel], v[sel], e_end[sel]
        # The angular step, shortened so that no step advances more than dp_max percent.
        # (C = 0, a ride along one curve, has no cap.)
        with np.errstate(divide='ignore'):
            dth0 = (np.minimum(dtheta, np.where(Ca > 0, dp_max / Ca, np.inf)) if dp_max
                    else dtheta)
        e1 = ea + Ca * dth0
        last = e1 >= eend
        dth = np.where(last, (eend - ea) / np.where(Ca > 0, Ca, 1.0), dth0)
        e1 = np.where(last, eend, e1)
        th1 = tha + dth
        p_now = em.p_of(ea, sel)
        p1 = em.p_of(e1, sel)
        if step_solver == 'exact':
            dt, r1 = ops.intercept_time(th1, p1, xa, ya, ta, va, return_radius=True)
            x1 = ops.lkp[0] + r1 * np.cos(th1)
            y1 = ops.lkp[1] + r1 * np.sin(th1)
        else:
            dt = np.array([_brentq_step(curves, th1[i], p1[i], xa[i], ya[i], ta[i], va[i])
                           for i in range(th1.size)])
            x1, y1 = ops.point(th1, ta + dt, p1)
        cons = np.zeros(th1.size, bool)
        vperp = vmin = None
        if constraint:
            # Outward normal of the current curve over the step: the chord of the P0 curve
            # at t0 from theta0 to theta0 + dtheta (the planner moves in chords too).
            # The UAV is on that curve (p_now is the percentile of its position), so the
            # chord starts at its position.
            cx1, cy1 = ops.point(th1, ta, p_now)
            tx, ty = cx1 - xa, cy1 - ya
            tn = np.hypot(tx, ty)
            deg = tn < 1e-9
            tn = np.where(deg, 1.0, tn)
            nx = np.where(deg, np.cos(tha), ty / tn)
            ny = np.where(deg, np.sin(tha), -tx / tn)
            dx, dy = x1 - xa, y1 - ya
            dist = np.hypot(dx, dy)
            dist = np.where(dist > 1e-12, dist, 1.0)
            vperp = va * (dx * nx + dy * ny) / dist
            vmin = 2.0 * rad[sel] * va / np.maximum(ops.length(ta, p_now), 1e-9) - vt[sel]
            vmin_eff = np.minimum(vmin, max_normal_fraction * va)
            cons = vperp < vmin_eff - 1e-9
            if cons.any():
                ci = np.flatnonzero(cons)
                af = vmin_eff[ci] / va[ci]
                sq = np.sqrt(1.0 - af * af)
                hx = nx[ci] * af - ny[ci] * sq  # normal * af + ccw tangent * sqrt(1 - af^2)
                hy = ny[ci] * af + nx[ci] * sq
                c1, s1 = np.cos(th1[ci]), np.sin(th1[ci])
                xr, yr = xa[ci] - ops.lkp[0], ya[ci] - ops.lkp[1]
                den = c1 * hy - s1 * hx
                with np.errstate(divide='ignore', invalid='ignore'):
                    sdist = -(c1 * yr - s1 * xr) / den
                good = np.isfinite(sdist) & (sdist > 0)
                good &= ((xr + sdist * hx) * c1 + (yr + sdist * hy) * s1) > 0
                ci, sdist, hx, hy = ci[good], sdist[good], hx[good], hy[good]
                cons[:] = False
                cons[ci] = True
                if ci.size:
                    x1[ci] = xa[ci] + sdist * hx
                    y1[ci] = ya[ci] + sdist * hy
                    dt[ci] = sdist / va[ci]
                    vperp[ci] = vmin_eff[ci]
                    p_act = ops.percentile_of(x1[ci], y1[ci], ta[ci] + dt[ci])
                    lane_ci = all_idx[sel][ci]
                    e1[ci] = np.maximum(em.e_of(p_act, lane_ci), ea[ci])
        t1 = ta + dt
        done = e1 >= eend - 1e-12
        e1 = np.minimum(e1, eend)
        if t_cross is not None:
            ckk = ck[sel]
            hit = (ea[:, None] < ckk) & (e1[:, None] >= ckk)
            if hit.any():
                w = np.clip((ckk - ea[:, None]) / np.maximum(e1 - ea, 1e-12)[:, None], 0, 1)
                tc = ta[:, None] + w * dt[:, None]
                ii, kk = np.nonzero(hit)
                t_cross[a[ii], kk] = tc[ii, kk]
        x[sel], y[sel], t[sel], th[sel], e[sel] = x1, y1, t1, th1, e1
        steps[sel] += 1
        if record:
            nan = np.full(th1.size, np.nan)
            rec_lane.append(a)
            rec_rows.append(np.stack([t1, x1, y1, th1, em.p_of(e1, sel), cons.astype(float),
                                      nan if vperp is None else vperp,
                                      nan if vmin is None else vmin], axis=1))
        t_finish[a[done]] = t1[done]
        over = t1 >= t_limit[sel]  # finished or not, where the lane stood at t_limit
        if over.any():
            if full and limit_effort == 'batch':
                e_limit[a[over]] = e1[over]
            else:
                w = (t_limit[sel][over] - ta[over]) / np.maximum(dt[over], 1e-12)
                e_limit[a[over]] = ea[over] + np.clip(w, 0.0, 1.0) * (e1[over] - ea[over])
        active = a[~done & ~over]
    e_limit = np.where(np.isnan(e_limit), e, e_limit)
    out = {'t_finish': t_finish, 'steps': steps, 'x': x, 'y': y, 't': t, 'theta': th, 'e': e,
           'e_at_limit': e_limit}
    if record:
        lane_ids = np.concatenate(rec_lane)
        rows = np.concatenate(rec_rows)
        order = np.argsort(lane_ids, kind='stable')  # steps stay in time order per lane
        counts = np.bincount(lane_ids, minlength=L)
        out['path'] = np.split(rows[order], np.cumsum(counts)[:-1])
    if t_cross is not None:
        out['t_cross'] = t_cross
    return out


# ---------------------------------------------------------------------------------------------
# Transit to the start curve and the C estimate.

def sweep_start(curves, t_start_s: float, t_end_s: float, radius_m: float) -> float:
    """When the UAV sweeps of a search from ``t_start_s`` are planned from: ``t_start_s``,
    unless the search starts the moment the person is lost, while the outermost (100 %)
    curve is still within ``radius_m`` of the LKP.  Then every possible position is in sight
    of the LKP, and a sweep planned on curves that have not yet left it would run through its
    whole band without moving; it is planned from the first time the outermost curve reaches
    ``radius_m`` (linear between the table's times), and the UAVs wait at their starts."""
    t0, t_end = float(t_start_s), float(t_end_s)
    th = np.asarray(curves.bearings_rad, float)

    def reach(t):
        return float(np.max(curves.radius(th, float(t), 100.0)))

    if reach(t0) >= radius_m:
        return t0
    ts = np.asarray(curves.times_s, float)
    ts = np.concatenate([[t0], ts[(ts > t0) & (ts < t_end)], [t_end]])
    r = np.array([reach(t) for t in ts])
    k = int(np.argmax(r >= radius_m))
    if r[k] < radius_m:
        return t_end
    w = (radius_m - r[k - 1]) / max(r[k] - r[k - 1], 1e-12)
    return float(ts[k - 1] + w * (ts[k] - ts[k - 1]))


def transit(curves, start_xy, t_start_s, p_pct, speed_mps, n_bearings: int = 180):
    """Fastest interception of the ``p_pct`` curve from ``start_xy`` at ``t_start_s``:
    returns ``(dt_s, theta_rad, (x, y))``.  Eq. 11 is solved for every bearing of a grid of
    ``n_bearings`` and the soonest taken."""
    ops = ops_for(curves)
    th = TWO_PI * np.arange(n_bearings) / n_bearings
    n = th.size
    dt, r = ops.intercept_time(th, np.full(n, float(p_pct)), np.full(n, float(start_xy[0])),
                               np.full(n, float(start_xy[1])), np.full(n, float(t_start_s)),
                               np.full(n, float(speed_mps)), return_radius=True)
    k = int(np.nanargmin(dt))
    return (float(dt[k]), float(th[k]),
            (float(ops.lkp[0] + r[k] * math.cos(th[k])), float(ops.lkp[1] + r[k] * math.sin(th[k]))))


def estimate_C(curves, e_span, p_lo, p_hi, t0, t1, speed, radius, vt_max=0.0):
    """Rough ``C`` (percent per radian) for a sweep of ``e_span`` effort percent from
    ``p_lo`` to ``p_hi`` between ``t0`` and ``t1``: angle ~ integral of v / r over time."""
    if t1 <= t0:
        return np.inf
    ts = np.linspace(t0, t1, 41)
    ps = np.linspace(p_lo, p_hi, 41)
    # Below the radius where eq. 14 stops binding the UAV moves out rather than round.
    r_min = max(radius, 1.0, radius * speed / (math.pi * vt_max) if vt_max > 0 else 0.0)
    r = np.maximum(np.asarray(curves.mean_radius(ts, ps), float), r_min)
    angle = np.trapezoid(speed / r, ts)
    return e_span / max(angle, 1e-9)


# ---------------------------------------------------------------------------------------------
# The planner.

@dataclass
class _Problem:
    options: UavRangeOptions
    start: tuple
    t0: float
    hold: Trajectory
    result: UavRangeResult | None = None
    bands: tuple = ()
    e0: float = 0.0
    e_end: float = 0.0
    t_r: float = 0.0
    xy_r: tuple = (0.0, 0.0)
    th_r: float = 0.0
    tol: float = 0.0
    t_limit: float = 0.0
    cache: dict = field(default_factory=dict)
    paths: dict = field(default_factory=dict)
    bracket: tuple | None = None
    early: float | None = None
    duration: float = 1.0
    evaluations: int = 0


def plan_uav_range(curves, start_xy, t_start_s: float, options: UavRangeOptions,
                   ) -> UavRangeResult:
    """Plan one UAV's equal-effort sweep of ``options.p_start_pct -> p_end_pct``.

    ``curves``: an :class:`IsoCurves`; ``start_xy``: the UAV's position (m, map frame) at
    ``t_start_s``.  Returns a :class:`UavRangeResult`; on failure (the range cannot be reached
    or finished by ``t_end_s``) ``success`` is False, the message says why, and the
    trajectory is the best attempt (or the start point held until ``t_end_s``).
    """
    return plan_uav_ranges(curves, [(start_xy, t_start_s, options)])[0]


def plan_uav_ranges(curves, problems) -> list[UavRangeResult]:
    """Plan several independent UAV sweeps at once (``problems``: a list of
    ``(start_xy, t_start_s, UavRangeOptions)``); the lanes of all of them are simulated
    together and ``C`` is solved for all of them by one vectorised bracketing root finder
    (:func:`scipy.optimize.elementwise.find_root`).  Same results as calling
    :func:`plan_uav_range` on each."""
    from scipy.optimize.elementwise import find_root

    ops = ops_for(curves)
    probs: list[_Problem] = []
    for start_xy, t_start_s, o in problems:
        o.validate()
        start = (float(start_xy[0]), float(start_xy[1]))
        t0 = float(t_start_s)
        pr = _Problem(o, start, t0, Trajectory([t0, max(o.t_end_s, t0 + 1e-3)], [start, start]))
        probs.append(pr)
        if o.speed_mps <= ops.growth_max_mps:
            pr.result = UavRangeResult(False, f'speed_mps {o.speed_mps:g} does not exceed the '
                                              f'curves\' growth rate {ops.growth_max_mps:.3g} m/s',
                                       pr.hold)
            continue
        if o.t_end_s <= t0:
            pr.result = UavRangeResult(False, f't_end_s {o.t_end_s:g} is not after the start '
                                              f'{t0:g}', pr.hold)
            continue
        half = o.radius_m if o.skip_halfwidth_m is None else float(o.skip_halfwidth_m)
        pr.bands = skip_bands(curves, o.skip_curves_pct, half, 0.5 * (t0 + o.t_end_s),
                              o.p_start_pct, o.p_end_pct)
        em = EffortMap([pr.bands])
        pr.e0 = float(em.e_of(np.array([o.p_start_pct]))[0])
        pr.e_end = float(em.e_of(np.array([o.p_end_pct]))[0])
        dt_tr, th_tr, xy_tr = transit(curves, start, t0, o.p_start_pct, o.speed_mps,
                                      o.transit_bearings)
        if not math.isfinite(dt_tr):
            pr.result = UavRangeResult(False, 'could not intercept the start curve', pr.hold)
            continue
        if dt_tr < 1e-6:
            off = math.hypot(start[0] - ops.lkp[0], start[1] - ops.lkp[1]) > 1e-9
            pr.t_r, pr.xy_r = t0, start
            pr.th_r = float(curves.bearing_of(np.asarray(start))) if off else th_tr
        else:
            pr.t_r, pr.xy_r, pr.th_r = t0 + dt_tr, xy_tr, th_tr
        if pr.t_r >= o.t_end_s:
            # Too late to sweep: fly towards the start curve until t_end all the same.
            w = (o.t_end_s - t0) / max(pr.t_r - t0, 1e-9)
            end = (start[0] + w * (pr.xy_r[0] - start[0]), start[1] + w * (pr.xy_r[1] - start[1]))
            pr.result = UavRangeResult(False, f'the {o.p_start_pct:g}% curve is reached only at '
                                              f'{pr.t_r:.0f} s, after t_end_s {o.t_end_s:g}',
                                       Trajectory([t0, o.t_end_s], [start, end]))
            continue
        duration = o.t_end_s - pr.t_r
        pr.tol = o.time_tol_s if o.time_tol_s is not None else max(1e-3 * duration, 1e-3)
        pr.t_limit = o.t_end_s
        pr.duration = duration
    live = [pr for pr in probs if pr.result is None]
    if not live:
        return [pr.result for pr in probs]

    def run(items, record):
        """Simulate lanes ``items`` = [(problem, C), ...] until ``t_end``; fills the problems'
        caches with ``(t_finish, e at t_end)``."""
        lanes = _lanes([(pr, C) for pr, C in items])
        o0 = items[0][0].options
        res = simulate_lanes(curves, lanes, dtheta=o0.dtheta_rad,
                             t_limit=np.array([pr.t_limit for pr, _ in items]),
                             constraint=o0.redundancy_constraint,
                             max_normal_fraction=o0.max_normal_fraction, record=record,
                             step_solver=o0.step_solver, max_steps=o0.max_steps)
        for m, (pr, C) in enumerate(items):
            pr.cache[float(C)] = (float(res['t_finish'][m]), float(res['e_at_limit'][m]))
            pr.evaluations += 1
            if record:
                pr.paths[float(C)] = res['path'][m]

    def resid(pr, C):
        """Monotone in C, zero when P_end is reached exactly at t_end: the effort still
        missing at t_end (< 0), or the time to spare, in effort units (>= 0)."""
        T, e_lim = pr.cache[float(C)]
        if math.isfinite(T) and T <= pr.options.t_end_s:
            return (pr.options.t_end_s - T) / pr.duration * (pr.e_end - pr.e0)
        return e_lim - pr.e_end

    # Group problems whose stepping options agree (they share one simulation).
    groups: dict[tuple, list[_Problem]] = {}
    for pr in live:
        o = pr.options
        key = (o.dtheta_rad, o.redundancy_constraint, o.max_normal_fraction, o.step_solver,
               o.max_steps)
        groups.setdefault(key, []).append(pr)
    for group in groups.values():
        # 1. Bracket the root with a spread of C around an estimate.
        grids = {}
        for pr in group:
            o = pr.options
            C0 = (o.c_guess if o.c_guess else
                  estimate_C(curves, pr.e_end - pr.e0, o.p_start_pct, o.p_end_pct, pr.t_r,
                             o.t_end_s, o.speed_mps, o.radius_m, o.target_speed_max_mps))
            # The estimate falls 0-25 % short of the root in the paper's searches (it ignores
            # the radial motion), a prior guess is closer still.
            grids[id(pr)] = C0 * (2.0 ** np.array([-0.25, -0.1, 0.0, 0.1, 0.25]) if o.c_guess
                                  else 2.0 ** np.array([-0.2, 0.0, 0.15, 0.3, 0.45]))
        todo = list(group)
        for _ in range(10):
            if not todo:
                break
            items = [(pr, float(c)) for pr in todo for c in grids[id(pr)]
                     if float(c) not in pr.cache]
            if items:
                run(items, record=False)
            nxt = []
            for pr in todo:
                Cs = np.array(sorted(pr.cache))
                R = np.array([resid(pr, c) for c in Cs])
                short = R < 0  # C too small
                pair = np.flatnonzero(short[:-1] & ~short[1:])
                if pair.size:
                    k = int(pair[-1])
                    pr.bracket = (float(Cs[k]), float(Cs[k + 1]))
                elif short.all():
                    grids[id(pr)] = Cs[-1] * 2.0 ** np.linspace(0.5, 3.5, 7)
                    nxt.append(pr)
                else:
                    # Smaller C should take longer; when it no longer does, eq. 14 forces the
                    # sweep outward whatever C is and the range is done before t_end.
                    T = np.array([pr.cache[c][0] for c in Cs])
                    if Cs.size >= 12 and T[0] - T[6] < max(pr.tol, 1.0):
                        pr.early = float(Cs[int(np.argmax(T))])
                        continue
                    grids[id(pr)] = Cs[0] * 2.0 ** np.linspace(-3.5, -0.5, 7)
                    nxt.append(pr)
            todo = nxt
        for pr in group:
            if pr.early is not None and pr.result is None:
                C = pr.early
                if C not in pr.paths:
                    run([(pr, C)], record=True)
                pr.result = _result(pr, True, '', C, ride_until=pr.options.t_end_s,
                                    curves=curves)
        # 2. Solve resid(C) = 0 for every bracketed problem together.
        solve = [pr for pr in group if pr.bracket is not None and pr.result is None]
        if solve:
            def f(logC, which):
                logC = np.atleast_1d(logC)
                which = np.broadcast_to(np.atleast_1d(which), logC.shape)
                flat_c, flat_w = np.exp(logC.ravel()), which.ravel().astype(int)
                need = [(solve[w], float(c)) for c, w in zip(flat_c, flat_w)
                        if float(c) not in solve[w].cache]
                if need:
                    run(need, record=True)
                out = np.array([resid(solve[w], c) for c, w in zip(flat_c, flat_w)])
                return out.reshape(logC.shape)

            lo = np.log([pr.bracket[0] for pr in solve])
            hi = np.log([pr.bracket[1] for pr in solve])
            fat = min(pr.tol / pr.duration * (pr.e_end - pr.e0) for pr in solve)
            root = find_root(f, (lo, hi), args=(np.arange(len(solve)),),
                             tolerances=dict(fatol=0.5 * fat, xatol=1e-12, xrtol=1e-12),
                             maxiter=60)
            for m, pr in enumerate(solve):
                cands = [float(np.exp(root.x[m])), float(np.exp(root.bracket[0][m])),
                         float(np.exp(root.bracket[1][m]))]
                # Prefer a sweep that ends on P_end (not one cut short at t_end).
                scale = pr.duration / max(pr.e_end - pr.e0, 1e-12)
                done = [c for c in cands if c in pr.cache and 0 <= resid(pr, c) * scale <= pr.tol]
                C = min(done, key=lambda c: resid(pr, c)) if done else cands[0]
                if C not in pr.paths:
                    run([(pr, C)], record=True)
                T, e_lim = pr.cache[C]
                miss = abs(resid(pr, C)) / max(pr.e_end - pr.e0, 1e-12) * pr.duration
                ok = miss <= pr.tol
                msg = 'ok' if ok else (f'misses the end percentile at t_end by about '
                                       f'{miss:.1f} s')
                pr.result = _result(pr, ok, msg, C)
        for pr in group:
            if pr.result is None:
                o = pr.options
                Cbest = min(pr.cache, key=lambda c: abs(resid(pr, c)))
                if Cbest not in pr.paths:
                    run([(pr, Cbest)], record=True)
                p_reached = float(EffortMap([pr.bands]).p_of(
                    np.array([max(pr.cache[c][1] for c in pr.cache)]))[0])
                pr.result = _result(pr, False, f'cannot sweep {o.p_start_pct:g}-'
                                               f'{o.p_end_pct:g}% by {o.t_end_s:g} s (reaches '
                                               f'{p_reached:.1f}% at most)', Cbest)
    return [pr.result for pr in probs]


def _lanes(items) -> LaneSpec:
    n = len(items)
    arr = {k: np.empty(n) for k in ('x', 'y', 't', 'theta', 'e', 'e_end', 'C', 'speed',
                                     'radius', 'vt_max')}
    bands = []
    for m, (pr, C) in enumerate(items):
        o = pr.options
        arr['x'][m], arr['y'][m] = pr.xy_r
        arr['t'][m], arr['theta'][m] = pr.t_r, pr.th_r
        arr['e'][m], arr['e_end'][m], arr['C'][m] = pr.e0, pr.e_end, C
        arr['speed'][m], arr['radius'][m] = o.speed_mps, o.radius_m
        arr['vt_max'][m] = o.target_speed_max_mps
        bands.append(pr.bands)
    return LaneSpec(**arr, emap=EffortMap(bands))


def strictly_timed(rows, tol: float = 1e-9):
    """The rows of a recorded path ``(n, >= 3)`` whose time (column 0) is later than every
    earlier row's by more than ``tol``: zero-length steps (a sweep that stands on a curve
    which no longer grows, past the end of the curve table, or on curves that have not left
    the LKP yet, in a search that starts when the person is lost) would otherwise repeat a
    time."""
    rows = np.asarray(rows)
    if rows.shape[0] < 2:
        return rows
    t = rows[:, 0]
    prev_max = np.maximum.accumulate(np.concatenate([[-np.inf], t[:-1]]))
    return rows[t > prev_max + tol]


def _result(pr: _Problem, ok: bool, msg: str, C: float, ride_until=None, curves=None,
            ) -> UavRangeResult:
    path = pr.paths[C]
    if ride_until is not None:
        # The sweep ended early: ride the end curve (dP = 0, eq. 11 each step) until t_end.
        last = path[-1]
        o = pr.options
        e_last = pr.e_end
        lanes = LaneSpec(*(np.array([v]) for v in (last[1], last[2], last[0], last[3], e_last,
                                                    e_last + 1.0, 0.0, o.speed_mps,
                                                    o.radius_m, o.target_speed_max_mps)),
                         emap=EffortMap([pr.bands]))
        res = simulate_lanes(curves, lanes, dtheta=o.dtheta_rad, t_limit=ride_until,
                             constraint=False, record=True, step_solver=o.step_solver,
                             max_steps=o.max_steps)
        full = strictly_timed(res['path'][0])
        ride = full[1:][full[1:, 0] < ride_until - 1e-9]
        end_xy = Trajectory(full[:, 0], full[:, 1:3]).position_at(ride_until)
        end_th = float(np.interp(ride_until, full[:, 0], full[:, 3]))
        ride = np.concatenate([ride, [[ride_until, end_xy[0], end_xy[1], end_th, last[4],
                                       0.0, np.nan, np.nan]]])
        msg = (f'the {o.p_start_pct:g}-{o.p_end_pct:g}% sweep ends at {path[-1, 0]:.0f} s '
               f'(eq. 14 keeps it moving out); it rides the {o.p_end_pct:g}% curve until '
               f'{ride_until:g} s')
        t_fin = float(path[-1, 0])
        path = np.concatenate([path, ride])
    else:
        t_fin = float(pr.cache[C][0])
        if not math.isfinite(t_fin):  # stopped at t_end within tolerance of P_end
            t_fin = float(pr.options.t_end_s)
    path = strictly_timed(path)
    ts, xy = path[:, 0], path[:, 1:3]
    parts = []
    if pr.t_r > pr.t0 + 1e-9:
        parts.append(Trajectory([pr.t0], [pr.start]))
    parts.append(Trajectory(ts, xy))
    traj = Trajectory.concatenate(parts) if len(parts) > 1 else parts[0]
    return UavRangeResult(
        success=ok, message=msg, trajectory=traj, C=float(C), t_reach_s=float(pr.t_r),
        t_finish_s=t_fin, theta_rad=path[:, 3], p_pct=path[:, 4],
        constrained=path[:, 5] > 0.5, v_perp_mps=path[:, 6], v_perp_min_mps=path[:, 7],
        sweep_start_index=len(traj) - len(ts), evaluations=pr.evaluations,
        skip_bands_pct=pr.bands)
