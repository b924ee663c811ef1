"""Benchmark of the metadata at scale: what reading a dataset of 10,000 shards costs before any
image is read.

A synthetic dataset of ``--shards`` one-frame shards (5 cameras of 8 x 8: the shard count
matters here, not the pixels) is written with the real shard writer, and a small one of
``--base`` shards beside it. On both, in this process:

- ``info``: the full audit of ``simgen info`` (:func:`simgen.core.checks.audit.inspect`);
- ``gate``: the quick gate every reader runs (:func:`simgen.core.checks.gate.check_dataset`);
- ``verify``: the same with ``--verify`` (every shard's sha256);
- ``resume``: ``--resume`` of the complete dataset (:func:`simgen.core.job.complete_dataset`:
  ``dataset.json`` and each shard's recorded settings);
- ``train_start``: the trainer's start to its first sample (open, split, first item).

Each figure is printed beside its linear ceiling, the small dataset's time per shard times the
shard count; ``*_over_linear`` above about 1.5 means the cost grows faster than the count.

Prints the figures, then one JSON object on the last line.

Usage: python bench/metadata.py [--shards 10000] [--base 200] [--tiny]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

# bench/train.py would shadow the trainer package `train` (this folder is sys.path[0])
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from simgen.core.checks.audit import inspect  # noqa: E402
from simgen.core.checks.gate import check_dataset  # noqa: E402
from simgen.core.job import PlannedShard, complete_dataset  # noqa: E402
from simgen.core.shards import read_dataset_json  # noqa: E402

sys.path.append(str(Path(__file__).resolve().parent))  # after the packages: bench/train.py
from synthetic import write_dataset  # noqa: E402

SIZE = (8, 8)


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _train_start(path: Path) -> None:
    from train.config import TrainConfig
    from train.data import open_datasets, split_datasets

    config = TrainConfig(data=(str(path),), val_fraction=0.1, test_fraction=0.1,
                         image_size=SIZE)
    sets = split_datasets(config, open_datasets(config.data))
    sets["train"][0]


def measure(path: Path) -> dict[str, float]:
    """Seconds of each metadata operation on the dataset ``path``."""
    meta = read_dataset_json(path)
    planned = [PlannedShard(s["file"], s["frames"], {"formation": "circle"})
               for s in meta["shards"]]
    out = {
        "info": _timed(lambda: inspect(path)),
        "gate": _timed(lambda: check_dataset(path)),
        "verify": _timed(lambda: check_dataset(path, verify=True)),
        "resume": _timed(lambda: complete_dataset(path, planned)),
        "train_start": _timed(lambda: _train_start(path)),
    }
    report = inspect(path)
    assert report.valid, report.format()
    assert complete_dataset(path, planned) is not None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shards", type=int, default=10_000, help="shards of the large dataset")
    parser.add_argument("--base", type=int, default=200, help="shards of the small dataset")
    parser.add_argument("--tiny", action="store_true", help="40 and 10 shards (a smoke run)")
    args = parser.parse_args()
    if args.tiny:
        args.shards, args.base = 40, 10
    rng = np.random.default_rng(0)
    figures: dict[str, float | int] = {"shards": args.shards, "base_shards": args.base}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        large = write_dataset(root / "large", args.shards, rng, size=SIZE, frames_per_shard=1)
        figures["write_s"] = round(time.perf_counter() - t0, 2)
        small = write_dataset(root / "small", args.base, rng, size=SIZE, frames_per_shard=1)
        _train_start(small)  # imports torch and the trainer once, outside the timings
        base = measure(small)
        big = measure(large)
        for name, seconds in big.items():
            linear = base[name] / args.base * args.shards
            figures[f"{name}_s"] = round(seconds, 3)
            figures[f"{name}_linear_s"] = round(linear, 3)
            figures[f"{name}_over_linear"] = round(seconds / linear, 2) if linear else None
            figures[f"{name}_ms_per_shard"] = round(1e3 * seconds / args.shards, 3)
            print(f"{name:12s} {seconds:8.2f} s for {args.shards} shards "
                  f"({1e3 * seconds / args.shards:.2f} ms a shard); linear from "
                  f"{args.base} shards: {linear:8.2f} s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
