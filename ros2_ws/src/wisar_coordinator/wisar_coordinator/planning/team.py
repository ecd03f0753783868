"""Team plans: every vehicle's trajectory from ``t_start_s`` to ``t_end_s`` by one method.

:func:`plan_team` dispatches on the method name (:data:`wisar_coordinator.planning.METHODS`).
The proposed method (paper Section 4) is :func:`plan_proposed`:

1. UGVs (Section 4.1.2): the scenario's fixed curves (and counts, else eq. 16), or the curves
   chosen by eq. 15 (:func:`.ugv.select_curves`); UGVs go to curve slots by the least total
   time to get there, and ride their curves (:func:`.ugv.plan_ugv_curves`).
2. UAVs (Section 4.1.1): the scenario's fixed ranges, assigned by the bottleneck assignment
   of the times to reach each range's first curve (Section 4.3), or the partition optimised
   on samples of the model (:func:`.partition.optimise_partition`), counting the samples the
   UGVs already detect; each UAV sweeps its range skipping the UGV curves
   (:func:`.uav_range.plan_uav_ranges`).

Called with ``positions`` and/or a subset of ``vehicles`` it re-plans from wherever the
vehicles are (Section 4.3): the same steps, whose assignments then account for the time each
vehicle needs to reach its new range or curve.  Everything random (the samples the plans are
scored on) comes from ``rng``; by default from the scenario's seed, so plans are
deterministic.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from wisar_msgs_py.types import Trajectory

from .partition import PartitionOptions


@dataclass
class TeamPlanOptions:
    """Options shared by the team planners.

    ``samples``/``eval_dt_s``: model samples the plans are scored on and their time step;
    ``uav_dtheta_rad``: angular step of the UAV sweeps; ``ugv_step_s``: time step of the UGV
    rides; ``selection_step_s``: UGV step while comparing curve counts (eq. 15);
    ``selection_weights``: ``(w_T, w_S)`` of eq. 15; ``max_curves``: largest curve count
    tried; ``skip_halfwidth_m``: radial half-width of the band a UAV skips around a UGV curve
    (default: UAV radius + UGV radius); ``partition``: options of the multi-UAV partition.
    """

    samples: int = 600
    eval_dt_s: float = 5.0
    uav_dtheta_rad: float = 2.0 * math.pi / 90
    ugv_step_s: float = 20.0
    selection_step_s: float = 20.0
    selection_weights: tuple = (0.5, 0.5)
    max_curves: int | None = None
    skip_halfwidth_m: float | None = None
    partition: PartitionOptions = field(default_factory=PartitionOptions)


@dataclass
class TeamPlan:
    """A team plan.  ``trajectories``: vehicle name -> :class:`Trajectory` from
    ``t_start_s`` to ``t_end_s``; ``uav_ranges_pct``: UAV name -> ``(start, end)``;
    ``ugv_curves_pct``: UGV name -> curve percentile (both empty for the baselines);
    ``info``: method-specific figures (timings, metrics, per-vehicle messages, plain data);
    ``state``: what a re-plan of the method carries on from this plan (given it as
    ``previous``; AM-2: its particle belief; ``proposed`` and ``proposed_plus``: their model
    samples, :class:`.evaluate.ModelSamples`), None for AM-1."""

    method: str
    t_start_s: float
    t_end_s: float
    trajectories: dict
    uav_ranges_pct: dict = field(default_factory=dict)
    ugv_curves_pct: dict = field(default_factory=dict)
    success: bool = True
    message: str = 'ok'
    info: dict = field(default_factory=dict)
    state: object = None


# ---------------------------------------------------------------------------------------------
# Shared helpers

def plan_stream(scenario, method: str) -> np.random.Generator:
    """The planners' default random stream for ``method`` (the one
    :meth:`MissionContext.plan_rng` gives)."""
    from wisar_coordinator.context import PLAN_STREAM
    from wisar_msgs_py.scenario import METHODS as NAMES

    idx = NAMES.index(method) if method in NAMES else len(NAMES)
    return np.random.default_rng(np.random.SeedSequence(int(scenario.seed),
                                                        spawn_key=(PLAN_STREAM, idx)))


@dataclass
class Setup:
    """What every method starts from: the window, the chosen vehicles and their positions."""

    t0: float
    t_end: float
    uavs: list
    ugvs: list
    positions: dict
    rng: np.random.Generator
    options: TeamPlanOptions
    replan: bool


def setup(scenario, curves, *, method, t_start_s, positions, vehicles, rng, options) -> Setup:
    t0 = float(scenario.start_s if t_start_s is None else t_start_s)
    t_end = float(scenario.end_s)
    if not t_end > t0:
        raise ValueError(f't_start_s: must be before time.end_s ({t_end:g}), got {t0:g}')
    team = list(scenario.team.uavs) + list(scenario.team.ugvs)
    names = {v.name for v in team}
    if vehicles is not None:
        unknown = [v for v in vehicles if v not in names]
        if unknown:
            raise ValueError(f'vehicles: unknown vehicle {unknown[0]!r} (team: '
                             f'{", ".join(sorted(names))})')
        chosen = set(vehicles)
    else:
        chosen = names
    pos = {}
    for v in team:
        if v.name not in chosen:
            continue
        p = (positions or {}).get(v.name, v.start)
        p = (float(p[0]), float(p[1]))
        if not all(math.isfinite(c) for c in p):
            raise ValueError(f'positions.{v.name}: must be finite, got {p}')
        pos[v.name] = p
    replan = any(math.hypot(pos[v.name][0] - v.start[0], pos[v.name][1] - v.start[1]) > 1e-6
                 for v in team if v.name in chosen) or t0 != float(scenario.start_s) \
        or len(chosen) != len(team)
    return Setup(t0, t_end, [v for v in scenario.team.uavs if v.name in chosen],
                 [v for v in scenario.team.ugvs if v.name in chosen], pos,
                 rng if rng is not None else plan_stream(scenario, method),
                 options or TeamPlanOptions(), replan)


def fit_window(traj: Trajectory, t0: float, t_end: float) -> Trajectory:
    """The trajectory cut or held so that it spans exactly ``t0 .. t_end``."""
    ts, xy = traj.t, traj.xy
    keep = (ts > t0 + 1e-9) & (ts < t_end - 1e-9)
    t_new = np.concatenate([[t0], ts[keep], [t_end]])
    xy_new = np.concatenate([traj.position_at(t0)[None], xy[keep], traj.position_at(t_end)[None]])
    return Trajectory(t_new, xy_new)


def eval_set(scenario, curves, terrain, s: Setup, history_from_s=None):
    """The planners' model samples of the setup's window (:func:`.evaluate.make_eval_set`;
    with ``history_from_s`` also their positions from then to the window's start)."""
    from .evaluate import make_eval_set

    start = None
    if (scenario.target.start is not None and float(curves.times_s[0]) == 0.0
            and np.allclose(curves.lkp, scenario.lkp)):
        start = scenario.target.start
    return make_eval_set(scenario.target.model, terrain, curves, s.t0, s.t_end,
                         s.options.samples, s.options.eval_dt_s, s.rng, start_xy=start,
                         history_from_s=history_from_s)


# ---------------------------------------------------------------------------------------------
# The proposed method

def plan_proposed(scenario, curves, terrain, *, t_start_s=None, positions=None, vehicles=None,
                  rng=None, options=None, previous=None) -> TeamPlan:
    """The paper's method (see the module docstring).  Its model samples (eq. 15's curve
    count and the partition are scored on them) are the one thing it takes from
    ``previous``, the plan a re-plan replaces: on the same curves (a lost or rejoined
    vehicle) it carries them on (:func:`.evaluate.carried_samples`) instead of walking new
    ones over the terrain."""
    from .evaluate import ModelSamples, carried_samples
    from .partition import optimise_partition
    from .assignment import bottleneck_assignment
    from .ugv import (ApproachGrids, UgvCurveOptions, UgvSpec, assign_slots, counts_for,
                      plan_ugv_curves, select_curves)
    from .uav_range import UavRangeOptions, plan_uav_ranges, sweep_start, transit

    s = setup(scenario, curves, method='proposed', t_start_s=t_start_s, positions=positions,
              vehicles=vehicles, rng=rng, options=options)
    o = s.options
    team = scenario.team
    info: dict = {'timings_s': {}, 'messages': {}}
    clock = time.perf_counter()
    vt_max = float(scenario.target.model.speed_max_mps)
    grids = None if (terrain is None or terrain.is_flat) else ApproachGrids(terrain)
    ugvs = [UgvSpec(v.name, v.speed_mps, v.radius_m, s.positions[v.name]) for v in s.ugvs]
    fixed_curves = team.ugv_curves_pct is not None and len(ugvs) > 0
    fixed_ranges = (team.uav_ranges_pct is not None
                    and len(team.uav_ranges_pct) == len(s.uavs) and len(s.uavs) > 0)
    if team.uav_ranges_pct is not None and not fixed_ranges and s.uavs:
        info['messages']['uav_ranges_pct'] = (f'{len(s.uavs)} UAVs for '
                                              f'{len(team.uav_ranges_pct)} fixed ranges: '
                                              f'the split is planned')
    need_eval = (not fixed_curves and ugvs) or (not fixed_ranges and len(s.uavs) > 1)
    ev = None
    if need_eval:
        ev = carried_samples(previous, curves, s.t0, s.t_end, terrain, o)
        info['samples'] = 'fresh' if ev is None else 'carried'
        if ev is None:
            ev = eval_set(scenario, curves, terrain, s)
    info['timings_s']['samples'] = time.perf_counter() - clock

    # ---- UGVs
    t1 = time.perf_counter()
    ugv_plans = {}
    ugv_curve = {}
    if ugvs:
        if fixed_curves:
            pcts = tuple(float(p) for p in team.ugv_curves_pct)
            if team.ugv_per_curve is not None and sum(team.ugv_per_curve) == len(ugvs):
                counts = tuple(int(c) for c in team.ugv_per_curve)
            else:
                pcts, counts = counts_for(curves, len(ugvs), pcts, 0.5 * (s.t0 + s.t_end))
            slots, _ = assign_slots(curves, terrain, ugvs, s.t0, pcts, counts, grids=grids)
        else:
            sel = select_curves(curves, terrain, ugvs, s.t0, s.t_end, ev,
                                weights=o.selection_weights, max_curves=o.max_curves,
                                step_s=o.selection_step_s, grids=grids)
            pcts, counts, slots = sel.curves_pct, sel.per_curve, sel.slots
            info['curve_selection'] = sel.metrics
        if not fixed_curves and o.selection_step_s == o.ugv_step_s:
            results = [sel.plans[u.name] for u in ugvs]  # the chosen candidate's rides
        else:
            probs = [(u.start, s.t0, UgvCurveOptions(
                speed_mps=u.speed_mps, radius_m=u.radius_m, curve_pct=slots[u.name][0],
                t_end_s=s.t_end, join_bearing_rad=slots[u.name][1], step_s=o.ugv_step_s))
                for u in ugvs]
            results = plan_ugv_curves(curves, terrain, probs, grids=grids)
        for u, r in zip(ugvs, results):
            ugv_plans[u.name] = r
            ugv_curve[u.name] = float(slots[u.name][0])
            if not r.success:
                info['messages'][u.name] = r.message
        info['ugv_curves'] = {'curves_pct': list(pcts), 'per_curve': list(counts)}
    info['timings_s']['ugvs'] = time.perf_counter() - t1

    # ---- UAVs
    t2 = time.perf_counter()
    uav_ranges = {}
    c_guess: dict = {}
    skip = sorted(set(ugv_curve.values()))
    ugv_r = max([u.radius_m for u in ugvs], default=0.0)
    if s.uavs:
        t_uav = sweep_start(curves, s.t0, s.t_end, max(v.radius_m for v in s.uavs))
        if fixed_ranges:
            ranges = [tuple(map(float, r)) for r in team.uav_ranges_pct]
            cost = np.empty((len(s.uavs), len(ranges)))
            for i, v in enumerate(s.uavs):
                for j, (a, _) in enumerate(ranges):
                    dt, _, _ = transit(curves, s.positions[v.name], t_uav, a, v.speed_mps)
                    cost[i, j] = dt
            asg = bottleneck_assignment(cost)
            for i, j in asg.mapping().items():
                uav_ranges[s.uavs[i].name] = ranges[j]
            info['uav_assignment_bottleneck_s'] = asg.bottleneck
        else:
            base = None
            c_guess = {}
            if ugv_plans and ev is not None:
                names = list(ugv_plans)
                k = ev.detections([ugv_plans[n].trajectory for n in names],
                                  [ugvs[i].radius_m for i in range(len(names))],
                                  np.zeros(len(names), bool))
                base = (k >= 0).any(axis=1)
            part = optimise_partition(
                curves, [(v.name, v.speed_mps, v.radius_m, s.positions[v.name]) for v in s.uavs],
                t_uav, s.t_end, ev, already_detected=base, skip_curves_pct=skip,
                skip_halfwidth_m=(o.skip_halfwidth_m if o.skip_halfwidth_m is not None
                                  else max(v.radius_m for v in s.uavs) + ugv_r),
                target_speed_max_mps=vt_max, options=o.partition) if len(s.uavs) > 1 else None
            if part is None:
                uav_ranges[s.uavs[0].name] = (0.0, 100.0)
            elif part.success:
                uav_ranges.update(part.ranges)
                c_guess.update({k: v for k, v in part.C.items() if v})
                info['partition'] = {'pod': part.pod, 'pod_ugvs_only': part.pod_without_uavs,
                                     'evaluated': part.evaluated, 'best': part.best}
            else:
                info['messages']['partition'] = part.message
                n = len(s.uavs)
                for i, v in enumerate(s.uavs):
                    uav_ranges[v.name] = (100.0 * i / n, 100.0 * (i + 1) / n)
        problems = []
        for v in s.uavs:
            a, b = uav_ranges[v.name]
            half = o.skip_halfwidth_m if o.skip_halfwidth_m is not None else v.radius_m + ugv_r
            problems.append((s.positions[v.name], t_uav, UavRangeOptions(
                speed_mps=v.speed_mps, radius_m=v.radius_m, t_end_s=s.t_end, p_start_pct=a,
                p_end_pct=b, skip_curves_pct=tuple(skip), skip_halfwidth_m=half,
                target_speed_max_mps=vt_max, dtheta_rad=o.uav_dtheta_rad,
                c_guess=c_guess.get(v.name))))
        uav_results = plan_uav_ranges(curves, problems)
        info['uav_C'] = {}
        for v, r in zip(s.uavs, uav_results):
            info['uav_C'][v.name] = r.C
            if not r.success or r.message != 'ok':
                info['messages'][v.name] = r.message
        uav_plans = dict(zip([v.name for v in s.uavs], uav_results))
    else:
        uav_plans = {}
    info['timings_s']['uavs'] = time.perf_counter() - t2
    info['timings_s']['total'] = time.perf_counter() - clock

    trajectories = {}
    ok = True
    for v in s.uavs:
        trajectories[v.name] = fit_window(uav_plans[v.name].trajectory, s.t0, s.t_end)
        ok &= bool(uav_plans[v.name].success)
    for u in ugvs:
        trajectories[u.name] = fit_window(ugv_plans[u.name].trajectory, s.t0, s.t_end)
        ok &= bool(ugv_plans[u.name].success)
    failed = [n for n in trajectories
              if not (uav_plans.get(n) or ugv_plans.get(n)).success]
    msg = 'ok' if ok else f'plans failed for {", ".join(failed)}: ' + '; '.join(
        info['messages'].get(n, '') for n in failed)
    return TeamPlan('proposed', s.t0, s.t_end, trajectories, uav_ranges, ugv_curve, ok, msg,
                    info, None if ev is None else ModelSamples.of(curves, o, ev))


def plan_team(scenario, curves, terrain, *, method=None, t_start_s=None, positions=None,
              vehicles=None, rng=None, options=None, previous=None) -> TeamPlan:
    """Plan (or re-plan) the team of ``scenario`` with ``method`` (default the scenario's).

    ``curves``: the :class:`IsoCurves` in force; ``terrain``: the scenario's terrain (or None
    for flat open ground); ``t_start_s``: plan start (default ``scenario.start_s``);
    ``positions``: vehicle name -> ``(x, y)`` at ``t_start_s`` (default their starts);
    ``vehicles``: names of the vehicles to plan (default all); ``rng``: the planners'
    random stream (default: from the scenario's seed); ``options``: a
    :class:`TeamPlanOptions`; ``previous``: the plan a re-plan replaces, whose
    :attr:`TeamPlan.state` the method may carry on (AM-2 keeps its belief, ``proposed`` and
    ``proposed_plus`` their model samples)."""
    from . import METHODS

    method = scenario.method if method is None else method
    if method not in METHODS:
        raise ValueError(f'method: must be one of {", ".join(METHODS)}, got {method!r}')
    return METHODS[method](scenario, curves, terrain, t_start_s=t_start_s, positions=positions,
                           vehicles=vehicles, rng=rng, options=options, previous=previous)
