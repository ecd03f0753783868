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


def decode_cdr(cdr: bytes, type_name: str):
    """The message of type ``type_name`` (``pkg/msg/Type``) in the CDR bytes ``cdr``: the
    object rclpy hands a subscriber (:func:`wisar_msgs_py.ros2cli.installed_decoder`, one per
    type); ValueError for a type that is not installed."""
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
