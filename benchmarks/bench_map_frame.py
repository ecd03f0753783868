"""Benchmark: what one redraw of the map page costs headless Chromium.

    .venv/bin/python benchmarks/bench_map_frame.py --bag BAG [--t 9500] [--frames 100]
                                                   [--rounds 2]

Serves the recording BAG (``run_team.sh --record``) with ``watch.sh --bag``, opens the page at
simulated time ``--t`` in headless Chromium (Debian's /usr/bin/chromium, through Playwright,
a 1400 x 860 window), and counts the CPU of every Chromium process (``/proc``, user and
system) over ``--frames`` turns of 200 ms, first with nothing to draw (idle), then with the
time stepped by 1 s each turn, so that the page redraws five times a second, as it does
following a live run.  Prints the CPU per redraw (redrawing minus idle, per frame) of each
round and their median.  The figures go into docs/recording.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_record import ARGS, CHROMIUM, free_port  # noqa: E402
from bench_team import ROOT  # noqa: E402

from wisar_sim.web.server import PUSH_PERIOD_S as TURN_S  # noqa: E402 - a redraw per push


def chromium_cpu_s() -> float:
    """User plus system CPU seconds of every live Chromium process."""
    tick = os.sysconf('SC_CLK_TCK')
    total = 0.0
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if b'chromium' not in (proc / 'cmdline').read_bytes().split(b'\0')[0]:
                continue
            fields = (proc / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


_TURNS = """async ([n, turn_ms, redraw]) => {
  for (let i = 0; i < n; i++) {
    if (redraw) { S.T += 1; invalidate(); }
    await new Promise((r) => setTimeout(r, turn_ms));
  }
}"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--bag', required=True, type=Path)
    ap.add_argument('--t', type=float, default=9500.0, help='simulated time shown (s)')
    ap.add_argument('--frames', type=int, default=100)
    ap.add_argument('--rounds', type=int, default=2)
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright
    port = free_port()
    server = subprocess.Popen([str(ROOT / 'scripts' / 'watch.sh'), '--bag', str(args.bag),
                               '--port', str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    per_frame = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            # the page's CSP forbids eval, which Playwright's evaluate of a string needs
            page = browser.new_page(viewport={'width': 1400, 'height': 860}, bypass_csp=True)
            for _ in range(120):
                try:
                    page.goto(f'http://127.0.0.1:{port}/?t={args.t:g}', timeout=2000)
                    break
                except Exception:  # noqa: BLE001 - not up yet
                    time.sleep(0.5)
            page.wait_for_selector('#sim-time:not(:empty)', timeout=120_000)
            time.sleep(3.0)  # the terrain image and the first frames
            for r in range(args.rounds):
                cpu = []
                for redraw in (False, True):
                    c0 = chromium_cpu_s()
                    page.evaluate(_TURNS, [args.frames, int(TURN_S * 1000), redraw])
                    cpu.append(chromium_cpu_s() - c0)
                ms = 1000.0 * (cpu[1] - cpu[0]) / args.frames
                per_frame.append(ms)
                print(f'round {r + 1}: idle {cpu[0]:.2f} CPU s, redrawing {cpu[1]:.2f} CPU s '
                      f'over {args.frames} turns: {ms:.1f} ms of CPU per redraw', flush=True)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    ms = statistics.median(per_frame)
    print(f'median: {ms:.1f} ms of CPU per redraw ({1 / TURN_S:.0f} redraws a second: '
          f'{ms / (TURN_S * 1000) * 100:.1f} % of a core)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
