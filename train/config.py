"""Settings of one training run: one frozen dataclass, validated on construction.

:class:`TrainConfig` is what ``simgen train`` builds from its flags, what ``train.api.train``
takes, what ``config.json`` of a run folder holds and what every checkpoint carries, so each
output says how it was made. Each field is a :func:`simgen.core.flags.setting`, as the
generator's settings are: its help, metavar, choices, CLI group and bounds are all
:mod:`train.cli` needs to derive the field's flag, so no flag is written twice. This module
imports no torch: ``simgen``'s CLI builds its parser from it.

Validation raises :class:`ConfigError` worded for Python callers
(``TrainConfig.lr must be > 0, got -1``); the CLI rewords it for its flags (``--lr -1: must be
> 0``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from simgen.core.errors import UsageError
from simgen.core.flags import bound_reason, bounded_fields, setting

MODELS: tuple[str, ...] = ("baseline", "baseline-mp", "mp", "mp-pose", "mp-att")
TASKS: tuple[str, ...] = ("depth", "seg", "both")
DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")
PRECISIONS: tuple[str, ...] = ("fp32", "bf16", "fp16")
MEMORY_FORMATS: tuple[str, ...] = ("channels_last", "contiguous")
SCHEDULES: tuple[str, ...] = ("constant", "cosine", "onecycle")
#: Validation figures that can pick ``best.pt``, and whether lower is better.
SELECT_LOWER_IS_BETTER: dict[str, bool] = {"val_loss": True, "val_miou": False,
                                           "val_abs_rel": True}
SELECTS: tuple[str, ...] = tuple(SELECT_LOWER_IS_BETTER)
#: ``--decoder``: the paper's five transposed convolutions from stride 32, or the same with
#: lateral skips from the encoder's stride-16/8/4 features (train.models.decoder).
DECODERS: tuple[str, ...] = ("paper", "skip")
#: ``--seg-head``: segmentation shares the depth decoder (two 3x3 heads), or has its own.
SEG_HEADS: tuple[str, ...] = ("shared", "separate")
#: ``--class-weights``: plain cross entropy, or classes weighted by 1/sqrt(pixel frequency).
CLASS_WEIGHTS: tuple[str, ...] = ("none", "sqrt-inv")
#: What ``--init`` starts from the other run's checkpoint.
INIT_PARTS: tuple[str, ...] = ("encoder", "encoder+decoder")
#: What a config.json or checkpoint written before these fields existed was trained with.
LEGACY_DEFAULTS: dict[str, Any] = {"decoder": "paper", "seg_head": "shared",
                                   "class_weights": "none"}

#: Decoder widths of the 5 upsampling stages (the paper gives the count, not the widths).
DEFAULT_DECODER_CHANNELS: tuple[int, ...] = (256, 128, 64, 32, 16)
#: Stages of the decoder: the encoder downsamples 2**5 = 32 times (paper, Sec. IV).
DECODER_STAGES = 5
#: Metres. Ground truth beyond this is left out of the depth loss and metrics. simgen's
#: cameras fly at 35-45 m; the median valid depth of its scenes is 40-52 m, the 95th
#: percentile 160-220 m and the far plane 1000 m. 250 m keeps at least 95 % of the valid
#: pixels of every scene and drops the horizon band, where a pixel spans tens of metres and
#: one far pixel outweighs hundreds of near ones in RMSE (monodepth2 caps KITTI at 80 m for a
#: camera 1.65 m above the road, about 50x its height; 250 m is about 6x ours).
DEFAULT_MAX_DEPTH = 250.0

#: Fields that fix the network's architecture: a checkpoint loads only into a model whose
#: config agrees on all of them (``--resume`` checks them too).
ARCHITECTURE_FIELDS: tuple[str, ...] = (
    "model", "task", "width_mult", "feature_channels", "levels", "heads", "film_hidden",
    "decoder_channels", "decoder", "seg_head", "image_size", "num_classes", "num_cameras",
)


class ConfigError(UsageError, ValueError):
    """A setting out of range. ``str()`` is the library's wording; :attr:`fields` and
    :attr:`values` let the CLI name its flags instead.

    Args:
        fields: the offending field name(s).
        values: their value(s), in the same order.
        reason: what is wrong, e.g. ``"must be > 0"``.
    """

    def __init__(self, fields: str | tuple[str, ...], values: Any, reason: str) -> None:
        self.fields = (fields,) if isinstance(fields, str) else tuple(fields)
        self.values = (values,) if isinstance(fields, str) else tuple(values)
        self.reason = reason
        names = " and ".join(f"TrainConfig.{f}" for f in self.fields)
        got = " and ".join(repr(v) for v in self.values)
        super().__init__(f"{names} {reason}, got {got}")


_MODEL = "model"
_DATA = "loss and data"
_SPEED = "speed and schedule"


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run.

    Every number carries its bounds (the field's ``low``/``high``: ranges far past any real run,
    checked before work starts); the checks of :meth:`_validate` say what is sensible.

    Attributes:
        data: dataset directories, trained on together (e.g. 0, 1 and 2 noisy cameras).
        val_data, test_data: dataset directories of an explicit split (e.g. other flights):
            when either is given, every frame of ``data`` trains, ``val_data`` picks
            ``best.pt``, ``test_data`` is recorded as the run's test set, and the split by
            shard fraction is off (``val_fraction`` and ``test_fraction`` become 0).
        model: ``baseline | baseline-mp | mp | mp-pose | mp-att``.
        task: ``depth | seg | both`` (``both`` shares the decoder, two heads).
        out: run folder (``config.json``, ``metrics.jsonl``, ``last.pt``, ``best.pt``).
        epochs: passes over the training split.
        batch_size: frames (each with all N robots) per step and per process.
        lr: Adam learning rate (the peak of ``schedule``).
        weight_decay: Adam weight decay.
        seed: seeds model initialisation and the sampler order.
        workers: DataLoader worker processes (0 = read in the main process).
        cache_mb: megabytes of frames, as read from the shards, that the training and the
            validation split each keep in memory after their first read, so that later epochs
            do not read and inflate them again (0 = read every time; each DataLoader worker
            keeps its own; the test split, read once, keeps none).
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
        message_init: ``paper`` (eq. 9 as written) or ``identity`` (a residual
            ``h + P (mean - h)`` per level, P a learned 1x1 convolution from zero: the network
            starts as the baseline whose decoder it takes).
        comm_range: metres; keep only edges between robots closer than this (None = all).
        decoder_channels: output channels of the 5 transposed-conv stages.
        decoder: ``paper`` (five transposed convolutions from the stride-32 node feature) or
            ``skip`` (the same, plus 1x1 lateral projections of the encoder's stride-16/8/4
            features: output stride 4 instead of 32; message passing unchanged).
        seg_head: ``shared`` (one decoder, a 3x3 head per task) or ``separate`` (segmentation
            gets a decoder of its own; ``task="both"`` only).
        class_weights: ``none`` or ``sqrt-inv``: the cross entropy weighs class k by
            1 / sqrt(f_k), f_k its pixel share in the training split, normalised so
            that the pixel-weighted mean weight is 1.
        init: checkpoint of another run to start the encoder from (its width and feature
            channels must match); the rest starts fresh.
        init_parts: ``encoder``, or ``encoder+decoder``: ``init`` also starts the decoder and
            its heads (the other run's decoder, decoder channels, task and segmentation head
            must match); message passing starts fresh either way.
        smooth_weight: alpha of the edge-aware smoothness term (eq. 11).
        depth_scale: metres; the depth loss is measured in this unit (so it weighs like the
            cross entropy under ``task="both"``), and the depth head outputs
            ``depth_scale * softplus(x)`` so a fresh
            network starts in the scene's range instead of at 0.7 m.
        max_depth: metres; ground truth beyond it is left out of the depth loss and metrics,
            and metrics clamp predictions to ``[1e-3, max_depth]`` (see
            :data:`DEFAULT_MAX_DEPTH`); None = no cap (runs made before the cap existed).
        resize: (H, W) images are resized to, None = the datasets' native size.
        val_fraction: share of shards (trajectory segments) held out for validation.
        test_fraction: share of shards held out for testing (never seen in training).
        steps_per_epoch: cap on training steps per epoch (None = the whole split).
        verify: compare every shard's sha256 with its dataset.json before training.
        progress: show a progress bar per epoch.
        precision: ``fp32``, ``bf16`` (autocast; CPUs and CUDA) or ``fp16`` (autocast and a
            GradScaler; CUDA only). Losses and metrics are computed in float32 always.
        memory_format: ``channels_last`` or ``contiguous`` layout of weights and activations.
        schedule: learning rate over the run: ``constant``, ``cosine`` (to 0 at the last
            step) or ``onecycle`` (from lr/25 up to lr, then down to lr/25e4).
        warmup_steps: optimiser steps of linear warm-up (``onecycle``: of its rising part;
            0 = 30 % of the run, as torch's ``OneCycleLR``).
        select: the validation figure that picks ``best.pt``; None = by task (``val_abs_rel``
            for depth, ``val_miou`` for seg, ``val_loss`` for both; see :attr:`selected`).
        sync_bn: under DDP, synchronise BatchNorm statistics across processes (CUDA only).
        image_size: (H, W) the network sees; filled in by the trainer from the data.
        num_classes: segmentation classes; filled in by the trainer from the data.
        num_cameras: robots N; filled in by the trainer from the data.
    """

    data: tuple[str, ...] = setting(
        help="dataset directory; repeat to train on several together", metavar="DIR")
    val_data: tuple[str, ...] = setting(
        (), "validation dataset; repeat for several; with it or --test-data every frame of "
        "--data trains (no split by shard)", metavar="DIR")
    test_data: tuple[str, ...] = setting(
        (), "test dataset of an explicit split (recorded in run.json); repeat for several",
        metavar="DIR")
    model: str = setting("mp-pose", "network", choices=MODELS)
    task: str = setting("both", "depth, segmentation, or both heads on one decoder",
                        choices=TASKS)
    out: str | None = setting(None, "run folder (default runs/MODEL-TASK)")
    epochs: int = setting(20, low=1, high=1e6)
    batch_size: int = setting(4, "frames (each with all N robots) per step, per process",
                              low=1, high=4096)
    lr: float = setting(2e-4, "Adam learning rate (peak of --schedule)", low=0, high=10.0)
    weight_decay: float = setting(0.0, low=0, high=10.0)
    seed: int = setting(0, low=0, high=2**63 - 1)
    workers: int = setting(0, "DataLoader worker processes", low=0, high=256)
    cache_mb: int = setting(1024, "MB of read frames the training and the validation split "
                            "each keep in memory for later epochs (0 = read every time)",
                            group=_SPEED, low=0, high=1 << 30)
    device: str = setting("auto", choices=DEVICES)
    resume: bool = setting(False, "continue from OUT/last.pt")
    force: bool = setting(False, "overwrite an existing run folder")
    width_mult: float = setting(1.0, "MobileNetV2 width multiplier (1.0 = ImageNet model)",
                                group=_MODEL, low=0, high=8.0)
    feature_channels: int | None = setting(
        None, "node feature channels C (default 1280 * max(1, width-mult))", group=_MODEL,
        low=1, high=4096)
    encoder_weights: str | None = setting(
        None, "torchvision mobilenet_v2 state dict to start the encoder from", group=_MODEL,
        metavar="FILE")
    levels: int = setting(1, "message-passing levels L", group=_MODEL, low=1, high=8)
    heads: int = setting(2, "attention heads D (mp-att)", group=_MODEL, low=1, high=64)
    film_hidden: int = setting(128, "hidden width of the FiLM network (mp-pose)", group=_MODEL,
                               low=1, high=4096)
    message_init: str = setting(
        "paper", "paper: each message-passing level replaces a robot's feature by the mean "
        "of what comes in (eq. 9); identity: h + P (mean - h) with a learned 1x1 convolution P "
        "per level that starts at zero, so the network starts as its warm start's baseline "
        "(at P = I it is the paper's level)", group=_MODEL, choices=("paper", "identity"))
    comm_range: float | None = setting(
        None, "keep only edges between robots closer than this (default: all)", group=_MODEL,
        metavar="METRES", low=0, high=1e6)
    decoder_channels: tuple[int, ...] = setting(
        DEFAULT_DECODER_CHANNELS, "widths of the 5 transposed-conv stages", group=_MODEL, low=1,
        high=4096)
    decoder: str = setting("skip", "paper: transposed convs from stride 32 (the paper's); "
                           "skip: adds the encoder's stride-16/8/4 features", group=_MODEL,
                           choices=DECODERS)
    seg_head: str = setting("shared", "segmentation shares the decoder, or has its own",
                            group=_MODEL, choices=SEG_HEADS)
    init: str | None = setting(None, "a checkpoint of another run to start the encoder from",
                               group=_MODEL, metavar="CKPT")
    init_parts: str = setting("encoder", "what --init starts: the encoder, or the encoder and "
                              "the decoder with its heads (same decoder layout)", group=_MODEL,
                              choices=INIT_PARTS)
    depth_scale: float = setting(
        10.0, "metres; depth head outputs depth-scale * softplus(x)", group=_MODEL, low=0,
        high=1e5)
    smooth_weight: float = setting(1e-3, "alpha of the edge-aware smoothness term",
                                   group=_DATA, low=0, high=1e3)
    class_weights: str = setting("none", "cross entropy weights by class: none, or "
                                 "1/sqrt(pixel share) in the training split", group=_DATA,
                                 choices=CLASS_WEIGHTS)
    max_depth: float | None = setting(
        DEFAULT_MAX_DEPTH, "metres; ground truth beyond it is left out of the depth loss and "
        "metrics (evaluate also reports the uncapped figures); 0: no cap", group=_DATA,
        metavar="METRES", low=0, high=1e5)
    resize: tuple[int, int] | None = setting(None, group=_DATA, metavar=("H", "W"), low=8,
                                              high=4096)
    val_fraction: float = setting(0.2, "share of shards held out for validation", group=_DATA,
                                 low=0, high=1)
    test_fraction: float = setting(0.2, "share of shards held out for testing", group=_DATA,
                                  low=0, high=1)
    steps_per_epoch: int | None = setting(None, "cap on training steps per epoch", group=_DATA,
                                          low=1, high=1e9)
    verify: bool = setting(False, "check every shard's sha256 against dataset.json first",
                           group=_DATA)
    progress: bool = setting(True, "no progress bar (by default one is shown)", group=_DATA,
                            flag="--no-progress")
    precision: str = setting(
        "fp32", "fp32; bf16 autocast (CPU or CUDA); fp16 autocast + GradScaler (CUDA only)",
        group=_SPEED, choices=PRECISIONS)
    memory_format: str = setting("channels_last", "layout of weights and activations",
                                 group=_SPEED, choices=MEMORY_FORMATS)
    schedule: str = setting("constant", "learning rate schedule", group=_SPEED,
                            choices=SCHEDULES)
    warmup_steps: int = setting(
        0, "steps of linear lr warm-up (onecycle: its rising part; 0 = 30%% of the run)",
        group=_SPEED, low=0, high=1e9)
    select: str | None = setting(
        None, "validation figure that picks best.pt (default by task: depth val_abs_rel, "
        "seg val_miou, both val_loss)", group=_SPEED, choices=SELECTS)
    sync_bn: bool = setting(False, "under torchrun: SyncBatchNorm across processes (CUDA)",
                            group=_SPEED)
    image_size: tuple[int, int] | None = setting(None, cli=False)
    num_classes: int | None = setting(None, cli=False)
    num_cameras: int | None = setting(None, cli=False)

    def __post_init__(self) -> None:
        # Normalise sequences (JSON gives lists) so configs compare and hash the same.
        set_ = object.__setattr__
        data = (self.data,) if isinstance(self.data, str) else tuple(str(d) for d in self.data)
        set_(self, "data", data)
        for name in ("val_data", "test_data"):
            value = getattr(self, name) or ()
            set_(self, name, (value,) if isinstance(value, str) else tuple(map(str, value)))
        if self.explicit_split:  # the datasets are the split: no shards held out of --data
            set_(self, "val_fraction", 0.0)
            set_(self, "test_fraction", 0.0)
        set_(self, "decoder_channels", tuple(int(c) for c in self.decoder_channels))
        for name in ("resize", "image_size"):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, tuple(int(v) for v in value))
        self._validate()

    def _validate(self) -> None:
        """Raise :class:`ConfigError` for the first setting out of range."""
        def check(ok: bool, name: str, reason: str) -> None:
            if not ok:
                raise ConfigError(name, getattr(self, name), reason)

        check(bool(self.data), "data", "must name at least one dataset directory")
        for f in bounded_fields(TrainConfig):  # finite numbers first: the checks below compare
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            check(value is None or all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                       and math.isfinite(v) for v in values),
                  f.name, "must be a finite number")
        for name in ("val_data", "test_data"):
            shared = set(getattr(self, name)) & set(self.data)
            check(not shared, name, f"must not repeat a training dataset "
                  f"({', '.join(sorted(shared))}): a split shares no frames")
        for f in dataclasses.fields(self):
            choices = f.metadata.get("choices")
            value = getattr(self, f.name)
            if choices and value is not None:
                check(value in choices, f.name, f"must be one of: {', '.join(choices)}")
        for name in ("epochs", "batch_size", "heads", "film_hidden"):
            value = getattr(self, name)
            check(int(value) == value and value >= 1, name, "must be a positive integer")
        check(1 <= self.levels <= 8, "levels", "must be between 1 and 8 (paper: 1 or 2)")
        check(self.workers >= 0, "workers", "must be 0 or more")
        check(self.lr > 0 and math.isfinite(self.lr), "lr", "must be > 0")
        check(self.weight_decay >= 0, "weight_decay", "must be >= 0")
        check(self.width_mult > 0, "width_mult", "must be > 0 (1.0 = ImageNet)")
        check(self.feature_channels is None or self.feature_channels >= 1, "feature_channels",
              "must be a positive integer")
        check(self.comm_range is None or self.comm_range > 0, "comm_range",
              "must be > 0 metres")
        check(len(self.decoder_channels) == DECODER_STAGES and min(self.decoder_channels) >= 1,
              "decoder_channels", f"must be {DECODER_STAGES} positive widths, e.g. "
              f"{','.join(map(str, DEFAULT_DECODER_CHANNELS))}")
        check(self.smooth_weight >= 0, "smooth_weight", "must be >= 0")
        check(self.depth_scale > 0, "depth_scale", "must be > 0 metres")
        check(self.max_depth is None or (self.max_depth > 0 and math.isfinite(self.max_depth)),
              "max_depth", "must be > 0 metres")
        check(self.resize is None or (len(self.resize) == 2 and min(self.resize) >= 8),
              "resize", "must be H W, each at least 8 pixels")
        fractions_ok = 0 <= self.val_fraction < 1 and 0 <= self.test_fraction < 1
        if not fractions_ok or self.val_fraction + self.test_fraction >= 1:
            raise ConfigError(("val_fraction", "test_fraction"),
                              (self.val_fraction, self.test_fraction),
                              "must be in [0, 1) and leave shards to train on")
        check(self.steps_per_epoch is None or self.steps_per_epoch >= 1, "steps_per_epoch",
              "must be a positive integer")
        check(self.warmup_steps >= 0, "warmup_steps", "must be 0 or more")
        for f in bounded_fields(TrainConfig):  # and bounded (the field's low/high), before work
            reason = bound_reason(TrainConfig, f, getattr(self, f.name))
            check(reason is None, f.name, reason or "")
        if self.seg_head == "separate":
            check(self.task == "both", "seg_head", f"needs two heads (task is {self.task!r}); "
                  "use --task both or --seg-head shared")
        if self.init_parts != "encoder":
            check(self.init is not None, "init_parts", "needs --init CKPT (the run to start "
                  "from)")
        if self.class_weights != "none":
            check("seg" in self.tasks, "class_weights", f"needs a segmentation head (task is "
                  f"{self.task!r})")
        if self.select == "val_miou":
            check("seg" in self.tasks, "select", f"needs a segmentation head (task is "
                  f"{self.task!r}); use val_loss or val_abs_rel")
        if self.select == "val_abs_rel":
            check("depth" in self.tasks, "select", f"needs a depth head (task is "
                  f"{self.task!r}); use val_loss or val_miou")

    @property
    def explicit_split(self) -> bool:
        """Whether the split is given as datasets (``val_data``/``test_data``), not fractions."""
        return bool(self.val_data or self.test_data)

    @property
    def tasks(self) -> tuple[str, ...]:
        """The heads the model has: ``("depth",)``, ``("seg",)`` or ``("depth", "seg")``."""
        return ("depth", "seg") if self.task == "both" else (self.task,)

    @property
    def selected(self) -> str:
        """The validation figure that picks ``best.pt``: :attr:`select`, or the task's default
        (a depth model by Abs Rel and a segmentation model by mIoU, the figures the paper
        reports; ``both`` by the validation loss, the one figure that weighs both heads, as
        the optimiser does)."""
        if self.select is not None:
            return self.select
        return {"depth": "val_abs_rel", "seg": "val_miou"}.get(self.task, "val_loss")

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict; :meth:`from_json` inverts it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> TrainConfig:
        """Rebuild from :meth:`to_json` output, ignoring keys this version does not know."""
        names = {f.name for f in dataclasses.fields(cls)}
        known = {**LEGACY_DEFAULTS, **obj}  # older runs predate these fields
        return cls(**{k: v for k, v in known.items() if k in names})

    def architecture(self) -> dict[str, Any]:
        """The fields that fix the network (see :data:`ARCHITECTURE_FIELDS`)."""
        return {name: getattr(self, name) for name in ARCHITECTURE_FIELDS}
