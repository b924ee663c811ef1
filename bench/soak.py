"""Memory of ``simgen render`` over many shards: RSS after every shard, growth and peak
(prints one JSON object on its last line; writes a PNG plot of RSS against shard).

Each run is a real ``simgen render`` (a child process, as a user runs it) of ``--frames``
frames in ``--shards`` shards, for every renderer and worker count asked. A sampler polls the
render process and all its descendants (the workers, multiprocessing's resource tracker)
every 50 ms from ``/proc`` (Linux):

- ``rss_mb``: after shard k (when its file appears), the summed RSS of the process tree, MB
  (for Filament it lands at a random phase of a shard's renderer: open, or just closed);
- ``shard_peak_mb``: the largest summed RSS while shard k was rendered (since shard k-1's file
  appeared), MB: the memory a shard needs, steady from shard to shard when nothing builds up;
- ``growth_mb_per_shard``: the least-squares slope of ``rss_mb`` over the shards after the
  first two (their warm-up: the model build, the first pipelines), MB a shard (target ~0);
- ``peak_mb``: the largest summed RSS any poll saw; ``peak_process_mb``: the largest peak
  (``VmHWM``) of any one process, i.e. what one worker needs;
- ``processes``: how many processes the render started (its backend probes, the workers,
  which Filament replaces every :func:`simgen.render.filament.frames_per_process` frames on
  a lavapipe older than Mesa 25);
- ``seconds``: the run's wall time.

The ceiling of "flat" is a bare renderer that is made once and never freed: the classic
renderer's run is exactly that, so its growth is the floor a run can show on this machine.

Usage: ``python bench/soak.py [--frames 1000] [--shards 100] [--size 96x128]
[--renderers filament,classic] [--workers 1,2] [--plot soak.png]``; a smoke run:
``python bench/soak.py --frames 6 --shards 3 --size 32x48 --renderers classic --workers 1``.
Issue 24's check compares ``peak_mb`` of ``--frames 100 --shards 10`` with that of
``--frames 20 --shards 2`` (``--renderers filament --workers 1``): within 150 MB.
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

import numpy as np

#: Seconds between two polls of the process tree.
POLL_S = 0.05
#: Shards at the start left out of the growth fit (model build, first pipeline compiles).
WARMUP_SHARDS = 2


def _status(pid: int) -> dict[str, int]:
    """``VmRSS`` and ``VmHWM`` (kB) of ``pid``; empty once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            return {k: int(v.split()[0]) for k, v in (ln.split(":", 1) for ln in f)
                    if k in ("VmRSS", "VmHWM")}
    except (OSError, ValueError):
        return {}


def _tree(root: int) -> list[int]:
    """``root`` and all its descendants, from ``/proc/<pid>/task/<tid>/children``."""
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        try:
            for task in os.listdir(f"/proc/{pid}/task"):
                with open(f"/proc/{pid}/task/{task}/children") as f:
                    todo += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def growth_per_shard(rss_mb: list[float]) -> float:
    """Least-squares slope (MB a shard) of RSS over the shards after the warm-up."""
    tail = rss_mb[WARMUP_SHARDS:]
    if len(tail) < 2:
        return 0.0
    return float(np.polyfit(np.arange(len(tail)), tail, 1)[0])


def soak(renderer: str, frames: int, shards: int, height: int, width: int, workers: int,
         out: Path) -> dict:
    """One ``simgen render`` run, sampled; its figures (see the module docstring)."""
    per_shard = -(-frames // shards)
    cmd = [sys.executable, "-m", "simgen", "render", "--frames", str(frames),
           "--frames-per-shard", str(per_shard), "--height", str(height), "--width",
           str(width), "--renderer", renderer, "--workers", str(workers), "--out", str(out),
           "--no-progress"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rss_mb: list[float] = []
    shard_peak_mb: list[float] = []
    peak, window, hwm, seen = 0.0, 0.0, {}, set()
    while True:
        done = proc.poll() is not None
        stats = {pid: _status(pid) for pid in _tree(proc.pid)}
        total = sum(s.get("VmRSS", 0) for s in stats.values()) / 1024
        peak, window = max(peak, total), max(window, total)
        for pid, s in stats.items():
            hwm[pid] = max(hwm.get(pid, 0), s.get("VmHWM", 0) / 1024)
        seen |= {pid for pid in stats if pid != proc.pid}
        finished = len(list(out.glob("shard-*.h5"))) if out.is_dir() else 0
        if finished > len(rss_mb):
            rss_mb += [round(total, 1)] * (finished - len(rss_mb))
            shard_peak_mb += [round(window, 1)] * (finished - len(shard_peak_mb))
            window = total
        if done:
            break
        time.sleep(POLL_S)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"simgen render failed ({proc.returncode}): "
                         f"{proc.stderr.read().strip().splitlines()[-1:]}")
    return {
        "renderer": renderer, "workers": workers, "frames": frames, "shards": shards,
        "frames_per_shard": per_shard, "height": height, "width": width,
        "rss_mb": rss_mb, "shard_peak_mb": shard_peak_mb,
        "growth_mb_per_shard": round(growth_per_shard(rss_mb), 2),
        "peak_mb": round(peak, 1), "peak_process_mb": round(max(hwm.values()), 1),
        "processes": len(seen) + 1, "seconds": round(seconds, 1),
    }


def plot(runs: dict[str, dict], path: Path) -> None:
    """RSS against shard, one line a run, as a small PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=80)
    top = 0.0
    for name, r in runs.items():
        ax.plot(np.arange(1, len(r["rss_mb"]) + 1), r["rss_mb"], marker=".", label=(
            f"{name}: {r['growth_mb_per_shard']:+.1f} MB/shard, peak {r['peak_mb']:.0f} MB"))
        top = max(top, r["peak_mb"])
    ax.set_xlabel("shards written")
    ax.set_ylabel("RSS of the render and its workers (MB)")
    ax.set_ylim(0, 1.4 * top)  # room for the legend above the lines
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    any_run = next(iter(runs.values()))
    ax.set_title(f"simgen render, {any_run['frames']} frames in {any_run['shards']} shards, "
                 f"{any_run['height']} x {any_run['width']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--size {text!r} is not HEIGHTxWIDTH, e.g. 96x128") from None
    return h, w


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--shards", type=int, default=100)
    parser.add_argument("--size", type=_size, default=(96, 128), help="HEIGHTxWIDTH")
    parser.add_argument("--renderers", default="filament,classic")
    parser.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    parser.add_argument("--plot", type=Path, default=Path("soak.png"))
    args = parser.parse_args()
    if not 1 <= args.shards <= args.frames:
        parser.error(f"--shards {args.shards} must lie in 1..--frames ({args.frames})")
    height, width = args.size
    figures: dict = {"cpus": os.cpu_count(), "loadavg_before": round(os.getloadavg()[0], 2),
                     "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for renderer in args.renderers.split(","):
            for workers in (int(w) for w in args.workers.split(",")):
                name = f"{renderer} --workers {workers}"
                run = soak(renderer, args.frames, args.shards, height, width, workers,
                           Path(tmp) / name.replace(" ", ""))
                figures["runs"][name] = run
                print(name, json.dumps({k: v for k, v in run.items()
                                        if k not in ("rss_mb", "shard_peak_mb")}),
                      file=sys.stderr, flush=True)
    figures["loadavg_after"] = round(os.getloadavg()[0], 2)
    plot(figures["runs"], args.plot)
    figures["plot"] = str(args.plot)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
