"""``wisar_isoprob``: print (or draw) a scenario's iso-probability curves.

    wisar_isoprob --scenario table1 --times 3600 7200 --percentiles 10 50 90 --json

prints ``{"times_s": [...], "percentiles": [...], "bearings_rad": [...], "radius_m":
[[[...]]]}`` with ``radius_m[time][percentile][bearing]`` in metres from the LKP and
bearings counter-clockwise from +x.  Without ``--json`` it prints a table of the mean,
smallest and largest radius and the length of each curve.  ``--plot FILE.png`` draws the
curves over the terrain.  A bad scenario or argument: one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np


def _parser():
    p = argparse.ArgumentParser(
        prog='wisar_isoprob', description='Iso-probability curves x_c(theta, t, p) of a '
        'scenario (Monte Carlo of the lost-person model, cached on disk).')
    p.add_argument('--scenario', required=True, metavar='NAME|FILE',
                   help='a shipped scenario name or a scenario YAML file')
    p.add_argument('--times', type=float, nargs='+', metavar='T',
                   help='times in seconds since the target left the LKP '
                        '(default: time.start_s and time.end_s)')
    p.add_argument('--percentiles', type=float, nargs='+', metavar='P',
                   help='percentiles, 0-100 (default: 10 50 90)')
    p.add_argument('--bearings', type=int, metavar='N',
                   help='bearings 2*pi*k/N to report (default: the table resolution)')
    p.add_argument('--json', action='store_true', help='print the radii as JSON')
    p.add_argument('--plot', metavar='FILE.png', help='draw the curves over the terrain')
    p.add_argument('--samples', type=int, metavar='N',
                   help='Monte Carlo samples (default: the scenario\'s curves.samples)')
    p.add_argument('--cache-dir', metavar='DIR',
                   help='curve cache (default: $WISAR_CACHE_DIR or ~/.cache/wisar)')
    p.add_argument('--no-cache', action='store_true', help='build the curves afresh')
    return p


def _fail(msg: str) -> int:
    print(f'wisar_isoprob: {msg}', file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from wisar_msgs_py.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        return _fail(str(exc))
    from wisar_msgs_py.terrain import TerrainError, terrain_from_spec

    from .isoprob import curves_for_scenario
    times = args.times if args.times else [sc.start_s, sc.end_s]
    pcts = args.percentiles if args.percentiles else [10.0, 50.0, 90.0]
    for t in times:
        if not math.isfinite(t) or t < 0:
            return _fail(f'--times: must be finite and not negative, got {t:g}')
        if t > sc.end_s:
            return _fail(f'--times: {t:g} is after time.end_s ({sc.end_s:g})')
    for p in pcts:
        if not 0.0 <= p <= 100.0:
            return _fail(f'--percentiles: must lie in [0, 100], got {p:g}')
    if args.bearings is not None and args.bearings < 3:
        return _fail(f'--bearings: must be at least 3, got {args.bearings}')
    if args.samples is not None:
        if args.samples < 100:
            return _fail(f'--samples: must be at least 100, got {args.samples}')
        sc = dataclasses.replace(sc, curves=dataclasses.replace(sc.curves,
                                                                samples=args.samples))
        from wisar_msgs_py.scenario import LIMITS, check_limits
        if args.samples > LIMITS.curve_samples:
            return _fail(f'--samples: must be at most {LIMITS.curve_samples:,}, '
                         f'got {args.samples:,}')
        try:
            check_limits(sc)
        except ScenarioError as exc:
            return _fail(f'--samples: {exc}')
    try:
        terrain = terrain_from_spec(sc.terrain, sc.seed, centre_xy=sc.lkp)
    except (TerrainError, OSError) as exc:
        return _fail(f'{sc.source}: terrain: {str(exc).splitlines()[0]}')
    cache = False if args.no_cache else args.cache_dir
    curves = curves_for_scenario(sc, cache_dir=cache, terrain=terrain)

    nb = args.bearings or curves.bearings_rad.size
    th = 2.0 * math.pi * np.arange(nb) / nb
    T = np.asarray(times, float)
    Pc = np.asarray(pcts, float)
    R = curves.radius(th[None, None, :], T[:, None, None], Pc[None, :, None])
    if args.json:
        print(json.dumps({'times_s': T.tolist(), 'percentiles': Pc.tolist(),
                          'bearings_rad': th.tolist(),
                          'radius_m': np.round(R, 3).tolist()}))
    else:
        print(f'{sc.name}: iso-probability curves about the LKP '
              f'({curves.lkp[0]:g}, {curves.lkp[1]:g}) '
              f'({sc.curves.samples} samples)')
        print(f'{"t (s)":>9} {"p (%)":>6} {"mean r (m)":>11} {"min r":>9} {"max r":>9} '
              f'{"length (m)":>11}')
        for i, t in enumerate(T):
            for j, p in enumerate(Pc):
                r = R[i, j]
                print(f'{t:9.0f} {p:6.1f} {r.mean():11.1f} {r.min():9.1f} {r.max():9.1f} '
                      f'{float(curves.length(t, p)):11.1f}')
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        from .viz import curves_figure
        fig = curves_figure(curves, terrain, T, Pc, title=f'{sc.name}: iso-probability curves')
        try:
            fig.savefig(args.plot, dpi=110)
        except OSError as exc:
            return _fail(f'--plot: {exc}')
        finally:
            plt.close(fig)
    return 0


if __name__ == '__main__':
    sys.exit(main())
