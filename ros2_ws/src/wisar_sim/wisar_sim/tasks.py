"""Comparison work as plain, picklable task records and one pure function that runs them.

A comparison (see :mod:`wisar_sim.compare`) is split into :class:`MissionTask` records: one
scenario, one method, one UGV detection radius and a contiguous range of target indices.
:func:`run_task` runs the missions of one task with the headless engine and returns a plain
dictionary (lists of numbers and strings only), so the same records can be mapped by a local
process pool, by ``dask.bag``/``client.map`` or by ``ray.remote(run_task)`` without change.

Randomness: the comparison has one root seed; target ``i`` draws from the child
``SeedSequence(seed, spawn_key=(i,))``, which is exactly ``SeedSequence(seed).spawn(n)[i]``.
A task rebuilds the children of its own index range from the root seed alone, so a target's
mission does not depend on how the targets are split into tasks, on the number of workers or
on the order the tasks run in.  The same target index gets the same stream for every method
and radius (common random numbers: the methods are compared on the same lost persons).

A worker builds a scenario's mission context (terrain and iso-probability curves) once and
keeps it for the tasks that follow (:func:`mission_context`).

The task graph of a comparison: one :class:`PlanTask` per (method, radius) builds the team
plan (:func:`prepare_task`), and the mission tasks of that method and radius take its record,
plan included, as their second argument (:func:`run_task`).  An executor
(:mod:`wisar_sim.pools`: a local process pool or a Dask cluster) runs the plan tasks first
and releases each mission task as soon as its plan is there.

A task names its scenario by a shipped name, an absolute path, or a :class:`ScenarioRef`
(one of those with dotted keys set: a combination of a sweep).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

#: Outcome labels of one mission, as the engine reports them in ``MissionResult.how``.
HOW_UAV_THEN_UGV = 'uav_then_ugv'
HOW_UGV_ONLY = 'ugv_only'


@dataclass(frozen=True)
class MethodVariant:
    """A method of the comparison that is one of the planners' methods (``base``) with other
    planner options: ``options`` are keyword arguments of the base method's options
    dataclass (``TeamPlanOptions``, ``Am1Options``, ``Am2Options``, ``PlusOptions``).  The
    vehicles behave as in ``base``; the initial plan and every re-plan use the options."""

    base: str
    options: tuple  # ((name, value), ...)
    doc: str


#: Variants the comparison can run beside the paper's methods (``--methods``).
VARIANTS = {
    'proposed_noskip': MethodVariant(
        'proposed', (('skip_halfwidth_m', 0.0),),
        "the proposed method, but the UAV sweeps do not skip the UGVs' curves (they spend "
        "their effort on every percentile of their range)"),
    'proposed_noskip5': MethodVariant(
        'proposed', (('max_curves', 5), ('skip_halfwidth_m', 0.0)),
        "proposed_noskip with at most 5 UGV curves in the selection of eq. 15"),
    'am1_edge': MethodVariant(
        'am1', (('ugv_extent_fractions', (1.0,)),),
        "AM-1 as the paper words it: the UGV spirals reach the outer edge of the search area "
        "(the 100 % curve at t_end) instead of the extent tuned on model samples"),
}


def method_base(method: str) -> str:
    """The planners' method behind a comparison method name."""
    v = VARIANTS.get(method)
    return v.base if v is not None else method


def method_names() -> tuple[str, ...]:
    """Every method name the comparison accepts: the planners' registry and the variants."""
    try:
        from wisar_coordinator.planning import METHODS
        names = tuple(METHODS)
    except ImportError:
        from wisar_msgs_py.scenario import METHODS
        names = tuple(METHODS)
    return names + tuple(v for v in VARIANTS if VARIANTS[v].base in names)


class VariantPlanner:
    """The team planner of a variant: the project's ``plan_team`` with the variant's
    options (the context's ``team_planner``, so re-plans use them too)."""

    def __init__(self, variant: MethodVariant):
        self.variant = variant

    def options(self):
        from wisar_coordinator.planning.team import TeamPlanOptions
        cls = TeamPlanOptions
        if self.variant.base == 'am1':
            from wisar_coordinator.planning.am1 import Am1Options as cls
        elif self.variant.base == 'am2':
            from wisar_coordinator.planning.am2 import Am2Options as cls
        elif self.variant.base == 'proposed_plus':
            from wisar_coordinator.planning.plus import PlusOptions as cls
        return cls(**dict(self.variant.options))

    def __call__(self, scenario, curves, terrain, *, method, **kw):
        from wisar_coordinator.planning.team import plan_team
        return plan_team(scenario, curves, terrain, method=method, options=self.options(), **kw)


@dataclass(frozen=True)
class ScenarioRef:
    """A scenario (shipped name or absolute path) with dotted keys set before it is
    validated: ``settings`` is ``((key, value as JSON text), ...)``, applied in order by
    :func:`wisar_msgs_py.scenario.load_scenario`.  Picklable and hashable, so a worker
    rebuilds (and caches) the same scenario from the record alone."""

    base: str
    settings: tuple = ()

    @classmethod
    def of(cls, base: str, settings) -> 'ScenarioRef':
        """From ``(key, value)`` pairs with Python values (lists, numbers, strings...)."""
        import json
        return cls(base, tuple((str(k), json.dumps(v, default=str)) for k, v in settings))

    def values(self) -> tuple:
        """``((key, value), ...)`` with the values decoded."""
        import json
        return tuple((k, json.loads(v)) for k, v in self.settings)

    def __str__(self) -> str:
        return self.base + ''.join(f' {k}={v}' for k, v in self.settings)


@dataclass(frozen=True)
class MissionTask:
    """Missions ``start .. stop-1`` of one (scenario, method, UGV radius).

    ``scenario`` is a shipped scenario name, an absolute path to a YAML file (readable by the
    worker) or a :class:`ScenarioRef`; ``ugv_radius_m`` None keeps the scenario's own UGV radius; ``seed`` is the root
    seed of the whole comparison.
    """

    scenario: str | ScenarioRef
    method: str
    ugv_radius_m: float | None
    seed: int
    start: int
    stop: int

    def __post_init__(self):
        if not 0 <= self.start < self.stop:
            raise ValueError(f'MissionTask: need 0 <= start < stop, got {self.start}, {self.stop}')
        if self.seed < 0:
            raise ValueError(f'MissionTask: seed must not be negative, got {self.seed}')

    @property
    def size(self) -> int:
        return self.stop - self.start

    def seeds(self) -> list[np.random.SeedSequence]:
        """The per-target seed sequences of this task's index range."""
        return [np.random.SeedSequence(self.seed, spawn_key=(i,))
                for i in range(self.start, self.stop)]

    def to_dict(self) -> dict:
        return asdict(self)


def split_tasks(scenario: str | ScenarioRef, methods, radii, targets: int, seed: int,
                chunk: int) -> list[MissionTask]:
    """All the tasks of a comparison, ``chunk`` targets (at most) per task.

    ``radii``: UGV radii of the sweep (None for the scenario's own).  Tasks are ordered
    chunk-major, so that the methods and radii progress together.
    """
    if targets < 1:
        raise ValueError(f'targets: must be at least 1, got {targets}')
    chunk = max(1, int(chunk))
    out = []
    for start in range(0, targets, chunk):
        stop = min(targets, start + chunk)
        for r in radii:
            for m in methods:
                out.append(MissionTask(scenario, m, None if r is None else float(r), int(seed),
                                       start, stop))
    return out


def default_chunk(targets: int, groups: int, jobs: int) -> int:
    """Targets per task.

    Every method and radius (a *group*) runs on the same targets, and a worker keeps the
    targets' walks of its last two batches (``wisar_sim.engine.batch_target_paths``), so the
    targets are split into at most two chunks: a worker then walks each target once
    whatever the order of the tasks.  More chunks only when there are too few groups to give
    every worker a few tasks."""
    want_tasks = max(1, 4 * jobs) if jobs > 1 else 1
    per_group = max(2 if jobs > 1 else 1, math.ceil(want_tasks / max(1, groups)))
    if per_group <= 2:
        per_group = min(per_group, 2)
    return max(1, math.ceil(targets / per_group))


# ----------------------------------------------------------------------------- running


@functools.lru_cache(maxsize=4)
def load_source(scenario: str | ScenarioRef):
    """The parsed scenario of a task (cached per worker process)."""
    from wisar_msgs_py.scenario import load_scenario
    if isinstance(scenario, ScenarioRef):
        return load_scenario(scenario.base, scenario.values())
    return load_scenario(scenario)


@functools.lru_cache(maxsize=4)
def _base_context(scenario: str):
    from wisar_coordinator.context import MissionContext
    return MissionContext.from_scenario(load_source(scenario))


@functools.lru_cache(maxsize=32)
def mission_context(scenario: str, ugv_radius_m: float | None, method: str | None = None):
    """The mission context of a scenario with its UGV radius set (cached per worker); for a
    variant ``method`` (:data:`VARIANTS`), one whose team planner applies its options.

    The terrain and the curves do not depend on the UGV radius, so every radius shares the
    ones built for the scenario itself.
    """
    base = _base_context(scenario)
    variant = VARIANTS.get(method)
    if ugv_radius_m is None and variant is None:
        return base
    from wisar_coordinator.context import MissionContext
    sc = base.scenario if ugv_radius_m is None else base.scenario.with_ugv_radius(ugv_radius_m)
    ctx = MissionContext.from_scenario(sc, curves=base.curves, terrain=base.terrain)
    if variant is not None:
        ctx.team_planner = VariantPlanner(variant)
    return ctx


def clear_caches():
    """Forget this process's scenarios, contexts and plans (the disk caches stay)."""
    load_source.cache_clear()
    _base_context.cache_clear()
    mission_context.cache_clear()
    _ARRAY_DIGESTS.clear()


def uav_radius_of(scenario) -> float | None:
    """The UAVs' detection radius (None without UAVs; the largest if they differ)."""
    uavs = scenario.team.uavs
    return max(v.radius_m for v in uavs) if uavs else None


# ----------------------------------------------------------------------------- team plans
#
# A team plan is a deterministic function of the scenario (UGV radius included), the method,
# the curves and terrain, and the planners' code; building one takes seconds, the missions
# that share it milliseconds each.  Plans are therefore kept on disk beside the curve cache,
# keyed by a hash of all of those, so that a second comparison of the same scenario (or the
# mission tasks that follow the plan tasks in a pool) need not build them again.  Any change
# of a source file of the planning packages changes the key.

PLAN_CACHE_VERSION = 'plans-1'
_CODE_PACKAGES = ('wisar_msgs_py', 'wisar_coordinator')
#: Modules of those packages that no planner imports (ROS adapters, command lines, plots);
#: editing them does not invalidate the cached plans.
_NOT_PLANNING = ('node', 'cli', 'viz', 'ros', 'topics', 'conversions', 'params', 'liveness')


def plan_cache_dir():
    """``$WISAR_CACHE_DIR/plans`` (default ``~/.cache/wisar/plans``), or None when
    ``WISAR_PLAN_CACHE`` is ``0``/``off``/``no``."""
    import os
    if os.environ.get('WISAR_PLAN_CACHE', '').strip().lower() in ('0', 'off', 'no', 'false'):
        return None
    from wisar_coordinator.isoprob import default_cache_dir
    return default_cache_dir() / 'plans'


#: The packages a mission's outcome depends on, and the modules of them it does not
#: (the tools that only schedule, tabulate or draw the missions).
MISSION_PACKAGES = _CODE_PACKAGES + ('wisar_agents', 'wisar_sim')
NOT_MISSIONS = _NOT_PLANNING + ('compare', 'sweep', 'replay', 'export', 'paper', 'pools',
                                 'bag', 'record', 'web/')


@functools.lru_cache(maxsize=4)
def code_digest(packages: tuple = _CODE_PACKAGES, skip: tuple = _NOT_PLANNING) -> str:
    """Hash of every source file of ``packages`` (default: those the team planners live in)
    but the modules whose paths in their package contain a word of ``skip`` (default: the ROS
    adapters, command lines and plots, :data:`_NOT_PLANNING`), and of the numpy and scipy
    versions."""
    import hashlib
    import importlib
    from pathlib import Path
    h = hashlib.sha256()
    for pkg in packages:
        root = Path(importlib.import_module(pkg).__file__).parent
        for f in sorted(root.rglob('*.py')):
            if any(w in f.relative_to(root).with_suffix('').as_posix() for w in skip):
                continue
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    h.update(np.__version__.encode())
    import scipy
    h.update(scipy.__version__.encode())
    return h.hexdigest()


_ARRAY_DIGESTS: dict = {}


def _arrays_digest(obj, names) -> str:
    import hashlib
    key = (id(obj), names)
    hit = _ARRAY_DIGESTS.get(key)
    if hit is not None and hit[0] is obj:
        return hit[1]
    h = hashlib.sha256()
    for n in names:
        a = np.ascontiguousarray(getattr(obj, n))
        h.update(n.encode() + str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    d = h.hexdigest()
    _ARRAY_DIGESTS[key] = (obj, d)
    return d


def plan_key(ctx, method: str) -> str:
    """Hash of everything the initial team plan of ``method`` depends on."""
    import dataclasses
    import hashlib
    sc = dataclasses.replace(ctx.scenario, source='', description='')
    doc = '\n'.join([
        PLAN_CACHE_VERSION, code_digest(), method, repr(sc),
        _arrays_digest(ctx.curves, ('times_s', 'percentiles', 'bearings_rad', 'radius_m', 'lkp')),
        'none' if ctx.terrain is None else _arrays_digest(
            ctx.terrain, ('elevation_m', 'trees', 'obstacles', 'origin_xy')),
        repr(float(ctx.terrain.resolution_m)) if ctx.terrain is not None else '',
        repr(getattr(ctx.team_planner, 'variant', ctx.team_planner)),
    ])
    return hashlib.sha256(doc.encode()).hexdigest()[:32]


def team_plan(ctx, method: str, given=None):
    """The initial team plan of ``method`` for ``ctx``: from this process's memory, from the
    disk cache, or built (:meth:`MissionContext.team_plan`) and stored.  ``given``: the plan
    already built elsewhere (by a plan task on another worker); it is kept in memory unless
    this process already holds the same plan."""
    if given is not None:
        return ctx.cached(('comparison_plan', method), lambda: given)
    return ctx.cached(('comparison_plan', method), lambda: _load_or_build_plan(ctx, method))


def _load_or_build_plan(ctx, method):
    import os
    import pickle
    import tempfile
    d = plan_cache_dir()
    if d is None:
        return ctx.team_plan(method)
    path = d / f'plan-{plan_key(ctx, method)}.pkl'
    if path.is_file():
        try:
            with path.open('rb') as f:
                return pickle.load(f)
        except Exception:  # unreadable or stale: rebuild and overwrite
            pass
    plan = ctx.team_plan(method)
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix='.plan-', suffix='.pkl', dir=d)
        with os.fdopen(fd, 'wb') as f:
            pickle.dump(plan, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass  # a read-only cache or an unpicklable plan only costs time
    return plan


@dataclass(frozen=True)
class PlanTask:
    """Build (and cache) the team plan of one (scenario, method, UGV radius)."""

    scenario: str | ScenarioRef
    method: str
    ugv_radius_m: float | None

    @property
    def size(self) -> int:
        return 1

    def to_dict(self) -> dict:
        return asdict(self)


def plan_tasks(scenario: str | ScenarioRef, methods, radii) -> list[PlanTask]:
    """One plan task per (method, radius), method-major: the proposed method's plans, the
    slowest to build, go first so that a pool balances its workers."""
    return [PlanTask(scenario, m, None if r is None else float(r)) for m in methods
            for r in radii]


def prepare_task(task: PlanTask) -> dict:
    """Build the context and the team plan of ``task`` (into the caches too).

    Returns ``{'task', 'seconds' (wall time of this call), 'success', 'message', 'plan'}``;
    ``plan`` is the team plan itself, which the mission tasks of the same method and radius
    take (:func:`run_task`), so that no worker has to build it again."""
    import time
    t0 = time.perf_counter()
    ctx = mission_context(task.scenario, task.ugv_radius_m, task.method)
    plan = team_plan(ctx, method_base(task.method))
    return {'task': task.to_dict(), 'seconds': round(time.perf_counter() - t0, 3),
            'success': bool(getattr(plan, 'success', True)),
            'message': str(getattr(plan, 'message', '')), 'plan': plan}


def run_task(task: MissionTask, prepared: dict | None = None) -> dict:
    """Run the missions of ``task`` with the mission engine; a plain, JSON-ready record.

    ``prepared``: the record of the task's plan task (:func:`prepare_task`), whose plan the
    missions then use; without it the plan comes from this process's caches or is built.

    Returns ``{'task': task fields, 'uav_radius_m', 'ugv_radius_m', 'index': [i...],
    'how': ['uav_then_ugv'|'ugv_only'|None, ...], 'intercept_s': [float|None, ...],
    'found_time_s': [float|None, ...], 'seconds': wall time of this call}``, one entry per
    target in index order.
    """
    import time
    from wisar_sim.engine import run_targets
    t0 = time.perf_counter()
    ctx = mission_context(task.scenario, task.ugv_radius_m, task.method)
    base = method_base(task.method)
    plan = team_plan(ctx, base, None if prepared is None else prepared['plan'])
    results = run_targets(ctx, base, task.seeds(), plan=plan)
    if len(results) != task.size:
        raise RuntimeError(f'run_targets returned {len(results)} results for {task.size} seeds')
    sc = ctx.scenario
    ugv_r = task.ugv_radius_m
    if ugv_r is None:
        ugv_r = max((v.radius_m for v in sc.team.ugvs), default=None)
    return {
        'task': task.to_dict(),
        'uav_radius_m': uav_radius_of(sc),
        'ugv_radius_m': ugv_r,
        'index': list(range(task.start, task.stop)),
        'how': [r.how if r.found else None for r in results],
        'intercept_s': [None if r.intercept_s is None else float(r.intercept_s)
                        for r in results],
        'found_time_s': [None if not r.found or r.found_time_s is None
                         else float(r.found_time_s) for r in results],
        'seconds': round(time.perf_counter() - t0, 3),
    }
