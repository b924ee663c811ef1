"""Worker processes: one idiom for every command that fans work out (render, corrupt, lab).

Workers are *spawned*, never forked: forking after a GL context, a Vulkan device or torch's
thread pools exist in the parent hangs or crashes the child. Each worker starts a fresh
interpreter and builds what it needs (a renderer, the corruption library) in its initializer
or first task.
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing.context import SpawnContext
from typing import Any, TypeVar

T = TypeVar("T")


def spawn_context() -> SpawnContext:
    """The multiprocessing context of every simgen worker (queues, pools)."""
    return multiprocessing.get_context("spawn")


def _workers(pool: ProcessPoolExecutor) -> list:
    """The pool's worker processes (its private table; empty once it is shut down)."""
    return list((getattr(pool, "_processes", None) or {}).values())


class _Pool(ProcessPoolExecutor):
    """A process pool whose workers stop with the command.

    A signal reaches only the process it is sent to: ``kill`` and SLURM's ``scancel`` stop the
    command, not its workers, and the pool's own exit waits for their tasks to finish. So when
    its block is left by Ctrl-C, SIGTERM or SIGHUP (a KeyboardInterrupt:
    :class:`simgen.cli.Terminated` is one), the pool cancels what is queued and terminates its
    workers, and the command's clean-up then removes what they left half-written.
    """

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self.stop_workers()
        return super().__exit__(exc_type, exc, tb)

    def stop_workers(self, grace: float = 5.0) -> None:
        """Cancel the queued tasks and terminate every worker (SIGKILL after ``grace`` s)."""
        processes = _workers(self)
        self.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace
        for p in processes:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join()


def process_pool(workers: int, initializer: Callable[..., None] | None = None,
                 initargs: tuple = ()) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, each set up by ``initializer(*initargs)``.

    A worker that dies (a signal, the OOM killer) breaks the pool: the pending futures raise
    :class:`concurrent.futures.process.BrokenProcessPool`, which callers turn into a one-line
    error naming what was lost. Left by Ctrl-C, SIGTERM or SIGHUP, the pool terminates its
    workers rather than wait for their tasks (:class:`_Pool`).
    """
    return _Pool(workers, mp_context=spawn_context(), initializer=initializer,
                 initargs=initargs)


def as_jobs_free(todo: list[T], jobs: int,
                 submit: Callable[[T], Future]) -> Iterator[tuple[T, Any]]:
    """Submits ``todo``'s items in order, at most ``jobs`` running at once, and yields
    ``(item, result)`` as each finishes.

    An item is submitted only when a job is free, so a start line printed by ``submit`` is true
    and, on an error (raised here by the failed item's result), nothing beyond the running jobs
    was queued. Items the caller puts at the front of ``todo`` between two results go next.
    """
    running: dict[Future, T] = {}
    while todo or running:
        while todo and len(running) < jobs:
            item = todo.pop(0)
            running[submit(item)] = item
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in finished:
            yield running.pop(future), future.result()


def death_of(pool: ProcessPoolExecutor, grace: float = 2.0) -> str:
    """How a broken pool's worker died, for the message: ``was killed by SIGKILL (the OOM
    killer, or kill -9)``, ``exited with status 3``, or ``died``.

    The pool reports a death when the worker's pipe closes, which the kernel does a moment
    before the process can be reaped; so the exit codes are polled for up to ``grace``
    seconds. The SIGTERMs the pool sends the survivors are named only when nothing else is.
    """
    processes = _workers(pool)
    deadline = time.monotonic() + grace
    while True:
        codes = [p.exitcode for p in processes if p.exitcode not in (None, 0)]
        cause = [c for c in codes if c != -signal.SIGTERM]
        if cause or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    if not codes:
        return "died"
    code = (cause or codes)[0]
    if code < 0:
        name = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
        why = " (the OOM killer, or kill -9)" if -code == signal.SIGKILL else ""
        return f"was killed by {name}{why}"
    return f"exited with status {code}"
