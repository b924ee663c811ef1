"""The stride oracle: the mIoU a perfect map at a decoder's output stride could reach.

A decoder that upsamples a stride-s map can only draw what an (H/s, W/s) map holds. The
oracle knows the true class shares of every s x s cell, upsamples those shares back to
(H, W) (bilinear, as the decoder's own resize) and takes the argmax per pixel; its mIoU, from
one global confusion matrix over the split (as :mod:`train.metrics`), is the ceiling of a
network whose output stride is s. At 128 x 160, stride 32 leaves a 4 x 5 map.

Python::

    from train.oracle import dataset_oracle
    dataset_oracle(["data/pose"], split="test")   # {32: {"miou": ..}, 16: {..}, 8: {..}}

The module needs only simgen, numpy, h5py and torch (no model, no training), so the lab can
print it beside each table at the cost of reading the labels; :func:`dataset_oracle` takes the
trainer's own split (:func:`train.data.split_shards`), so its test frames are a run's.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import h5py
import numpy as np
import torch
import torch.nn.functional as F

from simgen.core.shards import read_dataset_json
from train.losses import IGNORE_INDEX  # the label the metrics ignore

#: Output strides the oracle reports by default: the paper's decoder (32), and skips to 16, 8.
ORACLE_STRIDES: tuple[int, ...] = (32, 16, 8)


def cell_shares(seg: torch.Tensor, stride: int, num_classes: int) -> torch.Tensor:
    """True class shares of every ``stride x stride`` cell (cells at the edge are partial,
    as the encoder's rounding up makes them); ignored pixels count for no class.

    Shapes:
        seg (B, H, W) int64 -> (B, K, ceil(H / stride), ceil(W / stride)) float32, each cell
        summing to 1 (0 where all its pixels are ignored).
    """
    valid = seg != IGNORE_INDEX
    onehot = F.one_hot(seg.clamp(max=num_classes - 1) * valid, num_classes)  # (B, H, W, K)
    onehot = (onehot * valid[..., None]).permute(0, 3, 1, 2).float()  # (B, K, H, W)
    # ceil_mode averages an edge cell over the pixels it has, not over stride**2
    return F.avg_pool2d(onehot, stride, stride, ceil_mode=True)


def oracle_prediction(seg: torch.Tensor, stride: int, num_classes: int) -> torch.Tensor:
    """The oracle's map: cell shares upsampled (bilinear) to (H, W), argmax per pixel.

    Shapes:
        seg (B, H, W) int64 -> (B, H, W) int64.
    """
    shares = cell_shares(seg, stride, num_classes)
    up = F.interpolate(shares, size=tuple(seg.shape[-2:]), mode="bilinear",
                       align_corners=False)
    return up.argmax(dim=1)


def confusion(pred: torch.Tensor, gt: torch.Tensor, num_classes: int) -> torch.Tensor:
    """``(K, K)`` int64 confusion matrix, rows ground truth, ignoring :data:`IGNORE_INDEX`
    (torchvision's ``bincount(K * gt + pred)``)."""
    keep = gt != IGNORE_INDEX
    idx = num_classes * gt[keep] + pred[keep]
    return torch.bincount(idx, minlength=num_classes ** 2).view(num_classes, num_classes)


def miou_of(matrix: torch.Tensor, class_names: Sequence[str]) -> dict[str, Any]:
    """mIoU over classes with a non-empty union (as :class:`train.metrics.ConfusionMatrix`).

    Returns:
        ``{"miou", "per_class_iou": {name: iou or None}, "pixels"}``.
    """
    m = matrix.double()
    tp = m.diag()
    union = m.sum(0) + m.sum(1) - tp
    iou = torch.where(union > 0, tp / union.clamp(min=1), torch.full_like(tp, float("nan")))
    present = union > 0
    miou = float(iou[present].mean()) if bool(present.any()) else None
    return {"miou": miou,
            "per_class_iou": {n: (float(v) if bool(p) else None)
                              for n, v, p in zip(class_names, iou, present, strict=True)},
            "pixels": int(m.sum())}


def stride_oracle(segs: Iterable[np.ndarray | torch.Tensor], class_names: Sequence[str],
                  strides: Sequence[int] = ORACLE_STRIDES) -> dict[int, dict[str, Any]]:
    """The oracle's mIoU at each stride over a stream of label maps.

    Args:
        segs: label maps, each (H, W) or (N, H, W) (one frame of N cameras), class indices.
        class_names: the class table (its length is K).
        strides: output strides to score.

    Returns:
        ``{stride: {"miou", "per_class_iou", "pixels"}}``.
    """
    k = len(class_names)
    matrices = {s: torch.zeros(k, k, dtype=torch.int64) for s in strides}
    for seg in segs:
        seg = torch.as_tensor(np.asarray(seg)).long()
        seg = seg.reshape(-1, *seg.shape[-2:])  # (B, H, W)
        for s in strides:
            matrices[s] += confusion(oracle_prediction(seg, s, k), seg, k)
    return {s: miou_of(matrices[s], class_names) for s in strides}


def shard_labels(shards: Sequence[str | os.PathLike],
                 size: tuple[int, int] | None = None) -> Iterable[torch.Tensor]:
    """Each frame's ``seg`` (N, H, W) from shard files, resized (nearest, as the trainer does)
    to ``size`` when given."""
    for path in shards:
        with h5py.File(path, "r") as f:
            for i in range(f["seg"].shape[0]):
                seg = torch.from_numpy(f["seg"][i].astype(np.int64))  # (N, H, W)
                if size is not None and tuple(seg.shape[-2:]) != tuple(size):
                    seg = F.interpolate(seg[:, None].float(), size=tuple(size),
                                        mode="nearest")[:, 0].long()
                yield seg


def dataset_oracle(directories: Sequence[str | os.PathLike], split: str = "test",
                   val_fraction: float = 0.2, test_fraction: float = 0.2,
                   strides: Sequence[int] = ORACLE_STRIDES,
                   size: tuple[int, int] | None = None) -> dict[str, Any]:
    """The stride oracle over one split of datasets, split as the trainer splits them.

    Args:
        directories: dataset directories (pooled; one class table).
        split: ``train | val | test | all``.
        val_fraction, test_fraction: as the run's (``TrainConfig``).
        strides: output strides to score.
        size: (H, W) the labels are resized to (the run's ``--resize``), None = native.

    Returns:
        ``{"split", "frames", "strides": {stride: {"miou", "per_class_iou", "pixels"}}}``.
    """
    from train.data import split_shards  # the trainer's split, so the figures match a run

    shards: list[str] = []
    names: tuple[str, ...] | None = None
    frames = 0
    for d in directories:
        meta = read_dataset_json(d)
        names = names or tuple(meta["class_names"])
        listed = meta["shards"]
        chosen = (range(len(listed)) if split == "all" else
                  split_shards(len(listed), val_fraction, test_fraction)[split])
        shards += [os.path.join(d, listed[i]["file"]) for i in chosen]
        frames += sum(int(listed[i]["frames"]) for i in chosen)
    result = stride_oracle(shard_labels(shards, size), names or (), strides)
    return {"split": split, "frames": frames, "strides": result}
