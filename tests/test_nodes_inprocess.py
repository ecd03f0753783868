"""The team's nodes in one process (a private rclpy Context, a SingleThreadedExecutor):
the lockstep pipeline against the headless engine, latched terrain for a latecomer, the
coordinator's heartbeat watchdog, the vehicles' lost-link failsafe, malformed input."""

from __future__ import annotations

import numpy as np
import pytest

import rosproc

pytestmark = pytest.mark.ros

SEED = 32  # example1 with this mission seed: uav_1 finds the true target early


@pytest.fixture(scope='module')
def ctx():
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    return MissionContext.from_scenario(load_scenario('example1'))


def _params(**kw):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in kw.items()]


class Nodes:
    """Team nodes built in the test's context, added to its executor, destroyed after."""

    def __init__(self, context, executor):
        self.context = context
        self.executor = executor
        self.nodes = []

    def add(self, node):
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def world(self, ctx, **kw):
        from wisar_sim.world_node import WorldNode
        return self.add(WorldNode(ctx=ctx, context=self.context, parameter_overrides=_params(**kw)))

    def coordinator(self, ctx, **kw):
        from wisar_coordinator.node import CoordinatorNode
        kw.setdefault('use_sim_time', True)
        return self.add(CoordinatorNode(ctx=ctx, context=self.context,
                                        parameter_overrides=_params(**kw)))

    def vehicle(self, ctx, name, inputs=None, **kw):
        from wisar_agents.uav_node import UavNode
        from wisar_agents.ugv_node import UgvNode
        cls = UavNode if name.startswith('uav') else UgvNode
        kw.setdefault('use_sim_time', True)
        return self.add(cls(ctx=ctx, context=self.context, namespace='/' + name, inputs=inputs,
                            parameter_overrides=_params(vehicle=name, **kw)))

    def plain(self, name):
        import rclpy
        return self.add(rclpy.create_node(name, context=self.context,
                                          start_parameter_services=False))

    def close(self):
        for n in reversed(self.nodes):
            self.executor.remove_node(n)
            n.destroy_node()


@pytest.fixture
def nodes(ros_context, ros_executor):
    n = Nodes(ros_context, ros_executor)
    yield n
    n.close()


def _spin(executor, predicate, timeout_s, what):
    return rosproc.spin_until(executor, predicate, timeout_s, what)


# ------------------------------------------------------------------------------- the pipeline
@pytest.mark.parametrize('shared', [False, True], ids=['own_inputs', 'shared_inputs'])
def test_team_in_one_process_gives_the_engines_events(ctx, nodes, ros_executor, shared):
    """Every node of example1 in lockstep: the coordinator's event log is the headless
    engine's, event for event (same type, time and fields), for the same mission seed; with
    each vehicle subscribed to the team-wide inputs itself, and with the vehicles sharing
    them as a container's do."""
    from wisar_agents.vehicle_node import SharedInputs
    from wisar_sim.engine import run_mission
    ref = run_mission(ctx, rng=np.random.SeedSequence(SEED))
    assert ref.found, 'precondition: the engine finds the target with this seed'
    # one executor serves every node here, so a long callback of one delays the others:
    # liveness is not under test, give it room
    hb = dict(heartbeat_timeout_s=30.0)
    world = nodes.world(ctx, seed=SEED, **hb)
    coord = nodes.coordinator(ctx, **hb)
    inputs = SharedInputs() if shared else None
    vehicles = [nodes.vehicle(ctx, v.name, inputs=inputs, **hb) for v in ctx.vehicles]
    n_subs = len({id(v.subs[0]) for v in vehicles})
    assert n_subs == (1 if shared else len(vehicles))
    _spin(ros_executor, lambda: world.finished.done(), 120, 'the search to end')
    assert [e.to_dict() for e in coord.events] == [e.to_dict() for e in ref.events]
    assert coord.coord.found['uav'] == ref.found_by['uav']
    assert coord.coord.found['ugv'] == ref.found_by['ugv']
    assert coord.coord.found['t'] == ref.found_time_s
    assert world.k == ctx.step_of(ref.found_time_s)


def test_latecomer_receives_the_latched_terrain(ctx, nodes, ros_executor):
    from nav_msgs.msg import OccupancyGrid
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py import topics as T
    nodes.world(ctx)
    late = nodes.plain('late_viewer')  # created after the world published its layers
    got = {}
    for topic in (T.OBSTACLES, T.TREE_COVER, T.ELEVATION):
        late.create_subscription(OccupancyGrid, topic, lambda m, t=topic: got.setdefault(t, m),
                                 T.QOS_LATCHED.profile())
    from sensor_msgs.msg import Image
    late.create_subscription(Image, T.ELEVATION_M, lambda m: got.setdefault(T.ELEVATION_M, m),
                             T.QOS_LATCHED.profile())
    _spin(ros_executor, lambda: len(got) == 4, 30, 'the four terrain layers')
    tr = ctx.terrain
    obst, origin, res = C.grid_to_array(got[T.OBSTACLES])
    np.testing.assert_array_equal(obst, np.where(tr.obstacles, 100, 0))
    trees, _, _ = C.grid_to_array(got[T.TREE_COVER])
    np.testing.assert_array_equal(trees, np.where(tr.trees, 100, 0))
    assert origin == tr.origin_xy and res == pytest.approx(tr.resolution_m)
    assert got[T.ELEVATION].info.origin.position.z == pytest.approx(tr.elevation_m.min())
    metres = C.image_to_elevation(got[T.ELEVATION_M])
    assert np.abs(metres - tr.elevation_m).max() < 0.01


# ------------------------------------------------------------------------------- a hand-driven peer
class FakePeer:
    """Publishes what the world and the coordinator would, and listens to the reports."""

    def __init__(self, node, names):
        from diagnostic_msgs.msg import DiagnosticStatus
        from nav_msgs.msg import Odometry, Path
        from std_msgs.msg import String
        from wisar_msgs_py import topics as T
        self.node = node
        self.T = T
        self.obs = node.create_publisher(String, T.OBSERVATIONS, T.QOS_STEP.profile())
        self.cmds = node.create_publisher(String, T.COMMANDS, T.QOS_STEP.profile())
        self.hb = node.create_publisher(DiagnosticStatus, T.COORDINATOR_HEARTBEAT,
                                        T.QOS_HEARTBEAT.profile())
        self.plans = {n: node.create_publisher(Path, T.vehicle_topic(n, T.PLAN),
                                               T.QOS_STEP.profile()) for n in names}
        self.det = {n: node.create_publisher(Odometry, T.vehicle_topic(n, T.DETECTIONS),
                                             T.QOS_STEP.profile()) for n in names}
        self.tgt = {n: node.create_publisher(Odometry, T.vehicle_topic(n, T.TARGET),
                                             T.QOS_STEP.profile()) for n in names}
        self.reports = []
        self.events = []
        node.create_subscription(String, T.REPORTS, self._on_report, T.QOS_REPORTS_SUB.profile())
        node.create_subscription(Odometry, T.vehicle_topic(names[0], T.SIGHTINGS),
                                 lambda m: None, T.QOS_STEP.profile())
        self.beating = True
        node.create_timer(0.05, self._beat)

    def _on_report(self, msg):
        from wisar_msgs_py import conversions as C
        self.reports.append(C.loads(msg.data))

    def _beat(self):
        from wisar_msgs_py import conversions as C
        if self.beating:
            self.hb.publish(C.heartbeat('coordinator', 'running', ready=True))

    def send_commands(self, k, t, stamp, cmds):
        from wisar_msgs_py import conversions as C
        enc = C.encode_commands(k, t, stamp, cmds)
        for n, msgs in enc.paths.items():
            for m in msgs:
                self.plans[n].publish(m)
        self.cmds.publish(enc.to_string())

    def send_observation(self, name, k, t):
        from wisar_msgs_py import conversions as C
        from wisar_msgs_py.mission import Observation
        self.obs.publish(C.encode_observations(k, t, {name: Observation(name, k, t)}).to_string())


def test_vehicle_that_loses_the_coordinator_holds_then_flies_its_last_plan(ctx, nodes,
                                                                        ros_executor):
    from wisar_msgs_py.mission import Command
    from wisar_msgs_py.types import Trajectory
    hold_s = 5.0
    uav = nodes.vehicle(ctx, 'uav_1', heartbeat_timeout_s=0.3, failsafe_hold_s=hold_s)
    peer = FakePeer(nodes.plain('fake_peers'), ['uav_1'])
    _spin(ros_executor, lambda: uav.ready, 30, 'the UAV to be ready')
    t0, dt = ctx.t_start_s, ctx.dt_s
    plan = Trajectory([t0, t0 + 100.0], [[0.0, 0.0], [10000.0, 0.0]])  # 100 m/s along +x
    peer.send_commands(-1, t0, t0, [Command('uav_1', 0, 'plan', plan=plan)])

    def step(k, with_commands=True):
        t = ctx.time_of(k)
        if with_commands and k >= 1:
            peer.send_commands(k - 1, ctx.time_of(k - 1), t, [])
        peer.send_observation('uav_1', k, t)
        return _spin(ros_executor, lambda: next((r for r in peer.reports if r['k'] == k), None),
                     30, f'the report of step {k}')

    for k in range(4):
        r = step(k)
        assert r['next_position'] == pytest.approx([100.0 * (k + 1), 0.0])
    # the coordinator goes silent: the UAV notices by its heartbeat, on a steady clock
    peer.beating = False
    _spin(ros_executor, lambda: uav.coordinator_lost, 30, 'the UAV to notice the silence')
    assert uav.state == 'failsafe'
    k_lost = 4
    x_hold = 100.0 * k_lost
    hold_steps = int(hold_s / dt)
    for k in range(k_lost, k_lost + hold_steps + 3):
        r = step(k, with_commands=False)
        if k < k_lost + hold_steps:
            assert r['next_position'] == pytest.approx([x_hold, 0.0])  # holding
        else:  # then the rest of the plan, late by the hold
            assert r['next_position'] == pytest.approx(
                [x_hold + 100.0 * (k + 1 - k_lost - hold_steps), 0.0])


def test_vehicle_drops_malformed_input_and_goes_on(ctx, nodes, ros_executor):
    from std_msgs.msg import String
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py.mission import Command
    from wisar_msgs_py.types import Trajectory
    ugv = nodes.vehicle(ctx, 'ugv_1')
    peer = FakePeer(nodes.plain('fake_peers'), ['ugv_1'])
    _spin(ros_executor, lambda: ugv.ready, 30, 'the UGV to be ready')
    t0 = ctx.t_start_s
    plan = Trajectory([t0, t0 + 100.0], [[0.0, 0.0], [0.0, 1000.0]])
    # a NaN plan and a plan in another frame, stamped as the real one and ahead of it: both
    # refused on arrival, so neither takes the real plan's place
    for bad_plan in (Trajectory([t0, t0 + 100.0], [[0.0, 0.0], [float('nan'), 5.0]]), plan):
        msg = C.trajectory_to_path(bad_plan, stamp_s=t0)
        if bad_plan is plan:
            msg.header.frame_id = 'odom'
        peer.plans['ugv_1'].publish(msg)
    peer.send_commands(-1, t0, t0, [Command('ugv_1', 0, 'plan', plan=plan)])
    # garbage: bad JSON, NaN, a vehicle that is not in the team, a wrong record type
    bad = ['{"k": ', '{"type": "observations", "stamp_ns": 1, "k": 0, "t": NaN, "obs": {}}',
           C.dumps({'type': 'observations', 'stamp_ns': 1, 'k': 0, 't': t0,
                    'obs': {'ugv_99': {'n_odom': 0}}}),
           C.dumps({'type': 'report'})]
    for text in bad:
        peer.obs.publish(String(data=text))
        peer.cmds.publish(String(data=text))
    peer.send_observation('ugv_1', 0, t0)
    r = _spin(ros_executor, lambda: next((r for r in peer.reports if r['k'] == 0), None), 30,
              'the report of step 0')
    assert r['next_position'] == pytest.approx([0.0, 10.0])
    assert {'bad_observation', 'bad_commands', 'bad_plan'} <= set(ugv._warned)


# ------------------------------------------------------------------------------- the watchdog
def test_coordinator_declares_a_silent_vehicle_lost_and_replans_the_rest(ctx, nodes,
                                                                         ros_executor):
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_msgs.msg import String
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py import topics as T
    from wisar_msgs_py.mission import Report
    coord = nodes.coordinator(ctx, heartbeat_timeout_s=0.5, startup_timeout_s=1.0)
    peer = nodes.plain('fake_team')
    names = [v.name for v in ctx.vehicles]
    hb = {n: peer.create_publisher(DiagnosticStatus, T.heartbeat_topic(n),
                                   T.QOS_HEARTBEAT.profile()) for n in names}
    rep_pub = peer.create_publisher(String, T.REPORTS, T.QOS_REPORTS_PUB.profile())
    silent = set()
    peer.create_timer(0.05, lambda: [hb[n].publish(C.heartbeat(n, 'ready', ready=True))
                                     for n in names if n not in silent])
    batches, events = [], []
    peer.create_subscription(String, T.COMMANDS,
                             lambda m: batches.append(C.parse_commands(C.loads(m.data))),
                             T.QOS_STEP.profile())
    peer.create_subscription(String, T.EVENTS, lambda m: events.append(C.loads(m.data)),
                             T.QOS_EVENTS.profile())
    _spin(ros_executor, lambda: any(b.k == -1 for b in batches), 60, 'the initial plans')
    init = next(b for b in batches if b.k == -1)
    assert set(init.commands) == set(names)
    assert all(c['kind'] == 'plan' for cs in init.commands.values() for c in cs)

    t0 = ctx.time_of(0)
    silent.add('uav_2')  # it neither beats nor reports any more
    for n in names:
        if n != 'uav_2':
            spec = ctx.spec(n)
            rep_pub.publish(C.encode_report(Report(n, 0, t0, spec.start, spec.start,
                                                   'search')).to_string())
    # the re-plan of the remaining team runs before these commands go out; on a loaded
    # machine with cold caches it can take tens of seconds
    b0 = _spin(ros_executor, lambda: next((b for b in batches if b.k == 0), None), 180,
               'the commands of step 0')
    assert b0.lost == ('uav_2',)
    _spin(ros_executor, lambda: any(e['type'] == 'replan' for e in events), 120,
          'the events of the loss')
    lost = [e for e in events if e['type'] == 'agent_lost']
    assert lost == [{'t': t0, 'type': 'agent_lost', 'vehicle': 'uav_2', 'reason': 'heartbeat'}]
    replan = next(e for e in events if e['type'] == 'replan')
    assert replan['reason'] == 'agent_lost' and 'uav_2' not in replan['vehicles']
    assert set(replan['vehicles']) == set(names) - {'uav_2'}
    # the other UAVs were given new plans covering the whole range between them
    plans = {n: cs for n, cs in b0.commands.items() if any(c['kind'] == 'plan' for c in cs)}
    assert {'uav_1', 'uav_3'} <= set(plans) and 'uav_2' not in plans
    ranges = sorted(tuple(c['range_pct']) for n in ('uav_1', 'uav_3') for c in plans[n])
    assert ranges[0][0] == pytest.approx(0.0) and ranges[-1][1] == pytest.approx(100.0)
    assert ranges[0][1] == pytest.approx(ranges[1][0])
    assert 'uav_2' in coord.lost_names and not coord.coord.alive['uav_2']


# ------------------------------------------------------------------------------- context cache
def test_context_cache_gives_the_nodes_the_same_terrain_and_curves(ctx, tmp_path):
    from wisar_coordinator.node import load_context, write_context_cache
    from wisar_msgs_py.params import NodeSettings
    d = write_context_cache(ctx, tmp_path / 'context')
    st = NodeSettings(role='uav', vehicle='uav_1', scenario='example1', context_cache=str(d))
    got = load_context(st)
    for name in ('times_s', 'percentiles', 'bearings_rad', 'radius_m', 'lkp'):
        np.testing.assert_array_equal(getattr(got.curves, name), getattr(ctx.curves, name))
    for name in ('elevation_m', 'trees', 'obstacles'):
        np.testing.assert_array_equal(getattr(got.terrain, name), getattr(ctx.terrain, name))
    assert got.terrain.origin_xy == ctx.terrain.origin_xy
    np.testing.assert_array_equal(got.times, ctx.times)
    # a cache made for another scenario is not used
    other = NodeSettings(role='uav', vehicle='uav_1', scenario='example2', context_cache=str(d))

    class Log:
        warnings = []

        def warning(self, text):
            self.warnings.append(text)

    log = Log()
    ctx2 = load_context(other, log)
    assert ctx2.scenario.name == 'example2' and 'another scenario' in log.warnings[0]


# ------------------------------------------------------------------------------- start-up
def test_silent_coordinator_before_the_first_step_is_not_a_loss(ctx, nodes, ros_executor):
    """A coordinator that is still building its plan (silent) before the run starts is the
    world's start-up timeout to judge, not a lost link: the vehicle stays out of its
    failsafe and becomes ready; once the run has started the same silence is a loss."""
    import time
    from wisar_msgs_py.mission import Command
    from wisar_msgs_py.types import Trajectory
    timeout_s = 0.3
    uav = nodes.vehicle(ctx, 'uav_1', heartbeat_timeout_s=timeout_s)
    peer = FakePeer(nodes.plain('fake_peers'), ['uav_1'])
    _spin(ros_executor, lambda: uav.watch.seen('coordinator'), 30, 'a coordinator heartbeat')
    peer.beating = False  # the coordinator goes quiet (a long team plan) before any step
    _spin(ros_executor, lambda: uav.ready, 30, 'the UAV to be ready')
    quiet_until = time.monotonic() + 5 * timeout_s
    _spin(ros_executor, lambda: time.monotonic() > quiet_until or uav.coordinator_lost, 30,
          'five timeouts of silence')
    assert not uav.coordinator_lost and uav.state == 'ready'
    # the run starts: batch -1 and the observation of step 0
    t0 = ctx.t_start_s
    plan = Trajectory([t0, t0 + 100.0], [[0.0, 0.0], [10000.0, 0.0]])
    peer.send_commands(-1, t0, t0, [Command('uav_1', 0, 'plan', plan=plan)])
    peer.send_observation('uav_1', 0, t0)
    _spin(ros_executor, lambda: any(r['k'] == 0 for r in peer.reports), 30, 'the report of 0')
    _spin(ros_executor, lambda: uav.coordinator_lost, 30, 'the UAV to notice the silence')
    assert uav.state == 'failsafe'


def test_heartbeat_goes_on_while_a_node_is_being_constructed(ros_context, ros_executor,
                                                             nodes):
    """A node that takes long to construct (context, team plan) beats all along: its
    heartbeat thread does not wait for the executor's first tick."""
    import threading
    import time
    from diagnostic_msgs.msg import DiagnosticStatus
    from wisar_msgs_py import node_common as NC
    from wisar_msgs_py import topics as T
    release = threading.Event()
    began = {}

    class SlowNode(NC.TeamNode):
        def __init__(self, **kw):
            super().__init__('coordinator', **kw)
            began['t'] = time.monotonic()
            release.wait(30)  # construction goes on until the test has seen what it needs

    late_beats = []

    def on_beat(msg):
        t = began.get('t')
        if t is not None and time.monotonic() - t > NC.STALL_S + 0.5:
            late_beats.append(msg)

    watcher = nodes.plain('beat_watcher')
    watcher.create_subscription(DiagnosticStatus, T.COORDINATOR_HEARTBEAT, on_beat,
                                T.QOS_HEARTBEAT.profile())
    made = {}
    th = threading.Thread(target=lambda: made.setdefault('node', SlowNode(context=ros_context)))
    th.start()
    try:
        _spin(ros_executor, lambda: late_beats, 15,
              f'a heartbeat more than {NC.STALL_S + 0.5:g} s into the construction')
    finally:
        release.set()
        th.join(30)
    node = made['node']
    try:
        assert late_beats[-1].message == 'starting'
    finally:
        node.destroy_node()


# ------------------------------------------------------------------------------- the lockstep loop
class _Sink:
    """Stands in for a publisher: hands each message to ``fn``."""

    def __init__(self, fn):
        self.fn = fn

    def publish(self, msg):
        self.fn(msg)

    def get_subscription_count(self):
        return 1


def _stack_depth() -> int:
    import sys
    f, n = sys._getframe(1), 0
    while f is not None:
        f, n = f.f_back, n + 1
    return n


def test_world_loop_stays_flat_when_every_answer_is_in_before_its_step(ctx, nodes):
    """The coordinator's batch of each step arrives while the world is still publishing
    that step (the worst case of a fast team): the world runs all of example1's steps
    with a flat stack, iteratively, without ROS timing in the way."""
    from wisar_msgs_py import conversions as C
    world = nodes.world(ctx, seed=SEED)

    def answer(_observations):
        k = world.k
        t = ctx.time_of(k)
        enc = C.encode_commands(k, t, t + ctx.dt_s, [], done=k >= ctx.n_steps,
                                positions=dict(world.pos_now))
        world._on_commands(enc.to_string())

    world.obs_pub = _Sink(answer)
    depths = []
    begin = world._begin_step

    def begin_step(k):
        depths.append(_stack_depth())
        begin(k)

    world._begin_step = begin_step
    world._start()
    assert world.finished.done()
    assert world.k == ctx.n_steps and len(depths) == ctx.n_steps + 1 > 2000
    assert len(set(depths[1:])) == 1, (min(depths), max(depths))


@pytest.mark.ros
def test_a_vehicle_not_ready_says_which_links_it_waits_for(nodes, ctx, monkeypatch):
    """A vehicle alone (no world, no coordinator, a recorder named but absent) stays not
    ready, and after NOT_READY_SAY_S its log names what discovery has not matched."""
    from wisar_agents import vehicle_node
    v = nodes.vehicle(ctx, 'ugv_2', recorder='recorder')
    said = []
    monkeypatch.setattr(v, 'warn_throttled', lambda key, text: said.append((key, text)))
    v.on_tick()
    assert not v.ready and not said  # not yet: a start-up takes a while
    v._made_at -= vehicle_node.NOT_READY_SAY_S + 1.0
    v.on_tick()
    assert not v.ready
    (key, text), = said
    assert key == 'not_ready' and text.startswith('ugv_2: not ready after ')
    assert '/search/commands: no publisher' in text
    assert '/search/reports: no subscription' in text
    assert '/ugv_2/pose: no subscription of recorder in the graph' in text
