"""The coordinator's decisions (paper Sections 4.2 and 4.3).

:class:`Coordinator` is the same object in the headless engine and in the coordinator node.
It reads the vehicles' :class:`~wisar_msgs_py.mission.Report` of step ``k`` and issues the
:class:`~wisar_msgs_py.mission.Command` of step ``k`` (acted on from ``k + 1``) and the
search :class:`~wisar_msgs_py.types.Event` log.  Its state is built from those records only.

Decisions, in the order they are taken within a step:

1. **Identifications** (UGV reports).  A sought identification ends the search (``found``):
   ``uav_then_ugv`` when the target was one a UAV had detected (it lies within the gate of
   an active track, whichever UGV identified it), ``ugv_only`` otherwise.
   A false identification by an interceptor that has reached its target is a false
   positive: the target is remembered as rejected and the UAV and the UGV both ``resume``.
   A false identification by any other UGV is remembered as rejected too.  An interceptor
   that reaches a *virtual* target's estimate and identifies nothing aborts the
   interception (Example 3).
2. **Tracks** (UAV reports).  A tracking UAV's report refreshes its track's estimate;
   ``track_lost``/``redetected`` are logged; ``give_up`` aborts the interception.
3. **New detections** (searching UAVs).  A sighting is ignored when it lies within the gate
   of a rejected target (the gate grows at the target's top speed since it was last seen;
   every match refreshes it; it is forgotten after ``reject_memory_s``) or of an active
   track.  Otherwise it is a new target: the UAV is told to ``track`` it.
4. **Dispatch** (Section 4.2.1).  Each track without an interceptor gets the free UGV
   (searching or returning, alive) with the shortest *travel time*: the minimum-time
   interception of the target's estimate, moving at its estimated velocity, from the UGV's
   next position, at the UGV's speed scaled by the harmonic mean of its terrain speed factor
   along the straight line to the interception point (:meth:`Coordinator.travel_time_s`).
   Ties go to the lower-numbered UGV.  With no free UGV the track waits for one.
5. **Relay**: every interceptor gets the latest estimate each step (``intercept``).
6. **Clues** (Section 4.3): at the first step at or after a clue's time every vehicle not
   involved in an interception is re-planned by the team planner on the curves restarted
   at the clue; the vehicles that resume later re-plan their own share on the new curves
   (the ``epoch`` of their commands).
7. **End**: at ``t_end`` the search ends.  Every event log ends with exactly one
   ``search_end`` event, after ``found`` too; its ``reason`` is ``found`` or ``time_up``
   (:data:`END_REASONS`), so a monitor can wait for that one event.

Reports may be left out for vehicles that follow their plan with nothing to say (the
headless engine does this between events); ``position_source(name, k)`` then gives such a
vehicle's next position, which is its plan's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wisar_msgs_py.mission import Command, Sighting
from wisar_msgs_py.types import Event

def intercept_time(d_xy, v_t_xy, speed_mps: float) -> float:
    """Minimum time (s) for a pursuer of speed ``speed_mps`` to meet a target whose position
    relative to the pursuer is ``d_xy`` and whose constant velocity is ``v_t_xy``.

    Solves ``|d + v_t T| = s T`` for the smallest ``T >= 0``; ``inf`` when the target cannot
    be caught.  This is the interception time of parallel navigation for a constant-velocity
    target (paper eqs. 21-26); it lives here, below :mod:`wisar_agents.guidance` which
    re-exports it, because the coordinator needs it to pick the closest UGV."""
    dx, dy = d_xy
    vx, vy = v_t_xy
    s = float(speed_mps)
    dd = dx * dx + dy * dy
    if dd == 0.0:
        return 0.0
    dv = dx * vx + dy * vy
    vv = vx * vx + vy * vy
    a = s * s - vv  # T^2 (s^2 - |v|^2) - 2 (d.v) T - |d|^2 = 0
    eps = 1e-12 * max(s * s, 1e-300)
    if a > eps:
        root = math.sqrt(dv * dv + a * dd)
        # (dv + root) / a without cancellation when dv < 0.
        return (dv + root) / a if dv >= 0.0 else dd / (root - dv)
    if a < -eps:
        disc = dv * dv + a * dd
        if disc < 0.0 or dv >= 0.0:
            return math.inf
        return dd / (math.sqrt(disc) - dv)  # target faster but closing: the earlier root
    return dd / (-2.0 * dv) if dv < 0.0 else math.inf  # equal speeds


#: Outcome labels (``found['how']``).
HOW_UAV_THEN_UGV = 'uav_then_ugv'
HOW_UGV_ONLY = 'ugv_only'
#: Why a search ended (the ``reason`` of its ``search_end`` event, the last of every log).
END_FOUND = 'found'
END_TIME_UP = 'time_up'
END_REASONS = (END_FOUND, END_TIME_UP)


@dataclass
class CoordinatorOptions:
    """``reject_memory_s``: how long a rejected false target is remembered without being
    seen again; ``track_gate_extra_m``: a sighting within the UAV radius plus this (plus the
    target's top speed times the estimate's age) of an active track is that track's target
    (default: twice the target's top speed times one step)."""

    reject_memory_s: float = 300.0
    track_gate_extra_m: float | None = None

    def validate(self):
        if not self.reject_memory_s >= 0:
            raise ValueError(f'CoordinatorOptions.reject_memory_s: must not be negative, '
                             f'got {self.reject_memory_s!r}')


@dataclass
class Track:
    """A target detected by ``uav``: its latest estimate (``sighting`` at ``t_s``) and its
    interceptor ``ugv`` (None until dispatched)."""

    uav: str
    t_detect_s: float
    k_detect: int
    sighting: Sighting
    t_s: float
    ugv: str | None = None
    virtual: bool = False

    def predict(self, t_s: float) -> tuple[float, float]:
        dt = t_s - self.t_s
        p, v = self.sighting.position, self.sighting.velocity
        return (p[0] + v[0] * dt, p[1] + v[1] * dt)


@dataclass
class _Rejected:
    position: tuple[float, float]
    t_s: float


class Coordinator:
    """The central coordinator (see the module docstring).

    ``ctx``: the mission context; ``method``: the team's method (default the scenario's);
    ``plan``: the initial team plan (default ``ctx.team_plan(method)``); ``planner``: the
    team re-planner for clues and lost vehicles, called as ``planner(ctx, method, curves,
    t_start_s, positions, vehicles, previous=plan) -> plan`` with the latest team plan
    (:attr:`latest_plan`, whose state a method may carry on) (default:
    :func:`default_team_replanner`).
    """

    def __init__(self, ctx, *, method=None, plan=None, options=None, planner=None):
        self.ctx = ctx
        self.method = ctx.method if method is None else method
        self.plan = ctx.team_plan(self.method) if plan is None else plan
        #: The latest team plan: the initial one, then each re-plan's.
        self.latest_plan = self.plan
        self.options = CoordinatorOptions() if options is None else options
        self.options.validate()
        self.planner = default_team_replanner if planner is None else planner
        self.names = [v.name for v in ctx.vehicles]
        self.kind = {v.name: v.kind for v in ctx.vehicles}
        self.alive = {n: True for n in self.names}
        self.positions = {v.name: (float(v.start[0]), float(v.start[1])) for v in ctx.vehicles}
        self.tracks: dict[str, Track] = {}  # by UAV
        self.busy: dict[str, str] = {}  # UGV -> UAV of the track it intercepts
        self.rejected: list[_Rejected] = []
        self.epoch = 0
        self.done = False
        self.found: dict | None = None
        self.detections = 0
        self.position_source = None
        self._reported: dict = {}
        self._clue_k = [ctx.step_of(math.ceil((c.t_s - ctx.t_start_s) / ctx.dt_s - 1e-9)
                                    * ctx.dt_s + ctx.t_start_s) for c in ctx.scenario.clues]
        self._uav_r = max((v.radius_m for v in ctx.vehicles if v.kind == 'uav'), default=0.0)
        self._vmax = ctx.target_speed_max_mps
        extra = self.options.track_gate_extra_m
        self._track_extra = 2.0 * self._vmax * ctx.dt_s if extra is None else float(extra)
        self._specs = {v.name: v for v in ctx.vehicles}
        self._assign = plan_assignments(self.plan)

    # ------------------------------------------------------------------ helpers
    @property
    def clue_steps(self) -> list[int]:
        """The steps at which the scenario's clues are acted on."""
        return list(self._clue_k)

    def _pos(self, name, k):
        r = self._reported.get(name)
        if r is not None:
            return r
        if self.position_source is not None:
            p = self.position_source(name, k)
            if p is not None:
                return p
        return self.positions[name]

    def travel_time_s(self, ugv: str, start_xy, target_xy, target_vel) -> float:
        """Time for ``ugv`` to intercept a target at ``target_xy`` moving at ``target_vel``
        from ``start_xy``: the minimum-time interception of a constant-velocity target
        (:func:`intercept_time`) at the UGV's speed, times the mean of the inverse terrain
        speed factor along the straight line to the interception point (a harmonic mean of
        the speed; obstacle cells count at the slowest factor)."""
        speed = float(self._specs[ugv].speed_mps)
        d = (target_xy[0] - start_xy[0], target_xy[1] - start_xy[1])
        T = intercept_time(d, target_vel, speed)
        tr = self.ctx.terrain
        if tr is None or tr.is_flat or not math.isfinite(T):
            return T
        gx = target_xy[0] + target_vel[0] * T
        gy = target_xy[1] + target_vel[1] * T
        L = math.hypot(gx - start_xy[0], gy - start_xy[1])
        if L == 0.0:
            return T
        from wisar_msgs_py.terrain import UGV_MIN_FACTOR
        n = max(2, int(math.ceil(L / tr.resolution_m)) + 1)
        s = np.linspace(0.0, 1.0, n)
        pts = np.stack([start_xy[0] + s * (gx - start_xy[0]),
                        start_xy[1] + s * (gy - start_xy[1])], axis=-1)
        f = np.maximum(tr.ugv_speed_factor(pts, math.atan2(gy - start_xy[1], gx - start_xy[0])),
                       UGV_MIN_FACTOR)
        return float(T * np.mean(1.0 / f))

    def _rejected_match(self, xy, t) -> bool:
        keep = []
        hit = False
        mem = self.options.reject_memory_s
        for r in self.rejected:
            age = t - r.t_s
            if age > mem:
                continue
            if not hit and math.hypot(xy[0] - r.position[0], xy[1] - r.position[1]) <= (
                    self._uav_r + self._vmax * age):
                r.position = (float(xy[0]), float(xy[1]))
                r.t_s = t
                hit = True
            keep.append(r)
        self.rejected = keep
        return hit

    def _track_match(self, xy, t):
        for tr in self.tracks.values():
            p = tr.predict(t)
            gate = self._uav_r + self._track_extra + self._vmax * max(t - tr.t_s, 0.0)
            if math.hypot(xy[0] - p[0], xy[1] - p[1]) <= gate:
                return tr
        return None

    # ------------------------------------------------------------------ API
    def initial_commands(self) -> list[Command]:
        """The ``plan`` command of every vehicle, acted on at step 0."""
        out = []
        for name in self.names:
            traj = self._assign['trajectories'][name]
            out.append(Command(name, 0, 'plan', plan=traj,
                               range_pct=self._assign['ranges'].get(name),
                               curve_pct=self._assign['curves'].get(name), epoch=0,
                               skip_pct=self._assign['skip'] if self.kind[name] == 'uav'
                               else ()))
        return out

    def step(self, k: int, t: float, reports) -> tuple[list[Command], list[Event]]:
        """Decide step ``k`` (time ``t``) from the vehicles' reports of that step."""
        if self.done:
            return [], []
        k = int(k)
        t = float(t)
        cmds: list[Command] = []
        ev: list[Event] = []
        self._reported = rep = {}
        ugv_reps, uav_reps = [], []
        alive, kind, positions = self.alive, self.kind, self.positions
        for r in reports:
            name = r.vehicle
            if not alive.get(name, False):
                continue
            rep[name] = positions[name] = r.next_position
            (uav_reps if kind[name] == 'uav' else ugv_reps).append(r)

        # 1. identifications
        for r in ugv_reps:
            idn = r.identification
            ugv = r.vehicle
            tr = self.tracks.get(self.busy[ugv]) if ugv in self.busy else None
            if idn is None:
                if tr is not None and r.reached and tr.virtual:
                    self._abort(tr, 'nothing_at_estimate', k, t, cmds, ev)
                continue
            if idn.sought:
                self._found(k, t, ugv, idn, self._track_match(idn.position, t), cmds, ev)
                return cmds, ev
            if tr is not None and r.reached:
                ev.append(Event('intercept', t, {'uav': tr.uav, 'ugv': ugv,
                                                 'position': idn.position, 'target': False}))
                ev.append(Event('identified', t, {'ugv': ugv, 'position': idn.position,
                                                  'target': False}))
                self.rejected.append(_Rejected(tuple(idn.position), t))
                self._end_track(tr, k, t, cmds, ev, reason='false_positive')
            elif not self._rejected_match(idn.position, t):
                self.rejected.append(_Rejected(tuple(idn.position), t))
                ev.append(Event('identified', t, {'ugv': ugv, 'position': idn.position,
                                                  'target': False}))

        # 2. tracks, 3. new detections
        for r in uav_reps:
            uav = r.vehicle
            tr = self.tracks.get(uav)
            if tr is not None:
                if r.sighting is not None:
                    tr.sighting = r.sighting
                    tr.t_s = t
                    tr.virtual = bool(r.virtual)
                if r.track_lost:
                    ev.append(Event('track_lost', t, {'uav': uav, 'ugv': tr.ugv,
                                                      'position': tr.sighting.position}))
                if r.redetected:
                    ev.append(Event('redetected', t, {'uav': uav, 'ugv': tr.ugv,
                                                      'position': tr.sighting.position}))
                if r.give_up:
                    self._abort(tr, r.give_up, k, t, cmds, ev)
                continue
            if not r.new_detection or r.mode != 'search':
                continue
            sights = r.sightings or ((r.sighting,) if r.sighting is not None else ())
            px, py = r.position
            for s in sorted(sights, key=lambda s: (s.position[0] - px) ** 2
                            + (s.position[1] - py) ** 2):
                if self._rejected_match(s.position, t) or self._track_match(s.position, t):
                    continue
                self.tracks[uav] = Track(uav, t, k, s, t)
                self.detections += 1
                ev.append(Event('detection', t, {'uav': uav, 'position': s.position}))
                cmds.append(Command(uav, k, 'track', uav=uav, sighting=s))
                break

        # 4. dispatch, 5. relay
        tracked = self.tracks
        for uav in (sorted(tracked, key=self.names.index) if len(tracked) > 1 else tracked):
            tr = tracked[uav]
            if tr.ugv is None:
                self._dispatch(tr, k, t, ev)
            if tr.ugv is not None:
                s = tr.sighting if tr.t_s == t else Sighting(tr.predict(t), tr.sighting.velocity)
                cmds.append(Command(tr.ugv, k, 'intercept', uav=uav, sighting=s))

        # 6. clues
        for i, kc in enumerate(self._clue_k):
            if kc == k and self.epoch < i + 1:
                c = self.ctx.scenario.clues[i]
                self.epoch = i + 1
                ev.append(Event('clue', t, {'position': c.position, 'age_s': c.age_s,
                                            'clue': i + 1}))
                self._replan_free(k, t, cmds, ev, reason='clue')

        # 7. end
        if k >= self.ctx.n_steps:
            self._finish(k, t, END_TIME_UP, cmds, ev)
        return cmds, ev

    def vehicle_lost(self, name: str, k: int, t: float, reason: str = 'heartbeat'
                     ) -> tuple[list[Command], list[Event]]:
        """A vehicle stopped answering: drop it, hand its interception on, re-plan the rest.
        ``reason``: ``heartbeat`` (silent) or ``stalled`` (beating, but its step does not
        come)."""
        return self.vehicles_lost([name], k, t, reason)

    def vehicles_lost(self, names, k: int, t: float, reason: str = 'heartbeat'
                      ) -> tuple[list[Command], list[Event]]:
        """:meth:`vehicle_lost` for several vehicles lost together (a process holding several
        dies): one ``agent_lost`` each, then one re-plan of the rest."""
        cmds: list[Command] = []
        ev: list[Event] = []
        names = [n for n in names if self.alive.get(n, False)]
        if self.done or not names:
            return cmds, ev
        for name in names:
            self.alive[name] = False
            ev.append(Event('agent_lost', t, {'vehicle': name, 'reason': reason}))
        for name in names:
            if name in self.tracks:
                self._abort(self.tracks[name], 'uav_lost', k, t, cmds, ev)
            if name in self.busy:
                tr = self.tracks.get(self.busy.pop(name))
                if tr is not None:
                    tr.ugv = None
        self._replan_free(k, t, cmds, ev, reason='agent_lost')
        return cmds, ev

    def vehicle_rejoined(self, name: str, k: int, t: float, position=None
                         ) -> tuple[list[Command], list[Event]]:
        """A vehicle declared lost answers again: it is back in the team, at ``position``
        (its last reported next position, default the last one this coordinator took), and
        the free vehicles, it among them, are re-planned from step ``k`` as after a loss
        (``agent_rejoined``, then ``replan`` with reason ``agent_rejoined``).  Whatever it
        was doing when it was lost was handed on then: it comes back free."""
        cmds: list[Command] = []
        ev: list[Event] = []
        if self.done or name not in self.alive or self.alive[name]:
            return cmds, ev
        self.alive[name] = True
        if position is not None:
            self.positions[name] = (float(position[0]), float(position[1]))
        ev.append(Event('agent_rejoined', t, {'vehicle': name}))
        self._replan_free(k, t, cmds, ev, reason='agent_rejoined')
        return cmds, ev

    # ------------------------------------------------------------------ actions
    def _found(self, k, t, ugv, idn, tr, cmds, ev):
        how = HOW_UAV_THEN_UGV if tr is not None else HOW_UGV_ONLY
        uav = tr.uav if tr is not None else None
        if tr is not None and tr.ugv == ugv:
            ev.append(Event('intercept', t, {'uav': uav, 'ugv': ugv, 'position': idn.position,
                                             'target': True}))
        ev.append(Event('identified', t, {'ugv': ugv, 'position': idn.position, 'target': True}))
        self.found = {'t': t, 'k': k, 'uav': uav, 'ugv': ugv,
                      'position': (float(idn.position[0]), float(idn.position[1])), 'how': how,
                      't_detect': tr.t_detect_s if tr is not None else None}
        ev.append(Event('found', t, {'uav': uav, 'ugv': ugv, 'position': idn.position,
                                     'how': how}))
        self._finish(k, t, END_FOUND, cmds, ev)

    def _finish(self, k, t, reason, cmds, ev):
        """The search is over: the one ``search_end`` event of the log (its last), and an
        ``end`` command to every live vehicle."""
        self.done = True
        ev.append(Event('search_end', t, {'reason': reason, 'found': reason == END_FOUND}))
        cmds.extend(Command(n, k, 'end') for n in self.names if self.alive[n])

    def _end_track(self, tr, k, t, cmds, ev, *, reason):
        self.tracks.pop(tr.uav, None)
        who = [tr.uav] + ([tr.ugv] if tr.ugv is not None else [])
        if tr.ugv is not None:
            self.busy.pop(tr.ugv, None)
        for n in who:
            if self.alive.get(n, False):
                cmds.append(Command(n, k, 'resume', epoch=self.epoch))
        ev.append(Event('replan', t, {'vehicles': who, 'reason': reason}))

    def _abort(self, tr, reason, k, t, cmds, ev):
        ev.append(Event('abort', t, {'uav': tr.uav, 'ugv': tr.ugv, 'reason': reason,
                                     'position': tr.predict(t)}))
        self._end_track(tr, k, t, cmds, ev, reason='abort')

    def _dispatch(self, tr, k, t, ev):
        p_next = tr.predict(t + self.ctx.dt_s)
        v = tr.sighting.velocity
        best, best_t, best_d = None, math.inf, math.inf
        for n in self.names:
            if self.kind[n] != 'ugv' or not self.alive[n] or n in self.busy:
                continue
            x = self._pos(n, k)
            tt = self.travel_time_s(n, x, p_next, v)
            d = math.hypot(p_next[0] - x[0], p_next[1] - x[1])
            if tt < best_t or (best is not None and tt == best_t == math.inf and d < best_d):
                best, best_t, best_d = n, tt, d
        if best is None:
            return
        tr.ugv = best
        self.busy[best] = tr.uav
        ev.append(Event('dispatch', t, {'uav': tr.uav, 'ugv': best, 'position': tr.predict(t),
                                        'eta_s': best_t if math.isfinite(best_t) else None}))

    def _replan_free(self, k, t, cmds, ev, *, reason):
        busy = set(self.tracks) | set(self.busy)
        free = [n for n in self.names if self.alive[n] and n not in busy]
        if not free:
            return
        t1 = t + self.ctx.dt_s
        curves = self.ctx.curves_at(self.epoch)
        positions = {n: tuple(self._pos(n, k)) for n in free}
        plan = self.planner(self.ctx, self.method, curves, t1, positions, free,
                            previous=self.latest_plan)
        self.latest_plan = plan
        a = plan_assignments(plan)
        for n in free:
            if n in a['trajectories']:
                cmds.append(Command(n, k, 'plan', plan=a['trajectories'][n],
                                    range_pct=a['ranges'].get(n), curve_pct=a['curves'].get(n),
                                    epoch=self.epoch,
                                    skip_pct=a['skip'] if self.kind[n] == 'uav' else ()))
        ev.append(Event('replan', t, {'vehicles': free, 'reason': reason}))


# ---------------------------------------------------------------------------- plans


def plan_assignments(plan) -> dict:
    """The per-vehicle parts of a team plan: ``trajectories`` (name -> Trajectory),
    ``ranges`` (UAV name -> (start_pct, end_pct)), ``curves`` (UGV name -> pct) and ``skip``
    (the UGV curves, increasing: what a UAV sweep crosses without effort)."""
    traj = dict(plan.trajectories)
    ranges = _by_name(getattr(plan, 'uav_ranges_pct', None), [n for n in traj if
                                                              n.startswith('uav')])
    curves = _by_name(getattr(plan, 'ugv_curves_pct', None), [n for n in traj if
                                                              n.startswith('ugv')])
    return {'trajectories': traj, 'ranges': {k: (tuple(v) if v is not None else None)
                                             for k, v in ranges.items()},
            'curves': {k: (float(v) if v is not None else None) for k, v in curves.items()},
            'skip': tuple(sorted({float(v) for v in curves.values() if v is not None}))}


def _by_name(value, names) -> dict:
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    value = list(value)
    if len(value) == len(names):
        return dict(zip(names, value))
    return {}


def default_team_replanner(ctx, method, curves, t_start_s, positions, vehicles, *,
                           previous=None):
    """Re-plan ``vehicles`` (names) from ``positions`` at ``t_start_s`` with the team
    planner of ``method`` on ``curves`` (Section 4.3); ``previous``: the team plan being
    replaced (a method may carry its state on: AM-2 keeps its belief).

    The plan is a deterministic function of these inputs (its random stream is
    ``ctx.plan_rng(method)``), so it is computed once per distinct input and kept in the
    context: the missions of a batch that reach a clue in the same state share it."""
    key = ('replan', method, id(curves), id(previous), float(t_start_s),
           tuple((n, float(positions[n][0]), float(positions[n][1])) for n in vehicles))
    hit = ctx._cache.get(key)
    if hit is not None and hit[0] is curves and hit[1] is previous:
        return hit[2]
    plan = ctx.planner()(ctx.scenario, curves, ctx.terrain, method=method, t_start_s=t_start_s,
                         positions=positions, vehicles=list(vehicles),
                         rng=ctx.plan_rng(method), previous=previous)
    replans = [k for k in ctx._cache if isinstance(k, tuple) and k and k[0] == 'replan']
    if len(replans) >= 16:
        del ctx._cache[replans[0]]
    ctx._cache[key] = (curves, previous, plan)
    return plan
