"""Compiled event loop of the lost-person walk (:meth:`.motion.TargetWalker.run`).

The numpy loop advances every target by one piece (to its cell edge, its segment's end or
its next report) per pass, and a pass costs some forty numpy calls whatever the number of
targets: a walk of 3600 s reported every 5 s takes over a thousand passes, and for the few
hundred model samples a planner draws the fixed cost of the calls is the whole cost.  This
kernel runs the very same passes as scalar code compiled by numba: in each pass it moves the
same targets by the same arithmetic, in the same order of operations, and draws the new
segments of the targets whose segments ended from the same ``numpy.random.Generator`` in the
same order (numba's Generator methods consume the bit generator as numpy's do), so the
positions and the generator's state afterwards are the numpy loop's, bit for bit (the tests
compare the two on flat ground, slopes, trees and obstacles).

It serves :class:`.motion.TargetWalker` itself; a subclass that draws its randomness
otherwise (the simulated world's per-target streams) and a walker that records its segments
use the numpy loop.
"""

from __future__ import annotations

import math

import numpy as np
from .jit import njit


@njit(cache=True)
def _blocked_at(x, y, ox, oy, res, nx, ny, obstacles):
    """True where the point lies in an obstacle cell (:meth:`Terrain.traversable`'s cell
    look-up, negated)."""
    fx = np.floor((x - ox) / res)
    fy = np.floor((y - oy) / res)
    inside = fx >= 0 and fx < nx and fy >= 0 and fy < ny
    if not inside:
        return False
    return obstacles[int(fy) * nx + int(fx)]


@njit(cache=True)
def walk(times, xy, heading, remaining, cos_h, sin_h, turns, wait, speed, t_s, lkp0, lkp1,
         sigma, d_max, max_turns, rng, exact_flat, obst, has_trees, ox, oy, res, nx, ny,
         gx, gy, trees, obstacles, tobler_flat, forest_factor, edge_eps, stuck_wait):
    """Walk the targets (state arrays, updated in place) on to each of ``times`` (see
    :meth:`.motion.TargetWalker.run`); returns the positions ``(n, K, 2)``."""
    n = xy.shape[0]
    K = times.size
    out = np.empty((n, K, 2))
    k = np.zeros(n, np.int64)
    tcur = np.full(n, t_s)
    tau = np.empty(n)
    for i in range(n):
        tau[i] = max(times[0] - tcur[i], 0.0)
    active = np.arange(n)
    na = n
    fin = np.empty(n, np.int64)
    two_pi = 2.0 * math.pi
    while na > 0:
        nf = 0
        for j in range(na):
            i = active[j]
            if obst and wait[i] > 0.0:
                # paused: spend the pause out of the time to the next report
                before = tau[i]
                w = min(wait[i], tau[i])
                wait[i] -= w
                tau[i] -= w
                tcur[i] += before - tau[i]
                continue
            px = xy[i, 0]
            py = xy[i, 1]
            c = cos_h[i]
            s = sin_h[i]
            rem = remaining[i]
            ta = tau[i]
            blocked = False
            if exact_flat:
                v = speed[i]
                reach = v * ta
                d = min(rem, reach)
                qx = px + d * c
                qy = py + d * s
                time_done = reach <= rem
                seg_done = not time_done
            else:
                fx = np.floor((px - ox) / res)
                fy = np.floor((py - oy) / res)
                inside = fx >= 0 and fx < nx and fy >= 0 and fy < ny
                ix = int(min(max(fx, 0.0), nx - 1.0))
                iy = int(min(max(fy, 0.0), ny - 1.0))
                cell = iy * nx + ix
                slope = gx[cell] * c + gy[cell] * s
                if not inside:
                    slope = 0.0
                f = math.exp(-3.5 * abs(slope + 0.05)) / tobler_flat
                if has_trees and trees[cell] and inside:
                    f = f * forest_factor
                v = speed[i] * f
                reach = v * ta
                if c != 0:
                    tx = (ox + (fx + (1.0 if c > 0 else 0.0)) * res - px) / c
                else:
                    tx = np.inf
                if s != 0:
                    ty = (oy + (fy + (1.0 if s > 0 else 0.0)) * res - py) / s
                else:
                    ty = np.inf
                cap = max(min(tx, ty), 0.0) + edge_eps
                d = min(min(rem, reach), cap)
                cap_hit = cap < rem and cap < reach
                qx = px + d * c
                qy = py + d * s
                if obst and cap_hit and _blocked_at(qx, qy, ox, oy, res, nx, ny, obstacles):
                    blocked = True
                    d = max(d - 2.0 * edge_eps, 0.0)
                    qx = px + d * c
                    qy = py + d * s
                    # a retreat that lands past the edge through rounding stays put
                    if _blocked_at(qx, qy, ox, oy, res, nx, ny, obstacles):
                        d = 0.0
                        qx = px
                        qy = py
                time_done = reach <= rem and not cap_hit and not blocked
                seg_done = (rem <= reach and not cap_hit) or blocked
            xy[i, 0] = qx
            xy[i, 1] = qy
            used = ta if time_done else d / v
            tcur[i] += ta if time_done else min(used, ta)
            tau[i] = 0.0 if time_done else max(ta - used, 0.0)
            remaining[i] = 0.0 if seg_done else rem - d
            if obst:
                if blocked and d <= 2.0 * edge_eps:
                    turns[i] += 1
                    if turns[i] >= max_turns:
                        turns[i] = 0
                        wait[i] = stuck_wait
                else:
                    turns[i] = 0
            if seg_done:
                fin[nf] = i
                nf += 1
        if nf > 0:
            # the next segments, drawn as TargetWalker._new_segments draws them
            noise = rng.standard_normal(nf)
            h = np.empty(nf)
            m = 0
            for j in range(nf):
                i = fin[j]
                rx = xy[i, 0] - lkp0
                ry = xy[i, 1] - lkp1
                h[j] = math.atan2(ry, rx) + sigma * noise[j]
                if rx == 0.0 and ry == 0.0:
                    m += 1
            if m > 0:
                u = rng.uniform(0.0, two_pi, m)
                q = 0
                for j in range(nf):
                    i = fin[j]
                    if xy[i, 0] - lkp0 == 0.0 and xy[i, 1] - lkp1 == 0.0:
                        h[j] = u[q]
                        q += 1
            lengths = rng.uniform(0.0, d_max, nf)
            for j in range(nf):
                i = fin[j]
                heading[i] = h[j]
                cos_h[i] = math.cos(h[j])
                sin_h[i] = math.sin(h[j])
                remaining[i] = lengths[j]
        # reports: targets whose time to the next report is used up
        for j in range(na):
            i = active[j]
            if tau[i] <= 0.0:
                kr = k[i]
                out[i, kr, 0] = xy[i, 0]
                out[i, kr, 1] = xy[i, 1]
                tcur[i] = times[kr]
                k[i] = kr + 1
                while k[i] < K and times[k[i]] <= tcur[i]:  # later reports at the same time
                    out[i, k[i], 0] = xy[i, 0]
                    out[i, k[i], 1] = xy[i, 1]
                    k[i] += 1
                if k[i] < K:
                    tau[i] = times[k[i]] - tcur[i]
        m = 0
        for j in range(na):
            if k[active[j]] < K:
                active[m] = active[j]
                m += 1
        na = m
    return out
