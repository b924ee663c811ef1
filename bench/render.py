"""Render throughput and memory of ``simgen render`` (prints one JSON object on its last line).

A frame is all cameras x (RGB + depth + segmentation). Measured, on one compiled model:

- ``bare_fps``: the render passes alone (update scene, two ``mjr_render`` + ``mjr_readPixels``
  per camera), no decoding, no writing;
- ``fps_1``: the whole pipeline in one process (mocap update, passes, depth linearisation,
  segmentation lookup, compressed HDF5 writing), model build excluded;
- ``overhead``: ``bare_fps / fps_1 - 1`` (target <= 0.15), median of alternating rounds;
- ``fps_1_one_thread``: the pipeline in a process with one llvmpipe thread, as each worker
  runs (one process alone already spreads over about 1.5 cores);
- ``fps_2``: ``--workers 2`` through ``render_dataset``, steady state (the time of a 2F-frame
  run minus that of an F-frame run); ``speedup_2`` = fps_2 / fps_1 (target >= 1.6), and
  ``speedup_2_per_process`` = fps_2 / fps_1_one_thread;
- ``rss_mb_short`` / ``rss_mb_long``: peak resident memory of a ``simgen render`` process for
  F and 3F frames (flat: frames are streamed to disk).

Usage: ``python bench/render.py [--frames 40] [--height 240] [--width 320]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from simgen.render.backend import select_gl_backend  # noqa: E402

select_gl_backend()  # before anything imports mujoco

import numpy as np  # noqa: E402

from simgen.formations import FormationConfig  # noqa: E402
from simgen.render import FrameSource, RenderPlan, render_dataset  # noqa: E402

#: Alternating rounds of bare passes and full pipeline; the figures are their medians.
ROUNDS = 3


def bare_passes(source: FrameSource, frames: int) -> float:
    """Frames/s of the render passes alone on ``source``'s model."""
    import mujoco

    r = source.renderer
    rgb = np.empty((r.height, r.width, 3), np.uint8)
    ids = np.empty_like(rgb)
    zbuf = np.empty((r.height, r.width), np.float32)
    t0 = time.perf_counter()
    for f in range(frames):
        source.set_frame(f)
        for cam in range(r.num_cameras):
            r._update(source.data, cam)
            r._segment_flags(False)
            mujoco.mjr_render(r._rect, r._scene, r._con)
            mujoco.mjr_readPixels(rgb, None, r._rect, r._con)
            r._segment_flags(True)
            mujoco.mjr_render(r._rect, r._scene, r._con)
            mujoco.mjr_readPixels(ids, zbuf, r._rect, r._con)
    return frames / (time.perf_counter() - t0)


def pipeline(source: FrameSource, frames: int, out: Path) -> float:
    """Frames/s of the full per-frame pipeline (render, decode, write) on ``source``."""
    from simgen.render import render_shard

    out.mkdir(parents=True, exist_ok=True)
    plan = source.plan
    t0 = time.perf_counter()
    for i in range(plan.num_shards):
        render_shard(source, i)
    return frames / (time.perf_counter() - t0)


def one_thread_fps(frames: int, height: int, width: int, out: Path) -> float:
    """Pipeline frames/s of a fresh process with one llvmpipe thread (a worker's setting)."""
    code = (
        "import sys, time; sys.path.insert(0, 'bench'); from pathlib import Path; "
        "from render import pipeline, FrameSource, RenderPlan, FormationConfig; "
        f"plan = RenderPlan(FormationConfig(frames={frames}, height={height}, width={width}), "
        f"{frames}, Path({str(out)!r})); s = FrameSource(plan); "
        f"print(pipeline(s, {frames}, plan.out))"
    )
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True, cwd=Path(__file__).resolve().parent.parent)
    return float(done.stdout.split()[-1])


def peak_rss_mb(frames: int, height: int, width: int, out: Path) -> float:
    """Peak RSS (MB) of one ``simgen render`` process (measured by a fresh parent)."""
    cmd = [sys.executable, "-m", "simgen", "render", "--frames", str(frames), "--height",
           str(height), "--width", str(width), "--frames-per-shard", "20", "--out", str(out),
           "--no-progress"]
    probe = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
             "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", probe, *cmd], check=True, capture_output=True,
                          text=True)
    return int(done.stdout.split()[-1]) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    args = parser.parse_args()
    f = args.frames
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        config = FormationConfig(frames=f, height=args.height, width=args.width)
        plan = RenderPlan(config, frames_per_shard=f, out=tmp / "one")
        t0 = time.perf_counter()
        source = FrameSource(plan)
        build_s = time.perf_counter() - t0
        bare_passes(source, 2)  # warm-up
        # Alternate the two measurements so that a change in machine load hits both alike.
        bares, pipes = [], []
        for _ in range(ROUNDS):
            bares.append(bare_passes(source, f))
            pipes.append(pipeline(source, f, plan.out))
            (plan.out / "shard-00000.h5").unlink()
        bare, fps_1 = float(np.median(bares)), float(np.median(pipes))
        overhead = float(np.median(np.array(bares) / np.array(pipes))) - 1
        source.close()
        # One llvmpipe thread, as each worker process runs: what one core does alone.
        os.environ["LP_NUM_THREADS"] = "1"
        fps_1_thread = one_thread_fps(f, args.height, args.width, tmp / "lp1")
        del os.environ["LP_NUM_THREADS"]

        # Two workers, steady state: the difference of an F-frame and a 2F-frame run cancels
        # process start-up and the per-worker model build.
        seconds = {}
        for frames in (f, 2 * f):
            cfg = FormationConfig(frames=frames, height=args.height, width=args.width)
            plan2 = RenderPlan(cfg, frames_per_shard=max(1, f // 4), out=tmp / f"two{frames}")
            t0 = time.perf_counter()
            render_dataset(plan2, workers=2, progress=False)
            seconds[frames] = time.perf_counter() - t0
        fps_2 = f / max(1e-9, seconds[2 * f] - seconds[f])

        rss_short = peak_rss_mb(20, args.height, args.width, tmp / "rss20")
        rss_long = peak_rss_mb(60, args.height, args.width, tmp / "rss60")
    figures = {
        "height": args.height, "width": args.width, "cameras": config.cameras, "frames": f,
        "build_s": round(build_s, 2), "bare_fps": round(bare, 2), "fps_1": round(fps_1, 2),
        "overhead": round(overhead, 3), "fps_1_one_thread": round(fps_1_thread, 2),
        "fps_2": round(fps_2, 2), "speedup_2": round(fps_2 / fps_1, 2),
        "speedup_2_per_process": round(fps_2 / fps_1_thread, 2),
        "rss_mb_short": round(rss_short, 1),
        "rss_mb_long": round(rss_long, 1), "cpus": os.cpu_count(),
        "loadavg_before": round(load_before, 2),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
