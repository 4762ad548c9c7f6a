"""Executors: where a batch of designs is evaluated.

Every executor takes the same contract as :class:`robotprint.design.problem.Problem`:
designs (n, d) in, costs (n,) out. A batch is cut into contiguous chunks, one task per
chunk; each design's cost depends only on the design (droplets and designs are
integrated independently, sums are taken in a fixed order), so every executor and every
number of workers gives the same bits.

- ``serial``: this process, one thread.
- ``threads``: this process, the compiled kernels on all cores (:func:`run_in_threads`).
- ``processes``: a pool of local processes, one thread each; a worker that dies is
  replaced and its chunks are run again.
- ``dask``: a Dask cluster (``pip install robotprint[dask]``): the scheduler at
  ``scheduler`` or, without one, a ``LocalCluster``; a task lost with its worker is
  retried by Dask.
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np

from robotprint.errors import InputError
from robotprint.outdir import API, Words

EXECUTORS = ("serial", "threads", "processes", "dask")

#: Set when the command line is interrupted: executors then start no new workers (a
#: pool would otherwise replace the workers the interrupt terminates).
STOPPING = threading.Event()

#: Fault injection for the tests: if this environment variable names a file that does
#: not exist yet, the first worker task to see it creates the file and kills its process.
KILL_ONCE = "ROBOTPRINT_TEST_KILL_WORKER_ONCE"


def run_in_threads(task: Callable[[int, int], None], count: int, threads: int | None,
                   cancel: np.ndarray | None = None) -> None:
    """Call ``task(first, last)`` over ``range(count)`` in contiguous chunks on threads.

    The compiled kernels release the GIL, so the chunks run in parallel; how the range is
    cut changes nothing in the results. The threads are kept between calls
    (:func:`_pool`). Ctrl-C sets ``cancel[0]`` (which the kernels check at every step),
    waits for the running chunks to return and re-raises.

    Parameters
    ----------
    task : callable
        ``task(first, last)`` does items ``first .. last - 1``; it must not call
        :func:`run_in_threads` itself (its chunk would wait on the pool it occupies).
    count : int
    threads : int, optional
        Default: every core.
    cancel : (1,) int8 array, optional
    """
    threads = max(1, min(threads or os.cpu_count() or 1, count))
    size = max(1, math.ceil(count / (threads * 8)))
    edges = [(a, min(count, a + size)) for a in range(0, count, size)]
    pool = _pool(threads)
    futures = [pool.submit(task, a, b) for a, b in edges]
    try:
        for future in futures:
            while True:
                try:
                    future.result(timeout=0.25)
                    break
                except FutureTimeout:
                    continue
    except BaseException:
        if cancel is not None:
            cancel[0] = 1
        for future in futures:
            future.cancel()
        wait(futures)
        raise


#: The thread pools of :func:`run_in_threads`, by size, kept for each calling thread
#: (so that callers on several threads, such as a Dask worker's, do not queue behind each
#: other): starting a pool's threads took about 0.9 ms, a quarter of the integration of a
#: pruning stage's 94 droplets.
_LOCAL = threading.local()


def _pool(threads: int) -> ThreadPoolExecutor:
    """The calling thread's kept pool of ``threads`` threads."""
    pools = getattr(_LOCAL, "pools", None)
    if pools is None:
        pools = _LOCAL.pools = {}
    pool = pools.get(threads)
    if pool is None:
        pool = pools[threads] = ThreadPoolExecutor(max_workers=threads,
                                                   thread_name_prefix="robotprint")
    return pool


def _forget_pools() -> None:
    """In a forked child: the parent's pool threads do not exist there."""
    global _LOCAL
    _LOCAL = threading.local()


os.register_at_fork(after_in_child=_forget_pools)


_UNPICKLED: dict[str, Any] = {}


def evaluate_pickled(blob: bytes, designs: np.ndarray, bound: float | None,
                     threads: int | None = 1) -> tuple[np.ndarray, np.ndarray]:
    """:func:`evaluate_chunk` on a problem sent as cloudpickle bytes (a worker process).

    cloudpickle carries what plain pickle cannot, such as a submodel's law defined in a
    notebook; the last problem unpickled is kept, so a generation's chunks pay it once.
    """
    key = hashlib.sha256(blob).hexdigest()
    if key not in _UNPICKLED:
        _UNPICKLED.clear()
        _UNPICKLED[key] = cloudpickle.loads(blob)
    return evaluate_chunk(_UNPICKLED[key], designs, bound, threads)


def evaluate_chunk(problem: Any, designs: np.ndarray, bound: float | None,
                   threads: int | None = 1) -> tuple[np.ndarray, np.ndarray]:
    """Costs and pruned flags of a chunk of designs (runs inside a worker)."""
    flag = os.environ.get(KILL_ONCE)
    if flag and not Path(flag).exists():
        Path(flag).write_text("killed\n")
        os._exit(17)
    if threads is not None and hasattr(problem, "threads"):
        problem.threads = threads
    costs = problem.evaluate(designs, bound=bound)
    return costs, problem.last_pruned.copy()


def _chunks(n: int, parts: int) -> list[slice]:
    edges = np.linspace(0, n, min(parts, n) + 1).round().astype(int)
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


class Executor:
    """Base executor: evaluates in this process (``threads`` sets the Numba threads)."""

    name = "threads"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.tasks = 0
        self.task_time = 0.0

    def map(self, problem: Any, designs: np.ndarray,
            bound: float | None) -> tuple[np.ndarray, np.ndarray]:
        start = time.perf_counter()
        out = evaluate_chunk(problem, designs, bound, threads=self._threads())
        self.tasks += 1
        self.task_time += time.perf_counter() - start
        return out

    def _threads(self) -> int | None:
        return self.workers

    def close(self) -> None:
        """Release workers (nothing to do in this process)."""


class SerialExecutor(Executor):
    """One thread in this process."""

    name = "serial"

    def _threads(self) -> int | None:
        return 1


def _ignore_interrupts() -> None:
    """In a pool worker: leave Ctrl-C (SIGINT to the terminal's process group) to the
    main process, which ends the workers itself (no traceback from each worker), and
    end with the main process however it ends.

    A worker holds both ends of the pool's task queue, so a main process killed outright
    (SIGKILL, the out-of-memory killer) left its workers waiting on the queue for ever,
    keeping the terminal's pipes open; a thread here waits on the main process instead.
    """
    import multiprocessing
    import multiprocessing.connection
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    if parent is not None:
        def end_with_parent() -> None:
            multiprocessing.connection.wait([parent.sentinel])
            os._exit(1)

        threading.Thread(target=end_with_parent, daemon=True,
                         name="robotprint-parent-watch").start()


class ProcessExecutor(Executor):
    """A pool of local processes with one thread each; dead workers are replaced."""

    name = "processes"
    retries = 3

    def __init__(self, workers: int | None = None) -> None:
        super().__init__(workers)
        self._pool = None

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=self.workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_ignore_interrupts)

    def map(self, problem: Any, designs: np.ndarray,
            bound: float | None) -> tuple[np.ndarray, np.ndarray]:
        from concurrent.futures.process import BrokenProcessPool

        pieces = _chunks(designs.shape[0], self.workers)
        results: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for attempt in range(self.retries + 1):
            if STOPPING.is_set():
                raise RuntimeError("interrupted: no new workers are started")
            if self._pool is None:
                self._pool = self._new_pool()
            blob = cloudpickle.dumps(problem)
            futures = {i: self._pool.submit(evaluate_pickled, blob, designs[s], bound, 1)
                       for i, s in enumerate(pieces) if i not in results}
            try:
                for i, future in futures.items():
                    results[i] = future.result()
                    self.tasks += 1
                break
            except BrokenProcessPool:
                for i, future in futures.items():  # keep what finished before the crash
                    if i not in results and future.done() and future.exception() is None:
                        results[i] = future.result()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
                if attempt == self.retries:
                    raise
        costs = np.concatenate([results[i][0] for i in range(len(pieces))])
        pruned = np.concatenate([results[i][1] for i in range(len(pieces))])
        return costs, pruned

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class DaskExecutor(Executor):
    """Tasks on a Dask cluster: ``scheduler`` address, or a LocalCluster of ``workers``."""

    name = "dask"
    connect_timeout = 30.0  # s to reach a scheduler named by its address

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 words: Words = API) -> None:
        super().__init__(workers)
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise InputError(f"{words.set_to('executor', 'dask')}: install the extra, pip "
                             "install 'robotprint[dask]'") from None
        if scheduler:
            self._cluster = None
            try:
                self.client = Client(scheduler, timeout=self.connect_timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"{words.scheduler}: cannot reach the scheduler at "
                                 f"'{scheduler}' ({exc})") from None
        else:
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                         processes=True, dashboard_address=None)
            self.client = Client(self._cluster)

    def map(self, problem: Any, designs: np.ndarray,
            bound: float | None) -> tuple[np.ndarray, np.ndarray]:
        # The problem travels inside each task (not scattered), so the scheduler can rerun
        # a task whose worker died; a task cancelled anyway is submitted again.
        workers = max(1, len(self.client.scheduler_info().get("workers", {})) or self.workers)
        pieces = _chunks(designs.shape[0], workers)
        results: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for attempt in range(4):
            futures = {i: self.client.submit(evaluate_chunk, problem, designs[s], bound, 1,
                                             pure=False, retries=3)
                       for i, s in enumerate(pieces) if i not in results}
            for i, future in futures.items():
                try:
                    results[i] = future.result()
                    self.tasks += 1
                except Exception:  # a lost task (cancelled, killed worker): try again
                    if attempt == 3:
                        raise
            if len(results) == len(pieces):
                break
        return (np.concatenate([results[i][0] for i in range(len(pieces))]),
                np.concatenate([results[i][1] for i in range(len(pieces))]))

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(name: str = "threads", workers: int | None = None,
                  scheduler: str | None = None, words: Words = API) -> Executor:
    """An executor by name: serial | threads | processes | dask; ``words`` name the
    arguments in its messages (Python's, or the command line's flags)."""
    if name == "serial":
        return SerialExecutor(1)
    if name == "threads":
        return Executor(workers)
    if name == "processes":
        return ProcessExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler, words)
    raise InputError(f"{words.executor}: '{name}' is not one of {' | '.join(EXECUTORS)}")


class Distributed:
    """A problem whose ``evaluate`` runs on an executor; everything else is the problem's."""

    def __init__(self, problem: Any, executor: Executor) -> None:
        self.problem = problem
        self.executor = executor

    def evaluate(self, designs: np.ndarray, bound: float | None = None) -> np.ndarray:
        """Costs (n,) of designs (n, d), computed on the executor."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        before = self.problem.evaluations
        costs, pruned = self.executor.map(self.problem, designs, bound)
        self.problem.evaluations = before + designs.shape[0]
        self.problem.last_pruned = pruned
        return costs

    @property
    def evaluations(self) -> int:
        return self.problem.evaluations

    @evaluations.setter
    def evaluations(self, value: int) -> None:
        self.problem.evaluations = value

    def __getattr__(self, name: str) -> Any:
        return getattr(self.problem, name)
