"""AM-2: information-gathering search (paper Section 5.2, ref. [38]), for mobile targets.

The original method keeps a probability grid of the target's location; UAVs move so as to
gain the most information (reduce the uncertainty fastest) and UGVs refine the estimate.
Following the paper's modifications for a mobile target:

* **Belief.**  The grid is built every decision period from a particle set: samples of the
  motion model (the planners' model, not the true target) carried forward along their own
  simulated walks, each with a weight.  When a vehicle's swept footprint covers a particle
  (the same swept-disk test as the detection check; UAVs only where the particle is
  visible) the particle's weight drops to zero: the negative information of not finding the
  target there.  Because the particles keep walking, searched cells fill up again as targets
  wander back in: the belief forgets exactly as the confidence area of Section 3.2 shrinks,
  so **pseudo-redundant coverage** is avoided by construction.
* **Control.**  Every ``decision_s`` each vehicle in turn (UAVs first) picks, among
  ``headings`` straight moves over its look-ahead horizon, the one whose footprint covers the
  most probability mass of the grid predicted for the middle of the horizon (for a perfect
  binary sensor the expected information gain grows with that mass), UAVs counting only
  visible mass.  What it will cover is taken out of the grid before the next vehicle
  chooses, so vehicles do not duplicate each other.  When no heading gains anything the
  vehicle heads for the cell of most mass per unit travel time.  UGVs keep to traversable
  ground at their terrain-dependent speed.
* **Tracking until a UGV confirms** is the vehicles' behaviour after a detection (the
  mission engine runs it for every method); this module plans the search before it.
* **Re-planning keeps the belief.**  A plan carries its belief (:class:`Am2Belief`: the
  particles' paths on the plan's decision grid and the time each particle was swept).
  (``TeamPlan.state``).  Given the plan it replaces (``previous``), a re-plan on the same curves (a lost or
  rejoining vehicle) takes the same particles on, without the ones swept before the
  re-plan time, and decides on the same grid from there (its first decision at the re-plan
  time, with the particles' positions interpolated there).  What was searched stays
  searched: the team does not search again the mass it already cleared.  After a clue the
  model restarts at the clue (new curves), and so does the belief: fresh particles leave the
  clue's position at its time (the clue's time less its age), and those that the replaced
  plan's vehicles swept between then and the re-plan (:func:`swept_since`, the planned
  trajectories: what the coordinator knows of where its vehicles went) start with no weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wisar_msgs_py.types import Trajectory

from wisar_coordinator.coverage import first_contacts
from .evaluate import swept_since, sweeps_from
from .team import TeamPlan, TeamPlanOptions, fit_window, setup


@dataclass
class Am2Belief:
    """The particle belief of an AM-2 plan: ``times_s`` ``(T,)`` the plan's decision times
    (and beyond ``t_end`` by the longest look-ahead); ``paths`` ``(P, T, 2)`` the particles'
    positions at those times; ``visible`` ``(P, T)`` where a UAV can see them; ``swept_s``
    ``(P,)`` the time each particle was swept by the plan's vehicles (``inf``: never), so
    its weight is 1 before and 0 from then on; ``origin`` ``(x, y, t)``: where and when the
    particles' model starts (the curves' LKP and first time)."""

    times_s: np.ndarray
    paths: np.ndarray
    visible: np.ndarray
    swept_s: np.ndarray
    origin: tuple

    def weights_at(self, t_s: float) -> np.ndarray:
        """The particles' weights ``(P,)`` at ``t_s``: 0 once swept."""
        return (self.swept_s > t_s).astype(float)

    def carried_to(self, t_s: float, terrain) -> 'Am2Belief':
        """The belief from ``t_s`` on: the first time is ``t_s`` (positions interpolated
        between the two decision times around it), then the decision times after it."""
        ts = self.times_s
        m = int(np.searchsorted(ts, t_s + 1e-9, side='left'))
        m = min(max(m, 1), ts.size - 1)
        f = min(max((t_s - ts[m - 1]) / (ts[m] - ts[m - 1]), 0.0), 1.0)
        first = (1.0 - f) * self.paths[:, m - 1] + f * self.paths[:, m]
        vis0 = (np.ones(first.shape[0], bool) if terrain is None
                else np.asarray(terrain.visible_from_air(first), bool))
        return Am2Belief(np.concatenate([[t_s], ts[m:]]),
                         np.concatenate([first[:, None], self.paths[:, m:]], axis=1),
                         np.concatenate([vis0[:, None], self.visible[:, m:]], axis=1),
                         self.swept_s.copy(), self.origin)


@dataclass
class Am2Options(TeamPlanOptions):
    """AM-2 options: ``particles``: belief samples; ``cell_m``: grid cell; ``decision_s``:
    control period; ``headings``: candidate directions; ``horizon_uav_s`` /
    ``horizon_ugv_s``: look-ahead of each move."""

    particles: int = 2000
    cell_m: float = 100.0
    decision_s: float = 10.0
    headings: int = 16
    horizon_uav_s: float = 40.0
    horizon_ugv_s: float = 120.0


def previous_belief(previous, curves, t0: float, options: 'Am2Options'):
    """The belief of ``previous`` (a plan being replaced) if a re-plan at ``t0`` on
    ``curves`` can take it on: an AM-2 plan's, on curves with the same origin (no clue since),
    with as many particles and the same decision period, covering ``t0``; else None."""
    b = getattr(previous, 'state', None)
    if not isinstance(b, Am2Belief):
        return None
    origin = (float(curves.lkp[0]), float(curves.lkp[1]), float(curves.times_s[0]))
    ts = b.times_s
    if (b.origin != origin or b.paths.shape[0] != int(options.particles) or ts.size < 2
            or not ts[0] <= t0 < ts[-1]
            or not math.isclose(float(ts[-1] - ts[-2]), float(options.decision_s),
                                rel_tol=1e-9)):
        return None
    return b


def plan_am2(scenario, curves, terrain, *, t_start_s=None, positions=None, vehicles=None,
             rng=None, options=None, previous=None) -> TeamPlan:
    """AM-2 (see the module docstring); ``previous``: the plan this one replaces, whose
    belief a re-plan on the same curves carries on (:func:`previous_belief`)."""
    from wisar_coordinator.motion import simulate_paths

    o = options if isinstance(options, Am2Options) else Am2Options(
        **(vars(options) if options is not None else {}))
    s = setup(scenario, curves, method='am2', t_start_s=t_start_s, positions=positions,
              vehicles=vehicles, rng=rng, options=o)
    t0, t_end = s.t0, s.t_end
    dt = float(o.decision_s)
    H = max(o.horizon_uav_s, o.horizon_ugv_s)
    origin = (float(curves.lkp[0]), float(curves.lkp[1]), float(curves.times_s[0]))
    kept = previous_belief(previous, curves, t0, o)
    if kept is not None:
        # The particles of the plan replaced, on its grid from t0 on, less those swept.
        bel = kept.carried_to(t0, terrain)
        ext, part, visible, swept = bel.times_s, bel.paths, bel.visible, bel.swept_s
        w = bel.weights_at(t0)
        inner = ext[(ext > t0 + 1e-9) & (ext < t_end - 1e-9)]
        times = np.concatenate([[t0], inner, [t_end]])
    else:
        n_dec = max(1, int(math.ceil((t_end - t0) / dt - 1e-9)))
        times = np.minimum(t0 + dt * np.arange(n_dec + 1), t_end)
        # Particle paths at the decision times and at the middle of each look-ahead horizon.
        ext = np.arange(t0, t_end + H + dt, dt)
        c0 = float(curves.times_s[0])
        # A fresh model after a clue starts before the re-plan: the particles walk from the
        # clue's time, and those the replaced plan's vehicles swept on the way to now start
        # with no weight.
        t_from = sweeps_from(curves, previous, t0)
        hist = np.zeros(0) if t_from is None else np.arange(t_from, t0 - 1e-9, dt)
        part = simulate_paths(scenario.target.model, terrain, o.particles,
                              np.concatenate([hist, ext]) - c0, s.rng,
                              start_xy=tuple(curves.lkp), lkp=tuple(curves.lkp))  # (P, T, 2)
        if hist.size:
            swept = swept_since(scenario, previous, np.append(hist, t0),
                                part[:, :hist.size + 1], terrain)  # inf or <= t0
            part = part[:, hist.size:]
        else:
            swept = np.full(o.particles, np.inf)
        visible = (np.ones(part.shape[:2], bool) if terrain is None
                   else np.asarray(terrain.visible_from_air(part), bool))
        w = (swept > t0).astype(float)
    n_dec = times.size - 1
    mass0 = float(w.mean())
    # Grid covering every particle over the window.
    lo = part.reshape(-1, 2).min(axis=0) - 500.0
    hi = part.reshape(-1, 2).max(axis=0) + 500.0
    cell = float(o.cell_m)
    nx = int(math.ceil((hi[0] - lo[0]) / cell))
    ny = int(math.ceil((hi[1] - lo[1]) / cell))

    # (np.minimum/np.maximum rather than np.clip, whose fixed cost was a third of a plan)
    def grid_of(xy, weights):
        ix = np.minimum(np.maximum(((xy[:, 0] - lo[0]) / cell).astype(int), 0), nx - 1)
        iy = np.minimum(np.maximum(((xy[:, 1] - lo[1]) / cell).astype(int), 0), ny - 1)
        g = np.bincount(iy * nx + ix, weights=weights, minlength=nx * ny)
        return g.reshape(ny, nx)

    def lookup(g, pts):
        ix = np.minimum(np.maximum(((pts[..., 0] - lo[0]) / cell).astype(int), 0), nx - 1)
        iy = np.minimum(np.maximum(((pts[..., 1] - lo[1]) / cell).astype(int), 0), ny - 1)
        inside = ((pts[..., 0] >= lo[0]) & (pts[..., 0] < lo[0] + nx * cell)
                  & (pts[..., 1] >= lo[1]) & (pts[..., 1] < lo[1] + ny * cell))
        return np.where(inside, g[iy, ix], 0.0), iy, ix, inside

    veh = [(v, 'uav') for v in s.uavs] + [(v, 'ugv') for v in s.ugvs]
    pos = {v.name: np.array(s.positions[v.name], float) for v, _ in veh}
    paths = {v.name: [(t0, *pos[v.name])] for v, _ in veh}
    heads = 2 * math.pi * np.arange(o.headings) / o.headings
    unit = np.stack([np.cos(heads), np.sin(heads)], axis=-1)
    cx = lo[0] + (np.arange(nx) + 0.5) * cell
    cy = lo[1] + (np.arange(ny) + 0.5) * cell
    # Each vehicle's look-ahead: the sample points of a straight move along every heading,
    # as offsets from where it is, shape (H, ns, 2).
    ahead = {}
    for v, kind in veh:
        L = v.speed_mps * (o.horizon_uav_s if kind == 'uav' else o.horizon_ugv_s)
        ns = max(2, int(math.ceil(L / (0.5 * cell))))
        ahead[v.name] = (unit[:, None, :] * (L * (np.arange(ns) + 0.5) / ns)[None, :, None],
                         L, ns)
    radii = np.array([float(v.radius_m) for v, _ in veh])
    is_uav = np.array([kind == 'uav' for _, kind in veh])
    ugv_names = [v.name for v, kind in veh if kind == 'ugv']
    sloped = terrain is not None and not terrain.is_flat and bool(ugv_names)
    blocking = terrain is not None and terrain.has_obstacles and bool(ugv_names)

    for k in range(n_dec):
        ta, tb = times[k], times[k + 1]
        if tb <= ta:
            break
        i_now = k  # the particles' column of the decision time
        plans = {}
        grids = {}
        fac_of = {}
        if sloped:
            # The UGVs' speed factor along every heading, 0 where the look-ahead meets an
            # obstacle: one terrain look-up for all of them (it depends only on where each
            # one is at the decision time).
            here = np.array([pos[n] for n in ugv_names])
            pts = np.concatenate([(pos[n] + ahead[n][0]).reshape(-1, 2) for n in ugv_names])
            free = terrain.traversable(pts)
            f_all = terrain.ugv_speed_factor(here[:, None, :], heads[None, :])  # (U, H)
            at = 0
            for u, n in enumerate(ugv_names):
                m = ahead[n][0].shape[0] * ahead[n][2]
                ok = free[at:at + m].reshape(len(heads), -1).all(axis=1)
                at += m
                fac_of[n] = np.where(ok, f_all[u], 0.0)
        for v, kind in veh:
            horizon = o.horizon_uav_s if kind == 'uav' else o.horizon_ugv_s
            j = min(i_now + int(round(0.5 * horizon / dt)), part.shape[1] - 1)
            key = (kind, j)
            if key not in grids:
                ww = w * (visible[:, j] if kind == 'uav' else 1.0)
                grids[key] = grid_of(part[:, j], ww)
            g = grids[key]
            p = pos[v.name]
            speed = v.speed_mps
            off, L, ns = ahead[v.name]
            pts = p[None, None, :] + off  # (H, ns, 2)
            fac = fac_of.get(v.name, np.ones(len(heads)))  # (fac_of: the UGVs on slopes)
            val, iy, ix, inside = lookup(g, pts)
            # Mass in the footprint: cell mass times the swept share of the cell.
            share = min(1.0, 2.0 * v.radius_m * (L / ns) / (cell * cell))
            gain = (val * share).sum(axis=1) * fac
            if gain.max() > 1e-12:
                h = int(np.argmax(gain))
                direction = unit[h]
                # Take what it will cover out of the grids the others see (the same cells
                # in every grid).
                yy, xx, ins = iy[h], ix[h], inside[h]
                for gg in grids.values():
                    gg[yy[ins], xx[ins]] *= (1.0 - share)
                step_speed = speed * (fac[h] if kind == 'ugv' else 1.0)
            else:
                # Nothing within reach: head for the most mass per unit travel time.
                d = np.hypot(cx[None, :] - p[0], cy[:, None] - p[1])
                score = g / (1.0 + d / max(speed * horizon, 1.0))
                iy_, ix_ = np.unravel_index(int(np.argmax(score)), score.shape)
                tgt = np.array([cx[ix_], cy[iy_]])
                dvec = tgt - p
                nrm = float(np.hypot(*dvec))
                direction = dvec / nrm if nrm > 1e-9 else np.array([1.0, 0.0])
                step_speed = speed
                if kind == 'ugv' and terrain is not None and not terrain.is_flat:
                    hd = math.atan2(direction[1], direction[0])
                    f = float(terrain.ugv_speed_factor(p[None], np.array([hd]))[0])
                    nxt = p + direction * speed * f * (tb - ta)
                    step_speed = speed * f if terrain.traversable(nxt[None])[0] else 0.0
            plans[v.name] = p + direction * step_speed * (tb - ta)
        if blocking:
            # A UGV whose move would cross an obstacle stays where it is.
            a = np.array([pos[n] for n in ugv_names])
            b = np.array([plans[n] for n in ugv_names])
            seg = a[:, None] + np.linspace(0, 1, 6)[None, :, None] * (b - a)[:, None]
            stuck = ~terrain.traversable(seg).all(axis=1)
            for u in np.flatnonzero(stuck):
                plans[ugv_names[u]] = a[u].copy()
        # Belief update: particles swept by a footprint over [ta, tb] are not there.  Only
        # the particles still weighted can change; every vehicle's step is checked against
        # all of them at once by the compiled swept-disk test (the UAVs see a particle only
        # where it is visible at the nearer end of the step).
        ja, jb = i_now, min(i_now + 1, part.shape[1] - 1)
        alive = np.flatnonzero(w > 0)
        if alive.size:
            vxy = np.stack([np.array([pos[v.name] for v, _ in veh]),
                            np.array([plans[v.name] for v, _ in veh])], axis=1)  # (V, 2, 2)
            # (the step's two columns first, then the particles: no copy of whole paths)
            first, _ = first_contacts(vxy, part[:, [ja, jb]][alive], radii,
                                      target_visible=visible[:, [ja, jb]][alive],
                                      visibility_applies=is_uav)
            hit = alive[(first >= 0).any(axis=1)]
            w[hit] = 0.0
            swept[hit[swept[hit] > tb]] = tb
        for name, new in plans.items():
            pos[name] = new
            paths[name].append((tb, *new))
    trajectories = {}
    for name, pth in paths.items():
        arr = np.asarray(pth, float)
        tr = Trajectory.concatenate([Trajectory(arr[:, 0], arr[:, 1:])])
        trajectories[name] = fit_window(tr, t0, t_end)
    info = {'belief_mass_left': float(w.mean()), 'belief_mass_start': mass0,
            'belief_kept': kept is not None, 'grid_cells': (ny, nx)}
    return TeamPlan('am2', t0, t_end, trajectories, {}, {}, True, 'ok', info,
                    state=Am2Belief(ext, part, visible, swept, origin))
