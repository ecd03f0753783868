"""Plain shared types: timed trajectories and search events.

Times are seconds since the target left the LKP (the scenario's clock, which is also the ROS
``/clock`` of a simulated run); positions are ``map``-frame metres.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Every event type on ``/search/events`` and in an engine's event log.
EVENT_TYPES = ('detection', 'dispatch', 'intercept', 'identified', 'track_lost', 'redetected',
               'abort', 'replan', 'agent_lost', 'agent_rejoined', 'clue', 'found',
               'search_end')


@dataclass(eq=False)
class Trajectory:
    """A timed path: ``t`` shape ``(n,)`` strictly increasing seconds, ``xy`` shape ``(n, 2)``.

    Between samples the vehicle moves in a straight line at constant speed; before the first
    sample it is at the first point and after the last at the last point.
    """

    t: np.ndarray
    xy: np.ndarray

    def __post_init__(self):
        self.t = np.ascontiguousarray(self.t, dtype=float).reshape(-1)
        self.xy = np.ascontiguousarray(self.xy, dtype=float).reshape(-1, 2)
        if self.t.shape[0] != self.xy.shape[0]:
            raise ValueError(f'Trajectory: {self.t.shape[0]} times but {self.xy.shape[0]} points')
        if self.t.shape[0] == 0:
            raise ValueError('Trajectory: needs at least one sample')
        if self.t.shape[0] > 1 and np.any(np.diff(self.t) <= 0):
            raise ValueError('Trajectory: times must be strictly increasing')

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def t_start(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def position_at(self, t):
        """Positions at times ``t`` (any shape), shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=float)
        x = np.interp(t, self.t, self.xy[:, 0])
        y = np.interp(t, self.t, self.xy[:, 1])
        return np.stack([x, y], axis=-1)

    def after(self, t0: float) -> 'Trajectory':
        """The part of the trajectory from ``t0`` on, starting with the point at ``t0``."""
        keep = self.t > t0
        if not keep.any():
            return Trajectory([max(t0, self.t_end)], self.position_at(self.t_end)[None])
        return Trajectory(np.concatenate([[t0], self.t[keep]]),
                          np.concatenate([self.position_at(t0)[None], self.xy[keep]]))

    def resample(self, dt: float, t0: float | None = None, t1: float | None = None) -> 'Trajectory':
        """Samples every ``dt`` seconds from ``t0`` to ``t1`` (both kept)."""
        t0 = self.t_start if t0 is None else t0
        t1 = self.t_end if t1 is None else t1
        n = max(1, int(math.floor((t1 - t0) / dt + 1e-9)))
        ts = t0 + dt * np.arange(n + 1)
        ts = ts[ts < t1 - 1e-9]
        ts = np.append(ts, t1) if t1 > t0 else np.array([t0])
        return Trajectory(ts, self.position_at(ts))

    def length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.xy, axis=0).T))) if len(self) > 1 else 0.0

    @staticmethod
    def concatenate(parts: list['Trajectory']) -> 'Trajectory':
        """Join trajectories in time order; a sample not later than the previous one is dropped."""
        ts, xs = [], []
        last = -math.inf
        for p in parts:
            keep = p.t > last + 1e-9
            ts.append(p.t[keep])
            xs.append(p.xy[keep])
            if keep.any():
                last = float(p.t[keep][-1])
        return Trajectory(np.concatenate(ts), np.concatenate(xs))


@dataclass
class Event:
    """One search event: ``type`` from :data:`EVENT_TYPES`, ``t`` sim seconds, plus fields.

    The usual fields are ``uav``/``ugv`` (vehicle names such as ``uav_1``), ``position``
    (``[x, y]``), ``target`` (``true``/``false``, only where the truth is known: intercept and
    identification results), ``range_pct``/``curve_pct`` and ``reason``.
    """

    type: str
    t: float
    fields: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.type not in EVENT_TYPES:
            raise ValueError(f'event type: must be one of {", ".join(EVENT_TYPES)}, '
                             f'got {self.type!r}')

    def to_dict(self) -> dict:
        out = {'t': round(float(self.t), 3), 'type': self.type}
        for k, v in self.fields.items():
            out[k] = _plain(v)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(', ', ': '))

    @classmethod
    def from_dict(cls, d: dict) -> 'Event':
        d = dict(d)
        typ = d.pop('type')
        t = d.pop('t')
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f'event t: must be a finite number, got {t!r}')
        return cls(typ, float(t), d)


def _plain(v):
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return round(float(v), 3)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v
