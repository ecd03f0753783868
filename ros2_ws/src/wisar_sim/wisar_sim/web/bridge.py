"""The map's ROS node: the team's topics into a :class:`~wisar_sim.web.state.MapState`.

One more node of the team (``/wisar_map``), which only listens: it subscribes to the topics
the map draws (:func:`~wisar_sim.web.state.map_topics`), reliable and transient-local for
the latched ones a latecomer needs (events, plans, curves, terrain), best effort for the
streams (a display's QoS: no acknowledgements for the team's writers to wait on): the
latest sample only for targets and ``/clock`` (and the poses, for a MapState that does not
take them from the reports), which it samples, a deep queue for the reports (the modes, and
the poses: each vehicle's latest report at every poll, :meth:`MapState.sample_poses`),
sightings and aims.
It beats a heartbeat (``/wisar_map/heartbeat``, the team's format), ready once its
subscriptions to the world's ``/clock`` and the coordinator's events and curves have matched
their publishers: a run
started with ``run_team.sh --web`` waits for that before its first step (parameter ``map``
of the world and the coordinator).
Every :data:`POLL_PERIOD_S` of wall time it takes what has arrived
(:class:`~wisar_msgs_py.node_common.PolledGroup`, one executor turn for all of it) and hands
it to :meth:`MapState.ingest`; every :data:`DISCOVER_PERIOD_S` it looks for vehicles it does
not know yet (``/<vehicle>/pose`` in the graph), so that it can join a running team, and
re-subscribes to a terrain grid (latched, published once when the world starts) whose
publisher it has seen for :data:`~wisar_msgs_py.node_common.LATCHED_PATIENCE_S` without its
message arriving (:class:`~wisar_msgs_py.node_common.LatchedWait`: a new reader gets the
latched sample again).
"""

from __future__ import annotations

import re

from rclpy.clock import Clock, ClockType
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node

from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T
from wisar_msgs_py.node_common import LatchedWait, PolledGroup, take_messages
from wisar_msgs_py.ros2cli import load_message_class
from wisar_sim.web.state import map_topics

POLL_PERIOD_S = 0.1
DISCOVER_PERIOD_S = 2.0
NODE_NAME = T.MAP_NODE

_POSE_TOPIC = re.compile(r'^/((?:uav|ugv)_[1-9][0-9]*)/pose$')
#: Sampled streams: the latest sample is all the map needs.
_SAMPLED = T.QosSpec(1, reliable=False)
#: Streams whose every sample the map uses, deeper than any burst between two polls.
_DEEP = {T.REPORTS: T.QosSpec(1000, reliable=False), T.EVENTS: T.QOS_EVENTS}
_STREAM = T.QosSpec(100, reliable=False)
#: The map is ready (its heartbeat) once these subscriptions have matched a publisher.
_AWAITED = (T.CLOCK, T.EVENTS, T.ISO_CURVES)


class BridgeNode(Node):
    """See the module docstring; ``state``: the MapState to feed; ``vehicles``: names to
    subscribe to at once (others are discovered)."""

    def __init__(self, state, *, vehicles=(), node_name: str = NODE_NAME, **node_kwargs):
        node_kwargs.setdefault('start_parameter_services', False)
        super().__init__(node_name, **node_kwargs)
        self.state = state
        self._group = PolledGroup()
        self._subs: list = []
        self._topics: set[str] = set()
        self._latched_waiting = LatchedWait()  # terrain grids not received yet
        self._qos = {s.name: s for s in T.team_topics(())}
        self._poses = not state.poses_from_reports  # else the reports give them
        self._subscribe(map_topics((), poses=self._poses))
        for v in vehicles:
            self.add_vehicle(v)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(POLL_PERIOD_S, self.poll, clock=steady)
        self.create_timer(DISCOVER_PERIOD_S, self.discover, clock=steady)
        self._hb_pub = self.create_publisher(
            DiagnosticStatus, T.MAP_HEARTBEAT, T.QOS_HEARTBEAT.profile(),
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        self.create_timer(T.HEARTBEAT_PERIOD_S, self.beat, clock=steady)

    def ready(self) -> bool:
        """Whether the map is connected to the team: its subscriptions to the world's
        ``/clock`` and the coordinator's events and curves have matched their publishers
        (what is published from then on reaches it; the latched history too)."""
        subs = dict(self._subs)
        return all(t in subs and subs[t].get_publisher_count() >= 1 for t in _AWAITED)

    def beat(self) -> None:
        ready = self.ready()
        self._hb_pub.publish(C.heartbeat(T.MAP_NODE, 'ready' if ready else 'starting',
                                         ready=ready))

    def _spec(self, topic):
        spec = self._qos.get(topic)
        if spec is None:  # a vehicle topic
            v = topic.split('/')[1]
            spec = {s.name: s for s in T.team_topics([v])}[topic]
        return spec

    def _subscribe(self, topics):
        for topic in topics:
            if topic in self._topics:
                continue
            spec = self._spec(topic)
            if topic in _DEEP:
                qos = _DEEP[topic]
            elif topic in (T.CLOCK, T.TARGETS) or topic.endswith('/' + T.POSE):
                qos = _SAMPLED
            elif spec.qos.latched:
                qos = spec.qos
                if topic in T.WORLD_LATCHED:  # published once, at the world's start
                    self._latched_waiting.expect(topic)
            else:
                qos = _STREAM
            self._subs.append((topic, self._make_sub(topic, spec.type, qos)))
            self._topics.add(topic)

    def _make_sub(self, topic, type_name, qos):
        return self.create_subscription(
            load_message_class(type_name), topic, lambda m: None, qos.profile(),
            callback_group=self._group,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def _check_latched(self) -> None:
        """Re-subscribe to the terrain grids whose message has not come although their
        publisher has been matched for :data:`~wisar_msgs_py.node_common.LATCHED_PATIENCE_S`."""
        waiting = self._latched_waiting
        for i, (topic, sub) in enumerate(self._subs):
            if waiting.overdue(topic, sub.get_publisher_count() >= 1):
                self.destroy_subscription(sub)
                spec = self._spec(topic)
                self._subs[i] = (topic, self._make_sub(topic, spec.type, spec.qos))
                self.get_logger().warning(waiting.warning(topic))

    def add_vehicle(self, name: str) -> None:
        self.state.add_vehicle(name)
        self._subscribe(map_topics([name], poses=self._poses)[len(map_topics(())):])

    def discover(self) -> None:
        # against the topics subscribed to, not the state's vehicles: the reports name a
        # vehicle to the state before its own topics are found
        for name, _ in self.get_topic_names_and_types():
            m = _POSE_TOPIC.match(name)
            if m and T.vehicle_topic(m.group(1), T.PATH) not in self._topics:
                self.add_vehicle(m.group(1))

    def poll(self) -> int:
        """Hand everything that has arrived to the state; returns how many messages."""
        n = 0
        ingest = self.state.ingest
        for topic, sub in self._subs:
            for msg, _ in take_messages(sub):
                ingest(topic, msg)
                if self._latched_waiting.received(topic):
                    self.get_logger().info(f'{topic}: received')
                n += 1
        if not self._poses:
            self.state.sample_poses()
        if self._latched_waiting:
            self._check_latched()
        return n
