"""rosbag2/MCAP writing and reading (wisar_sim.bag), the recorder's log times, the map's
records (wisar_sim.web.state) and the command lines' refusals; no team processes.

Bags written here are read back with rosbags, a reader independent of the writer."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T

TEAM = [f'uav_{i}' for i in range(1, 4)] + [f'ugv_{i}' for i in range(1, 11)]


def _store():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def closure(store, name: str) -> set:
    """``name`` and every message type it uses, transitively, by the type store."""
    from rosbags.interfaces import Nodetype
    out, todo = set(), [name]
    while todo:
        n = todo.pop()
        if n in out:
            continue
        out.add(n)
        for _, (kind, args) in store.fielddefs[n][1]:
            if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                kind, args = args[0]
            if kind == Nodetype.NAME:
                todo.append(args)
    return out


# ------------------------------------------------------------------------------- schemas
def test_message_definitions_are_the_types_with_every_dependency():
    from rosbags.typesys import get_types_from_msg
    from wisar_sim.bag import SEPARATOR, message_definition
    store = _store()
    for typ in sorted({s.type for s in T.team_topics(TEAM)}):
        text = message_definition(typ)
        parsed = get_types_from_msg(text, typ)
        # every type the message needs, each once, as the ROS 2 Jazzy type store has it
        assert set(parsed) == closure(store, typ), typ
        for name, fields in parsed.items():
            assert store.fielddefs[name] == fields, (typ, name)
        headers = re.findall(r'^MSG: (\S+)$', text, flags=re.M)
        assert len(headers) == len(set(headers)) == len(parsed) - 1, typ
        assert text.count('\n' + SEPARATOR + '\nMSG: ') == len(headers)
        assert len(SEPARATOR) == 80 and set(SEPARATOR) == {'='}
    # the top-level text comes first, unchanged: the .msg file itself
    path = message_definition('nav_msgs/msg/Path')
    assert path.startswith('# An array of poses that represents a Path')
    assert path.index('MSG: geometry_msgs/PoseStamped') < path.index('MSG: std_msgs/Header')


def test_an_unknown_type_has_no_definition():
    from wisar_sim.bag import BagError, message_definition
    with pytest.raises(BagError, match='no_such_msgs/msg/Thing: no .msg definition'):
        message_definition('no_such_msgs/msg/Thing')


# ------------------------------------------------------------------------------- writer
def test_a_written_bag_reads_back_with_rosbags(tmp_path):
    from geometry_msgs.msg import PoseStamped  # noqa: F401
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from wisar_sim.bag import Bag, BagWriter, qos_dict

    latched = qos_dict(QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL))
    w = BagWriter(tmp_path / 'b', custom_data={'k': 'v'})
    poses = w.add_topic('/uav_1/pose', 'geometry_msgs/msg/PoseStamped', [qos_dict(QoSProfile(depth=10))])
    clock = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [])
    ev = w.add_topic('/search/events', 'std_msgs/msg/String', [latched])
    rng = np.random.default_rng(5)
    xy = rng.uniform(-1000, 1000, (20, 2))
    for k in range(20):
        t = 8000.0 + k
        c = Clock()
        c.clock = C.to_stamp(t)
        w.write(clock, C.stamp_ns(t), serialize_message(c))
        w.write(poses, C.stamp_ns(t), serialize_message(C.pose_stamped(xy[k], t)))
    w.write(ev, C.stamp_ns(8019.0), serialize_message(String(data='{"t": 8019.0, "type": "x"}')))
    w.close()
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == ['b_0.mcap', 'metadata.yaml']
    store = _store()
    with Reader(tmp_path / 'b') as r:
        assert r.message_count == 41 and r.ros_distro == 'jazzy'
        assert r.start_time == C.stamp_ns(8000.0) and r.duration == C.stamp_ns(19.0) + 1
        assert r.storage.metadata.custom == {'k': 'v'}
        conns = {c.topic: c for c in r.connections}
        q = conns['/search/events'].ext.offered_qos_profiles[0]
        assert (q.reliability.name, q.durability.name, q.depth) == ('RELIABLE',
                                                                    'TRANSIENT_LOCAL', 1)
        got = [(t, store.deserialize_cdr(raw, c.msgtype)) for c, t, raw in
               r.messages(connections=[conns['/uav_1/pose']])]
    assert [t for t, _ in got] == [C.stamp_ns(8000.0 + k) for k in range(20)]
    np.testing.assert_array_equal([(m.pose.position.x, m.pose.position.y) for _, m in got], xy)
    # our own reader: installed classes, and the schema decoder, agree
    bag = Bag.open(tmp_path / 'b')
    a = [(tp, t, m.pose.position.x) for tp, t, m in bag.messages(['/uav_1/pose'])]
    b = [(tp, t, m.pose.position.x) for tp, t, m in bag.messages(['/uav_1/pose'],
                                                                from_schema=True)]
    assert a == b and len(a) == 20


def test_a_bag_is_never_written_over(tmp_path):
    from wisar_sim.bag import BagError, BagWriter
    (tmp_path / 'b').mkdir()
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'b')


def test_reading_something_that_is_not_a_bag_is_refused(tmp_path):
    from wisar_sim.bag import Bag, BagError
    with pytest.raises(BagError, match='not a bag directory'):
        Bag.open(tmp_path / 'nothing')
    (tmp_path / 'd').mkdir()
    (tmp_path / 'd' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    with pytest.raises(BagError, match='not rosbag2 metadata'):
        Bag.open(tmp_path / 'd')


def test_clock_time_from_cdr():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from wisar_sim.recorder_node import clock_ns
    c = Clock()
    c.clock = C.to_stamp(8123.456789)
    assert clock_ns(serialize_message(c)) == C.stamp_ns(8123.456789)


# ------------------------------------------------------------------------------- recorder
@pytest.mark.ros
def test_recorder_logs_messages_at_the_simulated_time_they_arrived(ros_context, ros_executor,
                                                                   ros_node, tmp_path):
    """A pose that arrives after /clock t is logged at t (not at its stamp, nor at wall
    time); one that comes before any /clock at the scenario's start."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock
    from wisar_sim.recorder_node import RecorderNode

    import rosproc
    rec = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    ros_executor.add_node(rec)
    pub = ros_node('fake_team', start_parameter_services=False)
    clock = pub.create_publisher(Clock, T.CLOCK, T.QOS_CLOCK_PUB.profile())
    pose = pub.create_publisher(PoseStamped, '/uav_1/pose', T.QOS_POSE.profile())
    sub_of = dict((s.name, sub) for s, sub in rec.subs)
    rosproc.spin_until(ros_executor, lambda: sub_of[T.CLOCK].get_publisher_count() >= 1
                       and sub_of['/uav_1/pose'].get_publisher_count() >= 1
                       and pose.get_subscription_count() >= 1
                       and clock.get_subscription_count() >= 1, 20, 'the recorder matched')
    pose.publish(C.pose_stamped((1.0, 2.0), 7000.0))  # before any /clock
    rosproc.spin_until(ros_executor, lambda: rec.take_all() or None, 10, 'the first pose')
    for t, stamp in ((8000.0, 9999.0), (8001.0, 5.0)):
        c = Clock()
        c.clock = C.to_stamp(t)
        clock.publish(c)
        pose.publish(C.pose_stamped((t, 0.0), stamp))
    n = [0]
    rosproc.spin_until(ros_executor, lambda: (n.__setitem__(0, n[0] + rec.take_all()),
                                              n[0] >= 4)[1], 10, 'two clocks and two poses')
    ros_executor.remove_node(rec)
    rec.destroy_node()
    with Reader(tmp_path / 'bag') as r:
        conn = {c.topic: c for c in r.connections}
        logged = [(t, _store().deserialize_cdr(raw, c.msgtype).pose.position.x)
                  for c, t, raw in r.messages(connections=[conn['/uav_1/pose']])]
        assert len(r.connections) == len(T.team_topics(TEAM))  # every topic listed
    assert logged == [(C.stamp_ns(8000.0), 1.0), (C.stamp_ns(8000.0), 8000.0),
                      (C.stamp_ns(8001.0), 8001.0)]
    del rclpy


@pytest.mark.ros
def test_a_node_that_is_not_ready_names_the_links_it_waits_for(ros_context, ros_executor,
                                                                ros_node, tmp_path):
    """``links_missing``: a subscription without a publisher, a publisher without a
    subscription, and a publisher that has not matched the recorder (the vehicles log it
    when they stay not ready)."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from wisar_sim.recorder_node import RecorderNode

    import rosproc
    node = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    # a TeamNode of a run with a recorder (which does not read these topics)
    node.settings = dataclasses.replace(node.settings, recorder='recorder')
    ros_executor.add_node(node)
    lonely_sub = node.sub(String, '/nobody_publishes', lambda m: None, T.QOS_STEP)
    lonely_pub = node.pub(String, '/nobody_listens', T.QOS_STEP)
    other = ros_node('listener', start_parameter_services=False)
    other.create_subscription(String, '/nobody_listens_but_one', lambda m: None,
                              T.QOS_STEP.profile())
    heard = node.pub(String, '/nobody_listens_but_one', T.QOS_STEP)
    rosproc.spin_until(ros_executor, lambda: heard.get_subscription_count() >= 1, 20,
                       'the listener matched')
    missing = node.links_missing([lonely_sub], [lonely_pub, heard])
    assert '/nobody_publishes: no publisher' in missing
    assert '/nobody_listens: no subscription' in missing
    assert '/nobody_listens_but_one: no subscription' not in missing  # it has one
    assert '/nobody_listens_but_one: no subscription of recorder in the graph' in missing
    assert not node.recorder_matched()
    ros_executor.remove_node(node)
    node.destroy_node()


@pytest.mark.ros
def test_recorder_places_a_late_clock_by_when_it_was_published(ros_context, ros_executor,
                                                                tmp_path, monkeypatch):
    """A /clock that reaches the recorder after a pose published after it (another writer's
    path) still gives that pose its time, and a pose that arrives late keeps its own: a
    message is logged at the latest /clock published before it was, a /clock at its own
    time."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from wisar_sim import recorder_node as R

    rec = R.RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    sub_of = dict((s.name, sub) for s, sub in rec.subs)

    def clock(t, sent, recv):
        c = Clock()
        c.clock = C.to_stamp(t)
        return serialize_message(c), {'source_timestamp': sent, 'received_timestamp': recv,
                                      'publication_sequence_number': 1}

    def pose(x, sent, recv):
        return b'pose %d' % x, {'source_timestamp': sent, 'received_timestamp': recv,
                                'publication_sequence_number': 1}

    # 8001 arrives late: after a pose published after it, and after 8002 was published
    arrived = {T.CLOCK: [clock(8000.0, 100, 101), clock(8001.0, 200, 300),
                         clock(8002.0, 290, 401)],
               '/uav_1/pose': [pose(0, 150, 160), pose(1, 250, 260), pose(2, 410, 420),
                               pose(3, 280, 900)]}  # 3: published before 8002, arrived late
    taken = {id(sub_of[t]): msgs for t, msgs in arrived.items()}
    monkeypatch.setattr(R, 'take_messages', lambda sub: taken.pop(id(sub), []))
    written = []
    monkeypatch.setattr(rec.bag, 'write',
                        lambda topic, t, data, sequence=0: written.append((data, t)))
    rec.take_all()
    rec.flush()
    logged = dict((d, t) for d, t in written)
    assert [logged[b'pose %d' % x] for x in range(4)] == [C.stamp_ns(8000.0),
                                                          C.stamp_ns(8001.0),
                                                          C.stamp_ns(8002.0),
                                                          C.stamp_ns(8001.0)]
    assert sorted(t for d, t in written if not d.startswith(b'pose')) == [
        C.stamp_ns(8000.0), C.stamp_ns(8001.0), C.stamp_ns(8002.0)]
    rec.destroy_node()


@pytest.mark.ros
def test_recorder_holds_messages_back_while_a_clock_is_missing(ros_context, tmp_path,
                                                                monkeypatch):
    """A /clock the transport lost and sends again seconds later (the /clocks after it
    already in): the messages published after the /clock before the gap wait for it, however
    long ago they were published, and are logged at its time; a gap that lasts
    CLOCK_GAP_WAIT_S is given up, with a warning, and the messages go on."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from wisar_sim import recorder_node as R

    rec = R.RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    sub_of = dict((s.name, sub) for s, sub in rec.subs)
    s = 10 ** 9  # publication times in seconds of the wall clock

    def clock(t, seq):
        c = Clock()
        c.clock = C.to_stamp(8000.0 + t)
        return serialize_message(c), {'source_timestamp': int(t * s), 'received_timestamp':
                                      int(t * s) + 1, 'publication_sequence_number': seq}

    def pose(x, t):
        return b'pose %d' % x, {'source_timestamp': int(t * s), 'received_timestamp':
                                int(t * s) + 1, 'publication_sequence_number': x + 1}

    written = []
    monkeypatch.setattr(rec.bag, 'write',
                        lambda topic, t, data, sequence=0: written.append((data, t)))
    polls = [{T.CLOCK: [clock(0, 1), clock(1, 2), clock(3, 4), clock(4, 5)],  # 3: missing
              '/uav_1/pose': [pose(0, 0.5), pose(1, 1.5), pose(2, 2.5), pose(3, 3.5)]},
             {}, {T.CLOCK: [clock(2, 3)]}, {}]
    logged = {}
    for k, arrived in enumerate(polls):
        taken = {id(sub_of[t]): msgs for t, msgs in arrived.items()}
        monkeypatch.setattr(R, 'take_messages', lambda sub: taken.pop(id(sub), []))
        rec.take_all()
        rec.flush(rec.watermark(100 * s))  # long after every publication
        logged = dict((d, t) for d, t in written)
        if k == 1:  # /clock 3 is still missing: nothing published after /clock 2 goes
            assert sorted(d for d in logged if d.startswith(b'pose')) == [b'pose 0']
            assert sorted(t for d, t in logged.items() if not d.startswith(b'pose')) == [
                C.stamp_ns(8000.0), C.stamp_ns(8001.0)]
    assert [logged[b'pose %d' % x] for x in range(4)] == [
        C.stamp_ns(8000.0), C.stamp_ns(8001.0), C.stamp_ns(8002.0), C.stamp_ns(8003.0)]
    # a /clock that never comes: held for CLOCK_GAP_WAIT_S, then given up
    monkeypatch.setattr(R, 'CLOCK_GAP_WAIT_S', 0.0)
    written.clear()
    taken = {id(sub_of[T.CLOCK]): [clock(5, 6), clock(7, 8)],
             id(sub_of['/uav_1/pose']): [pose(9, 6.5)]}
    monkeypatch.setattr(R, 'take_messages', lambda sub: taken.pop(id(sub), []))
    rec.take_all()
    rec.flush(rec.watermark(100 * s))
    assert (b'pose 9', C.stamp_ns(8005.0)) in written
    assert 'clock_gap' in rec._warned
    rec.destroy_node()


@pytest.mark.ros
def test_recorder_counts_a_poll_that_filled_a_queue(ros_context, ros_executor, ros_node,
                                                    tmp_path, monkeypatch):
    """Each subscription keeps RECORD_DEPTH samples (KEEP_LAST): a burst longer than that
    between two polls keeps the latest, and the recorder counts the full queue (a possible
    loss) instead of passing over it in silence; a shorter burst is no loss."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter
    from rosbags.rosbag2 import Reader
    from wisar_sim import recorder_node as R

    import rosproc
    monkeypatch.setattr(R, 'RECORD_DEPTH', 5)
    rec = R.RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    ros_executor.add_node(rec)
    team = ros_node('fake_team', start_parameter_services=False)
    pose = team.create_publisher(PoseStamped, '/uav_1/pose', T.QOS_POSE.profile())
    sub = dict((s.name, sub) for s, sub in rec.subs)['/uav_1/pose']
    depth = sub.qos_profile.depth
    assert depth == max(5, T.QOS_POSE.depth)
    rosproc.spin_until(ros_executor, lambda: sub.get_publisher_count() >= 1
                       and pose.get_subscription_count() >= 1, 20, 'the recorder matched')

    def burst(xs):
        for x in xs:
            pose.publish(C.pose_stamped((float(x), 0.0), 8000.0 + x))
        n = [0]
        rosproc.spin_until(ros_executor, lambda: (n.__setitem__(0, n[0] + rec.take_all()),
                                                  n[0] >= min(len(xs), depth))[1],
                           10, 'the burst')
        return n[0]

    assert burst(range(depth - 1)) == depth - 1 and rec.possible_drops == {}
    assert burst(range(100, 100 + depth + 3)) == depth  # the oldest 3 overwritten
    assert rec.possible_drops == {'/uav_1/pose': 1}
    ros_executor.remove_node(rec)
    rec.destroy_node()
    with Reader(tmp_path / 'bag') as r:
        conn = {c.topic: c for c in r.connections}
        xs = [_store().deserialize_cdr(raw, c.msgtype).pose.position.x
              for c, _, raw in r.messages(connections=[conn['/uav_1/pose']])]
    assert xs == list(range(depth - 1)) + list(range(103, 100 + depth + 3))


def test_latched_wait_says_when_a_matched_topic_is_overdue():
    from wisar_msgs_py.node_common import LatchedWait
    w = LatchedWait(['/a', '/b'], patience_s=6.0)
    assert not w.overdue('/a', matched=False, now=0.0)  # no publisher yet: not waiting
    assert not w.overdue('/a', matched=True, now=1.0)  # matched at 1 s
    assert not w.overdue('/a', matched=True, now=6.9)
    assert w.overdue('/a', matched=True, now=7.0) and w.tries['/a'] == 1
    assert not w.overdue('/a', matched=True, now=12.9)  # the new reader waits in turn
    assert not w.overdue('/a', matched=False, now=13.0)  # unmatched: the wait starts again
    assert not w.overdue('/a', matched=True, now=14.0)
    assert not w.overdue('/a', matched=True, now=19.9) and w.overdue('/a', True, now=20.0)
    assert w.received('/b') and '/b' not in w and not w.received('/b')
    assert not w.overdue('/b', matched=True, now=0.0) and not w.overdue('/b', True, now=99.0)
    assert w.tries == {'/a': 2, '/b': 0} and '/a' in w and w
    assert w.received('/a') and not w


@pytest.mark.ros
def test_recorder_subscribes_again_to_a_latched_message_that_does_not_come(
        ros_context, ros_executor, ros_node, tmp_path):
    """A terrain grid whose latched message has not come a patience after its publisher
    matched gets a new subscription (which then receives it); one that never comes is given
    up after ONCE_TRIES new subscriptions; one that came needs none."""
    from nav_msgs.msg import OccupancyGrid
    from rclpy.parameter import Parameter
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import Image
    from wisar_sim import recorder_node as R

    import rosproc
    rec = R.RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('bag_dir', value=str(tmp_path / 'bag'))])
    rec.once.patience_s = 0.5
    ros_executor.add_node(rec)
    world = ros_node('fake_world', start_parameter_services=False)
    pubs = {t: world.create_publisher(OccupancyGrid, t, T.QOS_LATCHED.profile())
            for t in (T.OBSTACLES, T.TREE_COVER, T.ELEVATION)}
    pubs[T.ELEVATION_M] = world.create_publisher(Image, T.ELEVATION_M, T.QOS_LATCHED.profile())
    pubs[T.OBSTACLES].publish(OccupancyGrid())  # before the recorder matched: its history
    pubs[T.ELEVATION_M].publish(Image())
    first = dict((s.name, sub) for s, sub in rec.subs)
    assert set(rec.once.since) == {T.OBSTACLES, T.TREE_COVER, T.ELEVATION, T.ELEVATION_M}

    def step():
        rec.poll()
        return rec._latched_in()

    rosproc.spin_until(ros_executor, lambda: (step(), rec.once.tries[T.TREE_COVER])[1], 30,
                       'a new subscription to the tree cover')
    sub = dict((s.name, sub) for s, sub in rec.subs)[T.TREE_COVER]
    assert sub is not first[T.TREE_COVER]
    rosproc.spin_until(ros_executor, lambda: sub.get_publisher_count() >= 1, 20, 'matched')
    pubs[T.TREE_COVER].publish(OccupancyGrid())
    rosproc.spin_until(ros_executor, lambda: step() or None, 60, 'the wait to end')
    # the obstacles and elevation_m came at once, the tree cover on its second
    # subscription, the elevation never (given up)
    assert rec.once.tries == {T.OBSTACLES: 0, T.TREE_COVER: 1, T.ELEVATION: R.ONCE_TRIES,
                              T.ELEVATION_M: 0}
    assert set(rec.once.since) == {T.ELEVATION}
    ros_executor.remove_node(rec)
    rec.destroy_node()
    with Reader(tmp_path / 'bag') as r:
        counts = {c.topic: c.msgcount for c in r.connections if c.msgcount}
    assert counts == {T.OBSTACLES: 1, T.TREE_COVER: 1, T.ELEVATION_M: 1}


# ------------------------------------------------------------------------------- map records
def test_map_records_from_messages():
    from nav_msgs.msg import Odometry  # noqa: F401
    from std_msgs.msg import String
    from wisar_msgs_py.types import Event, Trajectory
    from wisar_sim.web.state import PATH_POINTS, MapState

    s = MapState(['uav_1'], title='t', n_true=1)
    s.ingest('/uav_1/pose', C.pose_stamped((10.0, -5.0), 8001.0, heading_rad=0.5))
    t = np.arange(8000.0, 8000.0 + 1000.0)
    traj = Trajectory(t, np.stack([t - 8000.0, np.zeros_like(t)], axis=1))
    s.ingest('/uav_1/path', C.trajectory_to_path(traj, stamp_s=8000.0))
    for k, mode in enumerate(['search', 'search', 'track', 'track']):
        s.ingest(T.REPORTS, String(data=json.dumps({'vehicle': 'ugv_2', 'k': k, 't': 8000.0 + k,
                                                    'mode': mode})))
    s.ingest(T.EVENTS, C.event_to_string(Event('found', 8003.0, {'ugv': 'ugv_2'})))
    s.ingest('/uav_1/pose', C.pose_stamped((float('nan'), 0.0), 8002.0))  # dropped
    recs = s.since(0)
    pose = recs[0]
    assert pose == {'k': 'pose', 't': 8001.0, 'v': 'uav_1', 'x': 10.0, 'y': -5.0, 'yaw': 0.5}
    path = next(r for r in recs if r['k'] == 'path')
    assert len(path['pts']) == PATH_POINTS
    assert path['pts'][0] == [0.0, 0.0, 8000.0] and path['pts'][-1] == [999.0, 0.0, 8999.0]
    modes = [(r['t'], r['v'], r['mode']) for r in recs if r['k'] == 'mode']
    assert modes == [(8000.0, 'ugv_2', 'search'), (8002.0, 'ugv_2', 'track')]
    assert s.vehicles == ['uav_1', 'ugv_2']  # found in the reports
    ev = next(r for r in recs if r['k'] == 'event')
    assert ev == {'t': 8003.0, 'type': 'found', 'ugv': 'ugv_2', 'k': 'event'}
    assert s.dropped == 1


def test_live_map_takes_each_vehicles_latest_report_as_the_pose_it_publishes():
    """With ``poses_from_reports`` (the live map), a vehicle's pose record is the one its own
    ``/<v>/pose`` gives for the same step (the report's position, heading to the next one,
    0 when still), and each sample keeps only the latest report of each vehicle."""
    from std_msgs.msg import String
    from wisar_sim.web.state import MapState

    rng = np.random.default_rng(7)
    steps = []
    for k in range(40):
        xy = rng.uniform(-500.0, 500.0, 2)
        nxt = xy if k % 7 == 0 else xy + rng.normal(0.0, 10.0, 2)  # some steps still
        steps.append(('uav_1' if k % 2 else 'ugv_2', 8000.0 + k, xy.tolist(), nxt.tolist()))
    by_report = MapState(poses_from_reports=True)
    by_pose = MapState()
    for v, t, xy, nxt in steps:
        by_report.ingest(T.REPORTS, String(data=json.dumps(
            {'vehicle': v, 't': t, 'mode': 'search', 'position': xy, 'next_position': nxt})))
        by_report.sample_poses()
        by_pose.ingest(f'/{v}/pose', C.pose_stamped(xy, t, heading_rad=C.heading(xy, nxt)))
    poses = [r for r in by_report.since(0) if r['k'] == 'pose']
    assert poses == [r for r in by_pose.since(0) if r['k'] == 'pose'] and len(poses) == 40
    assert any(r['yaw'] == 0.0 for r in poses) and any(abs(r['yaw']) > 2.5 for r in poses)

    s = MapState(poses_from_reports=True)
    for v, t, xy, nxt in steps[:9]:
        s.ingest(T.REPORTS, String(data=json.dumps(
            {'vehicle': v, 't': t, 'mode': 'search', 'position': xy, 'next_position': nxt})))
    assert s.sample_poses() == 2 and s.sample_poses() == 0
    poses = [(r['v'], r['t']) for r in s.since(0) if r['k'] == 'pose']
    assert poses == [('uav_1', 8007.0), ('ugv_2', 8008.0)]  # the latest of each, team order
    plain = MapState()  # without the option the reports give no poses
    for v, t, xy, nxt in steps:
        plain.ingest(T.REPORTS, String(data=json.dumps(
            {'vehicle': v, 't': t, 'mode': 'search', 'position': xy, 'next_position': nxt})))
    assert plain.sample_poses() == 0 and not [r for r in plain.since(0) if r['k'] == 'pose']


def test_map_curves_mark_the_lkp():
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim.web.state import MapState
    ctx = MissionContext.from_scenario(load_scenario('example1'))
    s = MapState()
    s.ingest(T.ISO_CURVES, C.curves_to_markers(ctx.curves, 8100.0, (0, 50, 100)))
    (rec,) = s.since(0)
    lkp, mid, out = rec['lines']
    assert lkp.get('lkp') and lkp['pts'] == [[0.0, 0.0]] and lkp['label'] == '0%'
    assert not mid.get('lkp') and len(mid['pts']) == 181 and out['label'] == '100%'
    r_mid = np.hypot(*np.array(mid['pts']).T)
    r_out = np.hypot(*np.array(out['pts']).T)
    assert np.all(r_out > r_mid)


def test_map_terrain_drawn_in_the_background_is_not_drawn_again_from_the_grids(monkeypatch,
                                                                              capsys):
    """A terrain given at start is drawn in a thread; the world's grids, arriving meanwhile,
    are not drawn again; if that drawing fails, the grids are drawn."""
    import threading
    import wisar_sim.viz as viz
    from wisar_msgs_py.terrain import Terrain
    from wisar_sim.web.state import MapState

    elev = np.add.outer(np.arange(40.0), np.arange(50.0))
    tr = Terrain((-100.0, -80.0), 5.0, elev, np.zeros(elev.shape, bool),
                 np.zeros(elev.shape, bool))
    grids = {T.OBSTACLES: 'obstacles', T.TREE_COVER: 'tree_cover', T.ELEVATION: 'elevation'}
    msgs = C.terrain_to_grids(tr, stamp_s=8000.0)
    real, release, drawn = viz.terrain_raster, threading.Event(), []

    def slow(terrain, view, px):
        drawn.append(terrain)
        assert release.wait(30)
        if len(drawn) == 1 and fail:
            raise RuntimeError('drawing failed')
        return real(terrain, view, px)
    monkeypatch.setattr(viz, 'terrain_raster', slow)
    for fail in (False, True):
        drawn.clear()
        release.clear()
        s = MapState()
        th = s.draw_terrain_in_background(tr)
        for topic, key in grids.items():  # the grids come while it draws
            s.ingest(topic, msgs[key])
        assert len(drawn) == 1
        release.set()
        th.join(30)
        if fail:  # said, and the next grid message draws the world's terrain
            assert s.terrain_png() is None
            assert 'RuntimeError: drawing failed' in capsys.readouterr().err
            s.ingest(T.ELEVATION, msgs['elevation'])
        assert s.terrain_png() is not None and len(drawn) == 1 + fail
        assert [r['k'] for r in s.since(0)] == ['terrain']
        if fail:  # drawn from the grids: the same cells
            assert drawn[1] is not tr and drawn[1].elevation_m.shape == elev.shape
        else:
            assert drawn == [tr]


# ------------------------------------------------------------------------------- refusals
@pytest.mark.parametrize('argv, problem', [
    (['--port', '0'], '--port: must be between 1 and 65535'),
    (['--bag', '/nonexistent/bag'], '--bag: /nonexistent/bag: not a bag directory'),
    (['--prot', '80'], 'unrecognized arguments: --prot'),
])
def test_watch_refuses_bad_options(argv, problem, capsys):
    from wisar_sim.web.server import main
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0], err


def test_watch_refuses_a_port_in_use(tmp_path, capsys):
    import socket
    from wisar_sim.web.server import main
    from wisar_sim.bag import BagWriter
    w = BagWriter(tmp_path / 'b')
    w.close()
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(['--bag', str(tmp_path / 'b'), '--port', str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f'wisar_watch: --port: cannot serve on 127.0.0.1:{port}'), err


def test_replay_refuses_a_bag_it_cannot_draw(tmp_path, capsys):
    from wisar_sim.bag import BagWriter
    from wisar_sim.replay import main
    assert main(['--bag', str(tmp_path / 'none'), '--out', str(tmp_path / 'o')]) == 2
    w = BagWriter(tmp_path / 'b')  # no scenario in its metadata
    w.close()
    assert main(['--bag', str(tmp_path / 'b'), '--out', str(tmp_path / 'o')]) == 2
    assert main(['--bag', str(tmp_path / 'b'), '--seed', '3', '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert 'not a bag directory' in err[0]
    assert 'was not recorded by run_team.sh --record' in err[1]
    assert '--seed and --method do not apply' in err[2]


def test_run_team_refuses_bad_recording_options(tmp_path, capsys):
    from wisar_sim.team import main
    (tmp_path / 'there').mkdir()
    assert main(['--record', str(tmp_path / 'there')]) == 2
    assert main(['--web', '70000']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].endswith('already exists (a bag goes into a new directory)')
    assert '--web: must be a port number between 1 and 65535, got 70000' in err[1]
