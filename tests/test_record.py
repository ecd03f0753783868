"""Recording and watching a ROS run, with real processes and a real browser.

One run of ``run_team.sh --record BAG --web PORT`` (example1, mission seed 32: uav_1 finds the
target at 8160 s) is watched by headless Chromium (Playwright, Debian's ``/usr/bin/chromium``)
while an observer node in the test process notes when ``found`` is published; the bag it
leaves is then read back with ``rosbags``, a reader independent of the writer, and checked
against what the nodes say they published, against the headless engine (the same mission),
and against the run's summary.  ``replay.sh --bag`` and ``watch.sh --bag`` are run on it, and
a paced run interrupted with Ctrl-C (SIGINT) must leave a readable bag too.
"""

from __future__ import annotations

import glob
import json
import os
import re
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import rosproc
from test_bag import closure

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RUN_TEAM = str(rosproc.REPO_ROOT / 'scripts' / 'run_team.sh')
REPLAY = str(rosproc.REPO_ROOT / 'scripts' / 'replay.sh')
WATCH = str(rosproc.REPO_ROOT / 'scripts' / 'watch.sh')
SEED = 32
START_S = 120  # 16 processes up on a loaded 2-core machine
CHROMIUM = os.environ.get('WISAR_CHROMIUM', '/usr/bin/chromium')
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
                 '--disable-component-update', '--no-first-run', '--disable-sync']
#: The page must show the find within this much wall time of its publication.
FOUND_WITHIN_S = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def browser():
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f'no Chromium at {CHROMIUM}: scripts/setup.sh installs Debian\'s chromium '
                    f'when run as root (apt-get install chromium), or set WISAR_CHROMIUM')
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Page:
    """A page of the map, with every request and error it made noted."""

    def __init__(self, browser, url):
        self.page = browser.new_page(viewport={'width': 1400, 'height': 860})
        self.origin = url.rstrip('/')
        self.requests, self.errors = [], []
        self.page.on('request', lambda r: self.requests.append(r.url))
        self.page.on('pageerror', lambda e: self.errors.append(str(e)))
        self.page.on('console', lambda m: m.type == 'error' and self.errors.append(m.text))

    def open(self, url, timeout_s):
        def up():
            try:
                self.page.goto(url, timeout=5000)
                return True
            except Exception:  # noqa: BLE001 - the server is not up yet
                return False
        rosproc.wait_for(up, timeout_s, f'the map at {url}', interval_s=0.5)

    def attrs(self, selector, name):
        return [e.get_attribute(name) for e in self.page.query_selector_all(selector)]

    def foreign_requests(self):
        return [u for u in self.requests if not u.startswith(self.origin + '/')
                and not u.startswith(self.origin.replace('http', 'ws') + '/')]


class EventWatch:
    """An observer node in the test process, in a thread: when each event was received, and
    how many /clock messages."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from wisar_msgs_py import topics as T
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
        self.node = rclpy.create_node('record_test_observer', context=self.context,
                                      start_parameter_services=False)
        self.received: dict[str, float] = {}
        self.clocks = 0
        self.node.create_subscription(String, T.EVENTS, self._on_event, T.QOS_EVENTS.profile())
        self.node.create_subscription(Clock, T.CLOCK, self._on_clock, T.QOS_CLOCK_SUB.profile())
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False
        self.thread.start()

    def _on_event(self, msg):
        self.received.setdefault(json.loads(msg.data)['type'], time.time())

    def _on_clock(self, msg):
        self.clocks += 1

    def _spin(self):
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        import rclpy
        self._stop = True
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def run(module_procs, browser, tmp_path_factory):
    """The recorded, watched run: what the page showed, the bag, the logs, the summary."""
    base = tmp_path_factory.mktemp('record')
    bag, logs, summary = base / 'bag', base / 'logs', base / 'summary.json'
    port = free_port()
    watch = EventWatch()
    try:
        team = module_procs.spawn([RUN_TEAM, '--seed', str(SEED), '--record', str(bag),
                                   '--web', str(port), '--log-dir', str(logs),
                                   '--summary', str(summary)], name='run_team')
        page = Page(browser, f'http://127.0.0.1:{port}/')
        page.open(page.origin + '/', START_S)
        pg = page.page
        pg.wait_for_selector('#vehicles li:nth-child(13)', timeout=START_S * 1000)
        pg.wait_for_selector('#map[data-curves="10"]', timeout=START_S * 1000)
        shown = {'vehicles': page.attrs('[data-vehicle]', 'data-vehicle'),
                 'curves': int(pg.get_attribute('#map', 'data-curves'))}
        # the terrain image comes while the team runs (the world's latched grids)
        from playwright.sync_api import TimeoutError as PageTimeout
        try:
            pg.wait_for_selector('#map[data-terrain="shown"]', timeout=60000)
        except PageTimeout:
            pass
        shown['terrain_while_running'] = pg.get_attribute('#map', 'data-terrain')
        pg.wait_for_selector('[data-event="found"]', timeout=START_S * 1000)
        shown['found_shown_at'] = time.time()
        shown['sim_time'] = pg.inner_text('#sim-time')
        shown['modes'] = dict(zip(page.attrs('[data-vehicle]', 'data-vehicle'),
                                  page.attrs('[data-vehicle]', 'data-mode')))
        shown['poses'] = dict(zip(page.attrs('[data-vehicle]', 'data-vehicle'), zip(*(
            [float(a) for a in page.attrs('[data-vehicle]', f'data-{k}')] for k in 'xyt'))))
        shown['terrain'] = pg.get_attribute('#map', 'data-terrain')
        pg.screenshot(path=str(base / 'live.png'))
        assert team.wait_exit(START_S) == 0, team.describe()
        rosproc.wait_for(lambda: 'found' in watch.received, 10, 'the observer\'s found event')
        shown['found_received_at'] = watch.received['found']
        # the team has stopped: the map was told, and has every event (the page keeps them)
        pg.wait_for_selector('#status[data-status="ended"]', timeout=30000)
        shown['status'] = pg.inner_text('#status')
        shown['events'] = page.attrs('[data-event]', 'data-event')
        shown['foreign'] = page.foreign_requests()
        shown['errors'] = list(page.errors)
        pg.close()
    finally:
        watch.close()
    return {'bag': bag, 'logs': logs, 'summary': json.loads(summary.read_text()),
            'shown': shown, 'dir': base}


def published_counts(logs: Path) -> dict:
    """What every node says it published (the ``published: {...}`` line of its log)."""
    out: dict[str, int] = {}
    for f in glob.glob(str(logs / '*.log')):
        for line in Path(f).read_text(errors='replace').splitlines():
            m = re.search(r'\] published: (\{.*\})$', line)
            if m:
                for topic, n in json.loads(m.group(1)).items():
                    out[topic] = out.get(topic, 0) + n
    return out


def read_bag(bag: Path):
    """Through rosbags: ``(reader facts, {topic: type}, {topic: [(log_time, message)]},
    {type: definition})``; the facts are the message count, ROS distribution, offered QoS
    profiles by topic and the metadata.yaml mapping."""
    import yaml
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    msgs: dict = {}
    with Reader(bag) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for c, t, raw in r.messages():
            msgs.setdefault(c.topic, []).append((t, store.deserialize_cdr(raw, c.msgtype)))
        facts = {'message_count': r.message_count, 'ros_distro': r.ros_distro,
                 'qos': {c.topic: c.ext.offered_qos_profiles for c in r.connections},
                 'metadata': yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())[
                     'rosbag2_bagfile_information']}
        defs = {c.msgtype: c.msgdef for c in r.connections}
    return facts, types, msgs, defs


@pytest.fixture(scope='module')
def bag_contents(run):
    return read_bag(run['bag'])


@pytest.fixture(scope='module')
def engine_run():
    """The headless engine's run of the same mission: its context and recorded history."""
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim.engine import run_mission
    ctx = MissionContext.from_scenario(load_scenario('example1'))
    return ctx, run_mission(ctx, rng=np.random.SeedSequence(SEED), record=True).history


# ------------------------------------------------------------------------------- the live map
def test_live_map_shows_the_team_the_curves_and_the_find(run):
    s = run['shown']
    names = [f'uav_{i}' for i in range(1, 4)] + [f'ugv_{i}' for i in range(1, 11)]
    assert s['vehicles'] == names
    assert s['curves'] == 10  # 10 ... 100 %, the 0 % one being the LKP
    assert s['terrain_while_running'] == 'shown', (run['logs'] / 'web.log').read_text()
    assert s['terrain'] == 'shown'
    assert s['events'] == [e['type'] for e in run['summary']['events']]
    assert s['sim_time'] == '8160 s'
    assert s['modes']['uav_1'] == 'track' and s['modes']['ugv_8'] == 'intercept'
    # the find on the page within 10 s of wall time of its publication
    assert s['found_shown_at'] - s['found_received_at'] < FOUND_WITHIN_S
    assert s['status'].startswith('ended')  # the map says the team stopped
    assert not s['foreign'], f'requests outside the map server: {s["foreign"]}'
    assert not s['errors'], s['errors']


def test_live_map_draws_each_vehicle_at_its_pose(run, engine_run):
    """The page draws every vehicle where the engine's run of the same mission has it at the
    pose's stamp (the live map takes the poses from the reports, docs/recording.md)."""
    _, ref = engine_run
    shown = run['shown']['poses']
    assert sorted(shown) == sorted(ref['names'])
    for i, name in enumerate(ref['names']):
        x, y, t = shown[name]
        k = int(np.flatnonzero(np.isclose(ref['t'], t, atol=1e-6))[0])
        np.testing.assert_allclose((x, y), ref['vehicles'][i][k], atol=0.006, err_msg=name)
        assert 8160.0 - 120.0 <= t <= 8160.0, (name, t)  # of the moment shown


@pytest.mark.parametrize('fps', [1, 3])
def test_live_records_redraw_the_map_at_most_fps_times_a_second(browser, fps):
    """New records are drawn at most ``?fps=`` times a second (default 1), the last of them
    too: counted as the changes of the sim clock on the page while a clock ticks 20 times a
    second (the server pushes 5 times a second)."""
    from rosgraph_msgs.msg import Clock
    from wisar_msgs_py import topics as T
    from wisar_sim.web.state import MapState

    state = MapState(['uav_1'], title='fps')

    def tick(t):
        m = Clock()
        m.clock.sec = int(t)
        state.ingest(T.CLOCK, m)
    tick(8000)
    from wisar_sim.web.server import MapServer
    server = MapServer(state, mode='live', port=free_port())
    loop, thread = server.serve_in_thread()
    pg = browser.new_page(viewport={'width': 1400, 'height': 860}, bypass_csp=True)
    try:
        url = server.url
        pg.goto(f'{url}?fps={fps}' if fps != 1 else url)  # 1: the default
        pg.wait_for_selector('#sim-time:text("8000 s")')
        pg.evaluate("""() => { window.__changes = 0;
            new MutationObserver(() => { window.__changes++; }).observe(
                document.getElementById('sim-time'), {childList: true, characterData: true,
                                                      subtree: true}); }""")
        t0 = time.monotonic()
        for k in range(1, 121):  # 6 s
            tick(8000 + k)
            time.sleep(max(0.0, t0 + 0.05 * k - time.monotonic()))
        elapsed = time.monotonic() - t0
        pg.wait_for_selector('#sim-time:text("8120 s")')  # the last records are drawn
        changes = pg.evaluate('() => window.__changes')
        print(f'fps {fps}: {changes} redraws in {elapsed:.1f} s')
        assert pg.evaluate('() => LIVE_FPS') == fps
        assert 1 <= changes <= fps * (elapsed + 1.0) + 1, (changes, elapsed)
    finally:
        pg.close()
        server.stop_thread(loop, thread, 'test over', timeout_s=10.0)


def test_the_team_starts_once_the_recorder_has_subscribed(run):
    s = run['summary']
    started, said = s['started_s'], s['recorder_subscribed_s']
    assert said is not None and started['recorder'] < said
    team = {n: t for n, t in started.items() if n not in ('recorder', 'web')}
    assert len(team) == 15  # world, coordinator, 13 vehicles (the map is started first too)
    assert min(team.values()) >= said, (said, team)
    # each process got the run's profiles for the latched writers
    from wisar_msgs_py.fastdds import latched_topics
    from wisar_msgs_py import topics as T
    import xml.etree.ElementTree as ET
    doc = ET.parse(run['logs'] / 'fastdds_profiles.xml')
    names = [p.get('profile_name') for p in doc.getroot().iter(
        '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}publisher')]
    vehicles = [f'uav_{i}' for i in range(1, 4)] + [f'ugv_{i}' for i in range(1, 11)]
    assert names == latched_topics(T.team_topics(vehicles))


# ------------------------------------------------------------------------------- the bag
def test_bag_lists_every_team_topic_with_its_type(run, bag_contents):
    from wisar_msgs_py import topics as T
    meta, types, msgs, defs = bag_contents
    names = [f'uav_{i}' for i in range(1, 4)] + [f'ugv_{i}' for i in range(1, 11)]
    want = {s.name: s.type for s in T.team_topics(names)}
    assert types == want
    # and every topic any node of the run published on is there (the recorder's own
    # heartbeat aside)
    assert set(published_counts(run['logs'])) - set(types) == {T.RECORDER_HEARTBEAT}
    info = meta['metadata']
    assert info['storage_identifier'] == 'mcap' and info['version'] == 9
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert (run['bag'] / 'bag_0.mcap').is_file()
    assert meta['ros_distro'] == 'jazzy'
    assert meta['message_count'] == sum(len(v) for v in msgs.values())
    # the QoS the publishers offered, from the graph, as rosbags reads them
    qos = meta['qos']
    assert [q.durability.name for q in qos[T.EVENTS]] == ['TRANSIENT_LOCAL']
    assert [q.reliability.name for q in qos[T.REPORTS]] == ['RELIABLE'] * 13
    assert [q.durability.name for q in qos['/uav_1/pose']] == ['VOLATILE']


def test_bag_holds_every_message_the_nodes_published(run, bag_contents):
    _, _, msgs, _ = bag_contents
    published = published_counts(run['logs'])
    recorded = {t: len(v) for t, v in msgs.items()}
    steps = 161  # 8000 ... 8160 s
    assert published['/clock'] == steps and published['/uav_1/pose'] == steps
    missing = {t: (recorded.get(t, 0), n) for t, n in published.items()
               if 'heartbeat' not in t and recorded.get(t, 0) != n}
    assert not missing, f'recorded != published: {missing}'
    # heartbeats go out from start-up to shutdown, before and after the recorder listens
    for t, n in published.items():
        if t.endswith('/heartbeat') and t != '/recorder/heartbeat':
            assert 0 < recorded[t] <= n, t


def test_poses_decode_to_the_published_values_at_simulated_log_times(run, bag_contents,
                                                                    engine_run):
    _, _, msgs, _ = bag_contents
    ctx, ref = engine_run
    for i, name in enumerate(ref['names']):
        got = msgs[f'/{name}/pose']
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got])
        xy = np.array([(m.pose.position.x, m.pose.position.y) for _, m in got])
        np.testing.assert_array_equal(stamps, ref['t'])
        np.testing.assert_allclose(xy, ref['vehicles'][i], atol=1e-6)
        assert {m.header.frame_id for _, m in got} == {'map'}
        log = np.array([t for t, _ in got]) * 1e-9
        # logged at the latest /clock published before the pose was (however late either
        # reached the recorder): its step's, or in lockstep at most the next one's (the
        # world's next /clock waits for the step's reports, and a vehicle publishes its pose
        # of step k before it takes the observations of step k + 1)
        assert np.all(log >= stamps - 1e-6) and np.all(log <= stamps + ctx.dt_s + 1e-6)
        assert np.mean(log >= stamps) > 0.5  # mostly after it
    clock = msgs['/clock']
    for t, m in clock:  # /clock is logged at its own time
        assert t == m.clock.sec * 10**9 + m.clock.nanosec


def test_bag_events_equal_the_run_summary(run, bag_contents):
    _, _, msgs, _ = bag_contents
    events = [json.loads(m.data) for _, m in msgs['/search/events']]
    assert events == run['summary']['events']
    assert events[-1]['type'] in ('found', 'search_end')


def test_schemas_are_complete_message_definitions(bag_contents):
    """Each schema parses (rosbags' .msg parser) into the definitions of the ROS 2 Jazzy
    type store, and mcap_ros2 decodes every message from the schemas alone."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    store = get_typestore(Stores.ROS2_JAZZY)
    _, types, _, defs = bag_contents
    for msgtype in set(types.values()):
        md = defs[msgtype]
        text = md.data if hasattr(md, 'data') else md
        parsed = get_types_from_msg(text, msgtype)
        assert set(parsed) == closure(store, msgtype), msgtype
        for name, fields in parsed.items():
            assert store.fielddefs[name] == fields, name


def test_schema_decoding_matches_the_installed_types(run):
    from wisar_sim.bag import Bag
    bag = Bag.open(run['bag'])
    topics = ['/uav_1/pose', '/uav_1/path', '/search/iso_curves', '/world/targets', '/clock']
    a = list(bag.messages(topics))
    b = list(bag.messages(topics, from_schema=True))
    assert [(t, lt) for t, lt, _ in a] == [(t, lt) for t, lt, _ in b]
    for (topic, _, x), (_, _, y) in zip(a, b):
        if topic == '/uav_1/pose':
            assert (x.pose.position.x, x.header.stamp.sec) == (y.pose.position.x,
                                                                y.header.stamp.sec)
        elif topic == '/search/iso_curves':
            assert [p.x for p in x.markers[3].points] == [p.x for p in y.markers[3].points]
        elif topic == '/uav_1/path':
            assert [p.pose.position.y for p in x.poses] == [p.pose.position.y for p in y.poses]


# ------------------------------------------------------------------------------- afterwards
def test_replay_draws_the_recorded_run(run, module_procs):
    out = run['dir'] / 'replay'
    child = module_procs.run([REPLAY, '--bag', str(run['bag']), '--out', str(out),
                              '--gif-frames', '12'], timeout_s=600)
    assert child.returncode == 0, child.describe()
    s = json.loads((out / 'summary.json').read_text())
    assert s['found'] and s['found_time_s'] == 8160.0 and s['story'] == 'direct'
    assert s['found_by'] == {'uav': 'uav_1', 'ugv': 'ugv_8'} and s['seed'] == SEED
    assert sorted(p.name for p in out.glob('snapshot_*.png')) == [
        'snapshot_1_8000s.png', 'snapshot_2_8083s.png', 'snapshot_3_8160s.png']
    assert (out / 'mission.gif').stat().st_size > 10_000
    events = [json.loads(line) for line in (out / 'events.jsonl').read_text().splitlines()]
    assert events == run['summary']['events']


def test_recording_opens_on_the_map_with_a_timeline(run, module_procs, browser):
    port = free_port()
    server = module_procs.spawn([WATCH, '--bag', str(run['bag']), '--port', str(port)],
                                name='watch_bag')
    page = Page(browser, f'http://127.0.0.1:{port}/')
    try:
        page.open(page.origin + '/?t=8100', START_S)
        pg = page.page
        pg.wait_for_selector('#status[data-status="recording"]')
        pg.wait_for_selector('#vehicles li:nth-child(13)')
        pg.wait_for_selector('#sim-time:not(:empty)')
        assert pg.inner_text('#sim-time') == '8100 s'
        assert page.attrs('[data-event]', 'data-event') == ['detection', 'dispatch']
        modes = dict(zip(page.attrs('[data-vehicle]', 'data-vehicle'),
                         page.attrs('[data-vehicle]', 'data-mode')))
        assert modes['uav_1'] == 'track' and modes['ugv_8'] == 'intercept'
        tl = pg.locator('#timeline')
        assert (tl.get_attribute('min'), tl.get_attribute('max')) == ('8000', '8160')
        tl.press('End')  # scrub to the end: the find
        pg.wait_for_selector('[data-event="found"]')
        assert pg.inner_text('#sim-time') == '8160 s'
        tl.press('Home')  # and back to the start: no event yet
        pg.wait_for_selector('#sim-time:text("8000 s")')
        assert page.attrs('[data-event]', 'data-event') == []
        assert set(page.attrs('[data-vehicle]', 'data-mode')) == {'search'}
        assert not page.foreign_requests() and not page.errors, page.errors
    finally:
        page.page.close()
        server.signal_group(signal.SIGINT)
        assert server.wait_exit(10) == 0, server.describe()


def map_records(url) -> list[dict]:
    """What a map server has drawn so far (its ``/api/records``; [] while it is not up)."""
    import urllib.request
    try:
        with urllib.request.urlopen(url + 'api/records', timeout=5) as r:
            return json.loads(r.read())['records']
    except OSError:
        return []


def test_interrupted_run_leaves_a_readable_bag(procs, tmp_path):
    """Also: ``watch.sh --port`` joins the running team as a node of its own (the path
    that the recorder's feed replaces in ``--record --web``) and draws every vehicle, its
    latched plan and the curves."""
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    watch = EventWatch()
    port = free_port()
    try:
        team = procs.spawn([RUN_TEAM, '--seed', '1', '--realtime-factor', '20', '--record',
                            str(bag), '--log-dir', str(logs)], name='run_team')
        rosproc.wait_for(lambda: watch.clocks >= 1, START_S, 'the first step of the search')
        server = procs.spawn([WATCH, '--port', str(port)], name='watch')
        url = f'http://127.0.0.1:{port}/'
        drawn = {}

        def every_vehicle_drawn():
            recs = map_records(url)
            for kind in ('pose', 'path'):
                drawn[kind] = {r['v'] for r in recs if r['k'] == kind}
            drawn['clock'] = any(r['k'] == 'clock' for r in recs)
            drawn['curves'] = any(r['k'] == 'curves' for r in recs)
            return (len(drawn['pose']) == len(drawn['path']) == 13 and drawn['clock']
                    and drawn['curves'])
        rosproc.wait_for(every_vehicle_drawn, 60,
                         'the joining map to draw 13 vehicles, their plans and the curves')
        team_names = {f'uav_{i}' for i in range(1, 4)} | {f'ugv_{i}' for i in range(1, 11)}
        assert drawn['pose'] == drawn['path'] == team_names
        # some 50 steps of a paced search (20x real time), then Ctrl-C
        rosproc.wait_for(lambda: watch.clocks >= 50, 60, '50 steps of the search')
        team.signal_group(signal.SIGINT)
        assert team.wait_exit(30) == 130, team.describe()
        server.signal_group(signal.SIGINT)
        assert server.wait_exit(10) == 0, server.describe()
    finally:
        watch.close()
    facts, types, msgs, _ = read_bag(bag)
    assert facts['message_count'] == sum(len(v) for v in msgs.values()) > 0
    assert '/world/elevation' in msgs and len(msgs['/clock']) >= 50
    clock = [m.clock.sec for _, m in msgs['/clock']]
    assert clock == list(range(8000, 8000 + len(clock)))  # every step, none missing
