"""Benchmark of ``simgen export hf``: memory stays flat however many frames are exported.

Writes a synthetic dataset (tests/conftest.py's ground-plane views, 5 cameras) of ``--frames``
frames, then in fresh processes, for a tenth of the frames and for all of them:

- ``export``: :func:`simgen.export_hf.export_hf` (rows per frame, the lab's split);
- ``bare``, the ceiling: the same reads and PNG encodings in a bare loop (h5py reads of each
  frame, ``datasets.Image().encode_example`` of each camera's RGB) with nothing written.

Each prints its peak resident memory (``ru_maxrss``) and wall time. Flat memory: the peak of
the full export is about that of the tenth (the growth per 1,000 frames is printed), and
close to the bare loop's. Prints a table, then the figures as one JSON object on the last line.

Usage: python bench/export_hf.py [--frames 1000] [--height 120] [--width 160]
       [--frames-per-shard 50]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def peak_mb() -> float:
    """Peak resident memory of this process, MB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(mode: str, data: Path, frames: int, out: Path) -> None:
    """Run one measurement in this (fresh) process and print its figures as JSON."""
    import h5py
    from datasets import Image

    from simgen.core.shards import read_dataset_json
    from simgen.export_hf import export_hf

    start_mb, t0 = peak_mb(), time.perf_counter()
    if mode == "export":
        export_hf(data, out, frames=slice(0, frames), force=True)
    else:
        png, done = Image(), 0
        for s in read_dataset_json(data)["shards"]:
            with h5py.File(data / s["file"], "r") as f:
                for k in range(f["rgb"].shape[0]):
                    if done == frames:
                        break
                    rgb, _, _ = f["rgb"][k], f["depth"][k], f["seg"][k]
                    for c in range(rgb.shape[0]):
                        png.encode_example(rgb[c])
                    done += 1
    print(json.dumps({"mode": mode, "frames": frames, "peak_mb": round(peak_mb(), 1),
                      "import_mb": round(start_mb, 1),
                      "seconds": round(time.perf_counter() - t0, 2)}))


def measure(mode: str, data: Path, frames: int, out: Path) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--child", mode, "--data", str(data), "--frames", str(frames),
         "--out", str(out)], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--frames-per-shard", type=int, default=50)
    parser.add_argument("--child", choices=("export", "bare"), help=argparse.SUPPRESS)
    parser.add_argument("--data", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, Path(args.data), args.frames, Path(args.out))
        return
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import write_synthetic_dataset

    with tempfile.TemporaryDirectory() as tmp:
        data = write_synthetic_dataset(Path(tmp) / "data", frames=args.frames,
                                       frames_per_shard=args.frames_per_shard,
                                       height=args.height, width=args.width)
        tenth = max(args.frames_per_shard * 5, args.frames // 10)  # the lab split needs shards
        tenth = min(tenth, args.frames)
        rows = []
        for frames in (tenth, args.frames):
            for mode in ("bare", "export"):
                rows.append(measure(mode, data, frames, Path(tmp) / f"hf-{frames}"))
                r = rows[-1]
                print(f"  {mode:<6} {frames:6d} frames  peak {r['peak_mb']:7.1f} MB  "
                      f"(after imports {r['import_mb']:6.1f} MB)  {r['seconds']:7.2f} s",
                      file=sys.stderr)
        small, large = rows[1], rows[3]
        growth = (large["peak_mb"] - small["peak_mb"]) / max(1, args.frames - tenth) * 1000
        print(f"export peak grows {growth:+.1f} MB per 1,000 frames; full export "
              f"{large['peak_mb'] - rows[2]['peak_mb']:+.1f} MB over the bare loop "
              f"({args.height}x{args.width}, 5 cameras, {args.frames} frames, "
              f"{platform.processor() or platform.machine()})", file=sys.stderr)
        print(json.dumps({"rows": rows, "growth_mb_per_1000_frames": round(growth, 1),
                          "height": args.height, "width": args.width}))


if __name__ == "__main__":
    main()
