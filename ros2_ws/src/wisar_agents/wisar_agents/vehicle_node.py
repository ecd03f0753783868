"""What the UAV and UGV nodes share: one vehicle behaviour driven over ROS.

A vehicle node runs in its namespace (``/uav_1``, ``/ugv_3``) and wraps one behaviour of the
core (:class:`~wisar_agents.uav.UavBehaviour` or :class:`~wisar_agents.ugv.UgvBehaviour`,
the objects the headless engine steps).  Step ``k`` runs when both of these are in:

* the world's observation of step ``k`` (its part of the ``/world/observations`` record,
  plus its ``detections``);
* the coordinator's commands of step ``k-1`` (the ``/search/commands`` batch plus this
  vehicle's ``plan`` and ``target`` attachments); for step 0, the initial batch.

Then ``behaviour.step(observation, commands)`` gives the report, which goes out on
``/search/reports`` (the targets it mentions first, on ``sightings``), with the vehicle's
``pose`` (PoseStamped) and, when its plan changed, its remaining ``path`` (Path).

Lost link: when the coordinator's heartbeat has been silent for ``heartbeat_timeout_s``
(steady time) once the run has started (the vehicle's first observation; before it, a
silent coordinator is the world's start-up timeout to judge) the vehicle stops waiting for commands and flies a failsafe plan: it holds
where it is for ``failsafe_hold_s`` (simulated seconds), then continues its last plan from
where it left it (:func:`wisar_msgs_py.liveness.hold_then_continue`), handed to the
behaviour as an ordinary ``plan`` command.  It stays autonomous for the rest of the run.

Rejoin: a vehicle the coordinator declared lost (stopped, or stuck in a computation) that
answers again is stepped again by the world from a later step k'; the vehicle picks up
there, with the commands of step k' - 1 (its re-plan).  A silent world is only reported
(``world_silent`` in the heartbeat): the vehicle steps only on the world's observations.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import String

from wisar_coordinator.node import load_context
from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T
from wisar_msgs_py.liveness import hold_then_continue
from wisar_msgs_py.mission import Command, Observation
from wisar_msgs_py.node_common import TeamNode

#: Simulated seconds between two publications of an unchanged remaining plan.
PATH_REFRESH_S = 300.0
#: A vehicle not ready this long after it was made (s) says in its log which link is missing.
NOT_READY_SAY_S = 30.0


class VehicleNode(TeamNode):
    """One vehicle (see the module docstring).  Subclasses set ``role`` and
    ``behaviour_class``; ``ctx``: an already built MissionContext (tests)."""

    role = ''
    behaviour_class = None

    def __init__(self, *, ctx=None, inputs: 'SharedInputs | None' = None, **node_kwargs):
        super().__init__(self.role, **node_kwargs)
        self._made_at = time.monotonic()
        s = self.settings
        self.ctx = ctx if ctx is not None else load_context(s, self.get_logger())
        ctx = self.ctx
        self.name = s.vehicle
        try:
            self.spec = ctx.spec(self.name)
        except KeyError as exc:
            raise ValueError(str(exc.args[0])) from None
        if self.spec.kind != self.role:
            raise ValueError(f'vehicle: {self.name} is a {self.spec.kind}, not a {self.role}')
        self.behaviour = self.behaviour_class(self.spec, ctx, method=ctx.method)
        self._known = {v.name for v in ctx.vehicles}
        self.k = 0  # next step to run
        self.obs: dict[int, C.ObservationBatch] = {}  # k -> batch holding this vehicle
        self.batches: dict[int, C.CommandBatch] = {}  # issuing step -> batch (not yet taken)
        self._det = C.Attachments(C.odometry_to_sighting)
        self._plans = C.Attachments(C.path_to_trajectory)
        self._targets = C.Attachments(C.odometry_to_sighting)
        self.coordinator_lost = False
        self.failsafe_pending = False
        self.last_report = None
        self._path_plan = None
        self._path_t = -1e300
        self.stats = {'steps': 0, 'behaviour_s': 0.0, 'publish_s': 0.0, 'cpu0': None}

        self.report_pub = self.pub(String, T.REPORTS, T.QOS_REPORTS_PUB)
        self.sight_pub = self.pub(Odometry, T.SIGHTINGS, T.QOS_STEP)
        self.pose_pub = self.pub(PoseStamped, T.POSE, T.QOS_POSE)
        self.path_pub = self.pub(Path, T.PATH, T.QOS_PATH)
        self.fixer = None  # geo-referenced scenarios: the vehicle on the earth, beside its pose
        if ctx.scenario.geo is not None:
            self.fixer = C.GeoFixer(ctx.scenario.geo, T.vehicle_frame(self.name),
                                    terrain=ctx.terrain, altitude_m=self.spec.altitude_m,
                                    home_xy=self.spec.start)
            self.fix_pub = self.pub(NavSatFix, T.FIX, T.QOS_FIX)
        # a node alone has inputs of its own; a container's vehicles share theirs
        self.inputs = inputs if inputs is not None else SharedInputs()
        obs_sub, cmd_sub = self.inputs.join(self)
        self.subs = [
            obs_sub,
            self.sub(Odometry, T.DETECTIONS, self._on_detection, T.QOS_STEP),
            cmd_sub,
            self.sub(Path, T.PLAN, self._on_plan, T.QOS_STEP),
            self.sub(Odometry, T.TARGET, self._on_target, T.QOS_STEP),
        ]
        self.watch = self.watchdog([T.COORDINATOR_NODE])
        self.subscribe_heartbeat(T.COORDINATOR_NODE, self._on_coordinator_heartbeat)
        self.world_watch = self.watchdog([T.WORLD_NODE])
        self._state_before_silence = None
        self.subscribe_heartbeat(T.WORLD_NODE, self._on_world_heartbeat)
        self.get_logger().info(f'{self.name}: {self.role} at {self.spec.start}, '
                               f'{self.spec.speed_mps:g} m/s, radius {self.spec.radius_m:g} m')

    # ------------------------------------------------------------------ liveness
    def _on_coordinator_heartbeat(self, name, info):
        self.watch.beat(name)

    def _on_world_heartbeat(self, name, info):
        if not self.world_watch.beat(name):  # it was silent: it is back
            self.world_watch.revive(name)
            if self.state == 'world_silent':
                self.state = self._state_before_silence or 'running'
                self.get_logger().info(f'{self.name}: world beating again')
            self._state_before_silence = None

    def _links_ready(self) -> bool:
        return (all(s.get_publisher_count() >= 1 for s in self.subs)
                and self.report_pub.get_subscription_count() >= 1
                and self.sight_pub.get_subscription_count() >= 1
                and self.recorder_matched())

    def on_tick(self):
        if not self.ready:
            self.ready = self._links_ready()
            if self.ready and self.state == 'starting':
                self.state = 'ready'
            elif (not self.ready
                  and (waited := time.monotonic() - self._made_at) > NOT_READY_SAY_S):
                # a link that discovery never completes: say which, for the log
                missing = self.links_missing(self.subs, (self.report_pub, self.sight_pub))
                self.warn_throttled('not_ready', f'{self.name}: not ready after {waited:.0f} '
                                    f's: ' + '; '.join(missing))
        if self.world_watch.expired() and self.state != 'done':
            # Nothing to do but say so: a vehicle steps only on the world's observations.
            self._state_before_silence = self.state
            self.state = 'world_silent'
            self.get_logger().warning(f'{self.name}: world silent (heartbeat); holding until '
                                      f'it beats again')
        if not self.coordinator_lost and self.watch.expired():
            self.coordinator_lost = True
            self.failsafe_pending = True
            self.state = 'failsafe'
            self.get_logger().warning(
                f'{self.name}: coordinator lost (heartbeat silent); holding '
                f'{self.settings.failsafe_hold_s:g} s, then continuing the last plan')
            self._try_step()

    # ------------------------------------------------------------------ inputs
    def take_observations(self, b: C.ObservationBatch):
        """A decoded ``/world/observations`` record (read only: a container's vehicles
        share it)."""
        if b.k < self.k or self.name not in b.obs:
            return
        # The run has started: from now on a silent coordinator (or world) is a lost one
        # (before the first step its silence is the world's start-up timeout to judge).
        self.watch.arm()
        self.world_watch.arm()
        self.obs[b.k] = b
        self._try_step()

    def _on_detection(self, msg):
        if self.attach(self._det, msg, 'detection'):
            self._try_step()

    def take_commands(self, b: C.CommandBatch):
        """A decoded ``/search/commands`` batch (read only: a container's vehicles share
        it)."""
        if self.coordinator_lost or b.k < self.k - 1:
            return
        self.batches[b.k] = b
        self._try_step()
        if b.done:
            self.state = 'done'  # the search is over: the world's silence is no news
            self._log_stats()

    def _log_stats(self):
        st = self.stats
        loop_cpu = time.process_time() - st['cpu0'] if st['cpu0'] is not None else 0.0
        self.get_logger().info(
            f'{self.name}: {st["steps"]} steps; CPU {loop_cpu:.2f} s in the loop '
            f'(behaviour {st["behaviour_s"]:.2f} s, encoding and publishing '
            f'{st["publish_s"]:.2f} s, the rest executor and decoding), '
            f'{st["cpu0"] or 0.0:.2f} s before it')

    def _on_plan(self, msg):
        if self.attach(self._plans, msg, 'plan'):
            self._try_step()

    def _on_target(self, msg):
        if self.attach(self._targets, msg, 'target'):
            self._try_step()

    # ------------------------------------------------------------------ the step
    def _observation_ready(self, k) -> bool:
        b = self.obs.get(k)
        return b is not None and self._det.count(b.stamp_ns) >= b.n_odom(self.name)

    def _observation(self, k):
        """Take the observation of step ``k`` (ready); a malformed one is replaced by an
        empty observation (with a warning)."""
        b = self.obs.pop(k)
        odoms = self._det.take(b.stamp_ns, b.n_odom(self.name))
        try:
            return C.decode_observation_for(b, self.name, odoms, self._known)
        except C.MessageError as exc:
            self.warn_throttled('bad_observation', f'dropped an observation: {exc}')
            return Observation(self.name, k, self.ctx.time_of(k))

    def _commands_ready(self, k) -> bool:
        b = self.batches.get(k)
        if b is None:
            return False
        n_odom, n_path = b.attach.get(self.name, (0, 0))
        return (self._targets.count(b.stamp_ns) >= n_odom
                and self._plans.count(b.stamp_ns) >= n_path)

    def _commands(self, k):
        """Take the commands issued to this vehicle at step ``k`` (ready; a list, possibly
        empty)."""
        b = self.batches.pop(k)
        n_odom, n_path = b.attach.get(self.name, (0, 0))
        odoms = self._targets.take(b.stamp_ns, n_odom)
        paths = self._plans.take(b.stamp_ns, n_path)
        try:
            return C.decode_commands_for(b, self.name, odoms, paths, self._known)
        except C.MessageError as exc:
            self.warn_throttled('bad_commands', f'dropped commands: {exc}')
            return []

    def _try_step(self):
        """Run every step whose inputs are complete (in lockstep: at most one)."""
        while not self.finished.done():
            k = self.k
            if k not in self.obs:
                later = [kk for kk in self.obs if kk > k]
                if not later:
                    return
                # The world left this vehicle out of steps k .. k' - 1 (it was declared lost
                # and has rejoined): pick up at k', with the commands of k' - 1.
                self.k = k = min(later)
                for kk in [kk for kk in self.batches if kk < k - 1]:
                    del self.batches[kk]
                self.get_logger().info(f'{self.name}: back in the team from step {k}')
            if k > self.ctx.n_steps or not self._observation_ready(k):
                return
            if self.coordinator_lost:
                cmds = []
            elif self._commands_ready(k - 1):
                cmds = self._commands(k - 1)
            elif k - 1 not in self.batches and any(kk > k for kk in self.obs):
                cmds = []  # paced run: the world went on without these commands
            else:
                return
            obs = self._observation(k)
            if self.failsafe_pending:
                cmds = self._failsafe_commands(k)
                self.failsafe_pending = False
            self._run(obs, cmds)

    def _failsafe_commands(self, k):
        b = self.behaviour
        if b.mode == 'idle':
            return []
        t = self.ctx.time_of(k)
        xy = self.last_report.next_position if self.last_report is not None else b.position
        plan = hold_then_continue(b.plan, t, xy, self.settings.failsafe_hold_s,
                                  float(self.spec.speed_mps))
        return [Command(self.name, k - 1, 'plan', plan=plan, epoch=int(b.epoch))]

    def _run(self, obs, cmds):
        if self.stats['cpu0'] is None:
            self.stats['cpu0'] = time.process_time()
        t0 = time.perf_counter()
        with self.busy():  # a resume re-plans the vehicle's share
            rep = self.behaviour.step(obs, cmds)
        t1 = time.perf_counter()
        self.last_report = rep
        enc = C.encode_report(rep)
        for m in enc.odoms.get(self.name, ()):
            self.sight_pub.publish(m)
        self.report_pub.publish(enc.to_string())
        hd = C.heading(rep.position, rep.next_position)
        self.pose_pub.publish(C.pose_stamped(rep.position, rep.t, heading_rad=hd))
        if self.fixer is not None:
            self.fix_pub.publish(self.fixer.fix(rep.position, rep.t))
        plan = self.behaviour.plan
        if plan is not None and (plan is not self._path_plan
                                 or rep.t - self._path_t >= PATH_REFRESH_S):
            self.path_pub.publish(C.trajectory_to_path(plan.after(rep.t), stamp_s=rep.t))
            self._path_plan = plan
            self._path_t = rep.t
        self.stats['steps'] += 1
        self.stats['behaviour_s'] += t1 - t0
        self.stats['publish_s'] += time.perf_counter() - t1
        self.k = obs.k + 1
        self.k_now = obs.k
        self.ready = True
        if self.state != 'failsafe':
            self.state = 'done' if self.behaviour.mode == 'idle' else 'running'
        self._state_before_silence = None  # it stepped: the world is back
        for kk in [kk for kk in self.batches if kk < self.k - 1]:
            del self.batches[kk]
        now_ns = C.stamp_ns(rep.t)  # attachments of earlier steps can no longer be used
        for att in (self._det, self._plans, self._targets):
            att.drop_before(now_ns)



class SharedInputs:
    """The team-wide inputs of the vehicle nodes of one process: one subscription to
    ``/world/observations`` and one to ``/search/commands`` (made on the first node that
    joins), however many vehicle nodes the process holds (a container), each record decoded
    once and handed to every node in the order they joined (:meth:`VehicleNode.take_observations`,
    :meth:`VehicleNode.take_commands`).  A step's reports then leave the process together.
    What each node does with a record is what its own subscription would do: the nodes
    stay nodes of their own (namespace, topics, heartbeat, watchdogs)."""

    def __init__(self):
        self.nodes: list[VehicleNode] = []
        self.subs = None
        self._known = None

    def join(self, node: VehicleNode):
        """Add ``node``; returns the two shared subscriptions (observations, commands)."""
        if self.subs is None:
            self._known = node._known
            self.subs = (node.sub(String, T.OBSERVATIONS, self._on_observation, T.QOS_STEP),
                         node.sub(String, T.COMMANDS, self._on_commands, T.QOS_STEP))
        elif node._known != self._known:
            raise ValueError(f'vehicle: {node.name} is not of the same team as '
                             f'{self.nodes[0].name}')
        self.nodes.append(node)
        node.hb_inputs = self.nodes[0].name
        return self.subs

    def _hand_out(self, msg, parse, what: str, key: str, dropped: str, take: str) -> None:
        """Decode ``msg`` (a ``what`` record) once with ``parse``, then ``node.<take>(it)``
        for every node; a malformed one is dropped with each node's throttled warning."""
        try:
            record = parse(C.loads(msg.data, what), self._known)
        except C.MessageError as exc:
            for node in self.nodes:
                node.warn_throttled(key, f'{dropped}: {exc}')
            return
        for node in self.nodes:
            getattr(node, take)(record)

    def _on_observation(self, msg):
        self._hand_out(msg, C.parse_observations, 'observations', 'bad_observation',
                       'dropped observations', 'take_observations')

    def _on_commands(self, msg):
        self._hand_out(msg, C.parse_commands, 'commands', 'bad_commands',
                       'dropped a command batch', 'take_commands')
