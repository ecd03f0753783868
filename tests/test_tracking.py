"""Track estimation, leg extraction, the MLE of d_max and sigma_theta (eqs. 27-28), and the
virtual target (paper Section 4.2.2)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from wisar_agents.tracking import (TrackEstimate, TrackEstimator, VirtualTarget,
                                   estimate_motion, extract_segments, mle_d_max,
                                   mle_sigma_theta, wrap_angle, wrapped_normal_logpdf)
from wisar_coordinator.motion import simulate_paths
from wisar_msgs_py.scenario import MotionModel

SIGMA = math.pi / 3
D_MAX = 100.0


def test_mle_recovers_d_max_and_sigma_from_500_segments():
    """500 synthetic legs drawn from the model: d ~ U(0, 100), deviations ~ N(0, pi/3)
    observed modulo 2 pi.  At n = 500 the standard error of the sigma estimate is about
    3 %, so one sample lands within 5 % about 88 % of the time (the next test checks the
    estimator over many samples); this one is seeded."""
    rng = np.random.default_rng(1)
    d = rng.uniform(0.0, D_MAX, 500)
    dev = wrap_angle(rng.normal(0.0, SIGMA, 500))
    est = mle_d_max(d)
    assert est.mle_m == d.max() and est.d_max_m == d.max()  # eq. 27: the MLE by default
    assert_allclose(mle_d_max(d, estimator='unbiased').d_max_m, d.max() * 501 / 500)
    assert abs(est.d_max_m - D_MAX) / D_MAX < 0.05
    s = mle_sigma_theta(dev)
    assert abs(s.sigma_theta_rad - SIGMA) / SIGMA < 0.05


def test_sigma_mle_is_unbiased_over_replications():
    rng = np.random.default_rng(2)
    e = np.array([mle_sigma_theta(wrap_angle(rng.normal(0.0, SIGMA, 500))).sigma_theta_rad
                  for _ in range(100)]) / SIGMA - 1.0
    assert abs(e.mean()) < 0.01  # unbiased to within the Monte Carlo error (0.3 %)
    assert 0.02 < e.std() < 0.045  # the spread of a likelihood estimate at n = 500
    assert np.mean(np.abs(e) < 0.05) > 0.75


def test_sigma_mle_is_the_likelihood_maximum():
    """Independent check of eq. 28: a grid search of the average log-likelihood agrees."""
    rng = np.random.default_rng(5)
    dev = wrap_angle(rng.normal(0.0, 1.4, 300))  # strongly wrapped
    grid = np.linspace(0.3, 3.0, 2701)
    ll = [np.mean(wrapped_normal_logpdf(dev, g)) for g in grid]
    assert_allclose(mle_sigma_theta(dev).sigma_theta_rad, grid[int(np.argmax(ll))], atol=2e-3)


def test_wrapped_normal_is_a_density():
    x = np.linspace(-math.pi, math.pi, 20001)
    for s in (0.2, 1.0, 3.0):
        p = np.exp(wrapped_normal_logpdf(x, s))
        assert_allclose(np.trapezoid(p, x), 1.0, rtol=1e-6)


def test_d_max_mle_maximises_the_eq27_likelihood():
    """Eq. 27 by brute force: the average log-likelihood of U(0, d) data, ln(1/d) where every
    d_i <= d and -inf otherwise, over a fine grid of d; its maximum is the default estimate."""
    rng = np.random.default_rng(4)
    for n in (1, 3, 8, 40):
        d = rng.uniform(0.0, D_MAX, n)
        grid = np.linspace(1.0, 300.0, 299001)
        with np.errstate(divide='ignore'):
            ll = np.where(grid[:, None] >= d[None, :], -np.log(grid)[:, None], -np.inf).mean(1)
        best = grid[int(np.argmax(ll))]
        assert_allclose(mle_d_max(d).d_max_m, best, atol=1e-3)
        assert mle_d_max(d).estimator == 'mle'


def test_unbiased_d_max_on_average():
    rng = np.random.default_rng(11)
    n = 5
    d = rng.uniform(0, D_MAX, (20000, n))
    mle = np.array([mle_d_max(r).d_max_m for r in d[:2000]])
    assert abs(mle.mean() - D_MAX * n / (n + 1)) < 1.0  # the MLE is biased low
    unbiased = np.array([mle_d_max(r, estimator='unbiased').d_max_m for r in d[:2000]])
    assert abs(unbiased.mean() - D_MAX) < 1.0
    with pytest.raises(ValueError, match='estimator'):
        mle_d_max([1.0], estimator='mean')


def test_censored_legs_bound_d_max():
    est = mle_d_max([10.0, 20.0], censored_m=[80.0])
    assert est.d_max_m == 80.0 and est.mle_m == 20.0
    assert mle_d_max([10.0, 20.0], censored_m=[15.0]).d_max_m == 20.0


def _zigzag(legs_m, speed=0.8, start=(1500.0, 300.0)):
    """A track sampled every second along legs of the given lengths, turning 60 degrees
    left and right in turn: every turn is seen, so all but the first and last leg are
    complete."""
    pts = [np.asarray(start, float)]
    h = 0.3
    for i, L in enumerate(legs_m):
        n = int(round(L / speed))
        u = np.array([math.cos(h), math.sin(h)])
        base = pts[-1]
        pts.extend([base + speed * (j + 1) * u for j in range(n)])
        h += (1 if i % 2 == 0 else -1) * math.pi / 3
    xy = np.asarray(pts)
    return np.arange(xy.shape[0], dtype=float), xy


def test_estimate_motion_uses_the_mle_from_three_complete_legs():
    # Complete legs 40, 72 and 56 m between a censored first and last one: d_max is the
    # longest complete leg (the MLE), not the prior 100 m nor (n+1)/n of it.
    t, xy = _zigzag([20.0, 40.0, 72.0, 56.0, 12.0])
    m = estimate_motion(t, xy, (0.0, 0.0), 100.0, SIGMA)
    assert m.n_lengths == 3 and not m.d_from_prior
    assert_allclose(m.d_max_m, 72.0, atol=0.01)
    u = estimate_motion(t, xy, (0.0, 0.0), 100.0, SIGMA, d_max_estimator='unbiased')
    assert_allclose(u.d_max_m, 72.0 * 4 / 3, atol=0.02)
    # Below the floor of three complete legs the prior is kept (raised to the longest leg).
    t2, xy2 = _zigzag([20.0, 40.0, 72.0, 12.0])
    m2 = estimate_motion(t2, xy2, (0.0, 0.0), 100.0, SIGMA)
    assert m2.n_lengths == 2 and m2.d_from_prior and m2.d_max_m == 100.0
    m3 = estimate_motion(t2, xy2, (0.0, 0.0), 100.0, SIGMA, min_lengths=2)
    assert not m3.d_from_prior
    assert_allclose(m3.d_max_m, 72.0, atol=0.01)


def test_segments_of_an_observed_walk_match_the_model_record():
    """Legs recovered from a walk sampled every second match the walker's own record."""
    model = MotionModel(speed_mean_mps=0.7, speed_std_mps=0.0, sigma_theta_rad=SIGMA,
                        d_max_m=D_MAX)
    times = np.arange(0.0, 20000.0, 1.0)
    pos, seg = simulate_paths(model, None, 1, times, np.random.default_rng(3),
                              return_segments=True)
    obs = extract_segments(times, pos[0], (0.0, 0.0))
    n = int(seg.count[0])
    starts = seg.start_xy[0, 1:n]  # true turning points
    # Every recovered turning point is a true one (legs shorter than a step get merged).
    dist = np.min(np.hypot(*(obs.turns_xy[:, None, :] - starts[None]).transpose(2, 0, 1)),
                  axis=1)
    assert np.quantile(dist, 0.95) < 1e-6
    assert obs.turns_xy.shape[0] >= 0.95 * (n - 1)
    # Leg lengths and deviations then give the model's parameters.
    assert abs(mle_d_max(obs.lengths_m).d_max_m - D_MAX) / D_MAX < 0.05
    assert abs(mle_sigma_theta(obs.deviations_rad).sigma_theta_rad - SIGMA) / SIGMA < 0.1


def test_deviations_are_measured_from_the_bearing_from_the_lkp():
    """Eq. 1 draws each heading about the bearing of the leg's start from the LKP, so eq. 28
    is fitted to heading minus that bearing: a track whose legs deviate by known angles from
    it gives back exactly those angles."""
    lkp = np.array([100.0, -50.0])
    dev = np.array([0.3, -0.5, 0.9, -0.2, 0.6, -1.1])
    p = np.array([2100.0, 450.0])
    pts = [p]
    for d in dev:
        b = math.atan2(*(p - lkp)[::-1])
        u = np.array([math.cos(b + d), math.sin(b + d)])
        pts.extend(p + 0.8 * (j + 1) * u for j in range(60))
        p = pts[-1]
    xy = np.asarray(pts)
    seg = extract_segments(np.arange(xy.shape[0], dtype=float), xy, lkp)
    assert_allclose(seg.deviations_rad, dev, atol=1e-9)
    assert_allclose(seg.lengths_m, 48.0, atol=1e-6)


def test_estimate_motion_falls_back_to_prior_on_short_tracks():
    t = np.arange(0.0, 40.0)
    xy = np.stack([1000 + 0.7 * t, 500 + 0.0 * t], axis=1)
    m = estimate_motion(t, xy, (0.0, 0.0), 100.0, SIGMA)
    assert m.d_from_prior and m.sigma_from_prior
    assert m.d_max_m == 100.0 and m.sigma_theta_rad == SIGMA
    assert_allclose(m.current_leg_m, 0.7 * 39)


def test_track_estimator_and_virtual_target():
    tr = TrackEstimator()
    tr.update(10.0, (0.0, 0.0), (1.0, 0.5))
    tr.update(11.0, (1.0, 0.5), (1.0, 0.5))
    assert_allclose(tr.predict(15.0), (5.0, 2.5))
    t, xy = tr.arrays()
    assert t.shape == (2,) and xy.shape == (2, 2)
    m = estimate_motion(t, xy, (0.0, 0.0), 100.0, SIGMA)
    vt = VirtualTarget(TrackEstimate(11.0, (1.0, 0.5), (1.0, 0.0)), m)
    # Straight on at the last velocity while the leg can last...
    assert_allclose(vt.position(21.0), (11.0, 0.5))
    assert vt.reach_m == 100.0 - m.current_leg_m
    assert not vt.expired(11.0 + vt.reach_m - 1.0) and vt.expired(11.0 + vt.reach_m + 1.0)
    # ...and the gate grows with the distance walked since the loss.
    assert vt.gate_m(11.0, 30.0) == 30.0
    assert_allclose(vt.gate_m(21.0, 30.0), 30.0 + 2 * 10.0 * math.sin(SIGMA))
