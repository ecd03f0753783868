"""The UAV behaviour: search, track, virtual target, resume (paper Sections 4.1.1, 4.2).

:class:`UavBehaviour` is the same object in the headless engine and in a UAV node.  Each
control step it takes the world's :class:`~wisar_msgs_py.mission.Observation` of the step
and the coordinator's commands of the previous step, and returns a
:class:`~wisar_msgs_py.mission.Report` with its next position (at ``t_{k+1}``).

Modes (``wisar_msgs_py.mission.UAV_MODES``):

``search``
    Follow the plan: the next position is exactly the plan's position at ``t_{k+1}``.  Every
    target in view is reported (``sightings``, the nearest as ``sighting``,
    ``new_detection``); the UAV stays on its plan until the coordinator answers with
    ``track``, so a detection the coordinator ignores (a rejected false target, a target
    another UAV already tracks) costs the search nothing.
``track``
    Keep the target in view: fly (at most at full speed) to the target's predicted position
    at the next step and hover over it.  The estimate is the latest sighting (position and
    the velocity measured over the sweep).  The track is lost when the predicted position is
    inside the sensor disk and nothing is seen there (the target walked under trees), or when
    the target has not come into view ``acquire_steps`` steps after the ``track`` command.
``virtual``
    The target is hidden: the UAV hovers over a :class:`~wisar_agents.tracking.
    VirtualTarget` extrapolated from the last estimate, with ``d_max`` and ``sigma_theta``
    estimated from the observed track (eqs. 27-28).  A sighting within the virtual target's
    gate re-detects it (``redetected``, back to ``track``).  The UAV gives the virtual target
    up (``give_up``) when the extrapolation has walked past the longest leg the model allows
    (``'leg_end'``) or when the virtual target has stood in the open, unseen, for
    ``emerge_grace_s`` (``'not_emerged'``: the target did not come out where expected).  The
    coordinator then aborts the interception.
``idle``
    After ``end``: hold position.

``resume`` re-plans the rest of the search from where the UAV is (Section 4.2.3): for the
proposed method a full re-plan of the remaining percentile range, from the curve it left to
the end of its range, ending there at ``t_end`` (:func:`resume_range`); methods without a
range planner re-join their original plan (:func:`rejoin_plan`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wisar_agents.tracking import TrackEstimator, VirtualTarget, estimate_motion
from wisar_msgs_py.mission import Report, Sighting
from wisar_msgs_py.types import Trajectory


@dataclass
class UavOptions:
    """Choices of :class:`UavBehaviour` (see the module docstring).

    ``acquire_steps``: steps allowed after a ``track`` command to bring the target into
    view; ``emerge_grace_s``: how long a virtual target may stand in the open unseen;
    ``min_lengths``/``min_headings``: observed legs/headings needed before the estimated
    ``d_max``/``sigma_theta`` replace the planner's prior values (our floor; the paper has
    none); ``d_max_estimator``: ``'mle'`` (eq. 27, the maximum leg) or ``'unbiased'``
    (``(n+1)/n`` times it), see :func:`wisar_agents.tracking.mle_d_max`."""

    acquire_steps: int = 5
    emerge_grace_s: float = 3.0
    min_lengths: int = 3
    min_headings: int = 3
    d_max_estimator: str = 'mle'

    def validate(self):
        from wisar_agents.tracking import D_MAX_ESTIMATORS
        if self.d_max_estimator not in D_MAX_ESTIMATORS:
            raise ValueError(f"UavOptions.d_max_estimator: must be one of "
                             f"{', '.join(D_MAX_ESTIMATORS)}, got {self.d_max_estimator!r}")
        if not (isinstance(self.acquire_steps, int) and self.acquire_steps >= 1):
            raise ValueError(f'UavOptions.acquire_steps: must be a whole number >= 1, '
                             f'got {self.acquire_steps!r}')
        if not self.emerge_grace_s >= 0:
            raise ValueError(f'UavOptions.emerge_grace_s: must not be negative, '
                             f'got {self.emerge_grace_s!r}')


def sample_plan(plan: Trajectory, ctx) -> np.ndarray:
    """A plan's positions at every step time, shape ``(n_steps + 1, 2)``
    (:meth:`MissionContext.sample`).  The engine and the behaviours use this one sampling,
    so a searching vehicle is exactly where the bulk detection check assumes it is."""
    return ctx.sample(plan)


def move_toward(xy, goal, step_m: float):
    """At most ``step_m`` metres from ``xy`` towards ``goal``."""
    dx = goal[0] - xy[0]
    dy = goal[1] - xy[1]
    d = math.hypot(dx, dy)
    if d <= step_m:
        return (goal[0], goal[1])
    f = step_m / d
    return (xy[0] + dx * f, xy[1] + dy * f)


class PlanFollower:
    """What the UAV and UGV behaviours share: a plan sampled at the step times and a
    position that, while the vehicle follows the plan, is the plan's."""

    kind = ''

    def __init__(self, spec, ctx, method):
        self.spec = spec
        self.ctx = ctx
        self.name = spec.name
        self.method = ctx.method if method is None else method
        self.mode = 'search'
        self.plan: Trajectory | None = None
        self.plan_xy: np.ndarray | None = None
        self.epoch = 0
        self._next = (float(spec.start[0]), float(spec.start[1]))
        self.position = self._next
        self._k = -1

    @property
    def on_plan(self) -> bool:
        """True while the next position is the plan's (``search``, and ``return`` for UGVs)."""
        return self.plan_xy is not None and self.mode in ('search', 'return')

    def set_plan(self, plan: Trajectory):
        self.plan = plan
        self.plan_xy = sample_plan(plan, self.ctx)

    def plan_at(self, k: int) -> tuple[float, float]:
        k = min(int(k), self.ctx.n_steps)
        p = self.plan_xy[k]
        return (float(p[0]), float(p[1]))

    def _begin(self, k: int) -> tuple[float, float]:
        """Position at step ``k``: the plan's while following it (steps may then have been
        skipped), otherwise where the last step left the vehicle."""
        if self.on_plan and self._k >= 0:
            self.position = self.plan_at(k)
        else:
            self.position = self._next
        self._k = int(k)
        return self.position

    def _report(self, k, t, nxt, **kw) -> Report:
        self._next = nxt
        return Report(self.name, k, t, self.position, nxt, self.mode, **kw)


class UavBehaviour(PlanFollower):
    """One UAV (see the module docstring).

    ``spec``: its :class:`~wisar_msgs_py.scenario.VehicleSpec`; ``ctx``: the mission
    context; ``method``: the team's method (default the scenario's); ``replanner``: called
    as ``replanner(uav, k, t_s, xy) -> Trajectory`` on ``resume`` (default
    :func:`default_uav_replanner`); ``options``: :class:`UavOptions`.
    """

    kind = 'uav'

    def __init__(self, spec, ctx, *, method=None, replanner=None, options=None):
        super().__init__(spec, ctx, method)
        self.options = UavOptions() if options is None else options
        self.options.validate()
        self.replanner = default_uav_replanner if replanner is None else replanner
        self.range_pct: tuple[float, float] | None = None
        self.skip_pct: tuple[float, ...] = ()
        self.track: TrackEstimator | None = None
        self.virtual: VirtualTarget | None = None
        self.left_at: tuple[int, tuple[float, float]] | None = None  # (k, xy) leaving plan
        self._acquire = 0
        self._open_s = 0.0
        self._step_m = float(spec.speed_mps) * ctx.dt_s
        self._radius = float(spec.radius_m)
        self._gate_v = 2.0 * ctx.target_speed_max_mps

    # ------------------------------------------------------------------ commands
    def _apply(self, c, k, t):
        kind = c.kind
        if kind == 'plan':
            if c.plan is not None:
                self.set_plan(c.plan)
            if c.range_pct is not None:
                self.range_pct = tuple(c.range_pct)
            self.skip_pct = tuple(c.skip_pct)
            self.epoch = int(c.epoch)
            self.mode = 'search'
            self.track = None
            self.virtual = None
        elif kind == 'track':
            if self.mode != 'search' or c.sighting is None:
                return
            self.track = TrackEstimator()
            self.track.update(self.ctx.time_of(c.k), c.sighting.position, c.sighting.velocity)
            self.left_at = (int(k), self.position)
            self.mode = 'track'
            self._acquire = 0
        elif kind == 'resume':
            if self.mode in ('track', 'virtual'):
                self.epoch = max(self.epoch, int(c.epoch))
                self.set_plan(self.replanner(self, k, t, self.position))
                self.mode = 'search'
                self.track = None
                self.virtual = None
        elif kind == 'end':
            self.mode = 'idle'

    # ------------------------------------------------------------------ step
    def step(self, obs, commands=()) -> Report:
        """One control step: ``obs`` of step k, ``commands`` issued to this UAV at k-1."""
        k, t = obs.k, obs.t
        self._begin(k)
        for c in commands:
            self._apply(c, k, t)
        mode = self.mode
        if mode == 'search':
            nxt = self.plan_at(k + 1)
            if obs.sightings:
                pos = self.position
                best = min(obs.sightings, key=lambda s: (s.position[0] - pos[0]) ** 2
                           + (s.position[1] - pos[1]) ** 2)
                return self._report(k, t, nxt, sighting=best, new_detection=True,
                                    sightings=obs.sightings)
            return self._report(k, t, nxt)
        if mode == 'track':
            return self._step_track(obs, k, t)
        if mode == 'virtual':
            return self._step_virtual(obs, k, t, lost_now=False)
        return self._report(k, t, self.position)

    def _step_track(self, obs, k, t) -> Report:
        tr = self.track
        pred = tr.predict(t)
        pos = self.position
        seen = None
        sightings = obs.sightings
        if sightings:
            best = sightings[0] if len(sightings) == 1 else min(
                sightings, key=lambda s: (s.position[0] - pred[0]) ** 2
                + (s.position[1] - pred[1]) ** 2)
            gate = self._radius + self._gate_v * (t - tr.estimate.t_s + self.ctx.dt_s)
            if math.hypot(best.position[0] - pred[0], best.position[1] - pred[1]) <= gate:
                seen = best
        if seen is not None:
            tr.update(t, seen.position, seen.velocity)
            self._acquire = self.options.acquire_steps  # in view: the next miss is a loss
        else:
            in_view = math.hypot(pred[0] - pos[0], pred[1] - pos[1]) <= self._radius
            self._acquire += 1
            if in_view or self._acquire > self.options.acquire_steps:
                return self._lose(obs, k, t)
        est = tr.estimate
        goal = est.predict(t + self.ctx.dt_s)
        nxt = move_toward(pos, goal, self._step_m)
        return self._report(k, t, nxt, sighting=Sighting(est.predict(t), est.velocity))

    def _lose(self, obs, k, t) -> Report:
        """The target is out of sight: start following a virtual target."""
        sc = self.ctx.scenario
        tt, xy = self.track.arrays()
        lkp = self.ctx.curves_at(self.epoch).lkp
        o = self.options
        motion = estimate_motion(tt, xy, lkp, sc.target.model.d_max_m,
                                 sc.target.model.sigma_theta_rad, min_lengths=o.min_lengths,
                                 min_headings=o.min_headings,
                                 d_max_estimator=o.d_max_estimator)
        self.virtual = VirtualTarget(self.track.estimate, motion)
        self.mode = 'virtual'
        self._open_s = 0.0
        return self._step_virtual(obs, k, t, lost_now=True)

    def _step_virtual(self, obs, k, t, *, lost_now: bool) -> Report:
        vt = self.virtual
        vp = vt.position(t)
        pos = self.position
        if obs.sightings and not lost_now:
            best = min(obs.sightings, key=lambda s: (s.position[0] - vp[0]) ** 2
                       + (s.position[1] - vp[1]) ** 2)
            if math.hypot(best.position[0] - vp[0], best.position[1] - vp[1]) <= vt.gate_m(
                    t, self._radius):
                self.track.update(t, best.position, best.velocity)
                self.virtual = None
                self.mode = 'track'
                self._acquire = self.options.acquire_steps
                est = self.track.estimate
                nxt = move_toward(pos, est.predict(t + self.ctx.dt_s), self._step_m)
                return self._report(k, t, nxt, sighting=Sighting(est.position, est.velocity),
                                    redetected=True)
        give_up = None
        if not lost_now:
            if vt.expired(t):
                give_up = 'leg_end'
            else:
                tr = self.ctx.terrain
                open_air = tr is None or not tr.has_trees or bool(tr.visible_from_air(
                    np.asarray(vp)))
                self._open_s = self._open_s + self.ctx.dt_s if open_air else 0.0
                if self._open_s >= self.options.emerge_grace_s:
                    give_up = 'not_emerged'
        nxt = move_toward(pos, vt.position(t + self.ctx.dt_s), self._step_m)
        return self._report(k, t, nxt, sighting=Sighting(vp, vt.origin.velocity), virtual=True,
                            track_lost=lost_now, give_up=give_up)


# ---------------------------------------------------------------------------- re-planning


def rejoin_plan(plan_xy: np.ndarray, times: np.ndarray, k: int, xy, speed_mps: float
                ) -> Trajectory:
    """Re-join a plan after a detour: fly straight to the first plan point (at a step time
    ``t_j > t_k``) reachable by then at ``speed_mps``, and follow the plan from there.

    ``plan_xy``: the plan at every step time ``times`` (shape ``(S+1, 2)``); ``xy``: the
    position at step ``k``.  When no plan point can be reached in time the vehicle flies to
    the plan's last point."""
    k = int(k)
    t0 = float(times[k])
    p = plan_xy[k + 1:]
    if p.shape[0] == 0:
        return Trajectory([t0, t0 + 1.0], [xy, xy])
    dist = np.hypot(p[:, 0] - xy[0], p[:, 1] - xy[1])
    ok = np.flatnonzero(dist <= speed_mps * (times[k + 1:] - t0) + 1e-9)
    if ok.size == 0:
        d = float(dist[-1])
        t1 = t0 + max(d / speed_mps, 1e-3)
        return Trajectory([t0, t1], [xy, tuple(p[-1])])
    j = int(ok[0])
    ts = np.concatenate([[t0], times[k + 1 + j:]])
    pts = np.concatenate([np.asarray(xy, float)[None], p[j:]])
    return Trajectory(ts, pts)


def resume_range(uav: UavBehaviour, k: int, t_s: float, xy) -> Trajectory:
    """Section 4.2.3: re-plan the UAV's remaining range in full, from the curve it left (the
    percentile of its plan position when it started tracking) to the end of its range, so
    that it still reaches the end of its range at ``t_end``.  If the range planner fails the
    UAV re-joins its previous plan (:func:`rejoin_plan`)."""
    from wisar_coordinator.planning.uav_range import UavRangeOptions, plan_uav_range

    ctx = uav.ctx
    curves = ctx.curves_at(uav.epoch)
    a, b = uav.range_pct
    if uav.left_at is not None:
        k_left, xy_left = uav.left_at
        p_left = float(curves.percentile_of(np.asarray(xy_left, float), ctx.time_of(k_left)))
    else:
        p_left = float(curves.percentile_of(np.asarray(xy, float), t_s))
    p_left = min(max(p_left, a), b)
    p0 = min(p_left, b - min(0.5, 0.5 * (b - a)))
    # The same sweep options as the team planner's: UGV curves skipped over a band of the UAV
    # radius plus the UGV radius.
    ugv_r = max((v.radius_m for v in ctx.vehicles if v.kind == 'ugv'), default=0.0)
    opts = UavRangeOptions(speed_mps=float(uav.spec.speed_mps), radius_m=float(uav.spec.radius_m),
                           t_end_s=float(ctx.t_end_s), p_start_pct=p0, p_end_pct=float(b),
                           skip_curves_pct=tuple(uav.skip_pct),
                           skip_halfwidth_m=float(uav.spec.radius_m) + float(ugv_r),
                           target_speed_max_mps=ctx.target_speed_max_mps)
    res = plan_uav_range(curves, (float(xy[0]), float(xy[1])), float(t_s), opts)
    if not res.success:  # e.g. the rest of the range cannot be reached by t_end
        return rejoin_plan(uav.plan_xy, ctx.times, k, xy, float(uav.spec.speed_mps))
    return res.trajectory


def default_uav_replanner(uav: UavBehaviour, k: int, t_s: float, xy) -> Trajectory:
    """The ``resume`` re-plan: :func:`resume_range` for the proposed method (a UAV that has
    a percentile range), :func:`rejoin_plan` otherwise."""
    if uav.method == 'proposed' and uav.range_pct is not None:
        return resume_range(uav, k, t_s, xy)
    return rejoin_plan(uav.plan_xy, uav.ctx.times, k, xy, float(uav.spec.speed_mps))
