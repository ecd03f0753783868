"""Archimedean spirals and pattern following, for the AM-1 baseline.

A spiral ``r = r0 + b (theta - theta0)`` (counter-clockwise) has spacing ``2 pi b`` between
successive turns; :func:`spiral_points` samples it by angle and arc length, and
:func:`timed_path` turns a polyline into a timed trajectory at a vehicle's speed: straight
legs at constant speed in the air, and for UGVs the terrain's speed factor along each leg,
with the grid shortest path round every obstacle that blocks the polyline.
"""

from __future__ import annotations

import math

import numpy as np

from wisar_msgs_py.types import Trajectory

from .gridpath import GridPlanner, segment_time, segments_free


def spiral_points(centre, r0: float, r1: float, spacing_m: float, theta0: float = 0.0,
                  max_dtheta: float = 2 * math.pi / 90, max_ds_m: float = 50.0):
    """Points ``(n, 2)`` of the Archimedean spiral from radius ``r0`` to ``r1`` about
    ``centre`` with ``spacing_m`` between turns, counter-clockwise from bearing ``theta0``;
    consecutive points at most ``max_dtheta`` apart in angle and ``max_ds_m`` in arc."""
    b = spacing_m / (2 * math.pi)
    if r1 <= r0 or b <= 0:
        return np.array([[centre[0] + r0 * math.cos(theta0), centre[1] + r0 * math.sin(theta0)]])
    total = (r1 - r0) / b  # angle swept
    # Step in angle: dtheta <= max_dtheta and r dtheta <= max_ds.
    th = [0.0]
    while th[-1] < total:
        r = r0 + b * th[-1]
        th.append(min(total, th[-1] + min(max_dtheta, max_ds_m / max(r, 1e-6),
                                          max_ds_m / max(b, 1e-6))))
    th = np.asarray(th)
    r = r0 + b * th
    ang = theta0 + th
    return np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], axis=-1)


def spiral_length(r0: float, r1: float, spacing_m: float) -> float:
    """Arc length of the spiral between radii ``r0`` and ``r1`` (exact)."""
    b = spacing_m / (2 * math.pi)

    def F(th):  # integral of sqrt((b th)^2 + b^2) dth = b/2 (th sqrt(1+th^2) + asinh th)
        return 0.5 * b * (th * math.sqrt(1 + th * th) + math.asinh(th))

    return F(r1 / b) - F(r0 / b)


def timed_path(points, t0: float, t_end: float, speed_mps: float, *, terrain=None,
               start=None, ground=False, repeat=True, grid_res=None) -> Trajectory:
    """Follow ``points`` from ``t0`` until ``t_end`` at ``speed_mps``.

    ``start``: the vehicle's position (a straight or grid leg to the first point comes
    first); ``ground``: a UGV (terrain speed and obstacles apply); ``repeat``: when the
    pattern ends before ``t_end`` it is flown back and forth again."""
    pts = np.asarray(points, float)
    if start is not None:
        pts = np.concatenate([np.asarray(start, float)[None], pts])
    ts, xs = [t0], [pts[0]]
    t = t0
    seq = pts
    rounds = 0
    while t < t_end and rounds < 50:
        a, b = seq[:-1], seq[1:]
        if ground and terrain is not None and not terrain.is_flat:
            dt = segment_time(terrain, a, b, speed_mps)
            free = segments_free(terrain, a, b)
        else:
            dt = np.hypot(*(b - a).T) / speed_mps
            free = np.ones(a.shape[0], bool)
        i = 0
        n = a.shape[0]
        ok = free & np.isfinite(dt)
        while i < n and t < t_end:
            if ok[i]:
                # A run of free legs at once: each leg taken while the time before it is
                # short of t_end, its time added to the clock in turn (the same sums in the
                # same order as leg by leg); zero-length legs add nothing.
                j = n if ok[i:].all() else i + int(np.argmin(ok[i:]))
                move = dt[i:j] > 1e-9
                clock = np.cumsum(np.concatenate([[t], dt[i:j][move]]))
                k = int(np.count_nonzero(clock[:-1] < t_end))
                ts.extend(clock[1:k + 1])
                xs.extend(b[i:j][move][:k])
                t = float(clock[k])
                i = j
                continue
            # Blocked: grid path to the next point that is free and whose leg is free.
            j = i
            while j < n and not (free[j] and terrain.traversable(b[j])):
                j += 1
            if j >= n:
                break
            goal = b[j]
            here = xs[-1]
            m = 300.0
            box = (min(here[0], goal[0]) - m, max(here[0], goal[0]) + m,
                   min(here[1], goal[1]) - m, max(here[1], goal[1]) + m)
            try:
                g = GridPlanner(terrain, speed_mps, box, grid_res)
                pxy, pdt = g.path(here, goal)
            except ValueError:
                i = j + 1
                continue
            for q, qd in zip(pxy[1:], np.diff(pdt)):
                if qd > 1e-9:
                    t += float(qd)
                    ts.append(t)
                    xs.append(q)
            i = j + 1
        if not repeat:
            break
        seq = seq[::-1]
        rounds += 1
    tr = Trajectory.concatenate([Trajectory(np.asarray(ts), np.asarray(xs))])
    return tr
