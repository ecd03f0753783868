"""Compiled loop of ``proposed_plus``'s sector serpentines: :func:`run_serpentines`.

:func:`.plus.simulate_serpentines_reference` flies the serpentines with numpy, vectorised
across the specs of a batch; but a batch holds only the 3-30 candidate sweeps of a plan,
and each of its thousands of steps is some hundred numpy calls on arrays that short, whose
fixed cost is the whole cost (about half a second of every ``proposed_plus`` plan and
re-plan).  The specs are independent of one another, so this module flies them one after
the other as scalar code compiled by numba, with the very same arithmetic in the same order:
eq. 11 and the curve lookups of :mod:`.sweep_kernel`, and the lane means summed as numpy
sums (:func:`_np_sum`, numpy's pairwise summation).  The two agree to rounding (the tests
compare them on random specs).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import njit
from .sweep_kernel import _intercept, _percentile_at, _push, _radius

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _block_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` for ``n <= 128``, in numpy's order (8 partial sums)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - (n % 8)
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _np_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` added in numpy's order, so that the lane means round as the
    numpy reference's do: numpy's pairwise summation splits a run longer than 128 in two
    (the first part a multiple of 8 long) and adds the halves' sums.  The split tree is
    walked with explicit stacks: numba's on-disk cache cannot hold a recursive function (a
    cached one crashed the process when loaded)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    t_lo = np.empty(256, np.int64)  # tasks: (start, length, kind 0 sum / 1 add the last two)
    t_n = np.empty(256, np.int64)
    t_k = np.empty(256, np.int64)
    vals = np.empty(128)
    nt, nv = 1, 0
    t_lo[0], t_n[0], t_k[0] = lo, n, 0
    while nt > 0:
        nt -= 1
        s, m, kind = t_lo[nt], t_n[nt], t_k[nt]
        if kind == 1:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
        elif m <= 128:
            vals[nv] = _block_sum(a, s, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            t_lo[nt], t_n[nt], t_k[nt] = 0, 0, 1
            t_lo[nt + 1], t_n[nt + 1], t_k[nt + 1] = s + m2, m - m2, 0
            t_lo[nt + 2], t_n[nt + 2], t_k[nt + 2] = s, m2, 0
            nt += 3
    return vals[0]


@njit(cache=True)
def run_serpentines(flat, table, times, pcts, nb, t_step, p_step, lkp0, lkp1, sec, nsec, v,
                    rad, kap, t_end, t_beg, prog, a, b, x_in, y_in, K, max_cycles):
    """Fly every spec (see :func:`.plus.simulate_serpentines`): ``sec`` ``(L, S, 2)`` the
    sectors (``nsec`` of each used), the other inputs one value per spec, ``K`` the lane
    steps per sector.  Returns the rows ``(n, 6)`` (``t, x, y, theta, p, kind``) of all
    specs one after the other, each spec's row count, ``t_first``, ``lanes``, the progress
    at the end (NaN where the spec never reached ``t_end``) and the last sector index."""
    L = x_in.size
    dth = TWO_PI / nb
    t_first = np.full(L, np.inf)
    lanes = np.zeros(L, np.int64)
    progress_end = np.full(L, np.nan)
    s_last = np.zeros(L, np.int64)
    counts = np.zeros(L, np.int64)
    rows = np.empty((1024, 8))  # sweep_kernel's rows; the last two columns unused
    n_rows = 0
    LP = np.empty(K + 1)
    w = np.empty(K + 1)
    tmp = np.empty(K + 1)
    for i in range(L):
        x, y, t = x_in[i], y_in[i], t_beg[i]
        vi, ri, ki, te, ai, bi, pr = v[i], rad[i], kap[i], t_end[i], a[i], b[i], prog[i]
        s_idx = 0
        lo, hi = sec[i, 0, 0], sec[i, 0, 1]
        th = lo if pr > 0 else hi
        P = ai
        for k in range(K + 1):
            LP[k] = ai
        d_p = 1.0
        w_last = 0.0
        started = False
        closing = False
        passes = 0
        n_lanes = 0
        rows = _push(rows, n_rows, t, x, y, th, P, 2.0, np.nan, np.nan)
        n_rows += 1
        counts[i] += 1
        cycles = 0
        while t < te and cycles < max_cycles:
            cycles += 1
            # -- the move step
            th1, p1, kind = th, P, 1.0
            adv = not started
            was_closing = started and closing
            if started and not was_closing:
                for k in range(K + 1):
                    tmp[k] = (bi - LP[k]) if d_p > 0 else (LP[k] - ai)
                gap = _np_sum(tmp, 0, K + 1) / (K + 1)
                if not gap <= 0.5 * ki * w_last + 1e-9:
                    for k in range(K + 1):
                        thg = lo + (hi - lo) * (k / K)
                        p = LP[k]
                        r_new = max(_radius(flat, times, pcts, nb, dth, t_step, p_step, thg,
                                            t, p) + d_p * ki * 2.0 * ri, 0.0)
                        p_new = _percentile_at(table, times, pcts, nb, dth, t_step,
                                               thg % TWO_PI, r_new, t)
                        w[k] = abs(p_new - p) / ki
                        LP[k] = min(max(p_new, ai), bi)
                    w_last = _np_sum(w, 0, K + 1) / (K + 1)
                    u = ((th - lo + 1e-9) % TWO_PI) / max(hi - lo, 1e-12)
                    g = min(max(int(np.rint(u * K)), 0), K)
                    p1 = LP[g]
                else:
                    shared = hi if pr > 0 else lo
                    if abs(th - shared) < 1e-9:
                        adv = True
                    else:
                        closing = True  # the next lane goes back to the shared edge
            if was_closing:
                adv = True
                closing = False
            if adv:
                go = started
                if go:
                    s_new = s_idx + 1
                    if s_new >= nsec[i]:
                        if passes == 0:
                            t_first[i] = t
                        passes += 1
                        s_new = 0
                    s_idx = s_new
                    lo, hi = sec[i, s_new, 0], sec[i, s_new, 1]
                    d_p *= -1.0
                for k in range(K + 1):
                    LP[k] = P  # the next sector's first lane: the percentile reached
                entry = lo if pr > 0 else hi
                egap = abs((entry - th + math.pi) % TWO_PI - math.pi)
                adjacent = go and egap < 1e-9
                if adjacent:
                    th = entry
                th1 = entry
                if not adjacent:
                    kind = 2.0
                started = True
            # the move (eq. 11)
            dt, r1 = _intercept(flat, times, pcts, nb, dth, p_step, lkp0, lkp1, th1, p1, x, y,
                                t, vi)
            if math.isfinite(dt) and dt > 1e-6:
                t = t + dt
                x = lkp0 + r1 * math.cos(th1)
                y = lkp1 + r1 * math.sin(th1)
                rows = _push(rows, n_rows, t, x, y, th1, p1, kind, np.nan, np.nan)
                n_rows += 1
                counts[i] += 1
            th, P = th1, p1
            n_lanes += 1
            # -- the lane: K steps across the sector, away from the edge the UAV is on
            at_lo = abs(th - lo) <= abs(th - hi)
            th0 = lo if at_lo else hi
            th_e = hi if at_lo else lo
            for k in range(1, K + 1):
                if not t < te:
                    break
                thk = th0 + (th_e - th0) * (k / K)
                pk = LP[k] if at_lo else LP[K - k]
                dt, r1 = _intercept(flat, times, pcts, nb, dth, p_step, lkp0, lkp1, thk, pk,
                                    x, y, t, vi)
                if math.isfinite(dt) and dt > 1e-6:
                    t = t + dt
                    x = lkp0 + r1 * math.cos(thk)
                    y = lkp1 + r1 * math.sin(thk)
                    rows = _push(rows, n_rows, t, x, y, thk, pk, 0.0, np.nan, np.nan)
                    n_rows += 1
                    counts[i] += 1
                th, P = thk, pk
            if t >= te:
                m = _np_sum(LP, 0, K + 1) / (K + 1)
                frac = ((m - ai) if d_p > 0 else (bi - m)) / (bi - ai)
                frac = min(max(frac, 0.0), 1.0)
                if passes > 0:
                    progress_end[i] = 1.0 + (te - t_first[i]) / max(te - t_beg[i], 1e-9)
                else:
                    progress_end[i] = (s_idx + frac) / nsec[i]
        lanes[i] = n_lanes
        s_last[i] = s_idx
    return rows[:n_rows, :6], counts, t_first, lanes, progress_end, s_last
