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
        elif step == 'shutdown':  # a signal shuts the context down while it turns
            self.context.up = False
            raise RuntimeError('failed to initialize wait set: the given context is not '
                               'valid, either rcl_init() was not called or rcl_shutdown() '
                               'was called.')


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


def test_a_context_shut_down_while_the_executor_turns_ends_the_spin_quietly():
    ex = _Executor(['ok', 'shutdown', 'ok', 'ok'])
    assert spin_robustly(ex) == 0
    assert ex.turns == 2


def test_spin_until_a_condition():
    ex = _Executor(['ok'] * 10)
    assert spin_robustly(ex, until=lambda: ex.turns >= 4) == 0
    assert ex.turns == 4


_HUNG_TEARDOWN = r'''
import re, sys, time
import rclpy
from wisar_msgs_py import node_common as NC

def hang():  # the middleware never returns
    if sys.argv[2] == 'sleep':  # waiting, with the interpreter lock released
        time.sleep(30)
    else:  # busy in C code that keeps the lock (a regular expression that backtracks forever)
        re.match(r'(a+)+$', 'a' * 64 + 'b')

if sys.argv[3] == 'shutdown':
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
        if sys.argv[3] == 'destroy':  # the first step of the teardown
            node.destroy_node = hang
        return node
sys.exit(NC.run_nodes([make], 'probe', until_finished=True))
'''


@pytest.mark.ros
@pytest.mark.parametrize('case, status, how, where', [
    ('ok', 0, 'sleep', 'shutdown'), ('fail', 1, 'sleep', 'shutdown'),
    ('ok', 0, 'holds_the_lock', 'shutdown'), ('fail', 1, 'holds_the_lock', 'shutdown'),
    ('ok', 0, 'holds_the_lock', 'destroy')])
def test_a_teardown_the_middleware_never_finishes_ends_the_process_with_its_status(
        case, status, how, where, tmp_path):
    """A node process whose middleware shutdown blocks (Fast DDS has been seen to) ends by
    itself within its teardown deadline, with the status of the run (not the supervisor's
    SIGKILL later), and says so -- also when the blocked call keeps the interpreter lock, so
    that no Python thread can run: the C library's timer ends it then, after faulthandler has
    written the stacks (the hung call among them).  The deadline runs from the teardown's
    start: a hang in the first node's destruction is covered too."""
    import subprocess
    import sys
    import time

    script = tmp_path / 'probe.py'
    script.write_text(_HUNG_TEARDOWN)
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, str(script), case, how, where],
                         capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert out.returncode == status, out.stderr
    assert took < 25  # not the 30 s of the hung call
    if how == 'sleep':
        assert 'the middleware did not finish its shutdown' in out.stderr
    else:  # only the C library's timer could end it; faulthandler wrote where it was
        assert 'the middleware did not finish its shutdown' not in out.stderr
        assert 'Timeout' in out.stderr and 'in hang' in out.stderr, out.stderr
    if case == 'fail':
        assert 'cannot build' in out.stderr


def test_the_native_exit_can_be_moved_and_disarmed(tmp_path):
    """NativeExit: armed again, the later time counts; disarmed, the process lives on."""
    import subprocess
    import sys
    code = (
        'import time\n'
        'from wisar_msgs_py.native_exit import NativeExit\n'
        'n = NativeExit()\n'
        'n.arm(0.3, 5); n.arm(1.0, 7)\n'        # moved: status 7, not 5 at 0.3 s
        'time.sleep(0.6); print("alive", flush=True)\n'
        'n.disarm(); time.sleep(0.8); print("still", flush=True)\n'
        'n.arm(0.2, 3); time.sleep(5); print("never", flush=True)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ['alive', 'still'], (out.stdout, out.stderr)
    assert out.returncode == 3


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


# --- SIGINT: raised in our code, never inside rclpy's --------------------------------------

def _frame_called_back_by_rclpy(wrap=None):
    """The frame a callback sees as its caller when rclpy's own code calls it (a done
    Future without an executor runs its done callbacks itself); ``wrap`` puts a standard
    library function (functools.singledispatch's dispatcher) between the two."""
    import sys

    from rclpy.task import Future
    seen = []

    def callback(_future):
        seen.append(sys._getframe().f_back)

    fut = Future()
    fut.set_result(None)
    fut.add_done_callback(wrap(callback) if wrap else callback)
    return seen[0]


def _interrupts(frame) -> bool:
    """Whether the node processes' SIGINT handler raises KeyboardInterrupt at ``frame``."""
    import signal

    from wisar_msgs_py.node_common import _on_sigint
    try:
        _on_sigint(signal.SIGINT, frame)
    except KeyboardInterrupt:
        return True
    return False


def test_sigint_raises_in_our_code():
    """Where our code runs (a long re-plan, directly or through the standard library), a
    SIGINT interrupts it, as Python's default handler does."""
    import functools
    import sys

    assert _interrupts(sys._getframe())
    assert _interrupts(functools.singledispatch(lambda _x: sys._getframe().f_back)(0))


def test_sigint_does_not_raise_inside_rclpy():
    """Inside rclpy's code (and the standard library it calls) the handler returns: rclpy's
    own handler has shut the context down, and an exception there could leave one of its
    objects half built."""
    import functools

    assert not _interrupts(_frame_called_back_by_rclpy())
    assert not _interrupts(_frame_called_back_by_rclpy(functools.singledispatch))


def test_sigint_does_not_raise_during_the_teardown():
    import sys

    from wisar_msgs_py.node_common import TEARDOWN
    TEARDOWN.begin('x', 0)
    try:
        assert not _interrupts(sys._getframe())
    finally:
        TEARDOWN.finish()
    assert _interrupts(sys._getframe())


_INTERRUPTED = r'''
import signal, sys, time
import rclpy
from wisar_msgs_py import node_common as NC

def make():
    node = rclpy.create_node('sigint_probe', start_parameter_services=False)

    def work():
        if sys.argv[1] == 'busy':
            try:  # (said inside: a SIGINT right after the line must land in the try)
                print('computing', flush=True)
                while True:  # a long computation of ours
                    sum(range(1000))
            except KeyboardInterrupt:
                print('interrupted', flush=True)
                raise
        print('spinning with', signal.getsignal(signal.SIGINT).__name__, flush=True)
        timer.cancel()

    timer = node.create_timer(0.05, work)
    return node
sys.exit(NC.run_nodes([make], 'probe'))
'''


@pytest.mark.ros
@pytest.mark.parametrize('case', ['busy', 'idle'])
def test_a_node_process_stopped_by_sigint_ends_cleanly(case, tmp_path, ros_env):
    """A SIGINT stops a node process with status 0 and no traceback: a long computation of
    ours is interrupted at once; an idle executor ends when rclpy shuts its context down."""
    import signal
    import subprocess
    import sys

    script = tmp_path / 'probe.py'
    script.write_text(_INTERRUPTED)
    proc = subprocess.Popen([sys.executable, str(script), case], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env=ros_env)
    try:
        first = proc.stdout.readline().strip()
        assert first == ('computing' if case == 'busy' else 'spinning with _on_sigint')
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'ignored' not in err, err
    assert ('interrupted' in out) == (case == 'busy')
