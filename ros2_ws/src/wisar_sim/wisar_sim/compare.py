"""``wisar_compare``: run the search methods over many sampled targets and tabulate them.

::

    wisar_compare --scenario NAME|FILE [--targets N] [--seed S] [--jobs J | --scheduler ADDRESS]
                  [--methods proposed,am1,am2] --out DIR

Every method is run over ``N`` sampled targets (one target per mission) for every UGV radius
of the scenario's ``sweep.ugv_radius_m`` (or its own radius when it has no sweep).  Target
``i`` is the same lost person for every method and radius, and it is drawn from the ``i``-th
child of one ``SeedSequence(S)``, so the results do not depend on ``J``.

Outputs in ``DIR``: ``results.json`` (``scenario``, ``targets``, ``seed``, ``wall_s`` and one
``runs`` row per method and radius with ``uav_then_ugv``, ``ugv_only``, ``total`` and
``mean_intercept_s``), ``results.csv`` (the same rows, with the paper's figures beside ours when
the scenario is one of the paper's), ``missions.csv`` (every mission's outcome) and
``results.png`` (a bar chart).  For the paper's scenarios (``table1``, ``table3``) the table
printed at the end puts our figures beside the paper's.

The work is a task graph of plain records (:mod:`wisar_sim.tasks`): one plan task per method
and radius, whose plan the mission tasks (:class:`wisar_sim.tasks.MissionTask`, run by the
pure :func:`wisar_sim.tasks.run_task`) of that method and radius take.  ``--jobs`` runs the
graph on a local process pool; ``--scheduler ADDRESS`` runs the same graph on a Dask
distributed cluster (:mod:`wisar_sim.pools`, docs/scale.md).  The results are the same,
digit for digit, either way.

Bad input (an option, a scenario file) is refused with one line naming the key and the
problem, exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from wisar_msgs_py.scenario import Scenario
from wisar_sim import paper as paper_mod
from wisar_sim.pools import LocalPool, PoolError, borrowed, open_pool, print_notes
from wisar_sim.tasks import (HOW_UAV_THEN_UGV, HOW_UGV_ONLY, MissionTask, ScenarioRef,
                             default_chunk, mission_context, plan_tasks, prepare_task, run_task,
                             split_tasks)

PROG = 'wisar_compare'
MAX_TARGETS = 1_000_000
MAX_JOBS = 256


class UsageError(Exception):
    """A bad option or scenario; the message is one line naming the key and the problem."""


def available_methods() -> tuple[str, ...]:
    """Method names the tool accepts: the planners' registry and the variants of
    :data:`wisar_sim.tasks.VARIANTS`."""
    from wisar_sim.tasks import method_names
    return method_names()


# ----------------------------------------------------------------------------- options


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``wisar_compare: --key: problem``."""

    def error(self, message):  # noqa: D401 - argparse API
        message = message.replace('argument ', '', 1) if message.startswith('argument ') else message
        raise UsageError(message.splitlines()[0] if message else 'bad arguments')


def _int_in(lo: int, hi: int):
    def conv(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f'must be a whole number, got {text!r}') from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f'must be between {lo} and {hi}, got {v}')
        return v
    return conv


def _methods(text: str) -> tuple[str, ...]:
    names = tuple(m.strip() for m in text.split(','))
    known = available_methods()
    if not names or any(not m for m in names):
        raise argparse.ArgumentTypeError(f'must be a comma-separated list of methods '
                                         f'({",".join(known)}), got {text!r}')
    for m in names:
        if m not in known:
            raise argparse.ArgumentTypeError(f'unknown method {m!r} (known: {", ".join(known)})')
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f'lists a method twice: {text!r}')
    return names


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description='Compare the search methods over sampled targets.')
    p.add_argument('--scenario', required=True, metavar='NAME|FILE',
                   help='shipped scenario name (table1, table3, ...) or a scenario YAML file')
    p.add_argument('--targets', type=_int_in(1, MAX_TARGETS), default=1000, metavar='N',
                   help='number of sampled targets, one per mission (default 1000)')
    p.add_argument('--seed', type=_int_in(0, 2**63 - 1), default=None, metavar='S',
                   help='root seed (default: the scenario\'s seed)')
    add_executor_options(p)
    p.add_argument('--methods', type=_methods, default=None, metavar='LIST',
                   help='comma-separated methods (default: proposed,am1,am2)')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def _address(text: str) -> str:
    text = text.strip()
    if not text or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f'must be a scheduler address like '
                                         f'tcp://host:8786, got {text!r}')
    return text


def add_executor_options(p: argparse.ArgumentParser):
    """``--jobs J`` (local worker processes) or ``--scheduler ADDRESS`` (a Dask cluster)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument('--jobs', type=_int_in(1, MAX_JOBS), default=1, metavar='J',
                   help='local worker processes (default 1: run in this process)')
    g.add_argument('--scheduler', type=_address, default=None, metavar='ADDRESS',
                   help='run the tasks on the Dask cluster of this scheduler '
                        '(tcp://host:8786; see docs/scale.md)')


def open_pool_from_args(args, prog: str = PROG):
    """The executor of ``--jobs``/``--scheduler`` (notes about the cluster go to stderr);
    :class:`UsageError` when the scheduler cannot be reached."""
    try:
        pool = open_pool(jobs=args.jobs, scheduler=args.scheduler)
    except PoolError as exc:
        raise UsageError(f'--scheduler: {exc}') from None
    print_notes(pool, prog)
    return pool


def failure_line(exc: BaseException) -> str | None:
    """One line for a run that the cluster gave up on (a task that killed its workers), or
    whose team the terrain refuses (a UGV starting inside an obstacle)."""
    from wisar_msgs_py.terrain import TerrainError

    if isinstance(exc, TerrainError):
        return str(exc).splitlines()[0]
    if type(exc).__name__ == 'KilledWorker':
        n = getattr(exc, 'allowed_failures', None)
        tries = f'{n + 1} workers' if isinstance(n, int) else 'the workers'
        return (f'the Dask cluster gave up on task {getattr(exc, "task", "?")}: {tries} died '
                f'running it (distributed.scheduler.allowed-failures = {n}); see the workers\' '
                f'logs')
    if type(exc).__name__ in ('FutureCancelledError', 'CancelledError') and getattr(
            exc, 'key', None) is not None:
        return (f'the Dask cluster cancelled task {exc.key} (the scheduler went away, or '
                f'another client cancelled it): {" ".join(str(exc).split())}')
    return None


def _check_out(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f'--out: {path} exists and is not a directory')
    return out


def _load(scenario_arg):
    """Load and validate the scenario (a name, a path, or a :class:`ScenarioRef` of one with
    dotted keys set); ``(scenario, task-ready source)``: the name, the absolute path, or the
    :class:`ScenarioRef` of the absolute path."""
    from wisar_msgs_py.scenario import ScenarioError, load_scenario, scenario_names
    ref = scenario_arg if isinstance(scenario_arg, ScenarioRef) else None
    base = ref.base if ref is not None else str(scenario_arg)
    try:
        sc = load_scenario(base, ref.values() if ref is not None else ())
    except ScenarioError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    except OSError as exc:
        raise UsageError(f'--scenario: cannot read {base}: {exc.strerror}') from None
    from wisar_msgs_py.geo import check_layers
    from wisar_msgs_py.terrain import TerrainError
    try:
        check_layers(sc)
    except TerrainError as exc:
        raise UsageError(f'{sc.source}: {exc}') from None
    p = Path(base)
    if base in scenario_names() and not p.exists():
        source = base
    else:
        source = str(p.resolve())
    if ref is not None:
        source = ScenarioRef(source, ref.settings)
    if not sc.team.ugvs and sc.sweep_ugv_radius_m:
        raise UsageError(f'{sc.source}: sweep.ugv_radius_m: the team has no UGVs')
    return sc, source


# ----------------------------------------------------------------------------- running


def execute(tasks: list[MissionTask], *, jobs: int = 1,
            run_fn: Callable[[MissionTask], dict] = run_task,
            on_result: Callable[[MissionTask, dict], None] | None = None,
            start_method: str | None = None, scheduler: str | None = None) -> list[dict]:
    """Run ``tasks`` with ``run_fn`` (a top-level function) on a :class:`LocalPool` or, with
    ``scheduler``, a Dask cluster; the results in task order."""
    with open_pool(jobs=jobs, scheduler=scheduler, start_method=start_method,
                   tasks=len(tasks)) as pool:
        return pool.map(run_fn, tasks, on_result)


def aggregate(task_results: Iterable[dict], methods, radii) -> list[dict]:
    """Merge per-task results into one row per (radius, method), in sweep then method order.

    Targets are merged in index order, so the figures do not depend on how the targets were
    split into tasks or on the order the tasks finished in.
    """
    groups: dict[tuple, dict] = {}
    for res in task_results:
        t = res['task']
        key = (t['ugv_radius_m'], t['method'])
        g = groups.setdefault(key, {'uav_radius_m': res['uav_radius_m'],
                                    'ugv_radius_m': res['ugv_radius_m'], 'missions': {}})
        for i, how, ic, ft in zip(res['index'], res['how'], res['intercept_s'],
                                  res['found_time_s']):
            if i in g['missions']:
                raise ValueError(f'target {i} of {key} was run twice')
            g['missions'][i] = (how, ic, ft)
    rows = []
    for r in radii:
        for m in methods:
            g = groups.get((None if r is None else float(r), m))
            if g is None:
                raise ValueError(f'no results for method {m} at UGV radius {r}')
            order = sorted(g['missions'])
            hows = [g['missions'][i][0] for i in order]
            inter = [g['missions'][i][1] for i in order
                     if g['missions'][i][0] == HOW_UAV_THEN_UGV and g['missions'][i][1] is not None]
            a = sum(h == HOW_UAV_THEN_UGV for h in hows)
            b = sum(h == HOW_UGV_ONLY for h in hows)
            rows.append({
                'method': m,
                'uav_radius_m': g['uav_radius_m'],
                'ugv_radius_m': g['ugv_radius_m'],
                'uav_then_ugv': a,
                'ugv_only': b,
                'total': a + b,
                'mean_intercept_s': round(math.fsum(inter) / len(inter), 3) if inter else None,
            })
    return rows


def mission_rows(task_results: Iterable[dict]) -> list[dict]:
    """Every mission's outcome, sorted by radius, method and target index."""
    out = []
    for res in task_results:
        t = res['task']
        for i, how, ic, ft in zip(res['index'], res['how'], res['intercept_s'],
                                  res['found_time_s']):
            out.append({'method': t['method'], 'ugv_radius_m': res['ugv_radius_m'], 'target': i,
                        'how': how or '', 'found_time_s': '' if ft is None else round(ft, 3),
                        'intercept_s': '' if ic is None else round(ic, 3)})
    out.sort(key=lambda d: (d['ugv_radius_m'] or 0.0, d['method'], d['target']))
    return out


def _bar(enabled: bool, total: int, desc: str, unit: str):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)


#: ``plan_fn`` default: the plan tasks of the task graph when the missions are the real ones.
DEFAULT = object()


@dataclass
class Comparison:
    """One comparison, validated and split into its task graph (nothing run yet).

    ``plans[i]`` builds the team plan that the mission tasks ``then[i]`` use; ``tasks`` are
    all the mission tasks, in the order of the results (chunk-major)."""

    scenario: Scenario
    source: str | ScenarioRef
    targets: int
    seed: int
    methods: tuple
    radii: tuple
    tasks: list
    plans: list
    then: dict = field(default_factory=dict)

    @property
    def missions(self) -> int:
        return sum(t.size for t in self.tasks)

    def document(self, task_results: list[dict], wall_s: float) -> dict:
        """The ``results.json`` document of the finished comparison.  ``source``: where the
        scenario came from (a shipped name or an absolute path, and ``settings``, the dotted
        keys set on it), so that the same scenario can be loaded again from the record."""
        src = self.source
        return {
            'scenario': self.scenario.name,
            'source': src.base if isinstance(src, ScenarioRef) else str(src),
            'settings': [list(kv) for kv in src.values()] if isinstance(src, ScenarioRef)
            else [],
            'targets': self.targets,
            'seed': self.seed,
            'wall_s': round(wall_s, 3),
            'runs': aggregate(task_results, self.methods, self.radii),
        }


def prepare_comparison(scenario, *, targets: int = 1000, seed: int | None = None,
                       methods=None, workers: int = 1, chunk: int | None = None,
                       loaded=None) -> Comparison:
    """Validate ``scenario`` (a name, a path or a :class:`ScenarioRef`) and split the
    comparison into tasks for ``workers`` parallel workers.  ``loaded``: what
    ``_load(scenario)`` returned, when it has been called already.  Raises
    :class:`UsageError`."""
    sc, source = loaded if loaded is not None else _load(scenario)
    seed = sc.seed if seed is None else int(seed)
    methods = tuple(methods or ('proposed', 'am1', 'am2'))
    radii = tuple(sc.sweep_ugv_radius_m) or (None,)
    chunk = chunk or default_chunk(targets, len(methods) * len(radii), workers)
    tasks = split_tasks(source, methods, radii, targets, seed, chunk)
    plans = plan_tasks(source, methods, radii)
    key = {(p.method, p.ugv_radius_m): i for i, p in enumerate(plans)}
    then: dict = {}
    for t in tasks:
        then.setdefault(key[(t.method, t.ugv_radius_m)], []).append(t)
    return Comparison(sc, source, targets, seed, methods, radii, tasks, plans, then)


def run_graph(pool, comparisons: list[Comparison], *, run_fn=run_task, plan_fn=DEFAULT,
              on_plan: Callable | None = None, on_result: Callable | None = None) -> list[list]:
    """Run the task graphs of ``comparisons`` together on ``pool``; each comparison's task
    results in its task order.

    With ``plan_fn`` (default :func:`wisar_sim.tasks.prepare_task` when ``run_fn`` is
    :func:`~wisar_sim.tasks.run_task`, else none) each team plan is built once, by one
    worker, and handed to the missions that use it (``run_fn(task, plan record)``), which
    start as soon as their plan is there; without, ``run_fn(task)`` runs every task."""
    if plan_fn is DEFAULT:
        plan_fn = prepare_task if run_fn is run_task else None
    if plan_fn is None:
        tasks = [t for c in comparisons for t in c.tasks]
        done = pool.map(run_fn, tasks, on_result)
    else:
        first, then, tasks = [], {}, []
        for c in comparisons:
            for i, p in enumerate(c.plans):
                then[len(first)] = list(c.then.get(i, ()))
                first.append(p)
        tasks = [u for i in range(len(first)) for u in then[i]]
        done = pool.map_after(plan_fn, first, run_fn, then, on_first=on_plan,
                              on_result=on_result)
    by_task = {id(u): r for u, r in zip(tasks, done)}
    return [[by_task[id(t)] for t in c.tasks] for c in comparisons]


def run_comparison(scenario, *, targets: int = 1000, seed: int | None = None,
                   jobs: int = 1, methods=None, run_fn=run_task, progress: bool = True,
                   chunk: int | None = None, start_method: str | None = None,
                   scheduler: str | None = None, plan_fn=DEFAULT,
                   pool=None) -> tuple[dict, list]:
    """Run a comparison; ``(results, task_results)`` where ``results`` is the
    ``results.json`` document.  ``scheduler``: the address of a Dask scheduler to run the
    tasks on instead of ``jobs`` local processes; ``pool``: an open executor
    (:mod:`wisar_sim.pools`) to use instead of either.  Raises :class:`UsageError` on a bad
    scenario, :class:`~wisar_sim.pools.PoolError` on a scheduler that cannot be reached."""
    loaded = _load(scenario)  # refuse a bad scenario before connecting to anything
    with borrowed(pool, jobs=jobs, scheduler=scheduler, start_method=start_method) as pool:
        cmp = prepare_comparison(scenario, targets=targets, seed=seed, methods=methods,
                                 workers=pool.workers, chunk=chunk, loaded=loaded)
        t0 = time.perf_counter()
        if run_fn is run_task and pool.inherits_memory:
            # Build the contexts (terrain, curves) once here; forked workers inherit them.
            for r in cmp.radii:
                mission_context(cmp.source, None if r is None else float(r))
        bar = _bar(progress, cmp.missions, cmp.scenario.name, 'mission')
        tick = (lambda t, r: bar.update(t.size)) if bar is not None else None
        try:
            task_results = run_graph(pool, [cmp], run_fn=run_fn, plan_fn=plan_fn,
                                     on_result=tick)[0]
        finally:
            if bar is not None:
                bar.close()
    return cmp.document(task_results, time.perf_counter() - t0), task_results


# ----------------------------------------------------------------------------- output


CSV_FIELDS = ('scenario', 'targets', 'seed', 'method', 'uav_radius_m', 'ugv_radius_m',
              'uav_then_ugv', 'ugv_only', 'total', 'mean_intercept_s')
PAPER_FIELDS = ('paper_uav_then_ugv', 'paper_ugv_only', 'paper_total',
                'paper_mean_intercept_s')


def write_outputs(results: dict, out_dir: Path, *, table=None, task_results=None,
                  chart: bool = True) -> dict[str, Path]:
    """Write results.json, results.csv, missions.csv (with ``task_results``) and the chart."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {'json': out_dir / 'results.json', 'csv': out_dir / 'results.csv'}
    paths['json'].write_text(json.dumps(results, indent=2) + '\n')
    fields = CSV_FIELDS + (PAPER_FIELDS if table is not None else ())
    with paths['csv'].open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for row in results['runs']:
            d = {'scenario': results['scenario'], 'targets': results['targets'],
                 'seed': results['seed'], **row}
            if d['mean_intercept_s'] is None:
                d['mean_intercept_s'] = ''
            if table is not None:
                cell = _paper_cell(table, row['method'], row['uav_radius_m'], row['ugv_radius_m'])
                for k in PAPER_FIELDS:
                    d[k] = '' if cell is None else cell[k[len('paper_'):]]
            w.writerow(d)
    if task_results is not None:
        paths['missions'] = out_dir / 'missions.csv'
        with paths['missions'].open('w', newline='') as f:
            w = csv.DictWriter(f, fieldnames=('method', 'ugv_radius_m', 'target', 'how',
                                              'found_time_s', 'intercept_s'))
            w.writeheader()
            w.writerows(mission_rows(task_results))
    if chart:
        from wisar_sim import viz
        paths['png'] = viz.comparison_chart(results, out_dir / 'results.png', table=table)
    return paths


def _paper_cell(table, method, uav_radius_m, ugv_radius_m):
    """The paper's figures for ``method`` (a variant: for the method it varies)."""
    if table is None:
        return None
    from wisar_sim.tasks import method_base
    return table.cell(method_base(method), uav_radius_m, ugv_radius_m)


def _col_label(row) -> str:
    ua = row['uav_radius_m']
    ug = row['ugv_radius_m']
    f = lambda v: '-' if v is None else f'{v:g}'  # noqa: E731
    return f'{f(ua)}-{f(ug)} m'


def format_table(results: dict, table=None) -> str:
    """Our figures as a text table; beside the paper's (``ours / paper``) when ``table``."""
    runs = results['runs']
    methods = list(dict.fromkeys(r['method'] for r in runs))
    cols = list(dict.fromkeys((r['uav_radius_m'], r['ugv_radius_m']) for r in runs))
    cell = {(r['method'], r['uav_radius_m'], r['ugv_radius_m']): r for r in runs}
    n = results['targets']
    scale = 1000.0 / n if table is not None and n != 1000 else None
    lines = []
    head = f"{results['scenario']}: {n} targets, seed {results['seed']}, {results['wall_s']:.1f} s"
    if table is not None:
        head += f"  (ours / paper {table.title}, paper out of 1000"
        head += f'; ours scaled to 1000 from {n})' if scale else ')'
    lines.append(head)
    w0, wc = 20, 17
    w1 = max([9] + [len(paper_mod.METHOD_LABELS.get(m, m)) + 2 for m in methods])
    lines.append(' ' * (w0 + w1) + ''.join(
        f'{_col_label({"uav_radius_m": a, "ugv_radius_m": b}):>{wc}}' for a, b in cols))

    def fmt(v, metric):
        if v is None:
            return '-'
        if metric == 'mean_intercept_s':
            return f'{v:.0f}'
        return f'{v * scale:.0f}' if scale else f'{v:d}'

    for metric in paper_mod.COUNT_METRICS + ('mean_intercept_s',):
        for k, m in enumerate(methods):
            label = paper_mod.METRIC_LABELS[metric] if k == 0 else ''
            parts = []
            for a, b in cols:
                ours = fmt(cell[(m, a, b)][metric], metric)
                pc = _paper_cell(table, m, a, b)
                if pc is not None:
                    parts.append(f'{ours + " / " + f"{pc[metric]:.0f}":>{wc}}')
                else:
                    parts.append(f'{ours:>{wc}}')
            lines.append(f'{label:<{w0}}{paper_mod.METHOD_LABELS.get(m, m):<{w1}}' + ''.join(parts))
    if 'proposed' in methods:
        for metric in ('uav_then_ugv', 'total'):
            for other in ('am1', 'am2'):
                if other not in methods:
                    continue
                parts = []
                ours_r = []
                paper_r = []
                for i, (a, b) in enumerate(cols):
                    p, o = cell[('proposed', a, b)][metric], cell[(other, a, b)][metric]
                    r = p / o if o else math.inf
                    ours_r.append(r)
                    s = f'{r:.2f}'
                    if table is not None:
                        j = table.column(a, b)
                        if j is not None:
                            pr = table.ratio(metric, other, j)
                            paper_r.append(pr)
                            s += f' / {pr:.2f}'
                    parts.append(f'{s:>{wc}}')
                label = f'{paper_mod.METRIC_LABELS[metric]} ratio'
                lines.append(f'{label:<{w0}}{"/" + paper_mod.METHOD_LABELS[other]:<{w1}}'
                             + ''.join(parts) + _margin_note(ours_r, paper_r))
    return '\n'.join(lines)


def _margin_note(ours, paper) -> str:
    if not ours or any(math.isinf(r) for r in ours):
        return ''
    s = f'   mean {100 * (sum(ours) / len(ours) - 1):+.0f}%'
    if paper and len(paper) == len(ours):
        s += f' / {100 * (sum(paper) / len(paper) - 1):+.0f}%'
    return s


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    pool = None
    try:
        args = build_parser().parse_args(argv)
        out = _check_out(args.out)
        sc, _ = _load(args.scenario)
        pool = open_pool_from_args(args)
        with pool:
            results, task_results = run_comparison(args.scenario, targets=args.targets,
                                                   seed=args.seed, methods=args.methods,
                                                   progress=not args.no_progress, pool=pool)
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130
    except Exception as exc:
        line = failure_line(exc)
        if line is None:
            raise
        print(f'{PROG}: {line}', file=sys.stderr)
        return 1
    table = paper_mod.paper_table(sc)
    paths = write_outputs(results, out, table=table, task_results=task_results)
    print(format_table(results, table))
    missions = results['targets'] * len(results['runs'])
    rate = missions / results['wall_s'] if results['wall_s'] > 0 else math.inf
    print(f'{missions} missions in {results["wall_s"]:.1f} s ({rate:.0f} missions/s, '
          f'{pool.describe()}); wrote ' + ', '.join(str(p) for p in paths.values()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
