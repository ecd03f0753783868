"""The UGV behaviour: curve search, interception, identification, return (Sections 4.1.2,
4.2.1, 4.2.3).

:class:`UgvBehaviour` is the same object in the headless engine and in a UGV node.

Modes (``wisar_msgs_py.mission.UGV_MODES``):

``search``
    Follow the plan: the next position is exactly the plan's position at ``t_{k+1}``.  The
    UGV identifies every target in its disk and reports the identification (a sought one
    first).
``intercept``
    Head for the target tracked by a UAV by parallel navigation (eqs. 21-26,
    :mod:`wisar_agents.guidance`) at full speed, slowed by the terrain along its heading
    (:meth:`Terrain.ugv_speed_factor`), on the latest estimate the coordinator relays each
    step.  When it meets the target it was sent to (an identification near the estimate) or
    the estimate is inside its disk it reports ``reached``, with the identification of the
    target there or with none (a virtual target that was not there); a sought target met on
    the way is reported too, without ``reached``.
    When the straight step would enter an obstacle it turns, counter-clockwise first, to the
    nearest free heading.
``return``
    After ``resume``: back to its curve by the quickest way and on along it
    (:func:`resume_curve`, the UGV curve planner started from where it is); the mode turns
    back to ``search`` at the time the plan reaches the curve.  Methods without a curve
    planner re-join their original plan (:func:`~wisar_agents.uav.rejoin_plan`).
``idle``
    After ``end``: hold position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wisar_agents.guidance import navigation_step, parallel_navigation
from wisar_agents.tracking import TrackEstimate
from wisar_agents.uav import PlanFollower, rejoin_plan
from wisar_msgs_py.mission import Report


@dataclass
class UgvOptions:
    """Choices of :class:`UgvBehaviour`.

    ``turn_step_deg``: heading increments tried around an obstacle; ``match_extra_m``:
    how far beyond its disk an identification may lie from the estimate and still be the
    target it was sent to (the estimate is one step old)."""

    turn_step_deg: float = 15.0
    match_extra_m: float | None = None

    def validate(self):
        if not 0 < self.turn_step_deg <= 90:
            raise ValueError(f'UgvOptions.turn_step_deg: must lie in (0, 90], '
                             f'got {self.turn_step_deg!r}')


class UgvBehaviour(PlanFollower):
    """One UGV (see the module docstring).

    ``replanner``: called as ``replanner(ugv, k, t_s, xy) -> (Trajectory, t_on_curve_s)`` on
    ``resume`` (default :func:`default_ugv_replanner`)."""

    kind = 'ugv'

    def __init__(self, spec, ctx, *, method=None, replanner=None, options=None):
        super().__init__(spec, ctx, method)
        self.options = UgvOptions() if options is None else options
        self.options.validate()
        self.replanner = default_ugv_replanner if replanner is None else replanner
        self.curve_pct: float | None = None
        self.target: TrackEstimate | None = None
        self.target_uav: str | None = None
        self.t_on_curve_s = -math.inf
        self._speed = float(spec.speed_mps)
        self._radius = float(spec.radius_m)
        extra = self.options.match_extra_m
        self._match = self._radius + (4.0 * ctx.target_speed_max_mps * ctx.dt_s
                                      if extra is None else float(extra))
        tr = ctx.terrain
        self._flat = tr is None or tr.is_flat
        self._obstacles = tr is not None and tr.has_obstacles

    # ------------------------------------------------------------------ commands
    def _apply(self, c, k, t):
        kind = c.kind
        if kind == 'plan':
            if c.plan is not None:
                self.set_plan(c.plan)
            if c.curve_pct is not None:
                self.curve_pct = float(c.curve_pct)
            self.epoch = int(c.epoch)
            self.mode = 'search'
            self.target = None
            self.target_uav = None
        elif kind == 'intercept':
            if c.sighting is None or self.mode == 'idle':
                return
            s = c.sighting
            self.target = TrackEstimate(self.ctx.time_of(c.k), tuple(s.position),
                                        tuple(s.velocity))
            self.target_uav = c.uav
            self.mode = 'intercept'
        elif kind == 'resume':
            if self.mode == 'intercept':
                self.epoch = max(self.epoch, int(c.epoch))
                plan, t_on = self.replanner(self, k, t, self.position)
                self.set_plan(plan)
                self.t_on_curve_s = float(t_on)
                self.mode = 'return' if t_on > t else 'search'
                self.target = None
                self.target_uav = None
        elif kind == 'end':
            self.mode = 'idle'

    # ------------------------------------------------------------------ step
    def step(self, obs, commands=()) -> Report:
        """One control step: ``obs`` of step k, ``commands`` issued to this UGV at k-1."""
        k, t = obs.k, obs.t
        self._begin(k)
        for c in commands:
            self._apply(c, k, t)
        mode = self.mode
        if mode == 'return' and t >= self.t_on_curve_s:
            self.mode = mode = 'search'
        if mode in ('search', 'return'):
            nxt = self.plan_at(k + 1)
            if obs.identifications:
                pos = self.position
                best = min(obs.identifications, key=lambda i: (
                    not i.sought, (i.position[0] - pos[0]) ** 2 + (i.position[1] - pos[1]) ** 2))
                return self._report(k, t, nxt, identification=best)
            return self._report(k, t, nxt)
        if mode == 'intercept':
            return self._step_intercept(obs, k, t)
        return self._report(k, t, self.position)

    def _step_intercept(self, obs, k, t) -> Report:
        est = self.target
        p = est.predict(t)
        v = est.velocity
        pos = self.position
        ident = None
        reached = False
        ids = obs.identifications
        if ids:
            # The target it was sent to, if among them; otherwise a sought one met on the way.
            best = min(ids, key=lambda i: (i.position[0] - p[0]) ** 2
                       + (i.position[1] - p[1]) ** 2)
            if math.hypot(best.position[0] - p[0], best.position[1] - p[1]) <= self._match:
                ident = best
                reached = True
            else:
                ident = next((i for i in ids if i.sought), None)
        if not reached:
            reached = math.hypot(p[0] - pos[0], p[1] - pos[1]) <= self._radius
        nxt, ttg = self._guide(pos, p, v)
        return self._report(k, t, nxt, identification=ident, reached=reached,
                            info={'eta_s': ttg})

    # ------------------------------------------------------------------ guidance
    def _guide(self, pos, p, v):
        """Next position under parallel navigation at the terrain-adjusted speed."""
        dt = self.ctx.dt_s
        speed = self._speed
        if not self._flat:
            (ux, uy), _ = parallel_navigation(pos, p, v, speed)
            if ux or uy:
                f = float(self.ctx.terrain.ugv_speed_factor(np.asarray(pos, float),
                                                            math.atan2(uy, ux)))
                speed = speed * max(f, 1e-3)
        nxt, (ux, uy), ttg = navigation_step(pos, p, v, speed, dt)
        if self._obstacles and not self._free(pos, nxt):
            nxt = self._detour(pos, math.atan2(uy, ux), speed * dt)
        return nxt, ttg

    def _free(self, a, b) -> bool:
        """True when the straight move ``a -> b`` crosses no obstacle cell."""
        from wisar_coordinator.planning.gridpath import segment_free
        return segment_free(self.ctx.terrain, a, b)

    def _detour(self, pos, heading, step_m):
        """The free heading nearest ``heading`` (counter-clockwise first); stay put if
        every heading is blocked."""
        inc = math.radians(self.options.turn_step_deg)
        n = int(math.ceil(math.pi / inc))
        for i in range(1, n + 1):
            for sgn in (1.0, -1.0):
                h = heading + sgn * i * inc
                q = (pos[0] + step_m * math.cos(h), pos[1] + step_m * math.sin(h))
                if self._free(pos, q):
                    return q
        return pos


# ---------------------------------------------------------------------------- re-planning


def resume_curve(ugv: UgvBehaviour, k: int, t_s: float, xy):
    """Section 4.2.3: back to the UGV's curve as soon as possible and on along it, planned
    by the UGV curve planner from where the UGV is (re-joining its previous plan if the
    planner fails).  Returns ``(plan, t_on_curve_s)``."""
    from wisar_coordinator.planning.ugv import UgvCurveOptions, plan_ugv_curve

    ctx = ugv.ctx
    curves = ctx.curves_at(ugv.epoch)
    opts = UgvCurveOptions(speed_mps=float(ugv.spec.speed_mps), radius_m=float(ugv.spec.radius_m),
                           curve_pct=float(ugv.curve_pct), t_end_s=float(ctx.t_end_s))
    res = plan_ugv_curve(curves, ctx.terrain, (float(xy[0]), float(xy[1])), float(t_s), opts)
    if not res.success:
        plan = rejoin_plan(ugv.plan_xy, ctx.times, k, xy, float(ugv.spec.speed_mps))
        return plan, (float(plan.t[1]) if len(plan) > 1 else float(t_s))
    t_on = float(res.t_join_s) if math.isfinite(res.t_join_s) else float(t_s)
    return res.trajectory, t_on


def default_ugv_replanner(ugv: UgvBehaviour, k: int, t_s: float, xy):
    """The ``resume`` re-plan: :func:`resume_curve` for the methods whose UGVs ride curves
    (``proposed``, ``proposed_plus``: a UGV with an assigned curve),
    :func:`~wisar_agents.uav.rejoin_plan` otherwise."""
    if ugv.method in ('proposed', 'proposed_plus') and ugv.curve_pct is not None:
        return resume_curve(ugv, k, t_s, xy)
    plan = rejoin_plan(ugv.plan_xy, ugv.ctx.times, k, xy, float(ugv.spec.speed_mps))
    t_on = float(plan.t[1]) if len(plan) > 1 else float(t_s)
    return plan, t_on
