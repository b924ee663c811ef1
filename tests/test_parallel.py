"""How a broken worker pool names the death it saw (simgen.core.parallel.death_of), and how
as_jobs_free keeps a pool's jobs busy without queueing ahead."""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import pytest

from simgen.core.parallel import as_jobs_free, death_of, process_pool


def _kill_self(_: int) -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _exit_3(_: int) -> None:
    os._exit(3)


@pytest.mark.parametrize("task, words", [(_kill_self, "was killed by SIGKILL (the OOM killer"),
                                         (_exit_3, "exited with status 3")])
def test_the_cause_is_named_at_once_after_the_break(task, words):
    # Asked the moment the future fails, before the pool has reaped anyone: the race that
    # once printed "died".
    for _ in range(3):
        with process_pool(2) as pool:
            futures = [pool.submit(task, i) for i in range(2)]
            with pytest.raises(BrokenProcessPool):
                futures[0].result()
            assert death_of(pool).startswith(words)


class _Busy:
    """Counts how many tasks run at once."""

    def __init__(self) -> None:
        self.lock, self.now, self.most = threading.Lock(), 0, 0

    def task(self, item: str) -> str:
        with self.lock:
            self.now += 1
            self.most = max(self.most, self.now)
        time.sleep(0.0 if item == "bad" else 0.05)  # the failure comes first
        with self.lock:
            self.now -= 1
        if item == "bad":
            raise ValueError(item)
        return item.upper()


def test_as_jobs_free_runs_at_most_jobs_and_takes_what_is_put_first_next():
    busy, started = _Busy(), []
    todo = ["a", "b", "c", "d"]
    with ThreadPoolExecutor(4) as pool:
        def submit(item):
            started.append(item)
            return pool.submit(busy.task, item)

        results = {}
        for item, result in as_jobs_free(todo, 2, submit):
            results[item] = result
            if item == "a":
                todo[:0] = ["a2"]  # a follow-up of a: before c and d
    assert results == {i: i.upper() for i in ("a", "a2", "b", "c", "d")}
    assert busy.most == 2  # four threads, yet two at a time
    assert started.index("a2") < started.index("c")


def test_as_jobs_free_raises_the_failure_with_nothing_queued_beyond_the_running():
    busy, started = _Busy(), []
    with ThreadPoolExecutor(4) as pool:
        def submit(item):
            started.append(item)
            return pool.submit(busy.task, item)

        with pytest.raises(ValueError, match="bad"):
            for _ in as_jobs_free(["bad", "x", "y", "z"], 2, submit):
                pass
    assert started == ["bad", "x"]
