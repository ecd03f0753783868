"""Compiled line-of-sight shortening of a grid path: :func:`shortcut`.

:meth:`.gridpath.GridPlanner.shortcut_reference` tests a path's candidate jumps with numpy,
in growing batches; a UGV's pursuit of a moving point (``proposed_plus``'s closers) asks for
about two thousand short paths in a re-plan, and there the numpy calls' fixed cost on a few
legs of a few hundred samples is most of the time (a fifth of a lost-vehicle re-plan on
terrain).  This module runs the same tests as scalar code compiled by numba: the same legs,
sampled at the same fractions (as densely as the longest candidate's), the terrain's cells
and UGV speed factors (eq. 17) written out for one point, and the leg's mean slowness summed
in numpy's order (:func:`.serpentine_kernel._np_sum`).  The two agree to rounding (the tests
compare them on random paths over rough terrain with obstacles).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import njit
from .serpentine_kernel import _np_sum


@njit(cache=True)
def _cell(x, y, ox, oy, res, nx, ny):
    """Flat cell index of a point (clipped to the border) and whether it is inside, as
    :meth:`Terrain.cell_index`."""
    fx = math.floor((x - ox) / res)
    fy = math.floor((y - oy) / res)
    inside = fx >= 0 and fx < nx and fy >= 0 and fy < ny
    ix = int(min(max(fx, 0.0), nx - 1.0)) if fx == fx else 0
    iy = int(min(max(fy, 0.0), ny - 1.0)) if fy == fy else 0
    return iy * nx + ix, inside


@njit(cache=True)
def _free(ax, ay, bx, by, n, obst, ox, oy, res, nx, ny):
    """:func:`.gridpath.segments_free` of one leg with ``n`` samples (both ends)."""
    step = 1.0 / (n - 1)
    for k in range(n):
        s = 1.0 if k == n - 1 else k * step
        c, inside = _cell(ax + s * (bx - ax), ay + s * (by - ay), ox, oy, res, nx, ny)
        if inside and obst[c]:
            return False
    return True


@njit(cache=True)
def _time(ax, ay, bx, by, n, speed, gx, gy, obst, has_obst, ox, oy, res, nx, ny, k_up,
          k_down, safe, f_min, buf):
    """:func:`.gridpath.segment_time` of one leg with ``n`` samples (midpoints)."""
    dx = bx - ax
    dy = by - ay
    length = np.hypot(dx, dy)
    h = np.arctan2(dy, dx)
    ch = np.cos(h)
    sh = np.sin(h)
    for k in range(n):
        s = (k + 0.5) / n
        c, inside = _cell(ax + s * dx, ay + s * dy, ox, oy, res, nx, ny)
        slope = (gx[c] * ch + gy[c] * sh) if inside else 0.0
        up = np.exp(-k_up * max(slope, 0.0))
        down = np.exp(-k_down * max(-slope - safe, 0.0))
        f = max(up * down, f_min)
        if has_obst and inside and obst[c]:
            f = 0.0
        buf[k] = 1.0 / f if f > 0 else np.inf
    return length / speed * (_np_sum(buf, 0, n) / n)


@njit(cache=True)
def shortcut(xy, dt, until_s, speed, gx, gy, obst, has_obst, ox, oy, res, nx, ny, k_up,
             k_down, safe, f_min):
    """The kept vertices ``(m, 2)`` and their times ``(m,)`` of
    :meth:`.gridpath.GridPlanner.shortcut` (see there)."""
    n = xy.shape[0]
    out_xy = np.empty((n, 2))
    out_t = np.empty(n)
    out_xy[0, 0], out_xy[0, 1], out_t[0] = xy[0, 0], xy[0, 1], dt[0]
    m = 1
    buf = np.empty(16)
    i = 0
    while i < n - 1 and out_t[m - 1] < until_s:
        ax, ay = xy[i, 0], xy[i, 1]
        longest = 0.0
        for j in range(i + 1, n):
            longest = max(longest, np.hypot(xy[j, 0] - ax, xy[j, 1] - ay))
        n_free = max(2, int(math.ceil(longest / (0.25 * res))) + 1)
        n_time = max(1, int(math.ceil(longest / (0.5 * res))))
        if buf.size < n_time:
            buf = np.empty(n_time)
        jump, inc = i + 1, dt[i + 1] - dt[i]
        for j in range(n - 1, i, -1):  # the farthest first; the next vertex always goes
            free = (not has_obst) or _free(ax, ay, xy[j, 0], xy[j, 1], n_free, obst, ox, oy,
                                           res, nx, ny)
            span = dt[j] - dt[i]
            if not free:
                if j == i + 1:
                    jump, inc = j, span
                continue
            tt = _time(ax, ay, xy[j, 0], xy[j, 1], n_time, speed, gx, gy, obst, has_obst,
                       ox, oy, res, nx, ny, k_up, k_down, safe, f_min, buf)
            if tt <= span + 1e-9 or j == i + 1:
                jump, inc = j, min(tt, span)
                break
        out_xy[m, 0], out_xy[m, 1] = xy[jump, 0], xy[jump, 1]
        out_t[m] = out_t[m - 1] + inc
        m += 1
        i = jump
    return out_xy[:m], out_t[:m]


@njit(cache=True)
def segment_times(a, b, n, speed, gx, gy, obst, has_obst, ox, oy, res, nx, ny, k_up,
                  k_down, safe, f_min):
    """:func:`.gridpath.segment_time` of the legs ``a -> b`` (``(m, 2)`` each), every leg
    sampled at the midpoints of ``n`` equal pieces: :func:`_time` leg by leg."""
    m = a.shape[0]
    out = np.empty(m)
    buf = np.empty(n)
    for i in range(m):
        out[i] = _time(a[i, 0], a[i, 1], b[i, 0], b[i, 1], n, speed, gx, gy, obst, has_obst,
                       ox, oy, res, nx, ny, k_up, k_down, safe, f_min, buf)
    return out
