"""Render throughput and memory of ``simgen render`` (prints one JSON object on its last line).

A frame is all cameras x (RGB + depth + segmentation). Measured, on one compiled model:

- ``bare_fps``: the render passes alone (update scene, two ``mjr_render`` + ``mjr_readPixels``
  per camera), no decoding, no writing;
- ``fps_1``: the whole pipeline in one process (mocap update, passes, depth linearisation,
  segmentation lookup, compressed HDF5 writing), model build excluded;
- ``overhead``: ``bare_fps / fps_1 - 1`` (target <= 0.15);
- ``fps_2``: ``--workers 2`` through ``render_dataset``, steady state (the time of a 2F-frame
  run minus that of an F-frame run); ``speedup_2`` = fps_2 / fps_1 (target >= 1.6);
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

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from simgen.formations import FormationConfig  # noqa: E402
from simgen.render import FrameSource, RenderPlan, render_dataset  # noqa: E402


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
        bare = bare_passes(source, f)
        fps_1 = pipeline(source, f, plan.out)
        source.close()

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
        "overhead": round(bare / fps_1 - 1, 3), "fps_2": round(fps_2, 2),
        "speedup_2": round(fps_2 / fps_1, 2), "rss_mb_short": round(rss_short, 1),
        "rss_mb_long": round(rss_long, 1), "cpus": os.cpu_count(),
        "loadavg_before": round(load_before, 2),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
