"""Run folders and checkpoints: what :func:`train.loop.train` writes and everything else reads.

A run folder holds ``config.json`` (the :class:`TrainConfig`, completed from the data),
``run.json`` (shards of each split, bandwidth, parameter count, the figure that picks
``best.pt``, versions), ``metrics.jsonl`` (one object per epoch), ``last.pt`` (every epoch)
and ``best.pt`` (best by the selected validation figure). A checkpoint holds weights, config,
class names and the input normalisation: enough to evaluate or predict with no other file;
:func:`open_checkpoint` is that one path from a checkpoint and datasets to a ready model.
"""

from __future__ import annotations

import errno
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from simgen.core.errors import DiskFullError, UsageError
from simgen.core.files import (
    atomic_path,
    check_outside,
    free_bytes,
    megabytes,
    refuse_existing,
)
from train.config import TrainConfig
from train.data import IMAGENET_MEAN, IMAGENET_STD, FrameDataset, open_datasets
from train.device import memory_format, resolve_device
from train.models import CollaborativeNet, build_model

CHECKPOINT_FORMAT = "simgen-train/1"
RUN_FILES = ("config.json", "run.json", "metrics.jsonl", "last.pt", "best.pt")


def json_safe(obj: Any) -> Any:
    """NaN -> None (strict JSON), recursively."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------------
# run folder


def prepare_out(config: TrainConfig) -> Path:
    """Check the run folder against --resume / --force (raises before anything is written)."""
    out = Path(config.out)
    check_outside(out, "--out", [*config.data, *config.val_data, *config.test_data])
    existing = [n for n in RUN_FILES if (out / n).exists()]
    if not any(name.endswith(".pt") for name in existing):
        existing = []  # a run that stopped before its first checkpoint: nothing to keep
    if config.resume:
        if not (out / "last.pt").is_file():
            raise UsageError(f"--resume: {out}/last.pt does not exist; start without --resume")
    elif existing and not config.force:
        refuse_existing(out, f"a run ({', '.join(existing)})", resumable=True)
    return out


def clear_out(config: TrainConfig) -> None:
    """Create the run folder; with ``--force``, remove the previous run's files (only those)."""
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    if not config.resume:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------
# checkpoints


def _state_bytes(obj: Any) -> int:
    """The bytes of every tensor in a checkpoint (nested dicts, lists and tuples)."""
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, dict):
        return sum(_state_bytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_state_bytes(v) for v in obj)
    return 0


def save_atomic(obj: dict, path: Path) -> None:
    """``torch.save`` to a temporary name, then rename: a reader never sees half a file.

    Raises:
        DiskFullError: the disk is full; the previous checkpoint at ``path`` is untouched.
    """
    try:
        with atomic_path(path) as tmp:
            torch.save(obj, tmp)
    except (OSError, RuntimeError) as e:
        # torch.save's C++ writer words a full disk many ways ("basic_ios::clear: iostream
        # error", "unexpected pos 64 vs 0"): a failed write with less free than the
        # checkpoint needs is a full disk.
        full = getattr(e, "errno", None) in (errno.ENOSPC, errno.EDQUOT) or \
            "No space left" in str(e) or "failed writing" in str(e) or \
            free_bytes(path) < _state_bytes(obj) + (1 << 20)
        if not full:
            raise
        raise DiskFullError(f"no space left writing {path}: {megabytes(free_bytes(path))} free; "
                            "the last good checkpoint is kept; free space, then run the same "
                            "command with --resume") from None


def make_checkpoint(model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    scaler: torch.amp.GradScaler, config: TrainConfig, epoch: int,
                    best: dict[str, Any], class_names: Sequence[str],
                    val: dict[str, Any] | None,
                    class_weights: torch.Tensor | None = None) -> dict[str, Any]:
    """The checkpoint of ``epoch``; ``best`` is ``{"metric": name, "value": figure}``;
    ``class_weights`` (K,) those of the cross entropy (``--class-weights``), None without."""
    return {
        "format": CHECKPOINT_FORMAT,
        "config": config.to_json(),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "scaler": scaler.state_dict(),
        "epoch": epoch,
        "best": json_safe(best),
        "best_val_loss": best["value"] if best["metric"] == "val_loss" else None,
        "class_names": list(class_names),
        "normalization": {"mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD)},
        "val": json_safe(val),
        "class_weights": None if class_weights is None else class_weights.tolist(),
        "torch_version": str(torch.__version__),
    }


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load a checkpoint written by :func:`train.api.train` (on the CPU).

    Returns:
        The checkpoint dict; ``["config"]`` is a :class:`TrainConfig`.

    Raises:
        UsageError: a missing file or one that is not a simgen-train checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"--checkpoint {path}: no such file (a run folder has best.pt, last.pt)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means "not ours"
        raise UsageError(f"{path}: not a simgen-train checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise UsageError(f"{path}: not a simgen-train checkpoint (format {CHECKPOINT_FORMAT})")
    if (problem := checkpoint_problem(ckpt)) is not None:
        raise UsageError(f"{path}: {problem}")
    try:
        ckpt["config"] = TrainConfig.from_json(ckpt["config"])
    except UsageError as e:
        raise UsageError(f"{path}: its config does not load ({e})") from None
    except (TypeError, ValueError, KeyError, AttributeError) as e:
        raise UsageError(f"{path}: its config does not load ({type(e).__name__}: {e}); "
                         "train again, or use another checkpoint of the run") from None
    return ckpt


#: What a checkpoint holds -> the type each entry must have (the optimizer's and the scaler's
#: state only matter to ``--resume``, which reads them through the same check).
CHECKPOINT_KEYS: dict[str, type | tuple[type, ...]] = {
    "config": dict, "model": dict, "optimizer": dict, "scaler": dict, "epoch": int,
    "class_names": list, "normalization": dict,
}


def checkpoint_problem(ckpt: dict[str, Any]) -> str | None:
    """What is wrong with a loaded checkpoint's contents (None: nothing): a missing entry or
    one of another type, weights that are not tensors, non-finite weights."""
    for key, kind in CHECKPOINT_KEYS.items():
        if key not in ckpt:
            return f"no {key!r} in the checkpoint; use best.pt or last.pt of a run"
        if not isinstance(ckpt[key], kind) or isinstance(ckpt[key], bool):
            return (f"its {key!r} is a {type(ckpt[key]).__name__}, not a "
                    f"{kind.__name__ if isinstance(kind, type) else kind}")
    if not all(isinstance(c, str) for c in ckpt["class_names"]):
        return "its 'class_names' are not all strings"
    for name, tensor in ckpt["model"].items():
        if not isinstance(name, str) or not isinstance(tensor, torch.Tensor):
            return f"its weights hold a {type(tensor).__name__} under {name!r}, not a tensor"
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            return (f"weight {name} holds NaN or infinity: the run diverged before this "
                    "checkpoint; use an earlier one (best.pt), or train again with a smaller "
                    "--lr")
    return None


def load_weights(model: torch.nn.Module, state: dict, path: Path | str) -> None:
    """``load_state_dict(strict=True)``, failing with the file's name and the first mismatch."""
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0]
        raise UsageError(
            f"{path}: its weights do not fit the model its config describes ({first})"
        ) from None


def check_init(config: TrainConfig) -> None:
    """Refuse an ``--init`` checkpoint that cannot start this run's encoder, before the run
    writes anything.

    Raises:
        UsageError: no such file, not a checkpoint, or another encoder width or channels.
    """
    path = Path(config.init)
    if not path.is_file():
        raise UsageError(f"--init {path}: no such file (give best.pt or last.pt of a run)")
    other = load_checkpoint(path)["config"]
    mine = (config.width_mult, config.feature_channels)
    theirs = (other.width_mult, other.feature_channels)
    if mine != theirs:
        raise UsageError(
            f"--init {path}: its encoder has --width-mult {theirs[0]:g} --feature-channels "
            f"{theirs[1]}, this run {mine[0]:g} and {mine[1]}; pass the same two flags")
    if config.init_parts == "encoder+decoder":
        fields = ("decoder", "decoder_channels", "task", "seg_head")
        differ = [f for f in fields if getattr(config, f) != getattr(other, f)]
        if differ:
            flags = ", ".join(f"--{f.replace('_', '-')} {_flag(getattr(other, f))}"
                              for f in differ)
            raise UsageError(f"--init {path} --init-parts encoder+decoder: its decoder was "
                             f"trained with {flags}; pass the same, or --init-parts encoder")


def _flag(value: object) -> str:
    """A setting as its flag takes it (tuples comma-separated)."""
    return ",".join(map(str, value)) if isinstance(value, tuple) else str(value)


def init_encoder(model: CollaborativeNet, path: str | os.PathLike,
                 parts: str = "encoder") -> None:
    """Start ``model``'s encoder from the encoder of another run's checkpoint (``--init``),
    and with ``parts="encoder+decoder"`` its decoder and heads too (``--init-parts``).

    With ``encoder``, only the ``encoder.*`` weights are taken; message passing and decoder
    start fresh, so the other run may have had another model, task, decoder or image size.
    With ``encoder+decoder`` the decoder's weights (heads included, and the segmentation
    decoder of ``--seg-head separate``) are taken as well, which :func:`check_init` has
    checked fit; message passing still starts fresh.

    Raises:
        UsageError: a missing or foreign file, an encoder of another width or feature
            channel count (named, with the flags that would match), or a decoder that does
            not fit.
    """
    ckpt = load_checkpoint(path)
    state = {k.removeprefix("encoder."): v for k, v in ckpt["model"].items()
             if k.startswith("encoder.")}
    other = ckpt["config"]
    try:
        model.encoder.load_state_dict(state, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0]
        raise UsageError(
            f"--init {path}: its encoder (--width-mult {other.width_mult:g}, "
            f"--feature-channels {other.feature_channels}) does not fit this model's; pass "
            f"the same two flags ({first})") from None
    for name in ("decoder", "seg_decoder") if parts == "encoder+decoder" else ():
        module = getattr(model, name, None)
        if module is None:
            continue
        try:
            module.load_state_dict({k.removeprefix(f"{name}."): v
                                    for k, v in ckpt["model"].items()
                                    if k.startswith(f"{name}.")}, strict=True)
        except RuntimeError as e:  # e.g. another number of classes in the heads
            first = str(e).splitlines()[0]
            raise UsageError(f"--init {path} --init-parts encoder+decoder: its {name} does "
                             f"not fit this model's ({first}); use --init-parts encoder"
                             ) from None


# ---------------------------------------------------------------------------------------------
# checkpoint -> model -> dataset (evaluate and predict)


@dataclass
class OpenCheckpoint:
    """A checkpoint ready to run on datasets.

    Attributes:
        ckpt: as :func:`load_checkpoint` returns it.
        config: the run's :class:`TrainConfig`.
        model: its network on ``device``, in eval mode, in the run's memory format.
        dataset: the requested split of the datasets, read as training read it.
        device: where the model is.
    """

    ckpt: dict[str, Any]
    config: TrainConfig
    model: CollaborativeNet
    dataset: FrameDataset
    device: torch.device


def open_checkpoint(checkpoint: str | os.PathLike, data: Sequence[str | os.PathLike],
                    split: str = "all", device: str = "auto") -> OpenCheckpoint:
    """Rebuild a run's model from its checkpoint alone and open datasets the way it trained.

    Args:
        checkpoint: ``best.pt`` or ``last.pt`` of a run.
        data: dataset directories (their class table and camera count must be the model's).
        split: ``all | train | val | test``, recomputed from the checkpoint's fractions.
        device: ``auto | cpu | cuda``.

    Raises:
        UsageError: a bad checkpoint, datasets whose class table or camera count differs from
            the model's, a split with no frames.
    """
    ckpt = load_checkpoint(checkpoint)
    config: TrainConfig = ckpt["config"]
    specs = open_datasets([str(d) for d in data])
    if tuple(specs[0].class_names) != tuple(ckpt["class_names"]):
        raise UsageError(f"{specs[0].directory} has class table {list(specs[0].class_names)}, "
                         f"the model was trained on {ckpt['class_names']}")
    if specs[0].num_cameras != config.num_cameras:
        raise UsageError(f"{specs[0].directory} has {specs[0].num_cameras} cameras, the model "
                         f"was trained with {config.num_cameras}")
    dev = resolve_device(device)
    dataset = FrameDataset(specs, split, config.val_fraction, config.test_fraction,
                           size=config.image_size, comm_range=config.comm_range)
    if len(dataset) == 0:
        raise UsageError(f"--split {split}: no frames of {', '.join(map(str, data))} fall in it "
                         "(too few shards); use --split all")
    model = build_model(config.replace(encoder_weights=None, init=None, init_parts="encoder"))
    load_weights(model, ckpt["model"], checkpoint)
    model.to(dev, memory_format=memory_format(config.memory_format)).eval()
    return OpenCheckpoint(ckpt, config, model, dataset, dev)
