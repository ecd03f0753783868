"""``wisar_team`` (``scripts/run_team.sh``): run a simulated search with the ROS 2 team.

    run_team.sh [--scenario NAME|FILE] [--seed S] [--summary FILE] [--realtime-factor X]
                [--record DIR] [--web PORT [--host HOST]]

It checks the scenario first (a bad one is refused with one line naming the key and the
problem, exit code 2, before any node starts), builds its terrain and curves once (so the
nodes find the curves in the cache), writes one ``--params-file`` per node into the run
directory, and starts the world, the coordinator and one process per vehicle.  Each child
gets its own session (so its own process group), a parent-death signal, and its output in a
log file of the run directory.  The supervisor then watches the search through
``/search/events`` (latched, so nothing is missed) and ``/clock``.

When the search ends (its one ``search_end`` event, whose ``reason`` -- ``found`` or
``time_up`` -- the summary copies, and the world's exit) it stops the nodes, prints a short
summary and writes the summary JSON (``--summary``).  On Ctrl-C or SIGTERM, or when the world
fails, it stops every child it started: SIGINT to each group, then SIGTERM, then SIGKILL, all
within :func:`stop_budget_s`, and reaps them all (no orphans, no zombies).  A failed run
(status ``failed``) is told in one line on stderr that names the node and what happened: the
exception and where it was raised, or the signal that killed it.  A vehicle that dies is not
an error (the coordinator re-plans without it).

``--record DIR`` adds the recorder node (:mod:`wisar_sim.recorder_node`: every topic into the
rosbag2 bag ``DIR``), which the team waits for before the search starts; ``--web PORT`` adds
the live map (:mod:`wisar_sim.web.server`, http://127.0.0.1:PORT/).  Both are children like
the nodes, and are stopped after them, so that they see everything the team published.  The
recorder is started first, as one starts ``ros2 bag record`` before the system it records:
the team's processes are started once its subscriptions exist (it says so over a pipe,
parameter ``started_fd``; at most :data:`RECORDER_HEAD_START_S` later), so that it matches
their publishers while they start instead of after, on a machine that the starting team
fills.

Exit codes: 0 search completed (found or not), 1 run failed (a node failed to start, the
world died, ``--max-wall-s`` passed), 2 bad command line or scenario, 130 interrupted by
SIGINT, 143 by SIGTERM.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wisar_msgs_py import topics as T
from wisar_msgs_py.fastdds import PROFILES_ENV, latched_profiles_xml, latched_topics
from wisar_msgs_py.params import NodeSettings, write_params_file
from wisar_msgs_py.scenario import ScenarioError, load_scenario
from wisar_msgs_py.terrain import TerrainError

PROG = 'run_team'
#: How long (s) the nodes get after SIGINT to stop cleanly, at least: the time ros2 launch
#: gives (its ``sigterm_timeout``).  A clean stop is mostly the middleware's: each process
#: tells every peer its entities are gone, and the ones that stop last find the peers' shared-
#: memory ports gone and make them again (measured: 0.15 s of CPU per node process, the whole
#: team of 15 gone 1.0 s after SIGINT on two idle cores).  All the processes stop at once and
#: share the cores, so a loaded machine needs more: see :func:`sigint_grace_s`.
SIGINT_GRACE_S = 5.0
#: CPU seconds a clean stop may take per process, about three times the measured cost.
STOP_CPU_S = 0.5
SIGTERM_GRACE_S = 2.0
#: After SIGKILL, how long the stop waits for the groups to go before it reaps by blocking.
SIGKILL_WAIT_S = 1.0
#: After the last event of the search, how long the world gets to exit by itself.
WORLD_EXIT_GRACE_S = 10.0

EXECUTABLES = {
    'world': ('world_node', 'wisar_sim.world_node'),
    'coordinator': ('coordinator_node', 'wisar_coordinator.node'),
    'uav': ('uav_node', 'wisar_agents.uav_node'),
    'ugv': ('ugv_node', 'wisar_agents.ugv_node'),
    'vehicles': ('vehicle_container', 'wisar_agents.container'),
    'recorder': ('recorder_node', 'wisar_sim.recorder_node'),
    'web': ('wisar_watch', 'wisar_sim.web.server'),
}
#: Children that watch the team rather than take part: started after it, stopped after it.
EXTRA_CHILDREN = ('recorder', 'web')


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def parse_args(argv):
    p = _Parser(prog=PROG, description='Run a simulated search with the ROS 2 team '
                                        '(world, coordinator, one process per vehicle).')
    p.add_argument('--scenario', default='example1',
                   help='shipped scenario name or scenario YAML file (default: example1)')
    p.add_argument('--seed', type=int, default=None,
                   help='seed of the mission (its targets), as the headless engine\'s '
                        'run_mission(rng=SeedSequence(S)) (default: the scenario\'s seed)')
    p.add_argument('--summary', type=Path, default=None,
                   help='write the summary JSON here')
    p.add_argument('--realtime-factor', type=float, default=None, metavar='X',
                   help='pace the simulation at X times real time (default: lockstep, as '
                        'fast as the nodes answer)')
    p.add_argument('--log-dir', type=Path, default=None,
                   help='directory for the params files and node logs (default: a new '
                        'temporary directory)')
    p.add_argument('--max-wall-s', type=float, default=0.0,
                   help='give up after this many seconds of wall time (default: no limit)')
    p.add_argument('--startup-timeout-s', type=float, default=120.0,
                   help='how long the world waits for every node to be ready')
    p.add_argument('--step-timeout-s', type=float, default=None, metavar='T',
                   help='a vehicle that still beats but whose report is this late (s of wall '
                        'time) is stuck and declared lost (default: 20)')
    p.add_argument('--vehicles-per-process', type=int, default=None, metavar='K',
                   help='run K vehicle nodes in each process, on one executor (default: '
                        'one per process up to 16 vehicles, else enough for about 12 '
                        'vehicle processes)')
    p.add_argument('--quiet', action='store_true', help='print only the summary')
    p.add_argument('--record', type=Path, default=None, metavar='DIR',
                   help='record every topic of the team into the rosbag2 bag DIR (MCAP '
                        'storage; DIR must not exist)')
    p.add_argument('--web', type=int, default=None, metavar='PORT',
                   help='serve the live map at http://HOST:PORT/')
    p.add_argument('--host', default='127.0.0.1',
                   help='address the live map binds to (default: 127.0.0.1, this machine only)')
    a = p.parse_args(argv)
    if a.record is not None and a.record.exists():
        raise UsageError(f'--record: {a.record} already exists (a bag goes into a new '
                         f'directory)')
    if a.web is not None and not 1 <= a.web <= 65535:
        raise UsageError(f'--web: must be a port number between 1 and 65535, got {a.web}')
    if a.seed is not None and not 0 <= a.seed <= 2 ** 31 - 1:
        raise UsageError(f'--seed: must be between 0 and {2 ** 31 - 1}, got {a.seed}')
    if a.realtime_factor is not None and not (math.isfinite(a.realtime_factor)
                                              and a.realtime_factor > 0):
        raise UsageError(f'--realtime-factor: must be a positive number, '
                         f'got {a.realtime_factor!r}')
    if not (math.isfinite(a.max_wall_s) and a.max_wall_s >= 0):
        raise UsageError(f'--max-wall-s: must not be negative, got {a.max_wall_s!r}')
    if not (math.isfinite(a.startup_timeout_s) and a.startup_timeout_s >= 1):
        raise UsageError(f'--startup-timeout-s: must be at least 1, got {a.startup_timeout_s!r}')
    if a.vehicles_per_process is not None and not 1 <= a.vehicles_per_process <= 1000:
        raise UsageError(f'--vehicles-per-process: must be between 1 and 1000, '
                         f'got {a.vehicles_per_process}')
    if a.step_timeout_s is not None and not (math.isfinite(a.step_timeout_s)
                                             and 0.5 <= a.step_timeout_s <= 3600):
        raise UsageError(f'--step-timeout-s: must be between 0.5 and 3600, '
                         f'got {a.step_timeout_s!r}')
    return a


# ============================================================================ children
def _set_parent_death_signal():
    """In the child, before exec: SIGTERM when the supervisor dies (Linux)."""
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class Child:
    """One node process, leader of its own session and process group."""

    def __init__(self, name: str, argv: list, log_path: Path, env: dict, pass_fds=()):
        self.name = name
        self.argv = argv
        self.log_path = log_path
        with open(log_path, 'wb') as log:
            self.popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log,
                                          stderr=subprocess.STDOUT, env=env,
                                          start_new_session=True, pass_fds=tuple(pass_fds),
                                          preexec_fn=_set_parent_death_signal)
        self.pid = self.popen.pid
        self.returncode: int | None = None
        self.cpu_s: float | None = None
        self.max_rss_mb: float | None = None
        self.started = time.monotonic()

    def reap(self, block: bool = False) -> bool:
        """Collect the exit status (and CPU time) if the process has exited."""
        if self.returncode is not None:
            return True
        try:
            pid, status, usage = os.wait4(self.pid, 0 if block else os.WNOHANG)
        except ChildProcessError:
            self.returncode = self.popen.poll() if self.popen.returncode is None else \
                self.popen.returncode
            if self.returncode is None:
                self.returncode = -1
            return True
        if pid == 0:
            return False
        self.returncode = os.waitstatus_to_exitcode(status)
        self.popen.returncode = self.returncode  # keep Popen from waiting again
        self.cpu_s = usage.ru_utime + usage.ru_stime
        self.max_rss_mb = usage.ru_maxrss / 1024.0  # kilobytes on Linux
        return True

    def signal_group(self, signum) -> None:
        try:
            os.killpg(self.pid, signum)
        except (ProcessLookupError, PermissionError):
            pass

    def group_alive(self) -> bool:
        """Whether any process of the child's group is still running (not a zombie)."""
        return self.pid in live_groups([self.pid])

    def tail(self, n: int = 12) -> str:
        try:
            lines = self.log_path.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(lines[-n:])


#: The longest the team's start waits for the recorder's subscriptions (wall s); past it, the
#: team starts anyway (and waits for the recorder's ready heartbeat as always).
RECORDER_HEAD_START_S = 30.0

#: Up to this many vehicles, each runs in a process of its own by default.
ONE_PER_PROCESS_UP_TO = 16
#: Above it, the vehicles are shared among about this many processes by default.
VEHICLE_PROCESSES = 12


def vehicle_groups(names, per_process: int | None = None) -> list[list[str]]:
    """The vehicles of each vehicle process, in team order: ``per_process`` each (the last
    group may be smaller), or by default one each for a team of up to
    :data:`ONE_PER_PROCESS_UP_TO` and otherwise about :data:`VEHICLE_PROCESSES` groups of
    equal size (each process costs ~230 MB and its share of the 2 cores: start-up, discovery
    and its executor's turns)."""
    names = list(names)
    if per_process is None:
        per_process = (1 if len(names) <= ONE_PER_PROCESS_UP_TO
                       else math.ceil(len(names) / VEHICLE_PROCESSES))
    k = max(1, int(per_process))
    return [names[i:i + k] for i in range(0, len(names), k)]


def _executable_label(name: str) -> str | None:
    """The label a node's ``main()`` prefixes its last words with (its console script)."""
    role = name if name in EXECUTABLES else name.split('_')[0]
    entry = EXECUTABLES.get(role)
    return entry[0] if entry else None


def _executable(role: str, name: str = '') -> list:
    """The command that starts a node of ``role``.  With ``WISAR_PROFILE_DIR`` set, the node
    runs under cProfile and leaves ``<name>.prof`` there (for docs/ros.md's profile)."""
    script, module = EXECUTABLES[role]
    prof = os.environ.get('WISAR_PROFILE_DIR')
    if prof:
        return [sys.executable, '-m', 'cProfile', '-o',
                str(Path(prof) / f'{name or role}.prof'), '-m', module]
    cand = Path(sys.executable).parent / script
    if cand.is_file() and os.access(cand, os.X_OK):
        return [str(cand)]
    found = shutil.which(script)
    return [found] if found else [sys.executable, '-m', module]


def live_groups(pgids) -> set:
    """The process groups of ``pgids`` that still have a running (not zombie) process, from
    one pass over ``/proc``."""
    want = set(pgids)
    alive = set()
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', 'rb') as f:
                data = f.read().decode('utf-8', 'replace')
        except OSError:
            continue
        fields = data[data.rindex(')') + 2:].split()
        g = int(fields[2])
        if g in want and fields[0] not in ('Z', 'X'):
            alive.add(g)
    return alive


def sigint_grace_s(processes: int, cores: int | None = None) -> float:
    """Seconds that ``processes`` node processes stopping at once get after SIGINT before
    SIGTERM: :data:`SIGINT_GRACE_S`, or :data:`STOP_CPU_S` for each process shared among the
    ``cores`` (default: this machine's), whichever is longer."""
    cores = max(1, int(cores or os.cpu_count() or 1))
    return max(SIGINT_GRACE_S, STOP_CPU_S * int(processes) / cores)


def stop_budget_s(processes: int, cores: int | None = None) -> float:
    """The longest a stop of ``processes`` node processes can take: everything started is
    gone within it."""
    return sigint_grace_s(processes, cores) + SIGTERM_GRACE_S + SIGKILL_WAIT_S


def stop_children(children, log=None, took=None) -> dict:
    """SIGINT every live group, then SIGTERM after :func:`sigint_grace_s`, then SIGKILL
    after :data:`SIGTERM_GRACE_S` more; reap everyone.  Returns the last signal each child
    needed (by name); ``took`` (a dict), if given, receives the seconds each child took to be
    gone after the first signal."""
    used = {}
    t0 = time.monotonic()
    waves = ((signal.SIGINT, sigint_grace_s(len(children))),
             (signal.SIGTERM, SIGTERM_GRACE_S), (signal.SIGKILL, SIGKILL_WAIT_S))

    def gone(cs):
        alive = live_groups(c.pid for c in cs)
        out = [c for c in cs if c.reap() and c.pid not in alive]
        if took is not None:
            for c in out:
                took.setdefault(c.name, round(time.monotonic() - t0, 3))
        return out

    for signum, grace in waves:
        done = {c.name for c in gone(children)}
        live = [c for c in children if c.name not in done]
        if not live:
            break
        for c in live:
            c.signal_group(signum)
            if signum != signal.SIGKILL:
                c.signal_group(signal.SIGCONT)  # a stopped (hung) node must see it too
            used[c.name] = signal.Signals(signum).name
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline:
            if len(gone(live)) == len(live):
                break
            time.sleep(0.05)
    for c in children:
        if not c.reap():
            c.signal_group(signal.SIGKILL)
            c.reap(block=True)
    if log and any(v != 'SIGINT' for v in used.values()):
        log('stopped ' + ', '.join(f'{n} with {s}' for n, s in used.items() if s != 'SIGINT'))
    if any(v == 'SIGKILL' for v in used.values()) or any(
            c.returncode is not None and c.returncode < 0 for c in children):
        clean_shared_memory()
    return used


def clean_shared_memory() -> None:
    """A node killed outright leaves its Fast DDS shared-memory files in /dev/shm; the
    vendor's ``fastdds shm clean`` removes those no live process uses (and only those)."""
    tool = Path(sys.executable).parent / 'fastdds'
    if not tool.is_file():
        tool = shutil.which('fastdds')
    if tool:
        try:
            subprocess.run([str(tool), 'shm', 'clean'], stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            pass


def child_env(base, run_dir: Path, vehicles, geo: bool = False) -> dict:
    """The children's environment: ``base``, unbuffered, and (unless ``base`` names a Fast
    DDS profiles file of its own) the profiles file ``run_dir/fastdds_profiles.xml``, written
    here, that gives the writers of the team's latched topics (``vehicles``' team, ``geo``
    or not) a short heartbeat period (:mod:`wisar_msgs_py.fastdds`)."""
    env = dict(base)
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    if not env.get(PROFILES_ENV):
        path = Path(run_dir) / 'fastdds_profiles.xml'
        path.write_text(latched_profiles_xml(latched_topics(T.team_topics(vehicles, geo=geo))))
        env[PROFILES_ENV] = str(path)
    return env


# ============================================================================ the run
class Supervisor:
    def __init__(self, args, scenario, ctx, run_dir: Path):
        self.args = args
        self.scenario = scenario
        self.ctx = ctx
        self.run_dir = run_dir
        self.children: list[Child] = []
        self._feed: tuple | None = None  # the recorder's pipe to the map (read, write)
        self._started: tuple | None = None  # the recorder's pipe to us (read, write)
        self.recorder_subscribed_s: float | None = None  # after t0, when it said so
        self.stop_signal: int | None = None
        self.events: list[dict] = []
        self.end_event: dict | None = None
        self.clock_first = None  # (wall, sim)
        self.clock_last = None
        self.t0 = time.monotonic()
        self.quiet = args.quiet
        self.failed_start: Child | None = None
        self.failure: dict | None = None
        self.node_pid: dict = {}  # node name -> the pid of its process
        self.stopped_with: dict = {}  # node -> the last signal its stop needed
        self.stop_s: dict = {}  # node -> seconds from its first stop signal until it was gone
        self.plan_s: float | None = None  # the initial team plan: built or loaded (s)
        self.bad_events = 0  # malformed messages on /search/events, dropped

    def log(self, text: str):
        if not self.quiet:
            print(f'[{PROG}] {text}', flush=True)

    def _on_signal(self, signum, frame):
        if self.stop_signal is None:
            self.stop_signal = signum

    # ------------------------------------------------------------------ start
    def write_params(self) -> dict:
        rtf = float(self.args.realtime_factor or 0.0)
        seed = -1 if self.args.seed is None else int(self.args.seed)
        scenario = self.args.scenario
        if Path(scenario).exists():
            scenario = str(Path(scenario).resolve())
        from wisar_coordinator.node import write_context_cache
        from wisar_sim.tasks import team_plan
        # The initial team plan once, from the plan cache when a run or a comparison of the
        # same scenario (and code) made it before; the coordinator maps it in.
        t0 = time.monotonic()
        plan = team_plan(self.ctx, self.scenario.method)
        self.plan_s = time.monotonic() - t0
        self.log(f'team plan ({self.scenario.method}) ready in {self.plan_s:.1f} s')
        cache = write_context_cache(self.ctx, self.run_dir / 'context', plan=plan)
        common = dict(scenario=scenario, seed=seed, context_cache=str(cache))
        if self.args.record is not None:
            common['recorder'] = 'recorder'
        out = {}
        # a map fed by the recorder is no node: the recorder's readiness is the map's
        watched = (dict(map=T.MAP_NODE) if self.args.web is not None and self._feed is None
                   else {})
        specs = [('world', '', dict(realtime_factor=rtf,
                                    startup_timeout_s=float(self.args.startup_timeout_s),
                                    **watched)),
                 ('coordinator', '', dict(startup_timeout_s=float(self.args.startup_timeout_s),
                                          **watched,
                                          **({} if self.args.step_timeout_s is None else
                                             {'step_timeout_s': self.args.step_timeout_s})))]
        specs += [(v.kind, v.name, {}) for v in self.ctx.vehicles]
        if self.args.record is not None:
            specs.append(('recorder', '', dict(
                bag_dir=str(self.args.record.resolve()),
                map_feed_fd=-1 if self._feed is None else self._feed[1],
                started_fd=-1 if self._started is None else self._started[1])))
        for role, vehicle, extra in specs:
            st = NodeSettings(role=role, vehicle=vehicle, **common, **extra)
            name = vehicle or role
            out[name] = (st, write_params_file(st, self.run_dir / f'{name}.params.yaml'))
        return out

    def start(self):
        # --record and --web: the recorder feeds the map over a pipe (wisar_sim.web.feed),
        # so that the team delivers the map's messages to one reader instead of two
        self._feed = None
        if self.args.record is not None and self.args.web is not None:
            from wisar_sim.web.feed import make_pipe
            self._feed = make_pipe()
        self._started = os.pipe() if self.args.record is not None else None
        try:
            self._start()
        finally:
            if self._feed is not None:  # the children have their ends; ours would keep
                for fd in self._feed:  # the map from seeing the recorder's end of stream
                    os.close(fd)
            if self._started is not None:
                for fd in self._started:
                    if fd >= 0:
                        os.close(fd)
                self._started = None

    def _await_recorder(self) -> bool:
        """Wait until the recorder says that its subscriptions exist, it exits (the pipe's
        end of stream), a stop signal comes, or :data:`RECORDER_HEAD_START_S` pass.  Whether
        to start the team: not after a stop signal, nor when the recorder has exited (the
        watch reports how; the team would only be stopped again)."""
        r, w = self._started
        os.close(w)  # the recorder has its copy: its exit ends the stream
        self._started = (r, -1)
        t0 = time.monotonic()
        while self.stop_signal is None and time.monotonic() - t0 < RECORDER_HEAD_START_S:
            if select.select([r], [], [], 0.1)[0]:
                said = os.read(r, 1)
                if said:
                    self.recorder_subscribed_s = time.monotonic() - self.t0
                self.log(f'recorder subscribed in {time.monotonic() - t0:.1f} s'
                         if said else 'recorder exited before subscribing')
                return bool(said)
        if self.stop_signal is not None:
            return False
        self.log(f'recorder not subscribed after {RECORDER_HEAD_START_S:g} s: starting the '
                 f'team anyway')
        return True

    def _start(self):
        params = self.write_params()
        env = child_env(os.environ, self.run_dir, [v.name for v in self.ctx.vehicles],
                        geo=self.scenario.geo is not None)
        groups = vehicle_groups([v.name for v in self.ctx.vehicles],
                                self.args.vehicles_per_process)
        grouped = {n: g for g in groups if len(g) > 1 for n in g}
        if self.args.web is not None:
            self._start_map(params, env)
        # the recorder first (see the module docstring), then the team
        for name in sorted(params, key=lambda n: n != 'recorder'):
            st, path = params[name]
            if name in grouped:
                g = grouped[name]
                if name != g[0]:
                    continue  # started with the first of its group
                cname = f'vehicles_{groups.index(g) + 1}'
                argv = _executable('vehicles', cname) + ['--vehicles', ','.join(g),
                                                         '--ros-args']
                for n in g:
                    argv += ['--params-file', str(params[n][1])]
                self.children.append(Child(cname, argv, self.run_dir / f'{cname}.log', env))
                self.node_pid.update({n: self.children[-1].pid for n in g})
                self.log(f'{cname}: {", ".join(g)}')
                continue
            argv = _executable(st.role, name) + ['--ros-args', '--params-file', str(path)]
            if st.role in ('uav', 'ugv'):
                argv += ['-r', f'__ns:={st.namespace}']
            fds = (tuple(fd for fd in (st.map_feed_fd, st.started_fd) if fd >= 0)
                   if st.role == 'recorder' else ())
            self.children.append(Child(name, argv, self.run_dir / f'{name}.log', env,
                                       pass_fds=fds))
            self.node_pid[name] = self.children[-1].pid
            if name == 'recorder':
                self._write_pids()  # while the team waits for it
                if not self._await_recorder():
                    break
        self._write_pids()

    def _start_map(self, params, env):
        """The live map's server (``--web``), before the team: its start-up (imports, the
        terrain drawn from the context) takes the core that the recorder's leaves idle."""
        argv = _executable('web') + ['--port', str(self.args.web), '--host', self.args.host,
                                     '--scenario', params['world'][0].scenario]
        terrain = self.run_dir / 'context' / 'terrain.npz'
        if terrain.is_file():  # drawn at once (the world's latched grids come later)
            argv += ['--terrain', str(terrain)]
        fds = ()
        if self._feed is not None:
            argv += ['--feed', str(self._feed[0])]
            fds = (self._feed[0],)
        self.children.append(Child('web', argv, self.run_dir / 'web.log', env,
                                   pass_fds=fds))

    def _write_pids(self):
        """``pids.json``: every node by its name (vehicles of a container: the container's
        pid), and the processes by theirs."""
        self.node_pid.update({c.name: c.pid for c in self.children})
        # written whole, then renamed: a reader (a monitor, a test) never sees half of it
        tmp = self.run_dir / 'pids.json.tmp'
        tmp.write_text(json.dumps(self.node_pid, indent=1))
        os.replace(tmp, self.run_dir / 'pids.json')

    # ------------------------------------------------------------------ watch
    def _observer(self, context):
        import rclpy
        from rosgraph_msgs.msg import Clock as ClockMsg
        from std_msgs.msg import String
        from wisar_msgs_py import topics as T
        from wisar_msgs_py.conversions import MessageError, from_stamp, string_to_event
        node = rclpy.create_node(f'_wisar_team_{os.getpid()}', context=context,
                                 start_parameter_services=False)
        known = {v.name for v in self.ctx.vehicles}

        def on_event(msg):
            try:
                d = string_to_event(msg, known).to_dict()
            except MessageError as exc:
                self.bad_events += 1
                if self.bad_events == 1:
                    self.log(f'dropped a malformed event ({exc}); the summary counts them')
                return
            self.events.append(d)
            if d.get('type') == 'search_end' and self.end_event is None:
                self.end_event = d

        def on_clock(msg):
            now = (time.monotonic(), from_stamp(msg.clock))
            if self.clock_first is None:
                self.clock_first = now
            self.clock_last = now

        node.create_subscription(String, T.EVENTS, on_event, T.QOS_EVENTS.profile())
        node.create_subscription(ClockMsg, T.CLOCK, on_clock, T.QOS_CLOCK_SUB.profile())
        return node

    def run(self) -> int:
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            nodes = sum(1 for n in self.node_pid if not n.startswith('vehicles_'))
            self.log(f'started {nodes} nodes in {len(self.children)} processes '
                     f'(logs in {self.run_dir})')
            status = self._watch()
        finally:
            # the team first, then those who watch it (the recorder takes what is left)
            self.stopped_with = stop_children(
                [c for c in self.children if c.name not in EXTRA_CHILDREN], self.log,
                took=self.stop_s)
            for extra in EXTRA_CHILDREN:  # the recorder before the map it may feed
                self.stopped_with.update(stop_children(
                    [c for c in self.children if c.name == extra], self.log,
                    took=self.stop_s))
            # the mapped terrain and curves (~60 MB) are of no use once the nodes are gone
            shutil.rmtree(self.run_dir / 'context', ignore_errors=True)
            for s, h in old.items():
                signal.signal(s, h)
        return self._finish(status)

    def _watch(self) -> str:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        context = Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor(context=context)
        node = self._observer(context)
        executor.add_node(node)
        world = next((c for c in self.children if c.name == 'world'), None)
        ended_at = None
        try:
            while True:
                if self.stop_signal is not None:
                    return 'interrupted'
                executor.spin_once(timeout_sec=0.1)
                now = time.monotonic()
                if self.args.max_wall_s and now - self.t0 > self.args.max_wall_s:
                    return self._fail('wall_time', None,
                                      f'gave up after {self.args.max_wall_s:g} s of wall time')
                for c in self.children:
                    if c.returncode is None and c.reap():
                        self._child_exited(c)
                if self.end_event is not None and ended_at is None:
                    ended_at = now
                if world is not None and world.returncode is not None:
                    # drain what is still in flight before judging
                    deadline = time.monotonic() + 0.5
                    while time.monotonic() < deadline and self.end_event is None:
                        executor.spin_once(timeout_sec=0.05)
                    if world.returncode != 0:
                        return self._fail('world', world, self._death(world))
                    if self.end_event is None:
                        return self._fail('world', world, 'exited before the search ended')
                    return 'completed'
                if ended_at is not None and now - ended_at > WORLD_EXIT_GRACE_S:
                    return 'completed'
                if self.failed_start is not None:  # a node could not start: no point waiting
                    c = self.failed_start
                    return self._fail('start', c, self._death(c) + ' while starting')
                if world is None:  # the recorder ended before it subscribed (cleanly: an
                    # exit code would have failed the start above), and no team was started
                    rec = next(c for c in self.children if c.name == 'recorder')
                    if rec.returncode is not None:
                        return self._fail('start', rec, 'exited before it subscribed')
        finally:
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown(timeout_sec=1.0)
            rclpy.try_shutdown(context=context)

    def _child_exited(self, c: Child):
        if c.returncode != 0 and self.clock_first is None and self.failed_start is None:
            # before the first step nothing is a fault to ride out: a node that cannot
            # start (bad parameters, an import error) fails the run at once
            self.failed_start = c
            return
        if c.name == 'world':
            return  # judged by _watch
        level = 'exited' if c.returncode == 0 else f'exited with code {c.returncode}'
        self.log(f'{c.name} {level}' + (f':\n{c.tail(6)}' if c.returncode not in (0, None)
                                         and c.returncode > 0 else ''))

    def _death(self, c: Child) -> str:
        """How a node ended, in words: its exception and where it was raised (the line
        :func:`wisar_msgs_py.node_common.run_node` leaves in its log), or the signal or exit
        code."""
        from wisar_msgs_py.node_common import failure_line
        code = c.returncode
        if code is not None and code < 0:
            try:
                return f'killed by {signal.Signals(-code).name}'
            except ValueError:
                return f'killed by signal {-code}'
        try:
            text = c.log_path.read_text(errors='replace')
        except OSError:
            text = ''
        label = _executable_label(c.name)
        why = failure_line(text, label) if label else None
        return f'exited with code {code}' + (f': {why}' if why else '')

    def _fail(self, phase: str, c: Child | None, what: str) -> str:
        """The run failed: one line on stderr naming the node and what happened (its
        log's tail below it when that helps), recorded for the summary."""
        node = c.name if c is not None else None
        self.failure = {'phase': phase, 'node': node,
                        'exit_code': c.returncode if c is not None else None, 'error': what}
        line = f'{PROG}: ' + (f'the {node} node {what}' if node else what)
        tail = c.tail() if c is not None and c.returncode and c.returncode > 0 else ''
        print(line + (f'\n{tail}' if tail and phase == 'start' else ''), file=sys.stderr,
              flush=True)
        if tail and phase != 'start':
            self.log(f'last lines of {c.log_path}:\n{tail}')
        return 'failed'

    # ------------------------------------------------------------------ summary
    def summary(self, status: str) -> dict:
        found_ev = next((e for e in self.events if e.get('type') == 'found'), None)
        t_start = float(self.ctx.t_start_s)
        if self.end_event is not None:
            t_end = float(self.end_event['t'])
        elif self.clock_last is not None:
            t_end = self.clock_last[1]
        else:
            t_end = t_start
        wall = time.monotonic() - self.t0
        loop = None
        if self.clock_first and self.clock_last and self.clock_last[0] > self.clock_first[0]:
            loop = self.clock_last[0] - self.clock_first[0]
        sim = max(t_end - t_start, 0.0)
        lost = [e.get('vehicle') for e in self.events if e.get('type') == 'agent_lost']
        return {
            'found': found_ev is not None,
            'found_time_s': float(found_ev['t']) if found_ev else None,
            'found_by': {'uav': found_ev.get('uav') if found_ev else None,
                         'ugv': found_ev.get('ugv') if found_ev else None},
            'how': found_ev.get('how') if found_ev else None,
            'sim_s': round(sim, 3),
            'wall_s': round(wall, 3),
            'loop_wall_s': round(loop, 3) if loop is not None else None,
            'realtime_factor': round(sim / wall, 2) if wall > 0 else None,
            'loop_realtime_factor': round(sim / loop, 2) if loop else None,
            'scenario': self.scenario.name,
            'seed': int(self.scenario.seed if self.args.seed is None else self.args.seed),
            'mode': ('lockstep' if not self.args.realtime_factor
                     else f'paced {self.args.realtime_factor:g}x'),
            'status': status,
            'reason': self.end_event.get('reason') if self.end_event else None,
            'failure': self.failure,
            'vehicles': len(self.ctx.vehicles),
            'processes': len(self.children),
            'lost': lost,
            'cpu_s': {c.name: (round(c.cpu_s, 3) if c.cpu_s is not None else None)
                      for c in self.children},
            'max_rss_mb': {c.name: (round(c.max_rss_mb, 1) if c.max_rss_mb is not None
                                    else None) for c in self.children},
            'exit_codes': {c.name: c.returncode for c in self.children},
            'stopped_with': dict(self.stopped_with),
            'stop_s': dict(self.stop_s),
            'startup_s': (round(self.clock_first[0] - self.t0, 3) if self.clock_first
                          else None),
            'started_s': {c.name: round(c.started - self.t0, 3) for c in self.children},
            'recorder_subscribed_s': (round(self.recorder_subscribed_s, 3)
                                      if self.recorder_subscribed_s is not None else None),
            'plan_s': round(self.plan_s, 3) if self.plan_s is not None else None,
            'run_dir': str(self.run_dir),
            'bag': str(self.args.record) if self.args.record is not None else None,
            'web': (f'http://{self.args.host}:{self.args.web}/' if self.args.web is not None
                    else None),
            'events': self.events,
            'bad_events': self.bad_events,
        }

    def _finish(self, status: str) -> int:
        s = self.summary(status)
        if self.args.summary is not None:
            self.args.summary.parent.mkdir(parents=True, exist_ok=True)
            self.args.summary.write_text(json.dumps(s, indent=1) + '\n')
        head = f'{s["scenario"]} (seed {s["seed"]}, {s["mode"]}): '
        if s['found']:
            head += (f'found at {s["found_time_s"]:.0f} s by {s["found_by"]["uav"] or "no UAV"}'
                     f' and {s["found_by"]["ugv"]} ({s["how"]})')
        elif status == 'completed':
            head += 'not found'
        elif status == 'failed':
            f = self.failure
            head += 'failed: ' + (f'the {f["node"]} node {f["error"]}' if f['node']
                                  else f['error'])
        else:
            head += status
        rate = s['realtime_factor']
        lines = [head,
                 f'  {s["sim_s"]:.0f} s simulated in {s["wall_s"]:.1f} s of wall time'
                 + (f' ({rate:.1f}x real time' if rate else '')
                 + (f'; search loop {s["loop_wall_s"]:.1f} s, {s["loop_realtime_factor"]:.1f}x)'
                    if s['loop_realtime_factor'] else ')' if rate else ''),
                 f'  {s["vehicles"]} vehicles'
                 + (f', lost: {", ".join(s["lost"])}' if s['lost'] else ', none lost')
                 + f'; {len(s["events"])} events; logs in {s["run_dir"]}']
        if s['bag']:
            lines.append(f'  bag: {s["bag"]}')
        if self.args.summary is not None:
            lines.append(f'  summary: {self.args.summary}')
        print('\n'.join(lines), flush=True)
        if status == 'interrupted':
            return 128 + (self.stop_signal or signal.SIGINT)
        return 0 if status == 'completed' else 1


def main(argv=None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        from wisar_coordinator.context import MissionContext
        ctx = MissionContext.from_scenario(scenario)
    except (ScenarioError, TerrainError) as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'{PROG}: {args.scenario}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    if args.log_dir is not None:
        run_dir = args.log_dir
        run_dir.mkdir(parents=True, exist_ok=True)
    else:
        run_dir = Path(tempfile.mkdtemp(prefix='wisar_team_'))
    return Supervisor(args, scenario, ctx, run_dir).run()


if __name__ == '__main__':
    sys.exit(main())
