"""Re-planning assignments (Section 4.3): bottleneck (Threshold algorithm) and min-time."""

import itertools

import numpy as np
import pytest

from wisar_coordinator.planning.assignment import (bottleneck_assignment, bottleneck_columns,
                                                   min_time_assignment)


def _brute(c, key):
    n, m = c.shape
    best = None
    for perm in itertools.permutations(range(m), n):
        vals = c[np.arange(n), perm]
        k = key(vals)
        if best is None or k < best:
            best = k
    return best


def test_bottleneck_equals_brute_force_on_200_instances():
    rng = np.random.default_rng(42)
    for trial in range(200):
        n = int(rng.integers(1, 6))
        m = int(rng.integers(n, 7))
        if trial % 3 == 0:  # many ties
            c = rng.integers(0, 5, (n, m)).astype(float)
        else:
            c = rng.uniform(0, 1000, (n, m))
        res = bottleneck_assignment(c)
        assert res.success
        assert len(set(res.cols.tolist())) == n and sorted(res.rows.tolist()) == list(range(n))
        assert res.bottleneck == pytest.approx(_brute(c, lambda v: v.max()), abs=1e-9)
        assert c[res.rows, res.cols].max() == pytest.approx(res.bottleneck)
        # Least total among the bottleneck-optimal assignments.
        best_total = _brute(c, lambda v: (round(v.max(), 9), v.sum()))[1]
        assert res.total == pytest.approx(best_total, rel=1e-9, abs=1e-6)


def test_bottleneck_differs_from_min_sum_and_keeps_order_on_ties():
    # Min-sum picks (0->0, 1->1) = 1 + 9 = 10; the bottleneck picks (0->1, 1->0) = max(6, 6).
    c = np.array([[1.0, 6.0], [6.0, 9.0]])
    assert bottleneck_assignment(c).mapping() == {0: 1, 1: 0}
    assert min_time_assignment(c).mapping() == {0: 0, 1: 1}
    # Identical UAVs at the LKP: every cost equal, the given order is kept.
    assert bottleneck_assignment(np.full((3, 3), 7.0)).mapping() == {0: 0, 1: 1, 2: 2}
    assert min_time_assignment(np.zeros((4, 4))).mapping() == {0: 0, 1: 1, 2: 2, 3: 3}


def test_forbidden_pairs_and_bad_input():
    c = np.array([[np.inf, 1.0], [np.inf, 2.0]])
    assert not bottleneck_assignment(c).success
    assert not min_time_assignment(c).success
    c = np.array([[np.inf, 3.0], [1.0, np.inf]])
    assert bottleneck_assignment(c).mapping() == {0: 1, 1: 0}
    with pytest.raises(ValueError, match='cost'):
        bottleneck_assignment([1.0, 2.0])


def test_min_time_equals_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(1, 6))
        m = int(rng.integers(n, 7))
        c = rng.uniform(0, 100, (n, m))
        res = min_time_assignment(c)
        assert res.total == pytest.approx(_brute(c, lambda v: v.sum()))


def test_batched_bottleneck_equals_the_threshold_algorithm():
    """The partition's batch of small square assignments, solved at once, gives
    bottleneck_assignment's answer matrix by matrix: on random costs the same columns; with
    many ties (small integers) or rows repeated (UAVs of one class) the same bottleneck and
    the same least total, and the same columns wherever that optimum is unique; forbidden
    pairs (inf), and -1 where no assignment avoids them."""
    rng = np.random.default_rng(7)
    for n in range(1, 9):
        smooth = rng.uniform(0.0, 900.0, (60, n, n))
        ties = rng.integers(0, 4, (60, n, n)).astype(float)
        classes = rng.uniform(0.0, 900.0, (60, n, n))
        classes[:, n // 2:] = classes[:, :1]  # the later rows repeat the first
        forbidden = rng.uniform(0.0, 900.0, (60, n, n))
        forbidden[rng.uniform(size=forbidden.shape) < 0.3] = np.inf
        for kind, batch in (('smooth', smooth), ('ties', ties), ('classes', classes),
                            ('forbidden', forbidden)):
            cols = bottleneck_columns(batch)
            assert cols.shape == (60, n)
            for c, col in zip(batch, cols):
                ref = bottleneck_assignment(c)
                if not ref.success:
                    assert kind == 'forbidden' and (col == -1).all()
                    continue
                assert sorted(col.tolist()) == list(range(n))
                want = ref.cols[np.argsort(ref.rows)]
                vals = c[np.arange(n), col]
                assert vals.max() == ref.bottleneck
                tot = vals.sum() + 1e-9 * np.count_nonzero(col != np.arange(n))
                ref_tot = ref.total + 1e-9 * np.count_nonzero(want != np.arange(n))
                assert tot == pytest.approx(ref_tot, rel=1e-12, abs=1e-12)
                if kind in ('smooth', 'forbidden'):
                    np.testing.assert_array_equal(col, want)
                elif kind == 'classes':  # each column goes to a row of the same class
                    label = np.where(np.arange(n) >= n // 2, 0, np.arange(n))
                    owner, ref_owner = np.empty(n, int), np.empty(n, int)
                    owner[col], ref_owner[want] = np.arange(n), np.arange(n)
                    np.testing.assert_array_equal(label[owner], label[ref_owner])
    # ties go to the identity
    np.testing.assert_array_equal(bottleneck_columns(np.ones((1, 4, 4)))[0], np.arange(4))
    with pytest.raises(ValueError, match='costs: must be'):
        bottleneck_columns(np.zeros((1, 11, 11)))
    with pytest.raises(ValueError, match='NaN'):
        bottleneck_columns(np.full((1, 2, 2), np.nan))


def test_batched_bottleneck_in_chunks_equals_one_batch(monkeypatch):
    """A batch larger than a chunk is solved chunk by chunk: the same columns, bit for bit,
    as all its matrices solved at once, ties and forbidden pairs included."""
    from wisar_coordinator.planning import assignment

    rng = np.random.default_rng(11)
    batch = rng.uniform(0.0, 900.0, (3 * (assignment.BOTTLENECK_CHUNK >> 5) + 5, 5, 5))
    batch[::7] = rng.integers(0, 3, batch[::7].shape)
    batch[rng.uniform(size=batch.shape) < 0.1] = np.inf
    batch[::9, 0, :] = np.inf  # no assignment at all
    chunked = bottleneck_columns(batch)
    monkeypatch.setattr(assignment, 'BOTTLENECK_CHUNK', batch.shape[0] << 5)
    np.testing.assert_array_equal(chunked, bottleneck_columns(batch))
    assert (chunked == -1).any() and (chunked >= 0).any()
