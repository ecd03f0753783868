"""Goal-directed shortest path on a grid graph (A*), compiled with numba.

:meth:`.gridpath.GridPlanner.path` with ``goal_directed=True`` uses it where one path to one
far goal is wanted (a UGV closing on a UAV replans its path every step): Dijkstra from the
start (:func:`scipy.sparse.csgraph.dijkstra`) settles every cell nearer than the goal, a disk
around the start, while A* settles only the cells whose travel time from the start plus a
lower bound of the time on to the goal is below the goal's: with the straight-line
distance at the fastest speed of any edge of the graph, the bound never overestimates and
never drops by more than an edge's cost along an edge (admissible and consistent), so
every cell A* settles, the goal included, has its exact shortest travel time, the same
as Dijkstra's.  Where several paths tie, A* may return another of them.

scipy has no A*; numpy cannot vectorise a priority queue, so the loop is compiled (the
binary heap is written out here).
"""

from __future__ import annotations

import numpy as np

from ..jit import njit


@njit(cache=True)
def _push(keys, nodes, size, key, node):
    i = size
    keys[i] = key
    nodes[i] = node
    while i > 0:
        parent = (i - 1) // 2
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        nodes[parent], nodes[i] = nodes[i], nodes[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _pop(keys, nodes, size):
    node = nodes[0]
    size -= 1
    keys[0] = keys[size]
    nodes[0] = nodes[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        nodes[child], nodes[i] = nodes[i], nodes[child]
        i = child
    return node, size


@njit(cache=True)
def astar(indptr, indices, weights, cx, cy, source, goal, inv_speed, limit):
    """Shortest travel times from ``source`` on the CSR graph ``(indptr, indices, weights)``
    until ``goal`` is settled, or until no cell is left from which the goal could still be
    reached within ``limit`` (s) by the lower bound.  ``cx``, ``cy``:
    the cells' centres (m); ``inv_speed``: 1 / the fastest speed of any edge (s/m), for the
    lower bound.  Returns ``(times, preds)`` like scipy's dijkstra: ``inf`` and -9999 where a
    cell was not reached; ``times[goal]`` is exact (``inf`` if the goal is farther than
    ``limit`` or cut off)."""
    n = indptr.size - 1
    times = np.full(n, np.inf)
    preds = np.full(n, -9999, np.int64)
    done = np.zeros(n, np.bool_)
    # the heap starts small and doubles when full (a search settles a small part of the
    # grid; a heap of one entry per edge, the most it can hold, cost more to allocate than
    # the search)
    cap = min(weights.size + 1, 1024)
    keys = np.empty(cap)
    nodes = np.empty(cap, np.int64)
    gx, gy = cx[goal], cy[goal]
    times[source] = 0.0
    size = _push(keys, nodes, 0, np.hypot(cx[source] - gx, cy[source] - gy) * inv_speed,
                 source)
    while size > 0:
        u, size = _pop(keys, nodes, size)
        if done[u]:
            continue
        done[u] = True
        if u == goal:
            break
        tu = times[u]
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            tv = tu + weights[e]
            if tv < times[v]:
                fv = tv + np.hypot(cx[v] - gx, cy[v] - gy) * inv_speed
                if fv <= limit:  # else no path through v reaches the goal within limit
                    times[v] = tv
                    preds[v] = u
                    if size == keys.size:
                        keys = np.concatenate((keys, np.empty(keys.size)))
                        nodes = np.concatenate((nodes, np.empty(nodes.size, np.int64)))
                    size = _push(keys, nodes, size, fv, v)
    return times, preds


@njit(cache=True)
def chain(pred, src, goal):
    """The cells of the predecessor chain from ``src`` to ``goal`` (both included, in path
    order), or an empty array when the chain breaks (a predecessor < 0) before ``src``."""
    n = 1
    c = goal
    while c != src:
        c = pred[c]
        if c < 0:
            return np.empty(0, np.int64)
        n += 1
    out = np.empty(n, np.int64)
    c = goal
    for i in range(n - 1, -1, -1):
        out[i] = c
        if i:
            c = pred[c]
    return out
