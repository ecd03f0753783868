"""Conversions between the core's types and standard ROS 2 messages, and their validation.

Everything that crosses a process boundary in a ROS run is converted here, and nowhere else:

* times  <-> ``builtin_interfaces/Time`` (integer nanoseconds, rounded to the nearest);
* :class:`~wisar_msgs_py.types.Trajectory` <-> ``nav_msgs/Path`` with one stamp per pose;
* :class:`~wisar_msgs_py.mission.Sighting` / ``Identification`` <-> ``nav_msgs/Odometry``
  (pose: the target's estimated position; twist: its velocity, in ``map`` axes, so
  ``child_frame_id`` is ``map``; the pose's yaw is the heading, for displays);
* positions -> ``geometry_msgs/PoseStamped``;
* :class:`~wisar_msgs_py.terrain.Terrain` -> ``nav_msgs/OccupancyGrid`` layers;
* :class:`~wisar_coordinator.curves.IsoCurves` -> ``visualization_msgs/MarkerArray``;
* :class:`~wisar_msgs_py.types.Event` <-> ``std_msgs/String`` (one JSON object);
* ``map``-frame positions of a geo-referenced scenario <-> ``sensor_msgs/NavSatFix``
  (:class:`GeoFixer`);
* the step records (:class:`~wisar_msgs_py.mission.Observation`, ``Command``, ``Report``)
  <-> a *record* (``std_msgs/String`` JSON: the plain fields) plus *attachments*: every
  sighting or identification as a ``nav_msgs/Odometry`` and every plan as a ``nav_msgs/Path``,
  on typed topics, each stamped with the record's ``stamp``.  A record names its attachments
  by index (``{"@odom": 0}``, ``{"@path": 0}``) and says how many there are, so the receiver
  knows when it has all of them (:class:`Attachments`).

Decoding validates: a non-finite number, an unknown vehicle, a wrong frame, a malformed
record raise :class:`MessageError` with one line naming the field and the problem; nodes drop
such messages with a throttled warning.

This module imports message packages but never rclpy.
"""

from __future__ import annotations

import array
import dataclasses
import json
import math
from typing import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from sensor_msgs.msg import Image, NavSatFix, NavSatStatus
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from wisar_msgs_py.mission import Command, Identification, Observation, Report, Sighting
from wisar_msgs_py.topics import FRAME_MAP, is_vehicle_name
from wisar_msgs_py.types import Event, Trajectory


class MessageError(ValueError):
    """A message that cannot be used; the text is one line naming the field and the problem."""


# ============================================================================ time
_NS = 1_000_000_000


def stamp_ns(t_s: float) -> int:
    """Seconds -> integer nanoseconds (nearest)."""
    return int(round(float(t_s) * 1e9))


def to_stamp(t_s: float) -> Time:
    ns = stamp_ns(t_s)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def from_stamp(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# ============================================================================ validation
def _finite(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f'{where}: must be a number, got {type(v).__name__}')
    f = float(v)
    if not math.isfinite(f):
        raise MessageError(f'{where}: must be finite, got {f!r}')
    return f


def _xy(v, where: str) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise MessageError(f'{where}: must be [x, y], got {v!r}')
    return (_finite(v[0], f'{where}[0]'), _finite(v[1], f'{where}[1]'))


def _frame(header, where: str, frame_id: str = FRAME_MAP):
    if header.frame_id != frame_id:
        raise MessageError(f'{where}.header.frame_id: must be {frame_id!r}, '
                           f'got {header.frame_id!r}')


def check_vehicle(name, known: Iterable[str] | None, where: str = 'vehicle') -> str:
    """``name`` if it is a vehicle of the team ``known`` (any well-formed name if None)."""
    if not is_vehicle_name(name):
        raise MessageError(f'{where}: not a vehicle name: {name!r}')
    if known is not None and name not in known:
        raise MessageError(f'{where}: unknown vehicle {name!r}')
    return name


# ============================================================================ poses
def yaw_quaternion(yaw_rad: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2.0), w=math.cos(yaw_rad / 2.0))


def quaternion_yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_stamped(xy, t_s: float, *, heading_rad: float | None = None, z_m: float = 0.0,
                 frame_id: str = FRAME_MAP) -> PoseStamped:
    """A position (and heading) as ``geometry_msgs/PoseStamped``."""
    msg = PoseStamped()
    msg.header.stamp = to_stamp(t_s)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(x=float(xy[0]), y=float(xy[1]), z=float(z_m))
    msg.pose.orientation = yaw_quaternion(heading_rad or 0.0)
    return msg


def pose_xy(msg: PoseStamped, where: str = 'pose') -> tuple[float, float]:
    """``(x, y)`` of a ``PoseStamped`` in ``map`` (MessageError otherwise)."""
    _frame(msg.header, where)
    p = msg.pose.position
    return (_finite(p.x, f'{where}.pose.position.x'), _finite(p.y, f'{where}.pose.position.y'))


def heading(a, b) -> float | None:
    """Heading (rad) from ``a`` to ``b``, None when they coincide."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    if dx == 0.0 and dy == 0.0:
        return None
    return math.atan2(dy, dx)


# ============================================================================ trajectories
def trajectory_to_path(traj: Trajectory, *, stamp_s: float | None = None, z_m: float = 0.0,
                       frame_id: str = FRAME_MAP) -> Path:
    """A Trajectory as ``nav_msgs/Path``: pose ``i`` at ``xy[i]``, stamped ``t[i]``, facing
    the next pose.  The Path's own stamp is ``stamp_s`` (default the first pose's)."""
    ns = np.round(traj.t * 1e9).astype(np.int64)
    secs = (ns // _NS).tolist()
    nsecs = (ns % _NS).tolist()
    xs = traj.xy[:, 0].tolist()
    ys = traj.xy[:, 1].tolist()
    n = len(xs)
    if n > 1:
        yaws = np.arctan2(np.diff(traj.xy[:, 1]), np.diff(traj.xy[:, 0]))
        yaws = np.append(yaws, yaws[-1])
    else:
        yaws = np.zeros(1)
    qz = np.sin(yaws / 2.0).tolist()
    qw = np.cos(yaws / 2.0).tolist()
    poses = []
    for i in range(n):
        p = PoseStamped()
        h = p.header
        h.stamp.sec = secs[i]
        h.stamp.nanosec = nsecs[i]
        h.frame_id = frame_id
        pos = p.pose.position
        pos.x = xs[i]
        pos.y = ys[i]
        pos.z = z_m
        o = p.pose.orientation
        o.z = qz[i]
        o.w = qw[i]
        poses.append(p)
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = to_stamp(traj.t_start if stamp_s is None else stamp_s)
    msg.poses = poses
    return msg


def path_to_trajectory(msg: Path, where: str = 'path') -> Trajectory:
    """A ``nav_msgs/Path`` with per-pose stamps as a Trajectory (MessageError if it is empty,
    not in ``map``, has a non-finite coordinate or times that do not increase)."""
    _frame(msg.header, where)
    n = len(msg.poses)
    if n == 0:
        raise MessageError(f'{where}.poses: empty')
    t = np.empty(n)
    xy = np.empty((n, 2))
    for i, p in enumerate(msg.poses):
        if p.header.frame_id not in ('', FRAME_MAP):
            raise MessageError(f'{where}.poses[{i}].header.frame_id: must be {FRAME_MAP!r}, '
                               f'got {p.header.frame_id!r}')
        st = p.header.stamp
        t[i] = st.sec * _NS + st.nanosec
        pos = p.pose.position
        xy[i, 0] = pos.x
        xy[i, 1] = pos.y
    t *= 1e-9
    if not np.all(np.isfinite(xy)):
        i = int(np.flatnonzero(~np.isfinite(xy).all(axis=1))[0])
        raise MessageError(f'{where}.poses[{i}].pose.position: must be finite')
    if n > 1 and np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise MessageError(f'{where}.poses[{i}].header.stamp: times must increase')
    return Trajectory(t, xy)


# ============================================================================ targets
def sighting_to_odometry(s, stamp_s: float, *, frame_id: str = FRAME_MAP) -> Odometry:
    """A Sighting (or an Identification, velocity zero) as ``nav_msgs/Odometry``: pose the
    target's position, twist its velocity in ``map`` axes (``child_frame_id`` ``map``), yaw
    the heading of the velocity."""
    msg = Odometry()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = frame_id
    x, y = s.position
    vx, vy = getattr(s, 'velocity', (0.0, 0.0))
    msg.pose.pose.position = Point(x=float(x), y=float(y), z=0.0)
    msg.pose.pose.orientation = yaw_quaternion(math.atan2(vy, vx) if (vx or vy) else 0.0)
    lin = msg.twist.twist.linear
    lin.x = float(vx)
    lin.y = float(vy)
    return msg


def odometry_to_sighting(msg: Odometry, where: str = 'odometry') -> Sighting:
    _frame(msg.header, where)
    if msg.child_frame_id != FRAME_MAP:
        raise MessageError(f'{where}.child_frame_id: must be {FRAME_MAP!r} (twist in map '
                           f'axes), got {msg.child_frame_id!r}')
    p = msg.pose.pose.position
    v = msg.twist.twist.linear
    return Sighting((_finite(p.x, f'{where}.pose.pose.position.x'),
                     _finite(p.y, f'{where}.pose.pose.position.y')),
                    (_finite(v.x, f'{where}.twist.twist.linear.x'),
                     _finite(v.y, f'{where}.twist.twist.linear.y')))


# ============================================================================ step records
@dataclasses.dataclass
class Encoded:
    """A step record ready to publish: ``record`` (a JSON-able dict with ``stamp_ns``) and its
    attachments (Odometry and Path messages stamped ``stamp_ns``), per vehicle for a batch."""

    record: dict
    odoms: dict = dataclasses.field(default_factory=dict)  # vehicle -> [Odometry]
    paths: dict = dataclasses.field(default_factory=dict)  # vehicle -> [Path]

    def to_string(self) -> String:
        return String(data=dumps(self.record))


def dumps(record: dict) -> str:
    """JSON text of a record (NaN refused: the sender must never produce it)."""
    return json.dumps(record, separators=(',', ':'), allow_nan=False)


def _reject_constant(name):
    raise MessageError(f'record: non-finite number {name}')


def loads(text: str, where: str = 'record') -> dict:
    """Parse a record (MessageError for bad JSON, NaN/Infinity or anything but an object)."""
    try:
        d = json.loads(text, parse_constant=_reject_constant)
    except MessageError:
        raise
    except ValueError as exc:
        raise MessageError(f'{where}: not valid JSON ({exc})') from None
    if not isinstance(d, dict):
        raise MessageError(f'{where}: must be a JSON object, got {type(d).__name__}')
    return d


class _Packer:
    """Turns a record's fields into JSON, moving sightings and plans into attachments."""

    def __init__(self, stamp_s: float):
        self.stamp_s = stamp_s
        self.odoms: list = []
        self.paths: list = []

    def value(self, v):
        if isinstance(v, Sighting):
            self.odoms.append(sighting_to_odometry(v, self.stamp_s))
            return {'@odom': len(self.odoms) - 1}
        if isinstance(v, Identification):
            self.odoms.append(sighting_to_odometry(v, self.stamp_s))
            return {'@odom': len(self.odoms) - 1, 'sought': bool(v.sought)}
        if isinstance(v, Trajectory):
            self.paths.append(trajectory_to_path(v, stamp_s=self.stamp_s))
            return {'@path': len(self.paths) - 1}
        if isinstance(v, (list, tuple, np.ndarray)):
            return [self.value(x) for x in v]
        if isinstance(v, dict):
            return {str(k): self.value(x) for k, x in v.items()}
        if isinstance(v, (bool, np.bool_)):
            return bool(v)
        if isinstance(v, (int, np.integer)):
            return int(v)
        if isinstance(v, (float, np.floating)):
            return float(v)
        if v is None or isinstance(v, str):
            return v
        raise TypeError(f'cannot encode {type(v).__name__} in a step record')

    def fields(self, obj, skip=()) -> dict:
        return {f.name: self.value(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.name not in skip}


class _Unpacker:
    """The inverse of :class:`_Packer`, validating as it goes."""

    def __init__(self, odoms: Sequence, paths: Sequence, where: str):
        self.odoms = odoms
        self.paths = paths
        self.where = where

    def value(self, v, where: str, *, tuples=True):
        if isinstance(v, dict):
            if '@odom' in v:
                i = v['@odom']
                if not isinstance(i, int) or not 0 <= i < len(self.odoms):
                    raise MessageError(f'{where}: no attachment {i!r}')
                s = odometry_to_sighting(self.odoms[i], f'{self.where} odometry[{i}]')
                if 'sought' in v:
                    if not isinstance(v['sought'], bool):
                        raise MessageError(f'{where}.sought: must be true or false')
                    return Identification(s.position, v['sought'])
                return s
            if '@path' in v:
                i = v['@path']
                if not isinstance(i, int) or not 0 <= i < len(self.paths):
                    raise MessageError(f'{where}: no attachment {i!r}')
                return path_to_trajectory(self.paths[i], f'{self.where} path[{i}]')
            return {k: self.value(x, f'{where}.{k}', tuples=False) for k, x in v.items()}
        if isinstance(v, list):
            out = [self.value(x, f'{where}[{i}]', tuples=tuples) for i, x in enumerate(v)]
            return tuple(out) if tuples else out
        if isinstance(v, float) and not math.isfinite(v):
            raise MessageError(f'{where}: must be finite, got {v!r}')
        return v

    def build(self, cls, d: dict, where: str, known_vehicles):
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {}
        for k, v in d.items():
            if k not in names:
                raise MessageError(f'{where}.{k}: unknown field for {cls.__name__}')
            kwargs[k] = self.value(v, f'{where}.{k}')
        check_vehicle(kwargs.get('vehicle'), known_vehicles, f'{where}.vehicle')
        k = kwargs.get('k')
        if isinstance(k, bool) or not isinstance(k, int):
            raise MessageError(f'{where}.k: must be a whole number, got {k!r}')
        if 't' in kwargs:
            kwargs['t'] = _finite(kwargs['t'], f'{where}.t')
        for key in ('position', 'next_position'):
            if key in kwargs:
                kwargs[key] = _xy(kwargs[key], f'{where}.{key}')
        if 'uav' in kwargs and kwargs['uav'] is not None:
            check_vehicle(kwargs['uav'], known_vehicles, f'{where}.uav')
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:
            raise MessageError(f'{where}: {exc}') from None


def _header(kind: str, stamp_s: float) -> dict:
    return {'type': kind, 'stamp_ns': stamp_ns(stamp_s)}


def _check_header(d: dict, kind: str, where: str) -> int:
    if d.get('type') != kind:
        raise MessageError(f'{where}.type: must be {kind!r}, got {d.get("type")!r}')
    ns = d.get('stamp_ns')
    if isinstance(ns, bool) or not isinstance(ns, int):
        raise MessageError(f'{where}.stamp_ns: must be a whole number, got {ns!r}')
    return ns


def _counts(d: dict, where: str) -> tuple[int, int]:
    n = d.get('n_odom', 0), d.get('n_path', 0)
    for key, v in zip(('n_odom', 'n_path'), n):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise MessageError(f'{where}.{key}: must be a count, got {v!r}')
    return n


# --- observations (world -> every vehicle, one batch per step) ----------------------------
def encode_observations(k: int, t_s: float, observations) -> Encoded:
    """The observations of step ``k`` (``{vehicle: Observation}``) as one record, stamped
    ``t_s`` (the step at which the vehicles act on them); each vehicle's sightings and
    identifications go to its own attachment list (``<vehicle>/detections``)."""
    rec = _header('observations', t_s)
    rec.update({'k': int(k), 't': float(t_s), 'obs': {}})
    out = Encoded(rec)
    for name, obs in observations.items():
        pk = _Packer(t_s)
        d = pk.fields(obs, skip=('vehicle', 'k', 't'))
        d['n_odom'] = len(pk.odoms)
        rec['obs'][name] = d
        out.odoms[name] = pk.odoms
    return out


@dataclasses.dataclass
class ObservationBatch:
    k: int
    t: float
    stamp_ns: int
    obs: dict  # vehicle -> encoded fields (with n_odom)

    def n_odom(self, vehicle: str) -> int:
        return self.obs[vehicle]['n_odom']


def parse_observations(d: dict, known_vehicles=None) -> ObservationBatch:
    where = 'observations'
    ns = _check_header(d, 'observations', where)
    k = d.get('k')
    if isinstance(k, bool) or not isinstance(k, int) or k < 0:
        raise MessageError(f'{where}.k: must be a whole number >= 0, got {k!r}')
    t = _finite(d.get('t'), f'{where}.t')
    obs = d.get('obs')
    if not isinstance(obs, dict):
        raise MessageError(f'{where}.obs: must be an object')
    for name, o in obs.items():
        check_vehicle(name, known_vehicles, f'{where}.obs')
        if not isinstance(o, dict):
            raise MessageError(f'{where}.obs.{name}: must be an object')
        _counts(o, f'{where}.obs.{name}')
    return ObservationBatch(k, t, ns, obs)


def decode_observation_for(batch: ObservationBatch, vehicle: str, odoms: Sequence,
                           known_vehicles=None) -> Observation:
    where = f'observations.obs.{vehicle}'
    fields = {k: v for k, v in batch.obs[vehicle].items() if k not in ('n_odom', 'n_path')}
    fields.update(vehicle=vehicle, k=batch.k, t=batch.t)
    return _Unpacker(odoms, (), where).build(Observation, fields, where, known_vehicles)


# --- reports (one vehicle -> world and coordinator) -----------------------------------------
def encode_report(rep: Report) -> Encoded:
    """Stamp: the report's time."""
    pk = _Packer(rep.t)
    rec = _header('report', rep.t)
    rec.update(pk.fields(rep))
    rec['n_odom'] = len(pk.odoms)
    return Encoded(rec, {rep.vehicle: pk.odoms})


def decode_report(d: dict, odoms: Sequence, known_vehicles=None) -> Report:
    where = 'report'
    _check_header(d, 'report', where)
    fields = {k: v for k, v in d.items() if k not in ('type', 'stamp_ns', 'n_odom', 'n_path')}
    return _Unpacker(odoms, (), where).build(Report, fields, where, known_vehicles)


# --- command batches (coordinator -> every vehicle, one per step) ---------------------------
def encode_commands(k: int, t_s: float, stamp_s: float, commands: Sequence[Command], *,
                    done: bool = False, lost: Sequence[str] = (), positions=None) -> Encoded:
    """The batch of commands issued at step ``k`` (``-1``: the initial plans) at time ``t_s``,
    stamped ``stamp_s``: the time of the step at which the vehicles act on them.  Each
    vehicle's sightings and plans go to its own attachment lists.  ``positions``: the next
    positions the vehicles reported at step ``k`` (``{vehicle: (x, y)}``), which the world
    moves them to; ``lost``: every vehicle declared lost so far."""
    rec = _header('commands', stamp_s)
    rec.update({'k': int(k), 't': float(t_s), 'done': bool(done), 'lost': list(lost),
                'positions': {n: [float(p[0]), float(p[1])]
                              for n, p in (positions or {}).items()},
                'commands': [], 'attach': {}})
    packers: dict[str, _Packer] = {}
    for c in commands:
        pk = packers.setdefault(c.vehicle, _Packer(stamp_s))
        rec['commands'].append(pk.fields(c))
    out = Encoded(rec)
    for name, pk in packers.items():
        rec['attach'][name] = [len(pk.odoms), len(pk.paths)]
        out.odoms[name] = pk.odoms
        out.paths[name] = pk.paths
    return out


@dataclasses.dataclass
class CommandBatch:
    k: int
    t: float
    stamp_ns: int
    done: bool
    lost: tuple
    commands: dict  # vehicle -> [Command] in issue order
    attach: dict  # vehicle -> (n_odom, n_path)
    positions: dict  # vehicle -> (x, y) reported next positions


def parse_commands(d: dict, known_vehicles=None) -> CommandBatch:
    """The batch's plain part (commands still encoded; see :func:`decode_commands_for`)."""
    where = 'commands'
    ns = _check_header(d, 'commands', where)
    k = d.get('k')
    if isinstance(k, bool) or not isinstance(k, int) or k < -1:
        raise MessageError(f'{where}.k: must be a whole number >= -1, got {k!r}')
    t = _finite(d.get('t'), f'{where}.t')
    lost = d.get('lost', [])
    if not isinstance(lost, list):
        raise MessageError(f'{where}.lost: must be a list')
    for i, n in enumerate(lost):
        check_vehicle(n, known_vehicles, f'{where}.lost[{i}]')
    cmds = d.get('commands', [])
    if not isinstance(cmds, list):
        raise MessageError(f'{where}.commands: must be a list')
    by: dict = {}
    for i, c in enumerate(cmds):
        if not isinstance(c, dict):
            raise MessageError(f'{where}.commands[{i}]: must be an object')
        check_vehicle(c.get('vehicle'), known_vehicles, f'{where}.commands[{i}].vehicle')
        by.setdefault(c['vehicle'], []).append(c)
    attach = d.get('attach', {})
    if not isinstance(attach, dict):
        raise MessageError(f'{where}.attach: must be an object')
    att = {}
    for n, v in attach.items():
        check_vehicle(n, known_vehicles, f'{where}.attach')
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v)):
            raise MessageError(f'{where}.attach.{n}: must be [n_odom, n_path]')
        att[n] = tuple(v)
    pos = d.get('positions', {})
    if not isinstance(pos, dict):
        raise MessageError(f'{where}.positions: must be an object')
    positions = {}
    for n, p in pos.items():
        check_vehicle(n, known_vehicles, f'{where}.positions')
        positions[n] = _xy(p, f'{where}.positions.{n}')
    return CommandBatch(k, t, ns, bool(d.get('done', False)), tuple(lost), by, att, positions)


def decode_commands_for(batch: CommandBatch, vehicle: str, odoms: Sequence, paths: Sequence,
                        known_vehicles=None) -> list[Command]:
    """The commands of ``batch`` for ``vehicle``, with its attachments."""
    up = _Unpacker(odoms, paths, f'commands[{vehicle}]')
    return [up.build(Command, c, f'commands[{vehicle}][{i}]', known_vehicles)
            for i, c in enumerate(batch.commands.get(vehicle, ()))]


class Attachments:
    """Attachment messages of one topic, kept by header stamp in arrival order until their
    record takes them (reliable topics keep one writer's order).  ``check``: the decoder of
    the topic's messages, run on arrival, so that a malformed one (NaN, another frame) is
    refused there (:meth:`add` raises MessageError) and can never take the place of the
    record's own attachment."""

    def __init__(self, check=None):
        self._by: dict[int, list] = {}
        self._check = check

    def add(self, msg) -> int:
        if self._check is not None:
            self._check(msg)
        ns = stamp_to_ns(msg.header.stamp)
        self._by.setdefault(ns, []).append(msg)
        return ns

    def count(self, ns: int) -> int:
        return len(self._by.get(ns, ()))

    def take(self, ns: int, n: int):
        """The ``n`` messages stamped ``ns`` (removed), or None while fewer have arrived."""
        if n == 0:
            return []
        have = self._by.get(ns)
        if have is None or len(have) < n:
            return None
        out = have[:n]
        rest = have[n:]
        if rest:
            self._by[ns] = rest
        else:
            del self._by[ns]
        return out

    def drop_before(self, ns: int) -> int:
        """Forget messages stamped before ``ns``; returns how many were dropped."""
        old = [k for k in self._by if k < ns]
        n = sum(len(self._by.pop(k)) for k in old)
        return n

    def __len__(self):
        return sum(len(v) for v in self._by.values())


# ============================================================================ events
def event_to_string(ev: Event) -> String:
    d = ev.to_dict()
    return String(data=json.dumps(d, separators=(', ', ': '), allow_nan=False))


def string_to_event(msg: String, known_vehicles=None) -> Event:
    """An event of ``/search/events`` (MessageError for bad JSON, an unknown type, a time
    that is not finite, or a ``uav``/``ugv``/``vehicle``/``vehicles`` field naming a vehicle
    outside ``known_vehicles``)."""
    d = loads(msg.data, 'event')
    try:
        ev = Event.from_dict(d)
    except (KeyError, ValueError, TypeError) as exc:
        raise MessageError(f'event: {exc}') from None
    for key in ('uav', 'ugv', 'vehicle'):
        if ev.fields.get(key) is not None:
            check_vehicle(ev.fields[key], known_vehicles, f'event.{key}')
    names = ev.fields.get('vehicles', [])
    if not isinstance(names, list):
        raise MessageError('event.vehicles: must be a list')
    for i, n in enumerate(names):
        check_vehicle(n, known_vehicles, f'event.vehicles[{i}]')
    return ev


# ============================================================================ heartbeat
def heartbeat(name: str, state: str, *, ready: bool, k: int | None = None,
              busy: bool = False, hardware_id: str = '', inputs: str = '') -> DiagnosticStatus:
    """A node's heartbeat: ``level`` OK when ready, WARN otherwise; ``message`` its state
    (``starting``, ``ready``, ``running``, ``failsafe``, ``world_silent``, ``done``);
    ``values``: ``ready``, ``k`` (the last step it ran) and ``busy`` (inside a long
    computation: a re-plan, or construction); and ``inputs`` for a vehicle whose team-wide
    subscriptions are another's (vehicles sharing a process: the name of the one holding
    them), so that the world knows how many readers of its observations to wait for."""
    msg = DiagnosticStatus()
    msg.level = DiagnosticStatus.OK if ready else DiagnosticStatus.WARN
    msg.name = name
    msg.message = state
    msg.hardware_id = hardware_id or name
    msg.values = [KeyValue(key='ready', value='true' if ready else 'false'),
                  KeyValue(key='k', value='' if k is None else str(int(k))),
                  KeyValue(key='busy', value='true' if busy else 'false')]
    if inputs and inputs != name:
        msg.values.append(KeyValue(key='inputs', value=inputs))
    return msg


def heartbeat_info(msg: DiagnosticStatus, expect_name: str | None = None,
                   where: str = 'heartbeat') -> dict:
    """The fields of a heartbeat (MessageError for one that is not a node's heartbeat:
    another ``name`` than ``expect_name``, a ``ready`` or ``busy`` that is not true/false,
    a ``k`` that is not a whole number)."""
    if expect_name is not None and msg.name != expect_name:
        raise MessageError(f'{where}.name: must be {expect_name!r}, got {msg.name!r}')
    vals = {kv.key: kv.value for kv in msg.values}
    for key in ('ready', 'busy'):
        if vals.get(key, 'false') not in ('true', 'false'):
            raise MessageError(f'{where}.values.{key}: must be true or false, '
                               f'got {vals[key]!r}')
    k = vals.get('k', '')
    if k and not (k.lstrip('-').isdigit() and len(k) < 19):
        raise MessageError(f'{where}.values.k: must be a whole number, got {k!r}')
    if 'inputs' in vals and not is_vehicle_name(vals['inputs']):
        raise MessageError(f'{where}.values.inputs: must be a vehicle name, '
                           f'got {vals["inputs"]!r}')
    return {'name': msg.name, 'state': msg.message, 'ready': vals.get('ready') == 'true',
            'k': int(k) if k else None, 'busy': vals.get('busy') == 'true',
            'inputs': vals.get('inputs') or msg.name}


# ============================================================================ terrain
def _grid(values: np.ndarray, terrain, stamp_s: float, frame_id: str,
          z_m: float = 0.0) -> OccupancyGrid:
    ny, nx = terrain.shape
    msg = OccupancyGrid()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    info = msg.info
    info.map_load_time = to_stamp(stamp_s)
    info.resolution = float(terrain.resolution_m)
    info.width = int(nx)
    info.height = int(ny)
    info.origin.position = Point(x=float(terrain.origin_xy[0]), y=float(terrain.origin_xy[1]),
                                 z=float(z_m))
    info.origin.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    msg.data = array.array('b', np.ascontiguousarray(values, dtype=np.int8).tobytes())
    return msg


def terrain_to_grids(terrain, *, stamp_s: float = 0.0,
                     frame_id: str = FRAME_MAP) -> dict[str, OccupancyGrid]:
    """The terrain as three ``nav_msgs/OccupancyGrid`` layers (row 0 the southern edge,
    origin the south-west corner, as the Terrain's own grid):

    * ``obstacles``: 100 impassable, 0 free;
    * ``tree_cover``: 100 under trees (hidden from the air), 0 open;
    * ``elevation``: 0..100, linear from the lowest to the highest cell, for displays; the
      lowest elevation (m) is the origin's ``z``.  The metres themselves go beside it as
      an image (:func:`elevation_to_image`).
    """
    e = terrain.elevation_m
    lo, hi = float(e.min()), float(e.max())
    span = hi - lo
    elev = np.zeros(e.shape) if span == 0 else np.rint((e - lo) / span * 100.0)
    return {
        'obstacles': _grid(np.where(terrain.obstacles, 100, 0), terrain, stamp_s, frame_id),
        'tree_cover': _grid(np.where(terrain.trees, 100, 0), terrain, stamp_s, frame_id),
        'elevation': _grid(elev, terrain, stamp_s, frame_id, z_m=lo),
    }


#: Encoding of the elevation image: one little-endian float32 per cell, metres.
ELEVATION_ENCODING = '32FC1'


def elevation_to_image(terrain, *, stamp_s: float = 0.0, frame_id: str = FRAME_MAP) -> Image:
    """The terrain's elevation in metres as ``sensor_msgs/Image`` (``32FC1``): ``height``
    rows by ``width`` columns, the same cells in the same order as the OccupancyGrid layers
    (row 0 the southern edge, column 0 the western; the grid's ``info`` gives the origin and
    resolution), ``step`` = 4 x width bytes, little-endian.  float32 keeps any elevation on
    Earth to better than 1 mm."""
    e = np.ascontiguousarray(terrain.elevation_m, dtype='<f4')
    msg = Image()
    msg.header.stamp = to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.height, msg.width = (int(n) for n in e.shape)
    msg.encoding = ELEVATION_ENCODING
    msg.is_bigendian = 0
    msg.step = 4 * msg.width
    msg.data = array.array('B', e.tobytes())
    return msg


def image_to_elevation(msg: Image, where: str = 'elevation') -> np.ndarray:
    """The elevation (m) of an :func:`elevation_to_image` message, shape ``(height, width)``
    (MessageError naming the field when the layout is not that one)."""
    if msg.encoding != ELEVATION_ENCODING:
        raise MessageError(f'{where}.encoding: must be {ELEVATION_ENCODING}, '
                           f'got {msg.encoding!r}')
    h, w = int(msg.height), int(msg.width)
    if int(msg.step) != 4 * w:
        raise MessageError(f'{where}.step: must be {4 * w} (4 x width), got {msg.step}')
    data = bytes(memoryview(msg.data)) if isinstance(msg.data, array.array) else bytes(msg.data)
    if len(data) != 4 * w * h:
        raise MessageError(f'{where}.data: {len(data)} bytes for {w} x {h} float32')
    e = np.frombuffer(data, dtype='>f4' if msg.is_bigendian else '<f4').reshape(h, w)
    if not np.isfinite(e).all():
        raise MessageError(f'{where}.data: not finite')
    return e.astype(float)


def grid_to_array(msg: OccupancyGrid, where: str = 'grid'):
    """``(values (height, width) int8, origin_xy, resolution_m)`` of an OccupancyGrid."""
    w, h = int(msg.info.width), int(msg.info.height)
    data = np.frombuffer(bytes(memoryview(msg.data)) if isinstance(msg.data, array.array)
                         else np.asarray(msg.data, np.int8).tobytes(), dtype=np.int8)
    if data.size != w * h:
        raise MessageError(f'{where}.data: {data.size} cells for {w} x {h}')
    o = msg.info.origin.position
    return data.reshape(h, w), (o.x, o.y), float(msg.info.resolution)


# ============================================================================ displays
def targets_to_pose_array(xy, t_s: float, frame_id: str = FRAME_MAP) -> PoseArray:
    """Target positions ``(T, 2)`` as ``geometry_msgs/PoseArray``."""
    msg = PoseArray()
    msg.header.stamp = to_stamp(t_s)
    msg.header.frame_id = frame_id
    poses = []
    for x, y in np.asarray(xy, float).reshape(-1, 2).tolist():
        p = Pose()
        p.position.x = x
        p.position.y = y
        p.orientation.w = 1.0
        poses.append(p)
    msg.poses = poses
    return msg


def _pct_colour(p: float) -> ColorRGBA:
    f = min(max(p / 100.0, 0.0), 1.0)
    return ColorRGBA(r=float(f), g=float(0.3 + 0.4 * (1 - abs(2 * f - 1))), b=float(1 - f),
                     a=0.8)


def curves_to_markers(curves, t_s: float, percentiles: Sequence[float], *,
                      n_points: int = 180, width_m: float = 10.0, ns: str = 'iso_curves',
                      frame_id: str = FRAME_MAP) -> MarkerArray:
    """The ``percentiles`` curves of an IsoCurves at time ``t_s`` as closed LINE_STRIP
    markers (id = index, so a new set replaces the last one in RViz)."""
    th = 2.0 * math.pi * np.arange(n_points + 1) / n_points
    out = MarkerArray()
    stamp = to_stamp(t_s)
    markers = []
    for i, p in enumerate(percentiles):
        pts = curves.point(th, t_s, float(p))
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns = ns
        m.id = i
        m.type = Marker.LINE_STRIP
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = float(width_m)
        m.color = _pct_colour(float(p))
        m.text = f'{float(p):g}%'
        m.points = [Point(x=x, y=y, z=0.0) for x, y in pts.tolist()]
        markers.append(m)
    out.markers = markers
    return out


# ============================================================================ the earth
class GeoFixer:
    """``sensor_msgs/NavSatFix`` of ``map``-frame positions of a geo-referenced scenario.

    ``origin``: the scenario's :class:`~wisar_msgs_py.geo.GeoOrigin`; ``terrain``: its
    terrain (for the altitude; None: flat at 0 m); ``altitude_m``: a UAV's flight altitude
    above ``home_xy`` (its take-off point), None for a ground vehicle, whose altitude is the
    ground's.  The altitude is in the elevation raster's vertical datum (usually mean sea
    level), not above the WGS84 ellipsoid as NavSatFix asks: the difference, the geoid
    height, is tens of metres and map displays do not use it.  The status is a GPS fix and
    the covariance unknown (a simulated vehicle knows its position exactly)."""

    def __init__(self, origin, frame_id: str, *, terrain=None, altitude_m=None,
                 home_xy=(0.0, 0.0)):
        self.proj = origin.projection()
        self.frame_id = frame_id
        self.terrain = terrain
        self.altitude_m = altitude_m
        self.home_ground_m = self._ground(home_xy)

    def _ground(self, xy) -> float:
        return 0.0 if self.terrain is None else float(self.terrain.elevation(np.asarray(xy)))

    def fix(self, xy, t_s: float) -> NavSatFix:
        x, y = _xy(xy, 'position')
        lon, lat = self.proj.to_lonlat(x, y)
        alt = (self._ground((x, y)) if self.altitude_m is None
               else self.home_ground_m + float(self.altitude_m))
        msg = NavSatFix()
        msg.header.stamp = to_stamp(t_s)
        msg.header.frame_id = self.frame_id
        msg.status.status = NavSatStatus.STATUS_FIX
        msg.status.service = NavSatStatus.SERVICE_GPS
        msg.latitude = float(lat)
        msg.longitude = float(lon)
        msg.altitude = alt
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
        return msg

    def position(self, msg: NavSatFix, where: str = 'fix') -> tuple[float, float]:
        """The ``map``-frame position of a NavSatFix (validated)."""
        lat = _finite(msg.latitude, f'{where}.latitude')
        lon = _finite(msg.longitude, f'{where}.longitude')
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise MessageError(f'{where}: ({lat:g}, {lon:g}) is not a latitude/longitude')
        if msg.status.status < NavSatStatus.STATUS_FIX:
            raise MessageError(f'{where}.status: no fix ({msg.status.status})')
        x, y = self.proj.to_map(lon, lat)
        return float(x), float(y)


def origin_fix(origin, terrain=None, *, stamp_s: float = 0.0) -> NavSatFix:
    """The ``map`` frame's origin (the LKP) as a NavSatFix in the ``map`` frame, at the
    ground's elevation there."""
    return GeoFixer(origin, FRAME_MAP, terrain=terrain).fix((0.0, 0.0), stamp_s)
