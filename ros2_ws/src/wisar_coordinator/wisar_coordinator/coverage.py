"""Swept-disk detection check of many targets against many vehicles (paper eq. 2).

A vehicle detects a target when their distance is at most the vehicle's detection radius.
Vehicles and targets are both sampled at the same ``S + 1`` step times and move in straight
lines at constant speed between samples, so within step interval ``k`` (from sample ``k`` to
``k + 1``) their relative position is ``d(s) = d0 + s (d1 - d0)`` for ``s`` in [0, 1].  The
interval is a *contact* when ``min_s |d(s)| <= radius``, and its *fraction* is the first ``s``
at which ``|d(s)| = radius`` (0 when the interval starts inside the disk).  This is exact for
the linear motion: no contact can slip between samples however fast the vehicle.

Visibility (UAVs cannot see under trees): where ``target_visible`` is given, a contact counts
only if the target is visible at the sample nearest the contact time, i.e. sample ``k`` when
``frac <= 0.5`` and ``k + 1`` otherwise.  A target that enters the disk under trees and walks
into the open while still inside is therefore detected in the first interval whose contact
time (then ``frac = 0``, the interval's start) has a visible nearest sample.

:func:`segment_contact` is the per-interval test (what a per-step engine calls once per
step); :func:`first_contacts` is the same test applied in bulk to every (target, vehicle)
pair over every interval, with a conservative bounding-box pre-filter over blocks of
intervals so that only the candidate blocks get the exact test, in time order, up to the
first contact (a compiled loop, :mod:`.contact_kernel`).  Both use the same arithmetic, so
bulk and per-step checks agree exactly.
"""

from __future__ import annotations

import numpy as np

#: Intervals per block of the bounding-box pre-filter.
DEFAULT_BLOCK = 8
#: Bound on the number of (target, vehicle, block) box tests held at once.
DEFAULT_CHUNK_ELEMENTS = 4_000_000


def segment_contact(a0, a1, b0, b1, radius):
    """Contact of two linearly moving points within one interval.

    ``a0, a1``: vehicle positions at the interval's start and end, shape ``(..., 2)``;
    ``b0, b1``: target positions, shape ``(..., 2)``; ``radius``: detection radius (m), shape
    broadcastable to ``(...)``.  Returns ``(hit, frac)``: ``hit`` bool ``(...)``, True when the
    minimum distance over the interval is at most ``radius``; ``frac`` float ``(...)``, the
    first fraction of the interval at which the distance reaches ``radius`` (0 when it starts
    inside), NaN where there is no contact.
    """
    a0 = np.asarray(a0, dtype=float)
    a1 = np.asarray(a1, dtype=float)
    b0 = np.asarray(b0, dtype=float)
    b1 = np.asarray(b1, dtype=float)
    d0 = b0 - a0
    dd = (b1 - a1) - d0
    r = np.asarray(radius, dtype=float)
    c = d0[..., 0] ** 2 + d0[..., 1] ** 2 - r * r
    bq = d0[..., 0] * dd[..., 0] + d0[..., 1] * dd[..., 1]
    aq = dd[..., 0] ** 2 + dd[..., 1] ** 2
    disc = bq * bq - aq * c
    inside = c <= 0.0
    with np.errstate(invalid='ignore', divide='ignore'):
        # First root of aq s^2 + 2 bq s + c = 0 in the cancellation-free form c / (-bq + sqrt).
        s = c / (-bq + np.sqrt(np.maximum(disc, 0.0)))
        approach = (bq < 0.0) & (disc >= 0.0)
        cross = approach & (s >= 0.0) & (s <= 1.0)
    hit = inside | cross
    frac = np.where(inside, 0.0, np.where(cross, s, np.nan))
    return hit, frac


def _block_boxes(xy, nblk: int, block: int):
    """Bounding boxes of each block of samples; ``xy`` (M, S+1, 2) -> (M, nblk, 4)
    as (xmin, xmax, ymin, ymax).  Block j spans samples j*block .. (j+1)*block (inclusive)."""
    m, s1, _ = xy.shape
    need = nblk * block + 1
    if need > s1:
        xy = np.concatenate([xy, np.repeat(xy[:, -1:], need - s1, axis=1)], axis=1)
    body = xy[:, :nblk * block].reshape(m, nblk, block, 2)
    nxt = xy[:, block:nblk * block + 1:block]  # (m, nblk, 2): first sample of the next block
    lo = np.minimum(body.min(axis=2), nxt)
    hi = np.maximum(body.max(axis=2), nxt)
    return np.stack([lo[..., 0], hi[..., 0], lo[..., 1], hi[..., 1]], axis=-1)


def target_boxes(target_xy, block: int = DEFAULT_BLOCK):
    """The targets' block bounding boxes as :func:`first_contacts` builds them, for a caller
    that checks the same targets against many vehicle sets (``target_boxes=``)."""
    txy = np.asarray(target_xy, dtype=float)
    S = txy.shape[1] - 1
    block = max(1, min(int(block), S))
    return _block_boxes(txy, -(-S // block), block)


def first_contacts(vehicle_xy, target_xy, radius_m, *, target_visible=None,
                   visibility_applies=None, block: int = DEFAULT_BLOCK,
                   chunk_elements: int = DEFAULT_CHUNK_ELEMENTS, target_boxes=None):
    """First contact of every target with every vehicle.

    ``vehicle_xy``: shape ``(V, S+1, 2)``; ``target_xy``: shape ``(N, S+1, 2)``, both sampled
    at the same step times (map frame, metres); ``radius_m``: shape ``(V,)``;
    ``target_visible``: optional bool ``(N, S+1)``, True where a UAV can see the target;
    ``visibility_applies``: optional bool ``(V,)``, the vehicles the visibility rule applies
    to (default: all, when ``target_visible`` is given).

    Returns ``(step_index, frac)``, both shape ``(N, V)``: the first interval ``k`` in
    ``0..S-1`` with a (visible) contact, or -1 for never; and the fraction in [0, 1] of that
    interval at which the distance first reaches the radius (NaN where there is none).
    ``target_boxes``: :func:`target_boxes` of ``target_xy`` with the same ``block``, when the
    caller has them (the same result, without building them again).
    """
    vxy = np.asarray(vehicle_xy, dtype=float)
    txy = np.asarray(target_xy, dtype=float)
    if vxy.ndim != 3 or vxy.shape[-1] != 2:
        raise ValueError(f'vehicle_xy: expected shape (V, S+1, 2), got {vxy.shape}')
    if txy.ndim != 3 or txy.shape[-1] != 2:
        raise ValueError(f'target_xy: expected shape (N, S+1, 2), got {txy.shape}')
    V, S1 = vxy.shape[:2]
    N = txy.shape[0]
    if txy.shape[1] != S1:
        raise ValueError(f'target_xy: {txy.shape[1]} samples but vehicle_xy has {S1}')
    rad = np.broadcast_to(np.asarray(radius_m, dtype=float), (V,))
    vis = None
    if target_visible is not None:
        vis = np.asarray(target_visible, dtype=bool)
        if vis.shape != (N, S1):
            raise ValueError(f'target_visible: expected shape {(N, S1)}, got {vis.shape}')
        applies = (np.ones(V, bool) if visibility_applies is None
                   else np.broadcast_to(np.asarray(visibility_applies, bool), (V,)))
    steps = np.full((N, V), -1, dtype=np.int64)
    fracs = np.full((N, V), np.nan)
    S = S1 - 1
    if S < 1 or N == 0 or V == 0:
        return steps, fracs
    block = max(1, min(int(block), S))
    nblk = -(-S // block)
    vbox = _block_boxes(vxy, nblk, block)  # (V, nblk, 4)
    grow = np.array([-1.0, 1.0, -1.0, 1.0])
    vbox_g = vbox + grow[None, None, :] * rad[:, None, None]  # grown by each radius
    from .contact_kernel import contact_pairs

    use_vis = vis is not None
    vis_arr = vis if use_vis else np.zeros((1, 1), bool)
    app = applies if use_vis else np.zeros(V, bool)
    vxy_c = np.ascontiguousarray(vxy)
    per_target = max(1, V * nblk)
    tchunk = max(1, int(chunk_elements) // per_target)
    for a in range(0, N, tchunk):
        b = min(N, a + tchunk)
        tbox = (_block_boxes(txy[a:b], nblk, block) if target_boxes is None
                else target_boxes[a:b])  # (n, nblk, 4)
        contact_pairs(vxy_c, np.ascontiguousarray(txy[a:b]), np.ascontiguousarray(rad, float),
                      np.ascontiguousarray(vbox_g), np.ascontiguousarray(tbox), int(block),
                      np.ascontiguousarray(vis_arr[a:b] if use_vis else vis_arr), use_vis,
                      np.ascontiguousarray(app, bool), steps[a:b], fracs[a:b])
    return steps, fracs


def first_contacts_reference(vehicle_xy, target_xy, radius_m, *, target_visible=None,
                             visibility_applies=None):
    """Plain per-interval version of :func:`first_contacts` (same arguments and result),
    stepping through the intervals one at a time as a per-step engine does."""
    vxy = np.asarray(vehicle_xy, dtype=float)
    txy = np.asarray(target_xy, dtype=float)
    V, S1 = vxy.shape[:2]
    N = txy.shape[0]
    rad = np.broadcast_to(np.asarray(radius_m, dtype=float), (V,))
    applies = (np.ones(V, bool) if visibility_applies is None
               else np.broadcast_to(np.asarray(visibility_applies, bool), (V,)))
    steps = np.full((N, V), -1, dtype=np.int64)
    fracs = np.full((N, V), np.nan)
    for k in range(S1 - 1):
        hit, frac = segment_contact(vxy[None, :, k], vxy[None, :, k + 1],
                                    txy[:, None, k], txy[:, None, k + 1], rad[None, :])
        if target_visible is not None:
            near = k + (np.nan_to_num(frac, nan=0.0) > 0.5)
            seen = np.where(near == k, target_visible[:, k][:, None],
                            target_visible[:, min(k + 1, S1 - 1)][:, None])
            hit &= seen | ~applies[None, :]
        new = hit & (steps < 0)
        steps[new] = k
        fracs[new] = frac[new]
    return steps, fracs


def sample_trajectories(trajectories, times_s) -> np.ndarray:
    """Positions of each trajectory at ``times_s``: list of V
    :class:`~wisar_msgs_py.types.Trajectory` -> array ``(V, len(times_s), 2)``."""
    times = np.asarray(times_s, dtype=float)
    out = np.empty((len(trajectories), times.size, 2))
    for i, tr in enumerate(trajectories):
        out[i, :, 0] = np.interp(times, tr.t, tr.xy[:, 0])
        out[i, :, 1] = np.interp(times, tr.t, tr.xy[:, 1])
    return out


def detection_times(step_index, frac, times_s):
    """Contact times (s) from :func:`first_contacts`' result: shape ``(N, V)``, ``inf`` where
    there is no contact.  ``times_s``: the ``S + 1`` sample times."""
    times = np.asarray(times_s, dtype=float)
    k = np.asarray(step_index)
    ok = k >= 0
    kc = np.clip(k, 0, max(times.size - 2, 0))
    t = times[kc] + np.nan_to_num(frac, nan=0.0) * (times[np.minimum(kc + 1, times.size - 1)]
                                                    - times[kc])
    return np.where(ok, t, np.inf)
