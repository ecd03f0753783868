"""rosbag2 bags with MCAP storage (the Jazzy default): writing and reading, without rclpy.

A bag is a directory holding ``metadata.yaml`` (``rosbag2_bagfile_information``, version 9:
storage ``mcap``, relative file paths, per-topic metadata with the offered QoS profiles and
message counts, start time and duration) and one MCAP file, ``<directory name>_0.mcap``.  In
the MCAP file the profile is ``ros2``, every channel's messages are CDR (the bytes rclpy puts
on the wire), every schema is ``ros2msg``: the message's ``.msg`` text followed by each type
it depends on, each after a line of 80 ``=`` and a line ``MSG: pkg/Type``, the way rosbag2
writes it.  The MCAP records come from the ``mcap`` package.  Messages are read back as the
installed message classes (``rclpy.serialization``: the objects a live subscription gives),
or, for a type that is not installed, with ``mcap_ros2``'s decoder, which builds them from
the schema in the file as Foxglove does.

:class:`BagWriter` is what the recorder node (:mod:`wisar_sim.recorder_node`) writes with;
:class:`Bag` reads a bag for the replay (``replay.sh --bag``) and the map (``watch.sh --bag``).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROS_DISTRO = 'jazzy'
#: rosbag2's metadata version in Jazzy (QoS profiles as YAML lists with names for enums).
METADATA_VERSION = 9
SEPARATOR = '=' * 80
LIBRARY = 'wisar_sim recorder'


class BagError(ValueError):
    """A bag that cannot be read or written; the text is one line."""


# ============================================================================ definitions
def _share_dirs(package: str):
    """Where an installed ROS package's ``share`` directory can be: the ament index of each
    prefix of ``AMENT_PREFIX_PATH`` (a ROS install, a colcon workspace), then this Python
    environment's prefix (the ROS wheels install their ament index there)."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        if marker.exists():
            yield Path(prefix) / 'share' / package


def _msg_file_text(type_name: str) -> str:
    pkg, _, name = type_name.partition('/')
    name = name.rpartition('/')[2]
    for share in _share_dirs(pkg):
        f = share / 'msg' / f'{name}.msg'
        if f.is_file():
            return f.read_text()
    raise BagError(f'{type_name}: no .msg definition found (package {pkg} is not installed)')


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema of ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``): its
    ``.msg`` text, then every type it depends on, depth first (each once), each after the
    80-character ``=`` line and ``MSG: pkg/Type``.  The ``.msg`` files are parsed with
    rosidl_adapter, the reference parser of ROS interface files."""
    from rosidl_adapter.parser import parse_message_string

    seen: set[str] = set()

    def deps(full: str) -> tuple[str, list[str]]:
        pkg, _, rest = full.partition('/')
        name = rest.rpartition('/')[2]
        text = _msg_file_text(full)
        spec = parse_message_string(pkg, name, text)
        out = set()
        for f in spec.fields:
            if not f.type.is_primitive_type():
                out.add(f'{f.type.pkg_name}/{f.type.type}')
        return text, sorted(out)

    def append(full: str) -> str:
        text, children = deps(full)
        for child in children:
            if child not in seen:
                seen.add(child)
                text += f'\n{SEPARATOR}\nMSG: {child}\n' + append(child)
        return text

    return append(type_name)


# ============================================================================ QoS
def _policy_name(v) -> str:
    name = getattr(v, 'name', None)
    return str(name if name is not None else v).lower()


def _duration(d) -> dict:
    ns = int(getattr(d, 'nanoseconds', d))
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_dict(profile) -> dict:
    """An offered QoS profile (``rclpy.qos.QoSProfile``, as the graph reports it) in the
    metadata's v9 form (policy names in lower case, durations as ``sec``/``nsec``)."""
    return {'history': _policy_name(profile.history), 'depth': int(profile.depth),
            'reliability': _policy_name(profile.reliability),
            'durability': _policy_name(profile.durability),
            'deadline': _duration(profile.deadline), 'lifespan': _duration(profile.lifespan),
            'liveliness': _policy_name(profile.liveliness),
            'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions)}


def _dump(doc) -> str:
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)


# ============================================================================ writing
@dataclass
class _Topic:
    name: str
    type: str
    qos: list
    type_hash: str
    channel: int
    count: int = 0


class BagWriter:
    """Write one bag (see the module docstring).  ``directory`` must not exist (rosbag2
    refuses to overwrite a bag too); ``custom_data``: string pairs for the metadata's
    ``custom_data``.  Times are integer nanoseconds.  :meth:`close` finishes the MCAP file
    (summary and indexes) and writes ``metadata.yaml``."""

    def __init__(self, directory, *, custom_data: dict | None = None,
                 chunk_size: int = 1 << 20):
        from mcap.writer import CompressionType, Writer
        d = Path(directory)
        if d.exists():
            raise BagError(f'{d}: already exists (a bag is written into a new directory)')
        try:
            d.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f'{d}: cannot create: {exc.strerror}') from None
        self.directory = d
        self.file_name = f'{d.name}_0.mcap'
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._stream = open(d / self.file_name, 'wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, _Topic] = {}
        self.t_min: int | None = None
        self.t_max: int | None = None
        self.closed = False
        self.write_metadata()  # a bag whose recorder was killed still says what it holds

    def add_topic(self, name: str, type_name: str, offered_qos=(), type_hash: str = '') -> _Topic:
        """Register a topic (once): its type, the QoS profiles its publishers offer (dicts of
        :func:`qos_dict`) and its type hash (``RIHS01_...``, as the graph reports it)."""
        if name in self.topics:
            return self.topics[name]
        sid = self._schemas.get(type_name)
        if sid is None:
            sid = self._writer.register_schema(
                type_name, 'ros2msg', message_definition(type_name).encode())
            self._schemas[type_name] = sid
        qos = [dict(q) for q in offered_qos]
        meta = {'offered_qos_profiles': _dump(qos).strip() if qos else '',
                'topic_type_hash': type_hash}
        ch = self._writer.register_channel(name, 'cdr', sid, meta)
        t = _Topic(name, type_name, qos, type_hash, ch)
        self.topics[name] = t
        return t

    def write(self, topic: _Topic, log_time_ns: int, data: bytes, *,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        self._writer.add_message(topic.channel, log_time_ns, data,
                                 log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence & 0xFFFFFFFF)
        topic.count += 1
        if self.t_min is None or log_time_ns < self.t_min:
            self.t_min = log_time_ns
        if self.t_max is None or log_time_ns > self.t_max:
            self.t_max = log_time_ns

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def info(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping of the bag as it stands."""
        start = self.t_min or 0
        duration = (self.t_max - self.t_min) if self.t_min is not None else 0
        n = self.message_count
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': n,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.type,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': t.qos,
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count} for t in self.topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': n}],
            'custom_data': dict(self.custom_data),
            'ros_distro': ROS_DISTRO,
        }

    def write_metadata(self) -> None:
        tmp = self.directory / 'metadata.yaml.tmp'
        tmp.write_text(_dump({'rosbag2_bagfile_information': self.info()}))
        tmp.replace(self.directory / 'metadata.yaml')

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        info = self.info()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': _dump(info),
                                              'ROS_DISTRO': ROS_DISTRO})
        self._writer.finish()
        self._stream.close()
        self.write_metadata()


# ============================================================================ reading
@dataclass
class Bag:
    """A bag opened for reading: ``topics`` (name -> type), ``counts`` (name -> messages),
    ``custom_data``, ``start_ns`` and ``end_ns`` from ``metadata.yaml``; :meth:`messages`
    decodes the messages in log-time order."""

    directory: Path
    topics: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    custom_data: dict = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    files: list = field(default_factory=list)

    @classmethod
    def open(cls, directory) -> 'Bag':
        d = Path(directory)
        meta = d / 'metadata.yaml'
        if not d.is_dir():
            raise BagError(f'{d}: not a bag directory')
        try:
            doc = yaml.safe_load(meta.read_text())
            info = doc['rosbag2_bagfile_information']
            storage = info['storage_identifier']
            files = [d / Path(p).name for p in info['relative_file_paths']]
            topics = {t['topic_metadata']['name']: t['topic_metadata']['type']
                      for t in info['topics_with_message_count']}
            counts = {t['topic_metadata']['name']: int(t['message_count'])
                      for t in info['topics_with_message_count']}
            start = int(info['starting_time']['nanoseconds_since_epoch'])
            dur = int(info['duration']['nanoseconds'])
        except OSError as exc:
            raise BagError(f'{meta}: cannot read: {exc.strerror}') from None
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise BagError(f'{meta}: not rosbag2 metadata ({exc.__class__.__name__}: '
                           f'{exc})') from None
        if storage != 'mcap':
            raise BagError(f'{meta}: storage_identifier: only mcap bags are read, got '
                           f'{storage!r}')
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{d}: missing storage file {missing[0]}')
        return cls(d, topics, counts, dict(info.get('custom_data') or {}), start, start + dur,
                   files)

    def messages(self, topics=None, *, from_schema: bool = False):
        """``(topic, log_time_ns, message)`` for every message (of ``topics`` if given), in
        log-time order.  A message is an instance of its installed class (as a subscription
        gives it), or, for a type that is not installed or with ``from_schema``, the object
        ``mcap_ros2`` decodes from the schema in the file (the same fields)."""
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
        from wisar_msgs_py.ros2cli import installed_decoder
        want = None if topics is None else list(topics)
        schema_decoder = DecoderFactory()
        decoders: dict[int, object] = {}
        for path in self.files:
            with open(path, 'rb') as f:
                reader = make_reader(f)
                for schema, channel, message in reader.iter_messages(topics=want,
                                                                     log_time_order=True):
                    dec = decoders.get(channel.id)
                    if dec is None:
                        dec = None if from_schema else installed_decoder(schema.name)
                        if dec is None:
                            dec = schema_decoder.decoder_for(channel.message_encoding, schema)
                        if dec is None:
                            raise BagError(f'{channel.topic}: cannot decode {schema.name} '
                                           f'({channel.message_encoding})')
                        decoders[channel.id] = dec
                    yield channel.topic, message.log_time, dec(message.data)
