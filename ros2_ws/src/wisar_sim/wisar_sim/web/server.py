"""``wisar_watch`` (``scripts/watch.sh``): the search on a map in the browser, live or recorded.

::

    wisar_watch [--port PORT] [--host HOST] [--scenario NAME|FILE]   # join the running team
    wisar_watch --bag BAG [--port PORT] [--host HOST]                # open a recording

Live, it is one more node of the team (:mod:`wisar_sim.web.bridge`) and the map follows the
search as it goes; ``run_team.sh --web PORT`` starts it with the team.  Beside the recorder
(``run_team.sh --record BAG --web PORT``) it is fed by the recorder instead
(``--feed FD``, a pipe the supervisor made: :mod:`wisar_sim.web.feed`) and has no node.  With ``--bag`` it
reads a recording (``run_team.sh --record``) through the same
:class:`~wisar_sim.web.state.MapState` and the page gets a timeline to scrub.

The page is served at ``http://HOST:PORT/`` (HOST 127.0.0.1 unless told otherwise): the
static files of ``static/`` (no build step, nothing from outside: the page draws on a canvas
and asks only this server), the terrain image, and one WebSocket (``/ws``) on which the
server pushes the records (the page sends nothing that is acted on).  ``/api/records``
gives the same records as JSON for scripts.  Nothing here commands the team.

aiohttp serves both HTTP and the WebSocket on asyncio: one well-kept library for the two,
with static files and graceful shutdown built in.
"""

from __future__ import annotations

import asyncio
import json
import sys
import threading
from pathlib import Path

from aiohttp import WSMsgType, web

from wisar_sim.team import UsageError, _Parser  # argparse with one-line errors

PROG = 'wisar_watch'
STATIC = Path(__file__).resolve().parent / 'static'
#: Wall seconds between two pushes of new records to a page.
PUSH_PERIOD_S = 0.2
#: Records per WebSocket message when a page catches up.
BATCH = 5000
CSP = ("default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
       "connect-src 'self'; frame-ancestors 'none'")


def parse_args(argv):
    p = _Parser(prog=PROG, description='Watch a search on a map in the browser: join the '
                                        'running team, or open a recording (--bag).')
    p.add_argument('--port', type=int, default=8080, help='port (default 8080)')
    p.add_argument('--host', default='127.0.0.1',
                   help='address to bind (default 127.0.0.1: this machine only)')
    src = p.add_mutually_exclusive_group()
    src.add_argument('--scenario', default=None, metavar='NAME|FILE',
                     help="the running team's scenario, to subscribe to its vehicles at once "
                          '(default: find them in the ROS graph)')
    src.add_argument('--bag', type=Path, default=None, metavar='BAG',
                     help='open this recording (run_team.sh --record) instead of joining')
    p.add_argument('--terrain', type=Path, default=None, metavar='FILE',
                   help="the team's terrain file (a run's context/terrain.npz), drawn at once "
                        "instead of waiting for the world's latched grids")
    p.add_argument('--feed', type=int, default=None, metavar='FD',
                   help="read the team's messages from the recorder's feed on this inherited "
                        'pipe (run_team.sh --record --web) instead of joining as a node')
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    a = p.parse_args(own)  # ROS arguments (--ros-args ...) go to rclpy
    if not 1 <= a.port <= 65535:
        raise UsageError(f'--port: must be between 1 and 65535, got {a.port}')
    if a.terrain is not None and a.bag is not None:
        raise UsageError('--terrain: only for a live map (a recording has its own)')
    if a.feed is not None:
        if a.bag is not None:
            raise UsageError('--feed: only for a live map (a recording is read from its bag)')
        import os
        try:
            os.fstat(a.feed)
        except (OSError, OverflowError):
            raise UsageError(f'--feed: {a.feed} is not an open file descriptor') from None
    return a


class MapServer:
    """The HTTP and WebSocket server of one :class:`MapState` (``mode`` ``live`` or
    ``bag``); runs on the asyncio loop it is started on."""

    def __init__(self, state, *, mode: str, host: str = '127.0.0.1', port: int = 8080):
        self.state, self.mode, self.host, self.port = state, mode, host, port
        self._clients: dict = {}  # WebSocket -> records already sent
        self._closing: str | None = None
        self._runner = None
        app = web.Application(middlewares=[self._headers])
        app.router.add_get('/', self._index)
        app.router.add_get('/favicon.ico', self._icon)
        app.router.add_get('/terrain.png', self._terrain)
        app.router.add_get('/api/meta', self._meta)
        app.router.add_get('/api/records', self._records)
        app.router.add_get('/ws', self._ws)
        app.router.add_static('/static/', STATIC, show_index=False)
        self.app = app

    @web.middleware
    async def _headers(self, request, handler):
        resp = await handler(request)
        resp.headers['Content-Security-Policy'] = CSP
        resp.headers['X-Content-Type-Options'] = 'nosniff'
        resp.headers['Cache-Control'] = 'no-store'
        return resp

    @property
    def url(self) -> str:
        return f'http://{self.host}:{self.port}/'

    async def start(self) -> None:
        self._runner = web.AppRunner(self.app, handle_signals=False, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise UsageError(f'--port: cannot serve on {self.host}:{self.port} '
                             f'({exc.strerror or exc})') from None

    def serve_in_thread(self):
        """Serve on an asyncio loop of its own, in a daemon thread: ``(loop, thread)`` once
        the server listens (:class:`UsageError` if it cannot)."""
        loop = asyncio.new_event_loop()
        started = threading.Event()
        failure: list = []

        def serve():
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self.start())
            except UsageError as exc:
                failure.append(exc)
                started.set()
                return
            started.set()
            loop.run_forever()

        thread = threading.Thread(target=serve, name='map-server', daemon=True)
        thread.start()
        started.wait()
        if failure:
            raise failure[0]
        return loop, thread

    def stop_thread(self, loop, thread, reason: str, timeout_s: float = 2.0) -> None:
        """:meth:`close` the server of :meth:`serve_in_thread` (pages told ``reason``) and
        stop its loop and thread."""
        fut = asyncio.run_coroutine_threadsafe(self.close(reason), loop)
        try:
            fut.result(timeout=timeout_s)
        except Exception:  # noqa: BLE001 - leaving anyway
            pass
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=1.0)

    async def close(self, reason: str = 'stopped') -> None:
        """Push what is left to every page, tell it why the map stops, close."""
        self._closing = reason
        for ws in list(self._clients):
            try:
                await self._push(ws)
                await ws.send_str(json.dumps({'type': 'bye', 'reason': reason}))
                await ws.close()
            except (ConnectionError, RuntimeError):
                pass
        if self._runner is not None:
            await self._runner.cleanup()

    def _meta_doc(self) -> dict:
        return dict(self.state.meta(), mode=self.mode)

    async def _index(self, request):
        return web.FileResponse(STATIC / 'index.html')

    async def _icon(self, request):
        return web.FileResponse(STATIC / 'icon.svg', headers={'Content-Type': 'image/svg+xml'})

    async def _terrain(self, request):
        png = self.state.terrain_png()
        if png is None:
            raise web.HTTPNotFound(text='no terrain yet')
        return web.Response(body=png, content_type='image/png')

    async def _meta(self, request):
        return web.json_response(self._meta_doc())

    async def _records(self, request):
        try:
            since = int(request.query.get('since', '0'))
        except ValueError:
            raise web.HTTPBadRequest(text='since: must be a whole number') from None
        return web.json_response({'meta': self._meta_doc(), 'records': self.state.since(since)})

    async def _push(self, ws) -> None:
        cursor = self._clients.get(ws, 0)
        new = self.state.since(cursor)
        for i in range(0, len(new), BATCH):
            await ws.send_str(json.dumps({'type': 'records', 'records': new[i:i + BATCH]},
                                         separators=(',', ':')))
        self._clients[ws] = cursor + len(new)

    async def _ws(self, request):
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        self._clients[ws] = 0
        try:
            await ws.send_str(json.dumps({'type': 'hello', 'meta': self._meta_doc()}))
            known = list(self.state.vehicles)
            while not ws.closed and self._closing is None:
                await self._push(ws)
                if self.state.vehicles != known:
                    known = list(self.state.vehicles)
                    await ws.send_str(json.dumps({'type': 'hello', 'meta': self._meta_doc()}))
                try:
                    msg = await ws.receive(timeout=PUSH_PERIOD_S)
                except asyncio.TimeoutError:
                    continue
                if msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED,
                                WSMsgType.ERROR):
                    break
                # anything a page sends is ignored: the map commands nothing
        except (ConnectionError, RuntimeError):
            pass
        finally:
            self._clients.pop(ws, None)
        return ws


# ----------------------------------------------------------------------------- running
def _serve_bag(args) -> int:
    from wisar_sim.bag import Bag, BagError
    from wisar_sim.web.state import state_from_bag
    try:
        bag = Bag.open(args.bag)
    except BagError as exc:
        print(f'{PROG}: --bag: {exc}', file=sys.stderr)
        return 2
    print(f'{PROG}: reading {bag.directory} ...', flush=True)
    state = state_from_bag(bag)
    server = MapServer(state, mode='bag', host=args.host, port=args.port)

    async def run():
        await server.start()
        print(f'{PROG}: {len(state)} records; map at {server.url} (Ctrl-C to stop)',
              flush=True)
        try:
            await asyncio.Event().wait()
        finally:
            await server.close('the player was stopped')

    try:
        asyncio.run(run())
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    return 0


def _serve_live(args, argv) -> int:
    from wisar_msgs_py.node_common import yield_to_team
    from wisar_sim.web.state import MapState

    vehicles, title, n_true = (), 'live', None
    if args.scenario is not None:
        from wisar_msgs_py.scenario import ScenarioError, load_scenario
        try:
            sc = load_scenario(args.scenario)
        except ScenarioError as exc:
            print(f'{PROG}: {str(exc).splitlines()[0]}', file=sys.stderr)
            return 2
        vehicles = [v.name for v in sc.team.vehicles]
        title, n_true = sc.name, int(sc.target.true_count)
    # the poses from the reports: one subscription less per vehicle, so one delivery less
    # per vehicle and step for the team (docs/recording.md)
    state = MapState(vehicles, title=title, n_true=n_true, poses_from_reports=True)
    terrain = None
    if args.terrain is not None:
        from wisar_msgs_py.terrain import Terrain, TerrainError
        try:
            terrain = Terrain.load(args.terrain)
        except (OSError, ValueError, TerrainError) as exc:
            print(f'{PROG}: --terrain: {args.terrain}: {exc}', file=sys.stderr)
            return 2
    yield_to_team()  # a watcher: the team's steps first (its threads, the server's too)
    server = MapServer(state, mode='live', host=args.host, port=args.port)
    try:
        loop, thread = server.serve_in_thread()
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    follow = _follow_feed if args.feed is not None else _follow_team
    try:
        follow(args, argv, state, terrain, server)
    finally:
        if state.dropped:
            print(f'{PROG}: dropped {state.dropped} malformed messages ('
                  + '; '.join(f'{t}: {why}' for t, why in state.drop_reasons.items())
                  + ')', flush=True)
        server.stop_thread(loop, thread, 'the team has stopped')
    return 0


def _follow_team(args, argv, state, terrain, server) -> None:
    """The map as one more node of the team (:class:`~wisar_sim.web.bridge.BridgeNode`),
    until SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from wisar_msgs_py.node_common import install_interrupt_handler, spin_robustly
    from wisar_sim.web.bridge import BridgeNode

    install_interrupt_handler()
    rclpy.init(args=argv)
    node = None
    try:
        node = BridgeNode(state, vehicles=list(state.vehicles))
        if terrain is not None:
            # drawn once the node exists (1-3 s of CPU): a run that waits for the map to be
            # connected (run_team.sh --web) does not wait for its picture too
            state.draw_terrain_in_background(terrain)
        print(f'{PROG}: map at {server.url} (Ctrl-C to stop)', flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_robustly(executor, None, PROG)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.poll()  # what came in since the last poll
            node.destroy_node()
        rclpy.try_shutdown()


def _follow_feed(args, argv, state, terrain, server) -> None:
    """The map fed by the recorder over the pipe ``args.feed`` (:mod:`wisar_sim.web.feed`;
    ``run_team.sh --record --web``), until SIGINT or SIGTERM; no ROS node of its own."""
    import os
    import signal

    from wisar_sim.web.feed import FeedError, FeedReader, decode_cdr

    def on_term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    if terrain is not None:
        state.draw_terrain_in_background(terrain)
    print(f'{PROG}: map at {server.url}, fed by the recorder (Ctrl-C to stop)', flush=True)
    stream = os.fdopen(args.feed, 'rb', buffering=1 << 20)

    def ingest(records) -> None:
        for topic, type_name, cdr in records:
            if topic is None:  # the end of one of the recorder's polls
                state.sample_poses()
                continue
            try:
                msg = decode_cdr(cdr, type_name)
            except Exception as exc:  # noqa: BLE001 - a message rclpy cannot decode
                state.drop(topic, exc)
                continue
            state.ingest(topic, msg)
    reader = FeedReader(stream)
    try:
        try:
            ingest(reader.records())
            print(f'{PROG}: the recorder\'s feed has ended', flush=True)
        except FeedError as exc:
            print(f'{PROG}: {exc}; the map stops following the run', file=sys.stderr,
                  flush=True)
        while True:  # the page keeps what it has until the map is stopped
            signal.pause()
    except KeyboardInterrupt:
        # what the recorder wrote before it stopped, if it has: read up to the end
        os.set_blocking(args.feed, False)
        try:
            ingest(reader.records())
        except (FeedError, BlockingIOError, TypeError, KeyboardInterrupt):
            pass
    finally:
        stream.close()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(argv)
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    if args.bag is not None:
        return _serve_bag(args)
    return _serve_live(args, [sys.argv[0]] + argv)


if __name__ == '__main__':
    sys.exit(main())
