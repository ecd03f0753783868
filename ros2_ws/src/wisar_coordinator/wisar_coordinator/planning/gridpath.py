"""Fastest UGV paths on a terrain-cost grid (paper Sections 4.1.2 and 4.2.3).

A :class:`GridPlanner` covers a rectangular window of the map with square cells (by default
the terrain's own cells) and builds the directed 8-neighbour graph whose edge ``u -> v``
costs the travel time ``length / (speed * terrain.ugv_speed_factor(u, heading))``: the UGV's
speed depends on where it is and where it heads (eq. 17).  Cells holding any obstacle are
removed, and a diagonal move is allowed only when both cells it cuts past are free (no
corner cutting).  Shortest travel times and paths come from
:func:`scipy.sparse.csgraph.dijkstra`, or for one path to one goal from A*
(:mod:`.astar_kernel`, ``path(..., goal_directed=True)``: the same travel time, fewer cells
searched).  Outside the terrain grid the world is flat and open.
"""

from __future__ import annotations

import math

import numpy as np

_DIRS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))  # (dy, dx)


class GridPlanner:
    """Travel-time graph over ``bbox = (xmin, xmax, ymin, ymax)`` for a UGV of
    ``speed_mps`` on ``terrain`` (cells of ``resolution_m``, default the terrain's)."""

    def __init__(self, terrain, speed_mps: float, bbox, resolution_m: float | None = None):
        from scipy.sparse import csr_matrix

        if not speed_mps > 0:
            raise ValueError(f'speed_mps: must be positive, got {speed_mps!r}')
        res = float(resolution_m or terrain.resolution_m)
        x0, x1, y0, y1 = (float(b) for b in bbox)
        # Align the window to the terrain grid so that cells coincide when res matches.
        ox, oy = terrain.origin_xy
        x0 = ox + math.floor((x0 - ox) / res) * res
        y0 = oy + math.floor((y0 - oy) / res) * res
        nx = max(2, int(math.ceil((x1 - x0) / res)))
        ny = max(2, int(math.ceil((y1 - y0) / res)))
        self.terrain, self.speed, self.res = terrain, float(speed_mps), res
        self.origin = (x0, y0)
        self.shape = (ny, nx)
        xs = x0 + (np.arange(nx) + 0.5) * res
        ys = y0 + (np.arange(ny) + 0.5) * res
        self.xs, self.ys = xs, ys
        cx, cy = np.meshgrid(xs, ys)  # (ny, nx)
        centres = np.stack([cx, cy], axis=-1)
        # A cell is blocked if any terrain cell it overlaps is an obstacle.
        sub = max(1, int(math.ceil(res / terrain.resolution_m)))
        # The speed factor of every cell along each of the eight headings, from one look-up
        # of the cells' slopes and obstacles.
        factors = terrain.ugv_speed_factors(centres, [math.atan2(dy, dx) for dy, dx in _DIRS])
        blocked = np.zeros((ny, nx), bool)
        if terrain.has_obstacles and sub == 1:
            blocked = factors[0] == 0.0  # one terrain cell per cell: 0 exactly where blocked
        elif terrain.has_obstacles:
            offs = (np.arange(sub) + 0.5) / sub - 0.5
            for a in offs:
                for b in offs:
                    pts = centres + np.array([a * res, b * res])
                    blocked |= ~terrain.traversable(pts)
        self.blocked = blocked
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, w = [], [], []
        fastest = 0.0  # the fastest speed of any edge (m/s), for A*'s lower bound
        for (dy, dx), f_all in zip(_DIRS, factors):
            ys_src = slice(max(0, -dy), ny - max(0, dy))
            xs_src = slice(max(0, -dx), nx - max(0, dx))
            ys_dst = slice(max(0, dy), ny - max(0, -dy))
            xs_dst = slice(max(0, dx), nx - max(0, -dx))
            ok = ~blocked[ys_src, xs_src] & ~blocked[ys_dst, xs_dst]
            if dx and dy:
                ys_a = slice(max(0, -dy), ny - max(0, dy))
                xs_b = slice(max(0, -dx), nx - max(0, dx))
                side1 = blocked[ys_dst, xs_b]  # (y + dy, x)
                side2 = blocked[ys_a, xs_dst]  # (y, x + dx)
                ok &= ~side1 & ~side2
            f = f_all[ys_src, xs_src]
            length = res * math.hypot(dx, dy)
            ok &= f > 0
            src = idx[ys_src, xs_src][ok]
            dst = idx[ys_dst, xs_dst][ok]
            rows.append(src)
            cols.append(dst)
            w.append(length / (self.speed * f[ok]))
            if ok.any():
                fastest = max(fastest, self.speed * float(f[ok].max()))
        rows, cols, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        self.graph = csr_matrix((w, (rows, cols)), shape=(ny * nx, ny * nx))
        # 1 / the fastest edge speed, shrunk by a hair so that rounding cannot make the
        # straight-line bound exceed an edge's cost
        self._inv_fastest = (1.0 - 1e-9) / fastest if fastest > 0 else 0.0
        self._centres = None
        self._free = None
        self._runs: dict = {}

    # ------------------------------------------------------------------ cells
    def cell_of(self, xy):
        """Flat cell index of points (clipped to the window) and whether they lie inside."""
        xy = np.asarray(xy, float)
        ny, nx = self.shape
        fx = np.floor((xy[..., 0] - self.origin[0]) / self.res)
        fy = np.floor((xy[..., 1] - self.origin[1]) / self.res)
        inside = (fx >= 0) & (fx < nx) & (fy >= 0) & (fy < ny)
        ix = np.clip(fx, 0, nx - 1).astype(np.intp)
        iy = np.clip(fy, 0, ny - 1).astype(np.intp)
        return iy * nx + ix, inside

    def centre(self, cell):
        ny, nx = self.shape
        cell = np.asarray(cell)
        return np.stack([self.xs[cell % nx], self.ys[cell // nx]], axis=-1)

    def free(self, xy):
        """True where points are inside the window and in a free cell."""
        c, inside = self.cell_of(xy)
        return inside & ~self.blocked.reshape(-1)[c]

    def nearest_free_cell(self, xy) -> int:
        """The free cell nearest a point (the point's own cell when it is free)."""
        x, y = (float(v) for v in np.asarray(xy, float).reshape(2))
        ny, nx = self.shape
        # the point's own cell as cell_of finds it, in Python floats (a path looks up two)
        ix = math.floor((x - self.origin[0]) / self.res)
        iy = math.floor((y - self.origin[1]) / self.res)
        if 0 <= ix < nx and 0 <= iy < ny and not self.blocked[iy, ix]:
            return iy * nx + ix
        if self._free is None:  # the free cells and their centres, found once
            free = np.flatnonzero(~self.blocked.reshape(-1))
            self._free = (free, self.centre(free))
        free, centres = self._free
        if free.size == 0:
            raise ValueError('GridPlanner: every cell of the window is blocked')
        d = np.hypot(*(centres - np.asarray(xy, float)).T)
        return int(free[np.argmin(d)])

    # ------------------------------------------------------------------ searches
    def run(self, start_xy, limit_s: float = np.inf):
        """Dijkstra from the free cell nearest ``start_xy``: ``(times (ny*nx,), preds,
        source)``, times in seconds from the source cell (``inf`` where unreachable)."""
        from scipy.sparse.csgraph import dijkstra

        src = self.nearest_free_cell(start_xy)
        key = (src, float(limit_s))
        if key not in self._runs:
            dist, pred = dijkstra(self.graph, directed=True, indices=src,
                                  return_predecessors=True, limit=limit_s)
            self._runs[key] = (dist, pred)
        dist, pred = self._runs[key]
        return dist, pred, src

    def run_to(self, start_xy, goal_cell: int, limit_s: float = np.inf):
        """A* from the free cell nearest ``start_xy`` to ``goal_cell``
        (:func:`.astar_kernel.astar`): ``(times, preds, source)`` as :meth:`run`, exact
        for the goal and the cells it settled (``inf`` elsewhere)."""
        from .astar_kernel import astar

        src = self.nearest_free_cell(start_xy)
        if self._centres is None:
            c = self.centre(np.arange(self.shape[0] * self.shape[1]))
            self._centres = (np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]))
        g = self.graph
        dist, pred = astar(g.indptr, g.indices, g.data, self._centres[0], self._centres[1],
                           src, int(goal_cell), self._inv_fastest, float(limit_s))
        return dist, pred, src

    def time_to(self, start_xy, goal_xy, limit_s: float = np.inf):
        """Travel times (s) from ``start_xy`` to each goal point (``inf`` if unreachable or
        outside the window); includes the straight legs between points and cell centres."""
        dist, _, src = self.run(start_xy, limit_s)
        goal = np.asarray(goal_xy, float)
        c, inside = self.cell_of(goal)
        t = np.where(inside, dist[c], np.inf)
        # the legs from the start to its cell's centre and from each goal's cell centre to
        # the goal, timed together
        legs = self.leg_time(np.concatenate([np.asarray(start_xy, float).reshape(1, 2),
                                             self.centre(c).reshape(-1, 2)]),
                             np.concatenate([self.centre(src).reshape(1, 2),
                                             goal.reshape(-1, 2)]))
        return t + legs[0] + legs[1:].reshape(t.shape)

    def leg_time(self, a, b) -> np.ndarray:
        """Travel times (s) of the straight legs ``a -> b`` (``(n, 2)`` each) between a
        point and a cell centre, at the UGV's speed times the slope factor along each leg
        (:func:`segment_time`)."""
        return segment_time(self.terrain, a, b, self.speed)

    def path(self, start_xy, goal_xy, limit_s: float = np.inf, smooth: bool = True,
             until_s: float = np.inf, goal_directed: bool = False):
        """Fastest path from ``start_xy`` to ``goal_xy``: ``(xy (n, 2), dt_s (n,))`` with the
        travel time from the start to each vertex; both ends included.  With ``smooth`` the
        grid path is shortened by line-of-sight shortcuts that are free of obstacles and no
        slower than the grid path they replace (:meth:`shortcut`).  With ``until_s``, a
        caller that follows the path only that long gets it up to its first (smoothed)
        vertex at or after ``until_s``: the same vertices as the whole path's up to there.
        With ``goal_directed`` the grid path comes from A* (:meth:`run_to`: as fast as
        Dijkstra's, found by searching fewer cells; where paths tie it may be another one).
        Raises ``ValueError`` when the goal is unreachable (or, with ``limit_s``, farther)."""
        goal = np.asarray(goal_xy, float)
        g = self.nearest_free_cell(goal)
        if goal_directed:
            dist, pred, src = self.run_to(start_xy, g, limit_s)
        else:
            dist, pred, src = self.run(start_xy, limit_s)
        if not np.isfinite(dist[g]):
            raise ValueError('GridPlanner: goal unreachable from start')
        from .astar_kernel import chain as pred_chain
        chain = pred_chain(pred, int(src), int(g))
        if chain.size == 0:
            raise ValueError('GridPlanner: broken predecessor chain')
        pts = self.centre(chain)
        start = np.asarray(start_xy, float)
        leg0, leg1 = (float(x) for x in self.leg_time(np.stack([start, pts[-1]]),
                                                      np.stack([pts[0], goal])))
        times = leg0 + dist[chain]
        xy = np.concatenate([start[None], pts, goal[None]])
        dt = np.concatenate([[0.0], times, [times[-1] + leg1]])
        # Drop zero-length legs (a start or goal at a cell centre).
        keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
        xy, dt = xy[keep], dt[keep]
        if smooth and xy.shape[0] > 2:
            xy, dt = self.shortcut(xy, dt, until_s)
        elif until_s < np.inf:
            k = int(np.searchsorted(dt, until_s, side='left'))
            xy, dt = xy[:k + 1], dt[:k + 1]
        return xy, dt

    def shortcut(self, xy, dt, until_s: float = np.inf):
        """:meth:`shortcut_reference` (see there) in the compiled loop of
        :mod:`.shortcut_kernel`, which tests the candidates one by one, from the farthest,
        with the same samples: the same kept vertices and times, to rounding."""
        from wisar_msgs_py import terrain as T

        from .shortcut_kernel import shortcut
        ter = self.terrain
        ny, nx = ter.shape
        return shortcut(np.ascontiguousarray(xy, float), np.ascontiguousarray(dt, float),
                        float(until_s), self.speed, ter._gx, ter._gy, ter._obstacles_flat,
                        ter.has_obstacles, ter.origin_xy[0], ter.origin_xy[1],
                        float(ter.resolution_m), nx, ny, T.UGV_UPHILL_K, T.UGV_DOWNHILL_K,
                        T.UGV_SAFE_DESCENT, T.UGV_MIN_FACTOR)

    def shortcut_reference(self, xy, dt, until_s: float = np.inf):
        """Greedy line-of-sight shortening of a timed path: from each kept vertex jump to the
        farthest later vertex whose straight leg is obstacle-free and takes no longer
        (:func:`segment_time`) than the path it replaces.  It stops at the first kept vertex
        at or after ``until_s`` (each jump depends only on the vertex it leaves from, so
        the vertices before are those of the whole shortening).

        The candidates of a jump are tested from the farthest in growing batches, and the
        first that passes ends the search: every leg is sampled as densely as the longest
        candidate's (:func:`_leg_samples`), so the outcome is that of testing them all at
        once."""
        n = xy.shape[0]
        res = self.terrain.resolution_m
        out_xy, out_t = [xy[0]], [dt[0]]
        i = 0
        while i < n - 1 and out_t[-1] < until_s:
            js = np.arange(n - 1, i, -1)
            longest = float(np.hypot(*(xy[js] - xy[i]).T).max())
            n_free = _leg_samples(longest, 0.25 * res, True)
            n_time = _leg_samples(longest, 0.5 * res, False)
            lo, size = 0, SHORTCUT_BATCH
            while True:
                sel = js[lo:lo + size]
                a = np.broadcast_to(xy[i], (sel.size, 2))
                free = segments_free(self.terrain, a, xy[sel], samples=n_free)
                tt = segment_time(self.terrain, a, xy[sel], self.speed, samples=n_time)
                ok = free & (tt <= dt[sel] - dt[i] + 1e-9)
                if lo + size >= js.size:
                    ok[-1] = True  # the next vertex is always reachable along the grid edge
                if ok.any():
                    break
                lo, size = lo + size, 2 * size
            k = int(np.argmax(ok))
            j = int(sel[k])
            t_leg = float(tt[k]) if ok[k] and free[k] else float(dt[j] - dt[i])
            out_t.append(out_t[-1] + min(t_leg, float(dt[j] - dt[i])))
            out_xy.append(xy[j])
            i = j
        return np.asarray(out_xy), np.asarray(out_t)


#: Candidates of a shortcut's first test batch (each later batch is twice the last).
SHORTCUT_BATCH = 4


def _leg_samples(length_m: float, step_m: float, ends: bool) -> int:
    """How many points sample a leg of ``length_m`` every ``step_m``: with both ends
    (:func:`segments_free`), or the midpoints of equal pieces (:func:`segment_time`)."""
    if ends:
        return max(2, int(math.ceil(length_m / step_m)) + 1)
    return max(1, int(math.ceil(length_m / step_m)))


def segment_free(terrain, a, b, step_m: float | None = None) -> bool:
    """True when the straight segment ``a -> b`` crosses no obstacle cell (sampled every
    ``step_m``, default half a terrain cell, both ends included)."""
    return bool(segments_free(terrain, np.asarray(a, float)[None], np.asarray(b, float)[None],
                              step_m)[0])


def segments_free(terrain, a, b, step_m: float | None = None, *,
                  samples: int | None = None) -> np.ndarray:
    """:func:`segment_free` for many segments: ``a``, ``b`` shape ``(n, 2)`` -> bool ``(n,)``.
    Every segment is sampled at the same fractions: as many as the longest needs, or
    ``samples`` points."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if not terrain.has_obstacles:
        return np.ones(a.shape[0], bool)
    if samples is None:
        step = step_m or 0.5 * terrain.resolution_m
        samples = _leg_samples(float(np.hypot(*(b - a).T).max(initial=0.0)), step, True)
    s = np.linspace(0.0, 1.0, samples)[None, :, None]
    pts = a[:, None] + s * (b - a)[:, None]
    return np.all(terrain.traversable(pts), axis=1)


def _legs(terrain, a, b, step_m, samples):
    """``(a, b, d, length, samples)`` of legs ``a -> b`` for :func:`segment_time` (the
    sample count as the longest leg needs, unless given)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    if samples is None and not (terrain is None or terrain.is_flat):
        step = step_m or 0.5 * terrain.resolution_m
        samples = _leg_samples(float(length.max(initial=0.0)), step, False)
    return a, b, d, length, samples


def segment_time(terrain, a, b, speed_mps: float, step_m: float | None = None, *,
                 samples: int | None = None) -> np.ndarray:
    """Travel time (s) of straight legs ``a -> b`` (``(n, 2)`` each) at ``speed_mps`` scaled
    by the terrain's UGV speed factor along the leg (sampled every ``step_m``, default half a
    terrain cell, at the midpoints of as many equal pieces as the longest leg needs, or of
    ``samples`` pieces); ``inf`` where a sample is impassable.  On terrain, the compiled loop
    of :func:`.shortcut_kernel.segment_times`: :func:`segment_time_reference`'s samples,
    cells, factors and mean, so its times bit for bit (tested)."""
    a, b, d, length, samples = _legs(terrain, a, b, step_m, samples)
    if terrain is None or terrain.is_flat:
        return length / speed_mps
    from wisar_msgs_py import terrain as T

    from .shortcut_kernel import segment_times
    ny, nx = terrain.shape
    return segment_times(np.ascontiguousarray(a), np.ascontiguousarray(b), int(samples),
                         float(speed_mps), terrain._gx, terrain._gy, terrain._obstacles_flat,
                         terrain.has_obstacles, float(terrain.origin_xy[0]),
                         float(terrain.origin_xy[1]), float(terrain.resolution_m), nx, ny,
                         T.UGV_UPHILL_K, T.UGV_DOWNHILL_K, T.UGV_SAFE_DESCENT, T.UGV_MIN_FACTOR)


def segment_time_reference(terrain, a, b, speed_mps: float, step_m: float | None = None, *,
                           samples: int | None = None) -> np.ndarray:
    """:func:`segment_time` in numpy (the reference its compiled loop follows)."""
    a, b, d, length, samples = _legs(terrain, a, b, step_m, samples)
    if terrain is None or terrain.is_flat:
        return length / speed_mps
    s = (np.arange(samples) + 0.5) / samples
    pts = a[:, None] + s[None, :, None] * d[:, None]
    heading = np.arctan2(d[:, 1], d[:, 0])
    f = terrain.ugv_speed_factor(pts, heading[:, None])
    blocked = f <= 0
    inv = 1.0 / np.where(blocked, 1.0, f)
    inv[blocked] = np.inf
    return length / speed_mps * inv.mean(axis=1)
