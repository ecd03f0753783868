"""Field exports read back with independent code: GeoJSON through json and pyproj's
geodesics, KML and GPX through an XML parser, QGroundControl plans through json.  Points go
back into the map frame within 0.5 m of the plans, curve vertices onto the radii that
``wisar_isoprob --json`` prints within 1 m."""

from __future__ import annotations

import datetime
import json
import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import geo_fixtures as F

ROOT = Path(__file__).resolve().parents[1]
TIMES = [900.0, 1200.0]
PCTS = [10.0, 50.0, 90.0, 100.0]
KML = '{http://www.opengis.net/kml/2.2}'
GPX = '{http://www.topografix.com/GPX/1/1}'


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    """A small geo scenario (a DEM with a ridge, an obstacle), exported once."""
    from wisar_sim.export import main
    d = tmp_path_factory.mktemp('export')
    F.utm_raster(d / 'dem.tif', lambda e, n: 400.0 + 200.0 / (1 + np.exp(-(e - 700) / 80)))
    F.write_geojson(d / 'ob.geojson', [{'type': 'Polygon',
                                        'coordinates': [F.square_m(-900, -200, -700, 300)]}])
    team = {'uavs': {'speed_mps': 20, 'radius_m': 30,
                     'vehicles': [{}, {'altitude_m': 110, 'speed_mps': 15}]},
            'ugvs': {'count': 2, 'speed_mps': 3, 'radius_m': 5}}
    p = F.scenario(d, team=team, obstacles={'path': 'ob.geojson'})
    out = d / 'out'
    assert main(['--scenario', str(p), '--times', *map(str, TIMES), '--percentiles',
                 *map(str, PCTS), '--out', str(out)]) == 0
    return p, out


@pytest.fixture(scope='module')
def reference(exported):
    """The plan and the radii, computed apart from the export: the team plan of a fresh
    context, and the radii ``wisar_isoprob --json`` prints."""
    import contextlib
    import io

    from wisar_coordinator.context import MissionContext
    from wisar_coordinator.isoprob_cli import main as isoprob
    from wisar_msgs_py.scenario import load_scenario
    p, _ = exported
    sc = load_scenario(p)
    ctx = MissionContext.from_scenario(sc)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert isoprob(['--scenario', str(p), '--times', *map(str, TIMES), '--percentiles',
                        *map(str, PCTS), '--json']) == 0
    return sc, ctx, ctx.team_plan(), json.loads(buf.getvalue())


def _check_ring_on_radii(lonlat, t, p, radii):
    """The ring's vertices, back in the map frame by geodesics, lie on the radii."""
    lon, lat = np.asarray(lonlat, float).T
    assert (lon[0], lat[0]) == (lon[-1], lat[-1]), 'closed ring'
    x, y = F.map_of(lon[:-1], lat[:-1])
    i = radii['times_s'].index(t)
    j = radii['percentiles'].index(p)
    r_want = np.asarray(radii['radius_m'][i][j])
    th_want = np.asarray(radii['bearings_rad'])
    assert x.size == r_want.size
    th = np.mod(np.arctan2(y, x), 2 * math.pi)
    dth = np.abs((th - th_want + math.pi) % (2 * math.pi) - math.pi)
    assert np.all(dth[r_want > 5] < 1e-3)
    np.testing.assert_allclose(np.hypot(x, y), r_want, atol=1.0)
    # counter-clockwise exterior ring (RFC 7946): positive shoelace area
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


def test_curves_geojson_round_trip(exported, reference):
    _, out = exported
    _, _, _, radii = reference
    doc = json.loads((out / 'curves.geojson').read_text())
    assert doc['type'] == 'FeatureCollection'
    feats = doc['features']
    assert sorted((f['properties']['t_s'], f['properties']['percentile']) for f in feats) == \
        sorted((t, p) for t in TIMES for p in PCTS)
    for f in feats:
        g = f['geometry']
        assert f['type'] == 'Feature' and g['type'] == 'Polygon' and len(g['coordinates']) == 1
        _check_ring_on_radii(g['coordinates'][0], f['properties']['t_s'],
                             f['properties']['percentile'], radii)
        assert f['properties']['time_utc'].startswith('2024-05-01T12:')


def test_curves_kml_round_trip(exported, reference):
    _, out = exported
    _, _, _, radii = reference
    root = ET.parse(out / 'curves.kml').getroot()
    assert root.tag == f'{KML}kml'
    marks = root.findall(f'.//{KML}Placemark')
    assert len(marks) == len(TIMES) * len(PCTS)
    for pm in marks:
        data = {d.get('name'): float(d.find(f'{KML}value').text)
                for d in pm.findall(f'{KML}ExtendedData/{KML}Data')}
        text = pm.find(f'.//{KML}outerBoundaryIs/{KML}LinearRing/{KML}coordinates').text
        lonlat = [tuple(map(float, c.split(',')[:2])) for c in text.split()]
        _check_ring_on_radii(lonlat, data['t_s'], data['percentile'], radii)
        when = pm.find(f'{KML}TimeStamp/{KML}when').text
        t = datetime.datetime.fromisoformat(when.replace('Z', '+00:00'))
        assert (t - datetime.datetime(2024, 5, 1, 12, tzinfo=datetime.timezone.utc)
                ).total_seconds() == pytest.approx(data['t_s'])


def test_plans_geojson_round_trip(exported, reference):
    _, out = exported
    sc, ctx, plan, _ = reference
    doc = json.loads((out / 'plans.geojson').read_text())
    by_name = {f['properties']['vehicle']: f for f in doc['features']}
    assert set(by_name) == {v.name for v in ctx.vehicles}
    for v in ctx.vehicles:
        f = by_name[v.name]
        tr = plan.trajectories[v.name]
        pr = f['properties']
        assert pr['kind'] == v.kind
        assert pr['start_s'] == pytest.approx(tr.t_start) and pr['end_s'] == pytest.approx(
            tr.t_end)
        assert f['geometry']['type'] == 'LineString'
        lon, lat = np.asarray(f['geometry']['coordinates'], float).T
        x, y = F.map_of(lon, lat)
        err = np.hypot(x - tr.xy[:, 0], y - tr.xy[:, 1])
        assert err.max() < 0.5
        np.testing.assert_allclose(pr['times_s'], tr.t, atol=1e-3)


def test_plans_gpx_round_trip(exported, reference):
    _, out = exported
    sc, ctx, plan, _ = reference
    root = ET.parse(out / 'plans.gpx').getroot()
    assert root.tag == f'{GPX}gpx' and root.get('version') == '1.1'
    tracks = root.findall(f'{GPX}trk')
    assert [t.find(f'{GPX}name').text for t in tracks] == [v.name for v in ctx.vehicles]
    base = datetime.datetime(2024, 5, 1, 12, tzinfo=datetime.timezone.utc)
    for trk, v in zip(tracks, ctx.vehicles):
        assert trk.find(f'{GPX}type').text == v.kind
        pts = trk.findall(f'{GPX}trkseg/{GPX}trkpt')
        lat = np.array([float(p.get('lat')) for p in pts])
        lon = np.array([float(p.get('lon')) for p in pts])
        ts = np.array([(datetime.datetime.fromisoformat(p.find(f'{GPX}time').text
                                                        .replace('Z', '+00:00')) - base)
                       .total_seconds() for p in pts])
        ele = np.array([float(p.find(f'{GPX}ele').text) for p in pts])
        tr = plan.trajectories[v.name]
        x, y = F.map_of(lon, lat)
        assert np.hypot(x - tr.xy[:, 0], y - tr.xy[:, 1]).max() < 0.5
        np.testing.assert_allclose(ts, tr.t, atol=1e-3)
        ground = ctx.terrain.elevation(tr.xy)
        if v.kind == 'ugv':
            np.testing.assert_allclose(ele, ground, atol=0.01)
        else:
            np.testing.assert_allclose(ele, ground[0] + v.altitude_m, atol=0.01)


def test_qgroundcontrol_plans_round_trip(exported, reference):
    _, out = exported
    sc, ctx, plan, _ = reference
    uavs = [v for v in ctx.vehicles if v.kind == 'uav']
    assert sorted(p.name for p in out.glob('*.plan')) == [f'{v.name}.plan' for v in uavs]
    for v in uavs:
        doc = json.loads((out / f'{v.name}.plan').read_text())
        assert (doc['fileType'], doc['version'], doc['groundStation']) == ('Plan', 1,
                                                                           'QGroundControl')
        m = doc['mission']
        assert m['version'] == 2 and m['cruiseSpeed'] == v.speed_mps
        items = m['items']
        assert [it['doJumpId'] for it in items] == list(range(1, len(items) + 1))
        assert all(it['type'] == 'SimpleItem' and len(it['params']) == 7 for it in items)
        speed = [it for it in items if it['command'] == 178]
        assert len(speed) == 1 and speed[0]['params'][1] == v.speed_mps
        wps = [it for it in items if it['command'] == 16]
        assert all(it['frame'] == 3 and it['params'][6] == v.altitude_m for it in wps)
        assert items.index(speed[0]) < items.index(wps[0])
        lat = np.array([it['params'][4] for it in wps])
        lon = np.array([it['params'][5] for it in wps])
        tr = plan.trajectories[v.name]
        x, y = F.map_of(lon, lat)
        assert np.hypot(x - tr.xy[:, 0], y - tr.xy[:, 1]).max() < 0.5
        home = m['plannedHomePosition']
        hx, hy = F.map_of(np.array([home[1]]), np.array([home[0]]))
        assert math.hypot(hx[0] - v.start[0], hy[0] - v.start[1]) < 0.5
    assert [json.loads((out / f'{v.name}.plan').read_text())['mission']['items'][2]
            ['params'][6] for v in uavs] == [60.0, 110.0]


def test_scenario_without_origin_is_refused_or_placed(tmp_path, capsys):
    """An [x, y] LKP: refused with one line naming lkp, through the script too; with
    --origin the map frame's origin is put at the given place (the local mode)."""
    from wisar_sim.export import main
    doc = {'name': 'local', 'seed': 2, 'time': {'start_s': 600, 'end_s': 900, 'step_s': 5},
           'lkp': [100, -50],
           'target': {'speed_mean_mps': 0.7, 'speed_std_mps': 0.2, 'sigma_theta_rad': 1.0,
                      'd_max_m': 100},
           'terrain': {'kind': 'flat', 'size_m': 4000, 'resolution_m': 40},
           'team': {'uavs': {'count': 1, 'speed_mps': 20, 'radius_m': 30}},
           'curves': {'samples': 500, 'bearings': 36, 'percentiles': 11}}
    import yaml
    p = tmp_path / 'local.yaml'
    p.write_text(yaml.safe_dump(doc))
    r = subprocess.run([str(ROOT / 'scripts/export.sh'), '--scenario', str(p), '--times',
                        '900', '--out', str(tmp_path / 'no')], capture_output=True, text=True,
                       timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith('wisar_export:')]
    assert r.returncode == 2 and len(lines) == 2  # the lkp_utc note and the refusal
    assert 'lkp: no geographic origin' in lines[-1] and '--origin' in lines[-1]
    assert not (tmp_path / 'no').exists()
    assert main(['--scenario', str(p), '--times', '900', '--out', str(tmp_path / 'o'),
                 '--origin', str(F.LAT0), str(F.LON0)]) == 0
    plan = json.loads((tmp_path / 'o' / 'uav_1.plan').read_text())
    home = plan['mission']['plannedHomePosition']
    hx, hy = F.map_of(np.array([home[1]]), np.array([home[0]]))
    assert (hx[0], hy[0]) == (pytest.approx(100, abs=0.5), pytest.approx(-50, abs=0.5))


@pytest.mark.parametrize('args, expect', [
    (['--times', '0'], '--times: must lie in (0, time.end_s = 1200]'),
    (['--times', '5000'], '--times: must lie in'),
    (['--times', '900', '--percentiles', '0'], '--percentiles: must lie in (0, 100]'),
    (['--times', '900', '--origin', '10', '10'], '--origin: '),
])
def test_bad_arguments(tmp_path, capsys, args, expect):
    from wisar_sim.export import main
    F.flat_dem(tmp_path)
    p = F.scenario(tmp_path)
    assert main(['--scenario', str(p), '--out', str(tmp_path / 'o'), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0]
