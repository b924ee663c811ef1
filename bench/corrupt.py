"""Benchmark of ``simgen corrupt``: per-corruption cost and whole-run throughput.

1. Per corruption, at 240x320: ms per image through simgen (:func:`simgen.corrupt.corrupt_image`:
   validation, a fresh seeded RandomState, the compatibility layer) against a bare
   ``imagecorruptions.corrupt()`` call on the same image (global random state), severities
   1..5, interleaved pairs (at least ``--repeats``, more for fast ones), median per severity,
   averaged over severities; both sides draw the same random stream.
   glass_blur's simgen figure is the vectorised equivalent (identical output).
2. simgen's own corruptions (depth-aware, sensor, failures), at 240x320: ms per image through
   :func:`simgen.corrupt.apply_plan` with the context a dataset run reads (a synthetic
   ground-plane view: depth, K and the motion between two frames), median per severity,
   averaged over severities.
3. A whole ``--noisy 2`` run (paper's six corruptions) over a synthetic 240x320 dataset with
   1 and with 2 workers: corrupted images per second, wall time including worker start-up.

Prints a table, then the figures as one JSON object on the last line.

Usage: python bench/corrupt.py [--repeats 3] [--frames 80] [--frames-per-shard 20]
       [--skip-per-corruption] [--skip-own] [--skip-whole-run]
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from simgen import _imagecorruptions_compat as compat
from simgen.corrupt import (
    LIBRARY_CORRUPTIONS,
    OWN_CORRUPTIONS,
    CorruptSettings,
    apply_plan,
    corrupt_dataset,
    plan_frame,
)
from simgen.corrupt.dataset import init_worker
from simgen.corrupt.image import legacy_state

HEIGHT, WIDTH = 240, 320


def _image(seed: int = 0) -> np.ndarray:
    """A textured 240x320 RGB image, (H, W, 3) uint8."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    base = np.stack([u * 255 / WIDTH, v * 255 / HEIGHT, (u + v) * 127 / (HEIGHT + WIDTH) + 64],
                    axis=-1)
    return np.clip(base + rng.normal(0, 20, (HEIGHT, WIDTH, 3)), 0, 255).astype(np.uint8)


def _ms(call: Callable[[], object]) -> float:
    start = time.perf_counter()
    call()
    return (time.perf_counter() - start) * 1000


def _simgen_image(image: np.ndarray, settings: CorruptSettings, frame: int) -> np.ndarray:
    """What ``simgen corrupt`` does for camera 0 of a frame: plan it, seed, corrupt."""
    return apply_plan(image, plan_frame(settings, 0, frame, 1)[0])


def per_corruption(repeats: int) -> dict[str, dict[str, float]]:
    """ms per 240x320 image, simgen vs bare imagecorruptions.corrupt, per corruption.

    Both sides get the same random stream (the bare call after ``np.random.seed`` with the
    plan's noise seed, untimed), so both do the same work (frost: the same frost picture).
    """
    library = compat.load()
    image = _image()
    figures = {}
    for name in LIBRARY_CORRUPTIONS:
        simgen_ms, bare_ms = [], []
        for severity in range(1, 6):
            settings = CorruptSettings(noisy=1, corruptions=(name,), severity=severity)
            bare = functools.partial(library.corrupt, image, severity=severity,
                                     corruption_name=name)
            # Enough pairs for about 0.1 s of the faster side (sub-ms corruptions are noisy);
            # glass_blur's library loop takes seconds: `repeats` calls is plenty there.
            first = _ms(functools.partial(_simgen_image, image, settings, 0))
            n = repeats if name == "glass_blur" else max(repeats, min(300, int(100 / first)))
            s_times, b_times = [], []
            for frame in range(n):
                s_times.append(_ms(functools.partial(_simgen_image, image, settings, frame)))
                np.random.seed(plan_frame(settings, 0, frame, 1)[0].noise)
                b_times.append(_ms(bare))
            simgen_ms.append(statistics.median(s_times))
            bare_ms.append(statistics.median(b_times))
        s, b = statistics.fmean(simgen_ms), statistics.fmean(bare_ms)
        figures[name] = {"simgen_ms": round(s, 2), "bare_ms": round(b, 2),
                         "overhead_pct": round(100 * (s - b) / b, 1)}
        print(f"  {name:<18} simgen {s:9.2f} ms   bare {b:9.2f} ms   "
              f"overhead {100 * (s - b) / b:+7.1f} %", file=sys.stderr)
    return figures


def _synthetic_context(tmp: Path):
    """depth, K and motion of camera 0, frame 1 of a synthetic 240x320 dataset, its image, and
    the clean image of frame 0 (what ``frozen`` repeats)."""
    import h5py

    from simgen.corrupt import CameraContext
    from simgen.corrupt.dataset import camera_motion

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import write_synthetic_dataset

    clean = write_synthetic_dataset(tmp / "own", frames=2, frames_per_shard=2, height=HEIGHT,
                                    width=WIDTH)
    with h5py.File(clean / "shard-00000.h5") as f:
        context = CameraContext(f["depth"][1, 0], f["K"][0], camera_motion(f["pose"], 1, 0),
                                f["rgb"][0, 0])
        return context, f["rgb"][1, 0]


def own_corruptions(repeats: int) -> dict[str, float]:
    """ms per 240x320 image of each of simgen's own corruptions (mean over severities of the
    median of at least ``repeats`` calls)."""
    with tempfile.TemporaryDirectory() as tmp:
        context, image = _synthetic_context(Path(tmp))
    figures = {}
    for name in OWN_CORRUPTIONS:
        per_severity = []
        for severity in range(1, 6):
            settings = CorruptSettings(noisy=1, corruptions=(name,), severity=severity)
            plans = [plan_frame(settings, 0, frame, 1)[0] for frame in range(max(repeats, 3))]
            per_severity.append(statistics.median(
                _ms(functools.partial(apply_plan, image, plan, context)) for plan in plans))
        figures[name] = round(statistics.fmean(per_severity), 2)
        print(f"  {name:<18} {figures[name]:9.2f} ms   (severities 1..5: "
              + " ".join(f"{x:.1f}" for x in per_severity) + ")", file=sys.stderr)
    return figures


def fixed_cost_us() -> float:
    """simgen's own cost per image, without the corruption: plan and reseed (best of 9), for a
    corruption that draws random numbers (the others skip the reseed)."""
    import timeit

    settings = CorruptSettings(noisy=1, corruptions=("gaussian_noise",), severity=3)
    number = 2000

    def plan_and_seed() -> None:
        plan = plan_frame(settings, 0, 5, 1)[0]
        legacy_state(plan.noise)

    best = min(timeit.repeat(plan_and_seed, number=number, repeat=9))
    return round(best / number * 1e6, 1)


def _burn(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


def cpu_parallel_ceiling() -> float:
    """Speed-up of 2 processes over 1 on a pure-Python loop: what this machine allows now.

    On a machine shared with other work, the 1 vs 2 worker figure cannot beat this.
    """
    n = 5_000_000
    start = time.perf_counter()
    _burn(n)
    _burn(n)
    serial = time.perf_counter() - start
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(abs, [1, 2])
        start = time.perf_counter()
        pool.map(_burn, [n, n])
        parallel = time.perf_counter() - start
    return round(serial / parallel, 2)


def _corrupt_images(frames: range) -> float:
    """Seconds to corrupt the noisy cameras of ``frames`` as a --noisy 2 run does, without any
    file I/O."""
    image = _image()
    settings = CorruptSettings(noisy=2, seed=0)
    start = time.perf_counter()
    for frame in frames:
        for plan in plan_frame(settings, 0, frame, 2):
            apply_plan(image, plan)
    return time.perf_counter() - start


def corruption_parallel_ceiling(frames: int) -> float:
    """Speed-up of 2 processes over 1 on the corruptions alone (the same images, no files, no
    messages; one OpenCV thread per process, as in simgen's workers): what the machine allows
    for this work, which is memory-heavy numpy and OpenCV."""
    with multiprocessing.get_context("spawn").Pool(2, initializer=init_worker) as pool:
        pool.map(_corrupt_images, [range(2), range(2)], chunksize=1)  # start-up, imports
        start = time.perf_counter()
        pool.map(_corrupt_images, [range(frames)])
        serial = time.perf_counter() - start
        half = frames // 2
        start = time.perf_counter()
        pool.map(_corrupt_images, [range(half), range(half, frames)], chunksize=1)
        parallel = time.perf_counter() - start
    return round(serial / parallel, 2)


def whole_run(frames: int, frames_per_shard: int) -> dict[str, float]:
    """Corrupted images per second of a --noisy 2 run with 1 and 2 workers."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import write_synthetic_dataset

    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        clean = write_synthetic_dataset(Path(tmp) / "clean", frames=frames,
                                        frames_per_shard=frames_per_shard, height=HEIGHT,
                                        width=WIDTH)
        settings = CorruptSettings(noisy=2, seed=0)
        for workers in (1, 2):
            start = time.perf_counter()
            corrupt_dataset(clean, Path(tmp) / f"noisy-{workers}", settings, workers=workers)
            seconds = time.perf_counter() - start
            figures[f"images_per_s_{workers}_worker{'s' if workers > 1 else ''}"] = round(
                2 * frames / seconds, 2)
            print(f"  --noisy 2, {frames} frames, {workers} worker(s): {seconds:.2f} s, "
                  f"{2 * frames / seconds:.1f} images/s", file=sys.stderr)
    figures["speedup_2_vs_1"] = round(figures["images_per_s_2_workers"]
                                      / figures["images_per_s_1_worker"], 2)
    figures["cpu_parallel_ceiling_2_vs_1"] = cpu_parallel_ceiling()
    figures["corruption_parallel_ceiling_2_vs_1"] = corruption_parallel_ceiling(frames)
    print(f"  speed-up {figures['speedup_2_vs_1']}x; on this machine now a pure-Python loop "
          f"gets {figures['cpu_parallel_ceiling_2_vs_1']}x and the corruptions alone (no "
          f"files) {figures['corruption_parallel_ceiling_2_vs_1']}x", file=sys.stderr)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3,
                        help="least calls per severity and side")
    parser.add_argument("--frames", type=int, default=80, help="frames of the whole-run dataset")
    parser.add_argument("--frames-per-shard", type=int, default=20)
    parser.add_argument("--skip-per-corruption", action="store_true")
    parser.add_argument("--skip-own", action="store_true")
    parser.add_argument("--skip-whole-run", action="store_true")
    args = parser.parse_args()
    result: dict = {"image": f"{HEIGHT}x{WIDTH}", "cpus": os.cpu_count(),
                    "machine": platform.processor() or platform.machine()}
    if not args.skip_per_corruption:
        print("per corruption (mean over severities 1..5):", file=sys.stderr)
        per = per_corruption(args.repeats)
        result["per_corruption"] = per
        result["max_overhead_pct"] = max(v["overhead_pct"] for k, v in per.items()
                                         if k != "glass_blur")
        result["simgen_fixed_cost_us"] = fixed_cost_us()
        result["glass_blur_speedup"] = round(per["glass_blur"]["bare_ms"]
                                             / per["glass_blur"]["simgen_ms"], 1)
    if not args.skip_own:
        print("simgen's own corruptions (ms per image, mean over severities 1..5):",
              file=sys.stderr)
        result["own_corruptions_ms"] = own_corruptions(args.repeats)
    if not args.skip_whole_run:
        print("whole run:", file=sys.stderr)
        result["whole_run"] = {"frames": args.frames,
                               **whole_run(args.frames, args.frames_per_shard)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
