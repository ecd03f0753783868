"""Test harness shared by every test under tests/ (helpers live in tests/rosproc.py).

At session start (pytest_configure) the session reserves its own ROS_DOMAIN_ID -- by binding
TCP port 32768+id on 127.0.0.1 for the whole session, as ROS 2's domain_coordinator does -- and
sets ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and RMW_IMPLEMENTATION in
os.environ (dropping the deprecated ROS_LOCALHOST_ONLY), so in-process rclpy and every child
process inherit them.

The tests stop their children with SIGINT, as Ctrl-C would.  A shell starts a background
job with SIGINT ignored, and an ignored signal stays ignored across exec, so a suite started
in the background (``scripts/test.sh &``) would see children that cannot be interrupted: the
session then takes SIGINT back (Python's KeyboardInterrupt), and its children start with the
default disposition.

Fixtures:

* ``ros_domain_id``   -- the reserved id (int).
* ``ros_env``         -- environment dict for child processes (.venv/bin first on PATH,
  PYTHONUNBUFFERED=1, the ROS variables above).
* ``procs``           -- a :class:`rosproc.Spawner`: ``procs.spawn(argv)`` / ``procs(argv)``
  starts a child in its own session; at teardown each child's process group gets SIGINT, then
  SIGTERM, then SIGKILL, is reaped, and the test fails if any process of a group is left.
  Fast DDS /dev/shm files left by those children (new since the test began and used by no live
  process) are removed.  ``module_procs`` is the same with module scope.
* ``ros_context`` / ``ros_executor`` / ``ros_node`` -- a private rclpy Context initialised and
  shut down per test, a SingleThreadedExecutor on it, and a factory for nodes in it.

Mark tests that start ROS processes or contexts with ``@pytest.mark.ros``.
"""

from __future__ import annotations

import os
import signal
import sys

# The compiled kernels (numba) call the C library's exp, log and atan2; on a host with
# AVX-512, numpy's own vectorised versions of them round differently in the last bit (its
# AVX2 and baseline versions agree with the C library).  The tests that hold a compiled
# kernel to its numpy reference bit for bit compare the arithmetic, not the choice of
# libm, so the suite runs numpy without its AVX-512 paths (scripts/test.sh sets it before
# Python starts; this covers a bare ``pytest``).  The child processes inherit it.
NUMPY_PINNED = 'X86_V4 AVX512_ICL AVX512_SPR'
if 'numpy' not in sys.modules:
    os.environ.setdefault('NPY_DISABLE_CPU_FEATURES', NUMPY_PINNED)

import pytest  # noqa: E402

import rosproc  # noqa: E402

_RESERVATION = {}


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if 'socket' in _RESERVATION:
        return
    domain_id, sock = rosproc.reserve_domain_id()
    _RESERVATION.update(socket=sock, domain_id=domain_id)
    rosproc.apply_ros_environment(domain_id)


def pytest_unconfigure(config):
    sock = _RESERVATION.pop('socket', None)
    if sock is not None:
        sock.close()


def pytest_report_header(config):
    if 'domain_id' in _RESERVATION:
        return f"ROS_DOMAIN_ID={_RESERVATION['domain_id']} (reserved for this session)"
    return None


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    return _RESERVATION['domain_id']


@pytest.fixture(scope='session')
def ros_env(ros_domain_id) -> dict:
    env = rosproc.child_env()
    assert env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    return env


def _spawner_fixture(log_dir, env):
    janitor = rosproc.ShmJanitor()
    spawner = rosproc.Spawner(log_dir, env=dict(env))
    yield spawner
    problems = spawner.stop_all()
    janitor.clean()
    assert not problems, 'children left behind:\n' + '\n'.join(problems)


@pytest.fixture
def procs(ros_env, tmp_path):
    yield from _spawner_fixture(tmp_path / 'procs', ros_env)


@pytest.fixture(scope='module')
def module_procs(ros_env, tmp_path_factory):
    yield from _spawner_fixture(tmp_path_factory.mktemp('module_procs'), ros_env)


@pytest.fixture
def ros_context():
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        yield executor
    finally:
        executor.shutdown(timeout_sec=2.0)


@pytest.fixture
def ros_node(ros_context, ros_executor):
    """Factory: ``ros_node('name', **node_kwargs)`` -> a Node in the test's context, already
    added to ``ros_executor`` and destroyed at teardown."""
    import rclpy
    nodes = []

    def make(name: str, **kwargs):
        node = rclpy.create_node(name, context=ros_context, **kwargs)
        ros_executor.add_node(node)
        nodes.append(node)
        return node

    try:
        yield make
    finally:
        for node in reversed(nodes):
            ros_executor.remove_node(node)
            node.destroy_node()
