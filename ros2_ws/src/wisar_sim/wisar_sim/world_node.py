"""The world node: ground truth, sensors and the clock of a simulated ROS run.

A thin adapter over :class:`wisar_sim.world.World` (the same object the headless engine
uses, built from the same scenario and seed).  It owns the targets and the vehicles' true
positions, is the only publisher of ``/clock``, and runs the control step of
docs/architecture.md over ROS:

1. at ``t_k`` it publishes ``/clock``, then the observations of every live vehicle over
   the swept interval ``k-1 -> k``: the sightings and identifications as Odometry on
   ``<vehicle>/detections``, then one record for all on ``/world/observations``; and the
   targets' ground truth (``/world/targets``);
2. the vehicles step and report to the coordinator (``/search/reports``);
3. the coordinator answers with its commands of step ``k`` (``/search/commands``), which
   carry the next positions the vehicles reported;
4. in **lockstep** (the default) the world advances as soon as that batch is in: it moves
   the vehicles to those positions and starts ``k+1``.  With ``realtime_factor`` X > 0 it
   paces the steps at ``step_s / X`` of wall time instead and goes on without a late
   answer (a vehicle it has no position for stays where it was).

A vehicle is dropped from the step when the coordinator declares it lost (the ``lost`` list
of its commands) and stepped again from the step after the batch whose list no longer
names it (it rejoined; the batch carries its position); the world's own heartbeat watchdog
judges the vehicles only once the coordinator is lost.  Without a coordinator
(its heartbeat silent) the world subscribes to the vehicles' reports itself (latched, so it
gets the current step's) and goes on with the vehicles alone.  The terrain layers (three
OccupancyGrids, and the elevation in metres as a 32FC1 Image on ``/world/elevation_m``) are
published once, latched (TRANSIENT_LOCAL), for latecomers.  The node completes
``finished`` when the search is over.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import Image, NavSatFix
from std_msgs.msg import String

from wisar_coordinator.node import load_context
from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T
from wisar_msgs_py.node_common import TeamNode, run_node
from wisar_sim.world import World


class WorldNode(TeamNode):
    """See the module docstring.  ``ctx``: an already built MissionContext (tests)."""

    def __init__(self, *, ctx=None, **node_kwargs):
        super().__init__('world', **node_kwargs)
        s = self.settings
        self.ctx = ctx if ctx is not None else load_context(s, self.get_logger())
        ctx = self.ctx
        # the mission's seed as the engine takes it: run_mission(ctx, rng=SeedSequence(seed))
        # (the engine's default_mission_seed when the seed parameter is -1)
        self.seed = s.mission_seed(ctx.scenario)
        self.world = World(ctx, np.random.SeedSequence(self.seed))
        self.names = [v.name for v in ctx.vehicles]
        self._known = set(self.names)
        start = {v.name: (float(v.start[0]), float(v.start[1])) for v in ctx.vehicles}
        self.pos_prev = dict(start)
        self.pos_now = dict(start)
        self.lost: set[str] = set()
        self.k = -1  # the step in progress (-1: not started)
        self.expect: set[str] = set()  # vehicles whose report of step k is awaited
        self.reports: dict = {}
        self.batch_k = -2  # last command batch received
        self.search_done = False
        self.coordinator_lost = False
        self.ready_peers: set[str] = set()
        self._advancing = False  # inside the lockstep loop of _check_step
        self.stats = {'steps': 0, 'observe_s': 0.0, 'publish_s': 0.0, 'wall_start': None,
                      'wall_end': None, 'cpu0': None}

        # publishers
        self.clock_pub = self.pub(ClockMsg, T.CLOCK, T.QOS_CLOCK_PUB)
        self.targets_pub = self.pub(PoseArray, T.TARGETS, T.QOS_POSE)
        self.grid_pubs = {
            'obstacles': self.pub(OccupancyGrid, T.OBSTACLES, T.QOS_LATCHED),
            'tree_cover': self.pub(OccupancyGrid, T.TREE_COVER, T.QOS_LATCHED),
            'elevation': self.pub(OccupancyGrid, T.ELEVATION, T.QOS_LATCHED),
        }
        self.elevation_pub = self.pub(Image, T.ELEVATION_M, T.QOS_LATCHED)
        self.obs_pub = self.pub(String, T.OBSERVATIONS, T.QOS_STEP)
        self.det_pubs = {n: self.pub(Odometry, T.vehicle_topic(n, T.DETECTIONS), T.QOS_STEP)
                         for n in self.names}
        # subscriptions (the reports only once the coordinator is lost)
        self.reports_sub = None
        self.commands_sub = self.sub(String, T.COMMANDS, self._on_commands, T.QOS_STEP)
        # The coordinator decides who is in the team (its batch's lost list); the world
        # judges the vehicles' heartbeats itself only once the coordinator is lost.
        self.watch = self.watchdog([T.COORDINATOR_NODE])
        self.vehicle_watch = self.watchdog(self.names)
        self._coord_lost_list: set[str] = set()  # the lost list of the last batch
        for n in self.names + [T.COORDINATOR_NODE]:
            self.subscribe_heartbeat(n, self._on_heartbeat)
        for watcher in self._watchers():  # awaited at the start, not watched (the search
            self.subscribe_heartbeat(watcher, self._on_recorder_heartbeat)  # does not need them)

        self._publish_terrain()
        if ctx.scenario.geo is not None:  # the map frame on the earth, latched
            self.origin_pub = self.pub(NavSatFix, T.ORIGIN, T.QOS_ORIGIN)
            self.origin_pub.publish(C.origin_fix(ctx.scenario.geo, ctx.terrain,
                                                 stamp_s=ctx.t_start_s))
        self._t_created = time.monotonic()
        self._pace_timer = None
        if not s.lockstep:
            period = ctx.dt_s / s.realtime_factor
            self._pace_timer = self.create_timer(period, self._on_pace, clock=self.steady)
            self._next_due = None
        self.get_logger().info(
            f'world: scenario {ctx.scenario.name}, mission seed {self.seed}, '
            f'{len(self.names)} vehicles, {ctx.n_steps} steps of {ctx.dt_s:g} s, '
            + ('lockstep' if s.lockstep else f'paced at {s.realtime_factor:g}x real time'))

    # ------------------------------------------------------------------ terrain
    def _publish_terrain(self):
        tr = self.ctx.terrain
        if tr is None:
            return
        grids = C.terrain_to_grids(tr, stamp_s=self.ctx.t_start_s)
        for key, pub in self.grid_pubs.items():
            pub.publish(grids[key])
        self.elevation_pub.publish(C.elevation_to_image(tr, stamp_s=self.ctx.t_start_s))

    # ------------------------------------------------------------------ liveness
    def _on_heartbeat(self, name, info):
        watch = self.watch if name == T.COORDINATOR_NODE else self.vehicle_watch
        if watch.beat(name) and info['ready']:
            self.ready_peers.add(name)
        if name != T.COORDINATOR_NODE:
            self.note_inputs(info)

    def _watchers(self) -> list[str]:
        """The recorder and the live map of the run, when it has them."""
        return [n for n in (self.settings.recorder, self.settings.map) if n]

    def _on_recorder_heartbeat(self, name, info):
        if info['ready']:
            self.ready_peers.add(name)

    def on_tick(self):
        if self.k < 0:
            self._maybe_start()
            return
        if self.watch.expired():
            self._lose_coordinator('heartbeat silent')
        for name in self.vehicle_watch.expired():
            if name not in self.lost:
                self.get_logger().warning(f'{name} lost (heartbeat silent)')
                self._drop(name)
        self._check_step()

    def _own_links_ready(self) -> bool:
        if self.commands_sub.get_publisher_count() < 1:
            return False
        if self.obs_pub.get_subscription_count() < self.input_readers(self.names):
            return False
        return (all(self.det_pubs[n].get_subscription_count() >= 1 for n in self.names)
                and self.recorder_matched())

    def _lose_coordinator(self, why: str):
        if self.coordinator_lost:
            return
        self.coordinator_lost = True
        self.watch.mark_lost(T.COORDINATOR_NODE)
        self.vehicle_watch.arm()
        self.get_logger().warning(f'coordinator lost ({why}): going on with the vehicles '
                                  f'alone')
        self.reports_sub = self.sub(String, T.REPORTS, self._on_report, T.QOS_REPORTS_SUB)

    def _maybe_start(self):
        if self.search_done:
            return
        everyone = set(self.names) | {T.COORDINATOR_NODE} | set(self._watchers())
        waited = time.monotonic() - self._t_created
        # late: the timeout has passed and no missing peer is still working (a coordinator
        # computing a large team's plan beats, busy: it is slow, not gone)
        late = (waited > self.settings.startup_timeout_s
                and not self.working(everyone - self.ready_peers))
        all_ready = self.ready_peers >= everyone and self._own_links_ready()
        if all_ready and self.batch_k >= -1:
            self.state = 'running'
            self.ready = True
            self._start()
        elif late:
            missing = sorted(everyone - self.ready_peers)
            self.get_logger().warning(f'starting without {", ".join(missing)} '
                                      f'(not ready after {waited:.0f} s)')
            if T.COORDINATOR_NODE in missing and self.batch_k < -1:
                self._lose_coordinator('not ready')
            for n in missing:
                if n in self.names:
                    self.lost.add(n)
                    self.vehicle_watch.mark_lost(n)
            self.state = 'running'
            self.ready = True
            self._start()
        else:
            self.ready = self._own_links_ready()

    def _start(self):
        self.watch.arm()
        self.stats['wall_start'] = time.monotonic()
        self.stats['cpu0'] = time.process_time()
        if self.settings.lockstep:
            self._begin_step(0)
        else:
            self._next_due = time.monotonic()
            self._on_pace()

    def _drop(self, name):
        self.lost.add(name)
        self.expect.discard(name)

    # ------------------------------------------------------------------ step pipeline
    def _begin_step(self, k: int):
        t0 = time.perf_counter()
        ctx = self.ctx
        self.k = self.k_now = k
        t = ctx.time_of(k)
        self.reports = {}
        live = {n: self.pos_now[n] for n in self.names if n not in self.lost}
        self.expect = set(live)
        clock = ClockMsg()
        clock.clock = C.to_stamp(t)
        self.clock_pub.publish(clock)
        t1 = time.perf_counter()
        obs = self.world.observe(k, self.pos_prev, live)
        t2 = time.perf_counter()
        enc = C.encode_observations(k, t, obs)
        for n, msgs in enc.odoms.items():
            for m in msgs:
                self.det_pubs[n].publish(m)
        self.obs_pub.publish(enc.to_string())
        self.targets_pub.publish(C.targets_to_pose_array(self.world.target_positions(k), t))
        t3 = time.perf_counter()
        self.stats['observe_s'] += t2 - t1
        self.stats['publish_s'] += (t1 - t0) + (t3 - t2)
        self.stats['steps'] += 1
        self._check_step()

    def _on_report(self, msg: String):
        try:
            d = C.loads(msg.data, 'report')
            name = C.check_vehicle(d.get('vehicle'), self._known, 'report.vehicle')
            k = d.get('k')
            pos = C._xy(d.get('next_position'), 'report.next_position')
        except C.MessageError as exc:
            self.warn_throttled('bad_report', f'dropped a report: {exc}')
            return
        if name in self.lost or k != self.k:
            return  # a lost vehicle, or a late report of an earlier step
        self.reports[name] = pos
        self.expect.discard(name)
        self._check_step()

    def _on_commands(self, msg: String):
        try:
            b = C.parse_commands(C.loads(msg.data, 'commands'), self._known)
        except C.MessageError as exc:
            self.warn_throttled('bad_commands', f'dropped a command batch: {exc}')
            return
        if b.k <= self.batch_k:
            return
        self.batch_k = b.k
        if b.k == self.k and not self.coordinator_lost:
            self.reports = dict(b.positions)
            self.expect.clear()
        lost_now = set(b.lost)
        for n in lost_now - self._coord_lost_list:
            if n not in self.lost:
                self._drop(n)
                self.vehicle_watch.mark_lost(n)
        for n in self._coord_lost_list - lost_now:  # rejoined: stepped again from k + 1
            self.lost.discard(n)
            self.vehicle_watch.revive(n)
            self.get_logger().info(f'{n} rejoined')
        self._coord_lost_list = lost_now
        if b.done:
            self.search_done = True
        if self.k < 0:
            self._maybe_start()
        else:
            self._check_step()

    def _step_answered(self) -> bool:
        if self.k < 0:
            return False
        if self.coordinator_lost:
            return not self.expect
        return self.batch_k >= self.k

    def _check_step(self):
        """In lockstep, advance while the step in progress is answered.

        Iterative: a step whose answers are all in when it begins (every vehicle lost, the
        coordinator's batch already here) is advanced by this loop, not from inside
        :meth:`_begin_step`, so the stack stays flat however many steps complete at once.
        A call from within the loop (``_begin_step`` checks its own step) only returns: the
        loop looks again."""
        if self._advancing or not self.settings.lockstep:
            return
        self._advancing = True
        try:
            with self.busy():  # many steps in one callback: the heartbeat goes on
                while self._step_answered() and not self.finished.done():
                    self._advance()
        finally:
            self._advancing = False

    def _advance(self):
        """Step ``k`` is answered (or, when paced, due): move the vehicles, go on."""
        self.pos_prev = self.pos_now
        self.pos_now = dict(self.pos_now)
        self.pos_now.update(self.reports)
        if self.search_done or self.k >= self.ctx.n_steps:
            self._end()
            return
        self._begin_step(self.k + 1)

    def _on_pace(self):
        if self.k < -1 or self.finished.done():
            return
        now = time.monotonic()
        if self.k == -1:
            if self.stats['wall_start'] is None:
                return
            self._next_due = now + self.ctx.dt_s / self.settings.realtime_factor
            self._begin_step(0)
            return
        period = self.ctx.dt_s / self.settings.realtime_factor
        if now + 1e-4 < self._next_due:
            return
        if not self._step_answered() and now < self._next_due + period:
            return  # allow one period of lateness before going on without the answers
        self._next_due = max(self._next_due + period, now)
        self._advance()

    def _end(self):
        self.stats['wall_end'] = time.monotonic()
        self.state = 'done'
        st = self.stats
        wall = st['wall_end'] - st['wall_start']
        sim = self.ctx.time_of(self.k) - self.ctx.t_start_s
        self.get_logger().info(
            f'search over at step {self.k} (t = {self.ctx.time_of(self.k):.0f} s): '
            f'{st["steps"]} steps in {wall:.2f} s of wall time '
            f'({sim / wall if wall > 0 else float("inf"):.1f}x real time); CPU '
            f'{time.process_time() - st["cpu0"]:.2f} s in the loop (world.observe '
            f'{st["observe_s"]:.2f} s, encoding and publishing {st["publish_s"]:.2f} s of wall '
            f'time), {st["cpu0"]:.2f} s before it')
        self.finish(True)


def main(args=None):
    return run_node(WorldNode, 'world_node', args, until_finished=True)


if __name__ == '__main__':
    sys.exit(main())
