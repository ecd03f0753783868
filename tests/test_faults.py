"""Faults a field team meets, through scripts/run_team.sh with real processes: the world
failing or dying or stalling, a vehicle stuck in a computation, a vehicle that comes back,
clues, and bad messages on every topic the team listens to.  Each has a row in the fault
table of docs/ros.md."""

from __future__ import annotations

import pytest

import teamproc

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_world_that_raises_fails_the_run_with_its_exception_and_where(procs, tmp_path):
    run_dir, out = tmp_path / 'run', tmp_path / 'summary.json'
    child = procs.spawn([teamproc.RUN_TEAM, '--log-dir', str(run_dir), '--seed', '1',
                         '--summary', str(out)],
                        extra_env=teamproc.fault_env(
                            {'node': 'world', 'at': 'wisar_sim.world:World.observe', 'k': 40,
                             'action': 'raise'}))
    assert child.wait_exit(teamproc.START_S + 60) == 1, child.describe()
    lines = [ln for ln in child.stderr().splitlines() if ln.startswith('run_team:')]
    assert len(lines) == 1, child.describe()
    assert lines[0].startswith('run_team: the world node exited with code 1: '
                               'RuntimeError: injected fault (raised at ')
    assert 'world_node.py' in lines[0] and 'in _begin_step' in lines[0], lines[0]
    s = teamproc.summary(out)
    assert s['status'] == 'failed' and s['reason'] is None
    assert s['failure']['node'] == 'world' and 'RuntimeError' in s['failure']['error']
    # the healthy nodes end on SIGINT, none needs SIGTERM or SIGKILL
    assert set(s['stopped_with'].values()) <= {'SIGINT'}, s['stopped_with']
    assert s['exit_codes']['world'] == 1
    teamproc.assert_nothing_left(run_dir, teamproc.pids(run_dir))
