"""The recipe levers, A/B: short training runs that differ in one lever, a few seeds each.

Each arm is a set of ``simgen train`` flags; every run trains the same model for the same
number of optimiser steps on the same data and is then tested on the same frames: the test
split of the first ``--data`` (``evaluate(..., split="test")``, clean cameras), so an arm that
trains on more data (``5x-frames``: the first dataset and the ``--more`` datasets, e.g. other
harbour seeds) is still judged on the frames every other arm is. Prints one line per run and
per arm (mean ± std over seeds of test mIoU and Abs Rel, seconds per step); the last line is
one JSON object.

Arms (``--arms``, each against the one before it in the ablation ``ref skip class-weights
5x-frames``; ``seg-head`` and ``init`` are against ``skip``):

==============  ==========================================================================
ref             ``--decoder paper`` (the paper's decoder), plain cross entropy
skip            ``--decoder skip``
class-weights   ``skip`` + ``--class-weights sqrt-inv``
5x-frames       ``class-weights`` + the ``--more`` datasets trained on too
seg-head        ``skip`` + ``--seg-head separate``
init            ``skip`` + ``--init`` the checkpoint of the ``skip`` run of the same seed on
                ``--init-data`` (another render), trained as long
noisy           ``skip`` + the ``--more`` datasets (e.g. the same frames with noisy cameras):
                with ``skip`` and ``--models baseline mp-pose``, the 2 x 2 control (clean
                or clean plus noisy training, each model; tested on the clean test split)
==============  ==========================================================================

Usage: ``python bench/levers.py --data D [--more D2 ...] [--arms ref skip] [--seeds 0 1 2]
[--steps 300] [--batch-size 2] [--models baseline] [--device cpu]``; ``--tiny`` runs it on
a synthetic dataset in seconds (CI).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder is sys.path[0] and "import train" would find
# bench/train.py instead of the trainer package: put the checkout's root there instead.
_BENCH = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(_BENCH)
sys.path[:] = [REPO] + [p for p in sys.path if os.path.abspath(p or ".") != _BENCH] + [_BENCH]

ARMS: dict[str, dict] = {
    "ref": {"decoder": "paper"},
    "skip": {"decoder": "skip"},
    "class-weights": {"decoder": "skip", "class_weights": "sqrt-inv"},
    "5x-frames": {"decoder": "skip", "class_weights": "sqrt-inv", "more": True},
    "seg-head": {"decoder": "skip", "seg_head": "separate"},
    "init": {"decoder": "skip", "init": True},
    "noisy": {"decoder": "skip", "more": True},
}
#: Which arm each is measured against.
AGAINST: dict[str, str] = {"skip": "ref", "class-weights": "skip", "5x-frames": "class-weights",
                           "seg-head": "skip", "init": "skip", "noisy": "skip"}


def schedule(data: list[str], args: argparse.Namespace) -> tuple[int, int]:
    """(epochs, steps per epoch) giving at least ``--steps`` steps, validating every
    ``--epoch-steps`` or every pass over the training split, whichever is shorter."""
    from train.data import FrameDataset, open_datasets

    frames = len(FrameDataset(open_datasets(data), "train"))
    per_epoch = max(1, min(args.epoch_steps, -(-frames // args.batch_size)))
    return -(-args.steps // per_epoch), per_epoch


def common(args: argparse.Namespace, model: str, data: list[str], seed: int,
           out: Path) -> dict:
    """The settings every run shares."""
    epochs, per_epoch = schedule(data, args)
    return dict(
        data=tuple(data), model=model, task="both", workers=args.workers, out=str(out),
        epochs=epochs,
        steps_per_epoch=per_epoch, batch_size=args.batch_size, lr=args.lr, seed=seed,
        schedule="cosine", warmup_steps=min(50, args.steps // 4), select="val_miou",
        device=args.device, progress=False, force=True, width_mult=args.width_mult,
        feature_channels=args.feature_channels, decoder_channels=tuple(args.decoder_channels),
        precision=args.precision)


def run_arm(model: str, arm: str, seed: int, args: argparse.Namespace, work: Path) -> dict:
    """Train one arm with one seed and test it; its figures."""
    from train.api import TrainConfig, evaluate, train

    lever = dict(ARMS[arm])
    data = [str(d) for d in args.data]
    if lever.pop("more", False):
        data += [str(d) for d in args.more]
    init = None
    if lever.pop("init", False):
        init = run_init(model, seed, args, work)
    config = TrainConfig(**common(args, model, data, seed, work / f"{model}-{arm}-{seed}"),
                         init=init, **lever)
    t0 = time.perf_counter()
    run = train(config)
    seconds = time.perf_counter() - t0
    res = evaluate(run / "best.pt", [args.data[0]], split="test", device=args.device)
    return {"model": model, "arm": arm, "seed": seed, "test_miou": res["miou"],
            "test_abs_rel": res["abs_rel"],
            "seconds_per_step": seconds / (config.epochs * config.steps_per_epoch)}


def run_init(model: str, seed: int, args: argparse.Namespace, work: Path) -> str:
    """The ``skip`` run on ``--init-data`` whose checkpoint the ``init`` arm starts from."""
    from train.api import TrainConfig, train

    if not args.init_data:
        sys.exit("levers.py: --arms init needs --init-data DIR (another render)")
    config = TrainConfig(**common(args, model, [str(args.init_data)], seed,
                                  work / f"init-source-{model}-{seed}"), decoder="skip")
    return str(train(config) / "last.pt")


def summary(runs: list[dict], model: str, arm: str) -> dict:
    """Mean and std (over seeds) of an arm's figures."""
    mine = [r for r in runs if r["arm"] == arm and r["model"] == model]
    out = {"model": model, "arm": arm, "seeds": [r["seed"] for r in mine]}
    for key in ("test_miou", "test_abs_rel", "seconds_per_step"):
        values = [r[key] for r in mine if r[key] is not None]
        out[key] = statistics.fmean(values) if values else None
        out[key + "_std"] = statistics.stdev(values) if len(values) > 1 else 0.0
    return out


def tiny_dataset(root: Path, seed: int = 0) -> Path:
    """A synthetic dataset of 10 frames at 32 x 40 in 5 shards (the CI smoke run)."""
    import numpy as np
    from synthetic import write_dataset

    return write_dataset(root, 10, np.random.default_rng(seed), (32, 40), frames_per_shard=2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, action="append", default=[],
                        help="dataset trained on; the first one's test split is the test")
    parser.add_argument("--more", type=Path, action="append", default=[],
                        help="datasets the 5x-frames arm also trains on")
    parser.add_argument("--init-data", type=Path, default=None,
                        help="another render, for the init arm's source run")
    parser.add_argument("--arms", nargs="+", default=["ref", "skip", "class-weights"],
                        choices=tuple(ARMS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--epoch-steps", type=int, default=50,
                        help="steps between validations (best.pt by val mIoU)")
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--models", nargs="+", default=["baseline"])
    parser.add_argument("--workers", type=int, default=0, help="DataLoader workers")
    parser.add_argument("--width-mult", type=float, default=0.35)
    parser.add_argument("--feature-channels", type=int, default=128)
    parser.add_argument("--decoder-channels", type=int, nargs=5, default=[64, 32, 16, 16, 8])
    parser.add_argument("--precision", default="fp32", choices=("fp32", "bf16"))
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    parser.add_argument("--out", type=Path, default=None, help="keep the runs here")
    parser.add_argument("--tiny", action="store_true",
                        help="synthetic 32x40 data, tiny network, 2 steps: seconds (CI)")
    args = parser.parse_args()
    if args.tiny:
        args.steps, args.epoch_steps, args.seeds = 2, 1, args.seeds[:2]
        args.width_mult, args.feature_channels, args.decoder_channels = 0.25, 16, [8] * 5
        args.batch_size = 1
    if not args.data and not args.tiny:
        parser.error("--data DIR is required (or --tiny)")
    if "5x-frames" in args.arms and not args.more and not args.tiny:
        parser.error("the 5x-frames arm needs --more DIR (repeat it)")
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory(prefix="bench-levers-") as tmp:
        work = args.out or Path(tmp)
        if args.tiny:
            args.data = [tiny_dataset(Path(tmp) / "data")]
            args.more = args.more or [tiny_dataset(Path(tmp) / "more", seed=1)]
            args.init_data = args.init_data or args.data[0]
        runs = []
        for model, arm, seed in itertools.product(args.models, args.arms, args.seeds):
            r = run_arm(model, arm, seed, args, work)
            runs.append(r)
            print(f"{model} {arm:>14} seed {seed}: test mIoU {r['test_miou']:.4f}  Abs Rel "
                      f"{r['test_abs_rel']:.4f}  {r['seconds_per_step']:.3f} s/step",
                      file=sys.stderr, flush=True)
    arms = [summary(runs, m, arm) for m in args.models for arm in args.arms]
    for a in arms:
        base = next((b for b in arms if b["arm"] == AGAINST.get(a["arm"])
                     and b["model"] == a["model"]), None)
        delta = (f"  (vs {base['arm']}: {a['test_miou'] - base['test_miou']:+.4f})"
                 if base and a["test_miou"] is not None and base["test_miou"] is not None
                 else "")
        print(f"{a['model']} {a['arm']:>14}: test mIoU {a['test_miou']:.4f} ± "
              f"{a['test_miou_std']:.4f}  Abs Rel {a['test_abs_rel']:.4f} ± "
              f"{a['test_abs_rel_std']:.4f}{delta}",
              file=sys.stderr)
    print(json.dumps({"device": args.device, "models": args.models, "steps": args.steps,
                      "batch_size": args.batch_size, "arms": arms, "runs": runs}))


if __name__ == "__main__":
    main()
