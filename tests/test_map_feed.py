"""The live map's two inputs: the recorder's feed over a pipe (wisar_sim.web.feed, used by
``run_team.sh --record --web``) and the map's own node (wisar_sim.web.bridge, used by
``run_team.sh --web`` alone and ``watch.sh --port``).  Pure tests of the feed's stream, then
in-process ones (a private ROS context) of the recorder feeding it and of the bridge node."""

from __future__ import annotations

import json
import os
import threading

import numpy as np
import pytest

from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T

TYPES = {T.CLOCK: 'rosgraph_msgs/msg/Clock', T.REPORTS: 'std_msgs/msg/String',
         T.EVENTS: 'std_msgs/msg/String', T.TARGETS: 'geometry_msgs/msg/PoseArray',
         '/uav_1/path': 'nav_msgs/msg/Path'}


def _read_all(fd) -> list:
    from wisar_sim.web.feed import FeedReader
    with os.fdopen(fd, 'rb') as f:
        return list(FeedReader(f).records())


def _clock(t):
    from rosgraph_msgs.msg import Clock
    c = Clock()
    c.clock = C.to_stamp(t)
    return c


def _report(v, k, t, mode, xy, nxt):
    from std_msgs.msg import String
    return String(data=json.dumps({'vehicle': v, 'k': k, 't': t, 'mode': mode,
                                   'position': list(xy), 'next_position': list(nxt)}))


# ------------------------------------------------------------------------------- the stream
def test_feed_hands_on_the_maps_topics_in_order_and_the_latest_of_a_sampled_stream():
    from wisar_sim.web.feed import FeedWriter
    r, w = os.pipe()
    feed = FeedWriter(w, TYPES)
    feed.add(T.CLOCK, b'c1')
    feed.add(T.REPORTS, b'r1')
    feed.add('/uav_1/pose', b'not drawn')  # not one of the map's topics
    feed.add(T.CLOCK, b'c2')
    feed.add(T.REPORTS, b'r2')
    feed.add(T.TARGETS, b'g1')
    feed.add('/uav_1/path', b'p1')
    feed.add(T.TARGETS, b'g2')
    feed.end_poll()
    feed.add(T.REPORTS, b'r3')
    feed.end_poll()
    feed.finish()
    got = _read_all(r)
    assert got == [(T.REPORTS, TYPES[T.REPORTS], b'r1'), (T.REPORTS, TYPES[T.REPORTS], b'r2'),
                   ('/uav_1/path', TYPES['/uav_1/path'], b'p1'),
                   (T.CLOCK, TYPES[T.CLOCK], b'c2'), (T.TARGETS, TYPES[T.TARGETS], b'g2'),
                   (None, None, None),
                   (T.REPORTS, TYPES[T.REPORTS], b'r3'), (None, None, None)]
    assert feed.messages == 6 and feed.closed and not feed.why_closed


def test_feed_gives_the_map_the_records_its_own_node_would():
    """Real messages through the feed and rclpy's deserialisation: the MapState's records
    equal those of the same messages ingested as a subscriber gets them."""
    from rclpy.serialization import serialize_message
    from wisar_msgs_py.types import Event, Trajectory
    from wisar_sim.web.feed import FeedWriter, decode_cdr
    from wisar_sim.web.state import MapState

    t = np.arange(8000.0, 8300.0)
    traj = Trajectory(t, np.stack([t - 8000.0, 0.5 * (t - 8000.0)], axis=1))
    polls = [[(T.CLOCK, _clock(8000.0)),
              (T.REPORTS, _report('uav_1', 0, 8000.0, 'search', (0.0, 0.0), (3.0, 4.0))),
              ('/uav_1/path', C.trajectory_to_path(traj, stamp_s=8000.0))],
             [(T.REPORTS, _report('uav_1', 1, 8001.0, 'track', (3.0, 4.0), (3.0, 4.0))),
              (T.EVENTS, C.event_to_string(Event('found', 8001.0, {'ugv': 'ugv_2'}))),
              (T.CLOCK, _clock(8001.0))]]
    direct = MapState(['uav_1'], poses_from_reports=True)
    for poll in polls:
        for topic, msg in poll:
            direct.ingest(topic, msg)
        direct.sample_poses()
    r, w = os.pipe()
    feed = FeedWriter(w, TYPES)
    for poll in polls:
        for topic, msg in poll:
            feed.add(topic, serialize_message(msg))
        feed.end_poll()
    feed.finish()
    fed = MapState(['uav_1'], poses_from_reports=True)
    for topic, type_name, cdr in _read_all(r):
        if topic is None:
            fed.sample_poses()
        else:
            fed.ingest(topic, decode_cdr(cdr, type_name))
    key = sorted  # within a poll the feed keeps the sampled /clock for last
    assert key(map(json.dumps, fed.since(0))) == key(map(json.dumps, direct.since(0)))
    kinds = [rec['k'] for rec in fed.since(0)]
    assert kinds.count('pose') == 2 and 'path' in kinds and 'event' in kinds
    assert fed.dropped == 0


def test_a_map_that_does_not_read_never_holds_the_recorder_up(monkeypatch):
    from wisar_sim.web import feed as F
    monkeypatch.setattr(F, 'BACKLOG_LIMIT', 4 * 1024 * 1024)
    r, w = os.pipe()
    try:
        feed = F.FeedWriter(w, TYPES)
        chunk = bytes(64 * 1024)
        polls = 0
        while not feed.closed and polls < 1000:  # every write returns: the pipe never blocks
            for _ in range(4):
                feed.add(T.REPORTS, chunk)
            feed.end_poll()
            polls += 1
        assert feed.closed and 'has not read' in feed.why_closed
        # what the pipe holds was written whole frames at most the backlog apart: < 1000 polls
        assert 4 * 1024 * 1024 // (4 * len(chunk)) <= polls < 1000
        feed.add(T.REPORTS, chunk)  # after the end: nothing, no error
        feed.end_poll()
    finally:
        os.close(r)


def test_a_map_that_has_gone_ends_the_feed():
    from wisar_sim.web.feed import FeedWriter
    r, w = os.pipe()
    os.close(r)
    feed = FeedWriter(w, TYPES)
    feed.add(T.REPORTS, b'x')
    feed.end_poll()
    assert feed.closed and 'gone' in feed.why_closed
    assert not feed.wants(T.REPORTS)


def test_finish_writes_what_is_left_for_a_map_that_reads():
    from wisar_sim.web.feed import FeedWriter
    r, w = os.pipe()
    feed = FeedWriter(w, TYPES)
    big = [bytes([i]) * (700 * 1024) for i in range(6)]  # more than any pipe holds
    for b in big:
        feed.add(T.REPORTS, b)
    feed.end_poll()  # some of it waits in the backlog
    got = []
    th = threading.Thread(target=lambda: got.extend(_read_all(r)))
    th.start()
    feed.finish(timeout_s=30.0)
    th.join(timeout=30.0)
    assert [cdr for topic, _, cdr in got if topic] == big
    assert got[-1] == (None, None, None)


@pytest.mark.parametrize('stream,problem', [
    (b'M\x00\x00\x01\x00\x00\x00x', 'topic number 0, never announced'),
    (b'T\x00\x00\x06\x00/clock\x17\x00rosgraph_msgs/msg/Clock' b'M\x00\x00\x09\x00\x00\x00ab',
     'ended inside a frame'),
    (b'Z', "unknown frame kind b'Z'"),
])
def test_a_broken_stream_is_refused_with_one_line(stream, problem):
    import io
    from wisar_sim.web.feed import FeedError, FeedReader
    with pytest.raises(FeedError, match='^feed: ') as exc:
        list(FeedReader(io.BytesIO(stream)).records())
    assert problem in str(exc.value) and '\n' not in str(exc.value)


def test_watch_refuses_a_feed_that_is_no_open_descriptor(capsys):
    from wisar_sim.web.server import main
    r, w = os.pipe()
    os.close(r)
    os.close(w)
    assert main(['--feed', str(r), '--port', '8080']) == 2
    assert f'--feed: {r} is not an open file descriptor' in capsys.readouterr().err


# ------------------------------------------------------------------------------- in-process
@pytest.mark.ros
def test_recorder_feeds_the_map_what_it_takes(ros_context, ros_executor, ros_node, tmp_path):
    """The recorder hands on the messages of the map's topics as they came (the same CDR, so
    the same values), the latest /clock of a poll, and nothing of the topics the map does
    not draw; the bag has every message as before."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from wisar_msgs_py.types import Trajectory
    from wisar_sim.recorder_node import RecorderNode
    from wisar_sim.web.feed import decode_cdr

    import rosproc
    r, w = os.pipe()
    rec = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag')), Parameter('map_feed_fd', value=w)])
    ros_executor.add_node(rec)
    pub = ros_node('fake_team', start_parameter_services=False)
    clock = pub.create_publisher(Clock, T.CLOCK, T.QOS_CLOCK_PUB.profile())
    pose = pub.create_publisher(PoseStamped, '/uav_1/pose', T.QOS_POSE.profile())
    reports = pub.create_publisher(String, T.REPORTS, T.QOS_REPORTS_PUB.profile())
    path = pub.create_publisher(Path, '/uav_1/path', T.QOS_PATH.profile())
    pubs = (clock, pose, reports, path)
    sub_of = dict((s.name, sub) for s, sub in rec.subs)
    rosproc.spin_until(ros_executor, lambda: all(
        p.get_subscription_count() >= 1 and sub_of[p.topic_name].get_publisher_count() >= 1
        for p in pubs), 20, 'the recorder matched')
    t = np.arange(8000.0, 8010.0)
    plan = C.trajectory_to_path(Trajectory(t, np.stack([t, -t], axis=1)), stamp_s=8000.0)
    path.publish(plan)
    for k in range(3):
        clock.publish(_clock(8000.0 + k))
        pose.publish(C.pose_stamped((float(k), 0.0), 8000.0 + k))
        reports.publish(_report('uav_1', k, 8000.0 + k, 'search', (k, 0.0), (k + 1, 0.0)))
    n = [0]
    rosproc.spin_until(ros_executor, lambda: (n.__setitem__(0, n[0] + rec.take_all()),
                                              n[0] >= 10)[1], 10, 'ten messages')
    rec._feed_poll()
    ros_executor.remove_node(rec)
    rec.destroy_node()  # the end of the feed's stream
    got = _read_all(r)
    topics = [g[0] for g in got]
    assert '/uav_1/pose' not in topics
    assert topics.count(T.REPORTS) == 3 and topics.count(T.CLOCK) == 1
    assert topics[-1] is None
    fed = {g[0]: decode_cdr(g[2], g[1]) for g in got if g[0]}
    assert C.from_stamp(fed[T.CLOCK].clock) == 8002.0  # the latest of the poll
    assert fed['/uav_1/path'].x.tolist() == list(t)  # read straight from its CDR
    assert fed['/uav_1/path'].y.tolist() == list(-t)
    assert [json.loads(decode_cdr(g[2], g[1]).data)['k'] for g in got
            if g[0] == T.REPORTS] == [0, 1, 2]
    assert rec.bag.message_count == 10


@pytest.mark.ros
def test_the_maps_own_node_feeds_it_from_the_team_topics(ros_context, ros_executor,
                                                         ros_node):
    """``run_team.sh --web`` alone or ``watch.sh --port``: the bridge node's subscriptions
    give the MapState the clock, the modes and poses of the reports, a plan and an event."""
    from nav_msgs.msg import Path
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from wisar_msgs_py.types import Event, Trajectory
    from wisar_sim.web.bridge import BridgeNode
    from wisar_sim.web.state import MapState

    import rosproc
    state = MapState(['uav_1'], poses_from_reports=True)
    node = BridgeNode(state, vehicles=['uav_1'], context=ros_context)
    ros_executor.add_node(node)
    pub = ros_node('fake_team', start_parameter_services=False)
    clock = pub.create_publisher(Clock, T.CLOCK, T.QOS_CLOCK_PUB.profile())
    reports = pub.create_publisher(String, T.REPORTS, T.QOS_REPORTS_PUB.profile())
    events = pub.create_publisher(String, T.EVENTS, T.QOS_EVENTS.profile())
    path = pub.create_publisher(Path, '/uav_1/path', T.QOS_PATH.profile())
    rosproc.spin_until(ros_executor, lambda: all(
        p.get_subscription_count() >= 1 for p in (clock, reports, events, path)), 20,
        'the map matched')
    t = np.arange(8000.0, 8010.0)
    path.publish(C.trajectory_to_path(Trajectory(t, np.stack([t, t], axis=1)), stamp_s=8000.0))
    events.publish(C.event_to_string(Event('found', 8001.0, {'ugv': 'ugv_2'})))
    reports.publish(_report('uav_1', 1, 8001.0, 'track', (3.0, 4.0), (3.0, 5.0)))
    clock.publish(_clock(8001.0))

    def kinds():
        node.poll()
        return {rec['k'] for rec in state.since(0)} >= {'clock', 'mode', 'pose', 'path',
                                                          'event'}
    rosproc.spin_until(ros_executor, kinds, 20, 'the records of every message')
    recs = state.since(0)
    pose = next(rec for rec in recs if rec['k'] == 'pose')
    assert pose == {'k': 'pose', 't': 8001.0, 'v': 'uav_1', 'x': 3.0, 'y': 4.0,
                    'yaw': round(np.pi / 2, 3)}
    assert next(rec for rec in recs if rec['k'] == 'event')['type'] == 'found'
    assert len(next(rec for rec in recs if rec['k'] == 'path')['pts']) == 10
    ros_executor.remove_node(node)
    node.destroy_node()


@pytest.mark.ros
def test_a_joining_map_subscribes_to_a_vehicle_the_reports_named_first(ros_context,
                                                                        ros_executor,
                                                                        ros_node):
    """``watch.sh --port``: a vehicle that the map state already knows (from the reports)
    but whose topics the node has not subscribed to is still found in the graph, and its
    latched plan drawn."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from wisar_msgs_py.types import Trajectory
    from wisar_sim.web.bridge import BridgeNode
    from wisar_sim.web.state import MapState

    import rosproc
    pub = ros_node('fake_team', start_parameter_services=False)
    pose = pub.create_publisher(PoseStamped, '/uav_1/pose', T.QOS_POSE.profile())
    path = pub.create_publisher(Path, '/uav_1/path', T.QOS_PATH.profile())
    t = np.arange(8000.0, 8005.0)
    path.publish(C.trajectory_to_path(Trajectory(t, np.stack([t, t], axis=1)), stamp_s=8000.0))
    state = MapState([], poses_from_reports=True)
    state.add_vehicle('uav_1')  # as a report naming it does
    node = BridgeNode(state, context=ros_context)
    ros_executor.add_node(node)

    def drawn():
        node.poll()
        return any(rec['k'] == 'path' for rec in state.since(0))
    rosproc.spin_until(ros_executor, drawn, 20, "uav_1's latched plan")
    assert pose.get_subscription_count() == 0  # the poses come from the reports
    ros_executor.remove_node(node)
    node.destroy_node()


def _path_msg(rng, n, frame_ids, stamp=(8000, 250_000_000)):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    msg = Path()
    msg.header.frame_id = 'map'
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    for i in range(n):
        p = PoseStamped()
        p.header.frame_id = frame_ids[i % len(frame_ids)]
        p.header.stamp.sec = int(8000 + i)
        p.header.stamp.nanosec = int(rng.integers(0, 1_000_000_000))
        p.pose.position.x, p.pose.position.y, p.pose.position.z = rng.normal(0, 3000, 3)
        p.pose.orientation.z, p.pose.orientation.w = 0.6, 0.8
        msg.poses.append(p)
    return msg


@pytest.mark.parametrize('n', [0, 1, 2, 3, 57, 1000])
@pytest.mark.parametrize('frame', ['map', 'm', 'ab', 'abcdefg', ''])
def test_plans_read_straight_from_cdr_equal_rclpys(n, frame):
    """path_from_cdr against rclpy's deserialisation: the same floats for every pose (each
    frame id length puts the first pose's doubles at another padding), and the same map
    record from either."""
    from rclpy.serialization import serialize_message
    from wisar_msgs_py.ros2cli import installed_decoder
    from wisar_sim.web.feed import PathArrays, decode_cdr, path_from_cdr
    from wisar_sim.web.state import MapState
    rng = np.random.default_rng(n * 31 + len(frame))
    cdr = serialize_message(_path_msg(rng, n, [frame]))
    fast = path_from_cdr(cdr)
    assert isinstance(fast, PathArrays) and isinstance(decode_cdr(cdr, 'nav_msgs/msg/Path'),
                                                       PathArrays)
    msg = installed_decoder('nav_msgs/msg/Path')(cdr)
    assert fast.stamp_s == C.from_stamp(msg.header.stamp)
    assert fast.x.tolist() == [p.pose.position.x for p in msg.poses]
    assert fast.y.tolist() == [p.pose.position.y for p in msg.poses]
    assert fast.t.tolist() == [C.from_stamp(p.header.stamp) for p in msg.poses]
    a, b = MapState(['uav_1']), MapState(['uav_1'])
    a.ingest('/uav_1/path', fast)
    b.ingest('/uav_1/path', msg)
    assert json.dumps(a.since(0)) == json.dumps(b.since(0)) and a.dropped == 0


def test_plans_that_do_not_share_one_layout_are_decoded_by_rclpy():
    from rclpy.serialization import serialize_message
    from wisar_sim.web.feed import decode_cdr, path_from_cdr
    rng = np.random.default_rng(5)
    mixed = serialize_message(_path_msg(rng, 20, ['map', 'odom_frame']))
    assert path_from_cdr(mixed) is None
    msg = decode_cdr(mixed, 'nav_msgs/msg/Path')  # rclpy's message
    assert [p.header.frame_id for p in msg.poses[:2]] == ['map', 'odom_frame']
    good = serialize_message(_path_msg(rng, 20, ['map']))
    assert path_from_cdr(good[:-30]) is None  # cut short
    assert path_from_cdr(good + b'\0' * 16) is None  # too long for its count
    assert path_from_cdr(b'\x00\x00' + good[2:]) is None  # big-endian: not read here
    assert path_from_cdr(good[:10]) is None
