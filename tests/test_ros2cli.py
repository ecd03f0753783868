"""scripts/ros2 and wisar_msgs_py.ros2cli: byte-exact `ros2 topic echo` output and exit codes.

The golden files in tests/golden/ were written from ros2cli 0.32's and rosidl_runtime_py's
rules and PyYAML's emitter rules (block style, nested mappings indented by 2, a sequence under a
mapping key not indented, floats as repr with '.0' added before an exponent, '.inf', quoted
'...'), not by running this implementation: they are what real ros2cli prints for these
messages.

Two tiers here: pure conversion tests (no ROS graph), and multi-process tests in which one child
publishes (tests/rosproc.py pub) and scripts/ros2 runs as other children.
"""

from __future__ import annotations

import json
import math
import re
import signal
import warnings
from pathlib import Path

import pytest

import rosproc
from wisar_msgs_py import ros2cli

GOLDEN = Path(__file__).parent / 'golden'
STAMP = 1700000000


def golden(name: str) -> str:
    return (GOLDEN / name).read_text(encoding='utf-8')


# ------------------------------------------------------------------------------- test data

def _covariance(entries):
    values = [0.0] * 36
    for index, value in entries.items():
        values[index] = value
    return values


ODOMETRY = {
    'header': {'stamp': {'sec': STAMP, 'nanosec': 250000000}, 'frame_id': 'map'},
    'child_frame_id': 'uav_1/base_link',
    'pose': {
        'pose': {'position': {'x': 12.5, 'y': -3.25, 'z': 100.0},
                 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.3826834323650898,
                                 'w': 0.9238795325112867}},
        'covariance': _covariance({0: 0.25, 1: -0.05, 2: 1e-05, 6: -0.05, 7: 0.25, 14: 4.0,
                                   21: 0.001, 28: 0.001, 35: 0.01}),
    },
    'twist': {
        'twist': {'linear': {'x': 1.5, 'y': 0.0, 'z': -0.125},
                  'angular': {'x': 0.0, 'y': 0.0, 'z': 0.1}},
        'covariance': _covariance({0: math.inf, 7: 1e20, 35: -1.5e-07}),
    },
}

PATH = {
    'header': {'stamp': {'sec': STAMP, 'nanosec': 0}, 'frame_id': 'map'},
    'poses': [{'header': {'stamp': {'sec': STAMP + i, 'nanosec': 0}, 'frame_id': 'map'},
               'pose': {'position': {'x': i * 0.5, 'y': 100.0 - i, 'z': 30.0},
                        'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}}
              for i in range(200)],
}

OCCUPANCY_GRID = {
    'header': {'stamp': {'sec': STAMP, 'nanosec': 0}, 'frame_id': 'map'},
    'info': {'map_load_time': {'sec': STAMP, 'nanosec': 0}, 'resolution': 0.05,
             'width': 3, 'height': 2,
             'origin': {'position': {'x': -10.0, 'y': -20.0, 'z': 0.0},
                        'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}},
    'data': [0, 100, -1, 50, 0, 0],
}

PUBLISHER_SPEC = {
    'node': 'wisar_test_publisher',
    'topics': [
        {'topic': '/wisar_test/odom', 'type': 'nav_msgs/msg/Odometry', 'fields': ODOMETRY,
         'rate_hz': 10.0},
        {'topic': '/wisar_test/path', 'type': 'nav_msgs/msg/Path', 'fields': PATH,
         'rate_hz': 5.0},
        # latched: published once, before any echo starts
        {'topic': '/wisar_test/map', 'type': 'nav_msgs/msg/OccupancyGrid',
         'fields': OCCUPANCY_GRID, 'rate_hz': 0, 'durability': 'transient_local', 'depth': 1},
        # only `topic info` looks at this one, so its subscription count stays 0
        {'topic': '/wisar_test/status', 'type': 'std_msgs/msg/String',
         'fields': {'data': 'idle'}, 'rate_hz': 2.0, 'depth': 7},
    ],
}

#: generous discovery deadline for commands that must find a publisher (they return early)
FIND = ['--spin-time', '30']

#: name -> scripts/ros2 arguments; all are started together once per module
CLI_RUNS = {
    'odom': ['topic', 'echo', '/wisar_test/odom', '--once', *FIND],
    'odom_typed': ['topic', 'echo', '/wisar_test/odom', 'nav_msgs/msg/Odometry', '--once',
                   *FIND],
    'odom_no_arr_no_str': ['topic', 'echo', '/wisar_test/odom', '--once', '--no-arr',
                           '--no-str', *FIND],
    'field_position': ['topic', 'echo', '/wisar_test/odom', '--once', '--field',
                       'pose.pose.position', *FIND],
    'field_frame_id': ['topic', 'echo', '/wisar_test/odom', '--once', '--field',
                       'header.frame_id', *FIND],
    'field_stamp_sec': ['topic', 'echo', '/wisar_test/odom', '--once', '--field',
                        'header.stamp.sec', *FIND],
    'path': ['topic', 'echo', '/wisar_test/path', '--once', *FIND],
    'path_full': ['topic', 'echo', '/wisar_test/path', '--once', '-f', *FIND],
    'path_no_arr': ['topic', 'echo', '/wisar_test/path', '--once', '--no-arr', *FIND],
    'map_latched': ['topic', 'echo', '/wisar_test/map', '--once', *FIND],
    'unknown_topic': ['topic', 'echo', '/wisar_test/nowhere', '--once', '--timeout', '1',
                      '--spin-time', '1'],
    # a topic nobody publishes, type given: --timeout ends the wait for a message, exit 0
    'timeout_silent': ['topic', 'echo', '/wisar_test/silent', 'std_msgs/msg/String', '--once',
                       '--timeout', '1', '--spin-time', '0.5'],
    'bad_type': ['topic', 'echo', '/wisar_test/odom', 'nav_msgs/msg/NoSuchType', '--once'],
    'bad_type_syntax': ['topic', 'echo', '/wisar_test/odom', 'not_a_type', '--once'],
    'bad_field': ['topic', 'echo', '/wisar_test/odom', '--once', '--field', 'pose.nope',
                  *FIND],
    'info': ['topic', 'info', '/wisar_test/status', *FIND],
    'info_verbose': ['topic', 'info', '/wisar_test/status', '-v', *FIND],
    'info_unknown': ['topic', 'info', '/wisar_test/nowhere', '--spin-time', '1'],
}
MAX_PARALLEL = 6
RUN_DEADLINE_S = 60
#: Times a command still running at the deadline is stopped and run again.  Fast DDS on this
#: shared VM has been seen, in an occasional suite, to leave one `echo` (of the publisher's
#: topic, type given) without a message for the whole minute: discovery with the publisher
#: never completed.  A second run starts a fresh participant; a command that hangs twice
#: fails the module.
RUN_RETRIES = 1


@pytest.fixture(scope='module')
def publisher(module_procs):
    child = module_procs.spawn(
        [rosproc.PYTHON, rosproc.THIS_FILE, 'pub', json.dumps(PUBLISHER_SPEC)],
        name='test-publisher')
    rosproc.wait_for(lambda: 'READY' in child.stdout() or not child.running(), 60,
                     'the test publisher to start')
    assert child.running(), child.describe()
    return child


@pytest.fixture(scope='module')
def hz_run(module_procs, publisher):
    """`topic hz` runs alongside the echo batch; its test reads it and stops it."""
    return module_procs.spawn([rosproc.ROS2, 'topic', 'hz', '/wisar_test/odom', '--window',
                               '5', *FIND], name='hz')


@pytest.fixture(scope='module')
def cli(module_procs, publisher, hz_run):
    """Run every CLI_RUNS command (a few at a time) to completion; name -> finished Child."""
    pending = list(CLI_RUNS.items())
    running, done, tries = {}, {}, {}
    while pending or running:
        while pending and len(running) < MAX_PARALLEL:
            name, args = pending.pop(0)
            tries[name] = tries.get(name, 0) + 1
            running[name] = module_procs.spawn([rosproc.ROS2, *args],
                                               name=f'ros2-{name}-{tries[name]}')

        def someone_finished():
            return [name for name, child in running.items() if not child.running()]

        try:
            ended = rosproc.wait_for(someone_finished, RUN_DEADLINE_S,
                                     f'one of {sorted(running)} to exit')
        except AssertionError:
            stuck = sorted(running)
            if any(tries[name] > RUN_RETRIES for name in stuck):
                raise
            for name in stuck:  # stopped as Ctrl-C would, then run again
                child = running.pop(name)
                warnings.warn(f'{name} still running after {RUN_DEADLINE_S} s: run again\n'
                              f'{child.describe()}')
                child.signal_group(signal.SIGINT)
                child.wait_exit(10.0)
                pending.append((name, CLI_RUNS[name]))
            continue
        for name in ended:
            done[name] = running.pop(name)
    return done


def finished(cli, name, rc=0):
    child = cli[name]
    assert child.returncode == rc, child.describe()
    assert 'Traceback' not in child.stderr(), child.describe()
    return child


# ------------------------------------------------------------------- golden echo, via ROS

@pytest.mark.ros
@pytest.mark.parametrize('run, golden_file', [
    ('odom', 'odometry.txt'),
    ('odom_typed', 'odometry.txt'),
    ('odom_no_arr_no_str', 'odometry_no_arr_no_str.txt'),
    ('field_position', 'odometry_field_position.txt'),
    ('field_frame_id', 'odometry_field_frame_id.txt'),
    ('field_stamp_sec', 'odometry_field_stamp_sec.txt'),
    ('path', 'path_truncated.txt'),
    ('path_full', 'path_full_length.txt'),
    ('path_no_arr', 'path_no_arr.txt'),
    ('map_latched', 'occupancy_grid_latched.txt'),
])
def test_echo_once_prints_golden_bytes(cli, run, golden_file):
    child = finished(cli, run)
    assert child.stdout_bytes().decode('utf-8') == golden(golden_file)


def test_golden_path_files_have_the_expected_shape():
    # independent of the implementation: 6 header lines, 15 lines a pose, then '...' / '---'
    truncated = golden('path_truncated.txt').splitlines()
    full = golden('path_full_length.txt').splitlines()
    assert len(truncated) == 6 + 128 * 15 + 2 and truncated[-2:] == ["- '...'", '---']
    assert len(full) == 6 + 200 * 15 + 1 and "- '...'" not in full
    assert full[-16:-12] == ['- header:', '    stamp:', f'      sec: {STAMP + 199}',
                             '      nanosec: 0']


@pytest.mark.ros
def test_echo_unknown_topic_says_so_and_exits_1(cli):
    child = finished(cli, 'unknown_topic', rc=1)
    assert child.stdout() == ('WARNING: topic [/wisar_test/nowhere] does not appear to be '
                              'published yet\n')
    assert 'Could not determine the type for the passed topic' in child.stderr().splitlines()


@pytest.mark.ros
@pytest.mark.parametrize('run', ['bad_type', 'bad_type_syntax'])
def test_echo_bad_type_exits_1(cli, run):
    child = finished(cli, run, rc=1)
    assert child.stdout() == ''
    assert 'The passed message type is invalid' in child.stderr().splitlines()


@pytest.mark.ros
def test_echo_unknown_field_names_it_and_exits_1(cli):
    child = finished(cli, 'bad_field', rc=1)
    assert child.stdout() == ''
    assert "Invalid field 'pose.nope'" in child.stderr()


@pytest.mark.ros
def test_echo_timeout_without_messages_exits_0_silently(cli):
    child = finished(cli, 'timeout_silent', rc=0)
    assert child.stdout() == ''


# ------------------------------------------------------------------------ topic info / hz

@pytest.mark.ros
def test_topic_info(cli):
    child = finished(cli, 'info')
    assert child.stdout() == 'Type: std_msgs/msg/String\nPublisher count: 1\nSubscription count: 0\n'


@pytest.mark.ros
def test_topic_info_verbose(cli):
    child = finished(cli, 'info_verbose')
    expected = (
        r'Type: std_msgs/msg/String\n\n'
        r'Publisher count: 1\n\n'
        r'Node name: wisar_test_publisher\n'
        r'Node namespace: /\n'
        r'Topic type: std_msgs/msg/String\n'
        r'Topic type hash: RIHS01_[0-9a-f]{64}\n'
        r'Endpoint type: PUBLISHER\n'
        r'GID: [0-9a-f]{2}(\.[0-9a-f]{2}){15,23}\n'
        r'QoS profile:\n'
        r'  Reliability: RELIABLE\n'
        r'  History \(Depth\): (UNKNOWN|KEEP_LAST \(7\))\n'
        r'  Durability: VOLATILE\n'
        r'  Lifespan: Infinite\n'
        r'  Deadline: Infinite\n'
        r'  Liveliness: AUTOMATIC\n'
        r'  Liveliness lease duration: Infinite\n\n'
        r'Subscription count: 0\n\n')
    assert re.fullmatch(expected, child.stdout()), child.describe()


@pytest.mark.ros
def test_topic_info_unknown_topic(cli):
    child = finished(cli, 'info_unknown', rc=1)
    assert "Unknown topic '/wisar_test/nowhere'" in child.stderr().splitlines()


@pytest.mark.ros
def test_topic_hz_prints_rate_blocks_and_ctrl_c_exits_2(cli, hz_run):
    block = re.compile(r'average rate: \d+\.\d{3}\n\tmin: \d+\.\d{3}s max: \d+\.\d{3}s '
                       r'std dev: \d+\.\d{5}s window: (\d+)\n')
    match = rosproc.wait_for(lambda: block.search(hz_run.stdout()) or not hz_run.running(),
                             RUN_DEADLINE_S, 'a rate report from topic hz')
    assert hz_run.running(), hz_run.describe()
    assert 1 <= int(match.group(1)) <= 5
    hz_run.signal_group(signal.SIGINT)
    assert hz_run.wait_exit(20) == 2, hz_run.describe()
    assert 'Traceback' not in hz_run.stderr()


# ------------------------------------------------------------------- topic list, node list

def _run_until(procs, args, accept, what):
    """Run scripts/ros2 ARGS again until its output satisfies ``accept`` (discovery may lag)."""
    def attempt():
        child = procs.run([rosproc.ROS2, *args], RUN_DEADLINE_S)
        assert child.returncode == 0, child.describe()
        return child if accept(child.stdout()) else None
    return rosproc.wait_for(attempt, RUN_DEADLINE_S, what)


@pytest.mark.ros
def test_topic_list_with_types(procs, publisher):
    ours = {'/wisar_test/map [nav_msgs/msg/OccupancyGrid]',
            '/wisar_test/odom [nav_msgs/msg/Odometry]',
            '/wisar_test/path [nav_msgs/msg/Path]',
            '/wisar_test/status [std_msgs/msg/String]'}
    child = _run_until(procs, ['topic', 'list', '-t', '--spin-time', '3'],
                       lambda out: ours <= set(out.splitlines()), 'our topics in topic list')
    lines = child.stdout().splitlines()
    assert lines == sorted(lines)
    assert '/rosout [rcl_interfaces/msg/Log]' in lines
    plain = _run_until(procs, ['topic', 'list', '--spin-time', '3'],
                       lambda out: '/wisar_test/odom' in out.splitlines(), 'plain topic list')
    assert all(' ' not in line for line in plain.stdout().splitlines())


@pytest.mark.ros
def test_node_list_shows_publisher_not_hidden_nodes(procs, publisher):
    child = _run_until(procs, ['node', 'list', '--spin-time', '3'],
                       lambda out: '/wisar_test_publisher' in out.splitlines(),
                       'the publisher in node list')
    lines = child.stdout().splitlines()
    assert lines == sorted(lines)
    assert not any(line.startswith('/_') for line in lines)


# -------------------------------------------------------------------------------- Ctrl-C

@pytest.mark.ros
def test_ctrl_c_while_waiting_for_messages_exits_2(procs, ros_node):
    watcher = ros_node('ctrl_c_watcher')
    echo = procs.spawn([rosproc.ROS2, 'topic', 'echo', '/wisar_test/silent',
                        'std_msgs/msg/String', '--spin-time', '0.5'], name='echo-silent')
    rosproc.wait_for(lambda: watcher.count_subscribers('/wisar_test/silent') > 0
                     or not echo.running(), RUN_DEADLINE_S, 'the echo subscription')
    assert echo.running(), echo.describe()
    echo.signal_group(signal.SIGINT)
    assert echo.wait_exit(20) == 2, echo.describe()
    assert echo.stdout() == ''
    assert 'Traceback' not in echo.stderr(), echo.describe()


@pytest.mark.ros
def test_ctrl_c_while_discovering_the_type_exits_2(procs, ros_node):
    watcher = ros_node('ctrl_c_watcher')
    echo = procs.spawn([rosproc.ROS2, 'topic', 'echo', '/wisar_test/silent', '--spin-time',
                        '120'], name='echo-discovering')
    own_node = f'_ros2cli_{echo.pid}'
    rosproc.wait_for(lambda: own_node in watcher.get_node_names() or not echo.running(),
                     RUN_DEADLINE_S, 'the echo node to appear')
    assert echo.running(), echo.describe()
    echo.signal_group(signal.SIGINT)
    assert echo.wait_exit(20) == 2, echo.describe()
    assert 'Traceback' not in echo.stderr(), echo.describe()


# ---------------------------------------------------------- conversion, no ROS graph at all

def _message(type_name, fields):
    return rosproc.fill_message(rosproc.message_class(type_name)(), fields)


def test_yaml_of_a_pose_stamped():
    msg = _message('geometry_msgs/msg/PoseStamped', {
        'header': {'stamp': {'sec': 3, 'nanosec': 7}, 'frame_id': 'map'},
        'pose': {'position': {'x': 1.0, 'y': -2.5, 'z': 1e-07}}})
    assert ros2cli.format_echo_output(msg) == (
        'header:\n'
        '  stamp:\n'
        '    sec: 3\n'
        '    nanosec: 7\n'
        "  frame_id: map\n"
        'pose:\n'
        '  position:\n'
        '    x: 1.0\n'
        '    y: -2.5\n'
        '    z: 1.0e-07\n'
        '  orientation:\n'
        '    x: 0.0\n'
        '    y: 0.0\n'
        '    z: 0.0\n'
        '    w: 1.0\n'
        '---\n')


def test_golden_odometry_from_the_converter_alone():
    msg = _message('nav_msgs/msg/Odometry', ODOMETRY)
    assert ros2cli.format_echo_output(msg) == golden('odometry.txt')
    assert ros2cli.format_echo_output(
        ros2cli.select_field(msg, ['pose', 'pose', 'position'])) == \
        golden('odometry_field_position.txt')
    assert ros2cli.format_echo_output(ros2cli.select_field(msg, ['header', 'frame_id'])) == \
        'map\n---\n'


def test_sequences_are_cut_after_truncate_length():
    msg = _message('std_msgs/msg/Float64MultiArray', {
        'layout': {'dim': [{'label': 'xy', 'size': 4, 'stride': 4}], 'data_offset': 0},
        'data': [0.5, 1.5, 2.5, 3.5]})
    assert ros2cli.message_to_yaml(msg, truncate_length=2) == (
        'layout:\n'
        '  dim:\n'
        '  - label: xy\n'
        '    size: 4\n'
        '    stride: 4\n'
        '  data_offset: 0\n'
        'data:\n'
        '- 0.5\n'
        '- 1.5\n'
        "- '...'\n")
    assert ros2cli.message_to_yaml(msg, truncate_length=4).endswith('- 3.5\n')
    assert ros2cli.message_to_yaml(msg, flow_style=True) == (
        'layout:\n  dim: [{label: xy, size: 4, stride: 4}]\n  data_offset: 0\n'
        'data: [0.5, 1.5, 2.5, 3.5]\n')


def test_strings_are_cut_and_no_str_no_arr_describe_fields():
    msg = _message('std_msgs/msg/String', {'data': 'abcdef'})
    assert ros2cli.message_to_yaml(msg, truncate_length=3) == 'data: abc...\n'
    assert ros2cli.message_to_yaml(msg, no_str=True) == "data: '<string length: <6>>'\n"
    array = _message('std_msgs/msg/Float64MultiArray', {'data': [1.0, 2.0]})
    assert ros2cli.message_to_yaml(array, no_arr=True) == (
        'layout:\n'
        "  dim: '<sequence type: std_msgs/msg/MultiArrayDimension, length: 0>'\n"
        '  data_offset: 0\n'
        "data: '<sequence type: double, length: 2>'\n")
    from rosidl_parser.definition import BasicType, BoundedSequence
    assert ros2cli.describe_array_field([1, 2], BoundedSequence(BasicType('int32'), 5)) == \
        '<sequence type: int32[5], length: 2>'


def test_bytes_chars_and_int8_arrays():
    assert ros2cli.message_to_yaml(_message('std_msgs/msg/ByteMultiArray',
                                            {'data': [b'A', b'\x00']})) == (
        'layout:\n  dim: []\n  data_offset: 0\ndata:\n- A\n- "\\0"\n')
    assert ros2cli.message_to_yaml(_message('std_msgs/msg/Char', {'data': 65})) == 'data: 65\n'
    assert ros2cli.message_to_yaml(_message('std_msgs/msg/Int8MultiArray',
                                            {'data': [-1, 100]})).endswith('data:\n- -1\n- 100\n')


def test_float32_fields_print_their_double_value_after_the_wire():
    from rclpy.serialization import deserialize_message, serialize_message
    from nav_msgs.msg import OccupancyGrid
    sent = _message('nav_msgs/msg/OccupancyGrid', OCCUPANCY_GRID)
    received = deserialize_message(serialize_message(sent), OccupancyGrid)
    assert ros2cli.format_echo_output(received) == golden('occupancy_grid_latched.txt')


def test_csv_line():
    msg = _message('geometry_msgs/msg/PoseStamped', {
        'header': {'stamp': {'sec': 42, 'nanosec': 500}, 'frame_id': 'map'},
        'pose': {'position': {'x': 1.5, 'y': -2.0, 'z': 30.0}}})
    assert ros2cli.format_echo_output(msg, csv=True) == '42,500,map,1.5,-2.0,30.0,0.0,0.0,0.0,1.0\n'
    array = _message('std_msgs/msg/Float64MultiArray', {'data': [1.0, 2.0, 3.0]})
    assert ros2cli.message_to_csv(array, truncate_length=2) == '0,1.0,2.0,...'


def test_field_selection_errors():
    msg = _message('nav_msgs/msg/Odometry', {})
    with pytest.raises(RuntimeError, match=r"Invalid field 'pose\.nope'"):
        ros2cli.select_field(msg, ['pose', 'nope'])
    with pytest.raises(RuntimeError, match=r"Invalid field 'header\.frame_id\.x'"):
        ros2cli.select_field(msg, ['header', 'frame_id', 'x'])
    with pytest.raises(RuntimeError, match=r"Invalid field value '\.'"):
        ros2cli.parse_field_path('.')
    assert ros2cli.parse_field_path('pose..pose') == ['pose', 'pose']


@pytest.mark.parametrize('name', ['nav_msgs/msg/NoSuchType', 'not_a_type', 'nav_msgs/srv/Odometry',
                                  'no_such_pkg/msg/X', 'os/path', 'a/b/c/d', '../x/msg/Y'])
def test_bad_type_names(name):
    with pytest.raises(RuntimeError, match='^The passed message type is invalid$'):
        ros2cli.load_message_class(name)


def test_type_names_with_and_without_msg():
    from nav_msgs.msg import Odometry
    assert ros2cli.load_message_class('nav_msgs/msg/Odometry') is Odometry
    assert ros2cli.load_message_class('nav_msgs/Odometry') is Odometry


def _echo_args(*extra):
    return ros2cli.build_parser().parse_args(['topic', 'echo', '/x', *extra])


def test_qos_adaptation():
    from rclpy.qos import (DurabilityPolicy as D, QoSProfile, ReliabilityPolicy as R,
                           qos_profile_sensor_data)
    said = []
    choose = ros2cli.choose_echo_qos
    alone = choose(_echo_args(), [], said.append)
    assert (alone.reliability, alone.durability, alone.depth) == (R.BEST_EFFORT, D.VOLATILE, 5)
    latched = QoSProfile(depth=1, reliability=R.RELIABLE, durability=D.TRANSIENT_LOCAL)
    volatile = QoSProfile(depth=10, reliability=R.RELIABLE, durability=D.VOLATILE)
    sensor = QoSProfile(depth=5, reliability=R.BEST_EFFORT, durability=D.VOLATILE)
    both = choose(_echo_args(), [latched, latched], said.append)
    assert (both.reliability, both.durability) == (R.RELIABLE, D.TRANSIENT_LOCAL)
    assert said == []
    mixed = choose(_echo_args(), [latched, volatile, sensor], said.append)
    assert (mixed.reliability, mixed.durability) == (R.BEST_EFFORT, D.VOLATILE)
    assert len(said) == 2 and 'RELIABLE' in said[0] and 'TRANSIENT_LOCAL' in said[1]
    # any explicit --qos-* option: the preset plus the options, no adaptation at all
    explicit = choose(_echo_args('--qos-depth', '3'), [latched], said.append)
    assert (explicit.reliability, explicit.durability, explicit.depth) == \
        (R.BEST_EFFORT, D.VOLATILE, 3)
    explicit = choose(_echo_args('--qos-durability', 'transient_local'), [volatile])
    assert (explicit.reliability, explicit.durability) == (R.BEST_EFFORT, D.TRANSIENT_LOCAL)
    # the shared preset object of rclpy is never modified
    assert qos_profile_sensor_data.depth == 5
    assert qos_profile_sensor_data.durability == D.VOLATILE


def test_hz_statistics_format():
    stats = ros2cli.HzStats(window=5)
    reports = []
    for k in range(30):  # one message every 0.1 s, as the receive clock would read
        assert stats.add(1_000_000_000 + k * 100_000_000) is None
        line = stats.report()
        if line is not None:
            reports.append(line)
    assert reports[0] == ('average rate: 10.000\n\tmin: 0.100s max: 0.100s std dev: 0.00000s '
                          'window: 5')
    assert len(reports) == 2
    assert stats.add(0) == 'time has reset, resetting counters'
