"""Compiled step loop of the UAV sweeps (eqs. 9-14): :func:`run_lanes`.

A sweep is a sequential recurrence (every step starts where the last one ended), so numpy
can only vectorise it across the few lanes of a batch, and with 1-20 lanes a step of the
numpy loop (:func:`.uav_range.simulate_lanes_reference`) is about 150 numpy calls whose
fixed cost (~1.5 us each) is the whole cost.  This module runs the very same arithmetic,
operation for operation and in the same order, as scalar code compiled by numba: lane by
lane, step by step, with the curve-table queries of :class:`.curveops.CurveOps` written out
for one point.  The two agree to rounding (the tests compare them on random lanes); numba
caches the compiled code beside this file, so only the first run on a machine compiles it.

Everything here works on plain arrays: the curve table as :meth:`.curveops.CurveOps.
kernel_tables` gives it, the lanes' inputs as 1-D arrays and their skipped bands as
``(L, B)`` arrays (``lo``, ``w``, ``e_at`` of :class:`.uav_range.EffortMap`).
"""

from __future__ import annotations

import math

import numpy as np
from ..jit import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _cell(grid, step, v):
    """Cell ``i`` of an increasing grid holding ``v`` (clamped) and the fraction within it;
    ``step`` is the spacing of a uniform grid, 0 otherwise (then a binary search)."""
    n = grid.size
    if v < grid[0]:
        v = grid[0]
    if v > grid[n - 1]:
        v = grid[n - 1]
    if step > 0.0:
        u = (v - grid[0]) / step
        i = int(u)
        if i > n - 2:
            i = n - 2
        return i, u - i
    i = np.searchsorted(grid, v, side='right') - 1
    if i < 0:
        i = 0
    if i > n - 2:
        i = n - 2
    return i, (v - grid[i]) / (grid[i + 1] - grid[i])


@njit(cache=True)
def _pidx(pcts, p_step, p):
    return _cell(pcts, p_step, p)


@njit(cache=True)
def _bidx(nb, dth, theta):
    u = (theta % TWO_PI) / dth
    k = int(u)
    if k > nb - 1:
        k = nb - 1
    return k, u - k


@njit(cache=True)
def _tidx(times, t_step, t):
    if times.size == 1:
        return 0, 0, 0.0
    i, f = _cell(times, t_step, t)
    return i, i + 1, f


@njit(cache=True)
def _two_nodes(flat, npc, nb, i0, i1, j, g, k, h):
    nb1 = nb + 1
    b0 = (i0 * npc + j) * nb1 + k
    b1 = (i1 * npc + j) * nb1 + k
    r0 = (1 - g) * ((1 - h) * flat[b0] + h * flat[b0 + 1]) \
        + g * ((1 - h) * flat[b0 + nb1] + h * flat[b0 + nb1 + 1])
    r1 = (1 - g) * ((1 - h) * flat[b1] + h * flat[b1 + 1]) \
        + g * ((1 - h) * flat[b1 + nb1] + h * flat[b1 + nb1 + 1])
    return r0, r1


@njit(cache=True)
def _radius(flat, times, pcts, nb, dth, t_step, p_step, theta, t, p):
    j, g = _pidx(pcts, p_step, p)
    k, h = _bidx(nb, dth, theta)
    i0, i1, f = _tidx(times, t_step, t)
    r0, r1 = _two_nodes(flat, pcts.size, nb, i0, i1, j, g, k, h)
    return (1 - f) * r0 + f * r1


@njit(cache=True)
def radius_many(flat, times, pcts, nb, dth, t_step, p_step, theta, t, p, out):
    """:func:`_radius` of each point of the 1-D arrays ``theta``, ``t``, ``p`` into ``out``
    (:meth:`.curveops.CurveOps.radius`): NaN where ``theta`` is not finite or ``t`` or ``p``
    is NaN (an infinite time or percentile is clamped to the table, as any other)."""
    for m in range(out.size):
        if math.isfinite(theta[m]) and not math.isnan(t[m]) and not math.isnan(p[m]):
            out[m] = _radius(flat, times, pcts, nb, dth, t_step, p_step, theta[m], t[m], p[m])
        else:
            out[m] = np.nan


@njit(cache=True)
def _length(ltab, times, pcts, t_step, p_step, t, p):
    j, g = _pidx(pcts, p_step, p)
    i0, i1, f = _tidx(times, t_step, t)
    a = (1 - g) * ltab[i0, j] + g * ltab[i0, j + 1]
    b = (1 - g) * ltab[i1, j] + g * ltab[i1, j + 1]
    return (1 - f) * a + f * b


@njit(cache=True)
def _percentile_of(table, times, pcts, nb, dth, t_step, lkp0, lkp1, x, y, t):
    xr = x - lkp0
    yr = y - lkp1
    return _percentile_at(table, times, pcts, nb, dth, t_step, math.atan2(yr, xr) % TWO_PI,
                          math.hypot(xr, yr), t)


@njit(cache=True)
def _percentile_at(table, times, pcts, nb, dth, t_step, th, d, t):
    """Percentile of the curve ``d`` from the LKP on bearing ``th`` (in [0, 2 pi)) at ``t``,
    as :meth:`.curveops.CurveOps.percentile_at`."""
    k, h = _bidx(nb, dth, th)
    i0, i1, f = _tidx(times, t_step, t)
    n = pcts.size
    radii = np.empty(n)  # the running maximum along the percentiles
    below = 0
    r_prev = -np.inf
    for m in range(n):
        r0 = (1 - h) * table[i0, m, k] + h * table[i0, m, k + 1]
        r1 = (1 - h) * table[i1, m, k] + h * table[i1, m, k + 1]
        r = max((1 - f) * r0 + f * r1, r_prev)
        radii[m] = r
        r_prev = r
        if r < d:
            below += 1
    jj = min(max(below, 1), n - 1)
    r_lo = radii[jj - 1]
    r_hi = radii[jj]
    frac = (d - r_lo) / max(r_hi - r_lo, 1e-12)
    frac = min(max(frac, 0.0), 1.0)
    return pcts[jj - 1] + frac * (pcts[jj] - pcts[jj - 1])


@njit(cache=True)
def _intercept(flat, times, pcts, nb, dth, p_step, lkp0, lkp1, theta1, p1, x0, y0, t0, speed):
    """Eq. 11 for one lane, as :meth:`.curveops.CurveOps.intercept_time`."""
    nt = times.size
    npc = pcts.size
    j, g = _pidx(pcts, p_step, p1)
    k, h = _bidx(nb, dth, theta1)
    c = math.cos(theta1)
    s = math.sin(theta1)
    xr = x0 - lkp0
    yr = y0 - lkp1
    q = xr * c + yr * s
    rr = xr * xr + yr * yr
    v2 = speed * speed
    cell = np.searchsorted(times, t0, side='right')
    for _ in range(nt + 2):
        lo_i = min(max(cell - 1, 0), nt - 1)
        hi_i = min(cell, nt - 1)
        r_lo, r_hi = _two_nodes(flat, npc, nb, lo_i, hi_i, j, g, k, h)
        interior = nt > 1 and cell >= 1 and cell <= nt - 1
        if interior:
            t_lo = times[lo_i]
            t_hi = times[hi_i]
            gr = (r_hi - r_lo) / (t_hi - t_lo)
            rc = r_lo + gr * (t0 - t_lo)
        else:
            t_hi = times[hi_i] if cell <= nt - 1 else np.inf
            gr = 0.0
            base = r_hi if cell == 0 else r_lo
            rc = base + gr * 0.0
        d0sq = max(rc * rc - 2.0 * rc * q + rr, 0.0)
        A = v2 - gr * gr
        Bh = gr * (rc - q)
        disc = Bh * Bh + A * d0sq
        if A != 0.0 and disc >= 0.0:
            dt = (Bh + math.sqrt(disc)) / A
            t_lo = times[lo_i] if interior else -np.inf
            if dt >= 0.0 and t0 + dt <= t_hi + 1e-9 and t0 + dt >= t_lo - 1e-9:
                return dt, rc + gr * dt
        cell += 1
    return np.nan, np.nan


@njit(cache=True)
def _p_of(lo, w, e_at, e):
    """Percentile of effort coordinate ``e`` for one lane's bands (rows of an EffortMap)."""
    add = 0.0
    for b in range(w.size):
        if e >= e_at[b] - 1e-12:
            add += w[b]
    return e + add


@njit(cache=True)
def _e_of(lo, w, p):
    sub = 0.0
    for b in range(w.size):
        if w[b] > 0:
            cov = min(max((p - lo[b]) / w[b], 0.0), 1.0)
            sub += cov * w[b]
    return p - sub


@njit(cache=True)
def _push(rows, n, t, x, y, th, p, cons, vperp, vmin):
    """Row ``n`` of the recorded path (``rows`` doubled when full); returns ``rows``."""
    if n + 1 > rows.shape[0]:
        new = np.empty((rows.shape[0] * 2, 8))
        new[:n] = rows[:n]
        rows = new
    rows[n, 0] = t
    rows[n, 1] = x
    rows[n, 2] = y
    rows[n, 3] = th
    rows[n, 4] = p
    rows[n, 5] = cons
    rows[n, 6] = vperp
    rows[n, 7] = vmin
    return rows


@njit(cache=True)
def run_lanes(flat, table, ltab, times, pcts, nb, t_step, p_step, lkp0, lkp1,
              x_in, y_in, t_in, th_in, e_in, e_end, C, v, rad, vt, t_limit,
              b_lo, b_w, b_eat, has_bands, dtheta, dp_max, constraint, mnf, record,
              max_steps):
    """Step every lane (see :func:`.uav_range.simulate_lanes`).  Returns ``t_finish``,
    ``steps``, the final ``x, y, t, theta, e``, ``e_limit`` (NaN where the lane never
    reached ``t_limit``), and with ``record`` the rows ``(n, 8)`` of all lanes one after
    the other with each lane's row count."""
    L = x_in.size
    dth_b = TWO_PI / nb
    t_finish = np.full(L, np.inf)
    steps = np.zeros(L, np.int64)
    x = x_in.copy()
    y = y_in.copy()
    t = t_in.copy()
    th = th_in.copy()
    e = e_in.copy()
    e_limit = np.full(L, np.nan)
    cap = 1024 if record else 1
    rows = np.empty((cap, 8))
    counts = np.zeros(L, np.int64)
    n_rows = 0
    for i in range(L):
        xa, ya, ta, tha, ea = x[i], y[i], t[i], th[i], e[i]
        eend, Ca, va = e_end[i], C[i], v[i]
        lo, w, eat = b_lo[i], b_w[i], b_eat[i]
        if record:
            rows = _push(rows, n_rows, ta, xa, ya, tha, _p_of(lo, w, eat, ea) if has_bands
                         else ea, 0.0, np.nan, np.nan)
            n_rows += 1
            counts[i] += 1
        if ea >= eend - 1e-12:
            t_finish[i] = ta
            continue
        n = 0
        while n < max_steps:
            n += 1
            if dp_max > 0.0:
                dth0 = min(dtheta, dp_max / Ca if Ca > 0 else np.inf)
            else:
                dth0 = dtheta
            e1 = ea + Ca * dth0
            if e1 >= eend:
                dth = (eend - ea) / (Ca if Ca > 0 else 1.0)
                e1 = eend
            else:
                dth = dth0
            th1 = tha + dth
            p_now = _p_of(lo, w, eat, ea) if has_bands else ea
            p1 = _p_of(lo, w, eat, e1) if has_bands else e1
            dt, r1 = _intercept(flat, times, pcts, nb, dth_b, p_step, lkp0, lkp1, th1, p1,
                                xa, ya, ta, va)
            if not math.isfinite(dt):
                break  # no interception (speed not above the curves' growth): give up
            x1 = lkp0 + r1 * math.cos(th1)
            y1 = lkp1 + r1 * math.sin(th1)
            cons = False
            vperp = np.nan
            vmin = np.nan
            if constraint:
                rr = _radius(flat, times, pcts, nb, dth_b, t_step, p_step, th1, ta, p_now)
                cx1 = lkp0 + rr * math.cos(th1)
                cy1 = lkp1 + rr * math.sin(th1)
                tx = cx1 - xa
                ty = cy1 - ya
                tn = math.hypot(tx, ty)
                if tn < 1e-9:
                    nx = math.cos(tha)
                    ny = math.sin(tha)
                else:
                    nx = ty / tn
                    ny = -tx / tn
                dx = x1 - xa
                dy = y1 - ya
                dist = math.hypot(dx, dy)
                if not dist > 1e-12:
                    dist = 1.0
                vperp = va * (dx * nx + dy * ny) / dist
                vmin = 2.0 * rad[i] * va / max(
                    _length(ltab, times, pcts, t_step, p_step, ta, p_now), 1e-9) - vt[i]
                vmin_eff = min(vmin, mnf * va)
                if vperp < vmin_eff - 1e-9:
                    af = vmin_eff / va
                    sq = math.sqrt(1.0 - af * af)
                    hx = nx * af - ny * sq
                    hy = ny * af + nx * sq
                    c1 = math.cos(th1)
                    s1 = math.sin(th1)
                    xr = xa - lkp0
                    yr = ya - lkp1
                    den = c1 * hy - s1 * hx
                    sdist = -(c1 * yr - s1 * xr) / den if den != 0.0 else np.nan
                    if (np.isfinite(sdist) and sdist > 0
                            and ((xr + sdist * hx) * c1 + (yr + sdist * hy) * s1) > 0):
                        cons = True
                        x1 = xa + sdist * hx
                        y1 = ya + sdist * hy
                        dt = sdist / va
                        vperp = vmin_eff
                        p_act = _percentile_of(table, times, pcts, nb, dth_b, t_step, lkp0,
                                               lkp1, x1, y1, ta + dt)
                        e_act = _e_of(lo, w, p_act) if has_bands else p_act
                        e1 = max(e_act, ea)
            t1 = ta + dt
            done = e1 >= eend - 1e-12
            e1 = min(e1, eend)
            if record:
                rows = _push(rows, n_rows, t1, x1, y1, th1, _p_of(lo, w, eat, e1) if has_bands
                             else e1, 1.0 if cons else 0.0, vperp, vmin)
                n_rows += 1
                counts[i] += 1
            over = t1 >= t_limit[i]
            if over:
                wgt = (t_limit[i] - ta) / max(dt, 1e-12)
                wgt = min(max(wgt, 0.0), 1.0)
                e_limit[i] = ea + wgt * (e1 - ea)
            xa, ya, ta, tha, ea = x1, y1, t1, th1, e1
            if done:
                t_finish[i] = t1
            if done or over:
                break
        x[i], y[i], t[i], th[i], e[i] = xa, ya, ta, tha, ea
        steps[i] = n
    return t_finish, steps, x, y, t, th, e, e_limit, rows[:n_rows], counts
