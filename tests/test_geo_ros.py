"""A geo-referenced team over ROS in one process: the world latches the map frame's origin on
/world/origin and every vehicle publishes its NavSatFix beside its pose, which the geodesics
put back on the pose within 0.5 m."""

from __future__ import annotations

import math

import numpy as np
import pytest

import geo_fixtures as F
import rosproc
from test_nodes_inprocess import Nodes

pytestmark = pytest.mark.ros


@pytest.fixture
def nodes(ros_context, ros_executor):
    n = Nodes(ros_context, ros_executor)
    yield n
    n.close()


def test_world_origin_and_vehicle_fixes(tmp_path, nodes, ros_executor):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import NavSatFix, NavSatStatus
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py import topics as T
    from wisar_msgs_py.scenario import load_scenario

    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: 350.0 + 0.02 * e)
    team = {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30, 'altitude_m': 75},
            'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5}}
    sc = load_scenario(F.scenario(tmp_path, team=team,
                                  time={'start_s': 600, 'end_s': 700, 'step_s': 2.0}))
    ctx = MissionContext.from_scenario(sc)
    hb = dict(heartbeat_timeout_s=30.0)
    fixes = {n: {} for n in ctx.uav_names + ctx.ugv_names}
    poses = {n: {} for n in fixes}
    viewer = nodes.plain('map_viewer')
    for n in fixes:
        viewer.create_subscription(
            NavSatFix, T.vehicle_topic(n, T.FIX),
            lambda m, n=n: fixes[n].setdefault(C.stamp_to_ns(m.header.stamp), m),
            T.QOS_FIX.profile())
        viewer.create_subscription(
            PoseStamped, T.vehicle_topic(n, T.POSE),
            lambda m, n=n: poses[n].setdefault(C.stamp_to_ns(m.header.stamp), m),
            T.QOS_POSE.profile())
    world = nodes.world(ctx, **hb)
    nodes.coordinator(ctx, **hb)
    for v in ctx.vehicles:
        nodes.vehicle(ctx, v.name, **hb)
    rosproc.spin_until(ros_executor, lambda: world.finished.done(), 120, 'the search to end')

    # a latecomer still gets the origin
    late = nodes.plain('late_viewer')
    got = []
    late.create_subscription(NavSatFix, T.ORIGIN, got.append, T.QOS_ORIGIN.profile())
    rosproc.spin_until(ros_executor, lambda: got, 30, 'the latched origin')
    o = got[0]
    assert (o.latitude, o.longitude) == (pytest.approx(F.LAT0, abs=1e-9),
                                         pytest.approx(F.LON0, abs=1e-9))
    assert o.header.frame_id == T.FRAME_MAP
    assert o.altitude == pytest.approx(float(ctx.terrain.elevation(np.zeros(2))), abs=1e-6)

    rosproc.spin_until(ros_executor, lambda: all(len(f) >= ctx.n_steps for f in fixes.values()),
                       30, 'every fix')
    for name in fixes:
        spec = ctx.spec(name)
        both = sorted(set(fixes[name]) & set(poses[name]))
        assert len(both) >= ctx.n_steps
        for k in both:
            f, p = fixes[name][k], poses[name][k]
            assert f.header.frame_id == T.vehicle_frame(name)
            assert f.status.status == NavSatStatus.STATUS_FIX
            x, y = F.map_of(np.array([f.longitude]), np.array([f.latitude]))
            assert math.hypot(x[0] - p.pose.position.x, y[0] - p.pose.position.y) < 0.5
            xy = np.array([p.pose.position.x, p.pose.position.y])
            if spec.kind == 'uav':
                want = float(ctx.terrain.elevation(np.asarray(spec.start))) + 75.0
            else:
                want = float(ctx.terrain.elevation(xy))
            assert f.altitude == pytest.approx(want, abs=1e-6)
        moved = [fixes[name][k] for k in both]
        assert max(abs(m.latitude - moved[0].latitude) + abs(m.longitude - moved[0].longitude)
                   for m in moved) > 1e-5, f'{name} moves on the map'


def test_no_geo_topics_without_a_geographic_origin(nodes, ros_executor):
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py import topics as T
    from wisar_msgs_py.scenario import load_scenario
    ctx = MissionContext.from_scenario(load_scenario('example1'))
    nodes.world(ctx)
    uav = nodes.vehicle(ctx, 'uav_1')
    rosproc.spin_until(ros_executor, lambda: T.OBSTACLES in {
        n for n, _ in nodes.nodes[0].get_topic_names_and_types()}, 30, 'the graph')
    names = {n for n, _ in nodes.nodes[0].get_topic_names_and_types()}
    assert T.ORIGIN not in names and T.vehicle_topic('uav_1', T.FIX) not in names
    assert uav.fixer is None
