"""Scenario files: the shipped scenarios, mixed teams, and one clear line for each bad file."""

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from wisar_msgs_py.scenario import ScenarioError, load_scenario, parse_scenario, scenario_names
from wisar_msgs_py.terrain import Terrain

ROOT = Path(__file__).resolve().parents[1]
_REF = ROOT.parent / 'shared' / 'paper' / 'reference-results.yaml'
REF = yaml.safe_load(_REF.read_text()) if _REF.is_file() else None

GOOD = {
    'name': 'good',
    'seed': 4,
    'time': {'start_s': 3600, 'end_s': 7200},
    'lkp': [0, 0],
    'target': {'speed_mean_mps': 0.7, 'speed_std_mps': 0.23, 'sigma_theta_rad': 1.0,
               'd_max_m': 100, 'true_count': 1, 'false_count': 2},
    'terrain': {'kind': 'flat', 'size_m': 16000, 'resolution_m': 20},
    'team': {'uavs': {'count': 2, 'speed_mps': 50, 'radius_m': 30},
             'ugvs': {'count': 3, 'speed_mps': 5, 'radius_m': 5}},
    'method': 'am1',
    'sweep': {'ugv_radius_m': [5, 15, 30]},
}


def edit(path, value, doc=None):
    """A copy of GOOD (or doc) with the dotted ``path`` set to ``value`` (``...``: removed)."""
    import copy
    d = copy.deepcopy(doc or GOOD)
    keys = path.split('.')
    node = d
    for k in keys[:-1]:
        node = node[k]
    if value is ...:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


def test_shipped_scenarios_load_and_match_the_paper():
    assert scenario_names() == ['example1', 'example2', 'example3', 'geo_example', 'table1',
                                'table3']
    for name in scenario_names():
        sc = load_scenario(name)
        assert sc.name == name and sc.start_s < sc.end_s
    t1, t3 = load_scenario('table1'), load_scenario('table3')
    for sc, nuav in ((t1, 1), (t3, 3)):
        assert (sc.start_s, sc.end_s) == (3600, 7200)
        m = sc.target.model
        assert (m.speed_mean_mps, m.speed_std_mps, m.d_max_m) == (0.7, 0.23, 100)
        assert math.isclose(m.sigma_theta_rad, math.pi / 3, rel_tol=1e-9)
        assert len(sc.team.uavs) == nuav and len(sc.team.ugvs) == 15
        assert {v.speed_mps for v in sc.team.uavs} == {50} and {v.radius_m for v in
                                                                sc.team.uavs} == {30}
        assert {v.speed_mps for v in sc.team.ugvs} == {5}
        assert sc.sweep_ugv_radius_m == (5, 15, 30)
        assert [v.name for v in sc.team.ugvs][:2] == ['ugv_1', 'ugv_2']
    for name in ('example1', 'example2', 'example3'):
        sc = load_scenario(name)
        assert (sc.start_s, sc.end_s) == (8000, 11000)
        m = sc.target.model
        assert (m.speed_mean_mps, m.speed_std_mps, m.d_max_m) == (0.5, 0.166, 100)
        assert sc.team.uav_ranges_pct == ((0, 48), (48, 78), (78, 100))
        assert sc.team.ugv_curves_pct == (10, 30, 50, 70, 90)
        assert sc.team.ugv_per_curve == (1, 2, 2, 2, 3)
        assert {v.speed_mps for v in sc.team.uavs} == {100}
        assert {v.speed_mps for v in sc.team.ugvs} == {10}
        assert (sc.target.true_count, sc.target.false_count) == (1, 1)
        assert sc.terrain.kind == 'generated' and sc.terrain.obstacle_count > 0
    if REF is not None:
        ex = REF['illustrative_examples']
        sc = load_scenario('example1')
        assert [list(r) for r in sc.team.uav_ranges_pct] == ex['uavs']['ranges_pct']
        assert list(sc.team.ugv_per_curve) == ex['ugvs']['per_curve']


def test_mixed_teams_and_defaults():
    d = edit('team', {
        'uavs': [{'speed_mps': 50, 'radius_m': 30}, {'speed_mps': 80, 'radius_m': 25,
                                                     'start': [100, 0]}],
        'ugvs': {'radius_m': 5, 'vehicles': [{'speed_mps': 5}, {'speed_mps': 7,
                                                                'start': [0, -50]}],
                 'curves_pct': [20, 60], 'per_curve': [1, 1]},
    })
    d['lkp'] = [10, 20]
    sc = parse_scenario(d)
    assert [(v.name, v.speed_mps, v.radius_m, v.start) for v in sc.team.uavs] == [
        ('uav_1', 50, 30, (10, 20)), ('uav_2', 80, 25, (100, 0))]
    assert [(v.name, v.speed_mps, v.radius_m, v.start) for v in sc.team.ugvs] == [
        ('ugv_1', 5, 5, (10, 20)), ('ugv_2', 7, 5, (0, -50))]
    assert sc.team.ugv_curves_pct == (20, 60) and sc.team.ugv_per_curve == (1, 1)
    assert sc.method == 'am1' and sc.step_s == 1.0 and sc.target.start is None
    assert sc.curves.samples == 20000 and sc.curves.bearings == 360
    assert sc.with_ugv_radius(15).team.ugvs[1].radius_m == 15
    ugv_only = parse_scenario(edit('team', {'ugvs': {'count': 2, 'speed_mps': 5,
                                                     'radius_m': 5}}))
    assert ugv_only.team.uavs == () and len(ugv_only.team.ugvs) == 2


BAD = [
    # (what, document, key named, words of the problem)
    ('unknown top key', edit('colour', 'red'), 'colour', 'unknown key'),
    ('unknown nested key', edit('target.speed_mps', 1.0), 'target.speed_mps', 'unknown key'),
    ('unknown fleet key', edit('team.uavs.battery_wh', 80), 'team.uavs.battery_wh',
     'unknown key'),
    ('key of another terrain kind', edit('terrain.tree_fraction', 0.2),
     'terrain.tree_fraction', 'unknown key for kind flat'),
    ('wrong type: string', edit('seed', 'abc'), 'seed', 'must be a number'),
    ('wrong type: list', edit('time.end_s', [7200]), 'time.end_s', 'must be a number'),
    ('wrong type: boolean', edit('team.uavs.count', True), 'team.uavs.count',
     'must be a number'),
    ('wrong type: fraction', edit('team.ugvs.count', 2.5), 'team.ugvs.count',
     'whole number'),
    ('wrong type: mapping', edit('target', [1, 2]), 'target', 'must be a mapping'),
    ('wrong type: point', edit('lkp', 5), 'lkp', 'must be a list [x, y]'),
    ('NaN', edit('target.speed_std_mps', float('nan')), 'target.speed_std_mps',
     'must be finite'),
    ('infinity', edit('terrain.size_m', float('inf')), 'terrain.size_m', 'must be finite'),
    ('negative target speed', edit('target.speed_mean_mps', -0.5), 'target.speed_mean_mps',
     'must be positive'),
    ('negative vehicle speed', edit('team.ugvs.speed_mps', -3), 'team.ugvs.speed_mps',
     'must be positive'),
    ('negative speed in a list', edit('team.uavs', [{'speed_mps': 50, 'radius_m': 30},
                                                    {'speed_mps': -1, 'radius_m': 30}]),
     'team.uavs[1].speed_mps', 'must be positive'),
    ('missing speed in a list', edit('team.uavs', [{'radius_m': 30}]),
     'team.uavs[0].speed_mps', 'missing'),
    ('end before start', edit('time.end_s', 3000), 'time.end_s', 'greater than time.start_s'),
    ('end equals start', edit('time.end_s', 3600), 'time.end_s', 'greater than time.start_s'),
    ('missing required key', edit('target.d_max_m', ...), 'target.d_max_m', 'missing'),
    ('bad method', edit('method', 'greedy'), 'method', 'must be one of'),
    ('missing terrain file', edit('terrain', {'kind': 'file', 'path': 'nowhere.npz'}),
     'terrain.path', 'no such file'),
    ('ranges per UAV', edit('team.uavs.ranges_pct', [[0, 100]]), 'team.uavs.ranges_pct',
     'one per UAV'),
    ('per_curve total', edit('team.ugvs', {'count': 3, 'speed_mps': 5, 'radius_m': 5,
                                           'curves_pct': [10, 50], 'per_curve': [1, 1]}),
     'team.ugvs.per_curve', 'add up'),
    ('negative sweep radius', edit('sweep.ugv_radius_m', [5, -15]), 'sweep.ugv_radius_m[1]',
     'must be positive'),
]

# Settings that scale memory or time, each refused with the key and its limit (LIMITS).
OVERSIZED = [
    ('90 million steps', edit('time.end_s', 90_000_000), 'time.end_s',
     'more than the limit of 200,000'),
    ('long step count', edit('time', {'start_s': 0, 'end_s': 300_000, 'step_s': 1.0}),
     'time.end_s', 'more than the limit of 200,000'),
    ('curve table', edit('time', {'start_s': 3600, 'end_s': 300_000, 'step_s': 10.0}),
     'time.end_s', 'cells, more than the limit of 1.5e+08'),
    ('fine curve times', edit('curves', {'dt_s': 1.0}), 'curves.dt_s',
     'more than the limit of 1.5e+08'),
    ('curve samples', edit('curves', {'samples': 10_000_000}), 'curves.samples',
     'must be at most 200000'),
    ('curve samples x times', edit('curves', {'samples': 200_000, 'dt_s': 2.0,
                                              'bearings': 8, 'percentiles': 3}),
     'curves.samples', 'more than the limit of 2e+08'),
    ('curve bearings', edit('curves', {'bearings': 100_000}), 'curves.bearings',
     'must be at most 3600'),
    ('curve percentiles', edit('curves', {'percentiles': 100_000}), 'curves.percentiles',
     'must be at most 1001'),
    ('grid cells', edit('terrain', {'kind': 'flat', 'size_m': 100_000, 'resolution_m': 1}),
     'terrain.resolution_m', 'more than the limit of 4,000 a side'),
    ('false targets', edit('target.false_count', 5000), 'target.false_count',
     'must be at most 100'),
    ('vehicles', edit('team.ugvs.count', 100_000), 'team.ugvs.count', 'must be at most 200'),
    ('vehicle list', edit('team.uavs', [{'speed_mps': 50, 'radius_m': 30}] * 201), 'team.uavs',
     'more than the limit of 200'),
]
BAD += OVERSIZED


def _check_line(msg, key, words):
    assert '\n' not in msg.strip()
    assert f': {key}: ' in msg, msg
    assert words in msg, msg


@pytest.mark.parametrize('what,doc,key,words', BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_are_refused_with_one_line(what, doc, key, words, tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    _check_line(str(exc.value), key, words)
    assert str(exc.value).startswith(str(f))


def test_bad_files(tmp_path):
    with pytest.raises(ScenarioError, match='no such scenario file'):
        load_scenario(tmp_path / 'missing.yaml')
    f = tmp_path / 'dup.yaml'
    f.write_text(yaml.safe_dump(GOOD) + 'seed: 5\n')
    with pytest.raises(ScenarioError, match=r'dup.yaml: seed: written twice \(line \d+\)'):
        load_scenario(f)
    f.write_text('name: x\nteam: {uavs: [1, 2\n')
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert 'not valid YAML' in str(exc.value) and '\n' not in str(exc.value)
    f.write_text('')
    with pytest.raises(ScenarioError, match='top level: must be a mapping'):
        load_scenario(f)


def test_oversized_terrain_file_is_refused_before_it_is_loaded(tmp_path):
    from wisar_msgs_py.scenario import LIMITS
    from wisar_msgs_py.terrain import TerrainError, terrain_from_spec
    n = LIMITS.grid_side_cells + 1
    # the arrays' headers say n x 2 cells; only their size is read, not their contents
    np.savez(tmp_path / 'big.npz', elevation_m=np.zeros((n, 2)), trees=np.zeros((n, 2), bool),
             obstacles=np.zeros((n, 2), bool))
    (tmp_path / 'big.yaml').write_text('origin_xy: [0, 0]\nresolution_m: 1\n')
    f = tmp_path / 's.yaml'
    f.write_text(yaml.safe_dump(edit('terrain', {'kind': 'file', 'path': 'big.npz'})))
    sc = load_scenario(f)
    with pytest.raises(TerrainError) as exc:
        terrain_from_spec(sc.terrain, sc.seed)
    msg = str(exc.value)
    assert msg.startswith('terrain.path: big.npz: ') and f'{n} x 2 cells' in msg
    assert 'more than the limit' in msg and '\n' not in msg


def test_terrain_file_is_found_beside_the_scenario(tmp_path):
    terr = Terrain.flat(2000, 50)
    terr.obstacles[5, 5] = True
    Terrain(terr.origin_xy, terr.resolution_m, terr.elevation_m, terr.trees,
            terr.obstacles).save(tmp_path / 'land.npz')
    f = tmp_path / 's.yaml'
    f.write_text(yaml.safe_dump(edit('terrain', {'kind': 'file', 'path': 'land.npz'})))
    sc = load_scenario(f)
    assert sc.terrain.path == str(tmp_path / 'land.npz')
    (tmp_path / 'land.yaml').unlink()
    with pytest.raises(ScenarioError, match=r'terrain.path: no such file: .*land.yaml'):
        load_scenario(f)


CLI_BAD = ['unknown top key', 'wrong type: string', 'NaN', 'negative vehicle speed',
           'end before start', 'missing terrain file', '90 million steps']


def test_bad_scenarios_through_the_script(tmp_path):
    """scripts/isoprob.sh: one line on stderr naming the key, exit status 2."""
    env = dict(os.environ, WISAR_CACHE_DIR=str(tmp_path / 'cache'))
    cases = {b[0]: b for b in BAD}
    for what in CLI_BAD:
        _, doc, key, words = cases[what]
        f = tmp_path / f'{what.replace(" ", "_").replace(":", "")}.yaml'
        f.write_text(yaml.safe_dump(doc))
        p = subprocess.run(['bash', str(ROOT / 'scripts' / 'isoprob.sh'), '--scenario', str(f),
                            '--times', '3600', '--json'], capture_output=True, text=True,
                           env=env, timeout=120)
        assert p.returncode == 2, (what, p.stderr)
        assert p.stdout == ''
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1, p.stderr
        _check_line(lines[0], key, words)
    p = subprocess.run(['bash', str(ROOT / 'scripts' / 'isoprob.sh'), '--scenario',
                        str(tmp_path / 'absent.yaml')], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert 'no such scenario file' in p.stderr
