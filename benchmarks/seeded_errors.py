"""Seeded errors: how many deliberate mistakes in the paper's maths the tests catch.

Each seeded error is one small textual change to the core (a dropped term, the wrong root,
the wrong extreme, a factor set to 1) together with the test files that concern it.  For
each one the four packages are copied to a scratch directory, the change is made in the copy
(never in the checkout), and pytest runs those test files against the copy, stopping at the
first failure.  The error is *killed* when a test fails and *survives* when they all pass.
Every run gets a scratch cache directory (curves built by mutated curve code are never
reused); curves built by unmutated curve code are shared between runs to save time.

Usage::

    .venv/bin/python benchmarks/seeded_errors.py                 # every error, this checkout
    .venv/bin/python benchmarks/seeded_errors.py --only eq14-no-vtmax,eq15-largest-B
    .venv/bin/python benchmarks/seeded_errors.py --rev 4f0149d    # code and tests of a commit
    .venv/bin/python benchmarks/seeded_errors.py --check          # only check the patterns

It prints one Markdown table row per error (docs/planners.md, "What the tests guard").  An
error whose text is not found in the code of the revision is reported as ``n/a``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKGS = ('wisar_msgs_py', 'wisar_coordinator', 'wisar_agents', 'wisar_sim')
#: Modules whose changes change the curves (their runs never share a curve cache).
CURVE_CODE = ('motion.py', 'isoprob.py', 'curves.py', 'terrain.py')

UAV = 'wisar_coordinator/planning/uav_range.py'
UGV = 'wisar_coordinator/planning/ugv.py'
TEAM = 'wisar_coordinator/planning/team.py'
PART = 'wisar_coordinator/planning/partition.py'
ASG = 'wisar_coordinator/planning/assignment.py'
AM2 = 'wisar_coordinator/planning/am2.py'
OPS = 'wisar_coordinator/planning/curveops.py'
MOT = 'wisar_coordinator/motion.py'
ISO = 'wisar_coordinator/isoprob.py'
COV = 'wisar_coordinator/coverage.py'
DEC = 'wisar_coordinator/decisions.py'
TRK = 'wisar_agents/tracking.py'
UAVB = 'wisar_agents/uav.py'
GUI = 'wisar_agents/guidance.py'
SPI = 'wisar_coordinator/planning/spiral.py'
AM1 = 'wisar_coordinator/planning/am1.py'
SWK = 'wisar_coordinator/planning/sweep_kernel.py'
CTK = 'wisar_coordinator/contact_kernel.py'
PLUS = 'wisar_coordinator/planning/plus.py'
SCN = 'wisar_msgs_py/scenario.py'
WLK = 'wisar_coordinator/walk_kernel.py'
SCK = 'wisar_coordinator/planning/shortcut_kernel.py'
ASK = 'wisar_coordinator/planning/astar_kernel.py'
SRK = 'wisar_coordinator/planning/serpentine_kernel.py'

T_UAV = ['tests/test_planning_uav.py']
T_UGV = ['tests/test_planning_ugv.py']
T_TEAM = ['tests/test_planning_team.py']
T_ASG = ['tests/test_planning_assignment.py']
T_BEH = ['tests/test_behaviours.py']
T_TRK = ['tests/test_tracking.py']
T_GUI = ['tests/test_guidance.py']
T_MOT = ['tests/test_motion.py']
T_ISO = ['tests/test_isoprob.py']
T_COV = ['tests/test_coverage.py']
#: The compiled kernels against their numpy references (a seed in either one breaks them).
T_SPEED = ['tests/test_speed_kernels.py']
T_PLUS = ['tests/test_planning_plus.py']
T_PLUS_TOOLS = ['tests/test_plus_tools.py']


@dataclass
class Seed:
    """``edits``: a list of alternatives, each a list of ``(old, new)`` replacements made
    together in ``path``; the first alternative whose every ``old`` occurs exactly once is
    used."""

    name: str
    where: str
    error: str
    path: str
    edits: list
    tests: list


def one(old, new):
    return [[(old, new)]]


SEEDS = [
    # ---- the five places named as unguarded
    Seed('eq14-no-vtmax', 'eq. 14', 'drop the `- v_tmax` term of v_perp_min', UAV,
         one('va / np.maximum(ops.length(ta, p_now), 1e-9) - vt[sel]',
             'va / np.maximum(ops.length(ta, p_now), 1e-9)'), T_UAV + T_SPEED),
    Seed('eq14-4r', 'eq. 14', '4 r instead of 2 r in v_perp_min', UAV,
         one('vmin = 2.0 * rad[sel]', 'vmin = 4.0 * rad[sel]'), T_UAV + T_SPEED),
    Seed('eq15-largest-B', 'eq. 15', 'choose the curve count of largest B', UGV,
         [[("best = min(range(len(rows)), key=lambda i: (rows[i]['B'], rows[i]['n']))",
            "best = max(range(len(rows)), key=lambda i: (rows[i]['B'], rows[i]['n']))")],
          [("return min(range(len(rows)), key=lambda i: (rows[i]['B'], rows[i]['n']))",
            "return max(range(len(rows)), key=lambda i: (rows[i]['B'], rows[i]['n']))")]],
         T_UGV + T_TEAM),
    Seed('eq17-factor-1', 'eqs. 17-18', 'UGV slope factor set to 1 in the ride', UGV,
         [[('    return ugv_slope_factor(slope)\n', '    return np.ones(np.shape(slope))\n'),
           ('fac = ugv_slope_factor(gx * np.cos(hd) + gy * np.sin(hd))', 'fac = 1.0')]],
         T_UGV),
    Seed('resume-rejoins', 'Sec. 4.2.3', 'UAV resume re-joins the old plan', UAVB,
         one('        return resume_range(uav, k, t_s, xy)\n',
             '        return rejoin_plan(uav.plan_xy, uav.ctx.times, k, xy, '
             'float(uav.spec.speed_mps))\n'), T_BEH),
    Seed('am2-fixed-heading', 'AM-2 (Sec. 5.2)', 'AM-2 always takes the first heading', AM2,
         [[('h = int(np.argmax(gain))', 'h = 0')],
          [('best = int(np.argmax(gain))', 'best = 0')]], T_TEAM),
    Seed('am2-forgets', 'AM-2 (Sec. 5.2)', 'AM-2 re-plan starts a fresh belief', AM2,
         one('    kept = previous_belief(previous, curves, t0, o)\n', '    kept = None\n'),
         T_SPEED),
    Seed('am2-kept-unswept', 'AM-2 (Sec. 5.2)', 'AM-2 re-plan keeps the particles already '
         'swept', AM2, one('        w = bel.weights_at(t0)\n',
                           '        w = np.ones(part.shape[0])\n'), T_SPEED),
    Seed('clue-detections', 'Sec. 4.3', 'UAV-to-range assignment by sample detections '
         '(the former default)', PART,
         one("assignment: str = 'bottleneck'", "assignment: str = 'detections'"), T_TEAM),
    Seed('eq27-unbiased', 'eq. 27', 'd_max estimate (n+1)/n max (the former default)', TRK,
         one("*, estimator: str = 'mle') -> DMaxEstimate:",
             "*, estimator: str = 'unbiased') -> DMaxEstimate:"), T_TRK),
    # ---- UAV range planner
    Seed('eq10-double-dtheta', 'eq. 10', 'bearing advances 2 dtheta for C dtheta of '
         'percentile', UAV, one('th1 = tha + dth\n', 'th1 = tha + 2.0 * dth\n'),
         T_UAV + T_SPEED),
    Seed('eq11-static-dest', 'eqs. 11-12', 'destination taken at t0, not t0 + dt', OPS,
         [[('A = v2t - gr * gr', 'A = v2t'), ('Bh = gr * (rc - qq)', 'Bh = 0.0 * gr'),
           ('rad[todo[ok]] = (rc + gr * dt)[ok]', 'rad[todo[ok]] = (rc + 0.0 * dt)[ok]')]],
         T_UAV + T_SPEED),
    Seed('eq14-inverted', 'eq. 14', 'constrain the steps that are fast enough', UAV,
         one('cons = vperp < vmin_eff - 1e-9', 'cons = vperp > vmin_eff - 1e-9'),
         T_UAV + T_SPEED),
    Seed('eq14-clockwise', 'eq. 14', 'held heading turned clockwise', UAV,
         [[('hx = nx[ci] * af - ny[ci] * sq', 'hx = nx[ci] * af + ny[ci] * sq'),
           ('hy = ny[ci] * af + nx[ci] * sq', 'hy = ny[ci] * af - nx[ci] * sq')]],
         T_UAV + T_SPEED),
    # ---- the same errors in the compiled sweep (the planners' path)
    Seed('eq14-no-vtmax-compiled', 'eq. 14', 'compiled sweep: drop the `- v_tmax` term', SWK,
         one('_length(ltab, times, pcts, t_step, p_step, ta, p_now), 1e-9) - vt[i]',
             '_length(ltab, times, pcts, t_step, p_step, ta, p_now), 1e-9)'), T_UAV),
    Seed('eq14-4r-compiled', 'eq. 14', 'compiled sweep: 4 r instead of 2 r in v_perp_min',
         SWK, one('vmin = 2.0 * rad[i] * va', 'vmin = 4.0 * rad[i] * va'), T_UAV),
    Seed('eq10-double-dtheta-compiled', 'eq. 10', 'compiled sweep: bearing advances '
         '2 dtheta', SWK, one('th1 = tha + dth\n', 'th1 = tha + 2.0 * dth\n'), T_UAV),
    Seed('eq11-static-dest-compiled', 'eqs. 11-12', 'compiled sweep: destination taken at '
         't0', SWK, [[('A = v2 - gr * gr', 'A = v2'), ('Bh = gr * (rc - q)', 'Bh = 0.0 * gr'),
                      ('return dt, rc + gr * dt', 'return dt, rc + 0.0 * dt')]], T_UAV),
    Seed('eq14-inverted-compiled', 'eq. 14', 'compiled sweep: constrain the steps that are '
         'fast enough', SWK, one('if vperp < vmin_eff - 1e-9:', 'if vperp > vmin_eff - 1e-9:'),
         T_UAV),
    Seed('eq14-clockwise-compiled', 'eq. 14', 'compiled sweep: held heading turned clockwise',
         SWK, [[('hx = nx * af - ny * sq', 'hx = nx * af + ny * sq'),
                ('hy = ny * af + nx * sq', 'hy = ny * af - nx * sq')]], T_UAV),
    Seed('transit-latest', 'Sec. 4.1.1', 'transit to the start curve at the latest bearing',
         UAV, one('k = int(np.nanargmin(dt))', 'k = int(np.nanargmax(dt))'), T_UAV + T_TEAM),
    Seed('skip-band-double', 'Sec. 4.1.1', 'skipped band twice the half-width each side',
         UAV, [[('w = halfwidth_m / drdp if', 'w = 2.0 * halfwidth_m / drdp if')],
               [('memo[key] = halfwidth_m / drdp if', 'memo[key] = 2.0 * halfwidth_m / drdp if')]],
         T_UAV),
    Seed('resume-from-here', 'Sec. 4.2.3', 'resume from the current percentile, not the one '
         'left', UAVB, one('    if uav.left_at is not None:\n', '    if False:\n'), T_BEH),
    # ---- UGV planning
    Seed('eq16-floor', 'eq. 16', 'n_g l_j / l_total truncated (no + 0.5)', UGV,
         one('np.floor(int(n_ugvs) * lengths / total + 0.5)',
             'np.floor(int(n_ugvs) * lengths / total)'), T_UGV),
    Seed('eq16-equal', 'eq. 16', 'UGVs split equally, not by curve length', UGV,
         one('np.floor(int(n_ugvs) * lengths / total + 0.5)',
             'np.floor(int(n_ugvs) / lengths.size + 0.5 + 0.0 * lengths)'), T_UGV + T_TEAM),
    Seed('eq15-no-E', 'eq. 15', 'B without the return-time term E_n', UGV,
         [[("0.5 * r['T'] / mx['T'] + 0.5 * r['E'] / mx['E']", "0.5 * r['T'] / mx['T']")]],
         T_UGV + T_TEAM),
    Seed('eq15-S-inverted', 'eq. 15', 'S_n is the fraction detected, not missed', UGV,
         one('S = 1.0 - float(found.mean())', 'S = float(found.mean())'), T_UGV + T_TEAM),
    Seed('eq8-E-mean', 'eqs. 8, 15', 'E_n from the mean UGV, not the nearest', UGV,
         one('E = float(np.mean(d.min(axis=1)))', 'E = float(np.mean(d.mean(axis=1)))'),
         T_UGV + T_TEAM),
    Seed('eq18-clockwise', 'eq. 18', 'the clockwise solution of eq. 18', UGV,
         one('scan = tha[:, None] + h[:, None] * np.arange(nscan)[None, :]',
             'scan = tha[:, None] - h[:, None] * np.arange(nscan)[None, :]'), T_UGV),
    Seed('ugv-join-latest', 'Sec. 4.2.3', 'UGV joins its curve at the latest point', UGV,
         one('k = int(np.nanargmin(np.where(np.isfinite(tau), tau, np.nan)))',
             'k = int(np.nanargmax(np.where(np.isfinite(tau), tau, np.nan)))'), T_UGV),
    # ---- assignment
    Seed('threshold-strict', 'Sec. 4.3', 'Threshold algorithm tests c < threshold', ASG,
         one('if _perfect(c <= values[mid]) is not None:',
             'if _perfect(c < values[mid]) is not None:'), T_ASG),
    Seed('bottleneck-minsum', 'Sec. 4.3', 'bottleneck solver returns the least total', ASG,
         one('w = np.where(c <= thr, c, big) + eps',
             'w = np.where(c <= np.inf, c, big) + eps'), T_ASG),
    Seed('partition-owner-transposed', 'Sec. 4.3', 'bottleneck mapping read the wrong way '
         '(UAV index taken as range index)', PART,
         one('                owner[m] = i\n', '                owner[i] = m\n'), T_TEAM),
    Seed('fixed-ranges-minsum', 'Sec. 4.3', 'fixed ranges assigned by least total time', TEAM,
         [[('asg = bottleneck_assignment(cost)',
            'from .assignment import min_time_assignment; asg = min_time_assignment(cost)')]],
         T_TEAM),
    # ---- interception
    Seed('eq26-sign', 'eq. 26', 'v_g = v_t - alpha d', GUI,
         one('return (vx + alpha * dx, vy + alpha * dy), 1.0 / alpha',
             'return (vx - alpha * dx, vy - alpha * dy), 1.0 / alpha'), T_GUI),
    Seed('eq25-slower-root', 'eqs. 25-26', 'the smaller alpha when both roots are positive',
         GUI, one('        elif dv < 0.0:  # both roots positive: the larger (faster '
                  'interception)\n            alpha = (root - dv) / dd',
                  '        elif dv < 0.0:  # both roots positive: the larger (faster '
                  'interception)\n            alpha = (-root - dv) / dd'), T_GUI),
    Seed('intercept-later-root', 'eqs. 20-26', 'minimum interception time: the later root '
         'for a faster, closing target', DEC,
         one('return dd / (math.sqrt(disc) - dv)', 'return dd / (-math.sqrt(disc) - dv)'),
         T_GUI),
    Seed('intercept-flat-speed', 'eq. 17, Sec. 4.2.1', 'interceptor ignores the slope',
         'wisar_agents/ugv.py', one('speed = speed * max(f, 1e-3)', 'speed = speed * 1.0'),
         T_BEH),
    Seed('dispatch-distance', 'Sec. 4.2.1', 'closest UGV by distance, not travel time', DEC,
         one('tt = self.travel_time_s(n, x, p_next, v)',
             'tt = math.hypot(p_next[0] - x[0], p_next[1] - x[1])'), T_BEH),
    # ---- the walk model, curves, detection
    Seed('eq1-half-sigma', 'eq. 1', 'headings drawn with sigma_theta / 2', MOT,
         one('h = bearing + self.sigma * noise', 'h = bearing + 0.5 * self.sigma * noise'),
         T_MOT),
    Seed('eq1-about-heading', 'eq. 1', 'headings about the previous heading, not the bearing '
         'from the LKP', MOT,
         one('h = bearing + self.sigma * noise', 'h = self.heading_rad[idx] + self.sigma * noise'),
         T_MOT),
    Seed('eq1-half-dmax', 'eq. 1', 'segment lengths U(0, d_max / 2)', MOT,
         one('self.remaining_m[idx] = self.rng.uniform(0.0, self.d_max, size=idx.size)',
             'self.remaining_m[idx] = self.rng.uniform(0.0, 0.5 * self.d_max, size=idx.size)'),
         T_MOT),
    Seed('speeds-folded', 'Sec. 5.2', 'negative speed draws folded, not redrawn', MOT,
         one('    bad = np.flatnonzero(v <= 0.0)\n',
             '    v = np.abs(v)\n    bad = np.flatnonzero(v <= 0.0)\n'), T_MOT),
    Seed('eq2-start-only', 'eq. 2', 'contact only when an interval starts inside the disk',
         COV, one('    hit = inside | cross\n', '    hit = inside | (cross & False)\n'), T_COV),
    Seed('trees-start-sample', 'Sec. 2.1 (a)', 'visibility at the interval start, not the '
         'nearest sample', COV,
         one('late = np.nan_to_num(frac, nan=0.0) > 0.5',
             'late = np.nan_to_num(frac, nan=0.0) > 1.5'), T_COV),
    Seed('trees-start-sample-compiled', 'Sec. 2.1 (a)', 'compiled contact check: visibility '
         'at the interval start', CTK,
         one('seen = vis[i, k + 1] if frac > 0.5 else vis[i, k]',
             'seen = vis[i, k + 1] if frac > 1.5 else vis[i, k]'), T_COV),
    Seed('eq2-start-only-compiled', 'eq. 2', 'compiled contact check: contact only when an '
         'interval starts inside the disk', CTK,
         one('if not (bq < 0.0 and disc >= 0.0):', 'if True:'), T_COV),
    Seed('contact-late-block', 'eq. 2', 'compiled contact check: the last contact of a '
         'block, not the first', CTK,
         one('                    done = True\n                    break\n',
             '                    done = True\n'), T_COV),
    Seed('curves-window-offset', 'Sec. 3.1', 'bearing window starts at the bearing instead of '
         'being centred on it', ISO,
         one('idx = (ic[:, None] + (np.arange(K) - K // 2)[None, :]) % n',
             'idx = (ic[:, None] + np.arange(K)[None, :]) % n'), T_ISO),
    Seed('curves-not-monotone-t', 'Sec. 3.1', 'curves not made monotone in time', ISO,
         one('    np.maximum.accumulate(table, axis=0, out=table)\n', ''), T_ISO),
    Seed('curves-100-unscaled', 'Sec. 3.1', '100 % curve not scaled to enclose the samples',
         ISO, one('scale = max(1.0, float(ratio.max())) if ratio.size else 1.0',
                  'scale = 1.0'), T_ISO),
    # ---- tracking
    Seed('virtual-static', 'Sec. 4.2.2', 'virtual target stands at the last estimate', TRK,
         one('    def position(self, t_s: float) -> tuple[float, float]:\n'
             '        return self.origin.predict(t_s)',
             '    def position(self, t_s: float) -> tuple[float, float]:\n'
             '        return self.origin.position'), T_TRK + T_BEH),
    Seed('virtual-full-leg', 'Sec. 4.2.2', 'virtual target may walk a whole d_max after the '
         'loss', TRK,
         one('self.reach_m = max(self.motion.d_max_m - self.motion.current_leg_m, 0.0)',
             'self.reach_m = self.motion.d_max_m'), T_TRK),
    Seed('virtual-gate-narrow', 'Sec. 4.2.2', 're-detection gate half as wide', TRK,
         one('return sensor_radius_m + 2.0 * s * math.sin(',
             'return sensor_radius_m + 1.0 * s * math.sin('), T_TRK),
    Seed('eq28-unwrapped', 'eq. 28', 'plain normal instead of the wrapped normal', TRK,
         one('        n_wraps = int(min(20, 2 + math.ceil(3.0 * sigma / TWO_PI)))',
             '        n_wraps = 0'), T_TRK),
    Seed('eq28-about-first-heading', 'eq. 28', 'deviations from the first heading, not the '
         'bearing from the LKP', TRK,
         one('dev = wrap_angle(headings - bearing)', 'dev = wrap_angle(headings - headings[0])'),
         T_TRK),
    # ---- AM-1
    Seed('am1-spacing-r', 'AM-1 (Sec. 5.2)', 'spiral turns r apart, not one footprint 2 r', AM1,
         one('pts = spiral_points(lkp, inner, R_i, 2.0 * v.radius_m * o.spacing_factor)',
             'pts = spiral_points(lkp, inner, R_i, v.radius_m * o.spacing_factor)'), T_TEAM),
    # ---- proposed_plus
    Seed('plus-stone-unclipped', 'proposed_plus (Stone)', 'effort ln(g / lambda) not clipped '
         'at 0', PLUS, one('phi[ok] = np.maximum(lg - log_lam, 0.0)', 'phi[ok] = lg - log_lam'),
         T_PLUS),
    Seed('plus-stone-mass', 'proposed_plus (Stone)', 'allocation by mass, not mass per area',
         PLUS, one('g = m[ok] / A[ok]', 'g = m[ok]'), T_PLUS),
    Seed('plus-lanes-double', 'proposed_plus (UAVs)', 'serpentine lanes two footprints apart',
         SRK, one('+ d_p * ki * 2.0 * ri, 0.0)', '+ d_p * ki * 4.0 * ri, 0.0)'), T_PLUS),
    Seed('plus-lanes-local-width', 'proposed_plus (UAVs)', 'serpentine lanes one local '
         'footprint width in percent apart (the table\'s slope over 1 %)', SRK,
         one('                        p_new = _percentile_at(table, times, pcts, nb, dth, t_step,\n'
             '                                               thg % TWO_PI, r_new, t)',
             '                        p_new = p + d_p * ki * 2.0 * ri / max((_radius(\n'
             '                            flat, times, pcts, nb, dth, t_step, p_step, thg, t,\n'
             '                            min(p + 0.5, 100.0)) - _radius(\n'
             '                            flat, times, pcts, nb, dth, t_step, p_step, thg, t,\n'
             '                            max(p - 0.5, 0.0))) / 1.0, 1e-6)'), T_PLUS),
    Seed('plus-uav-overspeed', 'proposed_plus (UAVs)', 'serpentine steps flown at 1.2 v', PLUS,
         one('dt, r1 = ops.intercept_time(th1, p1, x[idx], y[idx], t[idx], v[idx],',
             'dt, r1 = ops.intercept_time(th1, p1, x[idx], y[idx], t[idx], 1.2 * v[idx],'),
         T_PLUS),
    Seed('plus-closers-never', 'proposed_plus (UGVs)', 'closing UGVs never chosen', PLUS,
         one('            if sc > best[0]:', '            if False:'), T_PLUS),
    Seed('plus-closer-eta-straight', 'proposed_plus (scores)', "candidates count a closer's "
         'straight-line time, not twice it', PLUS,
         one('out[i] |= scorer.confirmable(i, ta, scorer.eta_factor * d + scorer.eta_extra_s)',
             'out[i] |= scorer.confirmable(i, ta, d + scorer.eta_extra_s)'), T_PLUS),
    Seed('plus-hidden-ignored', 'proposed_plus (scores)', 'a UAV find counted although the '
         'sample walks under trees before a UGV can be there', PLUS,
         one('            ok &= h == 0', '            ok &= h >= 0'), T_PLUS),
    Seed('plus-choice-far', 'proposed_plus (joint choice)', 'the plan chosen among the '
         'candidates more than a standard error below the best', PLUS,
         one("near = [c for c in cands if top['score'] - c['score'] <= math.sqrt(",
             "near = [c for c in cands if top['score'] - c['score'] > math.sqrt("), T_PLUS),
    Seed('plus-one-pass', 'proposed_plus (joint choice)', 'no band solved for two passes, '
         'even where the band reaches 100 %', PLUS,
         one("            starts = [a for a, c in got.items() if c['b'] >= 100.0 - 1e-9",
             "            starts = [a for a, c in got.items() if c['b'] > 100.0"), T_PLUS),
    Seed('plus-not-a-method', 'proposed_plus (tools)', 'the method missing from the names a '
         'scenario or tool accepts', SCN,
         one("METHODS = ('proposed', 'am1', 'am2', 'proposed_plus')",
             "METHODS = ('proposed', 'am1', 'am2')"), T_PLUS_TOOLS),
    Seed('walk-stuck-any-block', 'eq. 1 (terrain)', 'compiled walk: every blocked step counts '
         'as a heading into an obstacle, however far it went', WLK,
         one('if blocked and d <= 2.0 * edge_eps:', 'if blocked:'), T_MOT),
    Seed('walk-trees-off-grid', 'eq. 1 (terrain)', 'compiled walk: the border cell\'s trees '
         'slow walkers off the grid', WLK,
         one('if has_trees and trees[cell] and inside:', 'if has_trees and trees[cell]:'),
         T_MOT),
    Seed('leg-slope-off-grid', 'eq. 17', "compiled leg times: the border cell's slope off the "
         'grid', SCK, one('slope = (gx[c] * ch + gy[c] * sh) if inside else 0.0',
                          'slope = (gx[c] * ch + gy[c] * sh)'), T_UGV),
    Seed('chain-one-short', 'grid paths', 'the predecessor chain stops one cell before the '
         'source', ASK, one('    while c != src:\n        c = pred[c]',
                            '    while pred[c] != src:\n        c = pred[c]'), T_UGV),
]


def export_tree(dest: Path, rev: str | None):
    """The packages, tests and pytest.ini of the checkout (``rev`` None) or of a commit."""
    parts = ['ros2_ws/src', 'tests', 'pytest.ini']
    dest.mkdir(parents=True, exist_ok=True)
    if rev is None:
        for p in parts:
            src = ROOT / p
            if src.is_dir():
                shutil.copytree(src, dest / p, ignore=shutil.ignore_patterns(
                    '__pycache__', '*.egg-info', 'build'))
            else:
                shutil.copy2(src, dest / p)
        return
    arch = subprocess.run(['git', '-C', str(ROOT), 'archive', rev, *parts],
                          check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(dest)], input=arch, check=True)


def apply(seed: Seed, tree: Path) -> bool:
    """Make the seed's edits in ``tree``; False when no alternative matches."""
    f = tree / 'ros2_ws/src' / seed.path.split('/')[0] / seed.path
    text = f.read_text()
    for alt in seed.edits:
        if all(text.count(old) == 1 for old, _ in alt):
            for old, new in alt:
                text = text.replace(old, new)
            f.write_text(text)
            return True
    return False


def run_tests(tree: Path, tests, cache: Path, timeout_s: float):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(str(tree / 'ros2_ws/src' / p) for p in PKGS)
    env['WISAR_CACHE_DIR'] = str(cache)
    env['MPLBACKEND'] = 'Agg'
    cmd = [sys.executable, '-m', 'pytest', '-x', '-q', '-p', 'no:cacheprovider', '-m',
           'not ros', *tests]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        rc = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        rc = None
    return rc, out, time.perf_counter() - t0


def failed_test(out: str) -> str:
    for line in out.splitlines():
        if line.startswith('FAILED ') or line.startswith('ERROR '):
            return line.split()[1].split('::')[-1].split(' ')[0]
    return ''


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--only', help='comma-separated seed names')
    ap.add_argument('--rev', help='run on the code and tests of this git revision')
    ap.add_argument('--check', action='store_true', help='only check that the edits apply')
    ap.add_argument('--timeout-s', type=float, default=300.0)
    ap.add_argument('--log-dir', type=Path, help='keep each run\'s pytest output here')
    args = ap.parse_args(argv)
    seeds = SEEDS
    if args.only:
        want = args.only.split(',')
        unknown = [w for w in want if w not in {s.name for s in SEEDS}]
        if unknown:
            print(f'--only: unknown seed {unknown[0]!r}', file=sys.stderr)
            return 2
        seeds = [s for s in SEEDS if s.name in want]
    with tempfile.TemporaryDirectory(prefix='seeded-') as tmp:
        tmp = Path(tmp)
        clean = tmp / 'clean'
        export_tree(clean, args.rev)
        shared_cache = tmp / 'curves'
        shared_cache.mkdir()
        killed = total = 0
        print('| seeded error | where | tests | result |')
        print('|---|---|---|---|')
        for s in seeds:
            tree = tmp / 'run'
            if tree.exists():
                shutil.rmtree(tree)
            shutil.copytree(clean, tree)
            ok = apply(s, tree)
            tests = ', '.join(Path(t).name for t in s.tests)
            if not ok:
                print(f'| `{s.name}`: {s.error} | {s.where} | {tests} | n/a |', flush=True)
                continue
            if args.check:
                print(f'| `{s.name}`: {s.error} | {s.where} | {tests} | applies |', flush=True)
                continue
            curve = any(s.path.endswith(c) for c in CURVE_CODE)
            cache = tmp / 'cache'
            if cache.exists():
                shutil.rmtree(cache)
            if curve:
                cache.mkdir()
            else:
                shutil.copytree(shared_cache, cache)
            rc, out, dt = run_tests(tree, s.tests, cache, args.timeout_s)
            if not curve:
                for f in cache.glob('curves-*'):
                    if not (shared_cache / f.name).exists():
                        shutil.copy2(f, shared_cache / f.name)
            if args.log_dir:
                args.log_dir.mkdir(parents=True, exist_ok=True)
                (args.log_dir / f'{s.name}.log').write_text(out)
            total += 1
            if rc is None:
                verdict = 'killed (timeout)'
                killed += 1
            elif rc == 0:
                verdict = '**survives**'
            elif rc == 1:
                verdict = f'killed ({failed_test(out)})'
                killed += 1
            else:
                verdict = f'error (pytest exit {rc})'
            print(f'| `{s.name}`: {s.error} | {s.where} | {tests} | {verdict} |', flush=True)
        if not args.check:
            print(f'\n{killed} of {total} seeded errors killed')
    return 0


if __name__ == '__main__':
    sys.exit(main())
