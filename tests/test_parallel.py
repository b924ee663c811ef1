"""How a broken worker pool names the death it saw (simgen.parallel.death_of)."""

from __future__ import annotations

import os
import signal
from concurrent.futures.process import BrokenProcessPool

import pytest

from simgen.parallel import death_of, process_pool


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
