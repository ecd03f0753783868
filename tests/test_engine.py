"""The headless mission engine: the event-skipping batch path gives exactly the reference
loop's missions, whatever the batch, and the outcome labels mean what docs/engine.md says."""

import numpy as np
import pytest

from engine_fixtures import HandPlan, context, ring_plan, small_scenario, tree_terrain
from wisar_msgs_py.types import Trajectory
from wisar_sim.engine import (batch_target_paths, default_mission_seed, run_mission,
                              run_targets)
from wisar_sim.world import World


def _key(r):
    return (r.found, r.found_time_s, r.how, r.found_by, r.intercept_s, r.detections,
            [e.to_dict() for e in r.events])


def _seeds(n, root=11):
    return [np.random.SeedSequence(root, spawn_key=(i,)) for i in range(n)]


@pytest.fixture(scope='module')
def busy():
    """A small team on rings about the LKP, one true and two false targets per mission."""
    sc = small_scenario(uavs=2, ugvs=3, false_count=2, ugv_radius=15.0)
    ctx = context(sc)
    plan = ring_plan(ctx, uav_radius=1100.0, ugv_radius=700.0)
    seeds = _seeds(16)
    return ctx, plan, seeds, run_targets(ctx, 'am1', seeds, plan=plan)


def test_batch_path_equals_reference_loop(busy):
    ctx, plan, seeds, fast = busy
    for s, r in zip(seeds, fast):
        ref = run_mission(ctx, rng=s, plan=plan, method='am1')
        assert _key(ref) == _key(r)
        assert r.steps <= ref.steps
    kinds = {r.how for r in fast}
    types = {e.type for r in fast for e in r.events}
    # The sample exercises the interesting paths.
    assert {'uav_then_ugv', 'ugv_only'} <= kinds
    assert 'identified' in types and 'replan' in types  # false positives and resumes
    assert sum(r.steps for r in fast) < 0.5 * sum(ctx.n_steps for _ in fast)


def test_batch_split_and_reuse_do_not_change_missions(busy):
    ctx, plan, seeds, fast = busy
    a = run_targets(ctx, 'am1', seeds[:5], plan=plan)
    b = run_targets(ctx, 'am1', seeds[5:9], plan=plan)
    assert [_key(r) for r in a + b] == [_key(r) for r in fast[:9]]
    again = run_targets(ctx, 'am1', seeds[:5], plan=plan)  # the SeedSequences are untouched
    assert [_key(r) for r in again] == [_key(r) for r in a]


def test_batch_paths_are_the_worlds(busy):
    ctx, _, seeds, _ = busy
    paths = batch_target_paths(ctx, seeds[:3])
    for i in range(3):
        w = World(ctx, seeds[i])
        np.testing.assert_array_equal(w.paths, paths[i])


def test_batch_path_equals_reference_under_trees():
    sc = small_scenario(uavs=2, ugvs=3, false_count=1)
    ctx = context(sc, terrain=tree_terrain(-400, 400, 600, 2000))
    plan = ring_plan(ctx, uav_radius=1100.0, ugv_radius=1300.0)
    seeds = _seeds(8, root=5)
    fast = run_targets(ctx, 'am1', seeds, plan=plan)
    for s, r in zip(seeds, fast):
        assert _key(run_mission(ctx, rng=s, plan=plan, method='am1')) == _key(r)


def test_batch_path_equals_reference_with_a_clue():
    """At a clue every vehicle not in an interception is re-planned (here by a hand planner
    that sends each to a ring about the clue); the batch path agrees with the reference."""
    clue = {'t_s': 3900.0, 'position': [300.0, -200.0], 'age_s': 200.0}
    sc = small_scenario(uavs=2, ugvs=3, false_count=1, ugv_radius=15.0, clues=[clue])
    ctx = context(sc)
    ctx._cache[('curves', 1)] = ctx.curves.with_origin((300.0, -200.0), 3700.0)
    calls = []

    def planner(scenario, curves, terrain, *, method, t_start_s, positions, vehicles, rng,
                previous=None):
        calls.append(t_start_s)
        plan = ring_plan(ctx, uav_radius=1500.0, ugv_radius=1300.0)
        out = {}
        for n in vehicles:
            tr = plan.trajectories[n]
            xy = tr.position_at(np.maximum(tr.t, t_start_s)) + np.array([300.0, -200.0])
            t = np.concatenate([[t_start_s], tr.t[tr.t > t_start_s + 1.0]])
            xy = np.concatenate([[positions[n]], xy[tr.t > t_start_s + 1.0]])
            out[n] = Trajectory(t, xy)
        return HandPlan(out)

    ctx.team_planner = planner
    plan = ring_plan(ctx, uav_radius=1100.0, ugv_radius=700.0)
    seeds = _seeds(8, root=21)
    fast = run_targets(ctx, 'am1', seeds, plan=plan)
    assert calls and all(t == ctx.time_of(ctx.step_of(3900.0) + 1) for t in calls)
    for s, r in zip(seeds, fast):
        ref = run_mission(ctx, rng=s, plan=plan, method='am1')
        assert _key(ref) == _key(r)
        assert 'clue' in [e.type for e in r.events] or r.found_time_s < 3900.0


def test_outcome_labels(busy):
    ctx, _, _, fast = busy
    for r in fast:
        types = [e.type for e in r.events]
        # every log ends with its one search_end, which says why
        assert types[-1] == 'search_end' and types.count('search_end') == 1
        end = r.events[-1]
        assert end.fields == {'reason': 'found' if r.found else 'time_up', 'found': r.found}
        if not r.found:
            assert r.how is None and r.intercept_s is None and end.t == ctx.time_of(ctx.n_steps)
            continue
        f = r.events[-2]
        assert f.type == 'found' and f.t == r.found_time_s == end.t
        assert f.fields['how'] == r.how and f.fields['ugv'] == r.found_by['ugv']
        if r.how == 'uav_then_ugv':
            det = [e for e in r.events if e.type == 'detection'
                   and e.fields['uav'] == r.found_by['uav']]
            assert det and r.intercept_s == r.found_time_s - det[-1].t > 0
        else:
            assert r.found_by['uav'] is None and r.intercept_s is None


def test_default_seed_and_history():
    sc = small_scenario(uavs=1, ugvs=2, end_s=3900)
    ctx = context(sc)
    plan = ring_plan(ctx)
    a = run_mission(ctx, plan=plan, method='am1', record=True)
    b = run_mission(ctx, rng=default_mission_seed(ctx), plan=plan, method='am1')
    assert _key(a) == _key(b)
    h = a.history
    K = len(h['t'])
    assert h['vehicles'].shape == (3, K, 2) and h['targets'].shape == (1, K, 2)
    assert len(h['modes']) == 3 and all(len(m) == K for m in h['modes'])
    np.testing.assert_allclose(h['vehicles'][0], ctx.sample(plan.trajectories['uav_1'])[:K])
