"""A geo-referenced search through scripts/run_team.sh, with real processes: a monitor
started mid-run gets the latched /world/origin and a vehicle's NavSatFix from
``scripts/ros2 topic echo``, and the run ends cleanly with nothing left behind."""

from __future__ import annotations

import numpy as np
import pytest

import geo_fixtures as F
import rosproc
import teamproc

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _field(text, name):
    for line in text.splitlines():
        if line.startswith(f'{name}:'):
            return float(line.split(':', 1)[1])
    raise AssertionError(f'no {name} in {text!r}')


def test_geo_team_publishes_origin_and_fixes(procs, tmp_path):
    F.utm_raster(tmp_path / 'dem.tif', lambda e, n: 350.0 + 0.02 * e)
    team = {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30},
            'ugvs': {'count': 1, 'speed_mps': 3, 'radius_m': 5}}
    p = F.scenario(tmp_path, team=team, time={'start_s': 600, 'end_s': 700, 'step_s': 2.0})
    run_dir = tmp_path / 'run'
    child = teamproc.run_team(procs, run_dir, '--scenario', str(p), '--realtime-factor', '5',
                              '--summary', str(tmp_path / 'summary.json'))
    # with the type given, echo waits for the vehicle to come up
    echo_fix = procs.spawn([rosproc.ROS2, 'topic', 'echo', '--once', '/uav_1/fix',
                            'sensor_msgs/msg/NavSatFix'], name='echo_fix')
    assert echo_fix.wait_exit(120) == 0, echo_fix.describe()
    out = echo_fix.stdout()
    assert 'frame_id: uav_1/base_link' in out
    lat, lon = _field(out, 'latitude'), _field(out, 'longitude')
    x, y = F.map_of(np.array([lon]), np.array([lat]))
    assert np.hypot(x, y)[0] < 2000.0  # on the map about the LKP
    # a latecomer without a type: echo matches the latched publisher and gets the origin
    echo_origin = procs.spawn([rosproc.ROS2, 'topic', 'echo', '--once', '/world/origin'],
                              name='echo_origin')
    assert echo_origin.wait_exit(60) == 0, echo_origin.describe()
    o = echo_origin.stdout()
    assert _field(o, 'latitude') == pytest.approx(F.LAT0, abs=1e-9)
    assert _field(o, 'longitude') == pytest.approx(F.LON0, abs=1e-9)
    pids = teamproc.pids(run_dir)
    assert child.wait_exit(180) == 0, child.describe()
    teamproc.assert_nothing_left(run_dir, pids)
    s = teamproc.summary(tmp_path / 'summary.json')
    assert s['scenario'] == 'geo_test'
