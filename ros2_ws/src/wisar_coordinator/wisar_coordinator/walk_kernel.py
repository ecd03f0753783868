"""Compiled event loop of the lost-person walk (:meth:`.motion.TargetWalker.run`).

The numpy loop advances every target by one piece (to its cell edge, its segment's end or
its next report) per pass, and a pass costs some forty numpy calls whatever the number of
targets: a walk of 3600 s reported every 5 s takes over a thousand passes, and for the few
hundred model samples a planner draws (or the one or two targets of a mission) the fixed
cost of the calls is the whole cost.  :func:`walk_passes` runs the very same passes as
scalar code compiled by numba: in each pass it moves the same targets by the same
arithmetic, in the same order of operations.  It returns to the walker after the moves of
any pass in which segments ended; the walker draws their next segments
(:meth:`.motion.TargetWalker._new_segments`, in numpy, from its generator or its per-target
streams) and calls it again to finish the pass.  So the positions, the draws and the
generator's state afterwards are the numpy loop's, bit for bit (the tests compare the two
on flat ground, slopes, trees and obstacles, and with walled-in targets that pause).
"""

from __future__ import annotations

import numpy as np
from .jit import njit
from .planning.shortcut_kernel import _cell


@njit(cache=True)
def _blocked_at(x, y, ox, oy, res, nx, ny, obstacles):
    """True where the point lies in an obstacle cell (:meth:`Terrain.traversable`,
    negated)."""
    c, inside = _cell(x, y, ox, oy, res, nx, ny)
    return inside and obstacles[c]


@njit(cache=True)
def _reports(times, xy, out, k, tcur, tau, active, na):
    """A pass's reports (targets whose time to the next report is used up) and the targets
    still walking after it: returns their count (``active[:count]``)."""
    K = times.size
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
    return m


@njit(cache=True)
def walk_passes(times, out, k, tcur, tau, active, na, finish_pass, fin, xy, remaining,
                cos_h, sin_h, turns, wait, speed, max_turns, exact_flat, obst, has_trees,
                ox, oy, res, nx, ny, gx, gy, trees, obstacles, tobler_flat, forest_factor,
                edge_eps, stuck_wait):
    """Run the walk's passes (see :meth:`.motion.TargetWalker.run`; the state arrays are
    updated in place; ``active[:na]`` the targets still walking) until a pass ends
    segments: returns ``(nf, na)`` with the targets whose segments ended in ``fin[:nf]``,
    their next segments to be drawn before the call that finishes the pass
    (``finish_pass``); ``nf = 0`` when every target has made its last report."""
    if finish_pass:
        na = _reports(times, xy, out, k, tcur, tau, active, na)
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
                f = np.exp(-3.5 * abs(slope + 0.05)) / tobler_flat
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
            return nf, na
        na = _reports(times, xy, out, k, tcur, tau, active, na)
    return 0, 0
