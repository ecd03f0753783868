"""AM-1: Archimedean spiral search from the LKP (paper Section 5.2, ref. [66]).

* **UAVs.**  Each UAV spirals outward over one concentric annulus ``[R_(i-1), R_i]`` with the
  spacing between turns equal to its sensor footprint ``2 r`` (times ``spacing_factor``):
  every annulus is covered once and equally.  The radii are chosen so that all UAVs finish
  at ``t_end`` together: UAV ``i`` needs the transit to ``R_(i-1)`` plus the spiral's length
  over its speed, so ``R_i`` follows from ``R_(i-1)`` in closed form (the exact arc length of
  the spiral is solved by root finding).  Which UAV takes which annulus is the order that
  reaches the largest outer radius (all orders are tried for up to 6 UAVs).  If the team
  would reach beyond the search area (the 100 % curve at ``t_end``) the annuli are scaled
  down to it and the UAVs fly their spirals back and forth until ``t_end``.
* **UGVs.**  ``n`` UGVs follow ``n`` interleaved spirals from the LKP (arm ``k`` rotated by
  ``2 pi k / n``), so that together they sweep turns ``S / n`` apart: the offset that
  minimises redundant coverage.  Each arm reaches the outer radius ``R_ext`` at ``t_end``
  (``S = pi R_ext^2 / (v D)``, never below ``n`` footprints).  The paper takes ``R_ext`` to
  be the outer edge of the search area; the baseline is tuned by choosing ``R_ext`` among
  ``ugv_extent_fractions`` of that edge to maximise the team's detections on samples of the
  model, the same samples the proposed method is scored on.
* **Re-planning** (from ``positions``): each vehicle goes to the nearest point of its
  pattern and carries on along it from there.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from wisar_msgs_py.types import Trajectory

from .spiral import spiral_length, spiral_points, timed_path
from .team import TeamPlan, TeamPlanOptions, eval_set, fit_window, setup


@dataclass
class Am1Options(TeamPlanOptions):
    """AM-1 options (plus the shared :class:`TeamPlanOptions`): ``spacing_factor``: UAV
    spiral spacing in sensor footprints; ``ugv_extent_fractions``: candidate UGV spiral
    extents, as fractions of the search area's outer radius; ``ugv_extent_m``: a fixed
    extent instead (no tuning)."""

    spacing_factor: float = 1.0
    ugv_extent_fractions: tuple = (0.15, 0.25, 0.35, 0.5, 0.65, 0.8, 1.0)
    ugv_extent_m: float | None = None


def annuli(speeds, radii, starts_dist, D, spacing_factor=1.0):
    """Outer radii ``R_1..R_M`` of the UAVs' annuli (in the given order) so that every UAV
    finishes its spiral after ``D`` seconds: transit ``|R_(i-1) - d_i| / v_i`` then the
    spiral's length over ``v_i``."""
    from scipy.optimize import brentq

    R = [0.0]
    for v, r, d in zip(speeds, radii, starts_dist):
        s = 2.0 * r * spacing_factor
        budget = v * D - abs(R[-1] - d)
        if budget <= 0:
            R.append(R[-1])
            continue
        lo = R[-1]
        hi = math.sqrt(lo * lo + s * budget / math.pi) + s + 1.0
        R.append(brentq(lambda x: spiral_length(lo, x, s) - budget, lo, hi, xtol=1e-6))
    return R[1:]


def plan_am1(scenario, curves, terrain, *, t_start_s=None, positions=None, vehicles=None,
             rng=None, options=None, previous=None) -> TeamPlan:
    """AM-1 (see the module docstring); a re-plan rejoins the pattern, which is laid out
    from the scenario alone, so ``previous`` is not needed."""
    o = options if isinstance(options, Am1Options) else Am1Options(
        **(vars(options) if options is not None else {}))
    s = setup(scenario, curves, method='am1', t_start_s=t_start_s, positions=positions,
              vehicles=vehicles, rng=rng, options=o)
    # The pattern is laid out from the scenario's start; a re-plan rejoins it.
    t_pat = float(scenario.start_s) if s.replan and s.t0 >= scenario.start_s else s.t0
    D = s.t_end - t_pat
    lkp = tuple(curves.lkp)
    r_edge = outer_edge_m(curves, s.t_end)
    info = {'r_edge_m': r_edge}
    trajectories = {}

    # ---- UAVs: concentric annuli, all finishing at t_end.
    uavs = list(s.uavs)
    starts = {v.name: v.start for v in uavs}
    best = None
    orders = (itertools.permutations(range(len(uavs))) if len(uavs) <= 6
              else [tuple(np.argsort([-v.speed_mps for v in uavs]))])
    for order in orders:
        vs = [uavs[i] for i in order]
        R = annuli([v.speed_mps for v in vs], [v.radius_m for v in vs],
                   [math.hypot(starts[v.name][0] - lkp[0], starts[v.name][1] - lkp[1])
                    for v in vs], D, o.spacing_factor)
        if best is None or (R and R[-1] > best[1][-1] + 1e-6):
            best = (order, R)
    uav_pattern = {}
    if uavs:
        order, R = best
        scale = min(1.0, r_edge / R[-1]) if R and R[-1] > 0 else 1.0
        info['uav_annuli_m'] = {}
        inner = 0.0
        for i, R_i in zip(order, R):
            v = uavs[i]
            R_i *= scale
            pts = spiral_points(lkp, inner, R_i, 2.0 * v.radius_m * o.spacing_factor)
            uav_pattern[v.name] = (pts, v.speed_mps)
            info['uav_annuli_m'][v.name] = (inner, R_i)
            inner = R_i

    # ---- UGVs: interleaved arms to R_ext.
    ugvs = list(s.ugvs)
    n = len(ugvs)
    ev = None
    origin = dict(starts, **{u.name: u.start for u in ugvs})

    def ugv_patterns(r_ext):
        return ugv_arms(lkp, ugvs, r_ext, t_pat, s.t_end, terrain, origin)

    uav_full = {name: timed_path(pts, t_pat, s.t_end, v, terrain=terrain, start=starts[name])
                for name, (pts, v) in uav_pattern.items()}
    if n:
        if o.ugv_extent_m is not None:
            r_ext = float(o.ugv_extent_m)
        else:
            ev = eval_set(scenario, curves, terrain, s)
            uav_names = list(uav_full)
            k_uav = (ev.detections([fit_window(uav_full[nm], s.t0, s.t_end) for nm in uav_names],
                                   [v.radius_m for v in uavs], np.ones(len(uav_names), bool))
                     if uav_names else np.full((ev.n, 0), -1))
            base = (k_uav >= 0).any(axis=1) if uav_names else np.zeros(ev.n, bool)
            scores = []
            for frac in o.ugv_extent_fractions:
                trs = ugv_patterns(frac * r_edge)
                names = list(trs)
                k = ev.detections([fit_window(trs[nm], s.t0, s.t_end) for nm in names],
                                  [u.radius_m for u in ugvs], np.zeros(len(names), bool))
                scores.append((float((base | (k >= 0).any(axis=1)).mean()), -frac, frac))
            r_ext = max(scores)[2] * r_edge
            info['ugv_extent_scores'] = [(f, p) for p, _, f in scores]
        ugv_full = ugv_patterns(r_ext)
        info['ugv_extent_m'] = r_ext
    else:
        ugv_full = {}

    # ---- Re-planning: rejoin the pattern at its nearest point.
    for name, tr in list(uav_full.items()) + list(ugv_full.items()):
        pos = s.positions[name]
        if s.replan:
            tr = _rejoin(tr, pos, s.t0, s.t_end, name in ugv_full, terrain)
        trajectories[name] = fit_window(tr, s.t0, s.t_end)
    return TeamPlan('am1', s.t0, s.t_end, trajectories, {}, {}, True, 'ok', info)


def outer_edge_m(curves, t_s: float) -> float:
    """The search area's outer radius at ``t_s``: the farthest point of the 100 % curve
    (180 bearings)."""
    th = np.linspace(0, 2 * math.pi, 181)[:-1]
    return float(np.max(curves.radius(th, t_s, 100.0)))


def ugv_arms(lkp, ugvs, r_ext: float, t_from: float, t_end: float, terrain, starts) -> dict:
    """AM-1's UGV pattern: ``n = len(ugvs)`` interleaved spirals from ``lkp`` out to
    ``r_ext`` (arm ``k`` rotated by ``2 pi k / n``; turns ``S`` apart, ``S`` the spacing at
    which a UGV's arm ends at ``r_ext`` at ``t_end``, and no less than ``2 r n``), each UGV
    (``name``, ``speed_mps``, ``radius_m``) first going from ``starts[name]`` to the LKP, by
    the terrain's speeds and round obstacles, then along its arm from ``t_from``.  Returns
    name -> trajectory."""
    n = len(ugvs)
    D = t_end - t_from
    out = {}
    for k, u in enumerate(ugvs):
        S = max(math.pi * r_ext ** 2 / max(u.speed_mps * D, 1e-9), 2.0 * u.radius_m * n)
        pts = spiral_points(lkp, 0.0, r_ext, S, theta0=2 * math.pi * k / max(n, 1),
                            max_ds_m=max(terrain.resolution_m if terrain else 20.0, 20.0))
        start = np.asarray(starts[u.name], float)
        if np.hypot(*(start - pts[0])) <= 1e-6:
            out[u.name] = timed_path(pts, t_from, t_end, u.speed_mps, terrain=terrain,
                                     ground=True, start=start)
            continue
        # The drive to the arm is timed on its own (a leg kilometres long would otherwise
        # set how finely every short leg of the arm is sampled for the terrain).
        there = timed_path(pts[:1], t_from, t_end, u.speed_mps, terrain=terrain, ground=True,
                           start=start, repeat=False)
        if there.t.size < 2:  # the LKP cannot be reached: the UGV waits where it is
            out[u.name] = Trajectory(np.array([t_from, t_end]), np.stack([start, start]))
            continue
        if there.t[-1] >= t_end or np.hypot(*(there.xy[-1] - pts[0])) > 1e-6:
            out[u.name] = there  # the window ends on the way
            continue
        arm = timed_path(pts, float(there.t[-1]), t_end, u.speed_mps, terrain=terrain,
                         ground=True)
        out[u.name] = Trajectory(np.concatenate([there.t, arm.t[1:]]),
                                 np.concatenate([there.xy, arm.xy[1:]]))
    return out


def _rejoin(tr: Trajectory, pos, t0, t_end, ground, terrain) -> Trajectory:
    """Go from ``pos`` to the pattern's nearest point, then carry on along the pattern."""
    d = np.hypot(tr.xy[:, 0] - pos[0], tr.xy[:, 1] - pos[1])
    k = int(np.argmin(d))
    rest = tr.xy[k:]
    speed = np.hypot(*np.diff(tr.xy, axis=0).T) / np.maximum(np.diff(tr.t), 1e-9)
    v = float(np.median(speed[speed > 0])) if np.any(speed > 0) else 1.0
    return timed_path(rest, t0, t_end, v, terrain=terrain, ground=ground, start=pos,
                      repeat=False)
