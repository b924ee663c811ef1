"""How big a workspace is (:class:`Scale`) and what it trains (:class:`RunSpec`).

Every model of a workspace gets the same number of optimiser steps; ``baseline`` trains on
the clean dataset, every other model on all noise levels together (Sec. V-B).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: Numbers of noisy cameras of the paper's Industrial datasets (the first N cameras perturbed).
NOISE_LEVELS: tuple[int, ...] = (0, 1, 2)
#: The paper's dataset names (Sec. V-A) of simgen's formations.
DATASET_LABELS: dict[str, str] = {
    "pose": "Industrial-pose", "circle": "Industrial-circle", "rotation": "Industrial-rotation",
}
#: One colour per model in every chart (matplotlib's tab10), so rows and reports compare.


@dataclass(frozen=True)
class Scale:
    """Sizes of one workspace: the data rendered and the networks trained on it.

    Every model of a workspace gets the same number of optimiser steps, ``steps`` (rounded up
    to whole epochs), so ``baseline`` (trained on the clean third of the data) and the
    message-passing models (trained on all three noise levels) get equal compute; an epoch is
    one pass over a run's training split, or ``steps_per_epoch`` steps of it when that is
    fewer, and ends with a validation pass that picks ``best.pt``.

    Args:
        name: ``tiny``, ``quick``, ... (names the default output directory).
        frames: frames per formation (one trajectory).
        frames_per_shard: frames per shard; the train/val/test split is by shard.
        height, width: rendered image size (``simgen corrupt`` needs at least 32x32).
        resize: (H, W) the networks see; None = the rendered size.
        width_mult: MobileNetV2 width multiplier.
        feature_channels: node feature channels C (None = MobileNetV2's 1280).
        decoder_channels: widths of the decoder's 5 stages.
        film_hidden: hidden width of mp-pose's FiLM network.
        steps: optimiser steps of every run.
        steps_per_epoch: cap on the steps of one epoch (None = a whole pass).
        batch_size: frames (all robots) per step.
        lr: Adam learning rate (the peak of the schedule).
        lr_schedule, warmup_steps: the learning rate over the run (``train --schedule``); a
            cosine decay after a linear warm-up lets a fixed budget of steps end converged.
        select: the validation figure that picks ``best.pt``: mIoU, because on these small
            runs the validation loss bottoms early (its depth term) while mIoU keeps rising
            and Abs Rel stays flat (the demo: epoch 20 of 60 by loss, mIoU 0.115 then 0.155).
        val_fraction, test_fraction: shares of shards held out (validation picks best.pt).
        budget: the wall time this scale is sized for, in words (printed at the start).
    """

    name: str
    frames: int
    frames_per_shard: int
    height: int
    width: int
    resize: tuple[int, int] | None
    width_mult: float
    feature_channels: int | None
    decoder_channels: tuple[int, ...]
    film_hidden: int
    steps: int
    steps_per_epoch: int | None
    batch_size: int
    lr: float = 2e-4
    lr_schedule: str = "cosine"
    warmup_steps: int = 50
    select: str = "val_miou"
    val_fraction: float = 0.2
    test_fraction: float = 0.2
    budget: str = ""

    def __post_init__(self) -> None:
        if self.frames < self.frames_per_shard or self.frames_per_shard < 1:
            raise ValueError(f"scale {self.name}: frames {self.frames} < frames_per_shard "
                             f"{self.frames_per_shard}")

    @property
    def num_shards(self) -> int:
        return -(-self.frames // self.frames_per_shard)

    def train_frames(self) -> int:
        """Frames of one dataset's training split (the split is by shard, as in training)."""
        from train.data import split_shards

        split = split_shards(self.num_shards, self.val_fraction, self.test_fraction)
        return sum(min(self.frames_per_shard, self.frames - i * self.frames_per_shard)
                   for i in split["train"])

    def schedule(self, datasets: int) -> tuple[int, int]:
        """(epochs, steps per epoch) that give :attr:`steps` steps on ``datasets`` datasets."""
        batches = -(-self.train_frames() * datasets // self.batch_size)
        per_epoch = min(batches, self.steps_per_epoch or batches)
        return -(-self.steps // per_epoch), per_epoch

    def formation_config(self, formation: str, seed: int):
        """The :class:`~simgen.formations.FormationConfig` of one formation's trajectory."""
        from simgen.formations import FormationConfig

        return FormationConfig(formation=formation, frames=self.frames, height=self.height,
                               width=self.width, seed=seed)

    def train_config(self, data: Sequence[Path], model: str, out: Path, seed: int,
                     device: str, progress: bool, encoder_weights: str | None = None):
        """The :class:`~train.config.TrainConfig` of one run (task ``both``: one network
        predicts depth and segmentation, as each row of the paper's tables reports both)."""
        from train.config import TrainConfig

        epochs, per_epoch = self.schedule(len(data))
        return TrainConfig(
            data=tuple(str(d) for d in data), model=model, task="both", out=str(out),
            epochs=epochs, batch_size=self.batch_size, lr=self.lr, seed=seed,
            schedule=self.lr_schedule, warmup_steps=min(self.warmup_steps, self.steps // 4),
            select=self.select,
            device=device, width_mult=self.width_mult, feature_channels=self.feature_channels,
            encoder_weights=encoder_weights, decoder_channels=self.decoder_channels,
            film_hidden=self.film_hidden, resize=self.resize, val_fraction=self.val_fraction,
            test_fraction=self.test_fraction, steps_per_epoch=per_epoch,
            progress=progress,
        )

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


#: Seconds per command, for the tests: 2 one-frame shards (train / test) of 32x40 images (the
#: smallest ``simgen corrupt`` takes), a tiny network, one optimiser step.
TINY = Scale(
    name="tiny", frames=2, frames_per_shard=1, height=32, width=40, resize=None,
    width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8), film_hidden=8,
    steps=1, steps_per_epoch=1, batch_size=1, lr=1e-3, val_fraction=0.0, test_fraction=0.5,
    budget="seconds",
)


@dataclass(frozen=True)
class RunSpec:
    """One row of a table: a model trained on one formation's data.

    ``baseline`` is trained on the clean dataset only; every other model on all noise levels
    together (the paper's protocol, Sec. V-B). Both are tested at every noise level.
    """

    formation: str
    model: str

    @property
    def name(self) -> str:
        return f"{self.formation}-{self.model}"

    @property
    def train_levels(self) -> tuple[int, ...]:
        return (0,) if self.model == "baseline" else NOISE_LEVELS

