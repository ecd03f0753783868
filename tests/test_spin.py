"""The nodes' spin loop survives a message that rclpy cannot take, and nothing else."""

from __future__ import annotations

import pytest

from wisar_msgs_py.node_common import spin_robustly


class _Context:
    def __init__(self):
        self.up = True

    def ok(self):
        return self.up


def _take_subscription():  # named like rclpy's Executor._take_subscription
    raise RuntimeError("Unable to convert call argument '0' to Python object")


def _callback():
    raise RuntimeError('a bug in a callback')


class _Executor:
    """spin_once runs the next of ``script``: 'take' (rclpy fails to take a message),
    'bug' (a callback raises), 'ok'; the context shuts down when the script ends."""

    def __init__(self, script):
        self.context = _Context()
        self.script = list(script)
        self.turns = 0

    def spin_once(self, timeout_sec=None):
        self.turns += 1
        step = self.script.pop(0)
        if not self.script:
            self.context.up = False
        if step == 'take':
            _take_subscription()
        elif step == 'bug':
            _callback()


def test_a_message_rclpy_cannot_take_is_dropped_with_one_throttled_warning(capsys):
    ex = _Executor(['ok', 'take', 'take', 'ok', 'take', 'ok'])
    assert spin_robustly(ex, label='uav_node') == 3
    assert ex.turns == 6  # it went on spinning to the end
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith('uav_node: dropped a message that rclpy could '
                                               'not take: Unable to convert')


def test_any_other_exception_ends_the_spin():
    ex = _Executor(['ok', 'bug', 'ok'])
    with pytest.raises(RuntimeError, match='a bug in a callback'):
        spin_robustly(ex)
    assert ex.turns == 2


def test_spin_until_a_condition():
    ex = _Executor(['ok'] * 10)
    assert spin_robustly(ex, until=lambda: ex.turns >= 4) == 0
    assert ex.turns == 4


_HUNG_TEARDOWN = r'''
import sys, time
import rclpy
from wisar_msgs_py import node_common as NC

def hang():
    time.sleep(30)  # the middleware never returns

rclpy.try_shutdown = hang
if sys.argv[1] == 'fail':
    def make():
        raise RuntimeError('cannot build')
else:
    def make():  # a node that has done its work at once
        from rclpy.task import Future
        node = rclpy.create_node('teardown_probe', start_parameter_services=False)
        node.finished = Future()
        node.finished.set_result(None)
        return node
sys.exit(NC.run_nodes([make], 'probe', until_finished=True))
'''


@pytest.mark.ros
@pytest.mark.parametrize('case, status', [('ok', 0), ('fail', 1)])
def test_a_teardown_the_middleware_never_finishes_ends_the_process_with_its_status(
        case, status, tmp_path):
    """A node process whose middleware shutdown blocks (Fast DDS has been seen to) ends by
    itself a TEARDOWN_S or so after its own work, with the status of the run (not the
    supervisor's SIGKILL later), and says so."""
    import subprocess
    import sys
    import time

    from wisar_msgs_py.node_common import TEARDOWN_S

    script = tmp_path / 'probe.py'
    script.write_text(_HUNG_TEARDOWN)
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, str(script), case], capture_output=True, text=True,
                         timeout=60)
    took = time.monotonic() - t0
    assert out.returncode == status, out.stderr
    assert 'the middleware did not finish its shutdown' in out.stderr
    assert took < 25  # not the 30 s of the hung call
    if case == 'fail':
        assert 'cannot build' in out.stderr


def test_the_teardown_watchdog_is_idle_outside_a_node_process():
    """Destroying nodes in a process that is not run_nodes' (the in-process tests, a map
    server) arms nothing."""
    from wisar_msgs_py.node_common import _Teardown
    t = _Teardown()
    t.allow(0.01)
    assert t.deadline is None and not t.active
    t.begin('x', 0)
    t.finish()
    t.allow(0.01)
    assert t.deadline is None
