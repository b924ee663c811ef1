"""Trainer throughput and memory on this CPU: prints figures, the last line one JSON object.

Measures, for ``mp-pose`` (both tasks) at 128 x 160 with 5 robots, by default at the default
experiment scale (width 0.5, C = 256, batch 4):

- ``train_samples_per_s``: frames (each of all robots) per second of ``train.api.train``
  through data loading, forward, loss, backward and Adam, from the second epoch (warm);
- ``bare_samples_per_s``: the same model, batch, threads and precision in a bare loop in the
  same process: one batch already in memory, forward, the sum of the outputs' means as the
  loss, backward, Adam; the best of channels-last and contiguous layouts (the trainer's
  ``--memory-format`` is then measured against the faster one), each measured before and
  after the trainer, the faster of the two: on a shared CPU the other was disturbed
  (``bare_spread`` says by how much they differ; figures with a spread over 0.1 are noise);
  ``bare_loss_samples_per_s`` the same with the trainer's loss instead;
  ``trainer_to_bare`` = train / bare (target at least 0.9);
- ``eval_samples_per_s``: frames per second of ``train.api.evaluate`` (reading, forward, loss,
  metrics), beside ``bare_eval_samples_per_s``, the forward pass alone on one batch held in
  memory (its ceiling), and their ratio ``eval_to_bare``; each the faster of two alternated
  measurements;
- ``data_wait_share``: share of training step time spent waiting for the DataLoader
  (``--workers 0``, the trainer's default, by default here: on a 2-core CPU two worker
  processes oversubscribe the cores that torch's two threads compute on, 2.8 against 10.6
  samples/s);
- ``loader_samples_per_s``: with ``--loader-workers`` (e.g. ``0 1 2 4 8``), frames per second
  the trainer's DataLoader (:func:`train.loop.make_loader`: the same dataset, resize and
  batches, pinned memory on CUDA) delivers from the dataset's gzip HDF5 shards with that many
  worker processes, nothing else running (every frame once after one warm batch), beside
  ``bare_samples_per_s``, the step rate it must feed: ``loader_to_step`` below 1 means the
  loader bounds training;
- with ``--paired N`` (and ``--data DIR``, real shards: the way a user trains), N pairs in
  one process on one network, optimiser and loader (:func:`train.loop.train_one_epoch`, the
  trainer's own epoch, ``--steps`` steps), each epoch between two 12-step bare loops of the
  same network: ``paired_trainer_to_bare`` is the median of the N ratios, each against the
  mean of its two neighbouring bare loops, so a drift of the host's speed cancels; and where a
  step's time goes: ``step_ms`` (forward, the loss's forward, backward with the loss's, Adam;
  medians over 10 steps on one batch) and ``read_batch_ms``, the trainer's reading of one
  batch on one thread (what its prefetch thread does beside the step);
- ``peak_rss_mb``: peak resident memory of the training process (and of its largest worker) for
  a dataset and for one 4x larger, same number of steps (target: within 10% with
  ``--cache-mb 0``; with the trainer's frame cache, the default, the larger run also holds the
  frames it keeps, up to ``--cache-mb``).

The datasets are synthetic shards written with :class:`simgen.core.shards.ShardWriter` (smooth
patterns, so gzip is quick), or ``--data DIR`` for the throughput figures on real renders.
Each training measurement runs in a fresh process so peak memory is its own.

Usage: ``python bench/train.py [--data DIR] [--frames 40] [--steps 10] [--batch-size 4]
[--precision fp32|bf16] [--memory-format channels_last|contiguous] [--workers 0]
[--decoder paper|skip] [--cache-mb MB]``; ``--tiny`` runs every part on 32 x 40 images in
seconds (CI).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder is sys.path[0] and "import train" would find this file
# (bench/train.py) instead of the trainer package: put the checkout's root there instead.
_BENCH = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(_BENCH)
sys.path[:] = [REPO] + [p for p in sys.path if os.path.abspath(p or ".") != _BENCH] + [_BENCH]

import numpy as np  # noqa: E402
from synthetic import CAMERAS, HEIGHT, WIDTH, write_dataset  # noqa: E402

#: Memory is compared between a dataset and one this many times larger.
SCALE = 4


def _config(args: argparse.Namespace):
    from train.api import TrainConfig

    return TrainConfig(
        data=(args.data,), model="mp-pose", task="both", out=args.out, epochs=2,
        batch_size=args.batch_size, workers=args.workers, steps_per_epoch=args.steps,
        val_fraction=0.0, test_fraction=0.0, device=args.device, progress=False, force=True,
        resize=tuple(args.size), width_mult=args.width_mult,
        feature_channels=args.feature_channels, precision=args.precision,
        memory_format=args.memory_format, decoder=args.decoder,
        decoder_channels=tuple(args.decoder_channels), cache_mb=args.cache_mb,
    )


def train_steps(net, optimizer, batch: dict, config, device, steps: int,
                same_loss: bool = False) -> float:
    """Samples/s of ``steps`` forward + backward + Adam steps on one batch held in memory, the
    loss the sum of the outputs' means (``same_loss``: the trainer's loss)."""
    import torch

    from train.loop import forward, loss_of

    t0 = time.perf_counter()
    for _ in range(steps):
        out = forward(net, batch, device, config.precision)
        loss = loss_of(out, batch, config) if same_loss else sum(
            v.float().mean() for v in out.values())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return steps * config.batch_size / (time.perf_counter() - t0)


def bare_loop(config, steps: int, same_loss: bool = False) -> float:
    """Samples/s of forward + backward + Adam on one batch held in memory (no loader, no
    bookkeeping): the ceiling the trainer is measured against."""
    import torch
    from torch.utils.data import default_collate

    from train.data import FrameDataset
    from train.device import memory_format, resolve_device
    from train.loop import TRAIN_KEYS, complete_config
    from train.models import build_model

    config, specs = complete_config(config)
    data = FrameDataset(specs, "train", config.val_fraction, config.test_fraction,
                        size=config.image_size)
    batch = default_collate([data[i] for i in range(config.batch_size)])
    device = resolve_device(config.device)
    batch = {k: batch[k].to(device) for k in TRAIN_KEYS}
    data.close()
    torch.manual_seed(config.seed)
    model = build_model(config).to(device, memory_format=memory_format(config.memory_format))
    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    train_steps(model, optimizer, batch, config, device, 2, same_loss)  # warm
    return train_steps(model, optimizer, batch, config, device, steps, same_loss)


def bare_eval(checkpoint: Path, data: Path, batch_size: int, device: str, frames: int) -> float:
    """Frames/s of the checkpoint's forward pass on one batch held in memory, as many frames
    as ``evaluate`` scored (no reading, no metrics, no loss): evaluation's ceiling."""
    import math

    import torch
    from torch.utils.data import default_collate

    from train.checkpoint import open_checkpoint
    from train.device import inference_precision
    from train.loop import EVAL_KEYS, forward, to_device

    run = open_checkpoint(checkpoint, [data], "all", device)
    precision = inference_precision(run.config.precision, run.device)
    batch = default_collate([run.dataset[i] for i in range(batch_size)])
    batch = to_device(batch, run.device, EVAL_KEYS)
    run.dataset.close()
    run.model.eval()
    steps = math.ceil(frames / batch_size)
    with torch.no_grad():
        forward(run.model, batch, run.device, precision)  # warm
        t0 = time.perf_counter()
        for _ in range(steps):
            forward(run.model, batch, run.device, precision)
        if run.device.type == "cuda":
            torch.cuda.synchronize()
    return steps * batch_size / (time.perf_counter() - t0)


def loader_rate(config, workers: int, frames: int) -> float:
    """Frames/s the trainer's DataLoader delivers with ``workers`` processes (after one warm
    batch: the workers' start and the first shard's open stay out of it)."""

    from train.data import FrameDataset
    from train.device import resolve_device
    from train.loop import complete_config, make_loader

    config, specs = complete_config(config)
    data = FrameDataset(specs, "train", config.val_fraction, config.test_fraction,
                        size=config.image_size)
    device = resolve_device(config.device)
    loader = make_loader(data, config.batch_size, workers, device)
    n, t0 = 0, None
    for _ in range(max(1, -(-frames // len(data)))):  # whole passes, at least `frames` frames
        for batch in loader:
            if t0 is None:  # the warm batch
                t0 = time.perf_counter()
                continue
            n += len(batch["image"])
    seconds = time.perf_counter() - t0
    del loader
    data.close()
    return n / seconds


def paired(config, pairs: int, steps: int) -> dict:
    """``pairs`` trainer epochs of ``steps`` steps, each between two bare loops of the same
    network and optimiser (module docstring, ``--paired``), and a step's parts."""
    import statistics

    import torch
    from tqdm import tqdm

    from train.device import resolve_device
    from train.loop import (
        TRAIN_KEYS,
        build_parts,
        complete_config,
        forward,
        get_data,
        loss_of,
        train_one_epoch,
    )

    config, specs = complete_config(config)
    device = resolve_device(config.device)
    data = get_data(config, specs, 0, 1, device)
    parts = build_parts(config, data, Path(config.out), 1, device)
    batch = {k: v.to(device) for k, v in next(iter(data.loader)).items() if k in TRAIN_KEYS}
    net, optimizer = parts.net, parts.optimizer

    def step(times: dict | None = None) -> None:
        marks = [time.perf_counter()]
        out = forward(net, batch, device, config.precision)
        marks.append(time.perf_counter())
        loss = loss_of(out, batch, config)
        marks.append(time.perf_counter())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        marks.append(time.perf_counter())
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        marks.append(time.perf_counter())
        if times is not None:
            for k, a, b in zip(times, marks, marks[1:], strict=False):
                times[k].append(1e3 * (b - a))

    def bare(n: int) -> float:
        return train_steps(net, optimizer, batch, config, device, n)

    bare(2)  # warm
    ratios = []
    for epoch in range(1, pairs + 1):
        data.sampler.set_epoch(epoch)
        before = bare(12)
        stats = train_one_epoch(net, data.loader, optimizer, parts.scaler, config, device,
                                epoch, min(steps, data.steps), 1, tqdm(disable=True), "")
        after = bare(12)
        ratios.append(stats.frames / stats.seconds / ((before + after) / 2))
    times: dict[str, list[float]] = {"forward": [], "loss": [], "backward": [], "adam": []}
    for _ in range(10):
        step(times)
    # the reading of a batch as the prefetch thread does it: one intra-op thread
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    it, reads = iter(data.loader), []
    for _ in range(min(8, len(data.loader))):
        t0 = time.perf_counter()
        next(it)
        reads.append(1e3 * (time.perf_counter() - t0))
    torch.set_num_threads(threads)
    data.train_set.close()
    return {"paired_trainer_to_bare": statistics.median(ratios), "paired_ratios": ratios,
            "step_ms": {k: statistics.median(v) for k, v in times.items()},
            "read_batch_ms": statistics.median(reads)}


def child(args: argparse.Namespace) -> None:
    """One training run in this process, between two bare loops of the same work; prints
    their figures and peak memory as JSON."""
    import torch

    from train.api import train

    if args.threads:
        torch.set_num_threads(args.threads)
    config = _config(args)
    layouts = ("channels_last", "contiguous")
    bare = {m: [bare_loop(config.replace(memory_format=m), args.steps)] for m in layouts}
    bare_loss = bare_loop(config, args.steps, same_loss=True)
    run = train(config)
    for m in layouts:
        bare[m].append(bare_loop(config.replace(memory_format=m), args.steps))
    best = max(layouts, key=lambda m: max(bare[m]))
    loader = {str(w): loader_rate(config, w, args.loader_frames) for w in args.loader_workers}
    last = json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])
    pairs = paired(config.replace(out=str(Path(args.out) / "paired"), force=True), args.paired,
                   args.steps) if args.paired else {}
    print(json.dumps({
        **pairs,
        "train_samples_per_s": last["train_samples_per_s"],
        "bare_samples_per_s": max(bare[best]),
        "bare_layout": best,
        "bare_by_layout": {m: max(v) for m, v in bare.items()},
        "bare_spread": abs(bare[best][0] - bare[best][1]) / max(bare[best]),
        "bare_loss_samples_per_s": bare_loss,
        "loader_samples_per_s": loader,
        "data_wait_share": last["data_wait_share"],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "worker_peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    }))


def run_child(data: Path, out: Path, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--child", "--data", str(data), "--out", str(out),
           "--steps", str(args.steps), "--batch-size", str(args.batch_size),
           "--workers", str(args.workers), "--threads", str(args.threads),
           "--width-mult", str(args.width_mult), "--precision", args.precision,
           "--memory-format", args.memory_format, "--device", args.device,
           "--decoder", args.decoder, "--cache-mb", str(args.cache_mb),
           "--decoder-channels", *map(str, args.decoder_channels),
           "--size", str(args.size[0]), str(args.size[1])]
    if args.feature_channels:
        cmd += ["--feature-channels", str(args.feature_channels)]
    if args.paired:
        cmd += ["--paired", str(args.paired)]
    if args.loader_workers:
        cmd += ["--loader-frames", str(args.loader_frames), "--loader-workers",
                *map(str, args.loader_workers)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([REPO, os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if done.returncode:
        sys.exit(f"bench child failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="real dataset for the throughput figures")
    parser.add_argument("--frames", type=int, default=40, help="frames of the smaller dataset")
    parser.add_argument("--steps", type=int, default=10, help="training steps per epoch")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--width-mult", type=float, default=0.5)
    parser.add_argument("--feature-channels", type=int, default=256)
    parser.add_argument("--precision", default="fp32", choices=("fp32", "bf16", "fp16"))
    parser.add_argument("--memory-format", default="channels_last",
                        choices=("channels_last", "contiguous"))
    parser.add_argument("--no-memory", action="store_true",
                        help="skip the 4x dataset (throughput only)")
    parser.add_argument("--threads", type=int, default=0,
                        help="torch intra-op threads (0 = torch's default, one per core)")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--size", type=int, nargs=2, default=(HEIGHT, WIDTH), metavar=("H", "W"),
                        help="image size of the synthetic data and the network")
    parser.add_argument("--decoder", default="skip", choices=("paper", "skip"))
    parser.add_argument("--decoder-channels", type=int, nargs=5, default=[128, 64, 32, 16, 16],
                        help="widths of the 5 decoder stages (the default scale's)")
    parser.add_argument("--cache-mb", type=int, default=None,
                        help="the trainer's --cache-mb (default: the trainer's)")
    parser.add_argument("--loader-workers", type=int, nargs="*", default=[],
                        help="also the DataLoader's frames/s alone with these worker counts")
    parser.add_argument("--loader-frames", type=int, default=64,
                        help="frames each loader measurement reads (whole passes)")
    parser.add_argument("--paired", type=int, default=0, metavar="N",
                        help="also N trainer epochs each between two bare loops, and a step's "
                             "parts (module docstring)")
    parser.add_argument("--tiny", action="store_true",
                        help="8 frames at 32 x 40, a tiny network, 2 steps: seconds (CI)")
    parser.add_argument("--out", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.tiny:
        args.frames, args.steps, args.batch_size, args.size = 8, 2, 2, [32, 40]
        args.width_mult, args.feature_channels, args.decoder_channels = 0.25, 16, [8] * 5
        args.paired = args.paired or 2
    if args.cache_mb is None:
        from train.config import TrainConfig

        args.cache_mb = TrainConfig.cache_mb
    size = tuple(args.size)
    if args.child:
        child(args)
        return

    import torch

    from train.api import evaluate

    if args.threads:
        torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="bench-train-") as tmp:
        tmp = Path(tmp)
        small = write_dataset(tmp / "small", args.frames, rng, size)
        large = write_dataset(tmp / "large", SCALE * args.frames, rng, size)
        data = Path(args.data) if args.data else small
        print(f"datasets: {args.frames} and {SCALE * args.frames} frames, "
              f"{size[0]}x{size[1]}, {CAMERAS} cameras", file=sys.stderr)
        fig = run_child(data, tmp / "run-small", args)
        big = fig if args.no_memory else run_child(large, tmp / "run-large", args)
        # evaluation and its bare loop alternated, twice: the faster of each
        eval_rates, bare_eval_rates = [], []
        for _ in range(2):
            t0 = time.perf_counter()
            result = evaluate(tmp / "run-small" / "last.pt", [data], device=args.device,
                              batch_size=args.batch_size)
            eval_rates.append(result["frames"] / (time.perf_counter() - t0))
            bare_eval_rates.append(bare_eval(tmp / "run-small" / "last.pt", data,
                                             args.batch_size, args.device, result["frames"]))
        eval_rate, bare_eval_rate = max(eval_rates), max(bare_eval_rates)
    report = {
        "device": args.device if args.device == "cpu" else torch.cuda.get_device_name(0),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "model": "mp-pose", "task": "both", "image_size": list(size), "robots": CAMERAS,
        "batch_size": args.batch_size, "workers": args.workers,
        "width_mult": args.width_mult, "feature_channels": args.feature_channels,
        "decoder": args.decoder, "decoder_channels": args.decoder_channels,
        "precision": args.precision, "memory_format": args.memory_format,
        "cache_mb": args.cache_mb,
        "data": "real" if args.data else "synthetic",
        "train_samples_per_s": round(fig["train_samples_per_s"], 3),
        "bare_samples_per_s": round(fig["bare_samples_per_s"], 3),
        "bare_layout": fig["bare_layout"],
        "bare_by_layout": {k: round(v, 3) for k, v in fig["bare_by_layout"].items()},
        "bare_loss_samples_per_s": round(fig["bare_loss_samples_per_s"], 3),
        "trainer_to_bare": round(fig["train_samples_per_s"] / fig["bare_samples_per_s"], 3),
        "bare_spread": round(fig["bare_spread"], 3),
        "eval_samples_per_s": round(eval_rate, 3),
        "bare_eval_samples_per_s": round(bare_eval_rate, 3),
        "eval_to_bare": round(eval_rate / bare_eval_rate, 3),
        "data_wait_share": round(fig["data_wait_share"], 4),
        "loader_samples_per_s": {k: round(v, 2) for k, v in fig["loader_samples_per_s"].items()},
        "loader_to_step": {k: round(v / fig["bare_samples_per_s"], 2)
                           for k, v in fig["loader_samples_per_s"].items()},
        **({"paired_trainer_to_bare": round(fig["paired_trainer_to_bare"], 3),
            "paired_ratios": [round(r, 3) for r in fig["paired_ratios"]],
            "step_ms": {k: round(v, 1) for k, v in fig["step_ms"].items()},
            "read_batch_ms": round(fig["read_batch_ms"], 1)} if args.paired else {}),
        "peak_rss_mb": {"1x": round(fig["peak_rss_mb"], 1),
                        f"{SCALE}x": round(big["peak_rss_mb"], 1)},
        "worker_peak_rss_mb": {"1x": round(fig["worker_peak_rss_mb"], 1),
                               f"{SCALE}x": round(big["worker_peak_rss_mb"], 1)},
        "peak_rss_ratio": round(big["peak_rss_mb"] / fig["peak_rss_mb"], 4),
    }
    for k, v in report.items():
        print(f"{k:>22}: {v}", file=sys.stderr)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
