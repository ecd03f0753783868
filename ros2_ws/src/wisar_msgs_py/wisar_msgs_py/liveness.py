"""Liveness and the lost-link failsafe of a ROS run, as plain Python (no rclpy).

* :class:`Watchdog` -- application heartbeats checked against a *steady* clock.  Fast DDS
  keeps a SIGKILLed participant in its graph for about 20 s and its liveliness callbacks are
  unreliable on Jazzy, so a node is declared lost when its heartbeat has been silent for the
  timeout (the Nav2 bond pattern), whatever the graph says.
* :func:`hold_then_continue` -- the trajectory a vehicle flies when it loses the coordinator
  (PX4's lost-link model): hold where it is, then continue its last plan from where it left
  it, delayed by the hold (and by the transit back to it when it had left the plan).
"""

from __future__ import annotations

import math
import time
from typing import Callable, Iterable

import numpy as np

from wisar_msgs_py.types import Trajectory


class Watchdog:
    """Heartbeat watchdog over named peers.

    ``names``: the peers to watch; ``timeout_s``: allowed silence; ``clock``: a steady clock
    in seconds (default ``time.monotonic``).  Nothing is judged until :meth:`arm` (so a slow
    start-up is not a loss); from then on a peer never heard from counts as silent since the
    arming.  Each loss is
    reported once by :meth:`expired`; :meth:`forget` removes a peer for good.
    """

    def __init__(self, names: Iterable[str], timeout_s: float,
                 clock: Callable[[], float] = time.monotonic):
        if not timeout_s > 0:
            raise ValueError(f'timeout_s: must be positive, got {timeout_s!r}')
        self.timeout_s = float(timeout_s)
        self.clock = clock
        self._last: dict[str, float | None] = {n: None for n in names}
        self.lost: set[str] = set()
        self._armed_at: float | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._last)

    def beat(self, name: str, now: float | None = None) -> bool:
        """Note a heartbeat of ``name``; False for an unknown or already lost peer."""
        if name not in self._last or name in self.lost:
            return False
        self._last[name] = self.clock() if now is None else now
        return True

    def seen(self, name: str) -> bool:
        return self._last.get(name) is not None

    def silence_s(self, name: str, now: float | None = None) -> float | None:
        last = self._last.get(name)
        if last is None:
            return None
        return (self.clock() if now is None else now) - last

    def arm(self, now: float | None = None) -> None:
        """From now on, a peer never heard from counts as silent since this moment."""
        if self._armed_at is None:
            self._armed_at = self.clock() if now is None else now

    def expired(self, now: float | None = None) -> list[str]:
        """Peers whose silence exceeds the timeout, each returned once (then in ``lost``)."""
        if self._armed_at is None:
            return []
        now = self.clock() if now is None else now
        out = []
        for name, last in self._last.items():
            if name in self.lost:
                continue
            since = last if last is not None else self._armed_at
            if since is not None and now - since > self.timeout_s:
                self.lost.add(name)
                out.append(name)
        return out

    def excuse(self, gap_s: float | None = None, now: float | None = None) -> None:
        """The watcher itself was not listening for the last ``gap_s`` seconds (its executor
        was busy or stopped): that time does not count against any living peer, whose
        heartbeats may still be queued.  A peer already silent before the gap keeps the
        silence it had then (so a peer that died just before a long re-plan is still found
        soon after it); without ``gap_s`` every count restarts from ``now``."""
        now = self.clock() if now is None else now
        for name, last in self._last.items():
            if name not in self.lost and last is not None:
                self._last[name] = now if gap_s is None else min(now, last + float(gap_s))
        if self._armed_at is not None:
            self._armed_at = (max(self._armed_at, now) if gap_s is None
                              else min(now, self._armed_at + float(gap_s)))

    def mark_lost(self, name: str) -> None:
        if name in self._last:
            self.lost.add(name)

    def revive(self, name: str, now: float | None = None) -> None:
        """A lost peer is back: watched again, silent since ``now``."""
        if name in self._last:
            self.lost.discard(name)
            self._last[name] = self.clock() if now is None else now

    def alive(self, name: str) -> bool:
        return name in self._last and name not in self.lost


def hold_then_continue(plan: Trajectory | None, t_s: float, xy, hold_s: float,
                       speed_mps: float) -> Trajectory:
    """Hold at ``xy`` from ``t_s`` for ``hold_s``, then continue ``plan`` (the last plan the
    vehicle had) from its position at ``t_s``: straight there at ``speed_mps`` if the vehicle
    is elsewhere, then the rest of the plan delayed by the hold and the transit.  Without a
    plan, or past its end, the vehicle holds for good."""
    x0 = (float(xy[0]), float(xy[1]))
    hold_s = max(float(hold_s), 0.0)
    parts = [Trajectory([t_s], [x0])]
    if hold_s > 0:
        parts.append(Trajectory([t_s + hold_s], [x0]))
    if plan is not None and plan.t_end > t_s:
        rest = plan.after(t_s)
        p = rest.xy[0]
        d = math.hypot(p[0] - x0[0], p[1] - x0[1])
        transit = d / speed_mps if d > 0 and speed_mps > 0 else 0.0
        if d > 0 and speed_mps <= 0:
            return Trajectory.concatenate(parts)
        parts.append(Trajectory(rest.t + hold_s + transit, rest.xy))
    elif hold_s == 0:
        parts.append(Trajectory([t_s + 1.0], [x0]))
    return Trajectory.concatenate(parts)


def plan_changed(a: Trajectory | None, b: Trajectory | None) -> bool:
    """Whether two plans differ (identity first, then content)."""
    if a is b:
        return False
    if a is None or b is None:
        return True
    return a.t.shape != b.t.shape or not (np.array_equal(a.t, b.t) and np.array_equal(a.xy, b.xy))
