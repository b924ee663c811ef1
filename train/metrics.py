"""Evaluation metrics: depth errors of Eigen et al. and a global confusion matrix for mIoU.

Public API (others call it): :func:`depth_errors`, :class:`DepthErrors`,
:class:`ConfusionMatrix`, :func:`image_confusion`; :class:`GroupMetrics` accumulates both for
the camera groups of an evaluation. Depth errors follow monodepth2's ``compute_errors`` line
by line, computed per image over valid pixels and then averaged over images; the segmentation
scores come from one confusion matrix over the whole evaluation set, never from per-image
averages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
import torch.distributed as dist

from simgen.core.schema import CORRUPTION_NAMES
from train.losses import IGNORE_INDEX, valid_depth

DEPTH_KEYS: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
#: Predictions are clamped up to this many metres so the log and the ratios stay finite.
MIN_DEPTH = 1e-3
#: Camera groups of :class:`GroupMetrics`: every camera, the perturbed ones, the others
#: (available cameras only: a robot that sent nothing is never scored).
GROUPS: tuple[str, ...] = ("all", "noisy", "clean")
#: Per corruption kind (code into ``simgen.core.schema.CORRUPTION_NAMES``, fixed across datasets):
#: the cameras hit by it, and the unperturbed cameras of the frames it hit.
KIND_PARTS: tuple[str, ...] = ("cameras", "others")


def kind_group(code: int, part: str) -> str:
    """The :class:`GroupMetrics` group of corruption ``code``'s ``part`` (KIND_PARTS)."""
    return f"{CORRUPTION_NAMES[code]}/{part}"


def image_errors(
    pred: torch.Tensor, gt: torch.Tensor, max_depth: float | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The 7 errors of each image over its valid pixels, all images at once (float64).

    Valid pixels have ``0 < gt <= max_depth``; predictions are clamped to
    ``[MIN_DEPTH, max_depth]`` (monodepth2's ``evaluate_depth``). ``max_depth=None``: no cap.

    Shapes:
        pred, gt (M, H, W) metres -> errors (M, 7) in :data:`DEPTH_KEYS` order (0 for an image
        without a valid pixel), has_valid (M,) bool.
    """
    pred = pred.detach().double().flatten(1)  # (M, P)
    gt = gt.detach().double().flatten(1)  # (M, P)
    valid = valid_depth(gt, max_depth)  # (M, P)
    count = valid.sum(dim=1)  # (M,)
    n = count.clamp(min=1).double()
    pred = pred.clamp(min=MIN_DEPTH, max=max_depth)
    gt = torch.where(valid, gt, pred)  # invalid pixels: no error, and no 0 in a division

    def mean(x: torch.Tensor) -> torch.Tensor:  # per image, over valid pixels
        return torch.where(valid, x, 0.0).sum(dim=1) / n

    def share(hit: torch.Tensor) -> torch.Tensor:  # of valid pixels; exact counts, as mean's
        return (hit & valid).sum(dim=1).double() / n

    thresh = torch.maximum(gt / pred, pred / gt)
    a1 = share(thresh < 1.25)
    a2 = share(thresh < 1.25**2)
    a3 = share(thresh < 1.25**3)
    diff = gt - pred
    sq = diff**2
    rmse = mean(sq).sqrt()
    rmse_log = mean((gt.log() - pred.log()) ** 2).sqrt()
    abs_rel = mean(diff.abs() / gt)
    sq_rel = mean(sq / gt)
    return torch.stack([abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3], dim=1), count > 0


class DepthErrors:
    """Running mean over images of the per-image depth errors.

    Images without a valid pixel are skipped (not counted).

    Args:
        max_depth: metres; ground truth beyond it is not scored and predictions are clamped to
            it (None = no cap).
    """

    def __init__(self, max_depth: float | None = None) -> None:
        self.max_depth = max_depth
        self.sums = torch.zeros(len(DEPTH_KEYS), dtype=torch.float64)
        self.count = 0

    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """Shapes: pred, gt (B, H, W) metres; gt <= 0 is invalid."""
        errors, has_valid = image_errors(pred.cpu(), gt.cpu(), self.max_depth)
        self.add(errors, has_valid)

    def add(self, errors: torch.Tensor, has_valid: torch.Tensor) -> None:
        """Add the rows of :func:`image_errors` output whose image had a valid pixel."""
        self.sums += errors[has_valid].sum(dim=0)
        self.count += int(has_valid.sum())

    def compute(self) -> dict[str, float]:
        """Mean of each error; NaN for all when no image had a valid pixel."""
        if self.count == 0:
            return {k: math.nan for k in DEPTH_KEYS}
        mean = self.sums / self.count
        return {k: float(v) for k, v in zip(DEPTH_KEYS, mean, strict=True)}


def depth_errors(pred: torch.Tensor, gt: torch.Tensor,
                 max_depth: float | None = None) -> dict[str, float]:
    """Eigen et al.'s depth errors (monodepth2 ``compute_errors``), mean over images.

    Args:
        pred: (B, H, W) predicted depth, metres.
        gt: (B, H, W) ground-truth depth, metres; pixels with ``gt <= 0`` are ignored.
        max_depth: metres; pixels with ``gt > max_depth`` are ignored too and predictions are
            clamped to it (None = no cap).

    Returns:
        ``abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3`` as floats.
    """
    acc = DepthErrors(max_depth)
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
        self.add(image_confusion(pred.reshape(1, -1), gt.reshape(1, -1), self.num_classes,
                                 self.ignore_index)[0])

    def add(self, counts: torch.Tensor) -> None:
        """Add counts ``(K, K)`` (``M[gt, pred]``), e.g. a sum of :func:`image_confusion` rows."""
        self.mat += counts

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


def image_confusion(pred: torch.Tensor, gt: torch.Tensor, num_classes: int,
                    ignore_index: int = IGNORE_INDEX) -> torch.Tensor:
    """Each image's confusion matrix ``M[gt, pred]``, all in one ``bincount``: a group of
    images then sums its rows (the counts :meth:`ConfusionMatrix.update` gives the group's
    pixels, to the pixel, at a third of the time for three groups).

    Shapes:
        pred, gt (M, H, W) integer labels -> (M, K, K) int64.
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ in shape")
    m, n = pred.shape[0], num_classes
    pred = pred.detach().reshape(m, -1).long().cpu()
    gt = gt.detach().reshape(m, -1).long().cpu()
    k = (gt >= 0) & (gt < n) & (gt != ignore_index)
    image = torch.arange(m).unsqueeze(1).expand_as(gt)
    return torch.bincount(((image * n + gt) * n + pred)[k], minlength=m * n * n).view(m, n, n)


class GroupMetrics:
    """Depth errors (capped, and uncapped beside them) and a confusion matrix for all cameras,
    noisy ones and clean ones, plus the mean loss; and the same per corruption kind, for the
    cameras it hit and for the unperturbed cameras of the frames it hit (:func:`kind_group`).

    Unavailable cameras (``available`` False: the robot sent nothing) are left out of every
    group and counted in ``unavailable``.

    Args:
        tasks: the model's heads.
        num_classes: K.
        max_depth: metres, the cap of the headline depth errors.
    """

    def __init__(self, tasks: tuple[str, ...], num_classes: int,
                 max_depth: float | None = None) -> None:
        self.tasks = tasks
        self.max_depth = max_depth
        # Every group exists on every process (DDP sums them by name), fixed by the code list.
        self.groups: tuple[str, ...] = GROUPS + tuple(
            kind_group(code, part) for code in range(1, len(CORRUPTION_NAMES))
            for part in KIND_PARTS)
        self.depth = {g: DepthErrors(max_depth) for g in self.groups}
        self.uncapped = {g: DepthErrors() for g in self.groups}
        self.conf = {g: ConfusionMatrix(num_classes) for g in self.groups}
        #: frames each corruption code appeared in (index = code)
        self.kind_frames = torch.zeros(len(CORRUPTION_NAMES), dtype=torch.int64)
        self.unavailable = 0
        self.loss_sum = 0.0
        self.frames = 0

    def _masks(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """group -> (B*N,) bool mask of the camera images it scores in this batch."""
        noisy = batch["noisy"].cpu()  # (B, N)
        available = batch["available"].cpu().bool() if "available" in batch \
            else torch.ones_like(noisy)
        self.unavailable += int((~available).sum())
        masks = {"all": available, "noisy": noisy & available, "clean": ~noisy & available}
        if "corruption" in batch:
            codes = batch["corruption"].cpu().long()  # (B, N)
            for code in codes.unique().tolist():
                if code == 0 or code >= len(CORRUPTION_NAMES):
                    continue
                hit = codes == code  # (B, N)
                frames = hit.any(dim=1, keepdim=True)  # (B, 1)
                self.kind_frames[code] += int(frames.sum())
                masks[kind_group(code, "cameras")] = hit & available
                masks[kind_group(code, "others")] = frames & ~noisy & available
        return {g: m.flatten() for g, m in masks.items()}

    def update(self, out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> None:
        """Add a batch: ``out`` of the model, ``batch`` with depth, seg and noisy (B, N), and
        optionally ``available`` and ``corruption`` (B, N)."""
        masks = self._masks(batch)
        if "depth" in out:
            pred, gt = out["depth"].cpu().flatten(0, 1), batch["depth"].cpu().flatten(0, 1)
            for errors, acc in ((image_errors(pred, gt, self.max_depth), self.depth),
                                (image_errors(pred, gt), self.uncapped)):
                for g, m in masks.items():
                    acc[g].add(errors[0][m], errors[1][m])
        if "seg" in out:
            pred_seg = out["seg"].argmax(dim=2).cpu().flatten(0, 1)  # (B*N, H, W)
            per_image = image_confusion(pred_seg, batch["seg"].cpu().flatten(0, 1),
                                        self.conf["all"].num_classes)  # (B*N, K, K)
            for g, m in masks.items():
                self.conf[g].add(per_image[m].sum(dim=0))

    def all_reduce(self) -> None:
        """Sum the accumulators over DDP processes (no-op without a process group)."""
        if not (dist.is_available() and dist.is_initialized()):
            return
        for g in self.groups:
            for d in (self.depth[g], self.uncapped[g]):
                t = torch.cat([d.sums, torch.tensor([float(d.count)], dtype=torch.float64)])
                dist.all_reduce(t)
                d.sums, d.count = t[:-1], int(t[-1].item())
            dist.all_reduce(self.conf[g].mat)
        dist.all_reduce(self.kind_frames)
        t = torch.tensor([self.loss_sum, float(self.frames), float(self.unavailable)],
                         dtype=torch.float64)
        dist.all_reduce(t)
        self.loss_sum, self.frames, self.unavailable = float(t[0]), int(t[1]), int(t[2])

    def result(self, group: str, class_names: Sequence[str]) -> dict[str, Any]:
        """Metrics of one group: depth errors (and ``uncapped`` ones) and/or ``miou``,
        ``per_class_iou``, counts."""
        out: dict[str, Any] = {}
        if "depth" in self.tasks:
            out.update(self.depth[group].compute())
            out["images"] = self.depth[group].count
            out["uncapped"] = {**self.uncapped[group].compute(),
                               "images": self.uncapped[group].count}
        if "seg" in self.tasks:
            c = self.conf[group]
            out["miou"] = c.miou()
            out["per_class_iou"] = dict(zip(class_names, c.iou().tolist(), strict=True))
            out["pixels"] = int(c.mat.sum())
        return out

    def by_kind(self, class_names: Sequence[str]) -> dict[str, dict[str, Any]]:
        """Per corruption kind seen: ``{name: {"frames", "cameras": result, "others":
        result}}`` (a ``dropout``'s ``cameras`` is empty: those robots are not scored)."""
        return {
            CORRUPTION_NAMES[code]: {
                "frames": int(self.kind_frames[code]),
                **{part: self.result(kind_group(code, part), class_names)
                   for part in KIND_PARTS},
            }
            for code in range(1, len(CORRUPTION_NAMES)) if self.kind_frames[code] > 0
        }
