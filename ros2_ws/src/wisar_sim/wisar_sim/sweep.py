"""``wisar_sweep``: the comparison over the product of scenario settings.

::

    wisar_sweep --scenario NAME|FILE --set KEY=V1,V2,... [--set KEY=...] [--methods LIST]
                [--targets N] [--seed S] [--jobs J | --scheduler ADDRESS] --out DIR

``KEY`` is a dotted key of the scenario file (``team.uavs.count``, ``team.ugvs.speed_mps``,
``time.end_s``, ``target.speed_mean_mps``, ``team.uavs.vehicles[0].speed_mps`` ...) and the
values are YAML (``5``, ``0.7``, ``flat``, ``[10, 50]``; commas inside brackets belong to the
value).  Every combination of the values (the product over the ``--set`` options, the last
one varying fastest) is one comparison (:mod:`wisar_sim.compare`): the value is set in the
scenario's YAML document, which is then validated by the normal scenario parser, limits
included.  All the combinations are validated before any work starts; a bad key, a bad
value or a combination over a limit is refused with one line naming the key (exit 2), and
so is a key that changes nothing (two values that give the same scenario).

The comparisons' task graphs run together on one executor (``--jobs`` local processes or
the Dask cluster of ``--scheduler``), combination after combination.  Each finished
combination is written at once to ``DIR/combinations/<key>.json`` (atomically), where
``<key>`` is a hash of the combination's validated scenario, the methods, the number of
targets, the seed and the mission code; run again with the same arguments, the sweep reuses
those files and runs only what is missing, so an interrupted sweep (Ctrl-C) goes on where it
stopped.

Outputs in ``DIR``: ``sweep.csv`` and ``sweep.json`` (one row per combination, method and UGV
radius: the swept keys, ``uav_then_ugv``, ``ugv_only``, ``total`` and their rates over the
targets, ``mean_intercept_s``, ``root_seed`` (the targets' root seed) and ``wall_s``, the
seconds the workers spent on that row's plan and missions) and ``sweep.png`` (targets found against each swept key).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import yaml

from wisar_sim import compare
from wisar_sim.compare import UsageError, _int_in, _methods, _Parser
from wisar_sim.tasks import MISSION_PACKAGES, NOT_MISSIONS, ScenarioRef, code_digest

PROG = 'wisar_sweep'
#: Combinations one sweep may have, and missions (combinations x methods x radii x targets).
MAX_COMBINATIONS = 10_000
MAX_MISSIONS = 100_000_000
#: Keys a sweep may not set: the methods are chosen with --methods.
NOT_SWEPT = {'method': 'the methods of a sweep are chosen with --methods'}
RESULT_VERSION = 'sweep-1'

ROW_FIELDS = ('method', 'uav_radius_m', 'ugv_radius_m', 'targets', 'root_seed', 'uav_then_ugv',
              'ugv_only', 'total', 'uav_then_ugv_rate', 'ugv_only_rate', 'total_rate',
              'mean_intercept_s', 'wall_s')


# ----------------------------------------------------------------------------- options


def parse_setting(text: str) -> tuple[str, tuple]:
    """``'team.uavs.count=1,2,3'`` -> ``('team.uavs.count', (1, 2, 3))``: the values are
    read as a YAML flow sequence, so ``a=[1,2],[3,4]`` gives two list values."""
    from wisar_msgs_py.scenario import ScenarioError, split_key
    key, eq, rest = text.partition('=')
    key = key.strip()
    if not eq or not key:
        raise argparse.ArgumentTypeError(f'must be KEY=V1,V2,..., got {text!r}')
    try:
        split_key(key)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if key in NOT_SWEPT:
        raise argparse.ArgumentTypeError(f'{key}: {NOT_SWEPT[key]}')
    if not rest.strip():
        raise argparse.ArgumentTypeError(f'{key}: needs at least one value')
    try:
        values = yaml.safe_load(f'[{rest}]')
    except yaml.YAMLError as exc:
        problem = ' '.join(str(getattr(exc, 'problem', None) or exc).split())
        raise argparse.ArgumentTypeError(f'{key}: cannot read the values {rest!r}: '
                                         f'{problem}') from None
    if not isinstance(values, list) or any(v is None for v in values):
        raise argparse.ArgumentTypeError(f'{key}: an empty value in {rest!r}')
    values = [_number(v) for v in values]
    seen = []
    for v in values:
        if v in seen:
            raise argparse.ArgumentTypeError(f'{key}: the value {_text(v)} is given twice')
        seen.append(v)
    return key, tuple(values)


#: What a command line means by a number that YAML 1.1 reads as a string (``1e9``).
_FLOAT = re.compile(r'[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+\Z')


def _number(v):
    return float(v) if isinstance(v, str) and _FLOAT.match(v.strip()) else v


def _text(v) -> str:
    return v if isinstance(v, str) else json.dumps(v, default=str, separators=(',', ':'))


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description='Run the comparison over the product of scenario '
                                       'settings.')
    p.add_argument('--scenario', required=True, metavar='NAME|FILE',
                   help='shipped scenario name (table1, table3, ...) or a scenario YAML file')
    p.add_argument('--set', dest='settings', type=parse_setting, action='append',
                   required=True, metavar='KEY=V1,V2,...',
                   help='a dotted scenario key and its values (repeat for more keys)')
    p.add_argument('--targets', type=_int_in(1, compare.MAX_TARGETS), default=1000,
                   metavar='N', help='sampled targets per comparison (default 1000)')
    p.add_argument('--seed', type=_int_in(0, 2**63 - 1), default=None, metavar='S',
                   help="root seed (default: each combination's scenario seed)")
    compare.add_executor_options(p)
    p.add_argument('--methods', type=_methods, default=None, metavar='LIST',
                   help='comma-separated methods (default: proposed,am1,am2)')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


# ----------------------------------------------------------------------------- combinations


@dataclasses.dataclass
class Combination:
    """One point of the sweep: its settings, validated scenario and result key."""

    index: int
    settings: tuple  # ((key, value), ...)
    ref: ScenarioRef
    loaded: tuple  # what compare._load returned
    seed: int
    key: str

    @property
    def label(self) -> str:
        return ' '.join(f'{k}={_text(v)}' for k, v in self.settings)


def _identity(sc) -> str:
    """The scenario itself, not where it was written (source) or how it is described."""
    return repr(dataclasses.replace(sc, source='', description=''))


def result_key(sc, methods, targets: int, seed: int) -> str:
    """Hash of what a combination's results depend on: the validated scenario, the methods,
    the targets, the seed, and the code that runs the missions."""
    doc = '\n'.join([RESULT_VERSION, code_digest(MISSION_PACKAGES, NOT_MISSIONS),
                     _identity(sc), ','.join(methods), str(int(targets)), str(int(seed))])
    return hashlib.sha256(doc.encode()).hexdigest()[:24]


def combinations(scenario: str, settings, *, methods, targets: int,
                 seed: int | None) -> list[Combination]:
    """Every combination, validated (:class:`UsageError` on the first bad one, on too many
    combinations or missions, or on a key that changes nothing)."""
    keys = [k for k, _ in settings]
    dup = next((k for k in keys if keys.count(k) > 1), None)
    if dup is not None:
        raise UsageError(f'--set: {dup}: set twice')
    n = math.prod(len(v) for _, v in settings)
    if n > MAX_COMBINATIONS:
        raise UsageError(f'--set: {n:,} combinations, more than the limit of '
                         f'{MAX_COMBINATIONS:,}')
    _, source = compare._load(scenario)
    out: list[Combination] = []
    seen: dict = {}
    missions = 0
    for index, values in enumerate(itertools.product(*(v for _, v in settings))):
        pairs = tuple(zip(keys, values))
        ref = ScenarioRef.of(source if isinstance(source, str) else source.base, pairs)
        loaded = compare._load(ref)
        sc = loaded[0]
        ident = _identity(sc)
        if ident in seen:
            other = out[seen[ident]]
            k, a, b = next((k, a, b) for (k, a), (_, b) in zip(other.settings, pairs) if a != b)
            raise UsageError(f'--set: {k}: the values {_text(a)} and {_text(b)} give the same '
                             f'scenario ({sc.source}): the key changes nothing here')
        seen[ident] = index
        s = sc.seed if seed is None else int(seed)
        missions += len(methods) * len(sc.sweep_ugv_radius_m or (None,)) * targets
        if missions > MAX_MISSIONS:
            raise UsageError(f'--targets: the sweep has more than {MAX_MISSIONS:,} missions '
                             f'(combinations x methods x UGV radii x targets)')
        out.append(Combination(index, pairs, ref, loaded, s,
                               result_key(sc, methods, targets, s)))
    return out


# ----------------------------------------------------------------------------- results


def _write_atomic(path: Path, text: str):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def combination_rows(cmp, doc: dict, plan_s: dict, task_results: list[dict]) -> list[dict]:
    """The rows of a finished comparison ``cmp`` (its ``results.json`` document ``doc``)
    with the rates over the targets and ``wall_s``: the seconds the workers spent on the
    row's plan task (``plan_s[(method, radius)]``) and mission tasks."""
    secs: dict = {}
    for res in task_results:
        t = res['task']
        k = (t['method'], t['ugv_radius_m'])
        secs[k] = secs.get(k, 0.0) + float(res.get('seconds', 0.0))
    groups = [(m, None if r is None else float(r)) for r in cmp.radii for m in cmp.methods]
    n = doc['targets']
    rows = []
    for r, k in zip(doc['runs'], groups):
        rows.append({**r, 'targets': n, 'root_seed': doc['seed'],
                     'uav_then_ugv_rate': round(r['uav_then_ugv'] / n, 6),
                     'ugv_only_rate': round(r['ugv_only'] / n, 6),
                     'total_rate': round(r['total'] / n, 6),
                     'wall_s': round(secs.get(k, 0.0) + plan_s.get(k, 0.0), 3)})
    return rows


def _read_done(path: Path, key: str):
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get('key') != key or not isinstance(doc.get('rows'), list):
        return None
    return doc


def run_sweep(scenario: str, settings, *, out_dir, methods=None, targets: int = 1000,
              seed: int | None = None, pool=None, jobs: int = 1, scheduler: str | None = None,
              progress: bool = True, run_fn=None, plan_fn=compare.DEFAULT,
              chunk: int | None = None, log=None, combos=None) -> dict:
    """Run (or finish) a sweep into ``out_dir``; the ``sweep.json`` document.

    ``settings``: ``[(key, (values...)), ...]``.  Combinations already in
    ``out_dir/combinations`` are reused (``doc['reused']`` counts them).  ``pool``: an open
    executor, else one of ``jobs`` local processes or of the cluster at ``scheduler``.
    ``run_fn``/``plan_fn``: as in :func:`wisar_sim.compare.run_graph` (tests); ``combos``:
    what :func:`combinations` returned for these arguments, when it has been called."""
    from wisar_sim.pools import borrowed
    from wisar_sim.tasks import run_task
    run_fn = run_task if run_fn is None else run_fn
    methods = tuple(methods or ('proposed', 'am1', 'am2'))
    settings = [(k, tuple(v)) for k, v in settings]
    if combos is None:
        combos = combinations(scenario, settings, methods=methods, targets=targets, seed=seed)
    out_dir = Path(out_dir)
    cdir = out_dir / 'combinations'
    done: dict = {}
    for c in combos:
        doc = _read_done(cdir / f'{c.key}.json', c.key)
        if doc is not None:
            done[c.index] = doc
    todo = [c for c in combos if c.index not in done]
    reused = len(done)
    say = log or (lambda line: print(line, file=sys.stderr))
    if reused:
        say(f'{PROG}: reusing {reused} of {len(combos)} combinations from {cdir}')

    t0 = time.perf_counter()
    if todo:
        with borrowed(pool, jobs=jobs, scheduler=scheduler) as pool:
            _run_pending(pool, todo, done, cdir, methods=methods, targets=targets,
                         run_fn=run_fn, plan_fn=plan_fn, chunk=chunk, progress=progress,
                         total=len(combos))
    wall = time.perf_counter() - t0

    rows = []
    for c in combos:
        for r in done[c.index]['rows']:
            rows.append({'combination': c.index, **dict(c.settings), **r,
                         'combination_key': c.key})
    sweep = {
        'scenario': combos[0].loaded[0].name,
        'settings': {k: list(v) for k, v in settings},
        'methods': list(methods),
        'targets': targets,
        'seed': seed,
        'combinations': len(combos),
        'reused': reused,
        'ran': len(todo),
        'wall_s': round(wall, 3),
        'rows': rows,
    }
    write_outputs(sweep, out_dir)
    return sweep


def _run_pending(pool, todo, done, cdir, *, methods, targets, run_fn, plan_fn, chunk,
                 progress, total):
    comparisons = [compare.prepare_comparison(c.ref, targets=targets, seed=c.seed,
                                              methods=methods, workers=pool.workers,
                                              chunk=chunk, loaded=c.loaded) for c in todo]
    owner = {}
    for ci, cmp in enumerate(comparisons):
        for t in cmp.tasks:
            owner[t] = ci
        for p in cmp.plans:
            owner[p] = ci
    left = [len(cmp.tasks) for cmp in comparisons]
    results: list[list] = [[] for _ in comparisons]
    plan_s: list[dict] = [{} for _ in comparisons]
    bar = compare._bar(progress, sum(c.missions for c in comparisons), 'sweep', 'mission')
    write = bar.write if bar is not None else (lambda line: print(line, file=sys.stderr))
    finished = [len(done)]

    def on_plan(p, rec):
        plan_s[owner[p]][(p.method, p.ugv_radius_m)] = float(rec.get('seconds', 0.0))

    def on_result(t, rec):
        ci = owner[t]
        results[ci].append(rec)
        left[ci] -= 1
        if bar is not None:
            bar.update(t.size)
        if left[ci] == 0:
            c, cmp = todo[ci], comparisons[ci]
            doc = cmp.document(results[ci], 0.0)
            rows = combination_rows(cmp, doc, plan_s[ci], results[ci])
            record = {'key': c.key, 'version': RESULT_VERSION, 'scenario': doc['scenario'],
                      'settings': dict(c.settings), 'methods': list(methods),
                      'targets': targets, 'seed': c.seed, 'rows': rows,
                      'wall_s': round(sum(r['wall_s'] for r in rows), 3)}
            _write_atomic(cdir / f'{c.key}.json', json.dumps(record, indent=1) + '\n')
            done[c.index] = record
            finished[0] += 1
            write(f'[{finished[0]}/{total}] {c.label}: {_found(rows)} (of {targets})')
            results[ci] = []

    try:
        compare.run_graph(pool, comparisons, run_fn=run_fn, plan_fn=plan_fn,
                          on_plan=on_plan, on_result=on_result)
    finally:
        if bar is not None:
            bar.close()


def _found(rows) -> str:
    """``found am1 2, am2 4 (r_UGV 5 m); am1 3, am2 3 (r_UGV 30 m)``."""
    by_r: dict = {}
    for r in rows:
        by_r.setdefault(r['ugv_radius_m'], []).append(f"{r['method']} {r['total']}")
    return 'found ' + '; '.join(
        ', '.join(v) + ('' if len(by_r) == 1 else f' (r_UGV {k:g} m)') for k, v in by_r.items())


def write_outputs(sweep: dict, out_dir: Path) -> dict[str, Path]:
    """``sweep.json``, ``sweep.csv`` and ``sweep.png`` in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {'json': out_dir / 'sweep.json', 'csv': out_dir / 'sweep.csv',
             'png': out_dir / 'sweep.png'}
    _write_atomic(paths['json'], json.dumps(sweep, indent=1) + '\n')
    keys = list(sweep['settings'])
    fields = ('combination',) + tuple(keys) + ROW_FIELDS + ('combination_key',)
    with paths['csv'].open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction='ignore')
        w.writeheader()
        for row in sweep['rows']:
            d = {k: ('' if v is None else (_text(v) if k in keys else v))
                 for k, v in row.items()}
            w.writerow(d)
    from wisar_sim import viz
    title = (f"{sweep['scenario']}: {sweep['combinations']} combinations, "
             f"{sweep['targets']} targets each")
    viz.sweep_chart(sweep['rows'], sweep['settings'], paths['png'],
                    targets=sweep['targets'], title=title)
    return paths


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    pool = None
    out = None
    try:
        args = build_parser().parse_args(argv)
        out = compare._check_out(args.out)
        methods = args.methods or ('proposed', 'am1', 'am2')
        # Validate every combination before connecting to a cluster or starting workers.
        combos = combinations(args.scenario, args.settings, methods=methods,
                              targets=args.targets, seed=args.seed)
        pool = compare.open_pool_from_args(args, PROG)
        with pool:
            sweep = run_sweep(args.scenario, args.settings, out_dir=out, methods=methods,
                              targets=args.targets, seed=args.seed, pool=pool,
                              progress=not args.no_progress, combos=combos)
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        n = len(list((out / 'combinations').glob('*.json'))) if out is not None and (
            out / 'combinations').is_dir() else 0
        print(f'{PROG}: interrupted; {n} finished combination file(s) in '
              f'{out / "combinations" if out is not None else "--out"}: run the same command '
              f'again to go on', file=sys.stderr)
        return 130
    except Exception as exc:
        line = compare.failure_line(exc)
        if line is None:
            raise
        print(f'{PROG}: {line}', file=sys.stderr)
        return 1
    print(f"{sweep['combinations']} combinations ({sweep['reused']} reused, {sweep['ran']} "
          f"run), {len(sweep['rows'])} rows in {sweep['wall_s']:.1f} s on {pool.describe()}; "
          f"wrote {out / 'sweep.csv'}, {out / 'sweep.json'}, {out / 'sweep.png'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
