"""The iso-probability curve table x_c(theta, t, p) and its interpolation.

:class:`IsoCurves` holds, for each time of a grid, each percentile and each bearing bin, the
radial distance from the LKP that the p-th percentile target can have reached in that
direction (paper Section 3.1).  It is built by the Monte Carlo in
:mod:`wisar_coordinator.isoprob` (or, in tests, from any table) and gives the planners a
continuous ``x_c(theta, t, p)``: linear in time and percentile, periodic and linear in
bearing over a table that the builder has already smoothed.  Piecewise-linear interpolation
keeps the table's monotonicity in percentile and time exactly (a cubic one would not), and
the builder's smoothing across bearing (a few degrees) makes the curves visually smooth.

Conventions: ``theta`` radians counter-clockwise from +x about the LKP; ``t`` seconds since
the target left the LKP; ``p`` percent in [0, 100]; radii in metres.  Every query broadcasts
its arguments like numpy.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


class IsoCurves:
    """Iso-probability curves on a (time, percentile, bearing) grid.

    ``times_s``: shape ``(nt,)`` increasing; ``percentiles``: shape ``(np,)`` increasing, in
    [0, 100]; ``bearings_rad``: shape ``(nb,)``, ``2*pi*k/nb``; ``radius_m``: shape
    ``(nt, np, nb)``, non-decreasing along the percentile axis.  Times before the first grid
    time are clamped to it, as are times after the last; percentiles are clamped to the grid.
    """

    def __init__(self, times_s, percentiles, bearings_rad, radius_m, lkp=(0.0, 0.0)):
        self.times_s = np.ascontiguousarray(times_s, dtype=float)
        self.percentiles = np.ascontiguousarray(percentiles, dtype=float)
        self.bearings_rad = np.ascontiguousarray(bearings_rad, dtype=float)
        self.radius_m = np.ascontiguousarray(radius_m, dtype=float)
        self.lkp = np.asarray(lkp, dtype=float).reshape(2)
        nt, npc, nb = self.times_s.size, self.percentiles.size, self.bearings_rad.size
        if self.radius_m.shape != (nt, npc, nb):
            raise ValueError(f'radius_m: shape {self.radius_m.shape}, expected {(nt, npc, nb)}')
        if not np.all(np.isfinite(self.radius_m)) or np.any(self.radius_m < 0):
            raise ValueError('radius_m: must be finite and not negative')
        if nt < 1 or npc < 2 or nb < 3:
            raise ValueError('IsoCurves: needs at least 1 time, 2 percentiles and 3 bearings')
        if nt > 1 and np.any(np.diff(self.times_s) <= 0):
            raise ValueError('times_s: must be strictly increasing')
        if np.any(np.diff(self.percentiles) <= 0):
            raise ValueError('percentiles: must be strictly increasing')
        expected = TWO_PI * np.arange(nb) / nb
        if not np.allclose(self.bearings_rad, expected, atol=1e-9):
            raise ValueError('bearings_rad: must be 2*pi*k/nb, k = 0..nb-1')
        self._dtheta = TWO_PI / nb
        # Padded copy so that bearing interpolation wraps without a modulo on the upper index.
        self._table = np.concatenate([self.radius_m, self.radius_m[:, :, :1]], axis=2)
        self._mean_table = None  # radius_m's mean over bearing, built when first needed

    # ------------------------------------------------------------------ basic queries
    def _time_index(self, t):
        ts = self.times_s
        if ts.size == 1:
            z = np.zeros(np.shape(t), dtype=np.intp)
            return z, z, np.zeros(np.shape(t))
        t = np.clip(np.asarray(t, dtype=float), ts[0], ts[-1])
        i = np.clip(np.searchsorted(ts, t, side='right') - 1, 0, ts.size - 2)
        f = (t - ts[i]) / (ts[i + 1] - ts[i])
        return i, i + 1, f

    def _pct_index(self, p):
        ps = self.percentiles
        p = np.clip(np.asarray(p, dtype=float), ps[0], ps[-1])
        j = np.clip(np.searchsorted(ps, p, side='right') - 1, 0, ps.size - 2)
        g = (p - ps[j]) / (ps[j + 1] - ps[j])
        return j, j + 1, g

    def radius(self, theta, t, p):
        """Radius (m) of the p% curve at bearing ``theta`` and time ``t``."""
        # The indices and weights of each argument are worked out on its own shape, and only
        # the look-ups and the blend are broadcast: the same operations on every element as
        # with the arguments broadcast first, at a fraction of the cost for a grid of bearings
        # against times (mean_radius, percentile_of).
        theta, t, p = (np.asarray(theta, float), np.asarray(t, float), np.asarray(p, float))
        u = np.mod(theta, TWO_PI) / self._dtheta
        k = np.minimum(np.floor(u).astype(np.intp), self.bearings_rad.size - 1)
        h = u - k
        i0, i1, f = self._time_index(t)
        j0, j1, g = self._pct_index(p)
        T = self._table

        def at(i, j):
            return (1 - h) * T[i, j, k] + h * T[i, j, k + 1]

        r0 = (1 - g) * at(i0, j0) + g * at(i0, j1)
        r1 = (1 - g) * at(i1, j0) + g * at(i1, j1)
        return (1 - f) * r0 + f * r1

    def point(self, theta, t, p):
        """Point x_c(theta, t, p) in the map frame, shape ``broadcast + (2,)``."""
        r = self.radius(theta, t, p)
        theta = np.broadcast_to(np.asarray(theta, float), r.shape)
        return np.stack([self.lkp[0] + r * np.cos(theta), self.lkp[1] + r * np.sin(theta)],
                        axis=-1)

    def bearing_of(self, xy):
        """Bearing (rad, in [0, 2*pi)) of points about the LKP."""
        xy = np.asarray(xy, dtype=float)
        return np.mod(np.arctan2(xy[..., 1] - self.lkp[1], xy[..., 0] - self.lkp[0]), TWO_PI)

    def percentile_of(self, xy, t):
        """The percentile whose curve passes through each point at time ``t`` (clamped to
        [0, 100]); the inverse of :meth:`radius` along the percentile axis."""
        xy = np.asarray(xy, dtype=float)
        th = self.bearing_of(xy)
        d = np.hypot(xy[..., 0] - self.lkp[0], xy[..., 1] - self.lkp[1])
        th, t, d = np.broadcast_arrays(th, np.asarray(t, float), d)
        radii = np.maximum.accumulate(
            self.radius(th[..., None], t[..., None], self.percentiles), axis=-1)  # (..., np)
        ps = self.percentiles
        k = np.clip(np.sum(radii < d[..., None], axis=-1), 1, ps.size - 1)
        r_lo = np.take_along_axis(radii, (k - 1)[..., None], -1)[..., 0]
        r_hi = np.take_along_axis(radii, k[..., None], -1)[..., 0]
        frac = np.clip((d - r_lo) / np.maximum(r_hi - r_lo, 1e-12), 0.0, 1.0)
        return ps[k - 1] + frac * (ps[k] - ps[k - 1])

    def length(self, t, p, n_bearings: int | None = None):
        """Length (m) of the closed p% curve at time ``t`` (polygon through the bearings)."""
        nb = n_bearings or self.bearings_rad.size
        th = TWO_PI * np.arange(nb + 1) / nb
        t = np.asarray(t, float)
        p = np.asarray(p, float)
        shape = np.broadcast(t, p).shape
        pts = self.point(th.reshape((1,) * len(shape) + (-1,)), t[..., None], p[..., None])
        seg = np.diff(pts, axis=-2)
        return np.sum(np.hypot(seg[..., 0], seg[..., 1]), axis=-1).reshape(shape)

    def mean_radius(self, t, p):
        """Mean over the table's bearings of the p% radius at time ``t``.  The
        interpolation is linear in the table, so this is the same blend in time and
        percentile of the table's means over bearing (up to rounding), without a look-up
        per bearing."""
        i0, i1, f = self._time_index(t)
        j0, j1, g = self._pct_index(p)
        if self._mean_table is None:
            self._mean_table = self.radius_m.mean(axis=2)
        M = self._mean_table
        r0 = (1 - g) * M[i0, j0] + g * M[i0, j1]
        r1 = (1 - g) * M[i1, j0] + g * M[i1, j1]
        return (1 - f) * r0 + f * r1

    def with_origin(self, lkp, time_offset_s: float = 0.0) -> 'IsoCurves':
        """The same curves re-centred on ``lkp`` with every time shifted by the offset
        (used after a clue: the model restarts at the clue's place and time)."""
        return IsoCurves(self.times_s + time_offset_s, self.percentiles, self.bearings_rad,
                         self.radius_m, lkp)

    # ------------------------------------------------------------------ files
    def to_npz(self, path):
        np.savez_compressed(path, times_s=self.times_s, percentiles=self.percentiles,
                            bearings_rad=self.bearings_rad, radius_m=self.radius_m,
                            lkp=self.lkp)

    @classmethod
    def from_npz(cls, path) -> 'IsoCurves':
        with np.load(path) as d:
            return cls(d['times_s'], d['percentiles'], d['bearings_rad'], d['radius_m'],
                       d['lkp'])
