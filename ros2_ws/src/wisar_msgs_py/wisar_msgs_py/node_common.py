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
* offers ``finished`` (a Future the node completes when its work is over) and
  :func:`run_node`, the Jazzy ``main()`` pattern that every node module calls.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time

import rclpy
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
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.finished = Future()
        self.state = 'starting'
        self.ready = False
        self.k_now: int | None = None
        self._warned: dict[str, list] = {}
        self._hb_pub = self.pub(DiagnosticStatus, heartbeat_topic(self.hb_name), QOS_HEARTBEAT)
        self._watchdogs: list[Watchdog] = []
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
        if gap > 3.0 * self.settings.heartbeat_period_s:
            self.on_stall(gap)
        self.on_tick()

    def on_stall(self, gap_s: float):
        """The executor did not run for ``gap_s`` (a long callback, or the process was
        stopped): heartbeats that arrived meanwhile are still queued, so the watchdogs must
        not judge the silence: every watchdog of the node (:meth:`watchdog`) excuses its
        peers."""
        for w in self._watchdogs:
            w.excuse()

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
                                                   k=self.k_now, busy=self._busy > 0))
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
            if took > 3.0 * self.settings.heartbeat_period_s:
                self.on_stall(took)

    def destroy_node(self):
        self._hb_stop.set()
        if self._hb_thread.is_alive() and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(timeout=2.0)
        return super().destroy_node()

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
            callback(name, info)
        return self.sub(DiagnosticStatus, heartbeat_topic(name), cb, QOS_HEARTBEAT)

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
        return self.create_publisher(
            msg_type, topic, qos.profile(),
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))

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


def run_node(make_node, label: str, args=None, *, until_finished: bool = False) -> int:
    """The Jazzy ``main()`` of every node of the team; returns the process exit status.

    ``rclpy.init``, then ``try: spin`` (until ``node.finished`` with ``until_finished``),
    ``except (KeyboardInterrupt, ExternalShutdownException)``, ``finally: destroy_node();
    rclpy.try_shutdown()``.  A bad scenario or parameter ends the node with one line on
    stderr (prefixed by ``label``) and status 2; any other exception with its traceback (the
    innermost frames) and then one line ``<label>: failed: <Type>: <message> (raised at
    <file>:<line> in <function>...)`` (:func:`failure_summary`), and status 1."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        if until_finished:
            rclpy.spin_until_future_complete(node, node.finished)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ScenarioError, ValueError) as exc:
        if node is not None:  # raised while running, not a bad parameter or scenario
            return _report_failure(label, exc)
        print(f'{label}: {exc}', file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the node's last word, then exit 1
        return _report_failure(label, exc)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
