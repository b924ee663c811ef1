"""``simgen train`` and ``simgen evaluate`` (also ``python -m train``): flags -> train.api.

No torch at import time: ``simgen``'s CLI imports this module to build its parser; torch loads
inside :func:`train_main` and :func:`evaluate_main`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from simgen.errors import UsageError
from train.config import DEFAULT_DECODER_CHANNELS, DEVICES, MODELS, TASKS, TrainConfig


def _channels(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers") from None


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen train``."""
    d = TrainConfig.__dataclass_fields__
    parser.add_argument("--data", action="append", required=True, metavar="DIR",
                        help="dataset directory; repeat to train on several together")
    parser.add_argument("--model", default=d["model"].default, metavar="|".join(MODELS),
                        help="network")
    parser.add_argument("--task", default=d["task"].default, metavar="|".join(TASKS),
                        help="depth, segmentation, or both heads on one decoder")
    parser.add_argument("--out", default=None,
                        help="run folder (default runs/MODEL-TASK)")
    parser.add_argument("--epochs", type=int, default=d["epochs"].default)
    parser.add_argument("--batch-size", type=int, default=d["batch_size"].default,
                        help="frames (each with all N robots) per step, per process")
    parser.add_argument("--lr", type=float, default=d["lr"].default, help="Adam learning rate")
    parser.add_argument("--weight-decay", type=float, default=d["weight_decay"].default)
    parser.add_argument("--seed", type=int, default=d["seed"].default)
    parser.add_argument("--workers", type=int, default=d["workers"].default,
                        help="DataLoader worker processes")
    parser.add_argument("--device", default="auto", metavar="|".join(DEVICES))
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    parser.add_argument("--force", action="store_true", help="overwrite an existing run folder")
    g = parser.add_argument_group("model")
    g.add_argument("--width-mult", type=float, default=d["width_mult"].default,
                   help="MobileNetV2 width multiplier (1.0 = ImageNet model)")
    g.add_argument("--feature-channels", type=int, default=None,
                   help="node feature channels C (default 1280 * max(1, width-mult))")
    g.add_argument("--encoder-weights", default=None, metavar="FILE",
                   help="torchvision mobilenet_v2 state dict to start the encoder from")
    g.add_argument("--levels", type=int, default=d["levels"].default,
                   help="message-passing levels L")
    g.add_argument("--heads", type=int, default=d["heads"].default,
                   help="attention heads D (mp-att)")
    g.add_argument("--film-hidden", type=int, default=d["film_hidden"].default,
                   help="hidden width of the FiLM network (mp-pose)")
    g.add_argument("--comm-range", type=float, default=None, metavar="METRES",
                   help="keep only edges between robots closer than this (default: all)")
    g.add_argument("--decoder-channels", type=_channels,
                   default=",".join(map(str, DEFAULT_DECODER_CHANNELS)),
                   help="widths of the 5 transposed-conv stages")
    g.add_argument("--depth-scale", type=float, default=d["depth_scale"].default,
                   help="metres; depth head outputs depth-scale * softplus(x)")
    g = parser.add_argument_group("loss and data")
    g.add_argument("--smooth-weight", type=float, default=d["smooth_weight"].default,
                   help="alpha of the edge-aware smoothness term")
    g.add_argument("--resize", type=int, nargs=2, default=None, metavar=("H", "W"))
    g.add_argument("--val-fraction", type=float, default=d["val_fraction"].default,
                   help="share of shards held out for validation")
    g.add_argument("--test-fraction", type=float, default=d["test_fraction"].default,
                   help="share of shards held out for testing")
    g.add_argument("--steps-per-epoch", type=int, default=None,
                   help="cap on training steps per epoch")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` the flags describe (validated)."""
    channels = args.decoder_channels
    if isinstance(channels, str):
        channels = _channels(channels)
    return TrainConfig(
        data=tuple(args.data), model=args.model, task=args.task, out=args.out,
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
        weight_decay=args.weight_decay, seed=args.seed, workers=args.workers,
        device=args.device, resume=args.resume, force=args.force, width_mult=args.width_mult,
        feature_channels=args.feature_channels, encoder_weights=args.encoder_weights,
        levels=args.levels, heads=args.heads, film_hidden=args.film_hidden,
        comm_range=args.comm_range, decoder_channels=channels, smooth_weight=args.smooth_weight,
        depth_scale=args.depth_scale, resize=tuple(args.resize) if args.resize else None,
        val_fraction=args.val_fraction, test_fraction=args.test_fraction,
        steps_per_epoch=args.steps_per_epoch, progress=not args.no_progress,
    )


def train_main(args: argparse.Namespace) -> int:
    """Run ``simgen train``; returns the exit status."""
    config = config_from_args(args)
    if config.encoder_weights and not Path(config.encoder_weights).is_file():
        raise UsageError(f"--encoder-weights {config.encoder_weights}: no such file")
    from train.api import train

    train(config)
    return 0


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen evaluate``."""
    parser.add_argument("--checkpoint", required=True, help="best.pt or last.pt of a run")
    parser.add_argument("--data", action="append", required=True, metavar="DIR",
                        help="dataset directory; repeat to pool several")
    parser.add_argument("--split", default="all", choices=("all", "train", "val", "test"),
                        help="'all' for a dataset the model never saw; val/test for the "
                             "held-out shards of a training dataset")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the metrics here")
    parser.add_argument("--device", default="auto", metavar="|".join(DEVICES))
    parser.add_argument("--batch-size", type=int, default=None, help="default: the checkpoint's")
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def evaluate_main(args: argparse.Namespace) -> int:
    """Run ``simgen evaluate``: metrics JSON on stdout (and in ``--json``)."""
    if args.device not in DEVICES:
        raise UsageError(f"--device {args.device!r} is not one of: {', '.join(DEVICES)}")
    from train.api import evaluate

    result = evaluate(args.checkpoint, args.data, split=args.split, device=args.device,
                      batch_size=args.batch_size, workers=args.workers,
                      progress=not args.no_progress and sys.stderr.isatty())
    text = json.dumps(result, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0
