"""Benchmark of ``--jobs``: the same training runs one at a time with every core, or side by side.

Renders one small circle dataset (clean, 1 and 2 noisy cameras) at the default experiment
scale's image size and network (128 x 160, width 0.5), then trains and evaluates the same runs
(``--runs`` of baseline, mp-pose, mp, baseline-mp, ``--steps`` optimiser steps each) twice:
``--jobs 1`` with torch's threads on every core, and ``--jobs N`` with the cores divided
among the jobs. Prints the wall times, then the figures as one JSON object on the last line.

Usage: python bench/jobs.py [--steps 60] [--runs 4] [--jobs 2] [--tiny]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

# bench/train.py would shadow the trainer package `train` (this folder is sys.path[0])
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from lab.runs import run_all  # noqa: E402
from lab.scale import RunSpec, Scale  # noqa: E402
from lab.session import Stages  # noqa: E402
from lab.workspace import Workspace, check_split, prepare_datasets  # noqa: E402
from simgen.render.backend import select_gl_backend  # noqa: E402

MODELS = ("baseline", "mp-pose", "mp", "baseline-mp")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="optimiser steps per run")
    parser.add_argument("--runs", type=int, default=4, choices=range(1, len(MODELS) + 1))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tiny", action="store_true",
                        help="8 frames at 32x40, a tiny network, 1 step, 2 runs (CI's smoke run)")
    args = parser.parse_args()
    select_gl_backend()  # before anything imports mujoco
    import torch

    cores = os.cpu_count() or 1
    scale = Scale(
        name="bench-jobs", frames=40, frames_per_shard=8, height=128, width=160, resize=None,
        width_mult=0.5, feature_channels=256, decoder_channels=(128, 64, 32, 16, 16),
        film_hidden=64, steps=args.steps, steps_per_epoch=None, batch_size=4, lr=1e-3,
        budget="minutes",
    )
    if args.tiny:
        scale = Scale(
            name="bench-jobs-tiny", frames=8, frames_per_shard=2, height=32, width=40,
            resize=None, width_mult=0.25, feature_channels=16, decoder_channels=(8,) * 5,
            film_hidden=8, steps=1, steps_per_epoch=1, batch_size=1, lr=1e-3, budget="seconds")
        args.runs = min(args.runs, 2)
    check_split(scale)
    specs = [RunSpec("circle", model) for model in MODELS[:args.runs]]
    figures: dict = {"cores": cores, "machine": platform.processor() or platform.machine(),
                     "runs": [s.model for s in specs], "steps": args.steps,
                     "image": f"{scale.height}x{scale.width}"}
    with tempfile.TemporaryDirectory() as tmp:
        ws = Workspace(Path(tmp) / "ws", "bench jobs", scale, 0, False, ())
        ws.open()
        prepare_datasets(ws, ["circle"], Stages(3, quiet=True), progress=False)
        for jobs in (1, args.jobs):
            threads = cores if jobs == 1 else max(1, cores // jobs)
            torch.set_num_threads(threads)
            shutil.rmtree(ws.root / "runs", ignore_errors=True)
            start = time.perf_counter()
            run_all(ws, specs, Stages(len(specs), quiet=True), "cpu", False, jobs=jobs,
                    threads=threads)
            seconds = time.perf_counter() - start
            figures[f"seconds_jobs_{jobs}"] = round(seconds, 1)
            print(f"  --jobs {jobs} ({threads} torch thread(s) each): {seconds:.1f} s for "
                  f"{len(specs)} runs", file=sys.stderr)
    figures["speedup"] = round(figures["seconds_jobs_1"] / figures[f"seconds_jobs_{args.jobs}"],
                               2)
    print(f"  --jobs {args.jobs} is {figures['speedup']}x --jobs 1", file=sys.stderr)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
