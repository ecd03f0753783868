"""A process exit that does not need Python: the last resort of a node's teardown deadline.

A Python thread can end a hung process only if it gets the interpreter lock.  A call into the
middleware that blocks while holding it (rclpy's bindings keep the lock while they destroy an
entity or shut a context down) leaves every Python thread waiting, the teardown watchdog's
too.  :class:`NativeExit` arms a POSIX timer (``timer_create`` with ``SIGEV_THREAD``) whose
notification function is libc's ``_exit`` itself, called with the process's status by a
thread of the C library: no Python code runs, so nothing waits for the lock.  Just before it,
:mod:`faulthandler` (whose watchdog is a C thread too) writes every thread's Python stack to
stderr, so the log shows where the process was stuck.

Where the C library offers no such timer (not glibc on Linux), :func:`faulthandler.
dump_traceback_later` with ``exit=True`` is used alone; its exit status is then always 1.
"""

from __future__ import annotations

import ctypes
import faulthandler
import sys
import threading

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2
#: How long before the exit the stacks are written.
DUMP_BEFORE_S = 0.1


class _Sigevent(ctypes.Structure):
    # struct sigevent on Linux (64 bytes): sigev_value, sigev_signo, sigev_notify, then the
    # union whose SIGEV_THREAD member is (function, attributes)
    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('function', ctypes.c_void_p), ('attributes', ctypes.c_void_p),
                ('_pad', ctypes.c_int * 8)]


class _Timespec(ctypes.Structure):
    _fields_ = [('sec', ctypes.c_long), ('nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('interval', _Timespec), ('value', _Timespec)]


def _libc():
    if not sys.platform.startswith('linux'):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        for name in ('timer_create', 'timer_settime', 'timer_delete', '_exit'):
            getattr(libc, name)
    except (OSError, AttributeError):
        return None
    libc.timer_create.argtypes = [ctypes.c_int, ctypes.POINTER(_Sigevent),
                                  ctypes.POINTER(ctypes.c_void_p)]
    libc.timer_settime.argtypes = [ctypes.c_void_p, ctypes.c_int,
                                   ctypes.POINTER(_Itimerspec), ctypes.c_void_p]
    libc.timer_delete.argtypes = [ctypes.c_void_p]
    return libc


class NativeExit:
    """``arm(seconds, status)``: the process ends with ``status`` ``seconds`` from now,
    whatever its Python threads are doing, unless :meth:`disarm` comes first.  Arming again
    moves the time (and the status)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._libc = _libc()
        self._timer = None  # ctypes.c_void_p of the live timer
        self._status = None

    @property
    def native(self) -> bool:
        """Whether the exit needs no Python at all (and carries the status asked for)."""
        return self._libc is not None

    def arm(self, seconds: float, status: int) -> None:
        seconds = max(float(seconds), 0.001)
        with self._lock:
            dump_in = max(seconds - DUMP_BEFORE_S, 0.001)
            if self._libc is None:
                faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
                return
            faulthandler.dump_traceback_later(dump_in, exit=False, file=sys.stderr)
            try:
                if self._timer is not None and self._status != int(status):
                    self._delete()
                if self._timer is None:
                    self._create(int(status))
                whole = int(seconds)
                spec = _Itimerspec(_Timespec(0, 0),
                                   _Timespec(whole, int((seconds - whole) * 1e9)))
                if self._libc.timer_settime(self._timer, 0, ctypes.byref(spec), None) != 0:
                    raise OSError(ctypes.get_errno(), 'timer_settime failed')
            except OSError:  # no timer to be had: faulthandler's exit (status 1) instead
                faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)

    def disarm(self) -> None:
        with self._lock:
            faulthandler.cancel_dump_traceback_later()
            if self._timer is not None:
                self._delete()

    def _create(self, status: int) -> None:
        ev = _Sigevent()
        ev.value = status
        ev.notify = _SIGEV_THREAD
        ev.function = ctypes.cast(self._libc._exit, ctypes.c_void_p).value
        timer = ctypes.c_void_p()
        if self._libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)):
            raise OSError(ctypes.get_errno(), 'timer_create failed')
        self._timer, self._status = timer, status

    def _delete(self) -> None:
        self._libc.timer_delete(self._timer)
        self._timer, self._status = None, None
