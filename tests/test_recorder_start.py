"""How a recorded team starts: the recorder first, the team once its subscriptions exist
(``run_team.sh --record``), and the Fast DDS profiles file that shortens the latched
writers' heartbeat period (wisar_msgs_py.fastdds) for every run.

The profiles are checked as a document and by Fast DDS itself (a process that loads the file
and makes the publishers names no parse error); the start by real runs with faults injected
into the recorder (tests/faults/sitecustomize.py).  That the team's processes start after
the recorder subscribed is checked on the full recorded run of tests/test_record.py.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

import rosproc
import teamproc
from wisar_msgs_py import topics as T
from wisar_msgs_py.fastdds import PROFILES_ENV, latched_profiles_xml, latched_topics

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
TEAM = ['uav_1', 'uav_2', 'ugv_1']


def _profiles(text):
    root = ET.fromstring(text)
    out = {}
    for p in root.iter(NS + 'publisher'):
        hb = p.find(f'{NS}times/{NS}heartbeatPeriod')
        out[p.get('profile_name')] = (int(hb.find(NS + 'sec').text),
                                      int(hb.find(NS + 'nanosec').text))
    return out


# ------------------------------------------------------------------------------ the profiles
def test_profiles_name_each_latched_topic_once_with_its_heartbeat_period():
    names = latched_topics(T.team_topics(TEAM))
    # every topic that a latecomer must get, and none of the streams
    assert set(names) == ({T.OBSTACLES, T.TREE_COVER, T.ELEVATION, T.ELEVATION_M,
                           T.ISO_CURVES, T.EVENTS} | {T.vehicle_topic(v, T.PATH) for v in TEAM})
    assert T.ORIGIN in latched_topics(T.team_topics(TEAM, geo=True))
    got = _profiles(latched_profiles_xml(names + names[:2], 0.1))
    assert list(got) == names
    assert set(got.values()) == {(0, 100_000_000)}
    assert set(_profiles(latched_profiles_xml(['/a'], 1.25)).values()) == {(1, 250_000_000)}
    assert set(_profiles(latched_profiles_xml(['/a'], 2.9999999999)).values()) == {(3, 0)}


def test_profiles_quote_the_topic_names():
    got = _profiles(latched_profiles_xml(['/a"b<c>&d']))
    assert list(got) == ['/a"b<c>&d']


@pytest.mark.parametrize('bad, key', [(0, 'period_s'), (-1.0, 'period_s'),
                                      (float('nan'), 'period_s'), ('0.1', 'period_s')])
def test_a_bad_period_is_refused(bad, key):
    with pytest.raises(ValueError, match=f'^{key}: must be a positive number of seconds'):
        latched_profiles_xml(['/a'], bad)


def test_a_relative_topic_name_is_refused():
    with pytest.raises(ValueError, match='^topics: a fully qualified topic name is needed'):
        latched_profiles_xml(['world/obstacles'])


def test_the_team_env_writes_the_profiles_unless_one_is_named(tmp_path):
    from wisar_sim.team import child_env
    env = child_env({'ROS_LOCALHOST_ONLY': '1', 'X': 'y'}, tmp_path, TEAM)
    assert env['X'] == 'y' and 'ROS_LOCALHOST_ONLY' not in env
    assert env[PROFILES_ENV] == str(tmp_path / 'fastdds_profiles.xml')
    assert list(_profiles((tmp_path / 'fastdds_profiles.xml').read_text())) == \
        latched_topics(T.team_topics(TEAM))
    # a user's own profiles file is kept, and nothing is written
    (tmp_path / 'fastdds_profiles.xml').unlink()
    env = child_env({PROFILES_ENV: '/somewhere/mine.xml'}, tmp_path, TEAM)
    assert env[PROFILES_ENV] == '/somewhere/mine.xml'
    assert not (tmp_path / 'fastdds_profiles.xml').exists()


_LOAD = '''
import sys, rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('profiles_check', start_parameter_services=False)
for name in sys.argv[1:]:
    node.create_publisher(String, name, QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
print('made', len(sys.argv) - 1, flush=True)
node.destroy_node()
rclpy.shutdown()
'''


@pytest.mark.ros
def test_fast_dds_parses_the_profiles(tmp_path):
    """Fast DDS reads the file when the process's first participant is made, and names any
    element it does not know (a misspelt one is refused, with its whole profile)."""
    names = latched_topics(T.team_topics(TEAM, geo=True))
    path = tmp_path / 'profiles.xml'
    path.write_text(latched_profiles_xml(names))
    env = rosproc.child_env({PROFILES_ENV: str(path)})
    out = subprocess.run([sys.executable, '-c', _LOAD, *names], env=env, capture_output=True,
                         text=True, timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode == 0 and f'made {len(names)}' in out.stdout, text
    assert 'XMLPARSER' not in text and 'Error' not in text, text


# ------------------------------------------------------------------------------ the start
def _run(procs, tmp_path, action):
    """A recorded run whose recorder meets ``action`` (raise, hang) while it subscribes."""
    run_dir, out = tmp_path / 'run', tmp_path / 'summary.json'
    fault = {'node': 'recorder', 'at': 'wisar_sim.recorder_node:RecorderNode._subscribe',
             'action': action}
    child = procs.spawn([teamproc.RUN_TEAM, '--seed', '1', '--log-dir', str(run_dir),
                         '--summary', str(out), '--record', str(tmp_path / 'bag')],
                        extra_env=teamproc.fault_env(fault))
    return child, run_dir, out


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorder_that_fails_before_subscribing_fails_the_start(procs, tmp_path):
    child, run_dir, out = _run(procs, tmp_path, 'raise')
    assert child.wait_exit(teamproc.START_S) == 1, child.describe()
    assert 'run_team: the recorder node exited with code 1: RuntimeError: injected fault' \
        in child.stderr(), child.describe()
    assert 'recorder exited before subscribing' in child.stdout(), child.describe()
    s = teamproc.summary(out)
    assert s['status'] == 'failed' and s['failure']['node'] == 'recorder'
    assert s['recorder_subscribed_s'] is None
    assert set(s['started_s']) == {'recorder'}, s['started_s']  # no team to stop again
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))


@pytest.mark.ros
@pytest.mark.slow
def test_sigterm_while_the_team_waits_for_the_recorder_leaves_nothing_behind(procs, tmp_path):
    child, run_dir, out = _run(procs, tmp_path, 'hang')
    rosproc.wait_for(lambda: 'recorder' in teamproc.pids(run_dir) or not child.running(), 60,
                     'the recorder to be started')
    pids = teamproc.pids(run_dir)
    assert set(pids) == {'recorder'}, pids  # the team waits for it
    time.sleep(3)  # not a synchronisation: it can never subscribe (the fault)
    assert set(teamproc.pids(run_dir)) == {'recorder'}
    child.signal_group(signal.SIGTERM)
    assert child.wait_exit(15) == 143, child.describe()
    s = teamproc.summary(out)
    assert s['status'] == 'interrupted' and set(s['started_s']) == {'recorder'}, s
    teamproc.assert_nothing_left(run_dir, pids)
