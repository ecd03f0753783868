"""Scoring plans against samples of the motion model (never against the true target).

An :class:`EvalSet` is ``N`` target paths drawn from the planners' motion model, sampled every
``dt_s`` over the planning window, with the UAV visibility of each sample.  The planners
score candidate plans by which of these samples the vehicles' planned trajectories would
detect (:func:`wisar_coordinator.coverage.first_contacts`, the same swept-disk test the
mission engine uses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wisar_coordinator.coverage import first_contacts, sample_trajectories, target_boxes


@dataclass
class EvalSet:
    """``times`` ``(S+1,)`` s; ``xy`` ``(N, S+1, 2)`` map-frame metres; ``visible`` bool
    ``(N, S+1)``, True where a UAV can see the sample."""

    times: np.ndarray
    xy: np.ndarray
    visible: np.ndarray
    _boxes: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def n(self) -> int:
        return self.xy.shape[0]

    def boxes(self) -> np.ndarray:
        """The samples' block bounding boxes (:func:`.coverage.target_boxes`), built on the
        first call: every plan scored on the set is checked against the same ones."""
        if self._boxes is None:
            self._boxes = target_boxes(self.xy)
        return self._boxes

    def detections(self, trajectories, radii_m, uav_mask) -> np.ndarray:
        """First contact step ``(N, V)`` (-1: never) of every sample with every trajectory;
        the visibility rule applies to the vehicles of ``uav_mask``."""
        if len(trajectories) == 0:
            return np.full((self.n, 0), -1, np.int64)
        vxy = sample_trajectories(trajectories, self.times)
        k, _ = first_contacts(vxy, self.xy, np.asarray(radii_m, float),
                              target_visible=self.visible,
                              visibility_applies=np.asarray(uav_mask, bool),
                              target_boxes=self.boxes())
        return k


def make_eval_set(model, terrain, curves, t_start_s: float, t_end_s: float, n: int,
                  dt_s: float, rng: np.random.Generator, start_xy=None,
                  history_from_s=None):
    """``n`` samples of ``model`` leaving the curves' origin (``curves.lkp`` at
    ``curves.times_s[0]``; or ``start_xy``) and walking over ``terrain``, sampled every
    ``dt_s`` from ``t_start_s`` to ``t_end_s``.  With ``history_from_s`` (before
    ``t_start_s``, not before the origin) returns ``(eval set, (times, xy))``: also the
    samples' positions every ``dt_s`` from then to ``t_start_s`` (both included)."""
    from wisar_coordinator.motion import simulate_paths

    t0 = float(curves.times_s[0])
    steps = max(1, int(np.ceil((t_end_s - t_start_s) / dt_s - 1e-9)))
    times = np.linspace(t_start_s, t_end_s, steps + 1)
    hist = np.zeros(0)
    if history_from_s is not None:
        hist = np.arange(max(float(history_from_s), t0), t_start_s - 1e-9, dt_s)
    start = tuple(curves.lkp) if start_xy is None else tuple(start_xy)
    xy = simulate_paths(model, terrain, int(n), np.concatenate([hist, times]) - t0, rng,
                        start_xy=start, lkp=tuple(curves.lkp))
    past, xy = xy[:, :hist.size + 1], xy[:, hist.size:]
    visible = (np.ones(xy.shape[:2], bool) if terrain is None
               else np.asarray(terrain.visible_from_air(xy), bool))
    ev = EvalSet(times, xy, visible)
    if history_from_s is None:
        return ev
    return ev, (np.append(hist, t_start_s), past)


def sweeps_from(curves, previous, t0: float):
    """The time from which the sweeps of ``previous`` (the plan a re-plan at ``t0``
    replaces) tell where a fresh model's walkers are not: the later of the curves' origin
    (after a clue, the clue's time) and the plan's start; None without a plan with
    trajectories, or when that time is not before ``t0``."""
    if previous is None or not getattr(previous, 'trajectories', None):
        return None
    t_from = max(float(curves.times_s[0]), float(getattr(previous, 't_start_s', t0)))
    return t_from if t_from < t0 else None


def swept_since(scenario, previous, times_s, particles, terrain) -> np.ndarray:
    """``(P,)`` the first time at which a vehicle of ``previous`` (a team plan) swept each of
    ``particles`` ``(P, T, 2)`` (model samples or AM-2's particles at the increasing
    ``times_s``, straight between them), ``inf`` where none did.  The plan scorer's contact
    tests (:class:`.plus.PlanScorer`): the UAVs' own segments, exactly, only where the
    particle is visible from the air; the UGVs at the particles' times.  Vehicles of the plan
    that are not in the scenario's team are left out."""
    from .plus import PlanScorer

    specs = {v.name: v for v in tuple(scenario.team.uavs) + tuple(scenario.team.ugvs)}
    names = [n for n in sorted(getattr(previous, 'trajectories', {}) or {}) if n in specs]
    out = np.full(particles.shape[0], np.inf)
    ts = np.asarray(times_s, float)
    if not names or ts.size < 2:
        return out
    vis = (np.ones(particles.shape[:2], bool) if terrain is None or not terrain.has_trees
           else np.asarray(terrain.visible_from_air(particles), bool))
    scorer = PlanScorer(EvalSet(ts, np.ascontiguousarray(particles, float), vis), ts[-1])
    vt = float(scenario.target.model.speed_max_mps)
    ugvs = []
    for n in names:
        v = specs[n]
        if v.kind == 'uav':
            out = np.minimum(out, scorer.uav_times(previous.trajectories[n],
                                                   float(v.radius_m), float(v.speed_mps), vt))
        else:
            ugvs.append(n)
    if ugvs:
        t_g = scorer.ugv_times([previous.trajectories[n] for n in ugvs],
                               [float(specs[n].radius_m) for n in ugvs])
        out = np.minimum(out, t_g.min(axis=1))
    return out


@dataclass
class ModelSamples:
    """What a plan scored on model samples hands on to its re-plans (:attr:`TeamPlan.state`
    of ``proposed`` and ``proposed_plus``): the samples (an :class:`EvalSet`) and where they
    come from: ``origin`` ``(x, y, t)`` of their curves, and how many there are and how often
    they are sampled."""

    origin: tuple
    samples: int
    dt_s: float
    ev: EvalSet

    @classmethod
    def of(cls, curves, options, ev: EvalSet) -> 'ModelSamples':
        """The samples ``ev`` drawn on ``curves`` with ``options`` (``samples``,
        ``eval_dt_s``)."""
        return cls(_origin(curves), int(options.samples), float(options.eval_dt_s), ev)


def _origin(curves) -> tuple:
    return (float(curves.lkp[0]), float(curves.lkp[1]), float(curves.times_s[0]))


def carried_history(previous, t0: float):
    """``(times, xy)``: the positions of the model samples of ``previous`` (its
    :class:`ModelSamples`) from its start to ``t0`` (interpolated there), in the order of
    :func:`carried_samples`; None when it has none covering ``t0``."""
    st = getattr(previous, 'state', None)
    if not isinstance(st, ModelSamples):
        return None
    ts = st.ev.times
    if ts.size < 2 or not ts[0] <= t0 <= ts[-1]:
        return None
    k = min(max(int(np.searchsorted(ts, t0, side='right')), 1), ts.size - 1)
    f = (t0 - ts[k - 1]) / (ts[k] - ts[k - 1])
    xy0 = (1.0 - f) * st.ev.xy[:, k - 1] + f * st.ev.xy[:, k]
    early = ts < t0 - 1e-9
    return (np.append(ts[early], t0),
            np.concatenate([st.ev.xy[:, early], xy0[:, None]], axis=1))


def carried_samples(previous, curves, t0: float, t_end: float, terrain, options):
    """The model samples of ``previous`` (the plan a re-plan at ``t0`` replaces) from ``t0``
    on, if the re-plan may take them: its :class:`ModelSamples`, on curves with the same
    origin (no clue since), as many samples on the same time step (``options.samples``,
    ``options.eval_dt_s``), covering ``t0`` and ending at ``t_end``.  Their positions at
    ``t0`` are interpolated between the two sample times around it (as the scorers
    interpolate them anyway).  Else None: the re-plan draws fresh samples.  Drawing them
    again would give the same distribution; taking them on saves the walk over the terrain,
    a fifth of a re-plan."""
    st = getattr(previous, 'state', None)
    if not isinstance(st, ModelSamples):
        return None
    ts = st.ev.times
    if (st.origin != _origin(curves) or st.samples != int(options.samples)
            or not math.isclose(st.dt_s, float(options.eval_dt_s), rel_tol=1e-12)
            or ts.size < 2 or not ts[0] <= t0 < ts[-1]
            or not math.isclose(float(ts[-1]), float(t_end), rel_tol=0.0, abs_tol=1e-6)):
        return None
    k = int(np.searchsorted(ts, t0, side='right'))  # ts[k - 1] <= t0 < ts[k]
    f = (t0 - ts[k - 1]) / (ts[k] - ts[k - 1])
    xy0 = (1.0 - f) * st.ev.xy[:, k - 1] + f * st.ev.xy[:, k]
    if f <= 1e-12:  # t0 is a sample time
        times, xy, vis = ts[k - 1:], st.ev.xy[:, k - 1:], st.ev.visible[:, k - 1:]
    else:
        vis0 = (np.ones(xy0.shape[0], bool) if terrain is None
                else np.asarray(terrain.visible_from_air(xy0), bool))
        times = np.concatenate([[t0], ts[k:]])
        xy = np.concatenate([xy0[:, None], st.ev.xy[:, k:]], axis=1)
        vis = np.concatenate([vis0[:, None], st.ev.visible[:, k:]], axis=1)
    return EvalSet(times, xy, vis)
