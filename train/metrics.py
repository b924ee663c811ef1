"""Evaluation metrics: depth errors of Eigen et al. and a global confusion matrix for mIoU.

Public API (others call it): :func:`depth_errors`, :class:`DepthErrors`,
:class:`ConfusionMatrix`. Depth errors follow monodepth2's ``compute_errors`` line by line,
computed per image over valid pixels and then averaged over images; the segmentation scores come
from one confusion matrix over the whole evaluation set, never from per-image averages.
"""

from __future__ import annotations

import math

import torch

from train.losses import IGNORE_INDEX

DEPTH_KEYS: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
#: Predictions are clamped up to this many metres so the log and the ratios stay finite.
MIN_DEPTH = 1e-3


def _image_errors(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """The 7 errors of one image, over its valid pixels (gt > 0).

    Shapes:
        pred, gt (P,) valid pixels, metres -> (7,) in :data:`DEPTH_KEYS` order.
    """
    pred = pred.clamp(min=MIN_DEPTH)
    thresh = torch.maximum(gt / pred, pred / gt)
    a1 = (thresh < 1.25).double().mean()
    a2 = (thresh < 1.25**2).double().mean()
    a3 = (thresh < 1.25**3).double().mean()
    rmse = ((gt - pred) ** 2).mean().sqrt()
    rmse_log = ((gt.log() - pred.log()) ** 2).mean().sqrt()
    abs_rel = ((gt - pred).abs() / gt).mean()
    sq_rel = ((gt - pred) ** 2 / gt).mean()
    return torch.stack([abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3])


class DepthErrors:
    """Running mean over images of the per-image depth errors.

    Images without a valid pixel are skipped (not counted).
    """

    def __init__(self) -> None:
        self.sums = torch.zeros(len(DEPTH_KEYS), dtype=torch.float64)
        self.count = 0

    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """Shapes: pred, gt (B, H, W) metres; gt <= 0 is invalid."""
        pred = pred.detach().double().cpu()
        gt = gt.detach().double().cpu()
        for p, g in zip(pred, gt, strict=True):
            valid = g > 0
            if valid.any():
                self.sums += _image_errors(p[valid], g[valid])
                self.count += 1

    def compute(self) -> dict[str, float]:
        """Mean of each error; NaN for all when no image had a valid pixel."""
        if self.count == 0:
            return {k: math.nan for k in DEPTH_KEYS}
        mean = self.sums / self.count
        return {k: float(v) for k, v in zip(DEPTH_KEYS, mean, strict=True)}


def depth_errors(pred: torch.Tensor, gt: torch.Tensor) -> dict[str, float]:
    """Eigen et al.'s depth errors (monodepth2 ``compute_errors``), mean over images.

    Args:
        pred: (B, H, W) predicted depth, metres.
        gt: (B, H, W) ground-truth depth, metres; pixels with ``gt <= 0`` are ignored.

    Returns:
        ``abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3`` as floats.
    """
    acc = DepthErrors()
    acc.update(pred, gt)
    return acc.compute()


class ConfusionMatrix:
    """One global confusion matrix ``M[gt, pred]`` (torchvision references' ``bincount``).

    Args:
        num_classes: K.
        ignore_index: label of pixels that are not scored.
    """

    def __init__(self, num_classes: int, ignore_index: int = IGNORE_INDEX) -> None:
        self.num_classes = num_classes
        self.ignore_index = ignore_index
        self.mat = torch.zeros(num_classes, num_classes, dtype=torch.int64)

    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """Count pixels; ``pred`` and ``gt`` are integer label tensors of one shape."""
        if pred.shape != gt.shape:
            raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ in shape")
        pred = pred.detach().reshape(-1).long().cpu()
        gt = gt.detach().reshape(-1).long().cpu()
        k = (gt >= 0) & (gt < self.num_classes) & (gt != self.ignore_index)
        n = self.num_classes
        self.mat += torch.bincount(n * gt[k] + pred[k], minlength=n * n).view(n, n)

    def iou(self) -> torch.Tensor:
        """Per-class IoU = TP / (TP + FP + FN), NaN where the class is absent from gt and pred.

        Returns:
            (K,) float64.
        """
        m = self.mat.double()
        tp = m.diag()
        union = m.sum(0) + m.sum(1) - tp
        return torch.where(union > 0, tp / union.clamp(min=1), torch.full_like(tp, math.nan))

    def present(self) -> torch.Tensor:
        """(K,) bool: classes in the ground truth or the prediction (non-empty union)."""
        return ~self.iou().isnan()

    def miou(self) -> float:
        """Mean IoU over classes with a non-empty union; NaN when nothing was counted."""
        iou = self.iou()
        keep = ~iou.isnan()
        return float(iou[keep].mean()) if keep.any() else math.nan
