"""Smoke tests: real rclpy over Fast DDS between separate processes, and the harness itself."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import signal
import socket
import sys

import pytest

import rosproc

POSE = {
    'header': {'stamp': {'sec': 42, 'nanosec': 500}, 'frame_id': 'map'},
    'pose': {'position': {'x': 1.5, 'y': -2.0, 'z': 30.0},
             'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
}


def pose_publisher(procs, topic):
    spec = {'node': 'smoke_pose_publisher',
            'topics': [{'topic': topic, 'type': 'geometry_msgs/msg/PoseStamped',
                        'fields': POSE, 'rate_hz': 10.0}]}
    child = procs.spawn([rosproc.PYTHON, rosproc.THIS_FILE, 'pub', json.dumps(spec)],
                        name='pose-publisher')
    rosproc.wait_for(lambda: 'READY' in child.stdout() or not child.running(), 30,
                     'the publisher to start')
    assert child.running(), child.describe()
    return child


@pytest.mark.ros
def test_pose_stamped_goes_from_one_child_to_another(procs):
    publisher = pose_publisher(procs, '/smoke/pose')
    subscriber = procs.spawn([rosproc.PYTHON, rosproc.THIS_FILE, 'sub', '/smoke/pose',
                              'geometry_msgs/msg/PoseStamped'], name='pose-subscriber')
    assert subscriber.wait_exit(30) == 0, subscriber.describe()
    received = json.loads(subscriber.stdout().splitlines()[-1])
    assert received['header'] == {'stamp': {'sec': 42, 'nanosec': 500}, 'frame_id': 'map'}
    assert received['pose']['position'] == {'x': 1.5, 'y': -2.0, 'z': 30.0}
    assert received['pose']['orientation']['w'] == 1.0
    assert publisher.running(), publisher.describe()


@pytest.mark.ros
def test_test_process_receives_pose_from_child(procs, ros_node, ros_executor):
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    received = []
    node = ros_node('smoke_listener')
    node.create_subscription(PoseStamped, '/smoke/pose_in', received.append,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    pose_publisher(procs, '/smoke/pose_in')
    msg = rosproc.spin_until(ros_executor, lambda: received and received[0], 30,
                             'a PoseStamped from the child')
    assert msg.header.frame_id == 'map'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (42, 500)
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (1.5, -2.0, 30.0)


# ---------------------------------------------------------------------------------- harness

def test_session_holds_its_domain_id(ros_domain_id):
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain_id)
    assert 1 <= ros_domain_id <= 100
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert 'ROS_LOCALHOST_ONLY' not in os.environ
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        with pytest.raises(OSError) as error:
            probe.bind(('127.0.0.1', rosproc.DOMAIN_PORT_BASE + ros_domain_id))
        assert error.value.errno == errno.EADDRINUSE
    finally:
        probe.close()


def test_reserve_domain_id_skips_taken_ids(ros_domain_id):
    # our own id is taken, so asking for it or a free one must return the free one
    domain_id, sock = rosproc.reserve_domain_id(ids=[ros_domain_id] + [
        i for i in rosproc.DOMAIN_IDS if i != ros_domain_id])
    try:
        assert domain_id != ros_domain_id
    finally:
        sock.close()
    with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID'):
        rosproc.reserve_domain_id(ids=[ros_domain_id])


def test_ros_env_puts_venv_first(ros_env):
    assert ros_env['PATH'].split(os.pathsep)[0] == str(rosproc.VENV_BIN)
    assert ros_env['PYTHONUNBUFFERED'] == '1'
    assert ros_env['ROS_DOMAIN_ID'] == os.environ['ROS_DOMAIN_ID']


def test_wait_for_names_what_it_waited_for():
    with pytest.raises(AssertionError, match='the kettle to boil'):
        rosproc.wait_for(lambda: False, 0.05, 'the kettle to boil')
    assert rosproc.wait_for(lambda: 'value', 1.0, 'anything') == 'value'


def test_stop_escalates_to_sigkill_for_the_whole_group(tmp_path):
    # a child that ignores SIGINT and SIGTERM and has a grandchild in its group doing the same
    code = ('import signal, subprocess, sys, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
            'subprocess.Popen(["sleep", "600"])\n'
            'print("READY", flush=True)\n'
            'time.sleep(600)\n')
    spawner = rosproc.Spawner(tmp_path)
    child = spawner.spawn([sys.executable, '-c', code], name='stubborn')
    rosproc.wait_for(lambda: 'READY' in child.stdout(), 20, 'the stubborn child to start')
    rosproc.wait_for(lambda: len(rosproc.live_group_members(child.pid)) == 2, 10,
                     'the grandchild to start')
    used = rosproc.stop_process_group(child.popen, sigint_s=0.3, sigterm_s=0.3)
    assert used == 'SIGKILL'
    assert child.returncode == -signal.SIGKILL
    assert rosproc.live_group_members(child.pid) == []


def test_stop_uses_sigint_first(tmp_path):
    code = 'import time\nprint("READY", flush=True)\ntime.sleep(600)\n'
    spawner = rosproc.Spawner(tmp_path)
    child = spawner.spawn([sys.executable, '-c', code], name='polite')
    rosproc.wait_for(lambda: 'READY' in child.stdout(), 20, 'the child to start')
    assert spawner.stop_all() == []
    assert child.stopped_with == 'SIGINT'
    assert child.returncode not in (None, -signal.SIGKILL, -signal.SIGTERM)


def test_team_stop_waits_for_a_slow_clean_stop_then_escalates(tmp_path):
    """The supervisor's stop (wisar_sim.team.stop_children): a node whose clean stop takes
    3 s (a loaded machine: the team's stop was measured at 1 s on idle cores) ends on its
    SIGINT; one that ignores SIGINT needs SIGTERM, one that ignores both SIGKILL; all reaped."""
    from wisar_sim import team
    ready = 'print("READY", flush=True)\ntime.sleep(600)\n'
    codes = {
        'slow': 'import signal, sys, time\n'
                'def stop(*_):\n    time.sleep(3.0)\n    sys.exit(0)\n'
                'signal.signal(signal.SIGINT, stop)\n' + ready,
        'stubborn': 'import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n' + ready,
        'deaf': 'import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n' + ready,
    }
    children = [team.Child(name, [sys.executable, '-c', code], tmp_path / f'{name}.log',
                           dict(os.environ)) for name, code in codes.items()]
    rosproc.wait_for(lambda: all('READY' in c.log_path.read_text() for c in children), 30,
                     'the three children to start')
    took = {}
    used = team.stop_children(children, took=took)
    assert used == {'slow': 'SIGINT', 'stubborn': 'SIGTERM', 'deaf': 'SIGKILL'}, (used, took)
    assert [c.returncode for c in children] == [0, -signal.SIGTERM, -signal.SIGKILL]
    assert all(not c.group_alive() for c in children)
    # the grace grows with the processes that share the cores
    assert team.sigint_grace_s(15, cores=2) == team.SIGINT_GRACE_S
    assert team.sigint_grace_s(40, cores=2) == pytest.approx(40 * team.STOP_CPU_S / 2)
    assert team.stop_budget_s(3, cores=2) == pytest.approx(
        team.SIGINT_GRACE_S + team.SIGTERM_GRACE_S + team.SIGKILL_WAIT_S)
    # the harness waits longer than that before it escalates on a run_team left running
    import inspect
    harness = inspect.signature(rosproc.stop_process_group).parameters['sigint_s'].default
    assert harness > team.stop_budget_s(20, cores=2)


def test_shm_janitor_removes_only_new_unused_fastdds_files():
    if not os.path.isdir('/dev/shm'):
        pytest.skip('no /dev/shm')
    tag = f'fastrtps_wisartest{os.getpid()}'
    unused, held = f'/dev/shm/{tag}a', f'/dev/shm/{tag}b'
    janitor = rosproc.ShmJanitor()
    for path in (unused, held):
        open(path, 'w').close()
    keep_open = open(held)  # noqa: SIM115 -- held open across clean()
    try:
        fcntl.flock(keep_open.fileno(), fcntl.LOCK_EX)
        info = os.stat(held)
        assert f'{os.major(info.st_dev):02x}:{os.minor(info.st_dev):02x}:{info.st_ino}' \
            in rosproc._locked_inodes()
        removed = janitor.clean()
        assert f'{tag}a' in removed
        assert f'{tag}b' not in removed
        assert not os.path.exists(unused)
        assert os.path.exists(held)
    finally:
        keep_open.close()
        for path in (unused, held):
            if os.path.exists(path):
                os.unlink(path)
