"""The mission context: what every part of a mission shares and never changes.

A :class:`MissionContext` is built once per scenario (and UGV radius) and shared by the
world, the vehicle behaviours and the coordinator of a process; in a ROS run every node
builds its own from the same scenario file and gets the same one.  It holds the scenario,
its terrain, its iso-probability curves and the control-step clock: step ``k`` is at
``t_start_s + k * dt_s`` for ``k = 0 .. n_steps``.

It lives in ``wisar_coordinator`` (layer 2) so that the behaviours of ``wisar_agents`` can
use it; ``wisar_sim.context`` re-exports it.  Nothing in it is mission state: the team plan
and the clue curves it caches are deterministic functions of the scenario.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np

#: Stream of the team planners' random numbers: ``SeedSequence(scenario.seed,
#: spawn_key=(PLAN_STREAM, method index))``, apart from the curves' and the targets' streams.
PLAN_STREAM = 0x504C414E  # 'PLAN'


@dataclass(eq=False)
class MissionContext:
    """Scenario, terrain, curves and clock of a mission (see the module docstring).

    ``times``: shape ``(n_steps + 1,)``, the step times in seconds since the target left the
    LKP.  When the search length is not a whole number of steps the last step ends before
    ``t_end_s``.  ``vehicles``: the team's :class:`~wisar_msgs_py.scenario.VehicleSpec`, UAVs
    first; ``spec(name)`` finds one by name.
    """

    scenario: object
    terrain: object
    curves: object
    dt_s: float
    t_start_s: float
    t_end_s: float
    n_steps: int
    times: np.ndarray
    vehicles: tuple = ()
    #: The team planner, ``planner(scenario, curves, terrain, *, method, t_start_s,
    #: positions, vehicles, rng) -> plan`` (None: ``wisar_coordinator.planning.team.plan_team``).
    team_planner: object = None
    _specs: dict = field(default_factory=dict, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)
    _tl: list | None = field(default=None, repr=False)
    _samples: weakref.WeakKeyDictionary = field(default_factory=weakref.WeakKeyDictionary,
                                                repr=False)

    @classmethod
    def from_scenario(cls, scenario, *, curves=None, terrain=None) -> 'MissionContext':
        """Build the context; ``curves``/``terrain`` reuse ones already built for the same
        scenario (the curves do not depend on the vehicles, so a radius sweep shares them)."""
        if terrain is None:
            from wisar_msgs_py.terrain import terrain_from_spec
            terrain = terrain_from_spec(scenario.terrain, scenario.seed,
                                        centre_xy=scenario.lkp)
        from wisar_msgs_py.terrain import check_ground_starts
        check_ground_starts(terrain, scenario)
        if curves is None:
            from wisar_coordinator.isoprob import curves_for_scenario
            curves = curves_for_scenario(scenario, terrain=terrain)
        dt = float(scenario.step_s)
        t0 = float(scenario.start_s)
        t1 = float(scenario.end_s)
        if not dt > 0:
            raise ValueError(f'time.step_s: must be positive, got {dt!r}')
        if not t1 > t0:
            raise ValueError(f'time.end_s: must be greater than time.start_s, got {t1!r}')
        n = int(math.floor((t1 - t0) / dt + 1e-9))
        if n < 1:
            raise ValueError(f'time.step_s: longer than the search ({dt:g} s > {t1 - t0:g} s)')
        times = t0 + dt * np.arange(n + 1, dtype=float)
        vehicles = tuple(scenario.team.uavs) + tuple(scenario.team.ugvs)
        return cls(scenario=scenario, terrain=terrain, curves=curves, dt_s=dt, t_start_s=t0,
                   t_end_s=t1, n_steps=n, times=times, vehicles=vehicles,
                   _specs={v.name: v for v in vehicles})

    # ------------------------------------------------------------------ team
    @property
    def uav_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.vehicles if v.kind == 'uav')

    @property
    def ugv_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.vehicles if v.kind == 'ugv')

    def spec(self, name: str):
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(f'vehicle: no vehicle named {name!r} (team: '
                           f'{", ".join(self._specs)})') from None

    @property
    def method(self) -> str:
        """The scenario's own method (tools may run others on the same context)."""
        return self.scenario.method

    @property
    def target_speed_max_mps(self) -> float:
        return float(self.scenario.target.model.speed_max_mps)

    # ------------------------------------------------------------------ clock
    def step_of(self, t_s: float) -> int:
        """The step whose time is ``t_s`` (nearest, clipped to 0..n_steps)."""
        return int(min(max(round((t_s - self.t_start_s) / self.dt_s), 0), self.n_steps))

    def time_of(self, k: int) -> float:
        """The time (s) of step ``k`` (clipped to 0..n_steps)."""
        if 0 <= k <= self.n_steps:
            return self.times_list[k]
        return self.times_list[min(max(k, 0), self.n_steps)]

    @property
    def times_list(self) -> list:
        """:attr:`times` as a list of floats (for per-step code)."""
        tl = self._tl
        if tl is None:
            tl = self._tl = self.times.tolist()
        return tl

    # ------------------------------------------------------------------ derived, cached
    def plan_rng(self, method: str) -> np.random.Generator:
        """The random stream of the team planners for ``method`` (same in every process)."""
        from wisar_msgs_py.scenario import METHODS
        idx = METHODS.index(method) if method in METHODS else len(METHODS)
        return np.random.default_rng(np.random.SeedSequence(int(self.scenario.seed),
                                                            spawn_key=(PLAN_STREAM, idx)))

    def curves_at(self, epoch: int):
        """The curves in force after ``epoch`` clues (0: the scenario's own curves).

        A clue at ``(position, t_s, age_s)`` restarts the model at ``position`` at time
        ``t_s - age_s`` (paper Section 4.3)."""
        epoch = int(epoch)
        if epoch == 0:
            return self.curves
        clues = self.scenario.clues
        if not 0 < epoch <= len(clues):
            raise ValueError(f'clue epoch: must be 0..{len(clues)}, got {epoch}')
        key = ('curves', epoch)
        if key not in self._cache:
            from wisar_coordinator.isoprob import curves_for_scenario
            c = clues[epoch - 1]
            self._cache[key] = curves_for_scenario(self.scenario, lkp=tuple(c.position),
                                                   t0_s=float(c.t_s - c.age_s),
                                                   terrain=self.terrain)
        return self._cache[key]

    def team_plan(self, method: str | None = None):
        """The initial team plan for ``method`` (default: the scenario's), computed once.

        The plan is a deterministic function of the scenario and the method (its random
        numbers come from :meth:`plan_rng`), so the coordinator of a ROS run computes the
        same one."""
        method = self.method if method is None else method
        key = ('plan', method)
        if key not in self._cache:
            positions = {v.name: tuple(v.start) for v in self.vehicles}
            self._cache[key] = self.planner()(self.scenario, self.curves, self.terrain,
                                         method=method, t_start_s=self.t_start_s,
                                         positions=positions,
                                         vehicles=[v.name for v in self.vehicles],
                                         rng=self.plan_rng(method))
        return self._cache[key]

    def sample(self, trajectory) -> np.ndarray:
        """A trajectory's positions at every step time, shape ``(n_steps + 1, 2)`` (held
        before its start and after its end), computed once per trajectory object and
        read-only.  Everything that needs a vehicle's planned position at a step (the
        behaviours, the bulk detection check) reads it here, so they agree exactly."""
        xy = self._samples.get(trajectory)
        if xy is None:
            xy = trajectory.position_at(self.times)
            xy.setflags(write=False)
            self._samples[trajectory] = xy
        return xy

    def planner(self):
        """The team planner in use (:attr:`team_planner` or the project's ``plan_team``)."""
        if self.team_planner is not None:
            return self.team_planner
        from wisar_coordinator.planning.team import plan_team
        return plan_team

    def cached(self, key, build):
        """A value derived from the context only (``build()`` runs once per key)."""
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]
