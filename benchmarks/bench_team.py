"""Benchmark of the ROS 2 team in lockstep (``scripts/run_team.sh``): real-time factor and
where the time goes.

    .venv/bin/python benchmarks/bench_team.py [--scenario example1] [--seed 1] [--runs 1]
                                              [--realtime-factor X] [--profile]
                                              [--vehicles-per-process K]

The default mission seed, 1, gives an example1 search that runs its full 3000 s (nothing is
found), the case the speed requirement is about.  Each run starts the whole team (world, coordinator, one process per vehicle) on a private
ROS_DOMAIN_ID (held by binding TCP port 32768+id, as the test harness does), waits for the
search to end and prints:

* the wall time of the run and of its search loop (first to last ``/clock``), and the
  simulated time over each (the real-time factor; the requirement is >= 20x for example1);
* per node: its CPU time (from the supervisor's ``wait4``), split by the node's own log into
  start-up (imports, context, team plan) and the step loop, with the loop's share spent in
  the core (``world.observe``, ``Coordinator.step``, ``behaviour.step``) and in encoding and
  publishing;
* with ``--profile``: each node runs under cProfile (much slower; only the distribution
  means something) and the top functions by own time are printed for the world, the
  coordinator and one UGV.

The figures go into docs/ros.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import re
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def reserve_domain():
    ids = list(range(1, 101))
    random.shuffle(ids)
    for i in ids:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            s.bind(('127.0.0.1', 32768 + i))
        except OSError:
            s.close()
            continue
        return i, s
    raise RuntimeError('no free ROS_DOMAIN_ID')


_LOOP = re.compile(r'CPU ([0-9.]+) s in the loop \((?:world\.observe|decisions|behaviour) '
                   r'([0-9.]+) s, encoding and publishing ([0-9.]+) s.*?\), ([0-9.]+) s before')


def node_split(log: Path):
    """(loop CPU, core s, publish s, start-up CPU) from a node's last stats line."""
    found = None
    for line in log.read_text(errors='replace').splitlines():
        m = _LOOP.search(line)
        if m:
            found = tuple(float(x) for x in m.groups())
    return found


def run_once(args, run_dir: Path, profile_dir: Path | None):
    domain, sock = reserve_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    if profile_dir is not None:
        env['WISAR_PROFILE_DIR'] = str(profile_dir)
    cmd = [str(ROOT / 'scripts' / 'run_team.sh'), '--scenario', args.scenario,
           '--log-dir', str(run_dir), '--summary', str(run_dir / 'summary.json'), '--quiet']
    if args.seed is not None:
        cmd += ['--seed', str(args.seed)]
    if args.realtime_factor:
        cmd += ['--realtime-factor', str(args.realtime_factor)]
    if args.vehicles_per_process:
        cmd += ['--vehicles-per-process', str(args.vehicles_per_process)]
    try:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    finally:
        sock.close()
    if out.returncode != 0:
        print(out.stdout, out.stderr, file=sys.stderr)
        raise SystemExit(f'run_team.sh exited with {out.returncode}')
    return json.loads((run_dir / 'summary.json').read_text())


def report(s, run_dir: Path):
    if s['found']:
        outcome = (f'found at {s["found_time_s"]:.0f} s by {s["found_by"]["uav"]} and '
                   f'{s["found_by"]["ugv"]}')
    else:
        outcome = 'not found'
    print(f'  outcome: {outcome}')
    print(f'  {s["sim_s"]:.0f} s simulated: run {s["wall_s"]:.1f} s of wall time '
          f'({s["realtime_factor"]:.1f}x real time), search loop {s["loop_wall_s"]:.1f} s '
          f'({s["loop_realtime_factor"]:.1f}x); start-up and shut-down '
          f'{s["wall_s"] - s["loop_wall_s"]:.1f} s')
    stops = s.get('stop_s') or {}
    rss = {k: v for k, v in (s.get('max_rss_mb') or {}).items() if v}
    print(f'  {s.get("processes")} processes; start-up (supervisor start to first /clock) '
          f'{s.get("startup_s")} s, of which team plan {s.get("plan_s")} s; stop: slowest '
          f'process {max(stops.values(), default=0):.2f} s, signals '
          f'{sorted(set((s.get("stopped_with") or {}).values()) or ["none needed"])}')
    if rss:
        print(f'  peak memory: {sum(rss.values()) / 1024:.2f} GiB summed over the processes, '
              f'largest {max(rss, key=rss.get)} {max(rss.values()):.0f} MB')
    rows = []
    for name, cpu in s['cpu_s'].items():
        split = node_split(run_dir / f'{name}.log')
        rows.append((name, cpu, split))
    print(f"  {'node':<12} {'CPU s':>7} {'start-up':>9} {'loop':>7} {'core':>7} {'pub*':>7}")
    veh = [r for r in rows if r[0].startswith(('uav', 'ugv'))]
    for name, cpu, split in rows:
        if name.startswith(('uav', 'ugv')) and name not in ('uav_1', 'ugv_1'):
            continue
        if split:
            loop, core, pub, start = split
            print(f'  {name:<12} {cpu:7.2f} {start:9.2f} {loop:7.2f} {core:7.2f} {pub:7.2f}')
        else:
            print(f'  {name:<12} {cpu:7.2f}')
    loops = [r[2] for r in veh if r[2]]
    total = sum(r[1] for r in rows if r[1])
    if loops:
        n = len(loops)
        print(f'  {"vehicles":<12} {sum(r[1] for r in veh) / len(veh):7.2f} '
              f'{sum(x[3] for x in loops) / n:9.2f} {sum(x[0] for x in loops) / n:7.2f} '
              f'{sum(x[1] for x in loops) / n:7.2f} {sum(x[2] for x in loops) / n:7.2f}'
              f'   (mean of {n})')
    print(f'  all nodes: {total:.1f} CPU s over {s["wall_s"]:.1f} s of wall time '
          f'({total / s["wall_s"]:.2f} cores busy on average)')
    print('  (CPU s: whole process; start-up: before the first step; loop: CPU in the steps; '
          'core: the core\'s own call; pub*: wall time inside encode+publish, which '
          'includes waiting for the CPU while the woken readers run)')


def print_profiles(profile_dir: Path):
    import pstats
    for name in ('world', 'coordinator', 'ugv_1', 'vehicles_1'):
        p = profile_dir / f'{name}.prof'
        if p.is_file():
            print(f'--- {name}: top functions by own time')
            pstats.Stats(str(p)).sort_stats('tottime').print_stats(12)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='example1')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--runs', type=int, default=1)
    ap.add_argument('--realtime-factor', type=float, default=None)
    ap.add_argument('--profile', action='store_true')
    ap.add_argument('--vehicles-per-process', type=int, default=None, metavar='K',
                    help="run_team.sh's option (default: its own choice for the team size)")
    args = ap.parse_args(argv)
    print(f'{platform.node()}: {os.cpu_count()} CPUs, Python {platform.python_version()}, '
          f'load average {os.getloadavg()[0]:.1f} at the start')
    for i in range(args.runs):
        run_dir = Path(tempfile.mkdtemp(prefix='bench_team_'))
        prof = run_dir / 'prof' if args.profile else None
        if prof:
            prof.mkdir()
        s = run_once(args, run_dir, prof)
        print(f'run {i + 1}: {args.scenario}, seed {s["seed"]}, {s["mode"]}, '
              f'{s["vehicles"]} vehicles (logs in {run_dir})')
        report(s, run_dir)
        if prof:
            print_profiles(prof)
    print(f'load average {os.getloadavg()[0]:.1f} at the end (the machine is shared)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
