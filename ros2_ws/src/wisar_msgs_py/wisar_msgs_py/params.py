"""Node parameters of a ROS run: scenario -> per-node ``--params-file`` YAML, and back.

Every node of a team reads the same few parameters: the scenario (a shipped name or a YAML
path), the mission seed, its vehicle name (vehicle nodes), the pacing and the
liveness settings.  :data:`PARAMETERS` describes them (type, default, range, description);
a node declares them all with :func:`declare` (a ``ParameterDescriptor`` each, structural
ones read-only) and freezes them with :func:`from_node` into a :class:`NodeSettings`, from
which :meth:`NodeSettings.load_scenario` gives the scenario every node of the run shares
and :meth:`NodeSettings.mission_seed` the seed of the mission's targets.
The supervisor goes the other way: :func:`write_params_file` writes the file of one node.

This module imports no rclpy (only the parameter message types, to build descriptors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from wisar_msgs_py.scenario import Scenario, load_scenario
from wisar_msgs_py.topics import (COORDINATOR_NODE, HEARTBEAT_PERIOD_S, HEARTBEAT_TIMEOUT_S,
                                  MAP_NODE, RECORDER_NODE, STEP_TIMEOUT_S, WORLD_NODE, is_vehicle_name,
                                  vehicle_namespace)

ROLES = ('world', 'coordinator', 'uav', 'ugv', 'recorder')
#: The roles that take part in the search (the recorder only listens).
TEAM_ROLES = ('world', 'coordinator', 'uav', 'ugv')


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: type
    default: Any
    description: str
    roles: tuple = ROLES
    read_only: bool = True
    minimum: float | None = None
    maximum: float | None = None


#: Every parameter the team's nodes declare.
PARAMETERS = (
    ParamSpec('scenario', str, 'example1',
              'Scenario: the name of a shipped scenario or the path of a scenario YAML file.'),
    ParamSpec('seed', int, -1,
              'Seed of the mission (the walks of its targets), as the headless engine\'s '
              'run_mission(rng=SeedSequence(seed)); -1: the scenario\'s seed.',
              minimum=-1, maximum=2 ** 31 - 1),
    ParamSpec('context_cache', str, '',
              'Directory where the supervisor left the scenario\'s terrain and curves '
              '(empty: the node builds them from the scenario).'),
    ParamSpec('vehicle', str, '',
              'Name of the vehicle this node drives (uav_1, ugv_3, ...).', roles=('uav', 'ugv')),
    ParamSpec('realtime_factor', float, 0.0,
              'Pacing of the world: 0 runs in lockstep (as fast as every node answers), '
              'X > 0 paces the simulation at X times real time.', roles=('world',),
              minimum=0.0, maximum=1e6),
    ParamSpec('heartbeat_period_s', float, HEARTBEAT_PERIOD_S,
              'Period of this node\'s heartbeat (s of steady wall time).', minimum=0.01,
              maximum=5.0),
    ParamSpec('heartbeat_timeout_s', float, HEARTBEAT_TIMEOUT_S,
              'Silence (s of steady wall time) after which a watched node is declared lost.',
              minimum=0.05, maximum=60.0),
    ParamSpec('startup_timeout_s', float, 120.0,
              'How long (s of wall time) the world waits for every node to be ready before '
              'it starts without the missing ones (a missing node whose heartbeat says it is '
              'busy, e.g. planning, is waited for).', roles=('world', 'coordinator'),
              minimum=1.0, maximum=3600.0),
    ParamSpec('step_timeout_s', float, STEP_TIMEOUT_S,
              'A live vehicle whose report of the step under way is this late (s of steady '
              'wall time, counted from the first sign that the step began) while its '
              'heartbeat goes on is stuck in a computation: the coordinator declares it lost '
              '(reason stalled).', roles=('coordinator',), minimum=0.5, maximum=3600.0),
    ParamSpec('failsafe_hold_s', float, 10.0,
              'Coordinator lost: hold position this long (s of simulated time), then continue '
              'the last plan.', roles=('uav', 'ugv'), minimum=0.0, maximum=1e5),
    ParamSpec('markers_period_s', float, 60.0,
              'Simulated seconds between two publications of the iso-probability curves.',
              roles=('coordinator',), minimum=1.0, maximum=1e5),
    ParamSpec('recorder', str, '',
              'Name of the run\'s recorder node (empty: none).  With one, this node is ready '
              'only once each of its publishers has matched the recorder\'s subscription, '
              'and the world and the coordinator wait for the recorder\'s ready heartbeat '
              'before they start, so that the recording misses nothing.',
              roles=TEAM_ROLES),
    ParamSpec('map', str, '',
              'Name of the run\'s live map node (empty: none).  With one, the world and the '
              'coordinator wait for its ready heartbeat (it has the start-up data: the curves '
              'and the terrain) before the search starts, so that the map shows the run from '
              'its first step.',
              roles=('world', 'coordinator')),
    ParamSpec('bag_dir', str, '',
              'Directory of the rosbag2 bag to write (it must not exist yet).',
              roles=('recorder',)),
    ParamSpec('map_feed_fd', int, -1,
              'File descriptor of a pipe to the live map, inherited from the supervisor '
              '(run_team.sh --record --web): the recorder hands on there the messages the map '
              'draws, so that the map needs no subscriptions of its own (-1: no map).',
              roles=('recorder',), minimum=-1, maximum=2 ** 31 - 1),
    ParamSpec('started_fd', int, -1,
              'File descriptor of a pipe to the supervisor (run_team.sh --record): the '
              'recorder writes one byte into it and closes it once its subscriptions exist, '
              'and the supervisor starts the team after that, so that the recorder is not '
              'the last to be ready (-1: nobody waits).',
              roles=('recorder',), minimum=-1, maximum=2 ** 31 - 1),
)


def specs_for(role: str) -> tuple[ParamSpec, ...]:
    if role not in ROLES:
        raise ValueError(f'role: must be one of {", ".join(ROLES)}, got {role!r}')
    return tuple(p for p in PARAMETERS if role in p.roles)


@dataclass(frozen=True)
class NodeSettings:
    """The frozen parameters of one node (see :data:`PARAMETERS`)."""

    role: str
    scenario: str = 'example1'
    seed: int = -1
    context_cache: str = ''
    vehicle: str = ''
    realtime_factor: float = 0.0
    heartbeat_period_s: float = HEARTBEAT_PERIOD_S
    heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S
    startup_timeout_s: float = 120.0
    step_timeout_s: float = STEP_TIMEOUT_S
    failsafe_hold_s: float = 10.0
    markers_period_s: float = 60.0
    recorder: str = ''
    map: str = ''
    bag_dir: str = ''
    map_feed_fd: int = -1
    started_fd: int = -1

    def __post_init__(self):
        if self.role not in ROLES:
            raise ValueError(f'role: must be one of {", ".join(ROLES)}, got {self.role!r}')
        for p in specs_for(self.role):
            check_value(p, getattr(self, p.name))
        if self.role in ('uav', 'ugv'):
            if not is_vehicle_name(self.vehicle) or not self.vehicle.startswith(self.role):
                raise ValueError(f'vehicle: must name a {self.role} like {self.role}_1, '
                                 f'got {self.vehicle!r}')
        if not self.scenario:
            raise ValueError('scenario: must not be empty')
        if self.role == 'recorder' and not self.bag_dir:
            raise ValueError('bag_dir: must name the directory of the bag to write')
        if self.map and self.map != MAP_NODE:
            raise ValueError(f'map: must be {MAP_NODE!r} or empty, got {self.map!r}')
        if self.recorder and self.recorder != RECORDER_NODE:
            raise ValueError(f'recorder: must be {RECORDER_NODE!r} or empty, got '
                             f'{self.recorder!r}')

    @property
    def lockstep(self) -> bool:
        return self.realtime_factor == 0.0

    @property
    def node_name(self) -> str:
        return node_name(self.role)

    @property
    def namespace(self) -> str:
        return vehicle_namespace(self.vehicle) if self.role in ('uav', 'ugv') else '/'

    @property
    def fully_qualified_name(self) -> str:
        ns = self.namespace
        return (ns.rstrip('/') + '/' + self.node_name) if ns != '/' else '/' + self.node_name

    def load_scenario(self) -> Scenario:
        """The run's scenario (a shipped name or a file)."""
        return load_scenario(self.scenario)

    def mission_seed(self, scenario: Scenario) -> int:
        """The seed of the mission's targets: ``seed``, or the scenario's when it is -1."""
        return int(scenario.seed) if self.seed < 0 else int(self.seed)


def node_name(role: str) -> str:
    return {'world': WORLD_NODE, 'coordinator': COORDINATOR_NODE, 'uav': 'uav_node',
            'ugv': 'ugv_node', 'recorder': RECORDER_NODE}[role]


def check_value(p: ParamSpec, v):
    if p.type is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f'{p.name}: must be a number, got {v!r}')
        if not math.isfinite(v):
            raise ValueError(f'{p.name}: must be finite, got {v!r}')
    elif p.type is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f'{p.name}: must be a whole number, got {v!r}')
    elif p.type is str and not isinstance(v, str):
        raise ValueError(f'{p.name}: must be a string, got {v!r}')
    if p.minimum is not None and v < p.minimum:
        raise ValueError(f'{p.name}: must be at least {p.minimum:g}, got {v!r}')
    if p.maximum is not None and v > p.maximum:
        raise ValueError(f'{p.name}: must be at most {p.maximum:g}, got {v!r}')


def settings_to_params(settings: NodeSettings) -> dict:
    """The ``ros__parameters`` mapping of one node.  ``use_sim_time`` is on for every node
    but the world, which publishes ``/clock`` and has no use for its own echo, and the
    recorder, which reads ``/clock`` itself (its log times) and needs no clock callbacks."""
    out: dict[str, Any] = {'use_sim_time': settings.role not in ('world', 'recorder')}
    for p in specs_for(settings.role):
        v = getattr(settings, p.name)
        out[p.name] = float(v) if p.type is float else v
    return out


def params_file_text(settings: NodeSettings) -> str:
    doc = {settings.fully_qualified_name: {'ros__parameters': settings_to_params(settings)}}
    return yaml.safe_dump(doc, sort_keys=False)


def write_params_file(settings: NodeSettings, path) -> Path:
    path = Path(path)
    path.write_text(params_file_text(settings))
    return path


def read_params_file(path, role: str, vehicle: str = '') -> NodeSettings:
    """The settings a params file gives a node (the inverse of :func:`write_params_file`;
    the node's section, or ``/**``)."""
    doc = yaml.safe_load(Path(path).read_text()) or {}
    probe = NodeSettings(role=role, vehicle=vehicle or ('uav_1' if role == 'uav' else
                                                        'ugv_1' if role == 'ugv' else ''))
    section = doc.get(probe.fully_qualified_name) or doc.get('/**') or {}
    values = dict(section.get('ros__parameters', {}))
    values.pop('use_sim_time', None)
    return NodeSettings(role=role, **values)


# ----------------------------------------------------------------------------- node side
def descriptor(p: ParamSpec):
    """The ``rcl_interfaces/ParameterDescriptor`` of a parameter."""
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                    ParameterType)
    ptype = {str: ParameterType.PARAMETER_STRING, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE}[p.type]
    d = ParameterDescriptor(name=p.name, type=ptype, description=p.description,
                            read_only=p.read_only)
    if p.type is float and (p.minimum is not None or p.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(p.minimum if p.minimum is not None else -1e300),
            to_value=float(p.maximum if p.maximum is not None else 1e300), step=0.0)]
    if p.type is int and (p.minimum is not None or p.maximum is not None):
        d.integer_range = [IntegerRange(from_value=int(p.minimum), to_value=int(p.maximum),
                                        step=0)]
    return d


def declare(node, role: str) -> None:
    """Declare every parameter of ``role`` on ``node`` (an rclpy Node)."""
    for p in specs_for(role):
        node.declare_parameter(p.name, p.default, descriptor(p))


def from_node(node, role: str) -> NodeSettings:
    """Freeze the declared parameters of ``node`` into :class:`NodeSettings` (ValueError with
    one line naming the parameter if a value is wrong)."""
    values = {}
    for p in specs_for(role):
        v = node.get_parameter(p.name).value
        if p.type is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        values[p.name] = v
    return NodeSettings(role=role, **values)

