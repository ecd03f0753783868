"""A small stand-in for ros2cli, for watching a running WiSAR team from a shell.

ros2cli (the real ``ros2`` command) is not installable from the wheels this project uses, so
``scripts/ros2`` falls back to this module.  It reproduces the output and exit codes of ros2cli
0.32 (Jazzy) for the verbs the team needs:

    ros2 topic list [-t] [-c] [-v] [--include-hidden-topics]
    ros2 topic info TOPIC [-v]
    ros2 topic echo TOPIC [TYPE] [options]
    ros2 topic hz TOPIC [--window N]
    ros2 node list [-a] [-c]

There is no daemon: every call starts its own hidden node (``_ros2cli_<pid>``) and waits for
discovery itself.  ``--spin-time`` bounds that wait (see ``docs/monitoring.md``).

The message-to-text conversion at the top of the module follows what rosidl_runtime_py does for
``ros2 topic echo`` (``message_to_yaml`` / ``message_to_csv``), so the bytes printed are the bytes
ros2cli prints.  It needs no ROS graph and is unit-tested on its own.

Exit codes: 0 success, 1 error (message on stderr), 2 interrupted by SIGINT (Ctrl-C),
143 stopped by SIGTERM, argparse's 2 for a malformed command line.
"""

from __future__ import annotations

import argparse
import array
import importlib
import math
import os
import re
import signal
import sys
import time
from collections import OrderedDict
from typing import Any, Callable, Iterable, List, Optional, Sequence

import numpy
import yaml

DEFAULT_TRUNCATE_LENGTH = 128
#: How long ``topic echo`` / ``topic info`` / ``topic hz`` wait at most for the topic to show up
#: (they go on as soon as it does).  On a busy machine Fast DDS discovery can take seconds: a
#: monitor started in the middle of a lockstep run on two cores has been seen to need more
#: than 3.  Only a topic that does not exist costs the whole wait.
DEFAULT_DISCOVERY_WAIT_S = 10.0
#: How long ``topic list`` / ``node list`` listen to discovery before printing.
DEFAULT_LIST_SPIN_S = 2.0
#: ``topic hz`` default window, in messages (as ros2cli).
DEFAULT_HZ_WINDOW = 10000

HIDDEN_PREFIX = '_'
EXIT_OK = 0
EXIT_ERROR = 1
EXIT_SIGINT = 2
EXIT_SIGTERM = 128 + signal.SIGTERM


# --------------------------------------------------------------------------------------------
# Message -> plain Python -> YAML / CSV (no ROS graph involved)
# --------------------------------------------------------------------------------------------

class EchoDumper(yaml.Dumper):
    """PyYAML's default Dumper, plus: an OrderedDict is written as a plain mapping, in order."""


def _represent_ordered_mapping(dumper: yaml.Dumper, data: OrderedDict) -> yaml.MappingNode:
    pairs = [(dumper.represent_data(key), dumper.represent_data(value))
             for key, value in data.items()]
    return yaml.MappingNode('tag:yaml.org,2002:map', pairs)


EchoDumper.add_representer(OrderedDict, _represent_ordered_mapping)

_SEQUENCE_TYPES = (list, tuple, array.array, numpy.ndarray)


def _field_items(msg: Any):
    """Yield ``(name, value, slot_type)`` for each field of ``msg``, in definition order."""
    names = list(msg.get_fields_and_field_types().keys())
    slot_types = getattr(msg, 'SLOT_TYPES', None) or (None,) * len(names)
    for name, slot_type in zip(names, slot_types):
        yield name, getattr(msg, name, None), slot_type


def _element_type_name(value_type: Any) -> str:
    from rosidl_parser import definition as idl
    if isinstance(value_type, idl.BasicType):
        return value_type.typename
    if isinstance(value_type, idl.AbstractString):
        return 'string'
    if isinstance(value_type, idl.AbstractWString):
        return 'wstring'
    if isinstance(value_type, idl.NamedType):
        return value_type.name
    if isinstance(value_type, idl.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    return 'unknown'


def describe_array_field(value: Any, slot_type: Any) -> str:
    """The placeholder ``--no-arr`` prints instead of an array or sequence field."""
    from rosidl_parser import definition as idl
    name = _element_type_name(slot_type.value_type)
    if isinstance(slot_type, idl.Array):
        return f'<array type: {name}[{slot_type.size}]>'
    if isinstance(slot_type, idl.BoundedSequence):
        return f'<sequence type: {name}[{slot_type.maximum_size}], length: {len(value)}>'
    if isinstance(slot_type, idl.UnboundedSequence):
        return f'<sequence type: {name}, length: {len(value)}>'
    return 'unknown'


def _plain_value(value: Any, slot_type: Any, truncate_length: Optional[int],
                 no_arr: bool, no_str: bool) -> Any:
    """Turn one field value into str/int/float/bool/list/OrderedDict as ros2cli prints it."""
    def cut(sized) -> bool:
        return truncate_length is not None and len(sized) > truncate_length

    if isinstance(value, bytes):
        # bytes (octets) print as the string of the characters with those code points
        if cut(value):
            return ''.join(chr(code) for code in value[:truncate_length]) + '...'
        return ''.join(chr(code) for code in value)
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        return value[:truncate_length] + '...' if cut(value) else value
    if isinstance(value, _SEQUENCE_TYPES):
        if no_arr and slot_type is not None:
            return describe_array_field(value, slot_type)
        make = tuple if isinstance(value, tuple) else list
        truncated = cut(value)
        shown = value[:truncate_length] if truncated else value
        items = [_plain_value(item, None, truncate_length, no_arr, no_str) for item in shown]
        if truncated:
            items.append('...')
        return make(items)
    if isinstance(value, dict):
        out = OrderedDict() if isinstance(value, OrderedDict) else {}
        for key, item in value.items():
            # keys are never cut: that could merge two of them
            out[_plain_value(key, None, None, False, False)] = _plain_value(
                item, None, truncate_length, no_arr, no_str)
        return out
    if isinstance(value, numpy.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    # anything else is a nested message
    return message_to_ordereddict(value, truncate_length=truncate_length,
                                  no_arr=no_arr, no_str=no_str)


def message_to_ordereddict(msg: Any, *, truncate_length: Optional[int] = None,
                           no_arr: bool = False, no_str: bool = False) -> OrderedDict:
    """Map field name -> plain value, in message-definition order.

    ``truncate_length`` (None: no limit) cuts strings, bytes and sequences longer than it: a
    sequence keeps its first ``truncate_length`` items followed by the string ``'...'``, a
    string gets ``'...'`` appended.  ``no_arr`` / ``no_str`` replace array and string fields by
    a short description, as ``ros2 topic echo --no-arr / --no-str`` do.
    """
    result = OrderedDict()
    for name, value, slot_type in _field_items(msg):
        result[name] = _plain_value(value, slot_type, truncate_length, no_arr, no_str)
    return result


def message_to_yaml(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """The YAML text ``ros2 topic echo`` prints for one message (without the ``---`` line)."""
    return yaml.dump(
        message_to_ordereddict(msg, truncate_length=truncate_length,
                               no_arr=no_arr, no_str=no_str),
        Dumper=EchoDumper, allow_unicode=True, width=sys.maxsize,
        default_flow_style=flow_style)


def message_to_csv(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """One message as the comma-separated line ``ros2 topic echo --csv`` prints."""

    def cell(value: Any, slot_type: Any = None) -> str:
        if isinstance(value, _SEQUENCE_TYPES):
            if no_arr and slot_type is not None:
                return describe_array_field(value, slot_type)
            text = ''
            for index, item in enumerate(value):
                # a separator goes in only once something has been written (ros2cli does this)
                if text:
                    text += ','
                if truncate_length is not None and index >= truncate_length:
                    text += '...'
                    break
                text += cell(item)
            return text
        if isinstance(value, (bool, bytes, float, int, str, numpy.number)):
            if no_str and isinstance(value, str):
                value = f'<string length: <{len(value)}>>'
            elif isinstance(value, (bytes, str)) and truncate_length is not None \
                    and len(value) > truncate_length:
                value = value[:truncate_length] + (b'...' if isinstance(value, bytes) else '...')
            return str(value)
        return message_to_csv(value, truncate_length=truncate_length, no_arr=no_arr,
                              no_str=no_str)

    line = ''
    for _name, value, slot_type in _field_items(msg):
        if line:
            line += ','
        line += cell(value, slot_type)
    return line


def is_message(value: Any) -> bool:
    return hasattr(value, '__slots__') and hasattr(value, 'get_fields_and_field_types')


def parse_field_path(text: Optional[str]) -> Optional[List[str]]:
    """``'pose.pose.position'`` -> ``['pose', 'pose', 'position']``; None stays None."""
    if text is None:
        return None
    parts = [part for part in text.split('.') if part]
    if not parts:
        raise RuntimeError(f"Invalid field value '{text}'")
    return parts


def select_field(msg: Any, path: Optional[Sequence[str]]) -> Any:
    """Follow ``path`` (attribute names) from ``msg``; RuntimeError naming the path if absent."""
    value = msg
    for name in path or ():
        # only real message fields count (not methods or other attributes of the class)
        fields = value.get_fields_and_field_types() if is_message(value) else {}
        if name not in fields:
            kind = type(value).__name__
            raise RuntimeError(
                f"Invalid field '{'.'.join(path)}': '{kind}' object has no field '{name}'")
        value = getattr(value, name)
    return value


def format_echo_output(value: Any, *, truncate_length: Optional[int] = DEFAULT_TRUNCATE_LENGTH,
                       no_arr: bool = False, no_str: bool = False, flow_style: bool = False,
                       csv: bool = False, info: Optional[dict] = None) -> str:
    """Everything ``ros2 topic echo`` prints for one received message (or selected field)."""
    out = ''
    if not is_message(value):
        # a primitive field (or a raw, serialized message): printed with print(), then ---
        if info is not None:
            out += '---Got new message, message info:---\n' + f'{info}\n' + '---Message data:---\n'
        return out + f'{value}\n---\n'
    if csv:
        line = message_to_csv(value, truncate_length=truncate_length, no_arr=no_arr,
                              no_str=no_str)
        if info is not None:
            line = ','.join(str(item) for item in info.values()) + ',' + line
        return line + '\n'
    if info is not None:
        out += yaml.dump(info, Dumper=EchoDumper) + '---\n'
    return out + message_to_yaml(value, truncate_length=truncate_length, no_arr=no_arr,
                                 no_str=no_str, flow_style=flow_style) + '---\n'


_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')


def load_message_class(type_name: str):
    """``'nav_msgs/msg/Odometry'`` or ``'nav_msgs/Odometry'`` -> the message class.

    RuntimeError('The passed message type is invalid') (ros2cli's words) for anything else.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        package, kind, name = parts[0], 'msg', parts[1]
    elif len(parts) == 3:
        package, kind, name = parts
    else:
        raise RuntimeError('The passed message type is invalid')
    if kind != 'msg' or not _NAME.match(package) or not _NAME.match(name):
        raise RuntimeError('The passed message type is invalid')
    try:
        cls = getattr(importlib.import_module(package + '.msg'), name)
    except (AttributeError, ImportError, ValueError):
        raise RuntimeError('The passed message type is invalid') from None
    if not (isinstance(cls, type) and hasattr(cls, 'get_fields_and_field_types')
            and hasattr(cls, 'SLOT_TYPES')):
        raise RuntimeError('The passed message type is invalid')
    return cls


def installed_decoder(type_name: str):
    """CDR bytes -> an instance of the installed message class of ``type_name`` (the object
    rclpy hands a subscriber), or None when the type is not installed."""
    try:
        from rclpy.serialization import deserialize_message
        cls = load_message_class(type_name)
    except (ImportError, RuntimeError):
        return None
    return lambda data: deserialize_message(data, cls)


# --------------------------------------------------------------------------------------------
# QoS choice for echo (pure; takes the publishers' QoS profiles)
# --------------------------------------------------------------------------------------------

def _explicit_qos_given(args: argparse.Namespace) -> bool:
    return any(getattr(args, key, None) is not None for key in (
        'qos_reliability', 'qos_durability', 'qos_depth', 'qos_history', 'qos_liveliness',
        'qos_liveliness_lease_duration_seconds'))


def _preset(short_key: str):
    import copy

    from rclpy.qos import QoSPresetProfiles
    # rclpy hands out its shared profile objects; work on a copy
    return copy.copy(QoSPresetProfiles.get_from_short_key(short_key))


def qos_from_options(args: argparse.Namespace):
    """The preset ``--qos-profile`` with every explicit ``--qos-*`` override applied."""
    from rclpy.duration import Duration
    from rclpy import qos
    profile = _preset(args.qos_profile)
    if args.qos_history:
        profile.history = qos.QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        profile.durability = qos.QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        profile.reliability = qos.QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if getattr(args, 'qos_liveliness', None):
        profile.liveliness = qos.QoSLivelinessPolicy.get_from_short_key(args.qos_liveliness)
    lease = getattr(args, 'qos_liveliness_lease_duration_seconds', None)
    if lease and lease >= 0:
        profile.liveliness_lease_duration = Duration(seconds=lease)
    if args.qos_depth and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == qos.QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def choose_echo_qos(args: argparse.Namespace, publisher_qos: Iterable[Any],
                    say: Callable[[str], None] = print):
    """The subscription QoS ``topic echo`` uses, as ros2cli chooses it.

    Any explicit ``--qos-reliability/-durability/-depth/-history/-liveliness`` option: the preset
    with those overrides, no adaptation at all.  Otherwise the preset (sensor data by default),
    switched to RELIABLE when every publisher offers RELIABLE and to TRANSIENT_LOCAL when every
    publisher offers TRANSIENT_LOCAL; with no publisher known, the preset unchanged.
    """
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy
    if _explicit_qos_given(args):
        return qos_from_options(args)
    profile = _preset(args.qos_profile)
    offered = list(publisher_qos)
    if not offered:
        return profile
    reliable = sum(p.reliability == QoSReliabilityPolicy.RELIABLE for p in offered)
    latched = sum(p.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    if reliable == len(offered):
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            say('Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. '
                'Falling back to QoSReliabilityPolicy.BEST_EFFORT as it will connect to all '
                'publishers')
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if latched == len(offered):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if latched:
            say('Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. '
                'Falling back to QoSDurabilityPolicy.VOLATILE as it will connect to all '
                'publishers')
        profile.durability = QoSDurabilityPolicy.VOLATILE
    return profile


# --------------------------------------------------------------------------------------------
# topic hz statistics (pure; fed with receive times in nanoseconds)
# --------------------------------------------------------------------------------------------

class HzStats:
    """Inter-arrival statistics over the last ``window`` intervals, reported once a second.

    Same rules as ros2cli's hz: the first report comes one second after the first interval is
    known, later ones whenever a message arrives at least a second after the last report; a
    clock that jumps backwards (or reads zero, as sim time does before /clock) resets it.
    """

    def __init__(self, window: int = DEFAULT_HZ_WINDOW):
        self.window = window
        self.first_ns = -1
        self.last_ns = 0
        self.last_report_ns = 0
        self.intervals: List[int] = []

    def add(self, now_ns: int) -> Optional[str]:
        """Record a message received at ``now_ns``; returns a notice line or None."""
        if now_ns == 0:
            if self.intervals:
                self.intervals = []
                return 'time has reset, resetting counters'
            return None
        if self.first_ns < 0 or self.first_ns > now_ns:
            self.first_ns = now_ns
            self.last_ns = now_ns
            self.intervals = []
        else:
            self.intervals.append(now_ns - self.last_ns)
            self.last_ns = now_ns
        if len(self.intervals) > self.window:
            del self.intervals[:len(self.intervals) - self.window]
        return None

    def report(self) -> Optional[str]:
        """The text to print now (without the final newline), or None when not due."""
        if not self.intervals:
            return None
        if self.last_report_ns == 0:
            self.last_report_ns = self.last_ns
            return None
        if self.last_ns < self.last_report_ns + 1_000_000_000:
            return None
        n = len(self.intervals)
        mean = sum(self.intervals) / n
        rate = 1.0 / mean if mean > 0 else 0.0
        std_dev = math.sqrt(sum((x - mean) ** 2 for x in self.intervals) / n)
        self.last_report_ns = self.last_ns
        return ('average rate: %.3f\n\tmin: %.3fs max: %.3fs std dev: %.5fs window: %s'
                % (rate * 1e9, min(self.intervals) * 1e-9, max(self.intervals) * 1e-9,
                   std_dev * 1e-9, n))


# --------------------------------------------------------------------------------------------
# A node of our own, with Ctrl-C handled without tracebacks
# --------------------------------------------------------------------------------------------

class Interrupted(Exception):
    """SIGINT or SIGTERM arrived; carries the exit code to use."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.exit_code = EXIT_SIGINT if signum == signal.SIGINT else 128 + signum


class _NativeStdoutToStderr:
    """Keep stdout for what the command prints: native code (Fast DDS logs its errors, such as
    'Failed init_port ...' when other processes hold shared-memory ports, with std::cout) gets
    file descriptor 1 pointed at stderr, and Python's sys.stdout moves to a copy of the
    original descriptor."""

    def __init__(self):
        self._saved_fd = None
        self._python_stdout = sys.stdout
        try:
            fd = sys.stdout.fileno()
        except (AttributeError, OSError, ValueError):
            return  # not a real file (e.g. captured): nothing to protect
        if fd != 1:
            return
        sys.stdout.flush()
        self._saved_fd = os.dup(1)
        os.dup2(2, 1)
        sys.stdout = open(os.dup(self._saved_fd), 'w', encoding=self._python_stdout.encoding,
                          errors=self._python_stdout.errors, closefd=True)

    def restore(self) -> None:
        if self._saved_fd is None:
            return
        ours, sys.stdout = sys.stdout, self._python_stdout
        try:
            ours.close()  # flushes; may raise BrokenPipeError, which main() handles
        finally:
            os.dup2(self._saved_fd, 1)
            os.close(self._saved_fd)
            self._saved_fd = None


class _Session:
    """A private rclpy context, one hidden node and a single-threaded executor.

    Python-level SIGINT/SIGTERM handlers only set a flag; every wait below spins in slices of at
    most 0.1 s and checks it, so an interrupt ends the command within a slice and the node is
    shut down cleanly.
    """

    SLICE_S = 0.1

    def __init__(self, args: argparse.Namespace):
        self.signum: Optional[int] = None
        self._previous_handlers = {}
        self._stdout = _NativeStdoutToStderr()
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions
        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        overrides = []
        if getattr(args, 'use_sim_time', False):
            overrides.append(Parameter('use_sim_time', Parameter.Type.BOOL, True))
        self.node = rclpy.create_node(f'{HIDDEN_PREFIX}ros2cli_{os.getpid()}',
                                      context=self.context, parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_signal(self, signum, _frame):
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    def spin_slice(self, timeout_s: float = SLICE_S) -> None:
        self.check()
        self.executor.spin_once(timeout_sec=max(0.0, min(self.SLICE_S, timeout_s)))
        self.check()

    def spin_until(self, predicate: Callable[[], Any], timeout_s: Optional[float]) -> bool:
        """Spin until ``predicate()`` is true (True) or ``timeout_s`` passes (False)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            self.check()
            if predicate():
                return True
            if deadline is not None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self.spin_slice(remaining)
            else:
                self.spin_slice()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def expand(self, topic: str) -> str:
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name
        try:
            name = expand_topic_name(topic, self.node.get_name(), self.node.get_namespace())
            validate_full_topic_name(name)
        except (ValueError, InvalidTopicNameException) as error:
            raise RuntimeError(str(error)) from None
        return name

    def topic_types(self, full_name: str) -> Optional[List[str]]:
        for name, types in self.node.get_topic_names_and_types():
            if name == full_name:
                return list(types)
        return None

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)
            for signum, handler in self._previous_handlers.items():
                signal.signal(signum, handler)
            self._stdout.restore()

    def __enter__(self) -> '_Session':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _out(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()


def _is_hidden(name: str) -> bool:
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
    return topic_or_service_is_hidden(name)


def _message_class_for_topic(session: _Session, topic: str, full_name: str):
    """The class of the single type seen on ``full_name``; None (after ros2cli's warning)."""
    types = session.topic_types(full_name)
    if types is None:
        _out(f'WARNING: topic [{topic}] does not appear to be published yet\n')
        return None
    if len(types) > 1:
        raise RuntimeError(f"Cannot echo topic '{topic}', as it contains more than one type: "
                           f"[{', '.join(types)}]")
    try:
        return load_message_class(types[0])
    except RuntimeError:
        raise RuntimeError(f"The message type '{types[0]}' is invalid") from None


# --------------------------------------------------------------------------------------------
# Verbs
# --------------------------------------------------------------------------------------------

def _topic_list(args: argparse.Namespace) -> int:
    with _Session(args) as session:
        session.spin_for(args.spin_time if args.spin_time is not None else DEFAULT_LIST_SPIN_S)
        node = session.node
        topics = sorted((name, list(types)) for name, types in node.get_topic_names_and_types()
                        if args.include_hidden_topics or not _is_hidden(name))
        counts = {name: (node.count_publishers(name), node.count_subscribers(name))
                  for name, _ in topics}
    if args.count_topics:
        _out(f'{len(topics)}\n')
        return EXIT_OK
    if not topics:
        return EXIT_OK
    if args.verbose:
        for title, index, noun in (('Published', 0, 'publisher'),
                                   ('Subscribed', 1, 'subscriber')):
            lines = [f'\n{title} topics:']
            for name, types in topics:
                count = counts[name][index]
                if count:
                    lines.append(f" * {name} [{', '.join(types)}] {count} {noun}"
                                 + ('s' if count > 1 else ''))
            _out('\n'.join(lines) + '\n')
        return EXIT_OK
    for name, types in topics:
        _out(f"{name} [{', '.join(types)}]\n" if args.show_types else f'{name}\n')
    return EXIT_OK


def _topic_info(args: argparse.Namespace) -> int:
    wait_s = args.spin_time if args.spin_time is not None else DEFAULT_DISCOVERY_WAIT_S
    with _Session(args) as session:
        node = session.node
        name = args.topic_name
        deadline = time.monotonic() + wait_s
        if session.spin_until(lambda: session.topic_types(name) is not None, wait_s):
            # the topic is known: give the rest of its endpoints a moment to be discovered
            session.spin_for(min(0.3, wait_s))
            if args.verbose:
                # an endpoint can be seen before the node that owns it; wait for the owner
                def owners_known() -> bool:
                    endpoints = (node.get_publishers_info_by_topic(name)
                                 + node.get_subscriptions_info_by_topic(name))
                    return all(info.node_name != '_NODE_NAME_UNKNOWN_' for info in endpoints)
                session.spin_until(owners_known, max(0.0, deadline - time.monotonic()))
        types = session.topic_types(name)
        if types is None:
            raise RuntimeError(f"Unknown topic '{name}'")
        end = '\n\n' if args.verbose else '\n'
        type_text = types[0] if len(types) == 1 else str(types)
        text = f'Type: {type_text}{end}'
        text += f'Publisher count: {node.count_publishers(name)}{end}'
        if args.verbose:
            text += ''.join(f'{info}{end}' for info in node.get_publishers_info_by_topic(name))
        text += f'Subscription count: {node.count_subscribers(name)}{end}'
        if args.verbose:
            text += ''.join(f'{info}{end}' for info in node.get_subscriptions_info_by_topic(name))
    _out(text)
    return EXIT_OK


def _node_list(args: argparse.Namespace) -> int:
    with _Session(args) as session:
        session.spin_for(args.spin_time if args.spin_time is not None else DEFAULT_LIST_SPIN_S)
        pairs = session.node.get_node_names_and_namespaces()
    names = sorted(
        (namespace.rstrip('/') + '/' + name)
        for name, namespace in pairs
        if name and (args.all or not name.startswith(HIDDEN_PREFIX)))
    if args.count_nodes:
        _out(f'{len(names)}\n')
    elif names:
        _out('\n'.join(names) + '\n')
    if len(set(names)) != len(names):
        print('WARNING: Be aware that there are nodes in the graph that share an exact name, '
              'which can have unintended side effects.', file=sys.stderr)
    return EXIT_OK


def _compile_filter(expression: Optional[str]):
    if not expression:
        return None
    code = compile(expression, '<--filter>', 'eval')
    return lambda m: eval(code, {}, {'m': m})  # noqa: S307 -- the user's own expression


def _topic_echo(args: argparse.Namespace) -> int:
    field_path = parse_field_path(args.field)
    truncate_length = None if args.full_length else args.truncate_length
    keep_only = _compile_filter(args.filter_expr)
    msg_class = load_message_class(args.message_type) if args.message_type else None
    wait_s = args.spin_time if args.spin_time is not None else DEFAULT_DISCOVERY_WAIT_S

    with _Session(args) as session:
        node = session.node
        full_name = session.expand(args.topic_name)
        if msg_class is None or not _explicit_qos_given(args):
            # the type and the publishers' QoS both come from discovery
            session.spin_until(lambda: node.count_publishers(full_name) > 0, wait_s)
        offered = [info.qos_profile for info in node.get_publishers_info_by_topic(full_name)]
        qos_profile = choose_echo_qos(args, offered, say=lambda line: _out(line + '\n'))
        if msg_class is None:
            msg_class = _message_class_for_topic(session, args.topic_name, full_name)
            if msg_class is None:
                raise RuntimeError('Could not determine the type for the passed topic')
        # an unknown --field is reported before any message arrives
        select_field(msg_class(), field_path)

        state = {'printed': 0}

        def on_message(msg, info):
            value = msg if args.raw else select_field(msg, field_path)
            if keep_only is not None and not keep_only(value):
                return
            state['printed'] += 1
            _out(format_echo_output(
                value, truncate_length=truncate_length, no_arr=args.no_arr,
                no_str=args.no_str, flow_style=args.flow_style, csv=args.csv,
                info=info if args.include_message_info else None))

        def on_lost(status):
            _out('A message was lost!!!\n\ttotal count change:'
                 f'{status.total_count_change}\n\ttotal count: {status.total_count}---\n')

        from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
        events = None if args.no_lost_messages else SubscriptionEventCallbacks(
            message_lost=on_lost)
        try:
            node.create_subscription(msg_class, args.topic_name, on_message, qos_profile,
                                     event_callbacks=events, raw=args.raw)
        except UnsupportedEventTypeError:
            node.create_subscription(msg_class, args.topic_name, on_message, qos_profile,
                                     raw=args.raw)

        def finished() -> bool:
            return bool(args.once and state['printed'])

        session.spin_until(finished, args.timeout)
    return EXIT_OK


def _topic_hz(args: argparse.Namespace) -> int:
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import qos_profile_sensor_data
    keep_only = _compile_filter(args.filter_expr)
    wait_s = args.spin_time if args.spin_time is not None else DEFAULT_DISCOVERY_WAIT_S
    with _Session(args) as session:
        node = session.node
        full_name = session.expand(args.topic_name)
        session.spin_until(lambda: session.topic_types(full_name) is not None, wait_s)
        if session.topic_types(full_name) is None:
            _out(f'WARNING: topic [{args.topic_name}] does not appear to be published yet\n')
            session.spin_until(lambda: session.topic_types(full_name) is not None, None)
        types = session.topic_types(full_name)
        if len(types) > 1:
            raise RuntimeError(f"Cannot echo topic '{args.topic_name}', as it contains more "
                               f"than one type: [{', '.join(types)}]")
        msg_class = load_message_class(types[0])
        clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime else node.get_clock()
        stats = HzStats(args.window_size)

        def on_message(msg):
            if keep_only is not None:
                from rclpy.serialization import deserialize_message
                if not keep_only(deserialize_message(msg, msg_class)):
                    return
            notice = stats.add(clock.now().nanoseconds)
            if notice:
                _out(notice + '\n')

        node.create_subscription(msg_class, args.topic_name, on_message,
                                 qos_profile_sensor_data, raw=True)
        while True:
            session.spin_slice()
            line = stats.report()
            if line is not None:
                _out(line + '\n')


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _unsigned_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError('value must be non-negative integer')
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0 or math.isinf(value):
        raise argparse.ArgumentTypeError('value must be a positive number')
    return value


def _add_node_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--spin-time', type=_positive_float, default=None, metavar='SECONDS',
        help='how long to wait for discovery (list verbs: listen this long; echo/info/hz: '
             'wait at most this long for the topic; defaults %.1f s / %.1f s)'
             % (DEFAULT_LIST_SPIN_S, DEFAULT_DISCOVERY_WAIT_S))
    parser.add_argument('-s', '--use-sim-time', action='store_true',
                        help='use the /clock topic as the node clock')
    parser.add_argument('--no-daemon', action='store_true',
                        help='accepted for compatibility; there is never a daemon here')


def _add_qos_options(parser: argparse.ArgumentParser) -> None:
    from rclpy import qos
    parser.add_argument('--qos-profile', choices=qos.QoSPresetProfiles.short_keys(),
                        default='sensor_data',
                        help='preset QoS profile to subscribe with (default: sensor_data)')
    parser.add_argument('--qos-depth', metavar='N', type=int,
                        help='queue depth (overrides the profile; turns QoS adaptation off)')
    parser.add_argument('--qos-history', choices=qos.QoSHistoryPolicy.short_keys(),
                        help='history policy (turns QoS adaptation off)')
    parser.add_argument('--qos-reliability', choices=qos.QoSReliabilityPolicy.short_keys(),
                        help='reliability (default: what every publisher offers; turns '
                             'QoS adaptation off)')
    parser.add_argument('--qos-durability', choices=qos.QoSDurabilityPolicy.short_keys(),
                        help='durability (default: what every publisher offers; turns '
                             'QoS adaptation off)')
    parser.add_argument('--qos-liveliness', choices=qos.QoSLivelinessPolicy.short_keys(),
                        help='liveliness (turns QoS adaptation off)')
    parser.add_argument('--qos-liveliness-lease-duration-seconds', type=float,
                        help='liveliness lease duration (turns QoS adaptation off)')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ros2',
        description='ros2 stand-in (WiSAR): topic list/info/echo/hz and node list, with '
                    "ros2cli 0.32's output.")
    commands = parser.add_subparsers(dest='command', metavar='{topic,node}')

    topic = commands.add_parser('topic', help='inspect topics')
    topic_verbs = topic.add_subparsers(dest='verb', metavar='{list,info,echo,hz}')

    p = topic_verbs.add_parser('list', help='output a list of available topics')
    _add_node_options(p)
    p.add_argument('-t', '--show-types', action='store_true',
                   help='additionally show the topic type')
    p.add_argument('-c', '--count-topics', action='store_true',
                   help='only display the number of topics discovered')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='consider hidden topics as well')
    p.add_argument('-v', '--verbose', action='store_true',
                   help='list publishers and subscribers of each topic')
    p.set_defaults(handler=_topic_list)

    p = topic_verbs.add_parser('info', help='print information about a topic')
    p.add_argument('topic_name', help="name of the topic (e.g. '/odom')")
    p.add_argument('-v', '--verbose', action='store_true',
                   help='also print node, type, GID and QoS of every endpoint')
    _add_node_options(p)
    p.set_defaults(handler=_topic_info)

    p = topic_verbs.add_parser('echo', help='output messages from a topic')
    _add_node_options(p)
    p.add_argument('topic_name', help="name of the topic to listen to (e.g. '/odom')")
    p.add_argument('message_type', nargs='?',
                   help="message type (e.g. 'nav_msgs/msg/Odometry'); default: discovered")
    _add_qos_options(p)
    p.add_argument('--csv', action='store_true',
                   help='print all fields of a message on one comma-separated line')
    p.add_argument('--field', default=None,
                   help="print only this field; '.' selects sub-fields "
                        "(e.g. 'pose.pose.position')")
    p.add_argument('-f', '--full-length', action='store_true',
                   help='print arrays, bytes and strings whole, however long')
    p.add_argument('-l', '--truncate-length', type=_unsigned_int,
                   default=DEFAULT_TRUNCATE_LENGTH,
                   help='cut arrays, bytes and strings after this many elements (default: %d)'
                        % DEFAULT_TRUNCATE_LENGTH)
    p.add_argument('--no-arr', action='store_true', help='do not print array fields')
    p.add_argument('--no-str', action='store_true', help='do not print string fields')
    p.add_argument('--flow-style', action='store_true', help='print YAML in flow style')
    p.add_argument('--no-lost-messages', action='store_true',
                   help='do not report lost messages')
    p.add_argument('--raw', action='store_true', help='print the serialized bytes')
    p.add_argument('--filter', dest='filter_expr', default=None,
                   help='Python expression over m (the message or field); only messages for '
                        'which it is true are printed')
    p.add_argument('--once', action='store_true', help='print one message, then exit')
    p.add_argument('--timeout', type=_positive_float, default=None, metavar='N',
                   help='stop N seconds after subscribing (with --once: wait at most N s for '
                        'the message); exits 0 either way, as ros2cli does')
    p.add_argument('-i', '--include-message-info', action='store_true',
                   help='also print the message info (timestamps, sequence numbers)')
    p.set_defaults(handler=_topic_echo)

    p = topic_verbs.add_parser('hz', help='print the average receiving rate of a topic')
    _add_node_options(p)
    p.add_argument('topic_name', help="name of the topic (e.g. '/odom')")
    p.add_argument('-w', '--window', dest='window_size', type=_unsigned_int,
                   default=DEFAULT_HZ_WINDOW, metavar='WINDOW',
                   help='window size, in messages, for the statistics (default: %d)'
                        % DEFAULT_HZ_WINDOW)
    p.add_argument('--filter', dest='filter_expr', default=None,
                   help='only count messages m for which this Python expression is true')
    p.add_argument('--wall-time', dest='use_wtime', action='store_true',
                   help='measure with wall time instead of the node clock')
    p.set_defaults(handler=_topic_hz)

    node = commands.add_parser('node', help='inspect nodes')
    node_verbs = node.add_subparsers(dest='verb', metavar='{list}')
    p = node_verbs.add_parser('list', help='output a list of available nodes')
    _add_node_options(p)
    p.add_argument('-a', '--all', action='store_true', help='also list hidden nodes')
    p.add_argument('-c', '--count-nodes', action='store_true',
                   help='only display the number of nodes discovered')
    p.set_defaults(handler=_node_list)

    parser.set_defaults(_subparsers={'topic': topic, 'node': node})
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run one command; returns the process exit status."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        handler = getattr(args, 'handler', None)
        if handler is None:
            helper = args._subparsers.get(args.command) if args.command else None
            (helper or parser).print_help()
            return EXIT_OK
        return handler(args)
    except KeyboardInterrupt:
        # Ctrl-C before our own handler was installed (e.g. while importing rclpy)
        return EXIT_SIGINT
    except Interrupted as stop:
        return stop.exit_code
    except RuntimeError as error:
        sys.stdout.flush()
        print(error, file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, and keep Python's final flush of
        # stdout from complaining
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            sys.stdout = open(devnull, 'w', closefd=True)
        except OSError:
            pass
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
