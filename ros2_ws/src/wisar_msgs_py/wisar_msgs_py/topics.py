"""Topic names, QoS profiles, frame ids and node names of a ROS run: the one place they live.

Every node and tool takes its names and profiles from here, so a publisher and its subscribers
cannot disagree.  Vehicle topics are *relative* names: a vehicle node runs in its namespace
(``--ros-args -r __ns:=/uav_1``) and uses them as they are; nodes outside the namespace
(world, coordinator, monitors) use :func:`vehicle_topic`.  Global topics are absolute.

See ``docs/ros.md`` for the table of topics, types and QoS, and the lockstep protocol.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# ------------------------------------------------------------------------------- frames
#: Fixed frame of every position (ENU metres, LKP at the origin by default).
FRAME_MAP = 'map'


def vehicle_frame(name: str) -> str:
    """A vehicle's body frame (the frame of its NavSatFix): ``uav_1/base_link``."""
    return f'{name}/base_link'

# ------------------------------------------------------------------------------- nodes
WORLD_NODE = 'world'
COORDINATOR_NODE = 'coordinator'
#: The recorder of a run (``run_team.sh --record``): heartbeat ``/recorder/heartbeat``.
RECORDER_NODE = 'recorder'
MAP_NODE = 'wisar_map'  # the live map's bridge node (run_team.sh --web)
#: Namespace of the coordinator's own topics (its heartbeat).
COORDINATOR_NS = '/coordinator'

# ------------------------------------------------------------------------------- global topics
CLOCK = '/clock'
#: Terrain layers (nav_msgs/OccupancyGrid, latched).
OBSTACLES = '/world/obstacles'
TREE_COVER = '/world/tree_cover'
ELEVATION = '/world/elevation'
#: The ``map`` frame's origin (the LKP) on the earth, when the scenario is geo-referenced
#: (sensor_msgs/NavSatFix, latched).
ORIGIN = '/world/origin'
#: The elevation in metres (sensor_msgs/Image, 32FC1, the cells of the grids above; latched).
ELEVATION_M = '/world/elevation_m'
#: What the world publishes once, latched, when it starts (the last only when geo-referenced).
WORLD_LATCHED = (OBSTACLES, TREE_COVER, ELEVATION, ELEVATION_M, ORIGIN)
#: Ground truth of the targets for displays (geometry_msgs/PoseArray, true targets first).
TARGETS = '/world/targets'
#: Step records (std_msgs/String, one JSON object each).
OBSERVATIONS = '/world/observations'  # world -> every vehicle, one per step
REPORTS = '/search/reports'  # every vehicle -> coordinator (and the world without one)
COMMANDS = '/search/commands'  # coordinator -> every vehicle and the world, one per step
EVENTS = '/search/events'  # coordinator -> anyone (std_msgs/String JSON, one per event)
ISO_CURVES = '/search/iso_curves'  # visualization_msgs/MarkerArray
COORDINATOR_HEARTBEAT = COORDINATOR_NS + '/heartbeat'
WORLD_HEARTBEAT = '/world/heartbeat'
RECORDER_HEARTBEAT = '/' + RECORDER_NODE + '/heartbeat'
MAP_HEARTBEAT = '/' + MAP_NODE + '/heartbeat'

# ------------------------------------------------------------------------------- vehicle topics
# Relative names, resolved in the vehicle's namespace.
POSE = 'pose'  # geometry_msgs/PoseStamped, the vehicle's position at the step time
PATH = 'path'  # nav_msgs/Path, its remaining plan (per-pose stamps)
HEARTBEAT = 'heartbeat'  # diagnostic_msgs/DiagnosticStatus every heartbeat period
DETECTIONS = 'detections'  # world -> vehicle: what the sensor saw (nav_msgs/Odometry)
SIGHTINGS = 'sightings'  # vehicle -> coordinator: targets in its report (nav_msgs/Odometry)
PLAN = 'plan'  # coordinator -> vehicle: a commanded plan (nav_msgs/Path)
TARGET = 'target'  # coordinator -> vehicle: a commanded target estimate (nav_msgs/Odometry)
#: The vehicle on the earth beside its pose, when the scenario is geo-referenced
#: (sensor_msgs/NavSatFix, for map displays such as Foxglove's Map panel).
FIX = 'fix'

VEHICLE_TOPICS = (POSE, PATH, HEARTBEAT, DETECTIONS, SIGHTINGS, PLAN, TARGET, FIX)

_VEHICLE_RE = re.compile(r'^(uav|ugv)_([1-9][0-9]*)$')


def is_vehicle_name(name) -> bool:
    """True for ``uav_1``, ``ugv_12`` ... (1-based, no leading zeros)."""
    return isinstance(name, str) and _VEHICLE_RE.match(name) is not None


def vehicle_namespace(name: str) -> str:
    """``uav_1`` -> ``/uav_1``."""
    if not is_vehicle_name(name):
        raise ValueError(f'vehicle: expected a name like uav_1 or ugv_3, got {name!r}')
    return '/' + name


def vehicle_topic(name: str, topic: str) -> str:
    """Absolute name of a vehicle's topic: ``vehicle_topic('uav_1', POSE)`` -> ``/uav_1/pose``."""
    if topic not in VEHICLE_TOPICS:
        raise ValueError(f'topic: not a vehicle topic: {topic!r}')
    return f'{vehicle_namespace(name)}/{topic}'


def heartbeat_topic(name: str) -> str:
    """Heartbeat of a node by its name (a vehicle, ``coordinator`` or ``world``)."""
    if name == COORDINATOR_NODE:
        return COORDINATOR_HEARTBEAT
    if name == WORLD_NODE:
        return WORLD_HEARTBEAT
    if name == RECORDER_NODE:
        return RECORDER_HEARTBEAT
    if name == MAP_NODE:
        return MAP_HEARTBEAT
    return vehicle_topic(name, HEARTBEAT)


# ------------------------------------------------------------------------------- QoS
@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (this module stays importable without rclpy);
    :meth:`profile` gives the ``rclpy.qos.QoSProfile``.  History is always KEEP_LAST."""

    depth: int
    reliable: bool = True
    latched: bool = False  # TRANSIENT_LOCAL durability (else VOLATILE)

    def profile(self):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=(ReliabilityPolicy.RELIABLE if self.reliable
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if self.latched
                        else DurabilityPolicy.VOLATILE))


#: Maps and anything a latecomer must get (nav2 map_server's profile): both ends use it.
QOS_LATCHED = QosSpec(1, latched=True)
#: The step pipeline (records and their attachments).  Reliable, and deep enough that a
#: burst (a re-plan sends one plan per vehicle in the same step) never overwrites a sample
#: before it is taken.
QOS_STEP = QosSpec(100)
#: Reports: the latest of each vehicle is latched (writer depth 1), so that the world, which
#: listens to them only once the coordinator is lost, gets the report of the current step;
#: the reader keeps more.  In lockstep a vehicle never has two reports outstanding.
QOS_REPORTS_PUB = QosSpec(1, latched=True)
QOS_REPORTS_SUB = QosSpec(100, latched=True)
#: Pose streams and displays (RELIABLE, depth 10).
QOS_POSE = QosSpec(10)
#: Geo fixes of the vehicles: a pose stream.
QOS_FIX = QOS_POSE
#: The map frame's origin: latched, like the maps.
QOS_ORIGIN = QOS_LATCHED
#: The remaining plan of a vehicle: latched, so a display that starts late shows it.
QOS_PATH = QosSpec(1, latched=True)
#: Events: reliable and latched with a long history, so that a monitor or the supervisor
#: that connects late still receives the whole log of the run.
EVENTS_DEPTH = 1000
QOS_EVENTS = QosSpec(EVENTS_DEPTH, latched=True)
#: Iso-probability curves for RViz: the latest set, latched.
QOS_MARKERS = QosSpec(1, latched=True)
#: Heartbeats: reliable, depth 1 (only the latest matters; the watchdog notes arrivals).
QOS_HEARTBEAT = QosSpec(1)
#: /clock as rclpy's TimeSource subscribes to it (best effort, depth 1); the world publishes
#: it reliably, which is compatible.
QOS_CLOCK_SUB = QosSpec(1, reliable=False)
QOS_CLOCK_PUB = QosSpec(10)


def compatible(pub: QosSpec, sub: QosSpec) -> bool:
    """Whether a publisher with ``pub`` and a subscription with ``sub`` connect (rclpy's
    ``qos_check_compatible``; a warning counts as compatible)."""
    from rclpy.qos import QoSCompatibility, qos_check_compatible
    return qos_check_compatible(pub.profile(), sub.profile())[0] != QoSCompatibility.ERROR


# ------------------------------------------------------------------------------- the team's topics
@dataclass(frozen=True)
class TopicSpec:
    """One topic of a team: absolute name, message type (``pkg/msg/Type``), the QoS its
    publishers offer, and how many publishers it has in a full team."""

    name: str
    type: str
    qos: QosSpec
    publishers: int = 1


def team_topics(vehicles, *, geo: bool = False) -> tuple[TopicSpec, ...]:
    """Every topic the nodes of a team publish (docs/ros.md's table), for the team's
    ``vehicles`` (names, UAVs first) and, with ``geo`` (a geo-referenced scenario), the
    geographic ones: what a recorder subscribes to.  The recorder's own heartbeat is not
    among them."""
    odom, path, string = 'nav_msgs/msg/Odometry', 'nav_msgs/msg/Path', 'std_msgs/msg/String'
    grid, status = 'nav_msgs/msg/OccupancyGrid', 'diagnostic_msgs/msg/DiagnosticStatus'
    names = list(vehicles)
    out = [TopicSpec(CLOCK, 'rosgraph_msgs/msg/Clock', QOS_CLOCK_PUB),
           TopicSpec(OBSTACLES, grid, QOS_LATCHED),
           TopicSpec(TREE_COVER, grid, QOS_LATCHED),
           TopicSpec(ELEVATION, grid, QOS_LATCHED),
           TopicSpec(ELEVATION_M, 'sensor_msgs/msg/Image', QOS_LATCHED),
           TopicSpec(TARGETS, 'geometry_msgs/msg/PoseArray', QOS_POSE),
           TopicSpec(OBSERVATIONS, string, QOS_STEP),
           TopicSpec(REPORTS, string, QOS_REPORTS_PUB, publishers=len(names)),
           TopicSpec(COMMANDS, string, QOS_STEP),
           TopicSpec(EVENTS, string, QOS_EVENTS),
           TopicSpec(ISO_CURVES, 'visualization_msgs/msg/MarkerArray', QOS_MARKERS),
           TopicSpec(WORLD_HEARTBEAT, status, QOS_HEARTBEAT),
           TopicSpec(COORDINATOR_HEARTBEAT, status, QOS_HEARTBEAT)]
    per_vehicle = ((POSE, 'geometry_msgs/msg/PoseStamped', QOS_POSE),
                   (PATH, path, QOS_PATH),
                   (HEARTBEAT, status, QOS_HEARTBEAT),
                   (DETECTIONS, odom, QOS_STEP),
                   (SIGHTINGS, odom, QOS_STEP),
                   (PLAN, path, QOS_STEP),
                   (TARGET, odom, QOS_STEP))
    if geo:
        fix = 'sensor_msgs/msg/NavSatFix'
        out.append(TopicSpec(ORIGIN, fix, QOS_ORIGIN))
        per_vehicle += ((FIX, fix, QOS_FIX),)
    for n in names:
        out += [TopicSpec(vehicle_topic(n, t), typ, q) for t, typ, q in per_vehicle]
    return tuple(out)


# ------------------------------------------------------------------------------- liveness
#: Heartbeat period (s of steady wall time) and the silence after which a node is lost.
#: A SIGKILLed process lingers ~20 s in the Fast DDS graph, so liveness is decided by the
#: application heartbeat alone (Nav2 bond style).
HEARTBEAT_PERIOD_S = 0.2
HEARTBEAT_TIMEOUT_S = 1.5
#: A live vehicle whose report is this late (s of wall time) while it still beats is stuck in
#: a computation (lost, reason ``stalled``).  Far above any step's own work: a UAV's resume
#: re-plan takes well under a second.
STEP_TIMEOUT_S = 20.0
