"""Process and ROS helpers shared by the whole test suite (tests/conftest.py wires them up).

Import it from a test module under ``tests/`` as ``import rosproc``.

* :func:`reserve_domain_id` -- a private ``ROS_DOMAIN_ID`` for the test session, held by binding
  TCP port ``32768 + id`` on 127.0.0.1, the way ROS 2's domain_coordinator does.
* :class:`Spawner` -- starts children in their own session (so each is a process group) with
  output captured to files, and stops them at teardown: SIGINT, then SIGTERM, then SIGKILL to
  the whole group, then reaps and checks that no process of the group is left.
* :class:`ShmJanitor` -- removes the Fast DDS shared-memory files in ``/dev/shm`` that appeared
  during a test and that no live process uses any more (only those).
* :func:`wait_for` / :func:`spin_until` -- poll a condition against a deadline.

Run as a program it is also the small publisher / subscriber used by the multi-process tests::

    python tests/rosproc.py pub SPEC_JSON      # publish messages described by SPEC_JSON
    python tests/rosproc.py sub TOPIC TYPE     # print the first message received, as JSON
"""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = REPO_ROOT / '.venv' / 'bin'
PYTHON = str(VENV_BIN / 'python') if (VENV_BIN / 'python').exists() else sys.executable
ROS2 = str(REPO_ROOT / 'scripts' / 'ros2')
THIS_FILE = str(Path(__file__).resolve())

DOMAIN_PORT_BASE = 32768
DOMAIN_IDS = range(1, 101)


# --------------------------------------------------------------------------------------------
# Waiting
# --------------------------------------------------------------------------------------------

def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str,
             interval_s: float = 0.02) -> Any:
    """Poll ``predicate`` until it returns something truthy, and return that.

    AssertionError naming ``what`` if ``timeout_s`` passes first.  The poll interval only
    bounds the reaction time; nothing here waits a fixed time for something to happen.
    """
    return _poll(predicate, timeout_s, what, lambda left: time.sleep(min(interval_s, left)))


def spin_until(executor, predicate: Callable[[], Any], timeout_s: float,
               what: str = 'the condition') -> Any:
    """Spin ``executor`` in short slices until ``predicate()`` is truthy; return its value."""
    return _poll(predicate, timeout_s, what,
                 lambda left: executor.spin_once(timeout_sec=min(0.05, left)))


def _poll(predicate, timeout_s: float, what: str, pause) -> Any:
    """Evaluate ``predicate`` until truthy, calling ``pause(seconds_left)`` in between."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}')
        pause(remaining)


# --------------------------------------------------------------------------------------------
# Domain id and environment
# --------------------------------------------------------------------------------------------

def reserve_domain_id(rng: Optional[random.Random] = None,
                      ids: Iterable[int] = DOMAIN_IDS) -> Tuple[int, socket.socket]:
    """Pick a free ROS domain id and hold it: returns ``(id, bound socket)``.

    The id is held as long as the socket stays open.  No SO_REUSEADDR, so a second bind of the
    same port -- by another test session or a domain_coordinator user -- fails.
    """
    candidates = list(ids)
    (rng or random.Random()).shuffle(candidates)
    for domain_id in candidates:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.bind(('127.0.0.1', DOMAIN_PORT_BASE + domain_id))
        except OSError as error:
            sock.close()
            if error.errno in (errno.EADDRINUSE, errno.EACCES):
                continue
            raise
        sock.set_inheritable(False)
        return domain_id, sock
    raise RuntimeError('no free ROS_DOMAIN_ID: every port 32768+id (id 1-100) is taken')


def apply_ros_environment(domain_id: int, environ=None) -> None:
    """Make ``environ`` (default ``os.environ``) talk only to our domain, over Fast DDS."""
    environ = os.environ if environ is None else environ
    environ['ROS_DOMAIN_ID'] = str(domain_id)
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environ['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    environ.pop('ROS_LOCALHOST_ONLY', None)


def child_env(extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """Environment for a child process: ours, .venv/bin first on PATH, unbuffered Python."""
    env = dict(os.environ)
    path = env.get('PATH', '')
    env['PATH'] = str(VENV_BIN) + (os.pathsep + path if path else '')
    env['VIRTUAL_ENV'] = str(REPO_ROOT / '.venv')
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('ROS_LOCALHOST_ONLY', None)
    if extra:
        env.update(extra)
    return env


# --------------------------------------------------------------------------------------------
# Process groups
# --------------------------------------------------------------------------------------------

def _proc_stat(pid: int) -> Optional[Tuple[str, int]]:
    """(state, pgid) of a process from /proc, or None when it is gone."""
    try:
        with open(f'/proc/{pid}/stat', 'rb') as handle:
            data = handle.read().decode('utf-8', 'replace')
    except OSError:
        return None
    # the command name (field 2) may contain spaces and parentheses: split after the last ')'
    fields = data[data.rindex(')') + 2:].split()
    return fields[0], int(fields[2])


def live_group_members(pgid: int) -> List[int]:
    """Pids of processes in group ``pgid`` that have not exited (zombies do not count)."""
    members = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            stat = _proc_stat(int(entry))
            if stat is not None and stat[1] == pgid and stat[0] not in ('Z', 'X'):
                members.append(int(entry))
    return members


def stop_process_group(popen: subprocess.Popen, *, sigint_s: float = 10.0,
                       sigterm_s: float = 2.0, sigkill_s: float = 3.0) -> str:
    """Stop the group led by ``popen`` (started with start_new_session=True) and reap it.

    Sends SIGINT, waits up to ``sigint_s`` for the whole group to go, then SIGTERM, then SIGKILL.
    Returns the name of the last signal that was needed ('' if the group was already gone).
    AssertionError if processes of the group survive SIGKILL.  The default ``sigint_s`` is
    longer than run_team's own stop of its nodes (``wisar_sim.team.stop_budget_s``, 8 s for
    a team of up to 20 processes on two cores), so that a run_team still running at a
    test's end stops them itself rather than being killed in the middle.
    """
    pgid = popen.pid
    used = ''

    def group_gone() -> bool:
        popen.poll()
        return popen.returncode is not None and not live_group_members(pgid)

    for signum, grace_s in ((signal.SIGINT, sigint_s), (signal.SIGTERM, sigterm_s),
                            (signal.SIGKILL, sigkill_s)):
        if group_gone():
            break
        try:
            os.killpg(pgid, signum)
        except ProcessLookupError:
            pass
        used = signal.Signals(signum).name
        deadline = time.monotonic() + grace_s
        while not group_gone() and time.monotonic() < deadline:
            time.sleep(0.02)
    try:
        popen.wait(timeout=sigkill_s)
    except subprocess.TimeoutExpired:
        pass
    left = live_group_members(pgid)
    if popen.returncode is None or left:
        raise AssertionError(f'process group {pgid} still has live processes {left} '
                             f'after SIGKILL')
    return used


class Child:
    """A started child: its Popen plus the files holding its stdout and stderr."""

    def __init__(self, popen: subprocess.Popen, argv: Sequence[str], out_path: Path,
                 err_path: Path, name: str):
        self.popen = popen
        self.argv = list(argv)
        self.out_path = out_path
        self.err_path = err_path
        self.name = name
        self.stopped_with = ''

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> Optional[int]:
        return self.popen.poll()

    def running(self) -> bool:
        return self.popen.poll() is None

    def stdout(self) -> str:
        return self.out_path.read_text(encoding='utf-8', errors='replace')

    def stdout_bytes(self) -> bytes:
        return self.out_path.read_bytes()

    def stderr(self) -> str:
        return self.err_path.read_text(encoding='utf-8', errors='replace')

    def signal_group(self, signum: int) -> None:
        """Send ``signum`` to the child's whole group, as a terminal's Ctrl-C does."""
        os.killpg(self.popen.pid, signum)

    def wait_exit(self, timeout_s: float) -> int:
        """Wait (with a deadline) for the child to exit by itself; returns its exit code."""
        wait_for(lambda: self.popen.poll() is not None, timeout_s,
                 f'{self.name} (pid {self.pid}) to exit\n{self.describe()}')
        return self.popen.returncode

    def describe(self, tail: int = 2000) -> str:
        return (f'--- {self.name}: {" ".join(self.argv)} (rc={self.popen.poll()})\n'
                f'--- stdout (tail):\n{self.stdout()[-tail:]}\n'
                f'--- stderr (tail):\n{self.stderr()[-tail:]}')


class Spawner:
    """``spawn(argv, **kw)`` starts children; :meth:`stop_all` ends every one of them."""

    def __init__(self, log_dir: Path, env: Optional[Dict[str, str]] = None,
                 cwd: Optional[Path] = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env if env is not None else child_env()
        self.cwd = Path(cwd) if cwd is not None else REPO_ROOT
        self.children: List[Child] = []

    def spawn(self, argv: Sequence[str], *, env: Optional[Dict[str, str]] = None,
              extra_env: Optional[Dict[str, str]] = None, cwd: Optional[Path] = None,
              name: Optional[str] = None) -> Child:
        index = len(self.children)
        name = name or f'child{index}-{Path(argv[0]).name}'
        out_path = self.log_dir / f'{index:02d}-{Path(argv[0]).name}.out'
        err_path = self.log_dir / f'{index:02d}-{Path(argv[0]).name}.err'
        child_environ = dict(env if env is not None else self.env)
        if extra_env:
            child_environ.update(extra_env)
        with open(out_path, 'wb') as out, open(err_path, 'wb') as err:
            popen = subprocess.Popen(
                list(argv), stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                env=child_environ, cwd=str(cwd or self.cwd), start_new_session=True)
        child = Child(popen, argv, out_path, err_path, name)
        self.children.append(child)
        return child

    __call__ = spawn

    def run(self, argv: Sequence[str], timeout_s: float, **kw) -> Child:
        """Start a child and wait (deadline ``timeout_s``) for it to exit by itself."""
        child = self.spawn(argv, **kw)
        child.wait_exit(timeout_s)
        return child

    def stop_all(self, **grace) -> List[str]:
        """Stop every child's group (newest first); returns a list of problems found."""
        problems = []
        for child in reversed(self.children):
            try:
                child.stopped_with = stop_process_group(child.popen, **grace)
            except AssertionError as error:
                problems.append(f'{child.name}: {error}')
        for child in self.children:
            left = live_group_members(child.pid)
            if left:
                problems.append(f'{child.name}: processes {left} of its group are left')
        return problems


# --------------------------------------------------------------------------------------------
# Fast DDS shared memory files
# --------------------------------------------------------------------------------------------

SHM_DIR = Path('/dev/shm')


def _shm_group(name: str) -> Optional[str]:
    """The Fast DDS segment a /dev/shm entry belongs to ('fastrtps_port7413' for all of
    'fastrtps_port7413', 'fastrtps_port7413_el', 'sem.fastrtps_port7413_mutex'), else None."""
    base = name[4:] if name.startswith('sem.') else name
    if not base.startswith('fastrtps_'):
        return None
    for suffix in ('_mutex', '_el'):
        if base.endswith(suffix):
            base = base[:-len(suffix)]
    return base


def _locked_inodes() -> set:
    """'major:minor:inode' keys of every file lock in the system (/proc/locks).

    Fast DDS keeps an flock on the ``*_el`` file of every port and segment it owns -- that is
    how it tells live segments from stale ones itself -- and /proc/locks shows those locks for
    every process, including ones whose /proc entries we may not read.
    """
    keys = set()
    try:
        with open('/proc/locks', encoding='ascii', errors='replace') as locks:
            for line in locks:
                fields = line.split()
                if fields and fields[0] == '->':  # a blocked waiter: "N: -> FLOCK ..."
                    fields = fields[1:]
                if len(fields) >= 6:
                    keys.add(fields[5])
    except OSError:
        pass
    return keys


def _shm_in_use() -> set:
    """Names of /dev/shm entries in use: locked by anyone, or mapped or held open by a live
    process we may inspect."""
    used = set()
    prefix = str(SHM_DIR) + '/'
    locked = _locked_inodes()
    if locked:
        for entry in os.scandir(SHM_DIR):
            try:
                info = entry.stat(follow_symlinks=False)
            except OSError:
                continue
            key = f'{os.major(info.st_dev):02x}:{os.minor(info.st_dev):02x}:{info.st_ino}'
            if key in locked:
                used.add(entry.name)
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/maps', encoding='utf-8', errors='replace') as maps:
                for line in maps:
                    at = line.find(prefix)
                    if at >= 0:
                        used.add(line[at + len(prefix):].split()[0])
            for fd in os.listdir(f'/proc/{entry}/fd'):
                try:
                    target = os.readlink(f'/proc/{entry}/fd/{fd}')
                except OSError:
                    continue
                if target.startswith(prefix):
                    used.add(target[len(prefix):].split()[0])
        except (FileNotFoundError, ProcessLookupError):
            continue  # exited meanwhile
        except PermissionError:
            continue  # not ours to see; a Fast DDS user there still shows in /proc/locks
    return used


class ShmJanitor:
    """Remember /dev/shm before a test; afterwards remove only Fast DDS files that are new and
    that nobody uses any more (left by children killed before they could clean up).

    A segment (a file with its ``_el`` lock file and ``sem.*_mutex``) counts as in use when any
    of its files is flock-ed (/proc/locks) or mapped or open in a live process.  Files of other
    users, files that existed before the test and segments still in use are never touched.
    """

    def __init__(self):
        self.before = self._listing()

    @staticmethod
    def _listing() -> set:
        try:
            return set(os.listdir(SHM_DIR))
        except OSError:
            return set()

    def clean(self) -> List[str]:
        new = {name for name in self._listing() - self.before if _shm_group(name)}
        if not new:
            return []
        in_use = _shm_in_use()
        busy_groups = {_shm_group(name) for name in in_use if _shm_group(name)}
        removed = []
        for name in sorted(new):
            if _shm_group(name) in busy_groups:
                continue
            path = SHM_DIR / name
            try:
                if path.stat().st_uid != os.getuid():
                    continue
                path.unlink()
                removed.append(name)
            except OSError:
                continue
        return removed


# --------------------------------------------------------------------------------------------
# The publisher / subscriber programs (python tests/rosproc.py pub|sub ...)
# --------------------------------------------------------------------------------------------

def message_class(type_name: str):
    """'geometry_msgs/msg/PoseStamped' -> the class (test helper; no validation)."""
    import importlib
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(package + '.msg'), name)


def _nested_class(slot_type):
    import importlib
    names = slot_type.namespaced_name()
    return getattr(importlib.import_module('.'.join(names[:-1])), names[-1])


def fill_message(msg, values: Dict[str, Any]):
    """Set fields of ``msg`` from a JSON-like dict (nested dicts, lists of dicts)."""
    from rosidl_parser import definition as idl
    slots = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for key, value in values.items():
        if key not in slots:
            raise KeyError(f'{type(msg).__name__} has no field {key!r}')
        slot = slots[key]
        if isinstance(value, dict):
            fill_message(getattr(msg, key), value)
        elif (isinstance(value, list) and isinstance(slot, idl.AbstractNestedType)
              and isinstance(slot.value_type, idl.NamespacedType)):
            element = _nested_class(slot.value_type)
            setattr(msg, key, [fill_message(element(), item) for item in value])
        else:
            setattr(msg, key, value)
    return msg


def message_as_json(msg) -> Any:
    """A message as plain JSON-able data (for the sub program's output)."""
    import array
    if hasattr(msg, 'get_fields_and_field_types'):
        return {key: message_as_json(getattr(msg, key)) for key in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array)) or hasattr(msg, 'tolist'):
        return [message_as_json(item) for item in (msg.tolist() if hasattr(msg, 'tolist')
                                                   else msg)]
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def _qos(spec: Dict[str, Any]):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        depth=int(spec.get('depth', 10)),
        reliability=(ReliabilityPolicy.BEST_EFFORT if spec.get('reliability') == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if spec.get('durability') == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def _main_pub(argv: Sequence[str]) -> int:
    """pub SPEC_JSON: {"node": name, "topics": [{"topic", "type", "fields", "rate_hz",
    "reliability", "durability", "depth"}]}.  rate_hz 0 publishes once (latched topics).
    Prints READY after the first round of publishing; runs until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    spec = json.loads(argv[0])
    rclpy.init()
    node = rclpy.create_node(spec.get('node', 'wisar_test_publisher'))
    try:
        for item in spec['topics']:
            msg = fill_message(message_class(item['type'])(), item.get('fields', {}))
            publisher = node.create_publisher(type(msg), item['topic'], _qos(item))
            publisher.publish(msg)
            rate = float(item.get('rate_hz', 10.0))
            if rate > 0:
                node.create_timer(1.0 / rate, lambda p=publisher, m=msg: p.publish(m))
        print('READY', flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _main_sub(argv: Sequence[str]) -> int:
    """sub TOPIC TYPE [reliable|best_effort]: print the first message as JSON, exit 0."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    topic, type_name = argv[0], argv[1]
    rclpy.init()
    node = rclpy.create_node('wisar_test_subscriber')
    received = []
    try:
        node.create_subscription(message_class(type_name), topic, received.append,
                                 _qos({'reliability': argv[2] if len(argv) > 2 else 'reliable'}))
        print('SUBSCRIBED', flush=True)
        while not received:
            rclpy.spin_once(node, timeout_sec=0.1)
        print(json.dumps(message_as_json(received[0]), sort_keys=True), flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    programs = {'pub': _main_pub, 'sub': _main_sub}
    if len(sys.argv) < 2 or sys.argv[1] not in programs:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(programs[sys.argv[1]](sys.argv[2:]))
