"""A local pool of worker processes, each holding state it builds once (a task, an env).

The one process pool of the package: training (:class:`wnchl.parallel.ProcessBackend`)
and ``wnchl eval`` (:func:`wnchl.evaluate.evaluate_policy`) both use it. Each worker
calls ``init(*args)`` once and keeps the result; ``map(fn, items)`` then runs
``fn(state, item)`` in whichever worker is free (one item at a time, so items of
different lengths do not leave a worker idle) and returns the results in order.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from threadpoolctl import threadpool_limits

from wnchl.parentwatch import die_with_parent


def mp_context() -> mp.context.BaseContext:
    """fork where it is safe, spawn elsewhere (macOS, Windows).

    fork keeps tasks registered at run time (plugins, tests) visible in workers and
    starts fast; the parent never holds a physics world, so forking is safe.
    """
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods and sys.platform != "darwin" else "spawn")


def single_thread_blas() -> None:
    """Limit BLAS to one thread in this process: N workers x N BLAS threads on N cores
    oversubscribe them (measured: 2 workers slower than 1 on the Ant)."""
    threadpool_limits(1)


_STATE: Any = None  # the worker's state, built by its init


def _init(init: Callable[..., Any], args: tuple[Any, ...]) -> None:
    global _STATE
    # Ctrl-C goes to the whole process group; the parent alone handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A forked worker inherits the CLI's SIGTERM handler (a clean stop of the parent);
    # terminate() ends workers with SIGTERM, which must simply end them.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()
    single_thread_blas()
    _STATE = init(*args)


def _run(job: tuple[Callable[[Any, Any], Any], Any]) -> Any:
    fn, item = job
    return fn(_STATE, item)


class WorkerPool:
    """``workers`` processes, each with the state ``init(*args)`` returned, reused across calls.

    ``init``, ``fn`` and the items must be picklable (module-level functions and plain
    data); with the fork context ``args`` are inherited, not pickled.
    """

    def __init__(self, workers: int, init: Callable[..., Any], *args: Any) -> None:
        self.workers = int(workers)
        self._pool = mp_context().Pool(self.workers, initializer=_init, initargs=(init, args))

    def map(self, fn: Callable[[Any, Any], Any], items: Iterable[Any]) -> list[Any]:
        """``[fn(state, item) for item in items]``, handed out one by one as workers free up."""
        return list(self.imap(fn, items))

    def imap(self, fn: Callable[[Any, Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """:meth:`map` as each result arrives, in order (for progress bars)."""
        return self._pool.imap(_run, [(fn, item) for item in items], chunksize=1)

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
