"""The coordinator node: the team's decisions over ROS.

A thin adapter over :class:`wisar_coordinator.decisions.Coordinator` (the object the
headless engine uses): curve-range assignment and the plans (its initial commands),
dispatch, relay, re-planning on clues and on the loss of a vehicle.

* When every vehicle is ready (heartbeats) it publishes the initial commands (the batch of
  step -1: one ``plan`` per vehicle, the plans on ``<vehicle>/plan``).
* It collects the reports of step ``k`` (``/search/reports``, the targets they mention on
  ``<vehicle>/sightings``); when every live vehicle has reported it calls
  ``Coordinator.step(k, t, reports)`` with the reports in team order (as the engine does),
  publishes the events on ``/search/events`` and then the batch of commands of step ``k``
  on ``/search/commands`` (attachments first).  The batch goes out every step, empty or not:
  it is what the world and the vehicles wait for in lockstep.
* A vehicle whose heartbeat is silent for ``heartbeat_timeout_s`` (steady time) is lost
  (reason ``heartbeat``); so is one that beats but whose report of the step under way is
  ``step_timeout_s`` late (reason ``stalled``: stuck in a computation), counted from the
  first sign that the step began (a report of it, or the world's heartbeat at it), so
  that a stalled world or the coordinator's own re-plan never counts.
  ``Coordinator.vehicle_lost`` re-plans the others (and hands a dispatched UGV's target to
  the next one); its commands go out with the current step's batch, whose ``lost`` list
  tells the world to stop waiting for it.
* A lost vehicle that answers again (its heartbeat is back, ready, not busy, and its last
  report is in) rejoins at the next step: ``Coordinator.vehicle_rejoined`` re-plans the free
  vehicles with it, and its name leaves the batch's ``lost`` list (the world steps it again
  from the next step, at the position carried in the batch).
* The world's heartbeat is watched too: while it is silent the coordinator says
  ``world_silent`` in its own heartbeat (it only ever acts on reports, so nothing stale
  happens) and goes back to ``running`` when the world beats again.
* Every ``markers_period_s`` of simulated time it publishes the iso-probability curves
  (``/search/iso_curves``, MarkerArray) for RViz.
"""

from __future__ import annotations

import sys
import time
import pathlib

import numpy as np
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from wisar_coordinator.context import MissionContext
from wisar_coordinator.decisions import Coordinator
from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T
from wisar_msgs_py.node_common import TeamNode, run_node, take_messages
from wisar_msgs_py.types import Event

#: Percentiles drawn on /search/iso_curves.
MARKER_PERCENTILES = (0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100)

_CURVE_ARRAYS = ('times_s', 'percentiles', 'bearings_rad', 'radius_m', 'lkp')


def _scenario_key(scenario) -> str:
    """Identity of a scenario's content (not of the file name it was read from)."""
    import dataclasses
    import hashlib
    return hashlib.sha256(repr(dataclasses.replace(scenario, source='')).encode()).hexdigest()


def write_context_cache(ctx, directory, plan=None) -> pathlib.Path:
    """Write the terrain and curves of ``ctx`` where the team's nodes can map them in
    (``context_cache`` parameter): every node of a run then skips building them itself.
    The curves go as plain ``.npy`` (memory-mapped on load), the terrain as its own file
    format; ``key`` ties them to the scenario.  ``plan``: the initial team plan of the
    scenario's method (pickled), so that the coordinator need not compute it again."""
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    for name in _CURVE_ARRAYS:
        np.save(d / f'curves_{name}.npy', np.asarray(getattr(ctx.curves, name)))
    if ctx.terrain is not None:
        ctx.terrain.save(d / 'terrain.npz')
    if plan is not None:
        import pickle
        with open(d / 'plan.pkl', 'wb') as f:
            pickle.dump(plan, f, protocol=pickle.HIGHEST_PROTOCOL)
    (d / 'key').write_text(_scenario_key(ctx.scenario))
    return d


def load_context(settings, logger=None) -> MissionContext:
    """The MissionContext of a node: its scenario, with the terrain and curves (and the
    initial team plan, when the supervisor left it) from the run's ``context_cache`` when it
    holds this scenario's (else built as usual)."""
    from wisar_coordinator.curves import IsoCurves
    from wisar_msgs_py.terrain import Terrain
    sc = settings.load_scenario()
    cache = settings.context_cache
    if cache:
        d = pathlib.Path(cache)
        try:
            if (d / 'key').read_text() != _scenario_key(sc):
                raise ValueError('made for another scenario')
            arrays = {n: np.load(d / f'curves_{n}.npy', mmap_mode='r') for n in _CURVE_ARRAYS}
            curves = IsoCurves(arrays['times_s'], arrays['percentiles'],
                               arrays['bearings_rad'], arrays['radius_m'], arrays['lkp'])
            terrain = Terrain.load(d / 'terrain.npz') if (d / 'terrain.npz').exists() else None
            ctx = MissionContext.from_scenario(sc, curves=curves, terrain=terrain)
            if (d / 'plan.pkl').exists():
                import pickle
                with open(d / 'plan.pkl', 'rb') as f:
                    ctx._cache[('plan', sc.method)] = pickle.load(f)
            return ctx
        except (OSError, ValueError, EOFError, ImportError, AttributeError) as exc:
            if logger is not None:
                logger.warning(f'context_cache {cache}: not used ({exc})')
    return MissionContext.from_scenario(sc)


class CoordinatorNode(TeamNode):
    """See the module docstring.  ``ctx``: an already built MissionContext (tests)."""

    def __init__(self, *, ctx=None, **node_kwargs):
        super().__init__('coordinator', **node_kwargs)
        s = self.settings
        self.ctx = ctx if ctx is not None else load_context(s, self.get_logger())
        ctx = self.ctx
        self.names = [v.name for v in ctx.vehicles]
        self._order = {n: i for i, n in enumerate(self.names)}
        self._known = set(self.names)
        self.k = 0  # the step whose reports are being collected
        self.started = False
        self.reports: dict[int, dict] = {}  # k -> vehicle -> Report
        self._waiting: dict[str, list] = {}  # vehicle -> [record dicts waiting for attachments]
        self._sight = {n: C.Attachments(C.odometry_to_sighting) for n in self.names}
        self.pending_cmds: list = []
        self.pending_events: list = []
        self.lost_names: list[str] = []
        self.events: list = []
        self.ready_peers: set[str] = set()
        self._next_marker_t = ctx.t_start_s
        self.stats = {'steps': 0, 'decide_s': 0.0, 'publish_s': 0.0, 'cpu0': None}

        self.commands_pub = self.pub(String, T.COMMANDS, T.QOS_STEP)
        self.events_pub = self.pub(String, T.EVENTS, T.QOS_EVENTS)
        self.markers_pub = self.pub(MarkerArray, T.ISO_CURVES, T.QOS_MARKERS)
        self.plan_pubs = {n: self.pub(Path, T.vehicle_topic(n, T.PLAN), T.QOS_STEP)
                          for n in self.names}
        self.target_pubs = {n: self.pub(Odometry, T.vehicle_topic(n, T.TARGET), T.QOS_STEP)
                            for n in self.names}
        self.reports_sub = self.sub(String, T.REPORTS, self._on_reports, T.QOS_REPORTS_SUB)
        self.sight_subs = [
            self.sub(Odometry, T.vehicle_topic(n, T.SIGHTINGS),
                     lambda m, n=n: self._on_sighting(n, m), T.QOS_STEP)
            for n in self.names]
        self.watch = self.watchdog(self.names)
        self.world_watch = self.watchdog([T.WORLD_NODE])
        self._step_began: float | None = None  # steady time step self.k was seen under way
        self._world_k = -1  # the step the world's heartbeat says it is at
        self._last_rep: dict[str, tuple] = {}  # vehicle -> (k, next_position), lost ones too
        self._rejoin: set[str] = set()  # lost vehicles answering again
        for n in self.names:
            self.subscribe_heartbeat(n, self._on_heartbeat)
        # the world's readiness too: the initial batch must not go out before the world's
        # subscription has matched it (a volatile reader misses what came before its match)
        self.subscribe_heartbeat(T.WORLD_NODE, self._on_world_heartbeat)
        # and the recorder's and the live map's, when there are: the initial batch must be
        # in the bag too, and on the map
        self._awaited = set(self.names) | {T.WORLD_NODE}
        for watcher in (s.recorder, s.map):
            if watcher:
                self.subscribe_heartbeat(watcher, self._on_recorder_heartbeat)
                self._awaited.add(watcher)
        # The team plan last, every endpoint made: discovery and the peers' ready handshake
        # go on (in the middleware's threads) while it is computed, and the heartbeat says
        # busy meanwhile.
        t0 = time.monotonic()
        self.coord = Coordinator(ctx, method=ctx.method)
        self.plan_s = time.monotonic() - t0
        self._t_created = time.monotonic()
        self.get_logger().info(f'coordinator: method {self.coord.method}, '
                               f'{len(self.names)} vehicles, team plan in {self.plan_s:.2f} s')

    # ------------------------------------------------------------------ start-up, liveness
    def _on_heartbeat(self, name, info):
        self.note_inputs(info)
        if self.watch.beat(name):
            if info['ready']:
                self.ready_peers.add(name)
        elif (name in self.lost_names and info['ready'] and not info['busy']
              and info['state'] not in ('starting', 'done') and info['k'] is not None
              and self._last_rep.get(name, (-2,))[0] >= info['k']):
            # a lost vehicle is back, idle, and its latest report (of the step its
            # heartbeat names) is in: where it is now is known
            self._rejoin.add(name)

    def _on_recorder_heartbeat(self, name, info):
        if info['ready']:  # awaited at the start, not watched: the search does not need it
            self.ready_peers.add(name)

    def _on_world_heartbeat(self, name, info):
        if info['ready']:
            self.ready_peers.add(name)
        if not self.world_watch.beat(name):  # it was silent: it is back
            self.world_watch.revive(name)
            if self.started and not self.coord.done:
                self.state = 'running'
                self.get_logger().info('world: beating again')
        if info['k'] is not None:
            self._world_k = info['k']
            if self.started and self._step_began is None and self._world_k >= self.k:
                self._step_began = time.monotonic()

    def on_stall(self, gap_s: float):
        super().on_stall(gap_s)
        if self._step_began is not None:  # the coordinator was not listening meanwhile
            self._step_began = time.monotonic()

    def _links_ready(self) -> bool:
        n = len(self.names)
        # the world's reader, and the vehicles' (one per process of vehicles sharing theirs)
        if self.commands_pub.get_subscription_count() < self.input_readers(self.names) + 1:
            return False
        if self.reports_sub.get_publisher_count() < n:
            return False
        # both ends of every link: a publisher's match is not yet its reader's
        return all(self.plan_pubs[v].get_subscription_count() >= 1
                   and self.target_pubs[v].get_subscription_count() >= 1
                   for v in self.names) and all(
            sub.get_publisher_count() >= 1 for sub in self.sight_subs) and (
            self.recorder_matched())

    def on_tick(self):
        if not self.started:
            links = self._links_ready()
            self.ready = links
            late = (time.monotonic() - self._t_created > self.settings.startup_timeout_s
                    and not self.working(self._awaited - self.ready_peers))
            if (links and self.ready_peers >= self._awaited) or late:
                self._start()
            return
        self._lose(self.watch.expired())
        if self.world_watch.expired() and not self.coord.done:
            self.state = 'world_silent'
            self.get_logger().warning(
                f'world: heartbeat silent for more than {self.settings.heartbeat_timeout_s:g} s;'
                f' holding at step {self.k} until it beats again')
        if not self.world_watch.alive(T.WORLD_NODE):
            self._step_began = None  # a stalled world is no vehicle's fault
        self._check_stalled()
        self._maybe_decide()

    def _check_stalled(self):
        """Declare lost (reason ``stalled``) the live vehicles that still beat but whose
        report of the step under way is more than ``step_timeout_s`` late."""
        began = self._step_began
        if began is None or self.coord.done:
            return
        if time.monotonic() - began <= self.settings.step_timeout_s:
            return
        got = self.reports.get(self.k, {})
        stuck = [n for n in self.names
                 if self.coord.alive[n] and n not in got and self.watch.alive(n)]
        for n in stuck:
            self.watch.mark_lost(n)
        self._lose(stuck, reason='stalled')

    def _start(self):
        self.started = True
        self.ready = True
        self.state = 'running'
        self.watch.arm()
        self.world_watch.arm()
        self._publish_markers(self.ctx.t_start_s)
        self._publish_batch(-1, self.ctx.t_start_s, self.ctx.time_of(0),
                            self.coord.initial_commands())

    def _lose(self, names, reason='heartbeat'):
        """Declare ``names`` lost together (one re-plan of the rest)."""
        names = [n for n in names if n not in self.lost_names and self.coord.alive.get(n, False)]
        if not names:
            return
        for name in names:
            self.get_logger().warning(
                f'{name} lost: ' + (f'heartbeat silent for more than '
                                    f'{self.settings.heartbeat_timeout_s:g} s'
                                    if reason == 'heartbeat' else
                                    f'beating, but its report of step {self.k} is more than '
                                    f'{self.settings.step_timeout_s:g} s late (stalled)'))
        # The losses are announced at once: re-planning the rest of the team takes seconds.
        t = self.ctx.time_of(self.k)
        early = [Event('agent_lost', t, {'vehicle': n, 'reason': reason}) for n in names]
        for e in early:
            self.events_pub.publish(C.event_to_string(e))
        with self.busy():  # re-plans the rest of the team
            cmds, ev = self.coord.vehicles_lost(names, self.k, t, reason)
        self.lost_names.extend(names)
        self.pending_cmds.extend(cmds)
        for e in ev:
            if e.type == 'agent_lost' and e.fields.get('vehicle') in names:
                self.events.append(e)  # already published (the same event)
            else:
                self._emit([e])

    # ------------------------------------------------------------------ reports
    def _on_sighting(self, name, msg):
        if not self.attach(self._sight[name], msg, 'sighting'):
            return
        if self._waiting.get(name):
            self._take_waiting(name)

    def _on_reports(self, msg: String):
        """A report, and every other that has arrived meanwhile (one executor turn for
        the burst a process of several vehicles sends, instead of one per report)."""
        self._on_report(msg)
        for more, _ in take_messages(self.reports_sub):
            self._on_report(more)

    def _on_report(self, msg: String):
        try:
            d = C.loads(msg.data, 'report')
            name = C.check_vehicle(d.get('vehicle'), self._known, 'report.vehicle')
            C._counts(d, 'report')
            k = d.get('k')
            if isinstance(k, bool) or not isinstance(k, int):
                raise C.MessageError(f'report.k: must be a whole number, got {k!r}')
            nxt = C._xy(d.get('next_position'), 'report.next_position')
        except C.MessageError as exc:
            self.warn_throttled('bad_report', f'dropped a report: {exc}')
            return
        last = self._last_rep.get(name)
        if last is None or k >= last[0]:  # where each vehicle is, lost ones too (rejoin)
            self._last_rep[name] = (k, nxt)
        self._waiting.setdefault(name, []).append(d)
        self._take_waiting(name)

    def _take_waiting(self, name):
        queue = self._waiting[name]
        while queue:
            d = queue[0]
            if d['k'] < self.k:  # late: its step is decided (its attachments may be gone)
                queue.pop(0)
                continue
            n_odom, _ = C._counts(d, 'report')
            odoms = self._sight[name].take(d['stamp_ns'], n_odom)
            if odoms is None:
                return  # its attachments are on their way
            queue.pop(0)
            try:
                r = C.decode_report(d, odoms, self._known)
            except C.MessageError as exc:
                self.warn_throttled('bad_report', f'dropped a report of {name}: {exc}')
                continue
            if r.k < self.k or not self.coord.alive.get(name, False):
                continue  # late, or from a vehicle already declared lost
            self.reports.setdefault(r.k, {})[name] = r
            if r.k == self.k and self._step_began is None:
                self._step_began = time.monotonic()
        self._maybe_decide()

    def _maybe_decide(self):
        while self.started and not self.coord.done:
            got = self.reports.get(self.k, {})
            live = [n for n in self.names if self.coord.alive[n]]
            if any(n not in got for n in live):
                # paced runs: a report of a later step means this one will not complete
                if not any(kk > self.k for kk in self.reports):
                    return
            self._decide(self.k, [got[n] for n in live if n in got])

    def _decide(self, k, reports):
        if self.stats['cpu0'] is None:
            self.stats['cpu0'] = time.process_time()
        if self.state == 'world_silent':  # its reports say the world is back
            self.state = 'running'
        t = self.ctx.time_of(k)
        t0 = time.perf_counter()
        with self.busy():  # a clue re-plans the team
            cmds, ev = self.coord.step(k, t, reports)
            positions = {r.vehicle: r.next_position for r in reports}
            for name in sorted(self._rejoin, key=self._order.__getitem__):
                cmds, ev = self._take_rejoin(name, k, t, cmds, ev, positions)
            self._rejoin.clear()
        t1 = time.perf_counter()
        self._emit(ev)
        cmds = self.pending_cmds + cmds
        self.pending_cmds = []
        self.reports.pop(k, None)
        self._publish_batch(k, t, self.ctx.time_of(k) + self.ctx.dt_s, cmds,
                            done=self.coord.done, positions=positions)
        self._step_began = time.monotonic() if self._world_k > k else None
        if t >= self._next_marker_t:
            self._publish_markers(t)
        self.stats['steps'] += 1
        self.stats['decide_s'] += t1 - t0
        self.stats['publish_s'] += time.perf_counter() - t1
        self.k = k + 1
        self.k_now = k
        now_ns = C.stamp_ns(t)  # sightings of earlier steps can no longer be used
        for att in self._sight.values():
            att.drop_before(now_ns)
        if self.coord.done:
            self.state = 'done'
            f = self.coord.found
            self.get_logger().info(
                f'search over at t = {t:.0f} s: '
                + (f'found by {f["uav"]} and {f["ugv"]} ({f["how"]})' if f else 'not found')
                + f'; {self.stats["steps"]} steps; CPU '
                f'{time.process_time() - self.stats["cpu0"]:.2f} s in the loop (decisions '
                f'{self.stats["decide_s"]:.2f} s, encoding and publishing '
                f'{self.stats["publish_s"]:.2f} s of wall time), {self.stats["cpu0"]:.2f} s '
                f'before it')

    def _take_rejoin(self, name, k, t, cmds, ev, positions):
        """Step ``k``'s decisions with ``name`` back in the team (see the module
        docstring): its re-plan, its position for the world, its name off the lost list."""
        if self.coord.done or name not in self.lost_names:
            return cmds, ev
        pos = self._last_rep[name][1]
        more_cmds, more_ev = self.coord.vehicle_rejoined(name, k, t, position=pos)
        if not more_ev:
            return cmds, ev
        self.lost_names.remove(name)
        self.watch.revive(name)
        positions[name] = pos
        self.get_logger().info(f'{name} rejoined at step {k}')
        return cmds + more_cmds, ev + more_ev

    # ------------------------------------------------------------------ publishing
    def _emit(self, events):
        for e in events:
            self.events.append(e)
            self.events_pub.publish(C.event_to_string(e))

    def _publish_batch(self, k, t, stamp_s, cmds, *, done=False, positions=None):
        enc = C.encode_commands(k, t, stamp_s, cmds, done=done, lost=self.lost_names,
                                positions=positions)
        for n, msgs in enc.paths.items():
            for m in msgs:
                self.plan_pubs[n].publish(m)
        for n, msgs in enc.odoms.items():
            for m in msgs:
                self.target_pubs[n].publish(m)
        self.commands_pub.publish(enc.to_string())

    def _publish_markers(self, t):
        curves = self.ctx.curves_at(self.coord.epoch)
        self.markers_pub.publish(C.curves_to_markers(curves, t, MARKER_PERCENTILES))
        self._next_marker_t = t + self.settings.markers_period_s


def main(args=None):
    return run_node(CoordinatorNode, 'coordinator_node', args)


if __name__ == '__main__':
    sys.exit(main())
