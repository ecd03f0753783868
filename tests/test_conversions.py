"""Conversions between the core's types and standard messages, topic/QoS tables, node
parameters and the liveness helpers (no ROS graph involved)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from wisar_msgs_py import conversions as C
from wisar_msgs_py import params as P
from wisar_msgs_py import topics as T
from wisar_msgs_py.liveness import Watchdog, hold_then_continue, plan_changed
from wisar_msgs_py.mission import Command, Identification, Observation, Report, Sighting
from wisar_msgs_py.terrain import Terrain
from wisar_msgs_py.types import Event, Trajectory

TEAM = {'uav_1', 'uav_2', 'ugv_1', 'ugv_2'}


def _traj(rng, n=50, t0=8000.0):
    t = t0 + np.cumsum(rng.uniform(0.01, 3.0, n))
    return Trajectory(t, rng.normal(0, 1000, (n, 2)))


# ------------------------------------------------------------------------------- time
def test_stamps_round_to_the_nearest_nanosecond():
    rng = np.random.default_rng(1)
    for t in rng.uniform(0, 2e4, 200):
        st = C.to_stamp(t)
        assert 0 <= st.nanosec < 1_000_000_000
        assert C.stamp_to_ns(st) == round(t * 1e9)
        assert abs(C.from_stamp(st) - t) <= 5e-10 + 1e-12 * t


# ------------------------------------------------------------------------------- paths
def test_trajectory_path_round_trip_keeps_every_pose_and_its_stamp():
    rng = np.random.default_rng(2)
    tr = _traj(rng)
    msg = C.trajectory_to_path(tr, stamp_s=8001.5)
    assert msg.header.frame_id == T.FRAME_MAP
    assert C.from_stamp(msg.header.stamp) == pytest.approx(8001.5)
    assert len(msg.poses) == len(tr)
    for i in (0, 17, len(tr) - 1):
        p = msg.poses[i]
        assert C.stamp_to_ns(p.header.stamp) == round(tr.t[i] * 1e9)
        assert (p.pose.position.x, p.pose.position.y) == tuple(tr.xy[i])
    # orientation faces the next pose
    yaw = C.quaternion_yaw(msg.poses[3].pose.orientation)
    d = tr.xy[4] - tr.xy[3]
    assert yaw == pytest.approx(math.atan2(d[1], d[0]))
    back = C.path_to_trajectory(msg)
    assert_array_equal(back.xy, tr.xy)
    assert_allclose(back.t, tr.t, rtol=0, atol=1e-9)


def test_path_validation_names_the_problem():
    rng = np.random.default_rng(3)
    msg = C.trajectory_to_path(_traj(rng, 5))
    msg.poses[2].pose.position.y = float('nan')
    with pytest.raises(C.MessageError, match=r'poses\[2\].pose.position: must be finite'):
        C.path_to_trajectory(msg)
    msg = C.trajectory_to_path(_traj(rng, 5))
    msg.poses[3].header.stamp = msg.poses[2].header.stamp
    with pytest.raises(C.MessageError, match=r'poses\[3\].header.stamp: times must increase'):
        C.path_to_trajectory(msg)
    msg = C.trajectory_to_path(_traj(rng, 5))
    msg.header.frame_id = 'odom'
    with pytest.raises(C.MessageError, match="frame_id: must be 'map'"):
        C.path_to_trajectory(msg)
    msg.header.frame_id = 'map'
    msg.poses = []
    with pytest.raises(C.MessageError, match='empty'):
        C.path_to_trajectory(msg)


# ------------------------------------------------------------------------------- targets
def test_sighting_odometry_round_trip_is_exact():
    rng = np.random.default_rng(4)
    for _ in range(50):
        s = Sighting(tuple(rng.normal(0, 3000, 2)), tuple(rng.normal(0, 1, 2)))
        m = C.sighting_to_odometry(s, 9000.25)
        assert m.header.frame_id == 'map' and m.child_frame_id == 'map'
        assert C.quaternion_yaw(m.pose.pose.orientation) == pytest.approx(
            math.atan2(s.velocity[1], s.velocity[0]))
        assert C.odometry_to_sighting(m) == s


def test_odometry_with_nan_or_wrong_frame_is_refused():
    m = C.sighting_to_odometry(Sighting((1.0, 2.0), (0.5, 0.0)), 1.0)
    m.twist.twist.linear.y = float('nan')
    with pytest.raises(C.MessageError, match='twist.twist.linear.y: must be finite'):
        C.odometry_to_sighting(m)
    m = C.sighting_to_odometry(Sighting((1.0, 2.0)), 1.0)
    m.child_frame_id = 'base_link'
    with pytest.raises(C.MessageError, match='child_frame_id'):
        C.odometry_to_sighting(m)


def test_pose_stamped_position_and_heading():
    m = C.pose_stamped((3.5, -2.0), 8003.0, heading_rad=1.0)
    assert C.pose_xy(m) == (3.5, -2.0)
    assert C.quaternion_yaw(m.pose.orientation) == pytest.approx(1.0)
    assert C.stamp_to_ns(m.header.stamp) == 8003 * 10 ** 9
    assert C.heading((0, 0), (0, 2)) == pytest.approx(math.pi / 2)
    assert C.heading((1, 1), (1, 1)) is None


# ------------------------------------------------------------------------------- records
def _wire(enc, name=None):
    """What a receiver gets: the record parsed from its String, attachments as sent."""
    return C.loads(enc.to_string().data)


def test_report_round_trip_through_record_and_attachments():
    s1 = Sighting((10.0, -20.5), (0.25, -0.5))
    s2 = Sighting((11.0, -19.0), (0.0, 0.1))
    rep = Report('uav_1', 61, 8061.0, (1.5, 2.25), (100.125, 2.0), 'search', sighting=s1,
                 new_detection=True, sightings=(s1, s2), info={'note': [1, 2]})
    enc = C.encode_report(rep)
    d = _wire(enc)
    assert d['n_odom'] == 3 and d['stamp_ns'] == 8061 * 10 ** 9
    odoms = enc.odoms['uav_1']
    assert all(C.stamp_to_ns(m.header.stamp) == d['stamp_ns'] for m in odoms)
    assert C.decode_report(d, odoms, TEAM) == rep
    idn = Identification((5.0, 6.0), True)
    rep2 = Report('ugv_2', 3, 8003.0, (5.0, 6.0), (5.0, 6.0), 'intercept', identification=idn,
                  reached=True)
    enc2 = C.encode_report(rep2)
    assert C.decode_report(_wire(enc2), enc2.odoms['ugv_2'], TEAM) == rep2


@pytest.mark.parametrize('mutate, problem', [
    (lambda d: d.update(vehicle='uav_9'), "unknown vehicle 'uav_9'"),
    (lambda d: d.update(vehicle='robot'), 'not a vehicle name'),
    (lambda d: d.update(next_position=[1.0]), r'next_position: must be \[x, y\]'),
    (lambda d: d.update(position=[1.0, 1e400]), r'position\[1\]: must be finite'),
    (lambda d: d.update(k='3'), 'k: must be a whole number'),
    (lambda d: d.update(colour='red'), 'colour: unknown field'),
    (lambda d: d.update(sighting={'@odom': 5}), 'no attachment 5'),
    (lambda d: d.update(type='commands'), "type: must be 'report'"),
])
def test_malformed_report_records_are_refused_with_a_reason(mutate, problem):
    rep = Report('uav_1', 1, 8001.0, (0.0, 0.0), (1.0, 0.0), 'search')
    d = _wire(C.encode_report(rep))
    mutate(d)
    with pytest.raises(C.MessageError, match=problem):
        C.decode_report(d, [], TEAM)


def test_json_nan_and_non_objects_are_refused():
    with pytest.raises(C.MessageError, match='non-finite'):
        C.loads('{"t": NaN}')
    with pytest.raises(C.MessageError, match='JSON object'):
        C.loads('[1, 2]')
    with pytest.raises(C.MessageError, match='not valid JSON'):
        C.loads('{"t": ')
    with pytest.raises(ValueError):
        C.dumps({'t': float('nan')})  # a sender never produces NaN


def test_command_batch_round_trip_per_vehicle():
    rng = np.random.default_rng(5)
    plan1, plan2 = _traj(rng, 30), _traj(rng, 8)
    cmds = [Command('uav_1', 4, 'plan', plan=plan1, range_pct=(0.0, 48.0), epoch=1,
                    skip_pct=(10.0, 30.0)),
            Command('ugv_2', 4, 'intercept', uav='uav_1',
                    sighting=Sighting((5.0, 6.0), (0.3, 0.4))),
            Command('uav_1', 4, 'track', uav='uav_1', sighting=Sighting((7.0, 8.0))),
            Command('ugv_1', 4, 'plan', plan=plan2, curve_pct=50.0)]
    enc = C.encode_commands(4, 8004.0, 8005.0, cmds, lost=['uav_2'],
                            positions={'uav_1': (1.0, 2.0), 'ugv_1': (3.0, 4.5)})
    b = C.parse_commands(_wire(enc), TEAM)
    assert (b.k, b.t, b.stamp_ns, b.done, b.lost) == (4, 8004.0, 8005 * 10 ** 9, False,
                                                       ('uav_2',))
    assert b.positions == {'uav_1': (1.0, 2.0), 'ugv_1': (3.0, 4.5)}
    assert b.attach == {'uav_1': (1, 1), 'ugv_2': (1, 0), 'ugv_1': (0, 1)}
    got = {n: C.decode_commands_for(b, n, enc.odoms.get(n, []), enc.paths.get(n, []), TEAM)
           for n in b.commands}
    assert [c.kind for c in got['uav_1']] == ['plan', 'track']
    assert got['uav_1'][0].range_pct == (0.0, 48.0) and got['uav_1'][0].epoch == 1
    assert got['uav_1'][0].skip_pct == (10.0, 30.0)
    assert_array_equal(got['uav_1'][0].plan.xy, plan1.xy)
    assert_allclose(got['uav_1'][0].plan.t, plan1.t, rtol=0, atol=1e-9)
    assert got['uav_1'][1].sighting == Sighting((7.0, 8.0))
    assert got['ugv_2'] == [cmds[1]]
    assert got['ugv_1'][0].curve_pct == 50.0
    assert C.decode_commands_for(b, 'uav_2', [], [], TEAM) == []


def test_command_batch_with_a_stranger_is_refused():
    enc = C.encode_commands(0, 8000.0, 8001.0, [Command('uav_7', 0, 'end')])
    with pytest.raises(C.MessageError, match="unknown vehicle 'uav_7'"):
        C.parse_commands(_wire(enc), TEAM)
    enc = C.encode_commands(0, 8000.0, 8001.0, [], positions={'ugv_1': (0.0, 0.0)})
    d = _wire(enc)
    d['positions']['ugv_1'] = [0.0, None]
    with pytest.raises(C.MessageError, match=r'positions.ugv_1\[1\]: must be a number'):
        C.parse_commands(d, TEAM)


def test_observation_batch_round_trip():
    obs = {'uav_1': Observation('uav_1', 7, 8007.0,
                                sightings=(Sighting((1.0, 2.0), (0.1, 0.2)),)),
           'ugv_1': Observation('ugv_1', 7, 8007.0,
                                identifications=(Identification((3.0, 4.0), False),
                                                 Identification((3.5, 4.0), True))),
           'uav_2': Observation('uav_2', 7, 8007.0)}
    enc = C.encode_observations(7, 8007.0, obs)
    b = C.parse_observations(_wire(enc), TEAM)
    assert b.k == 7 and b.n_odom('ugv_1') == 2 and b.n_odom('uav_2') == 0
    for n, o in obs.items():
        assert C.decode_observation_for(b, n, enc.odoms.get(n, []), TEAM) == o


def test_attachments_wait_for_their_count_and_keep_order():
    att = C.Attachments()
    msgs = [C.sighting_to_odometry(Sighting((float(i), 0.0)), 8001.0) for i in range(3)]
    other = C.sighting_to_odometry(Sighting((9.0, 9.0)), 8000.0)
    att.add(msgs[0])
    att.add(other)
    ns = C.stamp_ns(8001.0)
    assert att.take(ns, 2) is None and att.count(ns) == 1
    att.add(msgs[1])
    att.add(msgs[2])
    assert att.take(ns, 2) == msgs[:2]
    assert att.take(ns, 0) == []
    assert att.drop_before(ns) == 1
    assert len(att) == 1 and att.take(ns, 1) == [msgs[2]]


# ------------------------------------------------------------------------------- events, heartbeat
def test_event_string_round_trip_and_refusals():
    ev = Event('dispatch', 8061.0, {'uav': 'uav_2', 'ugv': 'ugv_10', 'position': (1.5, -2.0)})
    msg = C.event_to_string(ev)
    back = C.string_to_event(msg)
    assert back.type == 'dispatch' and back.t == 8061.0
    assert back.fields == {'uav': 'uav_2', 'ugv': 'ugv_10', 'position': [1.5, -2.0]}
    msg.data = '{"t": 1.0, "type": "party"}'
    with pytest.raises(C.MessageError, match='event type'):
        C.string_to_event(msg)
    msg.data = '{"t": Infinity, "type": "found"}'
    with pytest.raises(C.MessageError):
        C.string_to_event(msg)


def test_heartbeat_round_trip():
    hb = C.heartbeat('uav_3', 'failsafe', ready=True, k=42)
    assert hb.level == hb.OK
    assert C.heartbeat_info(hb) == {'name': 'uav_3', 'state': 'failsafe', 'ready': True,
                                    'k': 42, 'busy': False, 'inputs': 'uav_3'}
    assert [kv.key for kv in hb.values] == ['ready', 'k', 'busy']  # its own inputs: unsaid
    # a vehicle of a process whose team-wide subscriptions uav_1 holds says so
    hb = C.heartbeat('ugv_2', 'running', ready=True, inputs='uav_1')
    assert C.heartbeat_info(hb, 'ugv_2')['inputs'] == 'uav_1'
    hb = C.heartbeat('coordinator', 'starting', ready=False, busy=True)
    assert hb.level == hb.WARN and C.heartbeat_info(hb)['k'] is None
    assert C.heartbeat_info(hb)['busy'] is True
    # not a node's heartbeat: refused, naming the field
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    with pytest.raises(C.MessageError, match=r'heartbeat.name: must be .uav_3., got .uav_9.'):
        C.heartbeat_info(C.heartbeat('uav_9', 'running', ready=True), 'uav_3')
    for key, value in (('k', 'NaN'), ('k', '1.5'), ('ready', 'yes'), ('busy', '1'),
                       ('inputs', 'world'), ('inputs', '')):
        bad = DiagnosticStatus(name='uav_9', values=[KeyValue(key=key, value=value)])
        with pytest.raises(C.MessageError, match=f'heartbeat.values.{key}: '):
            C.heartbeat_info(bad)


# ------------------------------------------------------------------------------- terrain, curves
def test_terrain_layers_follow_the_grid_convention():
    rng = np.random.default_rng(6)
    ny, nx = 7, 11
    elev = rng.uniform(100.0, 160.0, (ny, nx))
    trees = rng.random((ny, nx)) < 0.3
    obst = rng.random((ny, nx)) < 0.2
    tr = Terrain((-110.0, -70.0), 20.0, elev, trees, obst)
    grids = C.terrain_to_grids(tr, stamp_s=8000.0)
    for key, grid in grids.items():
        assert grid.info.width == nx and grid.info.height == ny
        assert grid.info.resolution == pytest.approx(20.0)
        assert (grid.info.origin.position.x, grid.info.origin.position.y) == (-110.0, -70.0)
        assert grid.header.frame_id == 'map'
    vals, origin, res = C.grid_to_array(grids['obstacles'])
    assert_array_equal(vals, np.where(obst, 100, 0))
    # cell (iy, ix) holds the point at the cell centre: data[iy * width + ix]
    iy, ix = 4, 9
    centre = (-110.0 + (ix + 0.5) * 20.0, -70.0 + (iy + 0.5) * 20.0)
    assert bool(tr.traversable(np.array(centre))) == (grids['obstacles'].data[iy * nx + ix] == 0)
    assert_array_equal(C.grid_to_array(grids['tree_cover'])[0], np.where(trees, 100, 0))
    ev, _, _ = C.grid_to_array(grids['elevation'])
    assert ev.min() == 0 and ev.max() == 100
    assert_allclose(ev, np.rint((elev - elev.min()) / np.ptp(elev) * 100))
    assert grids['elevation'].info.origin.position.z == pytest.approx(elev.min())


def test_elevation_image_carries_metres_cell_for_cell():
    rng = np.random.default_rng(9)
    ny, nx = 6, 9
    elev = rng.uniform(-420.0, 4800.0, (ny, nx))  # the Dead Sea shore to an alpine summit
    tr = Terrain((-90.0, -60.0), 20.0, elev, np.zeros((ny, nx), bool), np.zeros((ny, nx), bool))
    img = C.elevation_to_image(tr, stamp_s=8000.0)
    assert (img.height, img.width, img.step) == (ny, nx, 4 * nx)
    assert img.encoding == '32FC1' and img.is_bigendian == 0 and img.header.frame_id == 'map'
    assert C.from_stamp(img.header.stamp) == 8000.0
    back = C.image_to_elevation(img)
    assert np.abs(back - elev).max() < 0.01  # metres, to 1 cm
    # the same cells as the grids: row 0 south, column 0 west
    grid = C.terrain_to_grids(tr)['elevation']
    assert (grid.info.height, grid.info.width) == back.shape
    iy, ix = 4, 7
    x = tr.origin_xy[0] + (ix + 0.5) * tr.resolution_m
    y = tr.origin_xy[1] + (iy + 0.5) * tr.resolution_m
    assert back[iy, ix] == pytest.approx(float(tr.elevation(np.array([[x, y]]))[0]), abs=0.01)
    # an independent reading of the bytes: little-endian float32, row by row
    raw = np.frombuffer(bytes(img.data), dtype='<f4').reshape(ny, nx)
    assert_allclose(raw, elev, atol=0.01)
    for field, value, words in (('encoding', 'mono8', 'must be 32FC1'), ('step', 3, 'step'),
                                ('height', ny + 1, 'bytes for')):
        bad = C.elevation_to_image(tr)
        setattr(bad, field, value)
        with pytest.raises(C.MessageError, match=words):
            C.image_to_elevation(bad)


def test_curves_become_closed_line_strips_on_the_curves():
    from wisar_coordinator.curves import IsoCurves
    nb = 36
    th = 2 * np.pi * np.arange(nb) / nb
    radius = np.empty((2, 3, nb))
    for i, t in enumerate((0.0, 100.0)):
        for j, p in enumerate((0.0, 50.0, 100.0)):
            radius[i, j] = (1 + t / 100) * (10 + p) * (1.2 + np.cos(th) * 0.1)
    curves = IsoCurves([0.0, 100.0], [0.0, 50.0, 100.0], th, radius, lkp=(5.0, -3.0))
    arr = C.curves_to_markers(curves, 50.0, (10, 50), n_points=72)
    assert [m.id for m in arr.markers] == [0, 1]
    for m, p in zip(arr.markers, (10, 50)):
        assert m.type == m.LINE_STRIP and m.header.frame_id == 'map'
        pts = np.array([[q.x, q.y] for q in m.points])
        assert len(pts) == 73
        assert_allclose(pts[0], pts[-1], atol=1e-9)
        ang = 2 * np.pi * np.arange(73) / 72
        assert_allclose(pts, curves.point(ang, 50.0, p))


# ------------------------------------------------------------------------------- topics, QoS
def test_vehicle_topic_names():
    assert T.vehicle_topic('uav_1', T.POSE) == '/uav_1/pose'
    assert T.heartbeat_topic('ugv_10') == '/ugv_10/heartbeat'
    assert T.heartbeat_topic('coordinator') == '/coordinator/heartbeat'
    for bad in ('uav_0', 'uav_01', 'car_1', 'uav'):
        assert not T.is_vehicle_name(bad)
        with pytest.raises(ValueError):
            T.vehicle_namespace(bad)


def test_qos_pairs_connect_and_latched_needs_both_ends():
    assert T.compatible(T.QOS_LATCHED, T.QOS_LATCHED)
    assert T.compatible(T.QOS_REPORTS_PUB, T.QOS_REPORTS_SUB)
    assert T.compatible(T.QOS_EVENTS, T.QOS_EVENTS)
    assert T.compatible(T.QOS_CLOCK_PUB, T.QOS_CLOCK_SUB)
    assert T.compatible(T.QOS_STEP, T.QOS_STEP)
    # a latched subscriber gets nothing from a volatile publisher, a reliable one nothing
    # from best effort: the table must never pair those
    assert not T.compatible(T.QosSpec(1), T.QOS_LATCHED)
    assert not T.compatible(T.QosSpec(1, reliable=False), T.QosSpec(1))
    latched = T.QOS_LATCHED.profile()
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert latched.reliability == ReliabilityPolicy.RELIABLE and latched.depth == 1


def test_shared_modules_do_not_import_rclpy():
    code = ('import sys, wisar_msgs_py.topics, wisar_msgs_py.conversions, '
            'wisar_msgs_py.params, wisar_msgs_py.liveness; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


# ------------------------------------------------------------------------------- params
def test_params_file_round_trip(tmp_path):
    st = P.NodeSettings(role='ugv', vehicle='ugv_3', scenario='/tmp/x.yaml', seed=32,
                        failsafe_hold_s=4.0)
    path = P.write_params_file(st, tmp_path / 'ugv_3.yaml')
    import yaml
    doc = yaml.safe_load(path.read_text())
    section = doc['/ugv_3/ugv_node']['ros__parameters']
    assert section['use_sim_time'] is True and section['vehicle'] == 'ugv_3'
    assert 'realtime_factor' not in section  # world only
    assert P.read_params_file(path, 'ugv', 'ugv_3') == st
    w = P.NodeSettings(role='world', realtime_factor=2.0)
    assert P.settings_to_params(w)['use_sim_time'] is False  # the clock's own source
    assert w.fully_qualified_name == '/world' and not w.lockstep


@pytest.mark.parametrize('kwargs, problem', [
    (dict(role='uav', vehicle='ugv_1'), 'vehicle: must name a uav'),
    (dict(role='uav', vehicle=''), 'vehicle: must name a uav'),
    (dict(role='world', realtime_factor=-1.0), 'realtime_factor: must be at least 0'),
    (dict(role='world', heartbeat_timeout_s=float('nan')), 'heartbeat_timeout_s: must be finite'),
    (dict(role='coordinator', seed=1.5), 'seed: must be a whole number'),
    (dict(role='pilot'), 'role: must be one of'),
])
def test_bad_settings_name_the_parameter(kwargs, problem):
    with pytest.raises(ValueError, match=problem):
        P.NodeSettings(**kwargs)


def test_mission_seed_defaults_to_the_scenarios():
    from wisar_msgs_py.scenario import load_scenario
    sc = load_scenario('example1')
    assert P.NodeSettings(role='world').mission_seed(sc) == sc.seed
    assert P.NodeSettings(role='world', seed=32).mission_seed(sc) == 32


def test_descriptors_carry_ranges_and_read_only():
    from rcl_interfaces.msg import ParameterType
    d = P.descriptor(next(p for p in P.PARAMETERS if p.name == 'heartbeat_timeout_s'))
    assert d.type == ParameterType.PARAMETER_DOUBLE and d.read_only
    assert d.floating_point_range[0].from_value == pytest.approx(0.05)
    d = P.descriptor(next(p for p in P.PARAMETERS if p.name == 'scenario'))
    assert d.type == ParameterType.PARAMETER_STRING and d.description


# ------------------------------------------------------------------------------- liveness
def test_watchdog_declares_silent_peers_once():
    now = [0.0]
    w = Watchdog(['uav_1', 'uav_2', 'coordinator'], 1.5, clock=lambda: now[0])
    w.beat('uav_1')
    now[0] = 10.0
    assert w.expired() == []  # not armed: never-seen peers are not judged yet
    w.beat('uav_1')
    w.arm()
    now[0] = 11.0
    w.beat('uav_1')
    w.beat('coordinator')
    assert w.expired() == []
    now[0] = 11.6
    assert w.expired() == ['uav_2']  # never seen: silent since the arming
    now[0] = 12.6
    assert sorted(w.expired()) == ['coordinator', 'uav_1']
    assert w.expired() == [] and not w.alive('uav_1')
    assert not w.beat('uav_1')  # a lost peer stays lost


def test_watchdog_excuses_peers_for_its_own_stall():
    now = [0.0]
    w = Watchdog(['uav_1', 'uav_2'], 1.5, clock=lambda: now[0])
    w.arm()
    w.beat('uav_1')
    w.beat('uav_2')
    now[0] = 6.0  # the watcher was busy for 6 s: the peers' beats are still queued
    w.excuse(6.0)
    assert w.expired() == []
    now[0] = 7.0
    w.beat('uav_1')
    now[0] = 7.6
    assert w.expired() == ['uav_2']
    # a peer already silent before the watcher's stall keeps that silence: 1.2 s of it
    # before a 3 s stall, lost 0.3 s after the stall (not 1.5 s after)
    w = Watchdog(['a', 'b'], 1.5, clock=lambda: now[0])
    now[0] = 0.0
    w.arm()
    w.beat('a')
    w.beat('b')
    now[0] = 1.0
    w.beat('b')
    now[0] = 1.2 + 3.0  # 'a' silent since 0, the watcher stalled from 1.2 to 4.2
    w.excuse(3.0)
    assert w.expired() == []
    now[0] = 4.2 + 0.31
    assert w.expired() == ['a']
    now[0] = 4.2 + 1.31  # 'b' had been silent 0.2 s before the stall
    assert w.expired() == ['b']


def test_hold_then_continue_holds_then_flies_the_rest_late():
    plan = Trajectory([0.0, 10.0, 20.0, 30.0], [[0, 0], [100, 0], [100, 100], [0, 100]])
    # on the plan at t = 15: hold 5 s, then the rest delayed by 5 s
    f = hold_then_continue(plan, 15.0, plan.position_at(15.0), 5.0, 10.0)
    assert_allclose(f.position_at([15.0, 17.0, 20.0]), [[100, 50]] * 3)
    assert_allclose(f.position_at([25.0, 30.0, 35.0]), plan.position_at([20.0, 25.0, 30.0]))
    # off the plan (tracking at (100, 80)): hold, fly back at 10 m/s, then the rest
    g = hold_then_continue(plan, 15.0, (100.0, 80.0), 5.0, 10.0)
    assert_allclose(g.position_at(20.0), [100, 80])
    assert_allclose(g.position_at(23.0), [100, 50])  # 30 m back at 10 m/s
    assert_allclose(g.position_at(28.0), plan.position_at(20.0))
    # no plan left: hold for good
    h = hold_then_continue(plan, 40.0, (0.0, 100.0), 5.0, 10.0)
    assert_allclose(h.position_at([40.0, 1e4]), [[0, 100], [0, 100]])
    assert not plan_changed(plan, plan) and plan_changed(plan, f)
