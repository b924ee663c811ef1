"""One frame through a trained model: inputs, ground truth and predictions of every robot.

::

    from train.predict import predict
    p = predict("runs/mp-pose/best.pt", "data/circle-noisy2", index=0, split="test")
    p.pred_depth[0]  # (H, W) metres, robot 0

The checkpoint and datasets are opened by :func:`train.checkpoint.open_checkpoint`, the path
:func:`train.api.evaluate` takes, so the frame is read exactly as training and evaluation read
it (same split, size, normalisation and communication graph).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from train.checkpoint import open_checkpoint
from train.data import denormalize
from train.device import inference_precision
from train.loop import EVAL_KEYS, forward, to_device


@dataclass
class Prediction:
    """One frame through one model, all robots.

    Attributes:
        rgb: (N, H, W, 3) uint8, the (possibly corrupted) input at the network's size.
        depth: (N, H, W) float32 metres, ground truth (0 = invalid).
        seg: (N, H, W) int64 ground-truth classes.
        pred_depth: (N, H, W) float32 metres; None for a segmentation-only model.
        pred_seg: (N, H, W) int64 classes; None for a depth-only model.
        noisy: (N,) bool, cameras perturbed in this frame.
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    pred_depth: np.ndarray | None
    pred_seg: np.ndarray | None
    noisy: np.ndarray


@torch.no_grad()
def predict(checkpoint: str | os.PathLike, data: str | os.PathLike, index: int = 0,
            split: str = "test", device: str = "cpu") -> Prediction:
    """Run a checkpoint on sample ``index`` of ``split`` of one dataset.

    Args:
        checkpoint: ``best.pt`` or ``last.pt`` of a run (no other file is read).
        data: one dataset directory.
        index: sample within the split.
        split: ``all | train | val | test``.
        device: ``auto | cpu | cuda``.

    Raises:
        UsageError: a bad checkpoint, a dataset that does not fit the model, an empty split.
        IndexError: ``index`` beyond the split.
    """
    run = open_checkpoint(checkpoint, [data], split, device)
    if not 0 <= index < len(run.dataset):
        raise IndexError(f"index {index}: the {split} split of {data} has "
                         f"{len(run.dataset)} frames")
    sample = run.dataset[index]
    run.dataset.close()
    batch = to_device({k: v[None] for k, v in sample.items()}, run.device, EVAL_KEYS)
    precision = inference_precision(run.config.precision, run.device)
    out = {k: v[0].float().cpu() for k, v in forward(run.model, batch, run.device,
                                                     precision).items()}
    rgb = (denormalize(sample["image"]).clamp(0, 1) * 255).round().byte()  # (N, 3, H, W)
    return Prediction(
        rgb=rgb.permute(0, 2, 3, 1).numpy(),
        depth=sample["depth"].numpy(), seg=sample["seg"].numpy(),
        pred_depth=out["depth"].numpy() if "depth" in out else None,
        pred_seg=out["seg"].argmax(dim=1).numpy() if "seg" in out else None,
        noisy=sample["noisy"].numpy(),
    )
