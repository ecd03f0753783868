"""Compiled loop of the bulk detection check (:func:`.coverage.first_contacts`).

For every (target, vehicle) pair it walks the blocks of intervals in time order, skips a
block whose bounding boxes (the vehicle's grown by its radius) do not overlap, tests the
intervals of the others with the arithmetic of :func:`.coverage.segment_contact` (the same
operations in the same order, in scalar form) and stops at the first contact.  The numpy
version tests every interval of every candidate block; with sweeps that stay near the
targets (small curves after a clue) nearly every block is a candidate, and stopping at the
first contact is what saves the time.  Results are identical (tests on random scenes).
"""

from __future__ import annotations

import math

import numpy as np
from .jit import njit


@njit(cache=True, inline='always')
def _touch(d0x, d0y, ddx, ddy, rr):
    """The first fraction of an interval at which a relative motion ``d0 + s dd`` comes
    within ``sqrt(rr)`` (0 when it starts inside), or -1 for none: the arithmetic of
    :func:`.coverage.segment_contact`, the same operations in the same order."""
    c = d0x * d0x + d0y * d0y - rr
    bq = d0x * ddx + d0y * ddy
    if c <= 0.0:
        return 0.0
    aq = ddx * ddx + ddy * ddy
    disc = bq * bq - aq * c
    if not (bq < 0.0 and disc >= 0.0):
        return -1.0
    s = c / (-bq + math.sqrt(max(disc, 0.0)))
    if not (s >= 0.0 and s <= 1.0):
        return -1.0
    return s


@njit(cache=True)
def contact_pairs(vxy, txy, rad, vbox_g, tbox, block, vis, use_vis, applies, steps, fracs):
    """Fill ``steps`` ``(n, V)`` and ``fracs`` with each pair's first contact (left as they
    are where there is none).  ``vxy`` ``(V, S+1, 2)``, ``txy`` ``(n, S+1, 2)``, ``rad``
    ``(V,)``, ``vbox_g`` ``(V, nblk, 4)`` the vehicles' block boxes grown by their radius,
    ``tbox`` ``(n, nblk, 4)`` the targets', ``vis`` ``(n, S+1)`` (used with ``use_vis``, for
    the vehicles of ``applies``)."""
    V = vxy.shape[0]
    n = txy.shape[0]
    S = vxy.shape[1] - 1
    nblk = vbox_g.shape[1]
    for i in range(n):
        for v in range(V):
            r = rad[v]
            rr = r * r
            done = False
            for j in range(nblk):
                if not (tbox[i, j, 0] <= vbox_g[v, j, 1] and tbox[i, j, 1] >= vbox_g[v, j, 0]
                        and tbox[i, j, 2] <= vbox_g[v, j, 3]
                        and tbox[i, j, 3] >= vbox_g[v, j, 2]):
                    continue
                for m in range(block):
                    k = j * block + m
                    if k >= S:
                        break
                    d0x = txy[i, k, 0] - vxy[v, k, 0]
                    d0y = txy[i, k, 1] - vxy[v, k, 1]
                    ddx = (txy[i, k + 1, 0] - vxy[v, k + 1, 0]) - d0x
                    ddy = (txy[i, k + 1, 1] - vxy[v, k + 1, 1]) - d0y
                    frac = _touch(d0x, d0y, ddx, ddy, rr)
                    if frac < 0.0:
                        continue
                    if use_vis and applies[v]:
                        seen = vis[i, k + 1] if frac > 0.5 else vis[i, k]
                        if not seen:
                            continue
                    steps[i, v] = k
                    fracs[i, v] = frac
                    done = True
                    break
                if done:
                    break


@njit(cache=True)
def first_sightings(tt, vxy, T, sxy, gxy, reach, m0k, m1k, jv, wv, vis, radius, dt, out):
    """First time a UAV flying the polyline ``vxy`` ``(M, 2)`` (vertex times ``tt``) sees
    each sample, into ``out`` ``(N,)`` (left as it is where never): the loop of
    :meth:`.planning.plus.PlanScorer.uav_times`.

    ``sxy`` ``(N, S, 2)`` the samples at the times ``T``, linear in between; ``gxy``
    ``(S, 2)`` the UAV at the times ``T``: a sample time is a candidate where the UAV is
    within ``reach`` (m) of the sample then; ``m0k``, ``m1k`` ``(S,)``
    the UAV segments overlapping ``[T_(k-1), T_(k+1)]``; ``jv``, ``wv`` ``(M,)`` each vertex
    time's sample interval and weight; ``vis`` ``(N, S)`` whether a sample is visible from
    the air.  Each (sample, segment) pair is tested once, with the arithmetic of
    :func:`.coverage.segment_contact` in scalar form and in time order, and a sample's loop
    stops at the first segment that starts after its earliest sighting so far (no later
    segment can see it sooner): the numpy version's minimum, without testing the rest."""
    N = sxy.shape[0]
    S = T.shape[0]
    rr = radius * radius
    reach2 = reach * reach
    for i in range(N):
        best = out[i]
        last = -1
        stop = False
        for k in range(S):
            ex = sxy[i, k, 0] - gxy[k, 0]
            ey = sxy[i, k, 1] - gxy[k, 1]
            if not ex * ex + ey * ey <= reach2:
                continue
            lo = m0k[k]
            if last > lo:
                lo = last
            hi = m1k[k]
            if hi > last:
                last = hi
            for m in range(lo, hi):
                if tt[m] >= best:
                    stop = True
                    break
                j0, w0 = jv[m], wv[m]
                j1, w1 = jv[m + 1], wv[m + 1]
                b0x = sxy[i, j0, 0] * (1.0 - w0) + sxy[i, j0 + 1, 0] * w0
                b0y = sxy[i, j0, 1] * (1.0 - w0) + sxy[i, j0 + 1, 1] * w0
                b1x = sxy[i, j1, 0] * (1.0 - w1) + sxy[i, j1 + 1, 0] * w1
                b1y = sxy[i, j1, 1] * (1.0 - w1) + sxy[i, j1 + 1, 1] * w1
                d0x = b0x - vxy[m, 0]
                d0y = b0y - vxy[m, 1]
                ddx = (b1x - vxy[m + 1, 0]) - d0x
                ddy = (b1y - vxy[m + 1, 1]) - d0y
                frac = _touch(d0x, d0y, ddx, ddy, rr)
                if frac < 0.0:
                    continue
                tc = tt[m] + frac * (tt[m + 1] - tt[m])
                kk = min(max(int(np.rint((tc - T[0]) / max(dt, 1e-9))), 0), S - 1)
                if not vis[i, kk]:
                    continue
                if tc < best:
                    best = tc
            if stop:
                break
        out[i] = best
