"""The lost person's motion model (paper Section 2.1, eq. 1), simulated on a terrain.

A target walks a sequence of straight segments.  Segment ``i`` has length
``d_i ~ U(0, d_max)`` and heading ``theta_i ~ N(theta_t, sigma_theta)``, where ``theta_t`` is
the bearing of the target's *current position* from the LKP (the paper's Fig. 1: ``d_t`` and
``theta_t`` locate the target relative to the LKP).  The first heading, drawn at the LKP
where no bearing exists, is uniform on ``[0, 2 pi)``.  Each target keeps one flat-ground
walking speed for the whole walk, drawn from ``N(speed_mean, speed_std)`` truncated to
positive values (:func:`sample_speeds`); the terrain scales it, cell by cell, by
:meth:`Terrain.walk_speed_factor` (Tobler's hiking function on the slope along the heading,
slower under trees).

The simulation is event driven and exact for the grid terrain: within a cell the slope and
the tree cover are constant, so each target advances to the nearest of (the end of its
segment, the edge of its cell, the end of the time step) and the factor is re-evaluated in
the next cell.  On terrain that :attr:`Terrain.is_flat` reports flat there are no cells to
cross and a target jumps from segment end to segment end.  Obstacle cells are never entered:
a target that would cross into one stops at the cell edge, its segment ends there and it
draws a new heading.  A target walled in so that ``max_turns`` consecutive new headings all
point into obstacles pauses for ``STUCK_WAIT_S`` before it tries again (the pause is part of
the walk's state, so it does not depend on how the time is divided into steps).  Outside the terrain grid the
world is flat and open.

The walk goes in passes over the targets (state arrays of shape ``(n,)`` and ``(n, 2)``),
each moving every unfinished target by one piece, in chunks of targets to bound memory.  The
passes run compiled (:mod:`.walk_kernel`) and hand the segments that ended back to the
walker, which draws the next ones (:meth:`TargetWalker._new_segments`); the numpy passes
(:meth:`TargetWalker._run_numpy`) are the reference they match bit for bit.  All randomness
comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi
#: How far (m) a target steps past a cell edge so that it is located in the next cell.
EDGE_EPS_M = 1e-6
#: Pause (s) of a target whose ``max_turns`` consecutive new headings all hit obstacles.
STUCK_WAIT_S = 10.0
#: Default number of targets simulated at once.
DEFAULT_CHUNK = 50_000


def sample_speeds(model, n: int, rng: np.random.Generator) -> np.ndarray:
    """Flat-ground walking speeds (m/s), shape ``(n,)``: ``N(speed_mean_mps, speed_std_mps)``
    truncated to strictly positive values (non-positive draws are drawn again)."""
    n = int(n)
    mu, sd = float(model.speed_mean_mps), float(model.speed_std_mps)
    if not mu > 0 or not sd >= 0:
        raise ValueError(f'speed_mean_mps must be positive and speed_std_mps not negative, '
                         f'got {mu!r}, {sd!r}')
    if sd == 0.0:
        return np.full(n, mu)
    v = rng.normal(mu, sd, size=n)
    bad = np.flatnonzero(v <= 0.0)
    while bad.size:
        v[bad] = rng.normal(mu, sd, size=bad.size)
        bad = bad[v[bad] <= 0.0]
    return v


@dataclass
class PathSegments:
    """The segments the targets started, padded to the longest walk with NaN.

    ``start_t_s`` (n, S): time each segment began; ``start_xy`` (n, S, 2): where (map frame);
    ``heading_rad`` (n, S): its heading; ``length_m`` (n, S): the drawn length ``d_i`` (the
    walked length is shorter when an obstacle or the end of the simulation cut it);
    ``count`` (n,): number of valid entries per target; ``speed_mps`` (n,): each target's
    flat-ground walking speed.
    """

    start_t_s: np.ndarray
    start_xy: np.ndarray
    heading_rad: np.ndarray
    length_m: np.ndarray
    count: np.ndarray
    speed_mps: np.ndarray


class TargetWalker:
    """State of ``n`` targets walking the model on a terrain; :meth:`run` and :meth:`advance`
    move them.

    Attributes (all per target): ``xy`` (n, 2) position, ``heading_rad`` (n,) current heading,
    ``remaining_m`` (n,) length left on the current segment, ``speed_mps`` (n,) flat-ground
    speed; ``t_s`` is the common clock (s since the walk began).

    Random draws, in this order (a subclass may serve them from per-target streams): at
    construction ``rng.uniform(0, 2 pi, n)`` (first headings) then ``rng.uniform(0, d_max,
    n)`` (first lengths), unless ``speeds`` is None, in which case :func:`sample_speeds` draws
    first; then, each time the segments of the targets ``idx`` end, :meth:`_new_segments`
    draws ``rng.standard_normal(k)``, ``rng.uniform(0, 2 pi, m)`` for the ``m`` of them that
    stand exactly on the LKP (only when ``m > 0``) and ``rng.uniform(0, d_max, k)``.
    """

    def __init__(self, model, terrain, n: int, rng: np.random.Generator, *,
                 start_xy=(0.0, 0.0), lkp=(0.0, 0.0), speeds=None, t0_s: float = 0.0,
                 max_turns: int = 32, record_segments: bool = False):
        self.model = model
        self.terrain = terrain
        self.rng = rng
        self.n = int(n)
        self.lkp = np.asarray(lkp, dtype=float).reshape(2)
        self.sigma = float(model.sigma_theta_rad)
        self.d_max = float(model.d_max_m)
        if not self.d_max > 0:
            raise ValueError(f'd_max_m must be positive, got {self.d_max!r}')
        self.max_turns = int(max_turns)
        start = np.asarray(start_xy, dtype=float)
        self.xy = np.array(np.broadcast_to(start, (self.n, 2)), dtype=float, order='C')
        if terrain is not None and terrain.has_obstacles and self.n:
            if not np.all(terrain.traversable(self.xy)):
                raise ValueError(f'start_xy: inside an obstacle: {start.tolist()}')
        if speeds is None:
            self.speed_mps = sample_speeds(model, self.n, rng)
        else:
            self.speed_mps = np.array(np.broadcast_to(np.asarray(speeds, float), (self.n,)))
            if np.any(~(self.speed_mps > 0)):
                raise ValueError('speeds: must all be positive')
        self.t_s = float(t0_s)
        self._exact_flat = terrain is None or terrain.is_flat
        self._obst = terrain is not None and terrain.has_obstacles
        self.heading_rad = rng.uniform(0.0, TWO_PI, size=self.n)
        self.remaining_m = rng.uniform(0.0, self.d_max, size=self.n)
        self._cos = np.cos(self.heading_rad)
        self._sin = np.sin(self.heading_rad)
        self._turns = np.zeros(self.n, dtype=np.int64)  # consecutive blocked headings
        self._wait = np.zeros(self.n)  # pause left (s)
        self._log = [] if record_segments else None
        if self._log is not None:
            self._record(np.arange(self.n), np.full(self.n, self.t_s))

    # ------------------------------------------------------------------ internals
    def _record(self, idx, t):
        self._log.append((idx.copy(), np.asarray(t, float).copy(), self.xy[idx].copy(),
                          self.heading_rad[idx].copy(), self.remaining_m[idx].copy()))

    def _new_segments(self, idx, t_event=None):
        """Draw the next heading (about the bearing from the LKP) and length for ``idx``."""
        if idx.size == 0:
            return
        rel = self.xy[idx] - self.lkp
        bearing = np.arctan2(rel[:, 1], rel[:, 0])
        at_lkp = (rel[:, 0] == 0.0) & (rel[:, 1] == 0.0)
        noise = self.rng.standard_normal(idx.size)
        h = bearing + self.sigma * noise
        if at_lkp.any():  # no bearing at the LKP itself: uniform, as the first heading
            h[at_lkp] = self.rng.uniform(0.0, TWO_PI, size=int(at_lkp.sum()))
        self.heading_rad[idx] = h
        self._cos[idx] = np.cos(h)
        self._sin[idx] = np.sin(h)
        self.remaining_m[idx] = self.rng.uniform(0.0, self.d_max, size=idx.size)
        if self._log is not None:
            self._record(idx, t_event)

    def _piece(self, p, c, s, rem, ta, v0):
        """One straight piece for each of k targets at ``p`` (k, 2) heading (c, s) with
        ``rem`` m of segment and ``ta`` s of time left: returns the new points, the distance,
        the speed used, and masks (time used up, segment ended, blocked)."""
        tr = self.terrain
        if self._exact_flat:
            v = v0
            reach = v * ta
            d = np.minimum(rem, reach)
            q = p + d[:, None] * np.stack([c, s], axis=1)
            time_done = reach <= rem
            return q, d, v, time_done, ~time_done, np.zeros(p.shape[0], bool)
        res = tr.resolution_m
        ox, oy = tr.origin_xy
        ny, nx = tr.shape
        fx = np.floor((p[:, 0] - ox) / res)
        fy = np.floor((p[:, 1] - oy) / res)
        inside = (fx >= 0) & (fx < nx) & (fy >= 0) & (fy < ny)
        ix = np.clip(fx, 0, nx - 1).astype(np.intp)
        iy = np.clip(fy, 0, ny - 1).astype(np.intp)
        v = v0 * tr.walk_factor_cells(iy, ix, inside, c, s)
        reach = v * ta
        # distance to the edge of the cell (the lattice continues outside the grid)
        with np.errstate(divide='ignore', invalid='ignore'):
            tx = np.where(c != 0, (ox + (fx + (c > 0)) * res - p[:, 0]) / c, np.inf)
            ty = np.where(s != 0, (oy + (fy + (s > 0)) * res - p[:, 1]) / s, np.inf)
        cap = np.maximum(np.minimum(tx, ty), 0.0) + EDGE_EPS_M
        d = np.minimum(np.minimum(rem, reach), cap)
        cap_hit = (cap < rem) & (cap < reach)
        q = p + d[:, None] * np.stack([c, s], axis=1)
        blocked = np.zeros(p.shape[0], bool)
        if self._obst and cap_hit.any():
            k = np.flatnonzero(cap_hit)
            blocked[k] = ~tr.traversable(q[k])
            if blocked.any():
                b = np.flatnonzero(blocked)
                d[b] = np.maximum(d[b] - 2.0 * EDGE_EPS_M, 0.0)
                q[b] = p[b] + d[b, None] * np.stack([c[b], s[b]], axis=1)
                # A retreat that lands on the far side of a cell edge through rounding
                # stays where it was.
                bad = ~tr.traversable(q[b])
                if bad.any():
                    d[b[bad]] = 0.0
                    q[b[bad]] = p[b[bad]]
        time_done = (reach <= rem) & ~cap_hit & ~blocked
        seg_done = ((rem <= reach) & ~cap_hit) | blocked
        return q, d, v, time_done, seg_done, blocked

    def _pause(self, idx, tau):
        """Spend the pause of targets ``idx`` out of their time left ``tau``."""
        if idx.size:
            w = np.minimum(self._wait[idx], tau[idx])
            self._wait[idx] -= w
            tau[idx] -= w

    # ------------------------------------------------------------------ stepping
    def run(self, times_s) -> np.ndarray:
        """Walk every target on to each of the increasing ``times_s`` (s on the walker's
        clock, none before :attr:`t_s`); returns the positions there, shape
        ``(n, len(times_s), 2)``.  One event loop covers all the times, so reporting many
        times costs little more than reporting the last one."""
        times = np.atleast_1d(np.asarray(times_s, dtype=float))
        K = times.size
        out = np.empty((self.n, K, 2))
        if K == 0:
            return out
        if times[0] < self.t_s - 1e-9 or np.any(np.diff(times) < 0):
            raise ValueError(f'times_s: must be increasing from the walker clock '
                             f'{self.t_s:g}, got {times[0]:g} first')
        if self.n == 0:
            self.t_s = float(times[-1])
            return out
        if self.compiled:
            self._run_compiled(times, out)
        else:
            self._run_numpy(times, out)
        self.t_s = float(times[-1])
        return out

    #: Whether :meth:`run` uses the compiled passes (:mod:`.walk_kernel`: the same walk, bit
    #: for bit); False selects the numpy passes, the reference.
    compiled = True

    def _run_compiled(self, times, out):
        from wisar_msgs_py.terrain import _TOBLER_FLAT, FOREST_WALK_FACTOR

        from .walk_kernel import walk_passes

        tr = self.terrain
        if not self.xy.flags.c_contiguous:  # the kernel's one layout, and updated in place
            self.xy = np.ascontiguousarray(self.xy)
        if self._exact_flat:
            geo = (0.0, 0.0, 1.0, 1, 1, np.zeros(1), np.zeros(1), np.zeros(1, bool),
                   np.zeros(1, bool))
        else:
            ny, nx = tr.shape
            geo = (float(tr.origin_xy[0]), float(tr.origin_xy[1]), float(tr.resolution_m),
                   int(nx), int(ny), tr._gx, tr._gy, tr._trees_flat, tr._obstacles_flat)
        rest = (self.xy, self.remaining_m, self._cos, self._sin, self._turns, self._wait,
                self.speed_mps, self.max_turns, self._exact_flat, bool(self._obst),
                bool(tr is not None and tr.has_trees), *geo, _TOBLER_FLAT,
                FOREST_WALK_FACTOR, EDGE_EPS_M, STUCK_WAIT_S)
        k = np.zeros(self.n, dtype=np.int64)  # next report of each target
        tcur = np.full(self.n, self.t_s)  # each target's own clock
        tau = np.maximum(times[0] - tcur, 0.0)  # time to its next report
        active = np.arange(self.n, dtype=np.int64)
        fin = np.empty(self.n, dtype=np.int64)
        na, finish = self.n, False
        while True:
            nf, na = walk_passes(times, out, k, tcur, tau, active, na, finish, fin, *rest)
            if nf == 0:
                return
            idx = fin[:nf].copy()
            self._new_segments(idx, tcur[idx] if self._log is not None else None)
            finish = True

    def _run_numpy(self, times, out):
        """The walk as numpy passes over the targets: the reference the compiled passes
        follow (the tests compare the two; ``compiled = False`` selects it)."""
        K = times.size
        k = np.zeros(self.n, dtype=np.intp)  # next report of each target
        tcur = np.full(self.n, self.t_s)  # each target's own clock
        tau = np.maximum(times[0] - tcur, 0.0)  # time to its next report
        active = np.arange(self.n)
        while active.size:
            wait = self._wait[active] > 0.0 if self._obst else None
            if wait is not None and wait.any():
                wi = active[wait]
                before = tau[wi].copy()
                self._pause(wi, tau)
                tcur[wi] += before - tau[wi]
                mv = active[~wait]
            else:
                mv = active
            if mv.size:
                # All targets moving (the usual case): views instead of gathers.
                full = mv.size == self.n
                I = slice(None) if full else mv

                def sub(mask):
                    return np.flatnonzero(mask) if full else mv[mask]

                tm = tau[I]
                q, d, v, time_done, seg_done, blocked = self._piece(
                    self.xy[I], self._cos[I], self._sin[I], self.remaining_m[I], tm,
                    self.speed_mps[I])
                self.xy[I] = q
                used = np.where(time_done, tm, d / v)
                tcur[I] += np.where(time_done, tm, np.minimum(used, tm))
                tau[I] = np.where(time_done, 0.0, np.maximum(tm - used, 0.0))
                rem = self.remaining_m[I] - d
                rem[seg_done] = 0.0
                self.remaining_m[I] = rem
                if self._obst:
                    stuck = blocked & (d <= 2.0 * EDGE_EPS_M)
                    if full:
                        self._turns[~stuck] = 0
                    else:
                        self._turns[mv[~stuck]] = 0
                    if stuck.any():
                        st = sub(stuck)
                        self._turns[st] += 1
                        over = st[self._turns[st] >= self.max_turns]
                        self._turns[over] = 0
                        self._wait[over] = STUCK_WAIT_S
                fin = sub(seg_done)
                self._new_segments(fin, tcur[fin] if self._log is not None else None)
            # reports: targets whose time to the next report is used up
            rep = active[tau[active] <= 0.0]
            if rep.size:
                kr = k[rep]
                out[rep, kr] = self.xy[rep]
                tcur[rep] = times[kr]
                k[rep] = kr + 1
                more = rep[k[rep] < K]
                # later reports at the same time are filled at once
                while more.size:
                    same = more[times[k[more]] <= tcur[more]]
                    if not same.size:
                        break
                    out[same, k[same]] = self.xy[same]
                    k[same] += 1
                    more = more[k[more] < K]
                tau[more] = times[k[more]] - tcur[more]
            active = active[k[active] < K]

    def advance(self, dt_s: float) -> np.ndarray:
        """Walk every target for ``dt_s`` seconds; returns the new positions (n, 2)."""
        dt = float(dt_s)
        if dt < 0:
            raise ValueError(f'dt_s: must not be negative, got {dt!r}')
        if dt == 0 or self.n == 0:
            self.t_s += dt
            return self.xy
        self.run([self.t_s + dt])
        return self.xy

    def segments(self) -> PathSegments:
        """The segments started so far (needs ``record_segments=True``)."""
        if self._log is None:
            raise ValueError('segments: the walker was made without record_segments=True')
        idx = np.concatenate([e[0] for e in self._log])
        t = np.concatenate([e[1] for e in self._log])
        xy = np.concatenate([e[2] for e in self._log])
        hd = np.concatenate([e[3] for e in self._log])
        ln = np.concatenate([e[4] for e in self._log])
        order = np.lexsort((np.arange(idx.size), idx))  # by target, then in drawing order
        idx, t, xy, hd, ln = idx[order], t[order], xy[order], hd[order], ln[order]
        count = np.bincount(idx, minlength=self.n)
        first = np.concatenate([[0], np.cumsum(count)[:-1]])
        col = np.arange(idx.size) - first[idx]
        S = int(count.max()) if self.n else 0
        out_t = np.full((self.n, S), np.nan)
        out_xy = np.full((self.n, S, 2), np.nan)
        out_h = np.full((self.n, S), np.nan)
        out_l = np.full((self.n, S), np.nan)
        out_t[idx, col] = t
        out_xy[idx, col] = xy
        out_h[idx, col] = hd
        out_l[idx, col] = ln
        return PathSegments(out_t, out_xy, out_h, out_l, count, self.speed_mps.copy())


def simulate_paths(model, terrain, n: int, times_s, rng: np.random.Generator, *,
                   start_xy=(0.0, 0.0), lkp=(0.0, 0.0), speeds=None,
                   return_segments: bool = False, chunk: int = DEFAULT_CHUNK,
                   max_turns: int = 32):
    """Positions of ``n`` independent targets that leave ``start_xy`` at time 0.

    ``model``: a :class:`~wisar_msgs_py.scenario.MotionModel`; ``terrain``: a
    :class:`~wisar_msgs_py.terrain.Terrain` (or None for flat open ground); ``times_s``:
    increasing times (s, >= 0; need not start at 0); ``lkp``: the point the headings drift
    away from; ``speeds``: optional flat-ground speeds (n,) instead of drawing them.

    Returns ``positions`` of shape ``(n, len(times_s), 2)`` (map frame, metres), and with
    ``return_segments=True`` also a :class:`PathSegments` (segments started up to the last
    time).  The result is exact for the event model (no time-step error), so ``times_s``
    only chooses where positions are reported.  Targets are simulated ``chunk`` at a time;
    for a given seed the result depends on ``chunk`` (keep the default for reproducibility).
    """
    n = int(n)
    times = np.atleast_1d(np.asarray(times_s, dtype=float))
    if times.ndim != 1:
        raise ValueError('times_s: must be one-dimensional')
    if times.size and (times[0] < 0 or np.any(np.diff(times) < 0) or
                       not np.all(np.isfinite(times))):
        raise ValueError('times_s: must be finite, non-negative and increasing')
    if speeds is not None:
        speeds = np.broadcast_to(np.asarray(speeds, float), (n,))
    out = np.empty((n, times.size, 2))
    segs = []
    chunk = max(1, int(chunk))
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        w = TargetWalker(model, terrain, b - a, rng, start_xy=start_xy, lkp=lkp,
                         speeds=None if speeds is None else speeds[a:b],
                         max_turns=max_turns, record_segments=return_segments)
        out[a:b] = w.run(times)
        if return_segments:
            segs.append(w.segments())
    if not return_segments:
        return out
    if not segs:
        e = np.empty((0, 0))
        return out, PathSegments(e, np.empty((0, 0, 2)), e, e, np.zeros(0, np.int64),
                                 np.empty(0))
    S = max(sg.start_t_s.shape[1] for sg in segs)

    def pad(x, fill=np.nan):
        w = [(0, 0), (0, S - x.shape[1])] + [(0, 0)] * (x.ndim - 2)
        return np.pad(x, w, constant_values=fill)

    return out, PathSegments(
        np.concatenate([pad(sg.start_t_s) for sg in segs]),
        np.concatenate([pad(sg.start_xy) for sg in segs]),
        np.concatenate([pad(sg.heading_rad) for sg in segs]),
        np.concatenate([pad(sg.length_m) for sg in segs]),
        np.concatenate([sg.count for sg in segs]),
        np.concatenate([sg.speed_mps for sg in segs]))
