"""Figure and table of the comparison totals: the paper's, ours for every method, the bound.

Usage: .venv/bin/python benchmarks/plus_figure.py OUT.png RESULTS.json... [--bound B.json]
       [--table OUT.md]

Each RESULTS.json is a ``compare.sh`` output (``results.json``); runs of the same scenario are
merged (e.g. the paper's three methods and ``proposed_plus`` run apart on the same targets
and seeds; a later file wins).  One panel per scenario: the totals per UGV radius, the
paper's figures as dashed bars for its methods, the space-time bound
(``benchmarks/bound.py --json``; the last record of each scenario and radius) as a black
line.  The table (markdown, printed and with ``--table`` written) gives, per scenario and
radius, every method's total, ``proposed_plus`` against the paper's proposed total and the
better of AM-1 and AM-2, and every method as a percentage of the bound.
"""

from __future__ import annotations

import argparse
import json

ORDER = ('proposed', 'am1', 'am2', 'proposed_plus')
COLOURS = {'proposed': 'tab:blue', 'am1': 'tab:orange', 'am2': 'tab:green',
           'proposed_plus': 'tab:red'}


def load(results, bound_path=None):
    """``(by, bound)``: scenario -> {'targets', 'runs': {(method, r): run}}; and
    (scenario, r) -> bound record."""
    by = {}
    for path in results:
        with open(path) as f:
            d = json.load(f)
        ent = by.setdefault(d['scenario'], {'targets': d['targets'], 'seed': d['seed'],
                                            'runs': {}})
        if ent['targets'] != d['targets'] or ent['seed'] != d['seed']:
            raise SystemExit(f'{path}: {d["scenario"]} has {d["targets"]} targets, seed '
                             f'{d["seed"]}; another file has {ent["targets"]}, {ent["seed"]}')
        for r in d['runs']:
            ent['runs'][(r['method'], float(r['ugv_radius_m']))] = r
    bound = {}
    if bound_path:
        with open(bound_path) as f:
            for r in json.load(f):
                bound[(r['scenario'], float(r['ugv_radius_m']))] = r
    return by, bound


def table(by, bound) -> str:
    from wisar_sim.paper import paper_table_by_name

    lines = ['| scenario | UGV r (m) | proposed | AM-1 | AM-2 | proposed_plus | plus / paper '
             'proposed (1.10) | plus / best of AM-1, AM-2 (1.3) | bound | proposed, AM-1, '
             'AM-2, plus: % of bound |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for name, d in by.items():
        n = d['targets']
        try:
            paper = paper_table_by_name(name)
        except KeyError:
            paper = None
        for r in sorted({r for _, r in d['runs']}):
            tot = {m: d['runs'][(m, r)]['total'] for m in ORDER if (m, r) in d['runs']}
            plus = tot.get('proposed_plus')
            cells = [str(tot.get(m, '')) for m in ORDER]
            if paper is not None and plus is not None:
                pp = paper.counts['total']['proposed'][paper.column(30.0, r)] * n / 1000.0
                cells.append(f'{plus / pp:.3f} (paper {pp:.0f})')
            else:
                cells.append('')
            base = [tot[m] for m in ('am1', 'am2') if m in tot]
            cells.append(f'{plus / max(base):.3f}' if plus is not None and base else '')
            b = bound.get((name, r))
            if b is not None:
                cells.append(f"{b['bound'] * n:.0f}")
                cells.append(' / '.join(f'{100.0 * tot[m] / (b["bound"] * n):.0f}'
                                        for m in ORDER if m in tot))
            else:
                cells += ['', '']
            lines.append(f'| {name} | {r:g} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def figure(by, bound, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from wisar_sim.paper import paper_table_by_name

    names = list(by)
    ncol = min(4, len(names))
    nrow = (len(names) + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.9 * nrow), squeeze=False)
    for ax in axes.flat[len(names):]:
        ax.axis('off')
    for ax, name in zip(axes.flat, names):
        d = by[name]
        radii = sorted({r for _, r in d['runs']})
        methods = [m for m in ORDER if any((m, r) in d['runs'] for r in radii)]
        x = np.arange(len(radii))
        w = 0.8 / len(methods)
        try:
            paper = paper_table_by_name(name)
        except KeyError:
            paper = None
        for k, m in enumerate(methods):
            vals = [d['runs'][(m, r)]['total'] if (m, r) in d['runs'] else np.nan
                    for r in radii]
            pos = x + (k - (len(methods) - 1) / 2) * w
            bars = ax.bar(pos, vals, w * 0.9, color=COLOURS[m], label=m)
            ax.bar_label(bars, fmt='%d', fontsize=6, padding=1)
            if paper is not None and m in paper.counts['total']:
                pv = [paper.counts['total'][m][paper.column(30.0, r)] * d['targets'] / 1000.0
                      for r in radii]
                ax.bar(pos, pv, w * 0.9, fill=False, edgecolor='black', linestyle='--',
                       linewidth=0.8, label='paper' if k == 0 else None)
        for i, r in enumerate(radii):
            b = bound.get((name, r))
            if b is not None:
                ax.hlines(b['bound'] * d['targets'], i - 0.45, i + 0.45, colors='black',
                          linewidth=2, label='bound (space-time LP)' if i == 0 else None)
        ax.set_xticks(x, [f'UGV {r:g} m' for r in radii])
        ax.set_ylabel(f'targets found of {d["targets"]}')
        ax.set_title(name)
        ax.set_ylim(0, d['targets'] * 1.06)  # room for a bound at every target
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc='lower center', ncol=len(handles),
               frameon=False)
    fig.tight_layout(rect=(0, 0.035, 1, 1))
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('out')
    ap.add_argument('results', nargs='+')
    ap.add_argument('--bound', default=None)
    ap.add_argument('--table', default=None)
    args = ap.parse_args(argv)
    by, bound = load(args.results, args.bound)
    figure(by, bound, args.out)
    md = table(by, bound)
    print(md)
    if args.table:
        with open(args.table, 'w') as f:
            f.write(md + '\n')


if __name__ == '__main__':
    main()
