"""What the team's nodes share: parameters, heartbeat, watchdog timer, throttled warnings.

:class:`TeamNode` is the base of the world, coordinator and vehicle nodes (it holds no
algorithm; those live in the core and are reused as they are).  It

* declares the node's parameters (:mod:`wisar_msgs_py.params`) and freezes them in
  ``self.settings``;
* publishes the node's heartbeat (``diagnostic_msgs/DiagnosticStatus``, its state and whether
  it is ready) from a thread of its own on the steady clock, so that a long computation
  (a re-plan) does not silence it; the thread beats only while the node's executor is alive:
  its steady timer (which also runs :meth:`on_tick`) has fired within
  :data:`STALL_S`, or the node is inside a :meth:`busy` section.  Construction counts as
  busy until the executor's first tick: a node that builds its context and its team plan
  for seconds before it spins is alive, not stalled.  A stopped (SIGSTOP) or killed
  process, or a stuck executor, stops beating;
* drops malformed messages with :meth:`warn_throttled` (one line per reason every few
  seconds, with the count of the ones suppressed), never a crash;
* counts what it publishes, per topic (``published``), and logs the counts when it is
  destroyed (a line ``published: {...}`` in its log), so that a recording can be checked
  against them;
* with a recorder in the run (parameter ``recorder``), checks that each of its publishers
  has matched the recorder's subscription (:meth:`recorder_matched`), the writer's end of
  the link whose reader's end the recorder checks itself;
* offers ``finished`` (a Future the node completes when its work is over) and
  :func:`run_node`, the Jazzy ``main()`` pattern that every node module calls.
"""

from __future__ import annotations

import contextlib
import faulthandler
import json
import os
import signal
import sys
import sysconfig
import threading
import time

import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.task import Future

from diagnostic_msgs.msg import DiagnosticStatus

from wisar_msgs_py import params as P
from wisar_msgs_py.conversions import MessageError, heartbeat, heartbeat_info
from wisar_msgs_py.liveness import Watchdog
from wisar_msgs_py.scenario import ScenarioError
from wisar_msgs_py.topics import QOS_HEARTBEAT, heartbeat_topic

#: Seconds between two warnings of the same kind.
WARN_EVERY_S = 5.0
#: The heartbeat stops when the node's executor has not run its timer for this long (s),
#: outside a busy section.
STALL_S = 1.0
#: At the end, how long (s, in all) a node that ends by itself waits for its reliable
#: readers to acknowledge what it published last (the world exits right after its last
#: step).  A node stopped by a signal does not wait: its readers may be gone.
ACK_WAIT_S = 1.0
#: Wall seconds a node process's teardown (destroying its nodes and their entities, the
#: executor's and the context's shutdown) may take in all, from its start; past that the
#: process exits with the run's status (0, 1 or 2) and a line on stderr, before the
#: supervisor's SIGTERM (which comes ``SIGINT_GRACE_S`` = 5 s or more after its SIGINT).
#: Fast DDS has been seen to block in its shutdown for good (about once in ten fault-test
#: runs); a normal teardown takes a few tenths.  A node that ends by itself gets
#: :data:`ACK_WAIT_S` more.
TEARDOWN_S = 2.0
#: If the teardown watchdog's Python thread cannot run by then (a middleware call that blocks
#: while holding the interpreter lock), :class:`~wisar_msgs_py.native_exit.NativeExit` ends
#: the process this much later, without Python, after writing every thread's stack to stderr.
NATIVE_EXIT_AFTER_S = 0.5


class _Teardown:
    """The teardown deadline of a node process (see :data:`TEARDOWN_S`), armed only while
    :func:`run_nodes` tears its nodes down: :meth:`begin` arms it, :meth:`allow` pushes it
    out; a daemon thread ends the process with the run's status when it passes (and a timer
    of the C library, :data:`NATIVE_EXIT_AFTER_S` later, if that thread cannot run);
    :meth:`finish` disarms both."""

    def __init__(self):
        self.active = False
        self.deadline = None
        self.label, self.status = '', 0
        self._lock = threading.Lock()
        self._native = None

    def begin(self, label: str, status: int, seconds: float = TEARDOWN_S) -> None:
        with self._lock:
            self.label, self.status, self.active = label, int(status), True
            self.deadline = None
        self.allow(seconds)

    def allow(self, seconds: float) -> None:
        with self._lock:
            if not self.active:
                return
            end = time.monotonic() + float(seconds)
            first = self.deadline is None
            self.deadline = end if first else max(self.deadline, end)
            if self._native is None:
                from wisar_msgs_py.native_exit import NativeExit
                self._native = NativeExit()
            self._native.arm(self.deadline - time.monotonic() + NATIVE_EXIT_AFTER_S,
                             self.status)
        if first:
            threading.Thread(target=self._watch, name='teardown-watchdog', daemon=True).start()

    def finish(self) -> None:
        with self._lock:
            self.active, self.deadline = False, None
            if self._native is not None:
                self._native.disarm()

    def _watch(self) -> None:
        while True:
            with self._lock:
                if not self.active or self.deadline is None:
                    return
                left = self.deadline - time.monotonic()
            if left <= 0:
                break
            time.sleep(min(left, 0.05))
        print(f'{self.label}: the middleware did not finish its shutdown within '
              f'{TEARDOWN_S:g} s; exiting', file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        os._exit(self.status)


TEARDOWN = _Teardown()

_RCLPY_DIR = os.path.dirname(os.path.abspath(rclpy.__file__)) + os.sep
_STDLIB_DIR = os.path.abspath(sysconfig.get_paths()['stdlib']) + os.sep


def _inside_rclpy(frame) -> bool:
    """Whether ``frame`` runs rclpy's own code: the first frame outwards that is not the
    standard library's (which rclpy calls, e.g. ``inspect`` while it builds a task) is one
    of rclpy's files."""
    while frame is not None:
        name = os.path.abspath(frame.f_code.co_filename)
        if name.startswith(_RCLPY_DIR):
            return True
        if not name.startswith(_STDLIB_DIR):
            return False
        frame = frame.f_back
    return False


def _on_sigint(signum, frame):
    """Python's SIGINT handler in a node process (see :func:`install_interrupt_handler`)."""
    if TEARDOWN.active or _inside_rclpy(frame):
        return
    raise KeyboardInterrupt


def install_interrupt_handler() -> None:
    """Install the node processes' Python-level SIGINT handler; call it before
    ``rclpy.init``, whose own handler then chains to it.

    rclpy's handler shuts the context down, which wakes the executor and ends the spin
    (``ExternalShutdownException``).  Python's default handler also raises
    ``KeyboardInterrupt`` wherever the main thread is at that moment; inside rclpy's own code
    that can leave an object half built (a ``Task`` without ``_exception``, whose finaliser
    then prints a traceback at exit).  This one raises only outside rclpy, so that a long
    computation of ours (a re-plan) is still interrupted at once, and not at all once the
    teardown has begun (that has its own deadline, :data:`TEARDOWN_S`)."""
    signal.signal(signal.SIGINT, _on_sigint)


class TeamNode(Node):
    """Base of the team's nodes (see the module docstring).

    ``role``: world, coordinator, uav or ugv; ``hb_name``: the name its heartbeat carries
    (default: the vehicle name, or ``world``/``coordinator``).  ``node_kwargs`` go to
    ``rclpy.node.Node`` (tests pass ``context`` and ``parameter_overrides``)."""

    def __init__(self, role: str, *, node_name: str | None = None, **node_kwargs):
        node_kwargs.setdefault('start_parameter_services', False)
        super().__init__(node_name or P.node_name(role), **node_kwargs)
        P.declare(self, role)
        self.settings = P.from_node(self, role)
        self.role = role
        self.hb_name = self.settings.vehicle if role in ('uav', 'ugv') else P.node_name(role)
        self.hb_inputs = ''  # a vehicle sharing another's subscriptions: that one's name
        self._inputs_of: dict[str, str] = {}  # vehicle -> whose team-wide readers it uses
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.finished = Future()
        self.state = 'starting'
        self.ready = False
        self.k_now: int | None = None
        self._warned: dict[str, list] = {}
        self._pubs: list[CountingPublisher] = []
        self._hb_pub = self.pub(DiagnosticStatus, heartbeat_topic(self.hb_name), QOS_HEARTBEAT)
        self._watchdogs: list[Watchdog] = []
        self._peer_beat: dict[str, tuple] = {}  # peer -> (steady time, busy) of its last beat
        self._busy = 1  # construction: released by the first tick (see _tick)
        self._constructing = True
        self._last_tick = time.monotonic()
        self._tick_timer = self.create_timer(self.settings.heartbeat_period_s, self._tick,
                                             clock=self.steady)
        self._hb_stop = threading.Event()
        self._hb_thread = threading.Thread(target=self._beat_loop, daemon=True,
                                           name=f'{self.hb_name}-heartbeat')
        self._hb_thread.start()

    # ------------------------------------------------------------------ heartbeat
    def _tick(self):
        now = time.monotonic()
        gap = now - self._last_tick
        self._last_tick = now
        if self._constructing:  # the executor runs: construction is over
            self._constructing = False
            self._busy -= 1
            gap = 0.0
        if gap > self.stall_s:
            self.on_stall(gap)
        self.on_tick()

    @property
    def stall_s(self) -> float:
        """A gap between two executor turns longer than this is a stall (:meth:`on_stall`):
        three heartbeat periods, but at most half the heartbeat timeout (and never under 1.5
        periods: a tick's own gap is one), so that no silence a watchdog would judge can hide
        in a gap that does not count as one."""
        s = self.settings
        p = s.heartbeat_period_s
        return max(1.5 * p, min(3.0 * p, 0.5 * s.heartbeat_timeout_s))

    def on_stall(self, gap_s: float):
        """The executor did not run for ``gap_s`` (a long callback, or the process was
        stopped): heartbeats that arrived meanwhile are still queued, so the watchdogs must
        not judge the silence: every watchdog of the node (:meth:`watchdog`) excuses its
        peers."""
        for w in self._watchdogs:
            w.excuse(gap_s)

    def watchdog(self, names, timeout_s: float | None = None) -> Watchdog:
        """A heartbeat :class:`~wisar_msgs_py.liveness.Watchdog` of this node (default
        timeout: the ``heartbeat_timeout_s`` parameter), excused on the node's stalls."""
        w = Watchdog(list(names), self.settings.heartbeat_timeout_s if timeout_s is None
                     else timeout_s)
        self._watchdogs.append(w)
        return w

    def _beat_loop(self):
        period = self.settings.heartbeat_period_s
        while not self._hb_stop.wait(period):
            if self._busy or time.monotonic() - self._last_tick < STALL_S:
                try:
                    self._hb_pub.publish(heartbeat(self.hb_name, self.state, ready=self.ready,
                                                   k=self.k_now, busy=self._busy > 0,
                                                   inputs=self.hb_inputs))
                except Exception:  # the context is shutting down
                    return

    @contextlib.contextmanager
    def busy(self):
        """A section that may keep the executor for long (a re-plan): the heartbeat goes on.
        A long one is a stall of the executor like any other (:meth:`on_stall`): what came
        in meanwhile is still queued, so no watchdog may judge the silence it saw."""
        t0 = time.monotonic()
        self._busy += 1
        try:
            yield
        finally:
            self._busy -= 1
            took = time.monotonic() - t0
            if took > self.stall_s:
                self.on_stall(took)

    def destroy_node(self):
        self._hb_stop.set()
        if self._hb_thread.is_alive() and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(timeout=0.5)
        if self.context.ok():  # ending by itself, not stopped by a signal
            TEARDOWN.allow(ACK_WAIT_S + TEARDOWN_S)
            self.wait_for_acks(ACK_WAIT_S)
        print(f'[{self.hb_name}] published: {json.dumps(self.published, sort_keys=True)}',
              file=sys.stderr, flush=True)
        return super().destroy_node()

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Wait (at most ``timeout_s`` in all) until every reliable reader has acknowledged
        what this node published: a process that exits drops what is still unacknowledged
        (a reader that lost a sample can no longer have it resent).  False on a timeout or
        when the context is already shut down."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout_s
        for p in self._pubs:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                if not p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                    return False
            except Exception:  # noqa: BLE001 - the context is gone (shutting down)
                return False
        return True

    def note_inputs(self, info: dict) -> None:
        """Note, from a vehicle's heartbeat, whose subscriptions to the team-wide topics
        (observations, commands) it uses: its own, or those of the vehicle holding them for
        its process (:class:`~wisar_agents.vehicle_node.SharedInputs`)."""
        self._inputs_of[info['name']] = info['inputs']

    def input_readers(self, names) -> int:
        """How many readers the vehicles ``names`` have on a team-wide topic: one each, or
        one per process of vehicles sharing theirs (as their heartbeats said)."""
        return len({self._inputs_of.get(n, n) for n in names})

    @property
    def published(self) -> dict[str, int]:
        """Messages published so far, by topic (absolute name)."""
        out: dict[str, int] = {}
        for p in self._pubs:
            out[p.topic_name] = out.get(p.topic_name, 0) + p.count
        return out

    def recorder_matched(self) -> bool:
        """True without a recorder; otherwise whether every publisher of this node has
        matched the recorder's subscription on its topic, and every other subscription the
        graph shows there (a volatile reader misses what was written before its writer
        matched it, and only the writer's side can tell)."""
        return not self.recorder_links_missing(first_only=True)

    def recorder_links_missing(self, *, first_only: bool = False) -> list[str]:
        """What :meth:`recorder_matched` waits for, one line per publisher (empty when
        nothing is missing); ``first_only``: stop at the first."""
        name = self.settings.recorder
        out: list[str] = []
        if not name:
            return out
        for p in self._pubs:
            infos = self.get_subscriptions_info_by_topic(p.topic_name)
            matched = p.get_subscription_count()
            if not any(i.node_name == name for i in infos):
                out.append(f'{p.topic_name}: no subscription of {name} in the graph')
            elif matched < len(infos):
                readers = ', '.join(sorted(i.node_name for i in infos))
                out.append(f'{p.topic_name}: {matched} of the {len(infos)} readers in the '
                           f'graph matched ({readers})')
            if out and first_only:
                break
        return out

    def links_missing(self, subs=(), pubs=()) -> list[str]:
        """For a node that is not ready: which of ``subs`` has no publisher, which of
        ``pubs`` no subscription, and what :meth:`recorder_links_missing` finds."""
        out = [f'{s.topic_name}: no publisher' for s in subs if s.get_publisher_count() < 1]
        out += [f'{p.topic_name}: no subscription' for p in pubs
                if p.get_subscription_count() < 1]
        return out + self.recorder_links_missing()

    def on_tick(self):
        """Called on every heartbeat (steady time); the nodes check their watchdogs here."""

    def subscribe_heartbeat(self, name: str, callback):
        """Subscribe to ``name``'s heartbeat; ``callback(name, info_dict)`` on each (a
        malformed one, or one of another name, is dropped with a throttled warning and is
        no beat)."""
        def cb(msg, name=name):
            try:
                info = heartbeat_info(msg, name, f'{name} heartbeat')
            except MessageError as exc:
                self.warn_throttled('bad_heartbeat', f'dropped a heartbeat: {exc}')
                return
            self._peer_beat[name] = (time.monotonic(), info['busy'])
            callback(name, info)
        return self.sub(DiagnosticStatus, heartbeat_topic(name), cb, QOS_HEARTBEAT)

    def working(self, names) -> set[str]:
        """Those of ``names`` (peers whose heartbeat this node follows) that are alive and
        busy: beating within ``heartbeat_timeout_s`` and inside a long computation (their
        construction, a team plan).  A start-up timeout waits for them: they are slow, not
        gone."""
        now = time.monotonic()
        limit = self.settings.heartbeat_timeout_s
        out = set()
        for n in names:
            seen = self._peer_beat.get(n)
            if seen is not None and seen[1] and now - seen[0] <= limit:
                out.add(n)
        return out

    def attach(self, store, msg, what: str) -> bool:
        """Keep an attachment message in ``store`` (a checking
        :class:`~wisar_msgs_py.conversions.Attachments`); a malformed one is dropped with a
        throttled warning."""
        try:
            store.add(msg)
        except MessageError as exc:
            self.warn_throttled(f'bad_{what}', f'dropped a {what}: {exc}')
            return False
        return True

    # ------------------------------------------------------------------ helpers
    # Publishers and subscriptions are made without rclpy's default event handlers (the
    # incompatible-QoS warnings): every handler is a waitable that the executor adds to its
    # wait set on every turn, and with some fifty endpoints per node that bookkeeping was
    # the largest cost of a lockstep step.  The profiles all come from wisar_msgs_py.topics,
    # so the team's own endpoints cannot disagree.
    def pub(self, msg_type, topic: str, qos):
        p = CountingPublisher(self.create_publisher(
            msg_type, topic, qos.profile(),
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False)))
        self._pubs.append(p)
        return p

    def sub(self, msg_type, topic: str, callback, qos):
        return self.create_subscription(
            msg_type, topic, callback, qos.profile(),
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def warn_throttled(self, key: str, text: str) -> None:
        """A warning at most every :data:`WARN_EVERY_S` per ``key``, with the number of
        similar ones left out since the last."""
        now = time.monotonic()
        entry = self._warned.get(key)
        if entry is None or now - entry[0] >= WARN_EVERY_S:
            extra = f' ({entry[1]} more since the last warning)' if entry and entry[1] else ''
            self.get_logger().warning(text + extra)
            self._warned[key] = [now, 0]
        else:
            entry[1] += 1

    def finish(self, result=True) -> None:
        if not self.finished.done():
            self.finished.set_result(result)


def yield_to_team() -> bool:
    """Put every thread of this process, and the threads it starts later, under the
    kernel's ``SCHED_BATCH`` policy: for the processes that only watch a team (the recorder,
    the map server).  A batch thread gets its fair share of the CPU as before, but its
    wake-up never preempts a running thread: a message that wakes the recorder waits for
    the end of the running thread's slice instead of cutting into a team node's step (in
    lockstep, every step waits for the slowest node).  Linux only; elsewhere, or when the
    kernel refuses, nothing changes.  Returns whether the policy was set."""
    batch = getattr(os, 'SCHED_BATCH', None)
    if batch is None:
        return False
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    done = False
    for tid in tids:
        try:
            os.sched_setscheduler(tid, batch, os.sched_param(0))
            done = True
        except OSError:  # a thread that has just ended, or a kernel that refuses
            pass
    return done


class PolledGroup(CallbackGroup):
    """A callback group the executor never runs: the messages of its subscriptions are
    taken by their owner with :func:`take_messages` (a recorder or a display takes everything
    that has arrived a few times a second, one executor turn for all of it instead of one
    per message)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def take_messages(sub) -> list:
    """Every message waiting in subscription ``sub`` (of a :class:`PolledGroup`, or any
    subscription from its own callback: the rest of a burst in the same turn), as
    ``(message, info)`` pairs, ``info`` rmw's message info (``received_timestamp``,
    ``publication_sequence_number``, ...).  ``message`` is the CDR bytes for a ``raw``
    subscription.  A sample that rclpy cannot turn into a message (see
    :func:`spin_robustly`) is dropped and ends this round; the next poll goes on."""
    out = []
    h = sub.handle
    with h:
        while True:
            try:
                r = h.take_message(sub.msg_type, sub.raw)
            except RuntimeError:
                return out
            if r is None:
                return out
            out.append(r)


#: Wall seconds a latched topic's subscription may have matched its publisher without the
#: message arriving before it is made again.  Fast DDS does not always hand its history to a
#: late-joining reliable, transient-local reader (eProsima/Fast-DDS#3822, a few per cent of
#: matches); a new reader is a new match, and gets the latched sample again.
LATCHED_PATIENCE_S = 6.0


class LatchedWait:
    """The latched topics whose message is due now (published once, before the subscriber
    came): when each subscription matched its publisher, and which have waited
    :data:`LATCHED_PATIENCE_S` since without their message (:meth:`overdue`: subscribe again).
    ``tries[topic]``: how many times a topic has been found overdue."""

    def __init__(self, topics=(), patience_s: float = LATCHED_PATIENCE_S):
        self.patience_s = float(patience_s)
        self.since: dict[str, float | None] = {}  # topic -> matched since (steady s)
        self.tries: dict[str, int] = {}
        for t in topics:
            self.expect(t)

    def expect(self, topic: str) -> None:
        self.since[topic] = None
        self.tries.setdefault(topic, 0)

    def received(self, topic: str) -> bool:
        """Note that ``topic``'s message came; whether it was awaited."""
        if topic not in self.since:
            return False
        del self.since[topic]
        return True

    def overdue(self, topic: str, matched: bool, now: float | None = None) -> bool:
        """Whether ``topic`` (awaited) has had its publisher ``matched`` for the patience
        without its message; if so, its wait starts again (after a new subscription)."""
        if topic not in self.since:
            return False
        if not matched:
            self.since[topic] = None
            return False
        now = time.monotonic() if now is None else now
        since = self.since[topic]
        if since is None:
            self.since[topic] = now
            return False
        if now - since < self.patience_s:
            return False
        self.since[topic] = now
        self.tries[topic] += 1
        return True

    def warning(self, topic: str) -> str:
        """What to log when ``topic`` was :meth:`overdue` and is subscribed again."""
        return (f'{topic}: its latched message had not arrived {self.patience_s:.0f} s after '
                f'its publisher was matched; subscribed again ({self.tries[topic]} times)')

    def __contains__(self, topic: str) -> bool:
        return topic in self.since

    def __bool__(self) -> bool:
        return bool(self.since)


class CountingPublisher:
    """An rclpy Publisher that counts what goes through :meth:`publish` (everything else is
    the publisher's own)."""

    __slots__ = ('_pub', 'count')

    def __init__(self, pub):
        self._pub = pub
        self.count = 0

    def publish(self, msg) -> None:
        self._pub.publish(msg)
        self.count += 1

    def __getattr__(self, name):
        return getattr(self._pub, name)


#: Prefix of the one line a node prints on stderr when it dies of an exception; the
#: supervisor finds it in the node's log (:func:`failure_line`).
FAILED_PREFIX = 'failed: '


def failure_summary(exc: BaseException) -> str:
    """``Type: message (raised at file:line in function[, from file:line in function])``:
    the exception and where it was raised, and the innermost frame of the project's own
    code when the exception came from a library."""
    import traceback
    frames = traceback.extract_tb(exc.__traceback__)
    text = f'{type(exc).__name__}: {exc}'
    if not frames:
        return text

    def where(f):
        parts = f.filename.replace('\\', '/').split('/')
        return f'{"/".join(parts[-2:])}:{f.lineno} in {f.name}'

    inner = frames[-1]
    ours = next((f for f in reversed(frames) if '/wisar_' in f.filename.replace('\\', '/')),
                None)
    text += f' (raised at {where(inner)}'
    if ours is not None and ours is not inner:
        text += f', from {where(ours)}'
    return text + ')'


def failure_line(log_text: str, label: str) -> str | None:
    """The failure summary a node of ``label`` left in its log, if any."""
    mark = f'{label}: {FAILED_PREFIX}'
    for line in reversed(log_text.splitlines()):
        if line.startswith(mark):
            return line[len(mark):]
    return None


def _report_failure(label: str, exc: BaseException) -> int:
    import traceback
    traceback.print_exception(exc, file=sys.stderr, limit=-12)
    print(f'{label}: {FAILED_PREFIX}{failure_summary(exc)}', file=sys.stderr, flush=True)
    return 1


#: Seconds between two warnings about messages that rclpy could not take.
TAKE_WARN_EVERY_S = 5.0


def _failed_take(exc: BaseException) -> bool:
    """Whether ``exc`` was raised by rclpy taking a message off a subscription (turning
    the received sample into a Python message), before any callback of ours ran."""
    import traceback
    return isinstance(exc, RuntimeError) and any(
        f.name == '_take_subscription' for f in traceback.extract_tb(exc.__traceback__))


def spin_robustly(executor, until=None, label: str = '') -> int:
    """``executor.spin()`` (or spin until ``until()`` is true) that survives a message
    rclpy cannot take: rclpy's conversion of a received sample can raise (seen with the
    malformed messages of the fault tests: ``RuntimeError: Unable to convert call argument
    '0' to Python object`` from ``take_message``; rclpy#848 is of that kind).  Such a
    message is dropped, with a throttled warning on stderr, as our own checks drop a
    malformed one.  A ``RuntimeError`` once the context is shut down ends the spin quietly
    (a signal shut it down while the executor turned, after its check of the context: rclpy
    then fails to build its wait set, ``RCLError: ... the given context is not valid``);
    any other exception ends the spin as usual.  Returns how many were dropped."""
    dropped, last_warn, since = 0, -1e9, 0
    while executor.context.ok() and (until is None or not until()):
        try:
            executor.spin_once(timeout_sec=0.5 if until is not None else None)
        except RuntimeError as exc:
            if not executor.context.ok():
                break  # shut down (a signal) while it turned: rclpy's wait set then fails
            if not _failed_take(exc):
                raise
            dropped += 1
            since += 1
            now = time.monotonic()
            if now - last_warn >= TAKE_WARN_EVERY_S:
                more = f' ({since - 1} more since the last warning)' if since > 1 else ''
                print(f'{label}: dropped a message that rclpy could not take: {exc}{more}',
                      file=sys.stderr, flush=True)
                last_warn, since = now, 0
    return dropped


def run_node(make_node, label: str, args=None, *, until_finished: bool = False) -> int:
    """The Jazzy ``main()`` of every node of the team; returns the process exit status.

    ``rclpy.init``, then ``try: spin`` (until ``node.finished`` with ``until_finished``),
    ``except (KeyboardInterrupt, ExternalShutdownException)``, ``finally: destroy_node();
    rclpy.try_shutdown()``.  A bad scenario or parameter ends the node with one line on
    stderr (prefixed by ``label``) and status 2; any other exception with its traceback (the
    innermost frames) and then one line ``<label>: failed: <Type>: <message> (raised at
    <file>:<line> in <function>...)`` (:func:`failure_summary`), and status 1."""
    return run_nodes([make_node], label, args, until_finished=until_finished)


def run_nodes(makers, label: str, args=None, *, until_finished: bool = False) -> int:
    """:func:`run_node` for several nodes in one process (a component container): each of
    ``makers`` (callables without arguments, called in order) builds one node; all spin on
    one ``SingleThreadedExecutor`` and are destroyed at the end, the ones already built too
    when a later one fails.  ``until_finished``: until every node's ``finished`` is done."""
    from rclpy.executors import SingleThreadedExecutor
    install_interrupt_handler()
    rclpy.init(args=args)
    nodes: list = []
    executor = None
    status = 0
    try:
        for make in makers:
            nodes.append(make())
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        spin_robustly(executor, (lambda: all(n.finished.done() for n in nodes))
                      if until_finished else None, label)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ScenarioError, ValueError) as exc:
        if executor is not None:  # raised while running, not a bad parameter or scenario
            status = _report_failure(label, exc)
        else:
            print(f'{label}: {exc}', file=sys.stderr)
            status = 2
    except Exception as exc:  # noqa: BLE001 - the node's last word, then exit 1
        status = _report_failure(label, exc)
    finally:
        TEARDOWN.begin(label, status)
        try:
            for node in reversed(nodes):
                if executor is not None:
                    executor.remove_node(node)
                node.destroy_node()
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            rclpy.try_shutdown()
        finally:
            TEARDOWN.finish()
    return status

