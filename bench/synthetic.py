"""Synthetic shards for the trainer's benchmarks (bench/train.py, bench/levers.py --tiny).

Written with :class:`simgen.core.shards.ShardWriter`, so they are schema-correct; smooth colour
patterns (gzip is quick), a plane's depth and banded classes: data to time a trainer on, not
to learn from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simgen import __version__
from simgen.core.conventions import CLASS_NAMES, intrinsics
from simgen.core.shards import ShardWriter, shard_name, write_dataset_json

HEIGHT, WIDTH, CAMERAS = 128, 160, 5
FRAMES_PER_SHARD = 10


def write_dataset(out: Path, frames: int, rng: np.random.Generator,
                  size: tuple[int, int] = (HEIGHT, WIDTH),
                  frames_per_shard: int = FRAMES_PER_SHARD) -> Path:
    """Synthetic shards of (H, W) = ``size`` (default 128 x 160): smooth colour patterns,
    plane depth, banded classes."""
    height, width = size
    out.mkdir(parents=True, exist_ok=True)
    K = np.repeat(intrinsics(60.0, height, width)[None], CAMERAS, axis=0)
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    attrs = {"formation": "circle", "num_cameras": CAMERAS, "height": height, "width": width,
             "fovy_deg": 60.0, "seed": 0, "class_names": list(CLASS_NAMES),
             "scene": {"synthetic": True}, "simgen_version": __version__,
             "mujoco_version": "none"}
    shards = []
    for s in range(-(-frames // frames_per_shard)):
        n = min(frames_per_shard, frames - s * frames_per_shard)
        path = out / shard_name(s)
        with ShardWriter(path, n, K, height, width, {**attrs, "shard_index": s}) as w:
            for f in range(n):
                phase = rng.uniform(0, 2 * np.pi, size=(CAMERAS, 1, 1, 3)).astype(np.float32)
                wave = np.sin(u[None, ..., None] / 9.0 + v[None, ..., None] / 13.0 + phase)
                rgb = (127 + 100 * wave).astype(np.uint8)  # (N, H, W, 3)
                depth = np.broadcast_to(5.0 + v / 8.0, (CAMERAS, height, width))
                depth = np.ascontiguousarray(depth, dtype=np.float32)
                seg = np.broadcast_to((v // 12 % len(CLASS_NAMES)).astype(np.uint8),
                                      (CAMERAS, height, width)).copy()
                depth = np.where(seg == 0, np.float32(0), depth)  # sky: 0 = invalid, as rendered
                pose = np.tile(np.eye(4), (CAMERAS, 1, 1))
                pose[:, :3, 3] = rng.normal(scale=5.0, size=(CAMERAS, 3))
                g = s * frames_per_shard + f
                w.add_frame(rgb, depth, seg, pose, time=g / 10.0, frame=g)
            sha = w.finalize()
        shards.append({"file": path.name, "frames": n, "sha256": sha})
    meta = {"formation": "circle", "seed": 0, "num_cameras": CAMERAS, "height": height,
            "width": width, "class_names": list(CLASS_NAMES)}
    write_dataset_json(out, meta, shards)
    return out
