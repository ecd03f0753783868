"""The plan tool: a short scenario planned, printed as JSON and drawn; bad input refused."""

import json

import matplotlib

matplotlib.use('Agg')

import yaml  # noqa: E402

from planning_fixtures import SMALL_SCENARIO  # noqa: E402
from wisar_coordinator import plan_cli  # noqa: E402

SCENARIO = SMALL_SCENARIO


def test_plan_tool_json_and_plot(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('WISAR_CACHE_DIR', str(tmp_path / 'cache'))
    path = tmp_path / 'small.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    png = tmp_path / 'plan.png'
    assert plan_cli.main(['--scenario', str(path), '--json', '--plot', str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['success'] and doc['method'] == 'proposed'
    assert doc['uav_ranges_pct'] == {'uav_1': [0.0, 100.0]}
    assert doc['ugv_curves_pct'] == {'ugv_1': 30.0, 'ugv_2': 70.0}
    for tr in doc['trajectories'].values():
        assert tr['t'][0] == 3600.0 and tr['t'][-1] == 4200.0
        assert len(tr['t']) == len(tr['xy'])
    assert png.stat().st_size > 10_000
    assert plan_cli.main(['--scenario', str(path), '--method', 'am1']) == 0
    out = capsys.readouterr().out
    assert 'am1 plan' in out and 'uav_1' in out


def test_plan_tool_refuses_bad_input(capsys):
    assert plan_cli.main(['--scenario', 'no_such_scenario']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('wisar_plan: ')
    assert plan_cli.main(['--scenario', 'table1', '--method', 'nope']) == 2
    assert 'method' in capsys.readouterr().err
    assert plan_cli.main(['--scenario', 'table1', '--plot', 'x.jpg']) == 2
    assert '--plot' in capsys.readouterr().err
