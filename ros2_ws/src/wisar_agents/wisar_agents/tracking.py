"""Target tracking after a UAV detection, and the virtual target (paper Section 4.2.2).

* :class:`TrackEstimator` keeps a tracked target's sightings and gives its estimated
  position and velocity at any time (the latest sighting, propagated at its velocity).
* :func:`extract_segments` recovers the straight legs of the lost person's walk from the
  positions a UAV observed while tracking: turning points, leg lengths (complete legs, with
  both turns seen, and censored ones cut by the start or end of the track) and leg headings
  relative to the bearing from the LKP at the leg's start.
* :func:`mle_d_max` and :func:`mle_sigma_theta` are the maximum-likelihood estimates of the
  motion model's parameters from those observations (eqs. 27-28):

  - ``d_i ~ U(0, d_max)``: the average log-likelihood of eq. 27 is ``-ln d`` for
    ``d >= max d_i`` (and ``-inf`` below), largest at ``max d_i``: the MLE, the default.
    It is biased low (its mean is ``n/(n+1) d_max``); ``estimator='unbiased'`` gives
    ``(n+1)/n max d_i`` instead (the minimum-variance unbiased estimator).  Censored legs only
    say ``d_max >= their length``.
  - heading deviations ``delta_i = wrap(theta_i - bearing_i) ~ wrapped N(0, sigma)``: the
    average log-likelihood of the wrapped normal is maximised numerically
    (``scipy.optimize.minimize_scalar``, bounded).

* :class:`VirtualTarget` is what the UAV follows, and the UGV intercepts, once the target is
  hidden under trees: the last estimate moved on in a straight line at the last velocity
  (Example 3: "the target's predicted location, based on its last known velocity"), valid
  while the target may still be on the leg it was walking.  With the estimated ``d_max``
  the leg is at most ``d_max - l0`` metres longer, ``l0`` being how much of it was seen;
  past that point the target has certainly turned and the extrapolation is given up.  The
  re-detection gate grows with the distance walked since the loss and the estimated
  heading spread.

Points are ``(x, y)`` tuples or arrays in the ``map`` frame; angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Angles wrapped to ``[-pi, pi)``; works on scalars and arrays."""
    return np.mod(np.asarray(a, dtype=float) + math.pi, TWO_PI) - math.pi


# ------------------------------------------------------------------------------ estimator


@dataclass(slots=True)
class TrackEstimate:
    """A target estimate: position (m) at time ``t_s`` and velocity (m/s)."""

    t_s: float
    position: tuple[float, float]
    velocity: tuple[float, float]

    def predict(self, t_s: float) -> tuple[float, float]:
        dt = t_s - self.t_s
        if dt == 0.0:
            return self.position
        return (self.position[0] + self.velocity[0] * dt,
                self.position[1] + self.velocity[1] * dt)


class TrackEstimator:
    """Sightings of one tracked target, and its estimate.

    The estimate is the latest sighting: its position and the velocity the sensor measured
    over its sweep (Example 3 of the paper extrapolates the "last known velocity").  The
    whole history is kept for the motion-model estimate of :func:`estimate_motion`.
    """

    def __init__(self):
        self.t: list[float] = []
        self.xy: list[tuple[float, float]] = []
        self.estimate: TrackEstimate | None = None

    def __len__(self):
        return len(self.t)

    def update(self, t_s: float, position, velocity) -> TrackEstimate:
        """Add a sighting at ``t_s`` (one at the same time as the last replaces it)."""
        p = (float(position[0]), float(position[1]))
        v = (float(velocity[0]), float(velocity[1]))
        t_s = float(t_s)
        if self.t and t_s <= self.t[-1]:
            self.t[-1] = t_s
            self.xy[-1] = p
        else:
            self.t.append(t_s)
            self.xy.append(p)
        self.estimate = est = TrackEstimate(t_s, p, v)
        return est

    def predict(self, t_s: float) -> tuple[float, float]:
        if self.estimate is None:
            raise ValueError('TrackEstimator.predict: no sighting yet')
        return self.estimate.predict(t_s)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``t`` (n,) and ``xy`` (n, 2) of the sightings."""
        return np.asarray(self.t, float), np.asarray(self.xy, float).reshape(-1, 2)


# ------------------------------------------------------------------------------ segments


@dataclass
class ObservedSegments:
    """The legs of a walk recovered from an observed track.

    ``turns_xy`` (m, 2): estimated turning points in time order.  ``lengths_m`` (m-1,):
    complete legs (between two turning points).  ``censored_m`` (c,): observed parts of the
    first and last legs, which continue beyond the track.  ``headings_rad`` (h,): heading of
    every leg seen over at least two steps; ``deviations_rad`` (h,): the same relative to the
    bearing from the LKP of the leg's start (a turning point, or the first sighting for the
    first leg), wrapped to ``[-pi, pi)``.  ``current_leg_m``: how much of the leg the target
    was walking at the end of the track has been seen (from the last turn, or from the first
    sighting if none was seen).
    """

    turns_xy: np.ndarray
    lengths_m: np.ndarray
    censored_m: np.ndarray
    headings_rad: np.ndarray
    deviations_rad: np.ndarray
    current_leg_m: float


def extract_segments(t, xy, lkp=(0.0, 0.0), *, angle_tol_rad: float = 1e-6,
                     min_step_m: float = 1e-9) -> ObservedSegments:
    """Straight legs of a track sampled at times ``t`` (n,) and positions ``xy`` (n, 2).

    A leg is a run of consecutive steps with the same heading (within ``angle_tol_rad``).
    A step in which the target turned has a heading of its own, between its neighbours; runs
    of at least two steps are trusted, and the turning point between two trusted runs is the
    intersection of their lines (or the middle of the gap between them if the lines meet
    outside it, as when two turns fall in one step).  Steps shorter than ``min_step_m``
    (a stopped target) are left out.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    lkp = np.asarray(lkp, dtype=float).reshape(2)
    empty = np.empty(0)
    if xy.shape[0] < 2:
        return ObservedSegments(np.empty((0, 2)), empty, empty, empty, empty, 0.0)
    step = np.diff(xy, axis=0)
    slen = np.hypot(step[:, 0], step[:, 1])
    moving = np.flatnonzero(slen > min_step_m)
    if moving.size == 0:
        return ObservedSegments(np.empty((0, 2)), empty, empty, empty, empty, 0.0)
    head = np.arctan2(step[moving, 1], step[moving, 0])
    # Runs of equal heading among the moving steps.
    brk = np.flatnonzero(np.abs(wrap_angle(np.diff(head))) > angle_tol_rad) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [moving.size]])  # exclusive, in moving-step index
    runs = [(s, e) for s, e in zip(starts, ends) if e - s >= 2]
    if not runs:
        p0 = xy[moving[0]]
        p1 = xy[moving[-1] + 1]
        return ObservedSegments(np.empty((0, 2)), empty, np.array([np.hypot(*(p1 - p0))]),
                                empty, empty, float(np.hypot(*(p1 - p0))))
    # Each trusted run: its first and last observed points and its heading.
    lines = []
    for s, e in runs:
        a = xy[moving[s]]
        b = xy[moving[e - 1] + 1]
        lines.append((a, b, float(math.atan2(b[1] - a[1], b[0] - a[0]))))
    max_step = float(slen[moving].max())
    turns = []
    for i in range(len(lines) - 1):
        (_, b0, h0), (a1, _, h1) = lines[i], lines[i + 1]
        gap_steps = runs[i + 1][0] - runs[i][1]  # moving steps between the two runs
        turns.append(_turning_point(b0, h0, a1, h1, gap_steps * max_step + 1e-9))
    turns = np.asarray(turns, float).reshape(-1, 2)
    lengths = np.hypot(*np.diff(turns, axis=0).T) if turns.shape[0] > 1 else empty
    first_a = lines[0][0]
    last_b = lines[-1][1]
    if turns.shape[0]:
        censored = np.array([np.hypot(*(turns[0] - first_a)), np.hypot(*(last_b - turns[-1]))])
        current = float(censored[1])
    else:
        censored = np.array([np.hypot(*(last_b - first_a))])
        current = float(censored[0])
    headings = np.array([h for _, _, h in lines])
    leg_starts = np.vstack([first_a[None], turns]) if turns.shape[0] else first_a[None]
    rel = leg_starts - lkp
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    at_lkp = np.hypot(rel[:, 0], rel[:, 1]) < 1e-9
    dev = wrap_angle(headings - bearing)
    dev = dev[~at_lkp]  # no bearing at the LKP itself (the first heading is uniform there)
    return ObservedSegments(turns, np.asarray(lengths, float), censored, headings, dev,
                            current)


def _turning_point(b0, h0, a1, h1, max_path_m):
    """Intersection of the line ending at ``b0`` (heading ``h0``) with the line starting at
    ``a1`` (heading ``h1``); the middle of ``b0 a1`` when the target could not have walked
    there and back within the gap (``max_path_m``: the longest walk the gap allows)."""
    c0, s0 = math.cos(h0), math.sin(h0)
    c1, s1 = math.cos(h1), math.sin(h1)
    den = c0 * s1 - s0 * c1
    gx, gy = a1[0] - b0[0], a1[1] - b0[1]
    mid = (0.5 * (b0[0] + a1[0]), 0.5 * (b0[1] + a1[1]))
    if abs(den) < 1e-9:
        return mid
    u = (gx * s1 - gy * c1) / den  # distance past b0 along the first line
    w = (gx * s0 - gy * c0) / den  # distance before a1 along the second line (negative)
    if not (-1e-9 <= u and w <= 1e-9 and u - w <= max_path_m):
        return mid
    return (b0[0] + u * c0, b0[1] + u * s0)


# ------------------------------------------------------------------------------ MLE


#: Estimators of ``d_max`` (eq. 27): the maximum-likelihood ``max d_i`` (the paper's) and
#: the unbiased ``(n+1)/n max d_i``.
D_MAX_ESTIMATORS = ('mle', 'unbiased')


@dataclass
class DMaxEstimate:
    """``d_max_m``: the estimate used (``estimator``'s, raised to the longest censored leg);
    ``mle_m``: the maximum-likelihood estimate ``max d_i`` of eq. 27; ``n``: the number of
    complete legs; ``estimator``: ``'mle'`` or ``'unbiased'``."""

    d_max_m: float
    mle_m: float
    n: int
    estimator: str = 'mle'


def mle_d_max(lengths_m, censored_m=(), *, estimator: str = 'mle') -> DMaxEstimate:
    """Estimate ``d_max`` of ``U(0, d_max)`` from complete leg lengths (eq. 27).

    ``estimator='mle'`` (default) maximises the average log-likelihood of eq. 27, i.e.
    ``max d_i``; ``'unbiased'`` scales it by ``(n+1)/n``.  Censored legs raise the estimate
    to their length.  With no complete leg the estimate is the longest censored leg (a lower
    bound) or 0."""
    if estimator not in D_MAX_ESTIMATORS:
        raise ValueError(f"estimator: must be one of {', '.join(D_MAX_ESTIMATORS)}, "
                         f"got {estimator!r}")
    d = np.asarray(lengths_m, dtype=float).reshape(-1)
    c = np.asarray(censored_m, dtype=float).reshape(-1)
    lower = float(c.max()) if c.size else 0.0
    if d.size == 0:
        return DMaxEstimate(lower, lower, 0, estimator)
    if np.any(d < 0) or not np.all(np.isfinite(d)):
        raise ValueError('lengths_m: must be finite and not negative')
    mle = float(d.max())
    est = mle if estimator == 'mle' else mle * (d.size + 1) / d.size
    return DMaxEstimate(max(est, lower), mle, int(d.size), estimator)


def wrapped_normal_logpdf(delta, sigma: float, n_wraps: int | None = None):
    """Log-density of the wrapped normal ``WN(0, sigma)`` at angles ``delta`` (rad)."""
    delta = wrap_angle(delta)
    sigma = float(sigma)
    if n_wraps is None:
        n_wraps = int(min(20, 2 + math.ceil(3.0 * sigma / TWO_PI)))
    k = np.arange(-n_wraps, n_wraps + 1)
    z = (delta[..., None] + TWO_PI * k) / sigma
    m = -0.5 * z * z
    top = m.max(axis=-1, keepdims=True)
    return (top[..., 0] + np.log(np.exp(m - top).sum(axis=-1))
            - math.log(sigma * math.sqrt(TWO_PI)))


@dataclass
class SigmaEstimate:
    """``sigma_theta_rad``: the maximum-likelihood estimate; ``n`` the number of headings;
    ``mean_loglik`` the average log-likelihood at the estimate (eq. 28)."""

    sigma_theta_rad: float
    n: int
    mean_loglik: float


def mle_sigma_theta(deviations_rad, *, bounds=(1e-3, 2.0 * math.pi)) -> SigmaEstimate:
    """Maximise the average wrapped-normal log-likelihood of heading deviations (eq. 28)."""
    from scipy.optimize import minimize_scalar

    x = wrap_angle(np.asarray(deviations_rad, dtype=float).reshape(-1))
    if x.size == 0:
        raise ValueError('deviations_rad: needs at least one heading')
    lo, hi = float(bounds[0]), float(bounds[1])
    # Unwrapped RMS: a good bracket centre; the likelihood is unimodal in sigma in practice.
    res = minimize_scalar(lambda s: -float(np.mean(wrapped_normal_logpdf(x, s))),
                          bounds=(lo, hi), method='bounded',
                          options={'xatol': 1e-6 * max(1.0, hi)})
    return SigmaEstimate(float(res.x), int(x.size), float(-res.fun))


@dataclass
class MotionEstimate:
    """The motion-model parameters used for a virtual target, and where they came from."""

    d_max_m: float
    sigma_theta_rad: float
    n_lengths: int
    n_headings: int
    d_from_prior: bool
    sigma_from_prior: bool
    current_leg_m: float


def estimate_motion(t, xy, lkp, prior_d_max_m: float, prior_sigma_rad: float, *,
                    min_lengths: int = 3, min_headings: int = 3,
                    d_max_estimator: str = 'mle') -> MotionEstimate:
    """Estimate ``d_max`` (eq. 27, ``d_max_estimator``: see :func:`mle_d_max`) and
    ``sigma_theta`` (eq. 28) from an observed track, falling back to the planner's prior
    values when the track holds fewer than ``min_lengths`` complete legs or ``min_headings``
    headings (a floor of ours, not the paper's: a track of a minute or two rarely holds more
    than a few, and one or two legs say little about ``d_max``)."""
    seg = extract_segments(t, xy, lkp)
    if seg.lengths_m.size >= min_lengths:
        d = mle_d_max(seg.lengths_m, seg.censored_m, estimator=d_max_estimator).d_max_m
        d_prior = False
    else:
        d = max(float(prior_d_max_m), float(seg.censored_m.max()) if seg.censored_m.size
                else 0.0, float(seg.lengths_m.max()) if seg.lengths_m.size else 0.0)
        d_prior = True
    if seg.deviations_rad.size >= min_headings:
        s = mle_sigma_theta(seg.deviations_rad).sigma_theta_rad
        s_prior = False
    else:
        s = float(prior_sigma_rad)
        s_prior = True
    return MotionEstimate(d, s, int(seg.lengths_m.size), int(seg.deviations_rad.size),
                          d_prior, s_prior, seg.current_leg_m)


# ------------------------------------------------------------------------------ virtual target


@dataclass
class VirtualTarget:
    """A target hidden from the air, extrapolated from its last estimate.

    ``origin``: the last estimate (position at ``t_s`` and velocity); ``motion``: the
    estimated model.  The target is taken to keep walking its current leg, of which
    ``motion.current_leg_m`` has been seen, so the extrapolation holds for at most
    ``reach_m = max(d_max - current_leg_m, 0)`` more metres (:meth:`expired`).
    """

    origin: TrackEstimate
    motion: MotionEstimate
    speed_mps: float = field(init=False)
    reach_m: float = field(init=False)

    def __post_init__(self):
        vx, vy = self.origin.velocity
        self.speed_mps = math.hypot(vx, vy)
        self.reach_m = max(self.motion.d_max_m - self.motion.current_leg_m, 0.0)

    def position(self, t_s: float) -> tuple[float, float]:
        return self.origin.predict(t_s)

    def travelled_m(self, t_s: float) -> float:
        return self.speed_mps * max(t_s - self.origin.t_s, 0.0)

    def expired(self, t_s: float) -> bool:
        """True once the target must have left the leg it was on (so turned somewhere)."""
        return self.travelled_m(t_s) > self.reach_m

    def gate_m(self, t_s: float, sensor_radius_m: float) -> float:
        """Radius about :meth:`position` within which a sighting can be the lost target: the
        sensor radius plus the chord ``2 s sin(sigma)`` (capped at ``2 s``) for a turn of
        up to two standard deviations after walking ``s`` metres."""
        s = self.travelled_m(t_s)
        return sensor_radius_m + 2.0 * s * math.sin(min(self.motion.sigma_theta_rad,
                                                        0.5 * math.pi))
