"""What the multi-process team tests share: starting ``scripts/run_team.sh``, the run's
processes, and an observer node that watches events, the clock and heartbeats.

Import it from a test module under ``tests/`` as ``import teamproc``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import rosproc

RUN_TEAM = str(rosproc.REPO_ROOT / 'scripts' / 'run_team.sh')
SEED = 32  # example1 with this mission seed: uav_1 finds the true target early (the test checks)
START_S = 150  # deadline for 15 nodes to come up (and plan) on a loaded 2-core machine


def run_team(procs, run_dir: Path, *args, name='run_team'):
    return procs.spawn([RUN_TEAM, '--log-dir', str(run_dir), *args], name=name)


def pids(run_dir: Path) -> dict:
    p = run_dir / 'pids.json'
    return json.loads(p.read_text()) if p.is_file() else {}


def processes_of(run_dir: Path) -> list:
    """Live (non-zombie) processes started for this run: their command lines name its
    params files."""
    key = str(run_dir).encode()
    out = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                cmd = f.read()
            with open(f'/proc/{entry}/stat', 'rb') as f:
                state = f.read().decode(errors='replace').rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if key in cmd and b'params.yaml' in cmd and state not in ('Z', 'X'):
            out.append(int(entry))
    return out


def proc_state(pid: int):
    try:
        with open(f'/proc/{pid}/stat', 'rb') as f:
            return f.read().decode(errors='replace').rsplit(')', 1)[1].split()[0]
    except OSError:
        return None


def assert_nothing_left(run_dir: Path, pids: dict):
    """Every process of the run is gone: none running, none a zombie."""
    assert pids, 'the supervisor wrote no pids.json'
    left = processes_of(run_dir)
    assert not left, f'processes left behind: {left}'
    states = {name: proc_state(pid) for name, pid in pids.items()}
    assert all(st is None for st in states.values()), f'left behind: {states}'


class Observer:
    """An rclpy node in the test process watching the run: events, clock, heartbeats."""

    def __init__(self, ros_node, ros_executor):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from wisar_msgs_py import conversions as C
        from wisar_msgs_py import topics as T
        self.executor = ros_executor
        self.node = ros_node('team_observer', start_parameter_services=False)
        self.events, self.clock, self.states = [], [], {}
        self.history: dict = {}
        self.steps: dict = {}
        def on_event(m):
            try:
                self.events.append(C.string_to_event(m).to_dict())
            except C.MessageError:
                pass  # a test's own garbage

        self.node.create_subscription(String, T.EVENTS, on_event, T.QOS_EVENTS.profile())
        self.node.create_subscription(Clock, T.CLOCK,
                                      lambda m: self.clock.append(C.from_stamp(m.clock)),
                                      T.QOS_CLOCK_SUB.profile())
        self._hb = C.heartbeat_info
        self.T = T

    def watch_heartbeat(self, name):
        """Follow ``name``'s heartbeat: ``states[name]`` its latest state, ``history[name]``
        every ``(monotonic time, state, k, busy)`` received."""
        import time
        from diagnostic_msgs.msg import DiagnosticStatus
        self.history.setdefault(name, [])

        def on_beat(m, n=name):
            info = self._hb(m)
            self.states[n] = info['state']
            self.history[n].append((time.monotonic(), info['state'], info['k'], info['busy']))

        self.node.create_subscription(DiagnosticStatus, self.T.heartbeat_topic(name), on_beat,
                                      self.T.QOS_HEARTBEAT.profile())

    def watch_steps(self):
        """Record the step ``k`` of every observation record, report and command batch
        (``steps[topic]``: a list of ``(monotonic time, k)``)."""
        import time
        from std_msgs.msg import String
        from wisar_msgs_py import conversions as C
        T = self.T
        for topic, qos in ((T.OBSERVATIONS, T.QOS_STEP), (T.COMMANDS, T.QOS_STEP),
                           (T.REPORTS, T.QOS_REPORTS_SUB)):
            self.steps[topic] = []
            self.node.create_subscription(
                String, topic,
                lambda m, tp=topic: self.steps[tp].append((time.monotonic(),
                                                           C.loads(m.data)['k'])),
                qos.profile())

    def until(self, predicate, timeout_s, what):
        return rosproc.spin_until(self.executor, predicate, timeout_s, what)

    def until_exit(self, child, timeout_s) -> int:
        """Wait for ``child`` to exit, spinning (so that what the run says meanwhile is
        heard); its exit code."""
        self.until(lambda: not child.running(), timeout_s, f'{child.name} to exit\n'
                   f'{child.describe()}')
        return child.returncode

    def event(self, type_, **fields):
        for e in self.events:
            if e['type'] == type_ and all(e.get(k) == v for k, v in fields.items()):
                return e
        return None


FAULTS_DIR = Path(__file__).resolve().parent / 'faults'


def fault_env(*faults: dict) -> dict:
    """Environment for a run with injected faults (tests/faults/sitecustomize.py)."""
    old = os.environ.get('PYTHONPATH', '')
    return {'PYTHONPATH': str(FAULTS_DIR) + (os.pathsep + old if old else ''),
            'WISAR_TEST_FAULTS': json.dumps(list(faults))}


def summary(path: Path) -> dict:
    return json.loads(Path(path).read_text())
