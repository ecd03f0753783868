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
                    c = d0x * d0x + d0y * d0y - rr
                    bq = d0x * ddx + d0y * ddy
                    if c <= 0.0:
                        frac = 0.0
                    else:
                        aq = ddx * ddx + ddy * ddy
                        disc = bq * bq - aq * c
                        if not (bq < 0.0 and disc >= 0.0):
                            continue
                        s = c / (-bq + math.sqrt(max(disc, 0.0)))
                        if not (s >= 0.0 and s <= 1.0):
                            continue
                        frac = s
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
