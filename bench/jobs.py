"""Benchmark of ``--jobs``: the experiment's datasets and training runs one at a time, or side
by side.

Datasets: the five flights of one formation as the default experiment flies them (two train,
a validation, a test and an unseen-harbour flight; ``--frames`` each at 128 x 160 in shards of
20, Filament), clean and with 1 and 2 noisy cameras (13 datasets), made twice by the lab's
``prepare_datasets``: ``--jobs 1`` (one dataset at a time, as the experiment did until 2026-12-22)
and ``--jobs N`` (N at once, each in its own process); the shards of both must be the same
bytes, and the bench checks it. The ceiling is N times ``--jobs 1``'s speed.

Training: one small circle dataset (clean, 1 and 2 noisy cameras) at the default experiment
scale's image size and network (128 x 160, width 0.5); the same runs (``--runs`` of baseline,
mp-pose, mp, baseline-mp, ``--steps`` optimiser steps each) twice: ``--jobs 1`` with torch's
threads on every core, and ``--jobs N`` with the cores divided among the jobs.

Prints the wall times, then the figures as one JSON object on the last line.

Usage: python bench/jobs.py [--steps 60] [--runs 4] [--jobs 2] [--frames 40]
[--no-datasets] [--no-training] [--tiny]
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
from dataclasses import replace
from pathlib import Path

# bench/train.py would shadow the trainer package `train` (this folder is sys.path[0])
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from lab.runs import run_all  # noqa: E402
from lab.scale import Flights, RunSpec, Scale  # noqa: E402
from lab.stages import Stages  # noqa: E402
from lab.workspace import Workspace, check_split, prepare_datasets  # noqa: E402
from simgen.render.backend import select_gl_backend  # noqa: E402

MODELS = ("baseline", "mp-pose", "mp", "baseline-mp")


def _shard_hashes(root: Path) -> dict[str, list[str]]:
    return {d.name: [s["sha256"] for s in json.loads((d / "dataset.json").read_text())["shards"]]
            for d in sorted((root / "data").iterdir())}


def time_datasets(tmp: Path, scale: Scale, jobs: int, renderer: str = "filament") -> dict:
    """Seconds of ``prepare_datasets`` for one formation's flights at ``--jobs 1`` and
    ``jobs``; raises if their shards differ."""
    ws = Workspace(tmp / "flights", "bench jobs datasets", scale, 0, False, (),
                   renderer=renderer)
    ws.open()
    figures: dict = {}
    hashes = []
    for j in (1, jobs):
        shutil.rmtree(ws.root / "data", ignore_errors=True)
        stages = Stages(sum(len(ws.levels(f)) for f in ws.flights()), quiet=True)
        start = time.perf_counter()
        prepare_datasets(ws, ["circle"], stages, progress=False, jobs=j)
        seconds = time.perf_counter() - start
        figures[f"datasets_seconds_jobs_{j}"] = round(seconds, 1)
        hashes.append(_shard_hashes(ws.root))
        print(f"  datasets --jobs {j}: {seconds:.1f} s for {stages.done} datasets",
              file=sys.stderr)
    if hashes[0] != hashes[1]:
        raise SystemExit(f"bench/jobs.py: --jobs {jobs} made other shards than --jobs 1")
    figures["datasets"] = len(hashes[0])
    figures["datasets_speedup"] = round(figures["datasets_seconds_jobs_1"]
                                        / figures[f"datasets_seconds_jobs_{jobs}"], 2)
    figures["datasets_ceiling"] = jobs
    print(f"  datasets: --jobs {jobs} is {figures['datasets_speedup']}x --jobs 1 (ceiling "
          f"{jobs}x); the shards are the same bytes", file=sys.stderr)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="optimiser steps per run")
    parser.add_argument("--runs", type=int, default=4, choices=range(1, len(MODELS) + 1))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--frames", type=int, default=40,
                        help="frames of each flight of the datasets part")
    parser.add_argument("--no-datasets", action="store_true", help="skip the datasets part")
    parser.add_argument("--no-training", action="store_true", help="skip the training part")
    parser.add_argument("--tiny", action="store_true",
                        help="8 frames at 32x40, a tiny network, 1 step, 2 runs; two flights "
                        "of 1 frame (classic) for the datasets (CI's smoke run)")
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
    # --tiny: a train and a test flight of one frame, classic (a smoke run, in seconds)
    flights = replace(scale, name=scale.name + "-flights", frames=1 if args.tiny else args.frames,
                      frames_per_shard=1 if args.tiny else 20,
                      flights=Flights(train=1, val=0, test=1, unseen=0) if args.tiny else Flights())
    specs = [RunSpec("circle", model) for model in MODELS[:args.runs]]
    figures: dict = {"cores": cores, "machine": platform.processor() or platform.machine(),
                     "runs": [s.model for s in specs], "steps": args.steps,
                     "image": f"{scale.height}x{scale.width}"}
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_datasets:
            figures.update(time_datasets(Path(tmp), flights, args.jobs,
                                         "classic" if args.tiny else "filament"))
        if args.no_training:
            print(json.dumps(figures))
            return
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
