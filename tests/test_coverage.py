"""Swept-disk detection check: per-interval test and the bulk first-contact search."""

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal

from wisar_coordinator.coverage import (detection_times, first_contacts, target_boxes,
                                        first_contacts_reference, sample_trajectories,
                                        segment_contact)
from wisar_msgs_py.types import Trajectory


def test_segment_contact_matches_dense_sampling():
    rng = np.random.default_rng(0)
    n = 1500
    a0, a1, b0, b1 = (rng.uniform(-50, 50, (n, 2)) for _ in range(4))
    r = rng.uniform(1, 30, n)
    hit, frac = segment_contact(a0, a1, b0, b1, r)
    s = np.linspace(0, 1, 10001)
    d = np.hypot(*((b0 - a0)[:, None] + s[None, :, None] * ((b1 - b0) - (a1 - a0))[:, None]
                   ).transpose(2, 0, 1))
    dense_hit = (d <= r[:, None]).any(axis=1)
    margin = np.abs(d.min(axis=1) - r) > 1e-3  # leave out grazing cases
    assert_array_equal(hit[margin], dense_hit[margin])
    first = np.argmax(d <= r[:, None], axis=1) / (s.size - 1)
    ok = hit & margin
    assert_allclose(frac[ok], first[ok], atol=2e-4)
    assert ok.sum() > 100
    assert np.all(np.isnan(frac[~hit]))


def test_segment_contact_head_on_analytic():
    # Vehicle at 10 m/s east from x=0, target still at x=100: the 5 m disk reaches it at
    # x=95, i.e. 95 % of a 10 s interval that moves the vehicle 100 m.
    hit, frac = segment_contact([0, 0], [100, 0], [100, 0], [100, 0], 5.0)
    assert hit and abs(frac - 0.95) < 1e-12
    # Passing 6 m abeam of a 5 m disk: no contact; 4 m abeam: contact.
    assert not segment_contact([0, 0], [100, 0], [50, 6], [50, 6], 5.0)[0]
    assert segment_contact([0, 0], [100, 0], [50, 4], [50, 4], 5.0)[0]
    # Both moving in parallel at the same velocity, 3 m apart: inside from the start.
    hit, frac = segment_contact([0, 0], [10, 0], [0, 3], [10, 3], 5.0)
    assert hit and frac == 0.0


def _random_scene(rng, n, v, s):
    steps_v = rng.normal(0, 15, (v, s, 2))
    vxy = np.concatenate([rng.uniform(-300, 300, (v, 1, 2)), steps_v], axis=1).cumsum(axis=1)
    steps_t = rng.normal(0, 4, (n, s, 2))
    txy = np.concatenate([rng.uniform(-300, 300, (n, 1, 2)), steps_t], axis=1).cumsum(axis=1)
    return vxy, txy


def test_first_contacts_equals_per_step_reference():
    rng = np.random.default_rng(1)
    vxy, txy = _random_scene(rng, 300, 7, 101)
    rad = rng.uniform(3, 25, 7)
    k, f = first_contacts(vxy, txy, rad, block=8)
    k_ref, f_ref = first_contacts_reference(vxy, txy, rad)
    assert (k >= 0).sum() > 50  # the scene has contacts to compare
    assert_array_equal(k, k_ref)
    assert_allclose(f[k >= 0], f_ref[k >= 0], rtol=0, atol=1e-12)
    # Block size and chunking do not change the result.
    k2, f2 = first_contacts(vxy, txy, rad, block=1, chunk_elements=500)
    k3, _ = first_contacts(vxy, txy, rad, block=64, chunk_elements=10_000)
    assert_array_equal(k2, k_ref)
    assert_array_equal(k3, k_ref)
    assert_allclose(f2[k2 >= 0], f_ref[k2 >= 0], atol=1e-12)
    # The targets' boxes built once and handed in (a planner checking the same samples
    # against many vehicle sets) give the same result, with chunks too.
    for block, chunk in ((8, 4_000_000), (5, 700)):
        boxes = target_boxes(txy, block)
        k4, f4 = first_contacts(vxy, txy, rad, block=block, chunk_elements=chunk,
                                target_boxes=boxes)
        assert_array_equal(k4, k_ref)
        assert_array_equal(f4[k4 >= 0], first_contacts(vxy, txy, rad, block=block)[1][k4 >= 0])


def test_first_contacts_visibility_rule():
    rng = np.random.default_rng(2)
    vxy, txy = _random_scene(rng, 200, 5, 81)
    rad = np.full(5, 20.0)
    vis = rng.random((200, 82)) > 0.4
    applies = np.array([True, True, False, True, False])
    k, f = first_contacts(vxy, txy, rad, target_visible=vis, visibility_applies=applies)
    k_ref, f_ref = first_contacts_reference(vxy, txy, rad, target_visible=vis,
                                            visibility_applies=applies)
    assert_array_equal(k, k_ref)
    k_all, _ = first_contacts(vxy, txy, rad)
    # Vehicles the rule does not apply to see everything; the others never earlier.
    assert_array_equal(k[:, ~applies], k_all[:, ~applies])
    sel = k[:, applies] >= 0
    assert np.all(k[:, applies][sel] >= k_all[:, applies][sel])
    assert (k[:, applies] != k_all[:, applies]).any()
    # Counted contacts have a visible nearest sample.
    ii, vv = np.nonzero((k >= 0) & applies[None, :])
    near = k[ii, vv] + (f[ii, vv] > 0.5)
    assert vis[ii, near].all()


def test_sample_and_detection_times():
    tr = Trajectory([0, 10], [[0, 0], [100, 0]])
    times = np.arange(0, 11.0)
    vxy = sample_trajectories([tr], times)
    txy = np.broadcast_to(np.array([[[100.0, 0.0]], [[50.0, 50.0]]]), (2, 11, 2))
    k, f = first_contacts(vxy, txy, [5.0])
    t = detection_times(k, f, times)
    assert_allclose(t[0, 0], 9.5)
    assert np.isinf(t[1, 0])
