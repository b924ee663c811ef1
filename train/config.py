"""Settings of one training run: one frozen dataclass, validated on construction.

:class:`TrainConfig` is what ``simgen train`` builds from its flags, what ``train.api.train``
takes, what ``config.json`` of a run folder holds and what every checkpoint carries, so each
output says how it was made. This module imports no torch: ``simgen``'s CLI builds its parser
from :mod:`train.cli`, which uses the names below.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from simgen.errors import UsageError

MODELS: tuple[str, ...] = ("baseline", "baseline-mp", "mp", "mp-pose", "mp-att")
TASKS: tuple[str, ...] = ("depth", "seg", "both")
DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")

#: Decoder widths of the 5 upsampling stages (the paper gives the count, not the widths).
DEFAULT_DECODER_CHANNELS: tuple[int, ...] = (256, 128, 64, 32, 16)
#: Stages of the decoder: the encoder downsamples 2**5 = 32 times (paper, Sec. IV).
DECODER_STAGES = 5

#: Fields that fix the network's architecture: a checkpoint loads only into a model whose
#: config agrees on all of them (``--resume`` checks them too).
ARCHITECTURE_FIELDS: tuple[str, ...] = (
    "model", "task", "width_mult", "feature_channels", "levels", "heads", "film_hidden",
    "decoder_channels", "image_size", "num_classes", "num_cameras",
)


def _choice(name: str, value: str, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise UsageError(f"--{name} {value!r} is not one of: {', '.join(valid)}")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run.

    Attributes:
        data: dataset directories, trained on together (e.g. 0, 1 and 2 noisy cameras).
        model: ``baseline | baseline-mp | mp | mp-pose | mp-att``.
        task: ``depth | seg | both`` (``both`` shares the decoder, two heads).
        out: run folder (``config.json``, ``metrics.jsonl``, ``last.pt``, ``best.pt``).
        epochs: passes over the training split.
        batch_size: frames (each with all N robots) per step and per process.
        lr: Adam learning rate (constant).
        weight_decay: Adam weight decay.
        seed: seeds model initialisation and the sampler order.
        workers: DataLoader worker processes (0 = read in the main process).
        device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``.
        resume: continue from ``out/last.pt``.
        force: overwrite an existing run folder.
        width_mult: MobileNetV2 width multiplier (1.0 = the ImageNet model).
        feature_channels: channels C of the node feature (None = torchvision's 1280 *
            max(1, width_mult)); anything else cannot load ImageNet weights.
        encoder_weights: torchvision ``mobilenet_v2().features`` state dict to start from.
        levels: message-passing levels L (paper: at most 2).
        heads: attention heads D of ``mp-att``.
        film_hidden: hidden width of the two-layer FiLM network of ``mp-pose``.
        comm_range: metres; keep only edges between robots closer than this (None = all).
        decoder_channels: output channels of the 5 transposed-conv stages.
        smooth_weight: alpha of the edge-aware smoothness term (eq. 11).
        depth_scale: metres; the depth loss is measured in this unit (so it weighs like the
            cross entropy under ``task="both"``), and the depth head outputs
            ``depth_scale * softplus(x)`` so a fresh
            network starts in the scene's range instead of at 0.7 m.
        resize: (H, W) images are resized to, None = the datasets' native size.
        val_fraction: share of shards (trajectory segments) held out for validation.
        test_fraction: share of shards held out for testing (never seen in training).
        steps_per_epoch: cap on training steps per epoch (None = the whole split).
        progress: show a progress bar per epoch.
        image_size: (H, W) the network sees; filled in by the trainer from the data.
        num_classes: segmentation classes; filled in by the trainer from the data.
        num_cameras: robots N; filled in by the trainer from the data.
    """

    data: tuple[str, ...]
    model: str = "mp-pose"
    task: str = "both"
    out: str | None = None
    epochs: int = 20
    batch_size: int = 4
    lr: float = 2e-4
    weight_decay: float = 0.0
    seed: int = 0
    workers: int = 0
    device: str = "auto"
    resume: bool = False
    force: bool = False
    width_mult: float = 1.0
    feature_channels: int | None = None
    encoder_weights: str | None = None
    levels: int = 1
    heads: int = 2
    film_hidden: int = 128
    comm_range: float | None = None
    decoder_channels: tuple[int, ...] = DEFAULT_DECODER_CHANNELS
    smooth_weight: float = 1e-3
    depth_scale: float = 10.0
    resize: tuple[int, int] | None = None
    val_fraction: float = 0.2
    test_fraction: float = 0.2
    steps_per_epoch: int | None = None
    progress: bool = True
    image_size: tuple[int, int] | None = None
    num_classes: int | None = None
    num_cameras: int | None = None

    def __post_init__(self) -> None:
        # Normalise sequences (JSON gives lists) so configs compare and hash the same.
        set_ = object.__setattr__
        data = (self.data,) if isinstance(self.data, str) else tuple(str(d) for d in self.data)
        set_(self, "data", data)
        set_(self, "decoder_channels", tuple(int(c) for c in self.decoder_channels))
        for name in ("resize", "image_size"):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, tuple(int(v) for v in value))
        if not self.data:
            raise UsageError("--data: give at least one dataset directory")
        _choice("model", self.model, MODELS)
        _choice("task", self.task, TASKS)
        _choice("device", self.device, DEVICES)
        positive = {"epochs": self.epochs, "batch-size": self.batch_size, "heads": self.heads,
                    "film-hidden": self.film_hidden}
        for name, value in positive.items():
            if int(value) != value or value < 1:
                raise UsageError(f"--{name} {value!r} must be a positive integer")
        if self.levels < 1 or self.levels > 8:
            raise UsageError(f"--levels {self.levels} must be between 1 and 8 (paper: 1 or 2)")
        if self.workers < 0:
            raise UsageError(f"--workers {self.workers} must be 0 or more")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise UsageError(f"--lr {self.lr} must be a positive number")
        if self.width_mult <= 0:
            raise UsageError(f"--width-mult {self.width_mult} must be positive (1.0 = ImageNet)")
        if self.feature_channels is not None and self.feature_channels < 1:
            raise UsageError(f"--feature-channels {self.feature_channels} must be positive")
        if self.comm_range is not None and not self.comm_range > 0:
            raise UsageError(f"--comm-range {self.comm_range} must be positive metres")
        if len(self.decoder_channels) != DECODER_STAGES or min(self.decoder_channels) < 1:
            raise UsageError(
                f"--decoder-channels {','.join(map(str, self.decoder_channels))}: give "
                f"{DECODER_STAGES} positive widths, e.g. "
                f"{','.join(map(str, DEFAULT_DECODER_CHANNELS))}"
            )
        if self.smooth_weight < 0 or self.depth_scale <= 0:
            raise UsageError("--smooth-weight must be >= 0 and --depth-scale > 0")
        if self.resize is not None and (len(self.resize) != 2 or min(self.resize) < 8):
            raise UsageError(f"--resize {self.resize}: give H W, each at least 8 pixels")
        fractions_ok = 0 <= self.val_fraction < 1 and 0 <= self.test_fraction < 1
        if not fractions_ok or self.val_fraction + self.test_fraction >= 1:
            raise UsageError(
                f"--val-fraction {self.val_fraction} and --test-fraction {self.test_fraction} "
                "must be in [0, 1) and leave shards to train on"
            )
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise UsageError(f"--steps-per-epoch {self.steps_per_epoch} must be positive")

    @property
    def tasks(self) -> tuple[str, ...]:
        """The heads the model has: ``("depth",)``, ``("seg",)`` or ``("depth", "seg")``."""
        return ("depth", "seg") if self.task == "both" else (self.task,)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; :meth:`from_dict` inverts it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, obj: Mapping[str, Any]) -> TrainConfig:
        """Rebuild from :meth:`to_dict` output, ignoring keys this version does not know."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in obj.items() if k in names})

    def architecture(self) -> dict[str, Any]:
        """The fields that fix the network (see :data:`ARCHITECTURE_FIELDS`)."""
        return {name: getattr(self, name) for name in ARCHITECTURE_FIELDS}
