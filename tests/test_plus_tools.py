"""``proposed_plus`` is selectable wherever a method is named: a scenario file, the plan tool,
the comparison (``--methods``) and the replay; a misspelt name is refused with one line."""

import json

import matplotlib

matplotlib.use('Agg')

import pytest  # noqa: E402
import yaml  # noqa: E402

from planning_fixtures import SMALL_SCENARIO  # noqa: E402
from wisar_msgs_py.scenario import ScenarioError, load_scenario  # noqa: E402

SCENARIO = dict(SMALL_SCENARIO, name='plus_small', method='proposed_plus',
                time={'start_s': 3600, 'end_s': 4000, 'step_s': 1.0})


@pytest.fixture()
def small(tmp_path, monkeypatch):
    monkeypatch.setenv('WISAR_CACHE_DIR', str(tmp_path / 'cache'))
    path = tmp_path / 'small.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    return path


def test_scenario_file_names_the_method(small, tmp_path):
    assert load_scenario(str(small)).method == 'proposed_plus'
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(dict(SCENARIO, method='proposed_pluss')))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(str(bad))
    assert 'method' in str(exc.value).splitlines()[0]


def test_plan_compare_and_replay_run_the_method(small, tmp_path, capsys):
    from wisar_coordinator import plan_cli
    from wisar_sim import compare, replay

    assert plan_cli.main(['--scenario', str(small), '--method', 'proposed_plus', '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['success'] and doc['method'] == 'proposed_plus'
    assert set(doc['trajectories']) == {'uav_1', 'ugv_1', 'ugv_2'}

    out = tmp_path / 'cmp'
    assert compare.main(['--scenario', str(small), '--targets', '4', '--methods',
                         'proposed_plus,am1', '--out', str(out), '--no-progress']) == 0
    res = json.loads((out / 'results.json').read_text())
    assert {r['method'] for r in res['runs']} == {'proposed_plus', 'am1'}
    capsys.readouterr()
    assert compare.main(['--scenario', str(small), '--targets', '4', '--methods',
                         'proposed_plu', '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--methods' in err[0], err

    rep = tmp_path / 'rep'
    assert replay.main(['--scenario', str(small), '--method', 'proposed_plus', '--out',
                        str(rep), '--no-gif']) == 0
    assert any(rep.iterdir())
