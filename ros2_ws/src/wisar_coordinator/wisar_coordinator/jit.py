"""Compiled loops: numba's ``njit`` with its on-disk cache, wherever the package is installed.

The compiled kernels (:mod:`.planning.sweep_kernel`: the UAV sweeps and the curve table's
radius look-up; :mod:`.contact_kernel`: the bulk detection check and the plan scorer's UAV
sightings; :mod:`.planning.astar_kernel`: the grid's goal-directed search;
:mod:`.planning.shortcut_kernel`: its paths' shortening; :mod:`.planning.serpentine_kernel`:
``proposed_plus``'s UAV serpentines; :mod:`.walk_kernel`: the lost-person walk) use
``njit(cache=True)``: the first process on a machine compiles them (a few seconds, see
docs/planners.md, "Re-plan cost") and writes the machine code beside the source, in
``__pycache__``; every later process loads it.  numba falls back to a per-user folder when
the package folder is read-only (an installed package), and fails when neither can be
written.  This module points numba at ``$WISAR_CACHE_DIR/numba`` (the project's cache,
``~/.cache/wisar`` by default) in that case, before numba is imported; a ``NUMBA_CACHE_DIR``
already set is left alone.

``python -m wisar_coordinator.jit`` compiles (or loads) every kernel once; ``scripts/setup.sh``
runs it, so that the first planner of a fresh checkout, or the nodes of its first ROS run
starting together, do not each compile them.
"""

from __future__ import annotations

import os
from pathlib import Path


def _writable(folder: Path) -> bool:
    try:
        (folder / '__pycache__').mkdir(exist_ok=True)
    except OSError:
        return False
    return os.access(folder / '__pycache__', os.W_OK)


_HERE = Path(__file__).resolve().parent
if 'NUMBA_CACHE_DIR' not in os.environ and not (_writable(_HERE)
                                                and _writable(_HERE / 'planning')):
    from .isoprob import default_cache_dir

    os.environ['NUMBA_CACHE_DIR'] = str(default_cache_dir() / 'numba')

from numba import njit  # noqa: E402  (after the cache folder is settled)

__all__ = ['njit', 'warm']


def warm():
    """Compile (or load from the cache) the kernels, through the functions that call them
    (so with the argument types the planners and the engine use)."""
    import math

    import numpy as np

    from .coverage import first_contacts
    from .curves import IsoCurves
    from .planning.curveops import ops_for
    from .planning.plus import SerpentineSpec, simulate_serpentines
    from .planning.uav_range import EffortMap, LaneSpec, simulate_lanes

    times, pcts = np.array([0.0, 100.0, 200.0]), np.array([0.0, 50.0, 100.0])
    bear = 2 * math.pi * np.arange(8) / 8
    r = (1.0 + pcts / 100.0)[None, :, None] * (10.0 + times)[:, None, None] * np.ones((1, 1, 8))
    one = lambda v: np.array([float(v)])  # noqa: E731

    def read_only(a):
        a = np.array(a)
        a.flags.writeable = False
        return a

    # writable curves (built in the process) and read-only ones (memory-mapped from a run's
    # context cache, as the ROS nodes load them): numba compiles each kind of array apart
    for wrap in (np.asarray, read_only):
        curves = IsoCurves(wrap(times), wrap(pcts), wrap(bear), wrap(r), (0.0, 0.0))
        lanes = LaneSpec(x=one(15.0), y=one(0.0), t=one(5.0), theta=one(0.0), e=one(0.0),
                         e_end=one(40.0), C=one(1.0), speed=one(20.0), radius=one(2.0),
                         vt_max=one(0.5), emap=EffortMap([()]))
        simulate_lanes(curves, lanes, dtheta=0.1, t_limit=150.0, record=True)
        ops_for(curves).radius(np.zeros(2), np.ones(2), np.ones(2))
        simulate_serpentines(curves, [SerpentineSpec((15.0, 0.0), 5.0, 60.0, 20.0, 2.0,
                                                     (0.0, 50.0), np.array([[0.0, 1.0]]))])
    xy = np.zeros((1, 3, 2))
    first_contacts(xy, xy, np.array([1.0]))
    first_contacts(xy, xy, np.array([1.0]), target_visible=np.ones((1, 3), bool))
    from .planning.evaluate import EvalSet
    from .planning.plus import PlanScorer
    from wisar_msgs_py.types import Trajectory
    PlanScorer(EvalSet(times, xy, np.ones((1, 3), bool)), 200.0).uav_times(
        Trajectory(times, np.zeros((3, 2))), 1.0, 1.0, 0.5)
    from wisar_msgs_py.terrain import Terrain
    from .planning.gridpath import GridPlanner
    flat = Terrain.flat(200.0, 20.0)
    for directed in (True, False):  # A*'s predecessors are int64, Dijkstra's int32
        GridPlanner(flat, 1.0, flat.extent).path((-50.0, -50.0), (50.0, 50.0),
                                                 goal_directed=directed)
    from wisar_msgs_py.scenario import MotionModel
    from .motion import simulate_paths
    corner = np.zeros((10, 10), bool)
    corner[0, 0] = True
    wood = Terrain((-100.0, -100.0), 20.0, np.zeros((10, 10)), np.ones((10, 10), bool), corner)
    simulate_paths(MotionModel(), wood, 2, [0.0, 10.0], np.random.default_rng(0))
    from .planning.gridpath import segment_time
    segment_time(wood, np.zeros((1, 2)), np.ones((1, 2)), 1.0)


if __name__ == '__main__':
    warm()
