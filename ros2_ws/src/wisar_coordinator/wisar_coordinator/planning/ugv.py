"""UGV search planning (paper Section 4.1.2, eqs. 15-19).

Three sub-problems:

1. **Curve selection** (eq. 15): how many curves ``n`` and which percentiles.  For ``n``
   curves the percentiles are the mid-quantiles ``100 (j - 0.5) / n`` (the paper's 5-curve
   example is 10/30/50/70/90).  Each candidate ``n`` is planned in full and scored on samples
   of the motion model by ``B = w_T (0.5 T_n + 0.5 E_n) + w_S S_n`` (see
   :func:`select_curves` for the three metrics); the ``n`` of least ``B`` is chosen.
2. **UGVs per curve** (eq. 16): ``n_gj = floor(n_g l_j / l_total + 0.5)``
   (:func:`ugvs_per_curve`); when rounding makes the counts miss ``n_g`` they are repaired by
   largest remainders (:func:`balance_counts`), and curves left with no UGV are dropped.
3. **Trajectories** (eqs. 17-19, :func:`plan_ugv_curve`): from any start the UGV first takes
   the fastest path to its curve (straight on flat open ground, else the grid shortest path
   of :mod:`.gridpath`), joining it at a given bearing (its slot) or, by default, at the
   point it can reach soonest.  It then rides the propagating curve counter-clockwise: every
   ``step_s`` it solves eq. 18 for the bearing ``theta`` at which it arrives on the curve just
   in time, moving at its terrain-dependent speed (evaluated at its position along the
   heading, eq. 17), on a bracket found by a counter-clockwise scan from its own bearing:
   the first crossing is the nearest solution in the counter-clockwise direction.  The
   root is found by the secant method (:func:`scipy.optimize.newton`) from the bracket's
   linear estimate, or, where that fails or leaves the bracket, by
   :func:`scipy.optimize.elementwise.find_root` on the bracket.  When the step would cross
   an obstacle the UGV takes the grid shortest path to the first free point of the curve
   past the blocked stretch, the one it can reach soonest (iterating on the curve's
   motion), and rides on from there.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from wisar_msgs_py.terrain import ugv_slope_factor
from wisar_msgs_py.types import Trajectory

from .curveops import TWO_PI, ops_for
from .gridpath import GridPlanner, segments_free

#: Fraction of a revolution between the slot offsets of successive curves (golden ratio), so
#: that UGVs on neighbouring curves do not line up.
SLOT_STAGGER = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass
class UgvCurveOptions:
    """Options of :func:`plan_ugv_curve`.

    ``speed_mps``: flat-ground top speed; ``radius_m``: detection radius; ``curve_pct``: the
    curve ridden; ``t_end_s``: end of the plan (s since the target left the LKP);
    ``join_bearing_rad``: bearing at which to join the curve (None: the soonest point);
    ``step_s``: time step of the curve ride; ``approach_resolution_m``: cell size of the
    approach grid (default the larger of 40 m and the terrain's cell);
    ``detour_resolution_m``: cell size of obstacle detours (default the terrain's);
    ``max_detour_rad``: longest blocked stretch of curve searched for a rejoin point;
    ``on_curve_tol_m``: a start this close to the curve skips the approach.
    """

    speed_mps: float
    radius_m: float
    curve_pct: float
    t_end_s: float
    join_bearing_rad: float | None = None
    step_s: float = 20.0
    approach_resolution_m: float | None = None
    detour_resolution_m: float | None = None
    max_detour_rad: float = math.pi
    on_curve_tol_m: float = 1.0

    def validate(self):
        def bad(key, problem):
            raise ValueError(f'UgvCurveOptions.{key}: {problem}')
        for key in ('speed_mps', 'radius_m', 'step_s'):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(key, f'must be a positive number, got {v!r}')
        if not 0.0 <= self.curve_pct <= 100.0:
            bad('curve_pct', f'must lie in [0, 100], got {self.curve_pct!r}')
        if not math.isfinite(self.t_end_s):
            bad('t_end_s', f'must be finite, got {self.t_end_s!r}')


@dataclass
class UgvCurveResult:
    """Result of :func:`plan_ugv_curve`: ``trajectory`` from the start to ``t_end_s``;
    ``t_join_s``/``join_xy``: where the approach reaches the curve; ``on_curve``: bool per
    trajectory point, True for points placed on the curve by eq. 18 (or a rejoin);
    ``detours``: ``(t_start_s, t_end_s)`` of each obstacle detour; ``approach_s``."""

    success: bool
    message: str
    trajectory: Trajectory
    t_join_s: float = float('nan')
    join_xy: tuple = (float('nan'), float('nan'))
    on_curve: np.ndarray = field(default_factory=lambda: np.empty(0, bool))
    detours: list = field(default_factory=list)
    approach_s: float = float('nan')


# ---------------------------------------------------------------------------------------------
# Eq. 16 and slots

def ugvs_per_curve(n_ugvs: int, lengths_m) -> np.ndarray:
    """Eq. 16: ``n_gj = floor(n_g l_j / l_total + 0.5)`` for each curve (int array)."""
    lengths = np.asarray(lengths_m, float)
    total = float(lengths.sum())
    if not total > 0:
        raise ValueError('lengths_m: the curves must have a positive total length')
    return np.floor(int(n_ugvs) * lengths / total + 0.5).astype(int)


def balance_counts(n_ugvs: int, lengths_m) -> np.ndarray:
    """Eq. 16, repaired to add up to ``n_ugvs``: UGVs are removed from the curves whose
    eq. 16 share was rounded up most, or added to those rounded down most."""
    lengths = np.asarray(lengths_m, float)
    share = int(n_ugvs) * lengths / lengths.sum()
    counts = ugvs_per_curve(n_ugvs, lengths)
    rem = share - counts  # positive: rounded down
    while counts.sum() > n_ugvs:
        k = int(np.argmin(np.where(counts > 0, rem, np.inf)))
        counts[k] -= 1
        rem[k] += 1
    while counts.sum() < n_ugvs:
        k = int(np.argmax(rem))
        counts[k] += 1
        rem[k] -= 1
    return counts


def mid_quantiles(n: int) -> np.ndarray:
    """The ``n`` curve percentiles ``100 (j - 0.5) / n``, ``j = 1..n``."""
    return 100.0 * (np.arange(1, n + 1) - 0.5) / n


def curve_slots(curves_pct, per_curve):
    """Slots ``(percentile, bearing)`` for ``per_curve[j]`` UGVs on ``curves_pct[j]``, evenly
    spaced in bearing, each curve's offset staggered by :data:`SLOT_STAGGER` of a turn.
    Returns a list in curve order."""
    slots = []
    for j, (p, n) in enumerate(zip(curves_pct, per_curve)):
        off = TWO_PI * ((j * SLOT_STAGGER) % 1.0)
        for k in range(int(n)):
            slots.append((float(p), float((off + TWO_PI * k / n) % TWO_PI)))
    return slots


# ---------------------------------------------------------------------------------------------
# Approach: the fastest way onto a curve

def _flat(terrain) -> bool:
    return terrain is None or terrain.is_flat


#: Obstacle detours' grid windows are rounded out to multiples of this (m), so that the rides
#: passing one obstacle share a grid (:meth:`ApproachGrids.detour_grid`).
DETOUR_WINDOW_M = 200.0


class ApproachGrids:
    """Grid planners shared by the approaches of one planning call (one per UGV speed and
    window), so that UGVs leaving the same place share one Dijkstra run; and the grids of
    its obstacle detours."""

    def __init__(self, terrain, resolution_m=None):
        self.terrain = terrain
        self.res = resolution_m or max(40.0, terrain.resolution_m)
        self._grids: dict = {}
        self._detours: dict = {}

    def grid(self, speed, bbox) -> GridPlanner:
        # Windows are rounded out to 1 km so that nearby requests share one grid.
        q = 1000.0
        key = (float(speed), math.floor(bbox[0] / q), math.ceil(bbox[1] / q),
               math.floor(bbox[2] / q), math.ceil(bbox[3] / q))
        for k, g in self._grids.items():
            if k[0] == key[0] and k[1] <= key[1] and k[2] >= key[2] and k[3] <= key[3] \
                    and k[4] >= key[4]:
                return g
        g = GridPlanner(self.terrain, speed, (key[1] * q, key[2] * q, key[3] * q, key[4] * q),
                        self.res)
        self._grids[key] = g
        return g

    def detour_grid(self, speed, bbox, resolution_m) -> GridPlanner:
        """The grid of an obstacle detour: ``bbox`` rounded out to :data:`DETOUR_WINDOW_M`,
        at ``resolution_m``.  The UGVs (and the candidates of eq. 15) that pass the same
        obstacle share it, and the Dijkstra runs from the same cell."""
        q = DETOUR_WINDOW_M
        key = (float(speed), float(resolution_m), math.floor(bbox[0] / q),
               math.ceil(bbox[1] / q), math.floor(bbox[2] / q), math.ceil(bbox[3] / q))
        g = self._detours.get(key)
        if g is None:
            g = GridPlanner(self.terrain, speed, (key[2] * q, key[3] * q, key[4] * q,
                                                  key[5] * q), resolution_m)
            self._detours[key] = g
        return g


def _approach_window(curves, start, t0, pcts, speed):
    """The grid window of a UGV's approaches from ``start`` at ``t0`` to the curves
    ``pcts``: the LKP's disk out to the farthest of those curves at twice the UGV's rough
    time to it, plus 600 s, and the start, with a 600 m margin.  All the curves at once
    (elementwise radii, so the same window as one curve at a time)."""
    ops = ops_for(curves)
    th = TWO_PI * np.arange(72) / 72
    p = np.atleast_1d(np.asarray(pcts, float))[:, None]
    d = ops.radius(th[None, :], np.full(p.shape, float(t0)), p).max(axis=1)
    est = (d + math.hypot(start[0] - ops.lkp[0], start[1] - ops.lkp[1])) / speed
    far = ops.radius(th[None, :], (float(t0) + 2 * est + 600)[:, None], p)
    r_out = float(far.max(initial=0.0))
    m = 600.0
    cx, cy = ops.lkp
    return (min(cx - r_out, start[0]) - m, max(cx + r_out, start[0]) + m,
            min(cy - r_out, start[1]) - m, max(cy + r_out, start[1]) + m)


def approach_times(curves, terrain, start_xy, t0_s, speed_mps, targets, *, grids=None,
                   iterations: int = 6):
    """Time (s) for a UGV at ``start_xy`` at ``t0_s`` to reach each target
    ``(percentile, bearing)``'s moving curve point: the fixed point of
    ``tau = T(x_c(bearing, t0 + tau, p))`` with ``T`` the travel time (straight line on flat
    open ground, else the grid).  Returns ``(tau (k,), points (k, 2))``; ``inf`` where
    unreachable."""
    ops = ops_for(curves)
    tg = np.asarray(targets, float).reshape(-1, 2)
    p, th = tg[:, 0], tg[:, 1]
    k = p.size
    start = (float(start_xy[0]), float(start_xy[1]))
    if _flat(terrain):
        tau, r = ops.intercept_time(th, p, np.full(k, start[0]), np.full(k, start[1]),
                                    np.full(k, float(t0_s)), np.full(k, float(speed_mps)),
                                    return_radius=True)
        pts = np.stack([ops.lkp[0] + r * np.cos(th), ops.lkp[1] + r * np.sin(th)], axis=-1)
        return tau, pts
    grids = grids or ApproachGrids(terrain)
    g = grids.grid(speed_mps, _approach_window(curves, start, t0_s, np.unique(p), speed_mps))
    tau = np.zeros(k)
    # Each target iterates until its own time moves by less than 0.05 s (or turns out
    # unreachable), so a target's time does not depend on the others computed with it.
    todo = np.arange(k)
    for _ in range(iterations):
        x, y = ops.point(th[todo], t0_s + tau[todo], p[todo])
        new = g.time_to(start, np.stack([x, y], axis=-1))
        done = ~np.isfinite(new) | (np.abs(new - tau[todo]) < 0.05)
        tau[todo] = new
        todo = todo[~done]
        if not todo.size:
            break
    x, y = ops.point(th, t0_s + np.where(np.isfinite(tau), tau, 0.0), p)
    return tau, np.stack([x, y], axis=-1)


# ---------------------------------------------------------------------------------------------
# The ride (eqs. 17-19), many UGVs at once

@dataclass
class _Lane:
    options: UgvCurveOptions
    start: tuple
    t0: float
    ts: list = field(default_factory=list)
    xs: list = field(default_factory=list)
    on: list = field(default_factory=list)
    detours: list = field(default_factory=list)
    t_join: float = float('nan')
    join_xy: tuple = (float('nan'), float('nan'))
    approach_s: float = float('nan')
    ok: bool = True
    message: str = 'ok'
    riding: bool = True

    def add(self, t, xy, on):
        self.ts.append(float(t))
        self.xs.append((float(xy[0]), float(xy[1])))
        self.on.append(bool(on))


def plan_ugv_curve(curves, terrain, start_xy, t_start_s: float, options: UgvCurveOptions,
                   ) -> UgvCurveResult:
    """Plan one UGV: the fastest path from ``start_xy`` (at ``t_start_s``) onto its curve,
    then the counter-clockwise ride of eq. 18 until ``options.t_end_s``.  ``terrain`` may be
    None (flat open ground)."""
    return plan_ugv_curves(curves, terrain, [(start_xy, t_start_s, options)])[0]


def plan_ugv_curves(curves, terrain, problems, *, grids=None) -> list[UgvCurveResult]:
    """Plan several UGVs (``problems``: list of ``(start_xy, t_start_s, UgvCurveOptions)``);
    their rides are stepped together, one vectorised root finding per step."""
    ops = ops_for(curves)
    grids = grids or (None if _flat(terrain) else ApproachGrids(
        terrain, next((o.approach_resolution_m for _, _, o in problems
                       if o.approach_resolution_m), None)))
    lanes: list[_Lane] = []
    for start_xy, t_start_s, o in problems:
        o.validate()
        start = (float(start_xy[0]), float(start_xy[1]))
        ln = _Lane(o, start, float(t_start_s))
        lanes.append(ln)
        ln.add(ln.t0, start, False)
        if o.t_end_s <= ln.t0:
            ln.ok, ln.message, ln.riding = False, (f't_end_s {o.t_end_s:g} is not after the '
                                                   f'start {ln.t0:g}'), False
            continue
        if not _flat(terrain) and not terrain.traversable(np.asarray(start)):
            ln.ok, ln.message, ln.riding = False, 'the start lies inside an obstacle', False
            continue
        _approach(curves, terrain, ln, grids)
    _ride(curves, terrain, [ln for ln in lanes if ln.riding], grids)
    out = []
    for ln in lanes:
        if ln.ts[-1] < ln.options.t_end_s - 1e-9:
            ln.add(ln.options.t_end_s, ln.xs[-1], False)
        traj = Trajectory.concatenate([Trajectory(ln.ts, ln.xs)])
        keep = np.concatenate([[True], np.diff(np.asarray(ln.ts)) > 1e-9])
        out.append(UgvCurveResult(ln.ok, ln.message, traj, ln.t_join, ln.join_xy,
                                  np.asarray(ln.on, bool)[keep][:len(traj)], ln.detours,
                                  ln.approach_s))
    return out


def _approach(curves, terrain, ln: _Lane, grids):
    o = ln.options
    ops = ops_for(curves)
    th_own = float(curves.bearing_of(np.asarray(ln.start)))
    r_own = float(ops.radius(np.array([th_own]), np.array([ln.t0]), np.array([o.curve_pct]))[0])
    d_own = math.hypot(ln.start[0] - ops.lkp[0], ln.start[1] - ops.lkp[1])
    if o.join_bearing_rad is None and abs(d_own - r_own) <= o.on_curve_tol_m:
        ln.t_join, ln.join_xy, ln.approach_s = ln.t0, ln.start, 0.0
        return
    if o.join_bearing_rad is None:
        th = TWO_PI * np.arange(180) / 180
    else:
        th = np.array([float(o.join_bearing_rad) % TWO_PI])
        if not _flat(terrain):
            # A join point inside an obstacle moves counter-clockwise to the next free one.
            cand = th[0] + np.linspace(0.0, math.pi, 181)
            x, y = ops.point(cand, np.full(cand.size, ln.t0), np.full(cand.size, o.curve_pct))
            free = terrain.traversable(np.stack([x, y], axis=-1))
            if free.any():
                th = cand[np.argmax(free)][None]
    tau, pts = approach_times(curves, terrain, ln.start, ln.t0, o.speed_mps,
                              np.stack([np.full(th.size, o.curve_pct), th], axis=-1),
                              grids=grids)
    if not np.isfinite(tau).any():
        ln.ok, ln.message, ln.riding = False, f'cannot reach the {o.curve_pct:g}% curve', False
        return
    k = int(np.nanargmin(np.where(np.isfinite(tau), tau, np.nan)))
    t_join = ln.t0 + float(tau[k])
    goal = pts[k]
    if t_join >= o.t_end_s:
        # Not there before the end: head for it and stop at t_end.
        t_join = o.t_end_s
    if _flat(terrain):
        if float(tau[k]) > 0:
            f = min(1.0, (t_join - ln.t0) / float(tau[k]))
            ln.add(t_join, (ln.start[0] + f * (goal[0] - ln.start[0]),
                            ln.start[1] + f * (goal[1] - ln.start[1])), True)
    else:
        g = grids.grid(o.speed_mps, _approach_window(curves, ln.start, ln.t0, [o.curve_pct],
                                                     o.speed_mps))
        xy, dt = g.path(ln.start, goal)
        # Grid times, stretched onto the fixed-point arrival time; never squeezed: where the
        # path to the point takes longer (by up to the fixed point's tolerance) the UGV
        # arrives when the path gets it there.
        arrive = max(float(tau[k]), float(dt[-1]))
        scale = arrive / dt[-1] if dt[-1] > 0 else 1.0
        t_join = min(ln.t0 + arrive, o.t_end_s)
        for pxy, pdt in zip(xy[1:], dt[1:]):
            tt = ln.t0 + pdt * scale
            if tt >= t_join - 1e-9:
                break
            ln.add(tt, pxy, False)
        if t_join > ln.ts[-1] + 1e-9:
            if t_join < ln.t0 + arrive - 1e-9:  # cut short by t_end
                tr = Trajectory(ln.t0 + dt * scale, xy)
                ln.add(t_join, tr.position_at(t_join), False)
            else:
                ln.add(t_join, goal, True)
    ln.t_join, ln.join_xy, ln.approach_s = t_join, (float(ln.xs[-1][0]),
                                                    float(ln.xs[-1][1])), t_join - ln.t0
    if t_join >= o.t_end_s - 1e-9:
        ln.riding = False
        ln.message = f'reaches the {o.curve_pct:g}% curve only at t_end_s'


def _wrap(a):
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), TWO_PI)


def _speed_factor(terrain, xy, heading):
    """UGV speed factor at ``xy`` (lanes, 2) along ``heading`` (lanes, k)."""
    if _flat(terrain):
        return np.ones(np.shape(heading))
    g = terrain.gradient(xy)  # (lanes, 2)
    slope = g[:, 0:1] * np.cos(heading) + g[:, 1:2] * np.sin(heading)
    return ugv_slope_factor(slope)


def _secant_roots(f, x0, args, tol=1e-9):
    """Roots of ``f(x, *args)`` (vectorised) by the secant method from ``x0``
    (:func:`scipy.optimize.newton`); NaN where it does not converge."""
    from scipy.optimize import newton

    if x0.size < 2:  # newton's scalar mode takes no arrays: pad to two lanes
        r = _secant_roots(f, np.repeat(x0, 2), tuple(np.repeat(a, 2) for a in args), tol)
        return r[:x0.size]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        try:
            root, conv, _ = newton(f, x0, args=args, tol=tol, maxiter=30, full_output=True)
        except RuntimeError:  # no lane converged
            return np.full(x0.size, np.nan)
    return np.where(conv & np.isfinite(root), root, np.nan)


def _ride(curves, terrain, lanes: list[_Lane], grids=None):
    from scipy.optimize.elementwise import find_root

    if not lanes:
        return
    ops = ops_for(curves)
    n = len(lanes)
    x = np.array([ln.xs[-1][0] for ln in lanes])
    y = np.array([ln.xs[-1][1] for ln in lanes])
    t = np.array([ln.ts[-1] for ln in lanes])
    th = np.array([float(curves.bearing_of(np.asarray(ln.xs[-1]))) for ln in lanes])
    p = np.array([ln.options.curve_pct for ln in lanes])
    v = np.array([ln.options.speed_mps for ln in lanes])
    step = np.array([ln.options.step_s for ln in lanes])
    t_end = np.array([ln.options.t_end_s for ln in lanes])
    active = np.flatnonzero(t < t_end - 1e-9)
    nscan = 12
    while active.size:
        a = active
        xa, ya, ta, tha, pa, va = x[a], y[a], t[a], th[a], p[a], v[a]
        dt = np.minimum(step[a], t_end[a] - ta)
        t1 = ta + dt
        xy0 = np.stack([xa, ya], axis=-1)
        r0 = np.maximum(ops.radius(tha, t1, pa), 1.0)
        # Counter-clockwise scan for the first bearing the UGV cannot reach in dt.
        h = 0.3 * va * dt / r0
        scan = tha[:, None] + h[:, None] * np.arange(nscan)[None, :]
        sx, sy = ops.point(scan, t1[:, None], pa[:, None])
        ddx, ddy = sx - xa[:, None], sy - ya[:, None]
        dist = np.hypot(ddx, ddy)
        reach = va[:, None] * _speed_factor(terrain, xy0, np.arctan2(ddy, ddx)) * dt[:, None]
        g = dist - reach
        pos = g > 0
        first = np.argmax(pos, axis=1)
        has = pos.any(axis=1) & (first > 0)
        x1 = np.empty(a.size)
        y1 = np.empty(a.size)
        th1 = np.empty(a.size)
        on = np.ones(a.size, bool)
        if has.any():
            hi_ = np.flatnonzero(has)
            lo = scan[hi_, first[hi_] - 1]
            hi = scan[hi_, first[hi_]]
            g_lo, g_hi = g[hi_, first[hi_] - 1], g[hi_, first[hi_]]

            def f(theta, x0, y0, tt, pp, vv, dd, gx, gy):
                px, py = ops.point(theta, tt, pp)
                dx, dy = px - x0, py - y0
                hd = np.arctan2(dy, dx)
                if _flat(terrain):
                    fac = 1.0
                else:
                    fac = ugv_slope_factor(gx * np.cos(hd) + gy * np.sin(hd))
                return np.hypot(dx, dy) - vv * fac * dd

            if _flat(terrain):
                gx = gy = np.zeros(hi_.size)
            else:
                gg = terrain.gradient(xy0[hi_])
                gx, gy = gg[:, 0], gg[:, 1]
            args = (xa[hi_], ya[hi_], t1[hi_], pa[hi_], va[hi_], dt[hi_], gx, gy)
            # The secant method from the root of the line through the scan's bracket
            # (scipy.optimize.newton, vectorised: a few cheap iterations, as the gap is
            # nearly linear in the bearing there), then Chandrupatla's bracketed method
            # (find_root, robust but with a high cost per iteration) for any lane whose
            # secant iteration fails or leaves its bracket.
            mid = lo + (hi - lo) * (-g_lo / (g_hi - g_lo))
            root = _secant_roots(f, mid, args)
            bad = ~((root >= lo) & (root <= hi))
            if bad.any():
                b = np.flatnonzero(bad)
                res = find_root(f, (lo[b], hi[b]), args=tuple(x[b] for x in args),
                                tolerances=dict(xatol=1e-9, xrtol=1e-12))
                root[b] = res.x
            th1[hi_] = root
            px, py = ops.point(root, t1[hi_], pa[hi_])
            x1[hi_], y1[hi_] = px, py
        off = np.flatnonzero(~has)
        if off.size:
            # Off the curve (cannot reach it at its own bearing, or reaches beyond the scan):
            # head for the nearest point of the propagated curve at full speed.
            wide = tha[off, None] + np.linspace(-0.6, 0.6, 49)[None, :]
            wx, wy = ops.point(wide, t1[off, None], pa[off, None])
            dd = np.hypot(wx - xa[off, None], wy - ya[off, None])
            kk = np.argmin(dd, axis=1)
            gx_, gy_ = wx[np.arange(off.size), kk], wy[np.arange(off.size), kk]
            hd = np.arctan2(gy_ - ya[off], gx_ - xa[off])
            fac = _speed_factor(terrain, xy0[off], hd[:, None])[:, 0]
            reach = va[off] * fac * dt[off]
            dmin = dd[np.arange(off.size), kk]
            frac = np.minimum(1.0, reach / np.maximum(dmin, 1e-9))
            x1[off] = xa[off] + frac * (gx_ - xa[off])
            y1[off] = ya[off] + frac * (gy_ - ya[off])
            th1[off] = tha[off] + _wrap(np.arctan2(y1[off] - ops.lkp[1], x1[off] - ops.lkp[0])
                                        - tha[off])
            on[off] = frac >= 1.0
        # Obstacles: a step that would cross one becomes a detour.
        blocked = np.zeros(a.size, bool)
        if not _flat(terrain) and terrain.has_obstacles:
            blocked = ~segments_free(terrain, xy0, np.stack([x1, y1], axis=-1))
        for m in range(a.size):
            i = a[m]
            ln = lanes[i]
            if blocked[m]:
                ok = _detour(curves, terrain, ln, xa[m], ya[m], ta[m], tha[m], grids)
                if not ok:
                    t[i] = t_end[i]
                    continue
                x[i], y[i] = ln.xs[-1]
                t[i] = ln.ts[-1]
                th[i] = tha[m] + float(_wrap(curves.bearing_of(np.asarray(ln.xs[-1])) - tha[m]))
                if th[i] < tha[m]:
                    th[i] += TWO_PI
                continue
            ln.add(t1[m], (x1[m], y1[m]), on[m])
            x[i], y[i], t[i], th[i] = x1[m], y1[m], t1[m], th1[m]
        active = active[t[active] < t_end[active] - 1e-9]


def _detour(curves, terrain, ln: _Lane, x0, y0, t0, th0, grids=None) -> bool:
    """Grid detour from ``(x0, y0)`` at ``t0`` around the obstacle ahead to the first free
    curve point past it that can be reached soonest; appends the path to the lane."""
    o = ln.options
    ops = ops_for(curves)
    res = o.detour_resolution_m or terrain.resolution_m
    r0 = max(float(ops.radius(np.array([th0]), np.array([t0]), np.array([o.curve_pct]))[0]), 1.0)
    dth = 0.5 * terrain.resolution_m / r0
    nscan = int(min(o.max_detour_rad, TWO_PI) / dth) + 2
    cand = th0 + dth * np.arange(1, nscan)
    cx, cy = ops.point(cand, np.full(cand.size, t0), np.full(cand.size, o.curve_pct))
    pts = np.stack([cx, cy], axis=-1)
    free = terrain.traversable(pts)
    blocked_run = np.flatnonzero(~free)
    start_j = int(blocked_run[0]) if blocked_run.size else 0
    # First point past the blocked stretch that stays free for a few cells.
    need = 3
    ok_run = np.convolve(free.astype(int), np.ones(need, int), mode='full')[need - 1:] >= need
    ok_run &= np.arange(free.size) > start_j
    after = np.flatnonzero(ok_run)
    if after.size == 0:
        ln.ok, ln.message = False, (f'no free point of the {o.curve_pct:g}% curve within '
                                    f'{o.max_detour_rad:.2f} rad past an obstacle')
        ln.add(o.t_end_s, (x0, y0), False)
        return False
    j0 = int(after[0])
    picks = cand[j0:j0 + 40:4]
    span = np.concatenate([pts[:j0 + 40], [[x0, y0]]])
    m = 300.0
    bbox = (span[:, 0].min() - m, span[:, 0].max() + m, span[:, 1].min() - m,
            span[:, 1].max() + m)
    g = (grids or ApproachGrids(terrain)).detour_grid(o.speed_mps, bbox, res)
    tau = np.zeros(picks.size)
    for _ in range(5):
        px, py = ops.point(picks, t0 + tau, np.full(picks.size, o.curve_pct))
        reached = np.stack([px, py], axis=-1)  # the points whose travel times tau are
        tau = g.time_to((x0, y0), reached)
        tau = np.where(np.isfinite(tau), tau, np.inf)
        if not np.isfinite(tau).any():
            break
    if not np.isfinite(tau).any():
        ln.ok, ln.message = False, 'no grid path round an obstacle back to the curve'
        ln.add(o.t_end_s, (x0, y0), False)
        return False
    k = int(np.argmin(tau))
    px, py = ops.point(picks[k:k + 1], np.array([t0 + tau[k]]), np.array([o.curve_pct]))
    goal = (float(px[0]), float(py[0]))
    on_goal = True
    if not np.isfinite(g.time_to((x0, y0), np.asarray([goal]))[0]):
        # The curve has moved into an obstacle (or out of the window) by the arrival time:
        # go to the point whose travel time was found, just inside the curve, instead.
        goal, on_goal = (float(reached[k, 0]), float(reached[k, 1])), False
    xy, dt = g.path((x0, y0), goal)
    # (stretched onto the fixed point's arrival time, never squeezed, as in _approach)
    arrive = max(float(tau[k]), float(dt[-1]))
    scale = arrive / dt[-1] if dt[-1] > 0 else 1.0
    t_hit = t0 + arrive
    for pxy, pdt in zip(xy[1:-1], dt[1:-1]):
        tt = t0 + pdt * scale
        if tt >= min(t_hit, o.t_end_s) - 1e-9:
            break
        ln.add(tt, pxy, False)
    if t_hit >= o.t_end_s:
        tr = Trajectory(t0 + dt * scale, xy)
        ln.add(o.t_end_s, tr.position_at(o.t_end_s), False)
    else:
        ln.add(t_hit, goal, on_goal)
    ln.detours.append((float(t0), float(min(t_hit, o.t_end_s))))
    return True


# ---------------------------------------------------------------------------------------------
# Curve selection (eq. 15) and the UGV-to-slot assignment

@dataclass
class UgvSpec:
    """A UGV as the planners see it: ``name``, flat-ground ``speed_mps``, detection
    ``radius_m`` and position ``start`` (m) at the planning time."""

    name: str
    speed_mps: float
    radius_m: float
    start: tuple


@dataclass
class CurveSelection:
    """Chosen curves: ``curves_pct`` and ``per_curve`` (UGVs on each); ``slots``: UGV name ->
    ``(percentile, join bearing)``; ``plans``: UGV name -> :class:`UgvCurveResult` of the
    chosen candidate (ridden with the selection's step); ``metrics``: one dict per candidate
    ``n`` with ``T``, ``E``, ``S`` (raw), ``B`` and ``pod``."""

    curves_pct: tuple
    per_curve: tuple
    slots: dict
    plans: dict = field(default_factory=dict)
    metrics: list = field(default_factory=list)


#: The cost of a join bearing a UGV cannot reach in time, in the slot assignment (s): larger
#: than any real approach, so slots that can be reached are always preferred.
UNREACHABLE_S = 1e9


def slot_approach_times(curves, terrain, ugvs, t0_s, curves_pct, *, grids=None,
                        n_bearings: int = 72, memo=None) -> np.ndarray:
    """Approach times (s) of each UGV to ``n_bearings`` evenly spaced join bearings of each
    curve of ``curves_pct``: shape ``(UGVs, curves, n_bearings)`` (:func:`approach_times`,
    elementwise, so a time does not depend on what is computed with it).  ``memo`` (a dict)
    keeps ``(start, speed, percentile, n_bearings) -> times`` across the calls of one planning
    step (the same curves, terrain and ``t0_s``): UGVs leaving the same place at the same
    speed, and curves asked for again, are computed once."""
    pcts = [float(p) for p in curves_pct]
    memo = {} if memo is None else memo
    th = TWO_PI * np.arange(n_bearings) / n_bearings
    keys = list(dict.fromkeys((tuple(u.start), float(u.speed_mps)) for u in ugvs))
    for start, v in keys:
        new = [p for p in dict.fromkeys(pcts) if (start, v, p, n_bearings) not in memo]
        if not new:
            continue
        tg = np.stack([np.repeat(new, n_bearings), np.tile(th, len(new))], axis=-1)
        if _flat(terrain):
            ops = ops_for(curves)
            k = tg.shape[0]
            tau = ops.intercept_time(tg[:, 1], tg[:, 0], np.full(k, start[0]),
                                     np.full(k, start[1]), np.full(k, float(t0_s)),
                                     np.full(k, v))
        else:
            tau, _ = approach_times(curves, terrain, start, t0_s, v, tg, grids=grids)
        for j, p in enumerate(new):
            memo[(start, v, p, n_bearings)] = tau[j * n_bearings:(j + 1) * n_bearings]
    return np.stack([np.stack([memo[(tuple(u.start), float(u.speed_mps), p, n_bearings)]
                               for p in pcts]) for u in ugvs])


def assign_slots(curves, terrain, ugvs, t0_s, curves_pct, per_curve, *, grids=None,
                 n_bearings: int = 72, n_rotations: int = 24, memo=None):
    """UGV name -> slot ``(percentile, join bearing)``, and the cost matrix (UGVs x curves,
    seconds to the soonest point of each curve).

    UGVs go to curves by the least total time to get there
    (:func:`~.assignment.min_time_assignment`, ``per_curve[j]`` places on curve ``j``; equal
    costs keep the team's order).  The UGVs of a curve then take evenly spaced join
    bearings, the set rotated (``n_rotations`` trials, the staggered :func:`curve_slots`
    offset first) and matched to the UGVs so that their total approach time is least.
    ``memo``: as :func:`slot_approach_times`."""
    from .assignment import AssignmentResult, min_time_assignment

    pcts = [float(p) for p in curves_pct]
    counts = [int(c) for c in per_curve]
    if sum(counts) != len(ugvs):
        raise ValueError(f'{len(ugvs)} UGVs for {sum(counts)} curve slots')
    th = TWO_PI * np.arange(n_bearings) / n_bearings
    T = slot_approach_times(curves, terrain, ugvs, t0_s, pcts, grids=grids,
                            n_bearings=n_bearings, memo=memo)
    best_curve = T.min(axis=2)  # (ugvs, curves)
    cols = np.repeat(np.arange(len(pcts)), counts)
    res = min_time_assignment(best_curve[:, cols])
    if not res.success:
        raise ValueError(f'UGV assignment: {res.message}')
    curve_of = {int(r): int(cols[c]) for r, c in zip(res.rows, res.cols)}
    out = {}
    th_closed = np.append(th, TWO_PI)
    for j, (p, n) in enumerate(zip(pcts, counts)):
        members = sorted(i for i, jj in curve_of.items() if jj == j)
        base = TWO_PI * ((j * SLOT_STAGGER) % 1.0)
        offs = base + TWO_PI * np.arange(n_rotations) / (n_rotations * n)
        bears = (offs[:, None] + TWO_PI * np.arange(n) / n) % TWO_PI  # (rotations, n)
        # Approach time of each member to each bearing of each rotation, (members, rot, n).
        costs = np.stack([np.interp(bears, th_closed, np.append(T[i, j], T[i, j, 0]))
                          for i in members])
        best = None
        # A join bearing a UGV cannot reach before the end (inf) is not forbidden, only
        # as bad as can be: every UGV of the curve must get a slot.
        costs = np.where(np.isfinite(costs), costs, UNREACHABLE_S)
        if n == 1:
            # One UGV on the curve: each rotation's assignment is the single pair.
            r = 0
            for rr in range(1, n_rotations):
                if costs[0, rr, 0] < costs[0, r, 0] - 1e-6:
                    r = rr
            best = (float(costs[0, r, 0]), bears[r], AssignmentResult(
                True, 'ok', np.zeros(1, int), np.zeros(1, int), float(costs[0, r, 0]),
                float(costs[0, r, 0])))
        for r in range(n_rotations if best is None else 0):
            bear = bears[r]
            a = min_time_assignment(costs[:, r])
            total = a.total
            if best is None or total < best[0] - 1e-6:
                best = (total, bear, a)
        _, bear, a = best
        for rr, cc in zip(a.rows, a.cols):
            out[ugvs[members[rr]].name] = (p, float(bear[cc]))
    return out, best_curve


def counts_for(curves, n_ugvs, curves_pct, t_mid_s):
    """Eq. 16 (balanced) for given curves at time ``t_mid_s``; curves left without a UGV are
    dropped.  Returns ``(curves_pct, per_curve)`` tuples."""
    lengths = np.asarray(curves.length(np.full(len(curves_pct), t_mid_s),
                                       np.asarray(curves_pct, float)), float)
    counts = balance_counts(n_ugvs, np.maximum(lengths, 1e-6))
    keep = counts > 0
    return (tuple(float(p) for p in np.asarray(curves_pct)[keep]),
            tuple(int(c) for c in counts[keep]))


#: Rides planned and scored together when :func:`select_curves` compares its candidates.
SELECT_BATCH_LANES = 256


def eq15_choice(rows, weights=(0.5, 0.5)) -> int:
    """Eq. 15 over candidate curve counts: sets ``row['B'] = w_T (0.5 T + 0.5 E) + w_S S``
    on every row (dicts with the raw metrics ``T``, ``E``, ``S`` and the count ``n``), each
    metric divided by its largest value over the rows, and returns the index of the row of
    least ``B`` (the smaller ``n`` on ties)."""
    w_T, w_S = weights
    mx = {key: max(max(r[key] for r in rows), 1e-12) for key in ('T', 'E', 'S')}
    for r in rows:
        r['B'] = w_T * (0.5 * r['T'] / mx['T'] + 0.5 * r['E'] / mx['E']) + w_S * r['S'] / mx['S']
    return min(range(len(rows)), key=lambda i: (rows[i]['B'], rows[i]['n']))


def select_curves(curves, terrain, ugvs, t0_s: float, t_end_s: float, evalset, *,
                  weights=(0.5, 0.5), max_curves: int | None = None, step_s: float = 20.0,
                  grids=None) -> CurveSelection:
    """Eq. 15: choose the number of curves ``n`` (percentiles :func:`mid_quantiles`) that
    minimises ``B = w_T (0.5 T_n + 0.5 E_n) + w_S S_n`` for the UGVs ``ugvs``
    (:class:`UgvSpec`), each candidate planned in full and scored on ``evalset``:

    * ``T_n`` (search time): mean over the samples of the time until a UGV detects them, as a
      fraction of the search (1 for those never detected);
    * ``E_n`` (return time): mean over (up to 400 of) the samples and the search (every
      60 s) of the time the nearest UGV needs to reach the sample (distance over its speed), the time a UGV would need to come
      and identify a target a UAV had just found (paper eq. 8);
    * ``S_n`` (success): the fraction of samples no UGV detects.

    Each metric is divided by its largest value over the candidates before weighting, so the
    weights ``(w_T, w_S)`` compare like with like."""
    from wisar_coordinator.coverage import sample_trajectories

    n_g = len(ugvs)
    if n_g == 0:
        return CurveSelection((), (), {})
    n_max = min(n_g, max_curves or n_g)
    t_mid = 0.5 * (t0_s + t_end_s)
    cands = []
    for n in range(1, n_max + 1):
        pcts, counts = counts_for(curves, n_g, mid_quantiles(n), t_mid)
        if not any(pcts == c[1] for c in cands):
            cands.append((n, pcts, counts))
    # Every UGV's approach times to every candidate's curves, in one batch per UGV start.
    memo: dict = {}
    slot_approach_times(curves, terrain, ugvs, t0_s, [p for c in cands for p in c[1]],
                        grids=grids, memo=memo)
    cands = [(n, pcts, counts, assign_slots(curves, terrain, ugvs, t0_s, pcts, counts,
                                            grids=grids, memo=memo)[0])
             for n, pcts, counts in cands]
    ts = evalset.times
    sub = slice(None, None, max(1, int(round(60.0 / max(ts[1] - ts[0], 1e-9)))))
    sxy = evalset.xy[:400, sub]  # (N', S', 2): E_n is a mean, a subset of samples serves
    speeds = np.array([u.speed_mps for u in ugvs])
    D = t_end_s - t0_s
    rows, plans_of = [], []
    # Candidates are planned and scored in batches of about SELECT_BATCH_LANES rides (one
    # per UGV and candidate): the rides are vectorised within a batch, and the memory of the
    # detection check stays bounded however many UGVs (and so candidates) there are.
    per_batch = max(1, SELECT_BATCH_LANES // n_g)
    for b0 in range(0, len(cands), per_batch):
        batch = cands[b0:b0 + per_batch]
        problems = [(u.start, t0_s, UgvCurveOptions(
            speed_mps=u.speed_mps, radius_m=u.radius_m, curve_pct=slots[u.name][0],
            t_end_s=t_end_s, join_bearing_rad=slots[u.name][1], step_s=step_s))
            for _, _, _, slots in batch for u in ugvs]
        plans = plan_ugv_curves(curves, terrain, problems, grids=grids)
        trajs = [r.trajectory for r in plans]
        radii = [o.radius_m for _, _, o in problems]
        k = evalset.detections(trajs, radii, np.zeros(len(trajs), bool))
        pos = sample_trajectories(trajs, ts[sub])  # (lanes, S', 2)
        for i, (n, pcts, counts, slots) in enumerate(batch):
            cols = np.arange(i * n_g, (i + 1) * n_g)
            kk = k[:, cols]
            hit = kk >= 0
            kmin = np.where(hit, kk, np.iinfo(np.int64).max).min(axis=1)
            found = hit.any(axis=1)
            t_det = np.where(found, ts[np.minimum(kmin, ts.size - 1)], t_end_s)
            T = float(np.mean((t_det - t0_s) / D))
            pc = pos[cols]  # (G, S', 2)
            d = np.hypot(sxy[:, None, :, 0] - pc[None, :, :, 0],
                         sxy[:, None, :, 1] - pc[None, :, :, 1]) / speeds[None, :, None]
            E = float(np.mean(d.min(axis=1)))
            S = 1.0 - float(found.mean())
            rows.append(dict(n=n, curves_pct=pcts, per_curve=counts, T=T, E=E, S=S,
                             pod=float(found.mean())))
            plans_of.append(plans[i * n_g:(i + 1) * n_g])
    best = eq15_choice(rows, weights)
    n, pcts, counts, slots = cands[best]
    chosen = {u.name: plans_of[best][i] for i, u in enumerate(ugvs)}
    return CurveSelection(pcts, counts, slots, chosen, rows)
