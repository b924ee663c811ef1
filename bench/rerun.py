"""Where a rerun's numbers move: renders and training runs repeated under other settings.

Rendering: one small dataset rendered twice in a row, with ``--workers 2`` and with two
OpenMP threads; the shards' sha256 are compared (identical bytes = identical data). Training:
the same runs on the same data trained twice with one torch thread, once with two, and with
``--jobs 2`` (two processes of one thread); their test metrics are compared exactly.

    python bench/rerun.py [--renderer classic] [--frames 4] [--steps 6]

Prints one line per comparison, then a JSON line of the figures. A difference in the render
part means the data changes between runs on this machine; in the training part, that the
thread count (or ``--jobs``, which sets it) changes the floating-point order of the sums.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# bench/train.py would shadow the trainer package `train` (this folder is sys.path[0])
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from lab.runs import run_all  # noqa: E402
from lab.scale import RunSpec, Scale  # noqa: E402
from lab.stages import Stages  # noqa: E402
from lab.workspace import Workspace, prepare_datasets  # noqa: E402
from simgen.render.backend import select_gl_backend  # noqa: E402

#: The ways a dataset is rendered: (label, extra flags, OMP_NUM_THREADS).
RENDERS = (("first", (), "1"), ("again", (), "1"), ("workers 2", ("--workers", "2"), "1"),
           ("2 threads", (), "2"))
METRICS = ("abs_rel", "sq_rel", "rmse", "miou")


def shard_hashes(directory: Path) -> list[str]:
    return [s["sha256"] for s in json.loads((directory / "dataset.json").read_text())["shards"]]


def render_part(tmp: Path, args: argparse.Namespace) -> dict[str, bool]:
    """Render the same dataset each way of :data:`RENDERS`; whether each matches the first."""
    hashes = {}
    for label, extra, threads in RENDERS:
        out = tmp / f"render-{label.replace(' ', '-')}"
        cmd = [sys.executable, "-m", "simgen", "render", "--formation", "pose", "--frames",
               str(args.frames), "--frames-per-shard", "1", "--height", "32", "--width", "40",
               "--renderer", args.renderer, "--out", str(out), "--no-progress", *extra]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL,
                       env={**os.environ, "OMP_NUM_THREADS": threads})
        hashes[label] = shard_hashes(out)
    same = {label: h == hashes["first"] for label, h in hashes.items() if label != "first"}
    for label, ok in same.items():
        print(f"  render, {label}: shards {'identical' if ok else 'DIFFER'}", file=sys.stderr)
    return same


def train_part(tmp: Path, args: argparse.Namespace) -> dict[str, float]:
    """Train the same runs each way; per way, the largest |difference| from the first."""
    import torch

    scale = Scale(name="bench-rerun", frames=args.frames, frames_per_shard=1, height=32,
                  width=40, resize=None, width_mult=0.25, feature_channels=16,
                  decoder_channels=(8, 8, 8, 8, 8), film_hidden=8, steps=args.steps,
                  steps_per_epoch=None, batch_size=1, lr=1e-3, val_fraction=0.25,
                  test_fraction=0.25, budget="minutes")
    ws = Workspace(tmp / "ws", "bench rerun", scale, 0, False, (), renderer=args.renderer)
    ws.open()
    prepare_datasets(ws, ["pose"], Stages(3, quiet=True), progress=False)
    specs = [RunSpec("pose", "baseline"), RunSpec("pose", "mp-pose")]
    ways = (("1 thread", 1, 1), ("1 thread again", 1, 1), ("2 threads", 1, 2),
            ("--jobs 2", 2, 1))
    figures: dict[str, dict] = {}
    for label, jobs, threads in ways:
        torch.set_num_threads(threads)
        shutil.rmtree(ws.root / "runs", ignore_errors=True)
        results = run_all(ws, specs, Stages(len(specs), quiet=True), "cpu", False, jobs=jobs,
                          threads=threads)
        figures[label] = {(s.model, k, m): r.value(k, m) for s, r in results.items()
                          for k in r.metrics for m in METRICS}
    first = figures["1 thread"]
    diffs = {label: max(abs((f[key] or 0.0) - (first[key] or 0.0)) for key in first)
             for label, f in figures.items() if label != "1 thread"}
    for label, d in diffs.items():
        print(f"  train, {label}: max |difference| of the test metrics {d:.3g}"
              f"{' (identical)' if d == 0 else ''}", file=sys.stderr)
    return diffs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--renderer", default="classic", choices=("classic", "filament"))
    parser.add_argument("--frames", type=int, default=4, help="frames of each dataset")
    parser.add_argument("--steps", type=int, default=6, help="optimiser steps of each run")
    args = parser.parse_args()
    select_gl_backend()  # before anything imports mujoco
    with tempfile.TemporaryDirectory() as tmp:
        renders = render_part(Path(tmp), args)
        training = train_part(Path(tmp), args)
    print(json.dumps({"renderer": args.renderer, "frames": args.frames, "steps": args.steps,
                      "render_identical": renders, "train_max_abs_difference": training}))


if __name__ == "__main__":
    main()
