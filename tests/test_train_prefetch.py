"""The trainer's prefetch thread leaves the cores to the compute threads when they hold all of
them (its own OpenMP team would spin against them), and the main thread keeps its count."""

from __future__ import annotations

import os
import threading

import pytest
import torch

from train.loop import _prefetch_threads


def threads_in_a_prefetch_thread(compute_threads: int) -> int:
    seen = []

    def run() -> None:
        _prefetch_threads(compute_threads)
        seen.append(torch.get_num_threads())

    t = threading.Thread(target=run)
    t.start()
    t.join()
    return seen[0]


def test_one_intra_op_thread_when_compute_holds_every_core():
    cores = len(os.sched_getaffinity(0))
    before = torch.get_num_threads()
    assert threads_in_a_prefetch_thread(cores) == 1
    assert threads_in_a_prefetch_thread(cores + 3) == 1
    assert torch.get_num_threads() == before  # the compute threads are not touched


def test_torch_default_when_cores_are_left():
    cores = len(os.sched_getaffinity(0))
    if cores < 2:
        pytest.skip("one core: no core is ever left")
    free = threads_in_a_prefetch_thread(1)
    fresh = []
    t = threading.Thread(target=lambda: fresh.append(torch.get_num_threads()))
    t.start()
    t.join()
    assert free == fresh[0]  # what a thread of this process gets by default


def test_prefetched_yields_the_loaders_batches_in_order_read_one_ahead():
    """Evaluation's prefetch: the loader's own batches in its order, each read by the prefetch
    thread, never more than one beyond the batch the caller holds; stopping early is clean."""
    from train.loop import prefetched

    reads: list[tuple[int, str]] = []

    class Loader:
        def __len__(self) -> int:
            return 6

        def __iter__(self):
            for i in range(6):
                reads.append((i, threading.current_thread().name))
                yield {"i": torch.tensor([i])}

    seen = []
    for batch in prefetched(Loader()):
        i = int(batch["i"])
        assert len(reads) <= i + 2  # this one and at most the next
        seen.append(i)
    assert seen == list(range(6))
    assert all(name.startswith("simgen-prefetch") for _, name in reads)

    reads.clear()
    for batch in prefetched(Loader()):
        if int(batch["i"]) == 2:
            break
    assert [i for i, _ in reads] in ([0, 1, 2], [0, 1, 2, 3])
