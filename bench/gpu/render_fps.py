"""Frames/s of ``simgen render`` (five cameras, RGB + depth + segmentation, compressed HDF5)
per renderer, image size and number of worker processes: the GPU stage's render figures.

Each (renderer, size, workers) renders ``--frames-per-worker`` x workers frames in shards of
``--shard`` frames through :func:`simgen.render.render_dataset`, as ``simgen render --workers
N`` does, after one run that fills the model cache (so no figure pays the model build); the
figure is frames over wall time, worker start-up included. Prints a JSON line per figure as it
comes (a stage cut by its timeout keeps what it printed) and one JSON object last.

Usage: ``python bench/gpu/render_fps.py [--renderers classic,filament] [--sizes 240x320
480x640] [--workers 1 8] [--frames-per-worker 16] [--shard 8]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from simgen.render.backend import render_driver, select_gl_backend  # noqa: E402

select_gl_backend()  # before anything imports mujoco

from simgen.formations import FormationConfig  # noqa: E402
from simgen.render import RenderPlan, render_dataset  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--renderers", default="classic,filament")
    parser.add_argument("--sizes", nargs="+", default=["240x320", "480x640"])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--frames-per-worker", type=int, default=16)
    parser.add_argument("--shard", type=int, default=8)
    args = parser.parse_args()
    figures: dict = {"cameras": 5, "cpus": os.cpu_count(), "runs": []}
    with tempfile.TemporaryDirectory(prefix="render-fps-") as tmp:
        os.environ.setdefault("SIMGEN_CACHE", str(Path(tmp) / "cache"))
        for renderer in args.renderers.split(","):
            figures[f"{renderer}_driver"] = render_driver(renderer)
            for size in args.sizes:
                h, w = map(int, size.split("x"))
                warm = RenderPlan(FormationConfig(frames=1, height=h, width=w), 1,
                                  Path(tmp) / f"warm-{renderer}-{size}", renderer=renderer)
                render_dataset(warm, workers=1, progress=False)  # the model cache
                for workers in args.workers:
                    frames = args.frames_per_worker * workers
                    plan = RenderPlan(FormationConfig(frames=frames, height=h, width=w),
                                      min(args.shard, frames),
                                      Path(tmp) / f"{renderer}-{size}-{workers}",
                                      renderer=renderer)
                    t0 = time.perf_counter()
                    render_dataset(plan, workers=workers, progress=False)
                    seconds = time.perf_counter() - t0
                    run = {"renderer": renderer, "height": h, "width": w, "workers": workers,
                           "frames": frames, "seconds": round(seconds, 2),
                           "fps": round(frames / seconds, 2)}
                    figures["runs"].append(run)
                    print(json.dumps(run), flush=True)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
