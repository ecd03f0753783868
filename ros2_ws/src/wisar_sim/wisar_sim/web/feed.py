"""The recorder's feed of the live map: what the recorder takes, handed on to the map server
over a pipe (rclpy only to decode, on the map's side).

``run_team.sh --record BAG --web PORT`` runs the recorder and the live map together.  Each of
them listening to the team on its own costs the team one more delivery of every message it
reads, and each of them the middleware's reception of it; the recorder already takes every
message of the team as the CDR bytes it came in.  So in that run the map is no ROS node of
its own: the supervisor makes a pipe, the recorder writes into it the messages of the topics
the map draws (:func:`wisar_sim.web.state.map_topics`), and the map server decodes them and
hands them to the same :meth:`~wisar_sim.web.state.MapState.ingest` as its bridge node does
(``scripts/watch.sh --port``, or ``run_team.sh --web`` alone, joins the team as a node).

The stream is a sequence of frames, each a byte saying what it is, then:

* ``T`` (a topic): ``<H`` its number, ``<H`` and its name, ``<H`` and its type
  (``pkg/msg/Type``), sent once before its first message;
* ``M`` (a message): ``<H`` the topic's number, ``<I`` and the CDR bytes;
* ``E`` (end of a poll): nothing more.  The map samples the vehicles' poses at each.

Of the sampled streams (:data:`SAMPLED`: ``/clock`` and the ground truth), a poll hands on
only its latest message, as the bridge's depth-1 subscriptions keep only the latest.

The recorder never waits for the map: its end of the pipe does not block, what the pipe
cannot take yet waits in a backlog for the next poll, and a backlog over
:data:`BACKLOG_LIMIT` bytes (a map that does not read), or a map that has gone, ends the feed
with a warning; the recording goes on either way.
"""

from __future__ import annotations

import fcntl
import os
import select
import struct
import time

from wisar_msgs_py import topics as T

#: Topics of which the feed hands on only the latest message of each poll.
SAMPLED = frozenset((T.CLOCK, T.TARGETS))
#: Bytes the recorder keeps for a map that is slow to read before it gives up on it.
BACKLOG_LIMIT = 64 * 1024 * 1024
#: The pipe's capacity asked for (Linux; the system caps it at /proc/sys/fs/pipe-max-size).
PIPE_BYTES = 1024 * 1024

_H = struct.Struct('<H')
_I = struct.Struct('<I')


_DECODERS: dict = {}
_PATH = 'nav_msgs/msg/Path'


class PathArrays:
    """A ``nav_msgs/Path`` read straight from its CDR bytes (:func:`path_from_cdr`): the
    header's time and each pose's position and time as arrays, the parts the map draws.
    rclpy's decoding builds four Python objects per pose (the plans of example1 hold 69,000
    poses in all: 1.4 of the map server's 2.9 CPU s of decoding)."""

    __slots__ = ('stamp_s', 'x', 'y', 't')

    def __init__(self, stamp_s: float, x, y, t):
        self.stamp_s, self.x, self.y, self.t = stamp_s, x, y, t


def _pad(offset: int, n: int) -> int:
    """``offset`` (from the start of the CDR body, after its 4-byte encapsulation header)
    rounded up to a multiple of ``n``."""
    return -(-offset // n) * n


def path_from_cdr(cdr: bytes) -> PathArrays | None:
    """A ``nav_msgs/Path`` in little-endian plain CDR (what Fast DDS writes on this host) as
    :class:`PathArrays`, when all its poses share one layout (the same frame id length,
    so the same stride); None otherwise, or for bytes that do not fit the type (rclpy then
    decodes them, or says why not).  Same floats as rclpy's message gives."""
    import numpy as np
    n_bytes = len(cdr)
    if n_bytes < 16 or cdr[0] != 0 or cdr[1] != 1:  # CDR_LE only
        return None
    body = 4
    try:
        sec, nsec, flen = struct.unpack_from('<iII', cdr, body)
        o = _pad(12 + flen, 4)  # the frame id's chars (with their NUL), then the count
        (count,) = struct.unpack_from('<I', cdr, body + o)
        o += 4
        stamp_s = sec + nsec * 1e-9
        if count == 0:
            empty = np.zeros(0)
            return PathArrays(stamp_s, empty, empty, empty) if body + o <= n_bytes else None
        # the first pose, where it falls; each one after it starts on a multiple of 8 (the
        # end of the doubles before it), so with one frame id length they share one stride
        sec0, nsec0, plen = struct.unpack_from('<iII', cdr, body + o)
        pos0 = _pad(o + 12 + plen, 8)
        x0, y0 = struct.unpack_from('<dd', cdr, body + pos0)
    except struct.error:
        return None
    o1 = pos0 + 56  # seven doubles: position and orientation
    pos = _pad(12 + plen, 8)  # a later pose's position, from that pose's start
    stride = pos + 56
    end = o1 + (count - 1) * stride
    if not 0 <= n_bytes - body - end < 8:
        return None  # a size that does not fit one stride
    raw = np.frombuffer(cdr, dtype=np.uint8, count=n_bytes)

    def column(dtype, at):
        if count == 1:
            return np.zeros(0, dtype=dtype)
        return np.ndarray((count - 1,), dtype=dtype, buffer=raw, offset=body + o1 + at,
                          strides=(stride,))
    if not (column('<u4', 8) == plen).all():
        return None  # frame ids of other lengths
    t = np.concatenate(([sec0 + nsec0 * 1e-9], column('<i4', 0).astype(np.float64)
                        + column('<u4', 4).astype(np.float64) * 1e-9))
    x = np.concatenate(([x0], column('<f8', pos)))
    y = np.concatenate(([y0], column('<f8', pos + 8)))
    return PathArrays(stamp_s, x, y, t)


def decode_cdr(cdr: bytes, type_name: str):
    """The message of type ``type_name`` (``pkg/msg/Type``) in the CDR bytes ``cdr``: the
    object rclpy hands a subscriber (:func:`wisar_msgs_py.ros2cli.installed_decoder`, one per
    type), or for a plan its :class:`PathArrays` (:func:`path_from_cdr`); ValueError for a
    type that is not installed."""
    if type_name == _PATH:
        fast = path_from_cdr(cdr)
        if fast is not None:
            return fast
    dec = _DECODERS.get(type_name)
    if dec is None:
        from wisar_msgs_py.ros2cli import installed_decoder
        dec = installed_decoder(type_name)
        if dec is None:
            raise ValueError(f'{type_name}: no such message type installed')
        _DECODERS[type_name] = dec
    return dec(cdr)


class FeedError(ValueError):
    """A feed that does not follow the format (one line saying where)."""


def make_pipe() -> tuple[int, int]:
    """A pipe for the feed, ``(read end, write end)``, both inheritable by a child process,
    as large as the system allows up to :data:`PIPE_BYTES`."""
    r, w = os.pipe()
    try:
        fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    except OSError:
        pass  # the default 64 KiB: the backlog holds the rest
    return r, w


def _text(s: str) -> bytes:
    b = s.encode()
    return _H.pack(len(b)) + b


class FeedWriter:
    """The recorder's end: ``fd`` the pipe's write end (made non-blocking here); ``topics``:
    ``{name: type}`` of the topics the map reads (others are not handed on)."""

    def __init__(self, fd: int, topics: dict):
        self.fd = fd
        os.set_blocking(fd, False)
        self.topics = dict(topics)
        self._ids: dict[str, int] = {}
        self._out = bytearray()  # written at the next flush, or as much as the pipe takes
        self._batch: list = []  # (topic, cdr) of this poll, the sampled ones kept apart
        self._latest: dict[str, bytes] = {}
        self.closed = False
        self.why_closed = ''
        self.messages = 0  # handed on (written into the stream, maybe not yet into the pipe)

    def wants(self, topic: str) -> bool:
        return not self.closed and topic in self.topics

    def add(self, topic: str, cdr: bytes) -> None:
        """One message taken by the recorder (in the order taken)."""
        if not self.wants(topic):
            return
        if topic in SAMPLED:
            self._latest[topic] = cdr
        else:
            self._batch.append((topic, cdr))

    def _frame(self, topic: str, cdr) -> None:
        i = self._ids.get(topic)
        out = self._out
        if i is None:
            i = self._ids[topic] = len(self._ids)
            out += b'T' + _H.pack(i) + _text(topic) + _text(self.topics[topic])
        out += b'M' + _H.pack(i) + _I.pack(len(cdr))
        out += cdr
        self.messages += 1

    def end_poll(self) -> None:
        """Close this poll's batch (its messages, then the latest of each sampled topic)
        and write as much as the pipe takes."""
        if self.closed:
            return
        for topic, cdr in self._batch:
            self._frame(topic, cdr)
        for topic, cdr in self._latest.items():
            self._frame(topic, cdr)
        self._batch, self._latest = [], {}
        self._out += b'E'
        self.flush()

    def flush(self) -> None:
        out = self._out
        try:
            while out:
                n = os.write(self.fd, out)
                del out[:n]
        except BlockingIOError:
            if len(out) > BACKLOG_LIMIT:
                self.close(f'the map has not read {len(out)} bytes: the feed stops')
        except OSError as exc:  # BrokenPipeError: the map has gone
            self.close(f'the map is gone ({type(exc).__name__}); the feed stops')

    def finish(self, timeout_s: float = 1.0) -> None:
        """The end of the stream: write what is left, waiting at most ``timeout_s`` for the
        map to read it, then close the pipe (the map reads its end)."""
        deadline = time.monotonic() + timeout_s
        while self._out and not self.closed:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            select.select([], [self.fd], [], left)
            self.flush()
        self.close()

    def close(self, why: str = '') -> None:
        if not self.closed:
            self.closed, self.why_closed = True, why
            self._out.clear()
            try:
                os.close(self.fd)
            except OSError:
                pass


class FeedReader:
    """The map's end: the frames of a binary stream (``read(n)`` of a file object).
    :meth:`records` yields ``(topic, type name, CDR bytes)`` for each message and ``(None,
    None, None)`` at the end of each poll, until the stream ends."""

    def __init__(self, stream):
        self.stream = stream
        self._topics: dict[int, tuple[str, str]] = {}

    def _read(self, n: int) -> bytes:
        b = self.stream.read(n)
        if len(b) != n:
            raise EOFError
        return b

    def _str(self) -> str:
        return self._read(_H.unpack(self._read(2))[0]).decode()

    def records(self):
        read = self._read
        while True:
            try:
                kind = self.stream.read(1)
                if not kind:
                    return  # the recorder closed its end
                if kind == b'M':
                    i, n = _H.unpack(read(2))[0], _I.unpack(read(4))[0]
                    if i not in self._topics:
                        raise FeedError(f'feed: message of topic number {i}, never announced')
                    topic, type_name = self._topics[i]
                    yield topic, type_name, read(n)
                elif kind == b'E':
                    yield None, None, None
                elif kind == b'T':
                    i = _H.unpack(read(2))[0]
                    self._topics[i] = (self._str(), self._str())
                else:
                    raise FeedError(f'feed: unknown frame kind {kind!r}')
            except EOFError:
                raise FeedError('feed: the stream ended inside a frame') from None
