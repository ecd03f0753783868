"""Analytic iso-probability curve tables for the planner tests.

``r(theta, t, p) = a(p) * t * shape(theta)``: every curve is a scaled copy of one closed
shape growing linearly in time, so radii, lengths, normals and percentiles have closed forms
that do not depend on the planners' code.
"""

import numpy as np

from wisar_coordinator.curves import IsoCurves


def rate_mps(p, rate0_mps=0.15):
    """Growth rate (m/s) of the p% curve: ``rate0_mps`` at 0 % rising by 0.9 m/s to 100 %."""
    return rate0_mps + 0.9 * np.asarray(p, float) / 100.0


def analytic_curves(t_max_s=12000.0, dt_s=60.0, ellipticity=0.0, nb=360, t0_s=0.0,
                    rate0_mps=0.15):
    """Curves ``r = rate_mps(p) * t * (1 + ellipticity cos(theta))``; with ``rate0_mps=0``
    the 0 % curve is the LKP itself, as the Monte Carlo builder makes it."""
    times = np.arange(t0_s, t_max_s + 1e-9, dt_s)
    pcts = np.linspace(0.0, 100.0, 101)
    bear = 2 * np.pi * np.arange(nb) / nb
    shape = 1.0 + ellipticity * np.cos(bear)
    radius = (rate_mps(pcts, rate0_mps)[None, :, None] * times[:, None, None]
              * shape[None, None, :])
    return IsoCurves(times, pcts, bear, radius)


def curve_normal(curves, theta, t, p, h=1e-4):
    """Outward unit normal of the p% curve by central differences of IsoCurves.point."""
    a = curves.point(theta - h, t, p)
    b = curves.point(theta + h, t, p)
    tx, ty = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    n = np.hypot(tx, ty)
    return ty / n, -tx / n


#: A short scenario on small flat ground (a YAML document as a dict) for the command-line
#: tools' tests: one UAV, two UGVs on the 30 and 70 % curves, 600 s of search.
SMALL_SCENARIO = {
    'name': 'cli_small', 'seed': 4,
    'time': {'start_s': 3600, 'end_s': 4200, 'step_s': 1.0},
    'target': {'speed_mean_mps': 0.7, 'speed_std_mps': 0.23, 'sigma_theta_rad': 1.047,
               'd_max_m': 100},
    'terrain': {'kind': 'flat', 'size_m': 12000, 'resolution_m': 40},
    'curves': {'samples': 2000, 'bearings': 90, 'percentiles': 21, 'dt_s': 120},
    'team': {'uavs': {'count': 1, 'speed_mps': 50, 'radius_m': 30},
             'ugvs': {'count': 2, 'speed_mps': 5, 'radius_m': 5, 'curves_pct': [30, 70],
                      'per_curve': [1, 1]}},
}


def tilted_plane(gx, gy, size_m=12000.0, res=20.0):
    """Terrain tilted as the plane h = gx x + gy y (no trees, no obstacles): the same
    gradient everywhere, so a UGV's speed factor depends on its heading only."""
    from wisar_msgs_py.terrain import Terrain

    n = int(size_m / res)
    c = -size_m / 2 + (np.arange(n) + 0.5) * res
    elev = gx * c[None, :] + gy * c[:, None]
    return Terrain((-size_m / 2, -size_m / 2), res, elev, np.zeros((n, n), bool),
                   np.zeros((n, n), bool))
