"""Vectorised queries on an :class:`~wisar_coordinator.curves.IsoCurves` table for the
planners' inner loops.

The curve table is linear in time, percentile and bearing between its grid nodes (see
:mod:`wisar_coordinator.curves`).  The planners step thousands of times, so these queries
work on flat lane arrays with few numpy calls, and expose the piecewise-linear structure in
time that lets eq. 11 be solved exactly cell by cell (:meth:`CurveOps.intercept_time`).
They give the same numbers as :meth:`IsoCurves.radius` (checked in the tests).
"""

from __future__ import annotations

import math
import weakref

import numpy as np

TWO_PI = 2.0 * math.pi
_CACHE: 'weakref.WeakKeyDictionary' = weakref.WeakKeyDictionary()


def _uniform(grid):
    """The spacing of a uniform grid (to 1e-9 relative), else None."""
    d = np.diff(grid)
    if d.size and np.all(np.abs(d - d[0]) <= 1e-9 * max(abs(d[0]), 1.0)):
        return float(d[0])
    return None


def ops_for(curves) -> 'CurveOps':
    """The (cached) :class:`CurveOps` of a curve table."""
    ops = _CACHE.get(curves)
    if ops is None:
        ops = CurveOps(curves)
        _CACHE[curves] = ops
    return ops


_TABLES: dict = {}  # id(radius array) -> (weak reference to it, its derived tables)


def _tables(radius_m):
    """The tables derived from a radius array ``(nt, np, nb)``, computed once per array:
    the table padded with its first bearing ``(nt, np, nb + 1)``, the curve lengths
    ``(nt, np)`` (closed polygon through the bearing nodes, as :meth:`IsoCurves.length`
    draws it) and the largest radius change of each time cell ``(nt - 1,)``.  Curves moved
    to a clue on flat ground (:meth:`IsoCurves.with_origin`) share their array, hence these."""
    hit = _TABLES.get(id(radius_m))
    if hit is not None and hit[0]() is radius_m:
        return hit[1]
    r0 = radius_m
    table = np.concatenate([r0, r0[:, :, :1]], axis=2)
    r1 = table[:, :, 1:]  # the next bearing's radius (wrapping)
    # sqrt(max(r0 r0 + r1 r1 - 2 r0 r1 cos, 0)) in place, in that order of operations.
    seg = r0 * r0
    seg += r1 * r1
    tmp = np.multiply(r0, 2.0)
    tmp *= r1
    tmp *= math.cos(TWO_PI / r0.shape[2])
    seg -= tmp
    np.maximum(seg, 0.0, out=seg)
    np.sqrt(seg, out=seg)
    if r0.shape[0] > 1:
        np.subtract(r0[1:], r0[:-1], out=tmp[:-1])
        np.abs(tmp[:-1], out=tmp[:-1])
        dr_max = tmp[:-1].max(axis=(1, 2))
    else:
        dr_max = np.zeros(0)
    out = (table, seg.sum(axis=2), dr_max)
    for key in [k for k, (ref, _) in _TABLES.items() if ref() is None]:
        del _TABLES[key]
    try:
        _TABLES[id(radius_m)] = (weakref.ref(radius_m), out)
    except TypeError:  # an array type without weak references: no sharing
        pass
    return out


class CurveOps:
    """Fast lane-wise evaluations of ``x_c(theta, t, p)``.

    All arguments are 1-D float arrays of one length (the lanes) unless stated.
    """

    def __init__(self, curves):
        self.curves = curves
        self.times = curves.times_s
        self.pcts = curves.percentiles
        self.nb = curves.bearings_rad.size
        self.dth = TWO_PI / self.nb
        self.lkp = curves.lkp
        self.table, self.length_table, dr_max = _tables(curves.radius_m)
        self._flat = self.table.reshape(-1)
        self.growth_max_mps = (float(max(np.max(dr_max / np.diff(self.times)), 0.0))
                               if self.times.size > 1 else 0.0)
        self._p_uniform = _uniform(self.pcts)
        self._t_uniform = _uniform(self.times) if self.times.size > 1 else None

    def kernel_tables(self):
        """The table as :func:`.sweep_kernel.run_lanes` takes it: ``(flat, table, length
        table, times, percentiles, n_bearings, time step or 0 (non-uniform), percentile step
        or 0, lkp_x, lkp_y)``."""
        k = getattr(self, '_kernel', None)
        if k is None:
            k = self._kernel = (self._flat, self.table, np.ascontiguousarray(self.length_table),
                                np.ascontiguousarray(self.times, float),
                                np.ascontiguousarray(self.pcts, float), int(self.nb),
                                float(self._t_uniform or 0.0), float(self._p_uniform or 0.0),
                                float(self.lkp[0]), float(self.lkp[1]))
        return k

    # ------------------------------------------------------------------ indices
    def _pidx(self, p):
        ps = self.pcts
        p = np.minimum(np.maximum(p, ps[0]), ps[-1])
        if self._p_uniform is not None:
            u = (p - ps[0]) / self._p_uniform
            j = np.minimum(u.astype(np.intp), ps.size - 2)
            return j, u - j
        j = np.minimum(np.maximum(np.searchsorted(ps, p, side='right') - 1, 0), ps.size - 2)
        g = (p - ps[j]) / (ps[j + 1] - ps[j])
        return j, g

    def _bidx(self, theta):
        u = np.mod(theta, TWO_PI) / self.dth
        k = np.minimum(u.astype(np.intp), self.nb - 1)
        return k, u - k

    def _tidx(self, t):
        ts = self.times
        if ts.size == 1:
            z = np.zeros(np.shape(t), np.intp)
            return z, z, np.zeros(np.shape(t))
        t = np.minimum(np.maximum(t, ts[0]), ts[-1])
        if self._t_uniform is not None:
            u = (t - ts[0]) / self._t_uniform
            i = np.minimum(u.astype(np.intp), ts.size - 2)
            return i, i + 1, u - i
        i = np.minimum(np.maximum(np.searchsorted(ts, t, side='right') - 1, 0), ts.size - 2)
        f = (t - ts[i]) / (ts[i + 1] - ts[i])
        return i, i + 1, f

    def _at_node(self, i, j, g, k, h):
        T = self.table
        a = (1 - h) * T[i, j, k] + h * T[i, j, k + 1]
        b = (1 - h) * T[i, j + 1, k] + h * T[i, j + 1, k + 1]
        return (1 - g) * a + g * b

    def _at_two_nodes(self, i0, i1, j, g, k, h):
        """:meth:`_at_node` at time nodes ``i0`` and ``i1`` with one gather."""
        nb1 = self.nb + 1
        npc = self.pcts.size
        b0 = (i0 * npc + j) * nb1 + k
        b1 = (i1 * npc + j) * nb1 + k
        idx = np.stack([b0, b0 + 1, b0 + nb1, b0 + nb1 + 1, b1, b1 + 1, b1 + nb1, b1 + nb1 + 1])
        v = self._flat[idx]  # (8, L)
        hh, gg = h, g
        r0 = (1 - gg) * ((1 - hh) * v[0] + hh * v[1]) + gg * ((1 - hh) * v[2] + hh * v[3])
        r1 = (1 - gg) * ((1 - hh) * v[4] + hh * v[5]) + gg * ((1 - hh) * v[6] + hh * v[7])
        return r0, r1

    # ------------------------------------------------------------------ queries
    def radius(self, theta, t, p):
        """Radius (m) at bearing ``theta`` (rad), time ``t`` (s), percentile ``p`` (arrays that
        broadcast together).  The compiled :func:`.sweep_kernel.radius_many`: the operations
        of :meth:`radius_reference`, point by point (the same values bit for bit, without the
        fixed cost of its ~25 numpy calls, which is all the cost for the few lanes of a
        planner's step).  Times and percentiles outside the table are clamped to it; the
        radius is NaN where ``theta`` is not finite or ``t`` or ``p`` is NaN."""
        from .sweep_kernel import radius_many

        th, tt, pp = np.broadcast_arrays(np.asarray(theta, float), np.asarray(t, float),
                                         np.asarray(p, float))
        out = np.empty(th.shape)
        k = self.kernel_tables()
        radius_many(k[0], k[3], k[4], k[5], self.dth, k[6], k[7], th.ravel(), tt.ravel(),
                    pp.ravel(), out.reshape(-1))
        return out if out.ndim else out[()]

    def radius_reference(self, theta, t, p):
        """:meth:`radius` in numpy (the tests compare the two)."""
        j, g = self._pidx(p)
        k, h = self._bidx(theta)
        i0, i1, f = self._tidx(t)
        r0, r1 = self._at_two_nodes(i0, i1, j, g, k, h)
        return (1 - f) * r0 + f * r1

    def point(self, theta, t, p):
        r = self.radius(theta, t, p)
        return self.lkp[0] + r * np.cos(theta), self.lkp[1] + r * np.sin(theta)

    def radius_and_slope(self, theta, t, p):
        """Radius and ``dr/dtheta`` (m/rad) at the point; the slope is that of the bearing
        cell holding ``theta`` (the table is linear in bearing)."""
        j, g = self._pidx(p)
        k, h = self._bidx(theta)
        i0, i1, f = self._tidx(t)
        T = self.table

        def both(i):
            lo = (1 - g) * T[i, j, k] + g * T[i, j + 1, k]
            hi = (1 - g) * T[i, j, k + 1] + g * T[i, j + 1, k + 1]
            return lo, hi

        lo0, hi0 = both(i0)
        lo1, hi1 = both(i1)
        lo = (1 - f) * lo0 + f * lo1
        hi = (1 - f) * hi0 + f * hi1
        return lo + h * (hi - lo), (hi - lo) / self.dth

    def outward_normal(self, theta, t, p):
        """Outward unit normal ``(nx, ny)`` of the p% curve at bearing ``theta``, time ``t``.
        The counter-clockwise unit tangent is ``(-ny, nx)``."""
        r, dr = self.radius_and_slope(theta, t, p)
        c, s = np.cos(theta), np.sin(theta)
        # tangent = dr*u + r*u_perp; normal = tangent rotated by -90 degrees = r*u - dr*u_perp
        nx = r * c + dr * s
        ny = r * s - dr * c
        n = np.hypot(nx, ny)
        n = np.where(n > 0, n, 1.0)
        nx = np.where(n > 0, nx / n, c)
        ny = np.where(n > 0, ny / n, s)
        return nx, ny

    def length(self, t, p):
        """Length (m) of the closed p% curve at time ``t``, bilinear in a (time, percentile)
        table of :meth:`IsoCurves.length` values."""
        L = self.length_table
        j, g = self._pidx(p)
        i0, i1, f = self._tidx(t)
        a = (1 - g) * L[i0, j] + g * L[i0, j + 1]
        b = (1 - g) * L[i1, j] + g * L[i1, j + 1]
        return (1 - f) * a + f * b

    def percentile_of(self, x, y, t):
        """Percentile whose curve passes through each point at time ``t`` (clamped to
        [0, 100]); same as :meth:`IsoCurves.percentile_of`."""
        xr, yr = x - self.lkp[0], y - self.lkp[1]
        return self.percentile_at(np.mod(np.arctan2(yr, xr), TWO_PI), np.hypot(xr, yr), t)

    def percentile_at(self, th, d, t):
        """Percentile whose curve is ``d`` metres from the LKP on bearing ``th`` (in
        [0, 2 pi)) at time ``t`` (clamped to [0, 100]): the inverse of :meth:`radius` in
        the percentile."""
        k, h = self._bidx(th)
        i0, i1, f = self._tidx(t)
        T = self.table
        hh, ff = h[:, None], f[:, None]
        r0 = (1 - hh) * T[i0, :, k] + hh * T[i0, :, k + 1]
        r1 = (1 - hh) * T[i1, :, k] + hh * T[i1, :, k + 1]
        radii = np.maximum.accumulate((1 - ff) * r0 + ff * r1, axis=1)  # (n, np)
        ps = self.pcts
        j = np.minimum(np.maximum(np.sum(radii < d[:, None], axis=1), 1), ps.size - 1)
        rows = np.arange(d.size)
        r_lo, r_hi = radii[rows, j - 1], radii[rows, j]
        frac = np.minimum(np.maximum((d - r_lo) / np.maximum(r_hi - r_lo, 1e-12), 0.0), 1.0)
        return ps[j - 1] + frac * (ps[j] - ps[j - 1])

    # ------------------------------------------------------------------ eq. 11
    def intercept_time(self, theta1, p1, x0, y0, t0, speed, *, return_radius=False):
        """Smallest ``dt > 0`` with ``speed * dt = |x_c(theta1, t0 + dt, p1) - x0|`` (eq. 11).

        Along a fixed bearing and percentile the table radius is piecewise linear in time,
        ``r(t0 + dt) = rc + g dt`` inside one time cell, so eq. 11 is there the quadratic
        ``(v^2 - g^2) dt^2 - 2 g (rc - q) dt - d0^2 = 0`` (``q``: projection of the start on
        the bearing, ``d0``: distance to the destination at ``t0``), whose positive root is
        taken; when it falls past the cell the next cell is tried.  When ``speed`` exceeds the
        curve growth rate (:attr:`growth_max_mps`: the UAVs) the root is unique.  A slower
        vehicle (a UGV behind a fast walker's curves) is met only by a curve that grows
        towards it: a cell counts only where its root is real, not negative and inside the
        cell (the smaller one: the first meeting); past the table's last time the curves
        stand still, so every destination is reached in the end.
        Returns ``dt`` (s), shape of the lanes, and with ``return_radius`` also the radius
        of the destination at ``t0 + dt``.
        """
        ts = self.times
        nt = ts.size
        j, g_ = self._pidx(p1)
        k, h = self._bidx(theta1)
        c, s = np.cos(theta1), np.sin(theta1)
        xr = x0 - self.lkp[0]
        yr = y0 - self.lkp[1]
        q = xr * c + yr * s
        rr = xr * xr + yr * yr
        v2 = speed * speed
        out = np.full(theta1.shape, np.nan)
        rad = np.full(theta1.shape, np.nan)
        cell = np.searchsorted(ts, t0, side='right')  # 0..nt: cell between nodes cell-1, cell
        todo = np.arange(theta1.size)
        first = True
        for _ in range(nt + 2):
            if todo.size == 0:
                break
            if first:
                cl, jj, gg, kk, hh, tt0, qq, rrt, v2t = cell, j, g_, k, h, t0, q, rr, v2
            else:
                cl, jj, gg, kk, hh = cell[todo], j[todo], g_[todo], k[todo], h[todo]
                tt0, qq, rrt, v2t = t0[todo], q[todo], rr[todo], v2[todo]
            lo_i = np.minimum(np.maximum(cl - 1, 0), nt - 1)
            hi_i = np.minimum(cl, nt - 1)
            r_lo, r_hi = self._at_two_nodes(lo_i, hi_i, jj, gg, kk, hh)
            if nt > 1 and cl.min() >= 1 and cl.max() <= nt - 1:
                t_lo = ts[lo_i]
                t_hi = ts[hi_i]
                gr = (r_hi - r_lo) / (t_hi - t_lo)
                rc = r_lo + gr * (tt0 - t_lo)
            else:
                interior = (cl >= 1) & (cl <= nt - 1)
                t_lo = np.where(interior, ts[lo_i], -np.inf)
                t_hi = np.where(cl <= nt - 1, ts[hi_i], np.inf)
                span = np.where(interior, ts[hi_i] - ts[lo_i], 1.0)
                gr = np.where(interior, (r_hi - r_lo) / span, 0.0)
                base = np.where(cl == 0, r_hi, r_lo)
                rc = base + gr * np.where(interior, tt0 - t_lo, 0.0)
            d0sq = np.maximum(rc * rc - 2.0 * rc * qq + rrt, 0.0)
            A = v2t - gr * gr
            Bh = gr * (rc - qq)
            with np.errstate(invalid='ignore', divide='ignore'):
                dt = (Bh + np.sqrt(Bh * Bh + A * d0sq)) / A
            ok = (tt0 + dt <= t_hi + 1e-9) & (dt >= 0.0) & (tt0 + dt >= t_lo - 1e-9)
            out[todo[ok]] = dt[ok]
            rad[todo[ok]] = (rc + gr * dt)[ok]
            todo = todo[~ok]
            cell[todo] += 1
            first = False
        if return_radius:
            return out, rad
        return out
