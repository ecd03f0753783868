"""Faults a field team meets, through scripts/run_team.sh with real processes: the world
failing, dying or stalling, a vehicle stuck in a computation, a vehicle that comes back,
clues, and bad messages on every topic the team listens to.  Each has a row in the fault
table of docs/ros.md.  Faults inside a node are injected by tests/faults/sitecustomize.py."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

import rosproc
import teamproc
from teamproc import Observer, START_S

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FIND_SEED = teamproc.SEED  # example1 with this seed: uav_1 finds the true target early
LONG_SEED = 1  # example1 with this seed: nothing is found, the search runs its 3000 s


def _engine_events(seed, scenario='example1'):
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim.engine import run_mission
    ctx = MissionContext.from_scenario(load_scenario(scenario))
    return run_mission(ctx, rng=np.random.SeedSequence(seed)).events


def _run(procs, tmp_path, *args, faults=()):
    run_dir, out = tmp_path / 'run', tmp_path / 'summary.json'
    child = procs.spawn([teamproc.RUN_TEAM, '--log-dir', str(run_dir), '--summary', str(out),
                         *args], extra_env=teamproc.fault_env(*faults) if faults else None)
    return child, run_dir, out


# ------------------------------------------------------------------------------- the world
def test_world_that_raises_fails_the_run_with_its_exception_and_where(procs, tmp_path):
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(LONG_SEED), faults=[
        {'node': 'world', 'at': 'wisar_sim.world:World.observe', 'k': 40, 'action': 'raise'}])
    assert child.wait_exit(START_S + 60) == 1, child.describe()
    lines = [ln for ln in child.stderr().splitlines() if ln.startswith('run_team:')]
    assert len(lines) == 1, child.describe()
    assert lines[0].startswith('run_team: the world node exited with code 1: '
                               'RuntimeError: injected fault (raised at ')
    assert 'world_node.py' in lines[0] and 'in _begin_step' in lines[0], lines[0]
    s = teamproc.summary(out)
    assert s['status'] == 'failed' and s['reason'] is None
    assert s['failure']['node'] == 'world' and 'RuntimeError' in s['failure']['error']
    # the healthy nodes end on SIGINT, none needs SIGTERM or SIGKILL
    assert set(s['stopped_with'].values()) <= {'SIGINT'}, s['stopped_with']
    assert s['exit_codes']['world'] == 1
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


def test_world_killed_mid_search_ends_the_run_and_nothing_acts_on_a_stale_step(
        procs, tmp_path, ros_node, ros_executor):
    obs = Observer(ros_node, ros_executor)
    obs.watch_steps()
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(LONG_SEED))
    obs.until(lambda: len(obs.clock) > 30 or not child.running(), START_S, 'the search')
    assert child.running(), child.describe()
    pids = teamproc.pids(run_dir)
    os.kill(pids['world'], signal.SIGKILL)
    t_kill = time.monotonic()
    code = child.wait_exit(30)
    took = time.monotonic() - t_kill
    print(f'run_team exited {took:.2f} s after the world was killed')
    assert code == 1, child.describe()
    assert 'run_team: the world node killed by SIGKILL' in child.stderr(), child.describe()
    s = teamproc.summary(out)
    assert s['status'] == 'failed' and s['failure']['node'] == 'world'
    assert set(s['stopped_with'].values()) <= {'SIGINT'}, s['stopped_with']
    teamproc.assert_nothing_left(run_dir, pids)
    # no report and no batch for a step the world never began
    obs.until(lambda: True, 1, 'nothing')
    last_obs = max(k for _, k in obs.steps[obs.T.OBSERVATIONS])
    assert max(k for _, k in obs.steps[obs.T.REPORTS]) <= last_obs
    assert max(k for _, k in obs.steps[obs.T.COMMANDS]) <= last_obs


def test_world_stalled_for_5_s_changes_nothing(procs, tmp_path, ros_node, ros_executor):
    ref = _engine_events(FIND_SEED)
    obs = Observer(ros_node, ros_executor)
    for n in ('coordinator', 'uav_1'):
        obs.watch_heartbeat(n)
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(FIND_SEED))
    obs.until(lambda: len(obs.clock) > 20 or not child.running(), START_S, 'the search')
    assert child.running(), child.describe()
    pids = teamproc.pids(run_dir)
    os.kill(pids['world'], signal.SIGSTOP)
    t_stop = time.monotonic()
    obs.until(lambda: time.monotonic() > t_stop + 5, 10, 'five seconds')
    os.kill(pids['world'], signal.SIGCONT)
    assert obs.until_exit(child, START_S + 60) == 0, child.describe()
    s = teamproc.summary(out)
    assert s['status'] == 'completed' and s['lost'] == []
    assert [e['type'] for e in s['events']] == [e.type for e in ref]
    assert s['events'] == [e.to_dict() for e in ref]
    # the others saw the world go silent, said so, and went on when it came back
    for n in ('coordinator', 'uav_1'):
        states = [st for t, st, _, _ in obs.history[n] if t > t_stop]
        assert 'world_silent' in states, (n, states)
        after = states[states.index('world_silent'):]
        assert {'running', 'done'} & set(after), (n, states)
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


# ------------------------------------------------------------------------------- vehicles
def test_vehicle_stuck_in_a_computation_is_declared_stalled(procs, tmp_path, ros_node,
                                                           ros_executor):
    flag = tmp_path / 'hang-uav_2'
    obs = Observer(ros_node, ros_executor)
    obs.watch_heartbeat('uav_2')
    # uav_2's step hangs while the flag exists (its heartbeat thread goes on, busy); the
    # coordinator's re-plans are made 4 s slower, longer than the step timeout
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(LONG_SEED), '--step-timeout-s',
                               '2.5', faults=[
        {'node': 'uav_2', 'at': 'wisar_agents.uav:UavBehaviour.step', 'flag': str(flag),
         'action': 'hang'},
        {'node': 'coordinator', 'at': 'wisar_coordinator.decisions:default_team_replanner',
         'action': 'delay', 'seconds': 4.0}])
    obs.until(lambda: len(obs.clock) > 20 or not child.running(), START_S, 'the search')
    flag.touch()
    t_hang = time.monotonic()
    lost = obs.until(lambda: obs.event('agent_lost', vehicle='uav_2'), 60,
                     'uav_2 to be declared lost')
    t_lost = time.monotonic()
    print(f'uav_2 declared lost {t_lost - t_hang:.2f} s after its step hung')
    assert lost['reason'] == 'stalled'
    # it was beating all along, busy, long after a heartbeat timeout: never silent
    obs.until(lambda: any(t > t_lost + 2 for t, *_ in obs.history['uav_2']), 30,
              'uav_2 to beat on')
    late = [b for t, _, _, b in obs.history['uav_2'] if t > t_hang + 2]
    assert late and all(late), late
    replan = obs.until(lambda: obs.event('replan', reason='agent_lost'), 120, 'the re-plan')
    assert 'uav_2' not in replan['vehicles']
    t_lost = lost['t']
    obs.until(lambda: obs.clock and obs.clock[-1] > t_lost + 30 or not child.running(), 120,
              'the team to go on without it')
    # the slow re-plan tripped no watchdog: uav_2 is the only vehicle lost
    assert [e['vehicle'] for e in obs.events if e['type'] == 'agent_lost'] == ['uav_2']
    assert not obs.event('agent_rejoined')  # still stuck
    child.signal_group(signal.SIGINT)
    assert child.wait_exit(15) == 130, child.describe()
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


def _one_interceptor_per_track(events):
    """No track has two interceptors at once: between a dispatch for a UAV and the end of
    that track (abort, a false positive's replan, the find, or the loss of its UGV) there
    is no second dispatch for the same UAV."""
    open_ = {}
    for e in events:
        if e['type'] == 'dispatch':
            assert e['uav'] not in open_, ('two interceptors', open_[e['uav']], e)
            open_[e['uav']] = e
        elif e['type'] in ('abort', 'intercept', 'found'):
            open_.pop(e.get('uav'), None)
        elif e['type'] == 'agent_lost':
            for uav, d in list(open_.items()):
                if d['ugv'] == e['vehicle'] or uav == e['vehicle']:
                    del open_[uav]


def test_stopped_vehicle_is_lost_then_rejoins(procs, tmp_path, ros_node, ros_executor):
    obs = Observer(ros_node, ros_executor)
    obs.watch_heartbeat('uav_2')
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(LONG_SEED))
    obs.until(lambda: len(obs.clock) > 20 or not child.running(), START_S, 'the search')
    pids = teamproc.pids(run_dir)
    os.killpg(pids['uav_2'], signal.SIGSTOP)
    lost = obs.until(lambda: obs.event('agent_lost', vehicle='uav_2'), 30,
                     'uav_2 to be declared lost')
    assert lost['reason'] == 'heartbeat'
    obs.until(lambda: obs.event('replan', reason='agent_lost'), 120, 'the re-plan')
    t_lost = lost['t']
    obs.until(lambda: obs.clock and obs.clock[-1] > t_lost + 5 or not child.running(), 60,
              'the team to go on without it')
    os.killpg(pids['uav_2'], signal.SIGCONT)
    back = obs.until(lambda: obs.event('agent_rejoined', vehicle='uav_2'), 60,
                     'uav_2 to rejoin')
    assert back['t'] > t_lost
    replan = obs.until(lambda: obs.event('replan', reason='agent_rejoined'), 120,
                       'the re-plan with it')
    assert 'uav_2' in replan['vehicles'] and replan['t'] == back['t']
    # it steps again: its heartbeat's step goes past the rejoin
    k_back = round(back['t'] - 8000.0)
    obs.until(lambda: any(k is not None and k > k_back + 10
                          for _, _, k, _ in obs.history['uav_2']), 60, 'uav_2 to step again')
    obs.until(lambda: obs.clock and obs.clock[-1] > back['t'] + 60 or not child.running(), 120,
              'the search to go on')
    assert child.running(), child.describe()
    assert [e['vehicle'] for e in obs.events if e['type'] == 'agent_lost'] == ['uav_2']
    assert len([e for e in obs.events if e['type'] == 'agent_rejoined']) == 1
    _one_interceptor_per_track(obs.events)
    child.signal_group(signal.SIGINT)
    assert child.wait_exit(15) == 130, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)


# ------------------------------------------------------------------------------- bad messages
class _Garbage:
    """Publishes malformed messages on every topic the team's nodes subscribe to: broken
    JSON, NaN, vehicles outside the team, messages in another frame or with bad values,
    and a clock that goes back.  Attachments are stamped with the current step, the worst
    case: accepted, they would take the place of the real ones."""

    def __init__(self, node, names):
        from diagnostic_msgs.msg import DiagnosticStatus
        from nav_msgs.msg import Odometry, Path
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from wisar_msgs_py import topics as T
        self.T, self.names = T, names
        self.node = node
        self.strings = [node.create_publisher(String, topic, qos.profile())
                        for topic, qos in ((T.OBSERVATIONS, T.QOS_STEP),
                                           (T.COMMANDS, T.QOS_STEP),
                                           (T.REPORTS, T.QOS_REPORTS_SUB),
                                           (T.EVENTS, T.QOS_EVENTS))]
        self.odoms = [node.create_publisher(Odometry, T.vehicle_topic(n, topic),
                                            T.QOS_STEP.profile())
                      for n in names for topic in (T.DETECTIONS, T.TARGET, T.SIGHTINGS)]
        self.paths = [node.create_publisher(Path, T.vehicle_topic(n, T.PLAN),
                                            T.QOS_STEP.profile()) for n in names]
        self.beats = [node.create_publisher(DiagnosticStatus, T.heartbeat_topic(n),
                                            T.QOS_HEARTBEAT.profile())
                      for n in names + ['coordinator', 'world']]
        self.clock = node.create_publisher(Clock, T.CLOCK, T.QOS_CLOCK_PUB.profile())
        self.sent = 0

    def burst(self, t_s):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from wisar_msgs_py import conversions as C
        from wisar_msgs_py.mission import Sighting
        from wisar_msgs_py.types import Trajectory
        ns = C.stamp_ns(t_s)
        texts = ['{"k": ', 'NaN', '[1, 2]',
                 f'{{"type": "observations", "stamp_ns": {ns}, "k": 3, "t": NaN, "obs": {{}}}}',
                 C.dumps({'type': 'observations', 'stamp_ns': ns, 'k': 3, 't': t_s,
                          'obs': {'uav_99': {'n_odom': 0}}}),
                 C.dumps({'type': 'commands', 'stamp_ns': ns, 'k': 3, 't': t_s, 'done': True,
                          'lost': ['ugv_77'], 'commands': [], 'attach': {}}),
                 C.dumps({'type': 'report', 'stamp_ns': ns, 'vehicle': 'uav_99', 'k': 3,
                          't': t_s, 'position': [0, 0], 'next_position': [0, 0],
                          'n_odom': 0}),
                 '{"t": 8000, "type": "search_end", "vehicle": "uav_99"}',
                 '{"t": 8000, "type": "teleport"}']
        for pub in self.strings:
            for text in texts:
                pub.publish(String(data=text))
        for pub in self.odoms:
            for s, frame in ((Sighting((float('nan'), 0.0), (0.0, 0.0)), 'map'),
                             (Sighting((1.0, 2.0), (0.0, float('inf'))), 'map'),
                             (Sighting((1.0, 2.0), (0.0, 0.0)), 'odom')):
                pub.publish(C.sighting_to_odometry(s, t_s, frame_id=frame))
        for pub in self.paths:
            bad = C.trajectory_to_path(Trajectory([t_s, t_s + 10], [[0, 0], [float('nan'), 1]]),
                                       stamp_s=t_s)
            pub.publish(bad)
            other = C.trajectory_to_path(Trajectory([t_s, t_s + 10], [[0, 0], [5, 1]]),
                                         stamp_s=t_s)
            other.header.frame_id = 'odom'
            pub.publish(other)
        for pub, name in zip(self.beats, self.names + ['coordinator', 'world']):
            pub.publish(DiagnosticStatus(name='uav_99', message='running',
                                         values=[KeyValue(key='ready', value='true')]))
            pub.publish(DiagnosticStatus(name=name, message='running',
                                         values=[KeyValue(key='k', value='NaN')]))
        self.clock.publish(Clock())  # time 0: far in the past
        self.sent += 1


def test_bad_messages_on_every_topic_are_dropped_and_change_nothing(procs, tmp_path, ros_node,
                                                                   ros_executor):
    ref = _engine_events(FIND_SEED)
    obs = Observer(ros_node, ros_executor)
    names = [f'uav_{i}' for i in range(1, 4)] + [f'ugv_{i}' for i in range(1, 11)]
    junk = _Garbage(obs.node, names)
    child, run_dir, out = _run(procs, tmp_path, '--seed', str(FIND_SEED))
    obs.until(lambda: obs.clock or not child.running(), START_S, 'the first step')
    next_burst = 0.0
    while child.running():  # a burst on every topic twice a second, to the end of the search
        if time.monotonic() >= next_burst:
            junk.burst(obs.clock[-1])
            next_burst = time.monotonic() + 0.5
        ros_executor.spin_once(timeout_sec=0.05)
    assert child.wait_exit(30) == 0, child.describe()
    assert junk.sent >= 2
    s = teamproc.summary(out)
    assert s['status'] == 'completed' and s['reason'] == 'found'
    assert set(s['exit_codes'].values()) == {0}, s['exit_codes']
    assert s['events'] == [e.to_dict() for e in ref]  # nothing the garbage said counted
    assert s['bad_events'] > 0
    # every node dropped what reached it, with a throttled warning, and none crashed
    for node in ['world', 'coordinator'] + names:
        log = (run_dir / f'{node}.log').read_text()
        assert 'dropped' in log, node
        assert 'Traceback' not in log, (node, log[-2000:])
        # throttled: at most one line per kind of bad message every 5 s
        kinds = 8  # observation, commands, report, detection, plan, target, sighting, heartbeat
        assert log.count('dropped') <= kinds * (s['wall_s'] / 5.0 + 1), node
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


# ------------------------------------------------------------------------------- clues
def test_clue_over_ros_gives_the_engines_event_log(procs, tmp_path):
    """A scenario with a clue: the coordinator re-plans the team on the clue's curves at the
    clue's step, over ROS exactly as in the headless engine."""
    from importlib import resources
    text = (resources.files('wisar_msgs_py') / 'data' / 'example1.yaml').read_text()
    scenario = tmp_path / 'example1_clue.yaml'
    scenario.write_text(text.rstrip('\n') + '\nclues:\n'
                        '  - {t_s: 8040, position: [300, -500], age_s: 600}\n')
    ref = _engine_events(FIND_SEED, str(scenario))
    assert 'clue' in [e.type for e in ref], 'precondition: the clue comes before the end'
    child, run_dir, out = _run(procs, tmp_path, '--scenario', str(scenario), '--seed',
                               str(FIND_SEED))
    assert child.wait_exit(START_S + 600) == 0, child.describe()
    s = teamproc.summary(out)
    assert s['status'] == 'completed'
    assert s['events'] == [e.to_dict() for e in ref]
    assert s['events'][-1]['reason'] == ('found' if ref[-2].type == 'found' else 'time_up')
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))
