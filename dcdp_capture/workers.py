"""Process pools whose workers die with the command that started them.

A ``ProcessPoolExecutor`` worker outlives a parent killed with ``kill -9`` or ``kill -TERM``: it goes
on writing into the session, then blocks forever on a pipe nobody reads. Each worker here watches
its parent (a daemon thread polling ``os.getppid()``, which changes when the parent dies, on every
POSIX system) and exits at once when it is gone. When the parent itself leaves the ``with`` block
by an exception (Ctrl-C, a failed pair), the workers are terminated instead of waited for.

``start="spawn"`` starts each worker as a fresh interpreter instead of a fork: what a pool of torch
workers needs once the parent has run torch on several threads (a forked child of a process whose
OpenMP threads exist blocks forever in its first parallel call; seen when build-gt ran one worker
with two threads, then forked two). Spawned workers cost an interpreter start and the imports.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Iterator

POLL_S = 0.5


def _watch_parent(parent_pid: int) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(1)  # orphaned: nothing this worker writes can be collected any more
        time.sleep(POLL_S)


def _start(parent_pid: int, initializer: Callable[..., Any] | None, initargs: tuple) -> None:
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="dcdp-parent-watch").start()
    if initializer is not None:
        initializer(*initargs)


@contextlib.contextmanager
def worker_pool(workers: int, initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                start: str | None = None) -> Iterator[ProcessPoolExecutor]:
    """``with worker_pool(n, init, args) as pool: pool.submit(...)`` (see the module docstring);
    ``start``: the multiprocessing start method (None: the platform's, "spawn": fresh interpreters)."""
    context = multiprocessing.get_context(start) if start else None
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_start, initargs=(os.getpid(), initializer, initargs))
    try:
        yield pool
    except BaseException:
        procs = list(getattr(pool, "_processes", {}).values())  # CPython keeps its workers here
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5)
        raise
    pool.shutdown(wait=True)
