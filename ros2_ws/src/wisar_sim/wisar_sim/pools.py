"""Executors of the comparison's task graph: a local process pool and a Dask cluster.

Both run the same records (:mod:`wisar_sim.tasks`) through the same top-level functions and
have the same two calls:

* ``map(fn, tasks, on_result)``: ``fn(task)`` for every task; the results in task order.
* ``map_after(first_fn, first, then_fn, then, on_first, on_result)``: the task graph of a
  comparison.  ``first_fn(first[i])`` (a plan task) runs first; each task ``u`` of
  ``then[i]`` (the missions that use that plan) then runs as ``then_fn(u, r)``, where ``r``
  is what ``first_fn(first[i])`` returned, as soon as that result is there.  Ready tasks run
  in the order ``first[0], then[0]..., first[1], then[1]...``: a released mission runs
  before the plans of later blocks, so that a sweep finishes its combinations one after
  another.  Returns the dependent tasks' results in that order.

``on_first(task, result)`` and ``on_result(task, result)`` are called in this process as
results arrive (progress bars, per-combination files).  A task that raises stops the whole
run: the other tasks are cancelled and the exception is raised here.

:class:`LocalPool` runs the tasks in this process (``jobs == 1``) or in ``jobs`` local worker
processes; :class:`DaskPool` submits them to a Dask distributed scheduler
(``dask.distributed.Client(address)``), which spreads them over its workers and re-runs the
tasks of a worker that dies.  :func:`open_pool` picks one from the command-line options.
"""

from __future__ import annotations

import contextlib
import heapq
import multiprocessing
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable


class PoolError(Exception):
    """The executor cannot be used (a scheduler that cannot be reached); one line."""


def _blocks(first: list, then: dict) -> list:
    """Priority order of a task graph: ``('first', i, None)`` then ``('then', i, j)`` for
    each block ``i``; positions in this list are the tasks' priorities (lower first)."""
    order = []
    for i in range(len(first)):
        order.append(('first', i, None))
        order.extend(('then', i, j) for j in range(len(then.get(i, ()))))
    return order


class _Pool:
    """What both executors share: ``with`` closes (cancelling on an exception), and
    :meth:`map` / :meth:`map_after` are two views of one ``_run``."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(cancel=exc_type is not None)
        return False

    def close(self, cancel: bool = False):  # pragma: no cover - each executor has its own
        raise NotImplementedError

    def _run(self, first_fn, first, then_fn, then, on_first, on_result):  # pragma: no cover
        raise NotImplementedError

    def map(self, fn: Callable, tasks: list, on_result: Callable | None = None) -> list:
        return self._run(fn, tasks, None, {}, on_result, None)[0]

    def map_after(self, first_fn: Callable, first: list, then_fn: Callable, then: dict,
                  on_first: Callable | None = None, on_result: Callable | None = None) -> list:
        return self._run(first_fn, first, then_fn, then, on_first, on_result)[1]


def _worker_init():
    """A local worker ignores SIGINT: a Ctrl-C in the terminal reaches the whole process
    group, and the pool's owner, not each worker, decides what stops (it ends the workers
    itself, :meth:`LocalPool.close`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool(_Pool):
    """A local process pool (``jobs`` workers) that maps task records over top-level
    functions; ``jobs == 1`` runs them in this process, in order.

    One pool serves several stages, so its workers keep what they have built.
    ``start_method``: multiprocessing start method (default ``fork`` where the platform has
    it, so the workers inherit the contexts already built here; else ``spawn``: every
    function and record must then be importable and picklable, which they are).  At most
    ``jobs`` tasks are handed to the workers at a time, so the order above holds and an
    interrupted run has little queued work to drop."""

    def __init__(self, jobs: int = 1, start_method: str | None = None):
        self.jobs = max(1, int(jobs))
        if start_method is None:
            start_method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
        self.start_method = start_method
        self._ex = None

    @property
    def workers(self) -> int:
        """How many tasks run at once."""
        return self.jobs

    @property
    def inherits_memory(self) -> bool:
        """Whether the workers start as copies of this process (what is built here before
        the first task is there for them too)."""
        return self.jobs > 1 and self.start_method == 'fork'

    def describe(self) -> str:
        return f'{self.jobs} job{"s" if self.jobs != 1 else ""}'

    def close(self, cancel: bool = False):
        """Stop the workers; ``cancel``: drop queued tasks and end the worker processes
        now, without waiting for the tasks they are running (Ctrl-C, a failed task)."""
        ex, self._ex = self._ex, None
        if ex is None:
            return
        if not cancel:
            ex.shutdown(wait=True)
            return
        procs = list((getattr(ex, '_processes', None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=5.0)

    def _executor(self):
        if self._ex is None:
            self._ex = ProcessPoolExecutor(max_workers=self.jobs,
                                           mp_context=multiprocessing.get_context(self.start_method),
                                           initializer=_worker_init)
        return self._ex

    def _run(self, first_fn, first, then_fn, then, on_first, on_result):
        order = _blocks(first, then)
        first_res: dict = {}
        then_res: dict = {}
        if self.jobs == 1:
            for kind, i, j in order:
                if kind == 'first':
                    first_res[i] = r = first_fn(first[i])
                    if on_first:
                        on_first(first[i], r)
                else:
                    then_res[(i, j)] = r = then_fn(then[i][j], first_res[i])
                    if on_result:
                        on_result(then[i][j], r)
            return [first_res[i] for i in range(len(first))], [
                then_res[(i, j)] for kind, i, j in order if kind == 'then']
        prio = {k: n for n, k in enumerate(order)}
        ready = [(prio[('first', i, None)], 'first', i, None) for i in range(len(first))]
        heapq.heapify(ready)
        remaining = {i: len(then.get(i, ())) for i in range(len(first))}
        ex = self._executor()
        running: dict = {}
        try:
            while ready or running:
                while ready and len(running) < self.jobs:
                    _, kind, i, j = heapq.heappop(ready)
                    if kind == 'first':
                        f = ex.submit(first_fn, first[i])
                    else:
                        f = ex.submit(then_fn, then[i][j], first_res[i])
                    running[f] = (kind, i, j)
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in done:
                    kind, i, j = running.pop(f)
                    r = f.result()  # re-raises a worker's exception
                    if kind == 'first':
                        first_res[i] = r
                        for jj in range(remaining[i]):
                            heapq.heappush(ready, (prio[('then', i, jj)], 'then', i, jj))
                        if on_first:
                            on_first(first[i], r)
                    else:
                        then_res[(i, j)] = r
                        remaining[i] -= 1
                        if on_result:
                            on_result(then[i][j], r)
        except BaseException:
            for f in running:
                f.cancel()
            raise
        return [first_res[i] for i in range(len(first))], [
            then_res[(i, j)] for kind, i, j in order if kind == 'then']


# ----------------------------------------------------------------------------- Dask

#: One task at a time in each worker process: the tasks' caches (contexts, plans, target
#: walks) are per process and not meant for concurrent use, so the threads of a worker
#: started with several threads take turns.
_TASK_LOCK = threading.Lock()


def run_one(fn: Callable, *args):
    """``fn(*args)`` under this process's task lock (what a Dask worker runs)."""
    with _TASK_LOCK:
        return fn(*args)


class DaskPool(_Pool):
    """The task graph on a Dask distributed cluster: ``Client(address)`` submits every task
    at once, the mission tasks with their plan task's future as an argument (a dependency
    the scheduler knows), with priorities in the order of :func:`_blocks`, and hands the
    results back as they complete (``as_completed``).

    The scheduler re-runs the tasks of a worker that dies (up to
    ``distributed.scheduler.allowed-failures`` times per task; then the run stops with
    ``KilledWorker``).  Closing the pool cancels what has not run and disconnects; the
    cluster itself stays up for the next run."""

    def __init__(self, address: str):
        from distributed import Client
        self.address = address
        try:
            # Connecting waits up to distributed.comm.timeouts.connect (30 s by default).
            self.client = Client(address, set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            text = ' '.join(str(exc).split()) or type(exc).__name__
            raise PoolError(f'cannot connect to the Dask scheduler at {address}: {text}') from None
        self._nthreads = dict(self.client.nthreads())

    @property
    def workers(self) -> int:
        """Worker processes now connected (at least 1: workers may join later)."""
        return max(1, len(self._nthreads))

    inherits_memory = False

    def notes(self) -> list[str]:
        """Things a user should know about the cluster, one line each."""
        out = []
        if not self._nthreads:
            out.append(f'no Dask workers at {self.address} yet: the tasks wait for one to '
                       f'join (dask worker {self.address} --nthreads 1)')
        many = sorted(a for a, n in self._nthreads.items() if n > 1)
        if many:
            out.append(f'{len(many)} Dask worker(s) run several threads; each runs one task '
                       f'at a time (start workers with --nthreads 1 --nworkers N to use N '
                       f'cores)')
        return out

    def describe(self) -> str:
        n = len(self._nthreads)
        return f'{n} Dask worker{"s" if n != 1 else ""} at {self.address}'

    def close(self, cancel: bool = False):
        client, self.client = self.client, None
        if client is None:
            return
        try:
            client.close(timeout=10)
        except Exception:  # a scheduler that went away: nothing left to close
            pass

    def _key(self, fn, task) -> str:
        from dask.base import tokenize
        name = getattr(fn, '__name__', None) or getattr(getattr(fn, 'func', None), '__name__',
                                                         'task')
        return f'{name}-{tokenize(fn, task)}'

    def _run(self, first_fn, first, then_fn, then, on_first, on_result):
        from distributed import as_completed
        order = _blocks(first, then)
        n = len(order)
        client = self.client
        futures: dict = {}
        first_f: dict = {}
        for pos, (kind, i, j) in enumerate(order):
            if kind == 'first':
                f = client.submit(run_one, first_fn, first[i], key=self._key(first_fn, first[i]),
                                  priority=n - pos)
                first_f[i] = f
            else:
                u = then[i][j]
                f = client.submit(run_one, then_fn, u, first_f[i], key=self._key(then_fn, u),
                                  priority=n - pos)
            futures[f] = (kind, i, j)
        first_res: dict = {}
        then_res: dict = {}
        pending = set(futures)
        # A plan's data stays on the cluster until the last mission that needs it is done.
        left = {i: len(then.get(i, ())) for i in range(len(first))}
        try:
            for f in as_completed(list(futures), loop=client.loop):
                kind, i, j = futures[f]
                r = f.result()  # re-raises the task's exception
                pending.discard(f)
                if kind == 'first':
                    first_res[i] = r
                    if on_first:
                        on_first(first[i], r)
                else:
                    then_res[(i, j)] = r
                    f.release()
                    left[i] -= 1
                    if on_result:
                        on_result(then[i][j], r)
                if left[i] == 0 and i in first_f and i in first_res:
                    first_f.pop(i).release()
        except BaseException:
            if pending:
                try:
                    client.cancel(list(pending))
                except Exception:
                    pass
            raise
        return [first_res.get(i) for i in range(len(first))], [
            then_res[(i, j)] for kind, i, j in order if kind == 'then']


def open_pool(*, jobs: int = 1, scheduler: str | None = None, start_method: str | None = None,
              tasks: int | None = None):
    """The executor for ``--jobs``/``--scheduler``: a :class:`DaskPool` when ``scheduler``
    is given, else a :class:`LocalPool` (of one job when there is at most one task)."""
    if scheduler:
        return DaskPool(scheduler)
    if tasks is not None and tasks <= 1:
        jobs = 1
    return LocalPool(jobs, start_method)


@contextlib.contextmanager
def borrowed(pool=None, **open_kw):
    """``pool`` itself when given (its owner closes it), else a pool of :func:`open_pool`
    that is closed on the way out (its tasks cancelled if an exception leaves)."""
    if pool is not None:
        yield pool
        return
    with open_pool(**open_kw) as own:
        yield own


def print_notes(pool, prog: str, file=None):
    """Print a pool's notes (a cluster without workers...) to stderr, one line each."""
    for line in getattr(pool, 'notes', lambda: [])():
        print(f'{prog}: note: {line}', file=file or sys.stderr)
