"""The recorder node: every topic of a team into a rosbag2 bag (MCAP storage).

``run_team.sh --record DIR`` starts it beside the team (``recorder_node --ros-args
--params-file FILE``, node ``/recorder``).  It subscribes to every topic of the team
(:func:`wisar_msgs_py.topics.team_topics`: the same names, types and QoS as the publishers,
reliable, transient-local where they are latched, a deep queue of :data:`RECORD_DEPTH`
samples per topic) and writes each
message as the CDR bytes it arrived in (``raw`` subscriptions), with its ``ros2msg`` schema,
into ``DIR/DIR_0.mcap`` (:class:`wisar_sim.bag.BagWriter`); ``DIR/metadata.yaml`` says what the
bag holds, with the QoS profiles the publishers offered (from the graph).

Log times are simulated time: the latest ``/clock`` the world had published when the message
was published, both placed by their publication timestamps (rmw's ``source_timestamp``;
rosbag2 with ``use_sim_time`` takes instead the ``/clock`` it has itself received when the
message arrives).  Messages from different writers reach the recorder by different paths and
with different delays, and on a loaded machine either a ``/clock`` or a pose has been seen to
come in steps after the other: by publication times, neither the paths nor the recorder's
own scheduling move the log times.  A message is written :data:`SETTLE_NS` after it was
published, in the order of publication, and not before every /clock published before it is
in: a gap in the /clocks' sequence numbers (a sample the transport lost and sends again)
holds the messages after it back (:data:`CLOCK_GAP_WAIT_S`).  Messages published before the first ``/clock`` are
logged at the scenario's start (and so each ``/clock`` at its own time).

Nothing is dropped in lockstep: the recorder reports ``ready`` in its heartbeat (``/recorder/
heartbeat``) only once each of its subscriptions has matched all the topic's publishers, and
the team's nodes (parameter ``recorder``) are ready only once their publishers have matched
the recorder's subscriptions; the world and the coordinator wait for it before the search
starts.  It is ready only once the terrain the world latched at its start
(:data:`~wisar_msgs_py.topics.WORLD_LATCHED`) is in as well: Fast DDS does not always hand a latched history to a late-joining reader, so a
subscription whose message has not come a while after it matched is made again
(:class:`~wisar_msgs_py.node_common.LatchedWait`), up to :data:`ONCE_TRIES` times.  Its subscriptions are not run by the executor: a steady timer takes whatever has
arrived every :data:`POLL_PERIOD_S` (one executor turn per poll instead of one per message).
On SIGINT or SIGTERM it takes what is left, finishes the MCAP file and writes the metadata,
so an interrupted run leaves a readable bag.

With a live map beside it (``run_team.sh --record --web``, parameter ``map_feed_fd``), it
hands on the messages of the map's topics to the map server at each poll, over a pipe
(:mod:`wisar_sim.web.feed`), so that the team delivers them to one reader instead of two.
"""

from __future__ import annotations

import bisect
import math
import os
import struct
import sys
import time

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from wisar_msgs_py import topics as T
from wisar_msgs_py.conversions import stamp_ns
from wisar_msgs_py.node_common import (LatchedWait, PolledGroup, TeamNode, run_node,
                                       take_messages, yield_to_team)
from wisar_msgs_py.ros2cli import load_message_class
from wisar_msgs_py.scenario import scenario_text
from wisar_sim.bag import BagWriter, qos_dict
from wisar_sim.web.feed import FeedWriter
from wisar_sim.web.state import map_topics

#: Wall seconds between two takes of everything that has arrived.
POLL_PERIOD_S = 0.1
#: Samples each subscription keeps until they are taken (KEEP_LAST): far more than arrive
#: on any topic between two polls (the busiest, ``/search/reports``, gets one report per
#: vehicle and step: about 50 in 100 ms for example1's 13 vehicles at 35 steps a second).
#: KEEP_ALL would say "never drop" outright, but a KEEP_ALL reader costs every writer of
#: the team: measured on example1 (lockstep, the whole 3000 s), the team's own CPU rose by
#: 30 s (+18 %) with KEEP_ALL subscriptions against 11 s with these, the search loop by
#: 23 % against 9 %.  A poll that takes this many from one subscription may have lost the
#: oldest: the recorder counts it (``possible_drops``) and warns.
RECORD_DEPTH = 2000
#: How many times a subscription to a topic the world latched at its start
#: (:data:`~wisar_msgs_py.topics.WORLD_LATCHED`; the recorder is ready only once their
#: messages are in, so that the bag of a run has its terrain) is made again (every
#: :data:`~wisar_msgs_py.node_common.LATCHED_PATIENCE_S`) before the recorder gives up
#: waiting for it and records without it (a warning says so).
ONCE_TRIES = 3
#: A message is written once the wall clock is this far past its publication time (ns), so
#: that every /clock published before it has been taken (a /clock has been seen to reach the
#: recorder three steps, about 0.1 s, after the poses of the next steps).
SETTLE_NS = 1_000_000_000
#: A /clock can come far later than that: a sample the shared-memory transport lost is sent
#: again at the writer's next heartbeat (Fast DDS: every 3 s), and the /clocks after it come
#: in meanwhile.  Such a gap in the /clocks' sequence numbers holds back the messages
#: published after the last /clock before it, until the missing one is in; after this many
#: seconds the recorder gives up on it (with a warning) and goes on.
CLOCK_GAP_WAIT_S = 10.0


def _ignore(msg) -> None:  # never called: the executor does not run PolledGroup
    pass


def clock_ns(cdr: bytes) -> int:
    """The time in a CDR-encoded ``rosgraph_msgs/Clock`` (integer nanoseconds)."""
    little = len(cdr) > 1 and cdr[1] & 1
    sec, nsec = struct.unpack_from('<iI' if little else '>iI', cdr, 4)
    return sec * 1_000_000_000 + nsec


def say_started(fd: int) -> None:
    """Tell the supervisor, over the pipe ``fd`` (parameter ``started_fd``), that the
    subscriptions exist: one byte, and the pipe closed.  A supervisor that has gone is no
    reason to stop recording."""
    try:
        os.write(fd, b'1')
    except OSError:
        pass
    finally:
        try:
            os.close(fd)
        except OSError:
            pass


def subscription_qos(spec: T.QosSpec) -> QoSProfile:
    """What the recorder asks for: the publishers' reliability and durability, and
    :data:`RECORD_DEPTH` samples kept until they are taken."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(RECORD_DEPTH, spec.depth),
                      reliability=(ReliabilityPolicy.RELIABLE if spec.reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.latched
                                  else DurabilityPolicy.VOLATILE))


class RecorderNode(TeamNode):
    """See the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__('recorder', **node_kwargs)
        s = self.settings
        sc = s.load_scenario()
        text, _, base = scenario_text(s.scenario)
        self.t0_ns = stamp_ns(sc.start_s)
        self.specs = T.team_topics([v.name for v in sc.team.vehicles],
                                   geo=sc.geo is not None)
        self.bag = BagWriter(s.bag_dir, custom_data={
            'wisar.scenario': s.scenario, 'wisar.scenario_name': sc.name,
            'wisar.mission_seed': str(s.mission_seed(sc)), 'wisar.scenario_yaml': text,
            'wisar.scenario_dir': str(base or '')})
        self._group = PolledGroup()
        self.subs = [(spec, self._subscribe(spec)) for spec in self.specs]
        self.once = LatchedWait(sp.name for sp in self.specs if sp.name in T.WORLD_LATCHED)
        self._clock_index = next(i for i, (sp, _) in enumerate(self.subs) if sp.name == T.CLOCK)
        self._topics = [None] * len(self.subs)  # bag topics, registered once matched
        self._pending: list = []  # (published_ns, sub index, sequence, cdr), sorted as tuples
        self._clock_pub: list[int] = []  # publication times of /clock messages (sorted)
        self._clock_sim: list[int] = []  # and their times
        self._clock_next = None  # the sequence number after the /clocks taken without a gap
        self._clock_done_ns = 0  # publication time of the last of those
        self._clock_ahead: dict = {}  # sequence number -> publication time, past a gap
        self._gap_since = None  # monotonic time the gap was first seen
        self.stats = {'polls': 0, 'poll_s': 0.0, 'take_s': 0.0, 'write_s': 0.0}
        self.possible_drops: dict[str, int] = {}  # topic -> polls that filled its queue
        self.feed = None  # the live map's feed (run_team.sh --record --web)
        if s.map_feed_fd >= 0:
            drawn = set(map_topics([v.name for v in sc.team.vehicles], poses=False))
            self.feed = FeedWriter(s.map_feed_fd, {sp.name: sp.type for sp in self.specs
                                                   if sp.name in drawn})
        self._poll_timer = self.create_timer(POLL_PERIOD_S, self.poll, clock=self.steady)
        self.get_logger().info(f'recorder: {len(self.subs)} topics into {self.bag.directory}')
        if s.started_fd >= 0:
            say_started(s.started_fd)

    def _subscribe(self, spec: T.TopicSpec):
        return self.create_subscription(
            load_message_class(spec.type), spec.name, _ignore, subscription_qos(spec.qos),
            raw=True, callback_group=self._group,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    # ------------------------------------------------------------------ start-up
    def _matched(self) -> bool:
        return all(sub.get_publisher_count() >= spec.publishers for spec, sub in self.subs)

    def _latched_in(self) -> bool:
        """Whether the world's latched messages are in, or given up; a
        subscription whose message is overdue is made again (a new reader gets it)."""
        once = self.once
        for i, (spec, sub) in enumerate(self.subs):
            if spec.name not in once or once.tries[spec.name] >= ONCE_TRIES:
                continue
            if once.overdue(spec.name, sub.get_publisher_count() >= spec.publishers):
                self.take_all()  # nothing that has arrived is lost with the old reader
                if spec.name not in once:
                    continue
                self.destroy_subscription(sub)
                self.subs[i] = (spec, self._subscribe(spec))
                self.get_logger().warning(
                    once.warning(spec.name) + ('' if once.tries[spec.name] < ONCE_TRIES else
                                               '; recording without waiting for it'))
        return all(once.tries[t] >= ONCE_TRIES for t in once.since)

    def on_tick(self):
        if not self.ready and self._matched() and self._latched_in():
            for i in range(len(self.subs)):
                self._topic(i)
            self.bag.write_metadata()
            self.ready = True
            self.state = 'recording'
            self.get_logger().info('recorder: every topic matched, recording')

    def _topic(self, i: int):
        """The bag topic of subscription ``i``, registered with the QoS profiles its
        publishers offer now."""
        t = self._topics[i]
        if t is None:
            spec, _ = self.subs[i]
            try:
                infos = self.get_publishers_info_by_topic(spec.name)
            except Exception:  # noqa: BLE001 - the context is gone (shutting down)
                infos = []
            hashes = [str(getattr(x, 'topic_type_hash', '') or '') for x in infos]
            t = self.bag.add_topic(spec.name, spec.type, [qos_dict(x.qos_profile) for x in infos],
                                   type_hash=hashes[0] if hashes else '')
            self._topics[i] = t
        return t

    # ------------------------------------------------------------------ recording
    def take_all(self) -> int:
        """Take every message that has arrived; returns how many."""
        n = 0
        clock = self._clock_index
        pending = self._pending
        now = time.time_ns()
        feed = self.feed if self.feed is not None and not self.feed.closed else None
        for i, (spec, sub) in enumerate(self.subs):
            taken = take_messages(sub)
            if feed is not None and taken and feed.wants(spec.name):
                for data, _ in taken:
                    feed.add(spec.name, data)
            if len(taken) >= sub.qos_profile.depth:
                self.possible_drops[spec.name] = self.possible_drops.get(spec.name, 0) + 1
                self.warn_throttled(
                    'queue_full', f'{spec.name}: {len(taken)} messages in one poll, as many '
                    f'as the queue holds: older ones may have been dropped (the recorder '
                    f'fell behind)')
            for data, info in taken:
                # (an rmw that does not stamp: when it arrived, or when it was taken)
                sent = info.get('source_timestamp') or info['received_timestamp'] or now
                if i == clock:
                    j = bisect.bisect_right(self._clock_pub, sent)
                    self._clock_pub.insert(j, sent)
                    self._clock_sim.insert(j, clock_ns(data))
                    self._clock_seen(info.get('publication_sequence_number') or 0, sent)
                elif self.once:
                    self.once.received(self.subs[i][0].name)
                pending.append((sent, i, info.get('publication_sequence_number') or 0, data))
                n += 1
        return n

    def _clock_seen(self, seq: int, sent: int) -> None:
        """Account a /clock by its sequence number (see :data:`CLOCK_GAP_WAIT_S`)."""
        if self._clock_next is None:
            self._clock_next = seq
        if seq < self._clock_next:  # one given up on, or an rmw without sequence numbers
            return
        self._clock_ahead[seq] = sent
        self._close_gap()

    def _close_gap(self) -> None:
        while self._clock_next in self._clock_ahead:
            self._clock_done_ns = max(self._clock_done_ns,
                                      self._clock_ahead.pop(self._clock_next))
            self._clock_next += 1
        if not self._clock_ahead:
            self._gap_since = None
        elif self._gap_since is None:
            self._gap_since = time.monotonic()

    def watermark(self, now_ns: int) -> int:
        """Messages published at or before this time (ns) may be written: :data:`SETTLE_NS`
        ago, and not past a gap in the /clocks (unless it has lasted
        :data:`CLOCK_GAP_WAIT_S`: then the missing ones are given up)."""
        mark = now_ns - SETTLE_NS
        if self._clock_ahead:
            if time.monotonic() - self._gap_since < CLOCK_GAP_WAIT_S:
                return min(mark, self._clock_done_ns)
            missing = min(self._clock_ahead) - self._clock_next
            self.warn_throttled('clock_gap', f'{missing} /clock message(s) did not come in '
                                f'{CLOCK_GAP_WAIT_S:g} s: the messages after them are logged '
                                f'at the /clock before')
            self._clock_next = min(self._clock_ahead)
            self._gap_since = None  # a further gap gets a wait of its own
            self._close_gap()
        return mark

    def _sim_ns(self, sent: int) -> int:
        """The time of the latest /clock published at or before ``sent``."""
        j = bisect.bisect_right(self._clock_pub, sent) - 1
        return self._clock_sim[j] if j >= 0 else self.t0_ns

    def flush(self, watermark_ns: int | None = None) -> None:
        """Write the messages published before ``watermark_ns`` (all of them with None), in
        the order they were published."""
        if not self._pending:
            return
        # plain tuple order (publication time, topic, sequence): what is left from the last
        # flush is one sorted run, so this costs little more than sorting the new messages
        self._pending.sort()
        if watermark_ns is None:
            ready, self._pending = self._pending, []
        else:
            cut = bisect.bisect_right(self._pending, (watermark_ns, math.inf))
            ready, self._pending = self._pending[:cut], self._pending[cut:]
        write = self.bag.write
        for sent, i, seq, data in ready:
            t = self._sim_ns(sent)  # a /clock's own time (the latest published at its own)
            write(self._topics[i] or self._topic(i), t, data, sequence=seq)

    def _feed_poll(self) -> None:
        """Hand this poll's messages on to the live map (see :mod:`wisar_sim.web.feed`)."""
        feed = self.feed
        if feed is None or feed.closed:
            return
        feed.end_poll()
        if feed.closed:
            self.get_logger().warning(f'live map feed: {feed.why_closed}; recording goes on')

    def poll(self):
        t0 = time.thread_time()
        self.take_all()
        self._feed_poll()
        t1 = time.thread_time()
        self.flush(self.watermark(time.time_ns()))
        t2 = time.thread_time()
        st = self.stats
        st['polls'] += 1
        st['take_s'] += t1 - t0
        st['write_s'] += t2 - t1
        st['poll_s'] += t2 - t0

    def destroy_node(self):
        if not self.bag.closed:
            try:
                self.take_all()
                self._feed_poll()
                if self.feed is not None:
                    self.feed.finish()  # the map reads the end of the stream
                self.flush()
                for i in range(len(self.subs)):  # every team topic is listed, even if silent
                    self._topic(i)
            finally:
                self.bag.close()
            st = self.stats
            print(f'[recorder] wrote {self.bag.message_count} messages on '
                  f'{len(self.bag.topics)} topics to {self.bag.directory} '
                  f'({st["polls"]} polls: {st["poll_s"]:.2f} CPU s, taking {st["take_s"]:.2f} s, '
                  f'writing {st["write_s"]:.2f} s; {time.process_time():.2f} CPU s in all)'
                  + (f'; queues filled (messages may be missing): {self.possible_drops}'
                     if self.possible_drops else ''),
                  file=sys.stderr, flush=True)
        return super().destroy_node()


def main(args=None):
    yield_to_team()  # the team's steps first (node_common.yield_to_team)
    return run_node(RecorderNode, 'recorder_node', args)


if __name__ == '__main__':
    sys.exit(main())
