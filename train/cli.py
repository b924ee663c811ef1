"""``simgen train`` and ``simgen evaluate`` (also ``python -m train``): flags -> train.api.

The flags of ``simgen train`` are derived from :class:`~train.config.TrainConfig` by
:mod:`simgen.core.flags`, as the generator's are (a field ``batch_size`` is ``--batch-size``;
its metadata gives help, metavar, choices, group and bounds; its type gives the flag's type),
so each is written once. No torch at import time: ``simgen``'s CLI imports this module to
build its parser; torch loads inside :func:`train_main` and :func:`evaluate_main`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from simgen.core.errors import UsageError
from simgen.core.files import check_output, dataset_files, output_file
from simgen.core.flags import (
    add_setting_argument,
    add_setting_arguments,
    add_shared_argument,
    bound_reason,
    flag_of,
    setting_argument,
    settings_field,
    values_from_args,
)
from train.config import DEVICES, ConfigError, TrainConfig


def flag_name(name: str) -> str:
    """The flag of a :class:`TrainConfig` field: ``batch_size`` -> ``--batch-size``."""
    return flag_of(settings_field(TrainConfig, name))


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per :class:`TrainConfig` field (but those the data fills in)."""
    add_setting_arguments(parser, TrainConfig)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen train``."""
    add_config_arguments(parser)


def flag_error(error: ConfigError) -> UsageError:
    """A :class:`ConfigError` in the CLI's words: ``--lr -1: must be > 0``."""
    def shown(name: str, value: Any) -> str:
        if isinstance(value, (tuple, list)):  # as typed: "8,8" (comma-separated) or "4 4"
            _, kw = setting_argument(TrainConfig, settings_field(TrainConfig, name))
            sep = " " if "nargs" in kw else ","
            return sep.join(shown(name, v) for v in value)
        return f"{value:g}" if isinstance(value, float) else str(value)

    named = " ".join(f"{flag_name(f)} {shown(f, v)}" for f, v in
                     zip(error.fields, error.values, strict=True))
    return UsageError(f"{named}: {error.reason}")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` the flags describe (validated).

    Raises:
        UsageError: a setting out of range, worded with its flag.
    """
    values = values_from_args(TrainConfig, args)
    if values.get("max_depth") == 0:  # --max-depth 0: no cap
        values["max_depth"] = None
    try:
        return TrainConfig(**values)
    except ConfigError as e:
        raise flag_error(e) from None


def train_main(args: argparse.Namespace) -> int:
    """Run ``simgen train``; returns the exit status."""
    config = config_from_args(args)
    if config.encoder_weights and not Path(config.encoder_weights).is_file():
        raise UsageError(f"--encoder-weights {config.encoder_weights}: no such file")
    from train.api import train

    try:
        train(config)
    except ConfigError as e:  # settings the hardware decides (fp16 on a CPU)
        raise flag_error(e) from None
    return 0


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen evaluate`` (those it shares with training come from TrainConfig)."""
    parser.add_argument("--checkpoint", required=True, help="best.pt or last.pt of a run")
    add_setting_argument(parser, TrainConfig, "data",
                         help="dataset directory; repeat to pool several")
    parser.add_argument("--split", default="all", choices=("all", "train", "val", "test"),
                        help="'all' for a dataset the model never saw; val/test for the "
                             "held-out shards of a training dataset")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the metrics here")
    add_shared_argument(parser, "force", help="overwrite an existing --json file")
    add_setting_argument(parser, TrainConfig, "device")
    add_setting_argument(parser, TrainConfig, "batch_size", default=None,
                         help="default: the checkpoint's")
    add_setting_argument(parser, TrainConfig, "workers", help=None)
    add_setting_argument(parser, TrainConfig, "progress")


def evaluate_main(args: argparse.Namespace) -> int:
    """Run ``simgen evaluate``: metrics JSON on stdout (and in ``--json``)."""
    if args.device not in DEVICES:
        raise UsageError(f"--device {args.device}: must be one of: {', '.join(DEVICES)}")
    for name in ("batch_size", "workers"):  # the bounds of TrainConfig's fields
        f = settings_field(TrainConfig, name)
        if (reason := bound_reason(TrainConfig, f, getattr(args, name))) is not None:
            raise UsageError(f"{flag_of(f)} {getattr(args, name)}: {reason}")
    if not Path(args.checkpoint).is_file():
        raise UsageError(f"--checkpoint {args.checkpoint}: no such file (best.pt or last.pt of "
                         "a run folder)")
    json_out = None
    if args.json:
        inputs = [args.checkpoint, *(p for d in args.data for p in dataset_files(d))]
        json_out = check_output(args.json, "--json", force=args.force, inputs=inputs)
    from train.api import evaluate
    from train.data import open_datasets

    open_datasets(args.data)  # the gate, before the checkpoint is loaded

    result = evaluate(args.checkpoint, args.data, split=args.split, device=args.device,
                      batch_size=args.batch_size, workers=args.workers,
                      progress=args.progress and sys.stderr.isatty())
    text = json.dumps(result, indent=2)
    if json_out is not None:
        with output_file(json_out) as tmp:
            tmp.write_text(text + "\n")
    print(text)
    return 0
