"""Benchmark: what recording and the live map cost a lockstep run (``run_team.sh --record
BAG --web PORT`` against the plain run).

    .venv/bin/python benchmarks/bench_record.py [--scenario example1] [--seed 1] [--pairs 3]
                                                [--no-browser]

Each pair is one plain run and one run with the recorder and the map server, a headless
Chromium (Debian's /usr/bin/chromium, through Playwright) following the page live for the
whole run (``--no-browser``: nobody looks).  The order alternates from pair to pair, so that
the load of the shared machine drifts over both alike.  Mission seed 1 runs example1's whole
3000 s window (nothing is found).  Printed per run: wall time of the run and of its search
loop, real-time factors, the CPU of the recorder and the map server, the bag's size and
message count; then the slow-down of each pair (loop and whole run) and their median.  The
requirement: at most +20 %.  The figures go into docs/ros.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_team import ROOT, reserve_domain  # noqa: E402

CHROMIUM = os.environ.get('WISAR_CHROMIUM', '/usr/bin/chromium')
ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
        '--disable-component-update', '--no-first-run', '--disable-sync']


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def browser_cpu_s(pid: int) -> float:
    """CPU seconds (user + system), read from /proc, of the live descendants of ``pid``
    that are Chromium's processes or Playwright's driver (``node``): not the team's."""
    tick = os.sysconf('SC_CLK_TCK')
    stats = {}
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                comm, f = (d / 'stat').read_text().split(' (', 1)[1].rsplit(')', 1)
            except (OSError, IndexError, ValueError):
                continue
            f = f.split()
            stats[int(d.name)] = (int(f[1]), (int(f[11]) + int(f[12])) / tick, comm)
    keep, grew = {pid}, True
    while grew:
        more = {p for p, (ppid, *_) in stats.items() if ppid in keep} - keep
        grew = bool(more)
        keep |= more
    return sum(cpu for p, (_, cpu, comm) in stats.items()
               if p in keep and (comm.startswith('chrom') or comm == 'node'))


def watch_page(url: str, stop: threading.Event, seen: dict):
    """Follow the page live until ``stop`` (in a thread); ``seen``: the page's last sim
    time and the browser's CPU seconds."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        pg = b.new_page(viewport={'width': 1400, 'height': 860})
        while not stop.is_set():
            try:
                pg.goto(url, timeout=2000)
                break
            except Exception:  # noqa: BLE001 - not up yet
                time.sleep(0.5)
        while not stop.is_set():
            time.sleep(0.5)
            try:
                seen['sim_time'] = pg.inner_text('#sim-time', timeout=1000)
            except Exception:  # noqa: BLE001 - the server went away at the end
                pass
        # the browser's processes descend from Playwright's driver, a child of this one
        seen['browser_cpu_s'] = browser_cpu_s(os.getpid())
        b.close()


def run_once(args, extras: bool, browser: bool):
    run_dir = Path(tempfile.mkdtemp(prefix='bench_record_'))
    domain, sock = reserve_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cmd = [str(ROOT / 'scripts' / 'run_team.sh'), '--scenario', args.scenario, '--seed',
           str(args.seed), '--log-dir', str(run_dir / 'logs'), '--summary',
           str(run_dir / 'summary.json'), '--quiet']
    stop, seen, th = threading.Event(), {}, None
    if extras:
        port = free_port()
        cmd += ['--record', str(run_dir / 'bag'), '--web', str(port)]
        if browser:
            th = threading.Thread(target=watch_page,
                                  args=(f'http://127.0.0.1:{port}/', stop, seen), daemon=True)
            th.start()
    try:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    finally:
        sock.close()
        stop.set()
        if th is not None:
            th.join(timeout=30)
    if out.returncode != 0:
        print(out.stdout, out.stderr, file=sys.stderr)
        raise SystemExit(f'run_team.sh exited with {out.returncode}')
    s = json.loads((run_dir / 'summary.json').read_text())
    s['_dir'] = str(run_dir)
    s['_page'] = seen.get('sim_time')
    s['_browser_cpu_s'] = seen.get('browser_cpu_s')
    if extras:
        bag = run_dir / 'bag'
        s['_bag_mb'] = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
        import yaml
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        s['_bag_msgs'] = info['message_count']
    return s


def line(label, s):
    extra = ''
    if '_bag_mb' in s:
        extra = (f'; recorder {s["cpu_s"].get("recorder", 0):.1f} CPU s, map server '
                 f'{s["cpu_s"].get("web", 0):.1f} CPU s; bag {s["_bag_msgs"]} messages, '
                 f'{s["_bag_mb"]:.1f} MB' + (f'; page at {s["_page"]}' if s['_page'] else '')
                 + (f', browser {s["_browser_cpu_s"]:.1f} CPU s'
                    if s['_browser_cpu_s'] is not None else ''))
    print(f'  {label:<14} run {s["wall_s"]:6.1f} s ({s["realtime_factor"]:5.1f}x), loop '
          f'{s["loop_wall_s"]:6.1f} s ({s["loop_realtime_factor"]:5.1f}x){extra}', flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='example1')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--pairs', type=int, default=3)
    ap.add_argument('--no-browser', action='store_true')
    args = ap.parse_args(argv)
    browser = not args.no_browser
    print(f'{platform.node()}: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} '
          f'at the start; {args.scenario}, seed {args.seed}, lockstep; with: --record and '
          f'--web' + (' and a headless Chromium following the page' if browser else ''),
          flush=True)
    loop_ratio, run_ratio = [], []
    for i in range(args.pairs):
        order = (False, True) if i % 2 == 0 else (True, False)
        res = {}
        print(f'pair {i + 1}:', flush=True)
        for extras in order:
            res[extras] = run_once(args, extras, browser)
            line('recorded+map' if extras else 'plain', res[extras])
        a, b = res[False], res[True]
        loop_ratio.append(b['loop_wall_s'] / a['loop_wall_s'] - 1)
        run_ratio.append(b['wall_s'] / a['wall_s'] - 1)
        print(f'  slow-down: loop {100 * loop_ratio[-1]:+.1f} %, whole run '
              f'{100 * run_ratio[-1]:+.1f} %', flush=True)
    print(f'median slow-down over {args.pairs} pairs: loop '
          f'{100 * statistics.median(loop_ratio):+.1f} %, whole run '
          f'{100 * statistics.median(run_ratio):+.1f} %; load average '
          f'{os.getloadavg()[0]:.1f} at the end (the machine is shared)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
