"""The ROS 2 team through scripts/run_team.sh, with real processes: the same find as the
headless engine, bad scenarios refused before any node starts, Ctrl-C and SIGTERM leaving
nothing behind, a latecomer getting the latched terrain, ``scripts/ros2 topic echo`` during a
run, and recovery from a hung UAV, a dead coordinator and a dead interceptor."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

import rosproc
import teamproc
from teamproc import Observer, RUN_TEAM, START_S, SEED

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# ------------------------------------------------------------------------------- bad input
BAD = {
    'unknown_key': (lambda t: t.rstrip('\n') + '\nspeed: 3\n', 'speed: unknown key'),
    'wrong_type': (lambda t: t.replace('d_max_m: 100', 'd_max_m: far'),
                   'target.d_max_m: must be a number'),
    'nan': (lambda t: t.replace('d_max_m: 100', 'd_max_m: .nan'),
            'target.d_max_m: must be finite'),
    'negative_speed': (lambda t: t.replace('speed_mps: 10,', 'speed_mps: -10,'),
                       'team.ugvs.speed_mps: must be positive'),
    'end_before_start': (lambda t: t.replace('end_s: 11000', 'end_s: 8000'),
                         'time.end_s: must be greater than time.start_s'),
    'missing_file': (None, 'no such scenario file'),
    # 447 GiB of curve table and 90 million steps: refused before anything is allocated
    'oversized': (lambda t: t.replace('end_s: 11000', 'end_s: 90000000'),
                  'time.end_s: the search of'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_scenario_is_refused_before_any_node_starts(case, procs, tmp_path):
    from importlib import resources
    edit, problem = BAD[case]
    path = tmp_path / f'{case}.yaml'
    if edit is not None:
        text = (resources.files('wisar_msgs_py') / 'data' / 'example1.yaml').read_text()
        changed = edit(text)
        assert changed != text
        path.write_text(changed)
    run_dir = tmp_path / 'run'
    child = procs.spawn([RUN_TEAM, '--scenario', str(path), '--log-dir', str(run_dir)])
    assert child.wait_exit(60) == 2, child.describe()
    lines = child.stderr().strip().splitlines()
    assert len(lines) == 1, child.describe()
    assert problem in lines[0] and str(path.name) in lines[0]
    assert not run_dir.exists()  # nothing was prepared, no node started


# ------------------------------------------------------------------------------- same as the engine
def test_example1_finds_what_the_headless_engine_finds(procs, tmp_path):
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim.engine import run_mission
    ctx = MissionContext.from_scenario(load_scenario('example1'))
    ref = run_mission(ctx, rng=np.random.SeedSequence(SEED))
    assert ref.found, 'precondition: the engine finds the target with this seed'
    run_dir = tmp_path / 'run'
    summary = tmp_path / 'summary.json'
    child = teamproc.run_team(procs, run_dir, '--seed', str(SEED), '--summary', str(summary))
    assert child.wait_exit(START_S + 120) == 0, child.describe()
    s = json.loads(summary.read_text())
    assert {'found', 'found_time_s', 'found_by', 'sim_s', 'wall_s', 'events'} <= set(s)
    assert s['found'] is True
    assert s['found_by'] == ref.found_by
    assert abs(s['found_time_s'] - ref.found_time_s) <= ctx.dt_s
    assert s['sim_s'] == pytest.approx(ref.found_time_s - ctx.t_start_s, abs=ctx.dt_s)
    assert [e['type'] for e in s['events']] == [e.type for e in ref.events]
    assert s['events'][-1]['type'] == 'search_end' and s['reason'] == 'found'
    assert s['status'] == 'completed' and s['failure'] is None
    # the process accounting: 15 processes, each with its CPU time and peak memory
    assert s['processes'] == 15 == len(s['cpu_s']) == len(s['max_rss_mb'])
    assert all(50 < mb < 4000 for mb in s['max_rss_mb'].values()), s['max_rss_mb']
    assert 0 < s['startup_s'] < s['wall_s'] and s['plan_s'] >= 0
    assert set(s['stop_s']) == set(s['cpu_s'])
    assert 'found at' in child.stdout()
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


# ------------------------------------------------------------------------------- signals
def test_ctrl_c_during_a_run_leaves_nothing_behind(procs, tmp_path, ros_node, ros_executor):
    from nav_msgs.msg import OccupancyGrid
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py import topics as T
    obs = Observer(ros_node, ros_executor)
    run_dir = tmp_path / 'run'
    # paced, so that the search is still on when the signal comes
    child = teamproc.run_team(procs, run_dir, '--seed', '1', '--realtime-factor', '5')
    obs.until(lambda: len(obs.clock) > 5 or not child.running(), START_S,
              'the search to be under way')
    assert child.running(), child.describe()
    # a monitor started mid-run sees a vehicle's pose ...
    echo = procs.spawn([rosproc.ROS2, 'topic', 'echo', '--once', '/uav_1/pose'], name='echo')
    assert echo.wait_exit(60) == 0, echo.describe()
    assert 'frame_id: map' in echo.stdout() and echo.stdout().rstrip().endswith('---')
    # ... and a latecomer gets the latched terrain
    grids = []
    obs.node.create_subscription(OccupancyGrid, T.OBSTACLES, grids.append,
                                 T.QOS_LATCHED.profile())
    obs.until(lambda: grids, 30, 'the latched obstacle grid')
    vals, _, _ = C.grid_to_array(grids[0])
    assert set(np.unique(vals)) <= {0, 100} and (vals == 100).any()
    pids = teamproc.pids(run_dir)
    assert len(pids) == 15
    child.signal_group(signal.SIGINT)  # what a terminal's Ctrl-C does
    assert child.wait_exit(10) == 130, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)
    assert 'interrupted' in child.stdout()


def test_sigterm_while_the_nodes_start_leaves_nothing_behind(procs, tmp_path):
    run_dir = tmp_path / 'run'
    child = teamproc.run_team(procs, run_dir)
    rosproc.wait_for(lambda: len(teamproc.pids(run_dir)) == 15 or not child.running(), 60,
                     'the nodes to be started')
    pids = teamproc.pids(run_dir)
    child.signal_group(signal.SIGTERM)
    assert child.wait_exit(10) == 143, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)


# ------------------------------------------------------------------------------- faults
def test_hung_uav_is_lost_and_the_rest_replanned_then_the_coordinator_dies(
        procs, tmp_path, ros_node, ros_executor):
    obs = Observer(ros_node, ros_executor)
    for n in ('uav_1', 'ugv_1'):
        obs.watch_heartbeat(n)
    run_dir = tmp_path / 'run'
    child = teamproc.run_team(procs, run_dir, '--seed', str(SEED))
    obs.until(lambda: obs.clock or not child.running(), START_S, 'the first step')
    pids = teamproc.pids(run_dir)
    os.killpg(pids['uav_2'], signal.SIGSTOP)  # hangs: its heartbeat stops, DDS still sees it
    t_stop = time.monotonic()
    lost = obs.until(lambda: obs.event('agent_lost', vehicle='uav_2'), 15,
                     'the coordinator to declare uav_2 lost')
    print(f'uav_2 declared lost {time.monotonic() - t_stop:.2f} s after it stopped')
    replan = obs.until(lambda: obs.event('replan', reason='agent_lost'), 120, 'the re-plan')
    assert set(replan['vehicles']) <= set(pids) - {'uav_2', 'world', 'coordinator'}
    assert {'uav_1', 'uav_3'} <= set(replan['vehicles'])
    assert replan['t'] == lost['t']
    assert [e['vehicle'] for e in obs.events if e['type'] == 'agent_lost'] == ['uav_2']
    # the lockstep run goes on without it
    t_lost = lost['t']
    obs.until(lambda: obs.clock and obs.clock[-1] > t_lost + 5 or not child.running(), 60,
              'the world to go on')
    if child.running() and not obs.event('found') and not obs.event('search_end'):
        # now the coordinator dies: the vehicles fail safe, the world goes on alone
        os.killpg(pids['coordinator'], signal.SIGKILL)
        obs.until(lambda: obs.states.get('uav_1') == 'failsafe', 15,
                  'uav_1 to go to its failsafe')
        t_dead = obs.clock[-1]
        obs.until(lambda: obs.clock[-1] > t_dead + 20 or not child.running(), 60,
                  'the world to go on without the coordinator')
        child.signal_group(signal.SIGINT)
        assert child.wait_exit(10) == 130, child.describe()
    else:
        assert child.wait_exit(60) == 0, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)


def test_dispatched_ugv_that_dies_is_replaced_by_the_next_one(procs, tmp_path, ros_node,
                                                             ros_executor):
    obs = Observer(ros_node, ros_executor)
    run_dir = tmp_path / 'run'
    # paced: the interception takes seconds of wall time, time enough to kill the UGV
    child = teamproc.run_team(procs, run_dir, '--seed', str(SEED), '--realtime-factor', '4')
    first = obs.until(lambda: obs.event('dispatch', uav='uav_1') or not child.running(),
                      START_S + 60, 'uav_1 to detect and a UGV to be dispatched')
    assert child.running(), child.describe()
    pids = teamproc.pids(run_dir)
    ugv = first['ugv']
    os.killpg(pids[ugv], signal.SIGKILL)
    obs.until(lambda: obs.event('agent_lost', vehicle=ugv), 15, f'{ugv} to be declared lost')
    again = obs.until(lambda: next((e for e in obs.events if e['type'] == 'dispatch'
                                    and e['uav'] == 'uav_1' and e['ugv'] != ugv), None)
                      or obs.event('abort', uav='uav_1'), 30, 'the next UGV to be dispatched')
    assert again['type'] == 'dispatch', again
    assert again['t'] >= obs.event('agent_lost', vehicle=ugv)['t']
    child.signal_group(signal.SIGINT)
    assert child.wait_exit(10) == 130, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)


# ------------------------------------------------------------------------------- containers
def test_vehicles_share_processes_and_a_killed_one_loses_exactly_its_vehicles(
        procs, tmp_path, ros_node, ros_executor):
    obs = Observer(ros_node, ros_executor)
    for n in ('ugv_2', 'ugv_5', 'ugv_6'):
        obs.watch_heartbeat(n)
    run_dir = tmp_path / 'run'
    child = teamproc.run_team(procs, run_dir, '--seed', '1', '--vehicles-per-process', '4')
    obs.until(lambda: len(obs.clock) > 10 or not child.running(), START_S, 'the search')
    assert child.running(), child.describe()
    pids = teamproc.pids(run_dir)
    # 13 vehicles, four a process: uav_1-3 + ugv_1, ugv_2-5, ugv_6-9, ugv_10
    assert pids['ugv_2'] == pids['ugv_5'] == pids['vehicles_2'] != pids['ugv_6']
    assert len({pids[v] for v in pids if v.startswith(('uav', 'ugv'))}) == 4
    # each vehicle is still a node of its own, with its own heartbeat
    obs.until(lambda: {'ugv_2', 'ugv_5', 'ugv_6'} <= set(obs.states), 30, 'their heartbeats')
    # discovery is eventually consistent: a loaded machine can take several listings to
    # show every participant, so list until the three nodes are there (or a minute passes)
    wanted = {'/ugv_2/ugv_node', '/ugv_5/ugv_node', '/uav_1/uav_node'}
    deadline = time.monotonic() + 60
    while True:
        listing = procs.spawn([rosproc.ROS2, 'node', 'list', '--spin-time', '3'],
                              name='node_list')
        assert listing.wait_exit(60) == 0, listing.describe()
        nodes = set(listing.stdout().split())
        if wanted <= nodes or time.monotonic() > deadline:
            break
    assert wanted <= nodes, nodes
    os.kill(pids['vehicles_2'], signal.SIGKILL)
    gone = {'ugv_2', 'ugv_3', 'ugv_4', 'ugv_5'}
    obs.until(lambda: {e['vehicle'] for e in obs.events if e['type'] == 'agent_lost'} >= gone,
              30, 'the four vehicles of that process to be declared lost')
    replans = obs.until(lambda: [e for e in obs.events if e['type'] == 'replan'
                                 and e['reason'] == 'agent_lost'], 120, 'the re-plan')
    t_lost = max(e['t'] for e in obs.events if e['type'] == 'agent_lost')
    obs.until(lambda: obs.clock and obs.clock[-1] > t_lost + 20 or not child.running(), 120,
              'the team to go on')
    assert {e['vehicle'] for e in obs.events if e['type'] == 'agent_lost'} == gone
    assert not gone & set(replans[-1]['vehicles'])
    assert {'uav_1', 'ugv_6', 'ugv_10'} <= set(replans[-1]['vehicles'])
    child.signal_group(signal.SIGINT)
    assert child.wait_exit(15) == 130, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)
