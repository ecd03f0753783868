"""Assignment problems of the re-planning phase (paper Section 4.3).

* UAVs to percentile ranges: the **linear bottleneck assignment problem** (minimise the
  longest time any UAV needs to reach the start of its range), solved by the Threshold
  algorithm: binary search over the sorted distinct costs for the smallest threshold whose
  graph of admissible edges (cost <= threshold) has a perfect matching
  (:func:`scipy.sparse.csgraph.maximum_bipartite_matching`).  Among the assignments with
  that bottleneck, the one with the least total cost is returned
  (:func:`scipy.optimize.linear_sum_assignment` on the admissible edges), with ties broken
  towards the identity (vehicle ``i`` to task ``i``) so that equal costs keep the given order.
* UGVs to curve slots: minimise the total time to get there
  (:func:`scipy.optimize.linear_sum_assignment`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass
class AssignmentResult:
    """``rows[i]`` is assigned ``cols[i]`` (index arrays of equal length); ``bottleneck``:
    the largest assigned cost; ``total``: the sum of the assigned costs."""

    success: bool
    message: str
    rows: np.ndarray
    cols: np.ndarray
    bottleneck: float
    total: float

    def mapping(self) -> dict[int, int]:
        return {int(r): int(c) for r, c in zip(self.rows, self.cols)}


def _check(cost):
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2:
        raise ValueError(f'cost: must be a 2-D matrix, got shape {c.shape}')
    if np.isnan(c).any():
        raise ValueError('cost: contains NaN')
    return c


def _perfect(admissible) -> np.ndarray | None:
    """A matching of every row (rows <= cols) on the admissible edges, or None.  A row
    without an admissible edge answers at once; otherwise the graph goes to scipy's
    matching as CSR arrays built from the mask's nonzeros (the dense constructor's checks
    cost ten times the matching on the planners' small matrices)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    per_row = admissible.sum(axis=1)
    if not per_row.all():
        return None
    indptr = np.zeros(admissible.shape[0] + 1, np.int32)
    np.cumsum(per_row, out=indptr[1:])
    cols = np.nonzero(admissible)[1].astype(np.int32)  # row by row, columns ascending
    graph = csr_matrix((np.ones(cols.size, np.int8), cols, indptr), shape=admissible.shape)
    m = maximum_bipartite_matching(graph, perm_type='column')
    return m if np.all(m >= 0) else None


def _trivial(c) -> AssignmentResult | None:
    """The result for a cost matrix with nothing to assign or no feasible assignment
    (more rows than columns, or every perfect matching uses a forbidden pair); else None."""
    n, m = c.shape
    if n == 0:
        return AssignmentResult(True, 'ok', np.empty(0, int), np.empty(0, int), 0.0, 0.0)
    if n > m:
        return AssignmentResult(False, f'{n} vehicles but only {m} tasks', np.empty(0, int),
                                np.empty(0, int), np.inf, np.inf)
    finite = np.isfinite(c)
    if not finite.all() and _perfect(finite) is None:  # (with no forbidden pair, n <= m is enough)
        return AssignmentResult(False, 'no assignment avoids the forbidden pairs',
                                np.empty(0, int), np.empty(0, int), np.inf, np.inf)
    return None


def bottleneck_assignment(cost) -> AssignmentResult:
    """Linear bottleneck assignment of the rows of ``cost`` (shape ``(n, m)``, ``n <= m``,
    e.g. UAVs x ranges, seconds) by the Threshold algorithm.  ``inf`` marks a forbidden pair.
    """
    from scipy.optimize import linear_sum_assignment

    c = _check(cost)
    n, m = c.shape
    early = _trivial(c)
    if early is not None:
        return early
    values = np.unique(c[np.isfinite(c)])
    # The answer is values[k] for the smallest feasible k.  No threshold below the largest
    # of the rows' least costs (and, when square, of the columns') leaves every row (every
    # column) an edge, so the search starts there, and tries that bound first.
    bound = np.max(np.min(c, axis=1))
    if n == m:
        bound = max(bound, np.max(np.min(c, axis=0)))
    lo, hi = int(np.searchsorted(values, bound)), values.size - 1
    if lo < hi and _perfect(c <= values[lo]) is not None:
        hi = lo
    while lo < hi:
        mid = (lo + hi) // 2
        if _perfect(c <= values[mid]) is not None:
            hi = mid
        else:
            lo = mid + 1
    thr = values[lo]
    # Least total cost among the assignments within the threshold, identity on ties.
    big = (np.abs(values).max() + 1.0) * (n + 1) * 4.0
    scale = max(np.abs(values).max(), 1.0)
    eps = 1e-9 * scale / max(n, 1)
    w = np.where(c <= thr, c, big) + eps * (np.arange(n)[:, None] != np.arange(m)[None, :])
    rows, cols = linear_sum_assignment(w)
    if np.any(c[rows, cols] > thr):  # cannot happen: a perfect matching within thr exists
        match = _perfect(c <= thr)
        rows, cols = np.arange(n), match
    return AssignmentResult(True, 'ok', rows, cols, float(c[rows, cols].max()),
                            float(c[rows, cols].sum()))


#: Largest size of the square matrices :func:`bottleneck_columns` solves in a batch (its
#: dynamic programme keeps a value for each of the 2^n subsets of columns).
BOTTLENECK_BATCH_MAX = 10

#: Values (subsets x matrices) of one chunk of :func:`bottleneck_columns`' programme.
BOTTLENECK_CHUNK = 1 << 19


def bottleneck_columns(costs) -> np.ndarray:
    """:func:`bottleneck_assignment` of each of a batch of small square cost matrices
    ``costs`` ``(B, n, n)``, ``n <= BOTTLENECK_BATCH_MAX``, all at once: the column of each row
    ``(B, n)``, or -1 in every row of a matrix with no feasible assignment.  The same rule:
    the smallest bottleneck, then the least total of the costs plus the same small penalty
    for every row not given its own column (the identity wins ties).  Only assignments
    whose totals tie to the last bit may come out otherwise (an exact tie, which the penalty
    leaves only between rows with equal costs).

    A dynamic programme over the subsets of columns, row by row, vectorised over the batch:
    the least bottleneck of the first ``k`` rows on each ``k``-subset (exact: minima and
    maxima only), then, with that threshold, the least total, and the assignment traced
    back from the full set.  ``n 2^(n-1)`` steps instead of the ``n!`` assignments."""
    c = np.asarray(costs, dtype=float)
    if c.ndim != 3 or c.shape[1] != c.shape[2] or c.shape[1] > BOTTLENECK_BATCH_MAX:
        raise ValueError(f'costs: must be (B, n, n) with n <= {BOTTLENECK_BATCH_MAX}, got shape '
                         f'{c.shape}')
    if np.isnan(c).any():
        raise ValueError('cost: contains NaN')
    B, n, _ = c.shape
    if n == 0:
        return np.zeros((B, 0), np.intp)
    steps = _subset_steps(n)
    chunk = max(1, BOTTLENECK_CHUNK >> n)
    return np.concatenate([_bottleneck_dp(c[i:i + chunk], steps)
                           for i in range(0, B, chunk)]) if B else np.zeros((0, n), np.intp)


@functools.lru_cache(maxsize=None)
def _subset_steps(n: int) -> tuple:
    """``(subset, row, [(column, subset without it), ...])`` for every non-empty subset of
    ``n`` columns, smaller subsets first: the row is the subset's size less one."""
    out = []
    for mask in range(1, 1 << n):
        js = [j for j in range(n) if mask >> j & 1]
        out.append((mask, len(js) - 1, tuple((j, mask ^ (1 << j)) for j in js)))
    return tuple(out)


def _bottleneck_dp(c, steps) -> np.ndarray:
    """:func:`bottleneck_columns` of the matrices ``c`` ``(B, n, n)``."""
    B, n, _ = c.shape
    full = (1 << n) - 1
    bn = np.empty((full + 1, B))
    bn[0] = -np.inf
    for mask, k, parts in steps:
        best = None
        for j, rest in parts:
            v = np.maximum(bn[rest], c[:, k, j])
            best = v if best is None else np.minimum(best, v)
        bn[mask] = best
    thr = bn[full]
    finite = np.isfinite(c)
    scale = np.maximum(np.where(finite, np.abs(c), 0.0).max(axis=(1, 2)), 1.0)
    eps = 1e-9 * scale / n
    w = (np.where(c <= thr[:, None, None], c, np.inf)
         + eps[:, None, None] * (1.0 - np.eye(n))[None])
    tot = np.empty((full + 1, B))
    tot[0] = 0.0
    arg = np.zeros((full + 1, B), np.int8)
    for mask, k, parts in steps:
        t = np.full(B, np.inf)
        a = np.zeros(B, np.int8)
        for j, rest in parts:
            v = tot[rest] + w[:, k, j]
            better = v < t
            t = np.where(better, v, t)
            a[better] = j
        tot[mask], arg[mask] = t, a
    cols = np.empty((B, n), np.intp)
    m = np.full(B, full)
    b = np.arange(B)
    for k in range(n - 1, -1, -1):
        j = arg[m, b].astype(np.intp)
        cols[:, k] = j
        m = m ^ (1 << j)
    cols[~np.isfinite(thr)] = -1
    return cols


def min_time_assignment(cost) -> AssignmentResult:
    """Assignment of the rows of ``cost`` (``(n, m)``, ``n <= m``; e.g. UGVs x curve slots,
    seconds to get there) minimising the total time; ``inf`` marks a forbidden pair."""
    from scipy.optimize import linear_sum_assignment

    c = _check(cost)
    n, m = c.shape
    early = _trivial(c)
    if early is not None:
        return early
    finite = np.isfinite(c)
    vals = c[finite]
    scale = max(np.abs(vals).max(), 1.0) if vals.size else 1.0
    big = scale * (n + 1) * 4.0
    eps = 1e-9 * scale / max(n, 1)
    w = np.where(finite, c, big) + eps * (np.arange(n)[:, None] != np.arange(m)[None, :])
    rows, cols = linear_sum_assignment(w)
    return AssignmentResult(True, 'ok', rows, cols, float(c[rows, cols].max()),
                            float(c[rows, cols].sum()))
