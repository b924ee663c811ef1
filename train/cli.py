"""``simgen train`` and ``simgen evaluate`` (also ``python -m train``): flags -> train.api.

The flags of ``simgen train`` are derived from :class:`~train.config.TrainConfig` (a field
``batch_size`` is ``--batch-size``; its metadata gives help, metavar, choices and group; its
type gives the flag's type), so each is written once. No torch at import time: ``simgen``'s
CLI imports this module to build its parser; torch loads inside :func:`train_main` and
:func:`evaluate_main`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import types
import typing
from pathlib import Path
from typing import Any

from simgen.core.errors import UsageError
from simgen.core.files import check_output, dataset_files, output_file
from train.config import BOUNDS, DEVICES, ConfigError, TrainConfig

_HINTS = typing.get_type_hints(TrainConfig)
_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers") from None


def _unwrap_optional(hint: Any) -> Any:
    """``int | None`` -> ``int``."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    return hint


def flag_name(name: str) -> str:
    """The flag of a :class:`TrainConfig` field: ``batch_size`` -> ``--batch-size``."""
    return _FIELDS[name].metadata.get("flag") or "--" + name.replace("_", "-")


def _argument(f: dataclasses.Field, **overrides: Any) -> tuple[str, dict[str, Any]]:
    """The ``add_argument`` call of one field: its flag and keyword arguments."""
    meta = f.metadata
    hint = _unwrap_optional(_HINTS[f.name])
    default = None if f.default is dataclasses.MISSING else f.default
    kw: dict[str, Any] = {"dest": f.name, "help": meta.get("help"), "default": default}
    if meta.get("metavar") or meta.get("choices"):
        kw["metavar"] = meta.get("metavar") or "|".join(meta["choices"])
    args = typing.get_args(hint)
    if hint is bool:
        kw["action"] = "store_false" if default else "store_true"
    elif typing.get_origin(hint) is tuple and args[-1] is Ellipsis and args[0] is str:
        kw.update(action="append", required=f.default is dataclasses.MISSING, default=None)
    elif typing.get_origin(hint) is tuple and args[-1] is Ellipsis:
        kw.update(type=_ints, default=",".join(map(str, default)) if default else None)
    elif typing.get_origin(hint) is tuple:
        kw.update(type=args[0], nargs=len(args))
    elif hint is not str:
        kw["type"] = hint
    kw.update(overrides)
    return flag_name(f.name), kw


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per :class:`TrainConfig` field (but those the data fills in)."""
    groups: dict[str | None, Any] = {None: parser}
    for f in dataclasses.fields(TrainConfig):
        if not f.metadata.get("cli", True):
            continue
        group = f.metadata.get("group")
        if group not in groups:
            groups[group] = parser.add_argument_group(group)
        flag, kw = _argument(f)
        groups[group].add_argument(flag, **kw)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen train``."""
    add_config_arguments(parser)


def flag_error(error: ConfigError) -> UsageError:
    """A :class:`ConfigError` in the CLI's words: ``--lr -1: must be > 0``."""
    def shown(name: str, value: Any) -> str:
        if isinstance(value, (tuple, list)):  # as typed: "8,8" (comma-separated) or "4 4"
            args = typing.get_args(_unwrap_optional(_HINTS[name]))
            sep = "," if args and args[-1] is Ellipsis else " "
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
    values = {name: getattr(args, name) for name in _FIELDS if hasattr(args, name)}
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


def _add_field(parser: argparse.ArgumentParser, name: str, **overrides: Any) -> None:
    flag, kw = _argument(_FIELDS[name], **overrides)
    parser.add_argument(flag, **kw)


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen evaluate`` (those it shares with training come from TrainConfig)."""
    parser.add_argument("--checkpoint", required=True, help="best.pt or last.pt of a run")
    _add_field(parser, "data", help="dataset directory; repeat to pool several")
    parser.add_argument("--split", default="all", choices=("all", "train", "val", "test"),
                        help="'all' for a dataset the model never saw; val/test for the "
                             "held-out shards of a training dataset")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the metrics here")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --json file")
    _add_field(parser, "device")
    _add_field(parser, "batch_size", default=None, help="default: the checkpoint's")
    _add_field(parser, "workers", help=None)
    _add_field(parser, "progress")


def evaluate_main(args: argparse.Namespace) -> int:
    """Run ``simgen evaluate``: metrics JSON on stdout (and in ``--json``)."""
    if args.device not in DEVICES:
        raise UsageError(f"--device {args.device}: must be one of: {', '.join(DEVICES)}")
    for flag, value, lo in (("--batch-size", args.batch_size, 1), ("--workers", args.workers, 0)):
        hi = BOUNDS[flag[2:].replace("-", "_")][1]
        if value is not None and not lo <= value <= hi:
            raise UsageError(f"{flag} {value}: must be in {lo}..{hi:g}")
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
