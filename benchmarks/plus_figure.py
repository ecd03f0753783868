"""Figure of the comparison totals: the paper's, ours for every method, and the bound.

Usage: .venv/bin/python benchmarks/plus_figure.py OUT.png RESULTS.json... [--bound B.json]

Each RESULTS.json is a ``compare.sh`` output (``results.json``); runs of the same scenario are
merged (e.g. the paper's three methods and ``proposed_plus`` run apart on the same targets
and seeds).  One panel per scenario: the totals per UGV radius, the paper's figures as open
bars for its methods, the space-time bound (``benchmarks/bound.py --json``) as a line.
"""

from __future__ import annotations

import argparse
import json


def main(argv=None):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from wisar_sim.paper import paper_table_by_name

    ap = argparse.ArgumentParser()
    ap.add_argument('out')
    ap.add_argument('results', nargs='+')
    ap.add_argument('--bound', default=None)
    args = ap.parse_args(argv)
    by = {}
    for path in args.results:
        d = json.load(open(path))
        rows = by.setdefault(d['scenario'], {'targets': d['targets'], 'runs': {}})['runs']
        for r in d['runs']:
            rows[(r['method'], r['ugv_radius_m'])] = r['total']
    bound = {}
    if args.bound:
        for r in json.load(open(args.bound)):
            bound[(r['scenario'], r['ugv_radius_m'])] = r['bound']
    names = list(by)
    fig, axes = plt.subplots(1, len(names), figsize=(6.2 * len(names), 4.6), squeeze=False)
    order = ['proposed', 'am1', 'am2', 'proposed_plus']
    colours = {'proposed': 'tab:blue', 'am1': 'tab:orange', 'am2': 'tab:green',
               'proposed_plus': 'tab:red'}
    for ax, name in zip(axes[0], names):
        d = by[name]
        radii = sorted({r for _, r in d['runs']})
        methods = [m for m in order if any((m, r) in d['runs'] for r in radii)]
        x = np.arange(len(radii))
        w = 0.8 / len(methods)
        try:
            paper = paper_table_by_name(name)
        except KeyError:
            paper = None
        for k, m in enumerate(methods):
            vals = [d['runs'].get((m, r), np.nan) for r in radii]
            ax.bar(x + (k - (len(methods) - 1) / 2) * w, vals, w * 0.9, color=colours[m],
                   label=m)
            if paper is not None and m in paper.mean_intercept_s:
                pv = [paper.counts['total'][m][paper.column(30.0, r)] for r in radii]
                ax.bar(x + (k - (len(methods) - 1) / 2) * w, pv, w * 0.9, fill=False,
                       edgecolor='black', linestyle='--', linewidth=0.8,
                       label='paper' if k == 0 else None)
        for i, r in enumerate(radii):
            b = bound.get((name, r))
            if b is not None:
                ax.hlines(b * d['targets'], i - 0.45, i + 0.45, colors='black',
                          label='bound' if i == 0 else None)
        ax.set_xticks(x, [f'UGV {r:g} m' for r in radii])
        ax.set_ylabel(f'targets found of {d["targets"]}')
        ax.set_title(name)
        ax.set_ylim(0, d['targets'])
    h, lab = axes[0][0].get_legend_handles_labels()
    fig.legend(h, lab, loc='lower center', ncol=len(lab), frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(args.out, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    main()
