r"""Task losses (paper, eq. 10-13), each the mean over robots.

.. math::
    L = \frac{1}{N} \sum_{i=1}^{N} F_{loss}(x_i, y_i, y_i^*)

Depth: smooth L1 on valid pixels plus :math:`\alpha` times the edge-aware smoothness;
segmentation: cross entropy; ``--task both`` adds the two.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

#: Label that the loss and the metrics ignore (unused by simgen's class table, which has 11).
IGNORE_INDEX = 255
#: beta of the smooth L1 (eq. 12), in the loss's depth unit (``--depth-scale``, 10 m by
#: default): quadratic below 1 unit, linear above (torch's default), so 10 m in metres.
SMOOTH_L1_BETA = 1.0


def valid_depth(gt: torch.Tensor, max_depth: float | None = None) -> torch.Tensor:
    """Pixels with ground truth: ``0 < gt``, and ``gt <= max_depth`` when a cap is given.

    Shapes:
        gt (...) metres -> (...) bool.
    """
    valid = gt > 0
    if max_depth is not None:
        valid &= gt <= max_depth
    return valid


def smooth_l1_valid(pred: torch.Tensor, gt: torch.Tensor,
                    max_depth: float | None = None) -> torch.Tensor:
    """Smooth L1 over valid pixels (:func:`valid_depth`), averaged per image (eq. 12).

    An image without a valid pixel contributes 0. Predictions are not clamped: a clamp would
    stop the gradient of a prediction beyond the cap on a pixel within it.

    Shapes:
        pred, gt (B', H, W) metres -> (B',).
    """
    valid = valid_depth(gt, max_depth).to(pred.dtype)
    per_pixel = F.smooth_l1_loss(pred, gt, reduction="none", beta=SMOOTH_L1_BETA)
    return (per_pixel * valid).sum(dim=(1, 2)) / valid.sum(dim=(1, 2)).clamp(min=1.0)


def edge_aware_smoothness(depth: torch.Tensor, rgb: torch.Tensor) -> torch.Tensor:
    r"""Edge-aware smoothness (eq. 13), per image.

    .. math::
        L_s = |\partial_x \hat{y}| e^{-|\partial_x x|} + |\partial_y \hat{y}| e^{-|\partial_y x|}

    with :math:`\hat{y} = y / \bar{y}`, the depth divided by its image mean (as monodepth2's
    ``get_smooth_loss`` does with disparity): the term is then unitless and the same
    ``--smooth-weight`` suits any scene scale. Image gradients are averaged over channels.

    Shapes:
        depth (B', H, W) metres, rgb (B', 3, H, W) in [0, 1] -> (B',).
    """
    d = depth / depth.mean(dim=(1, 2), keepdim=True).clamp(min=1e-6)
    dx = (d[:, :, 1:] - d[:, :, :-1]).abs()  # (B', H, W-1)
    dy = (d[:, 1:, :] - d[:, :-1, :]).abs()  # (B', H-1, W)
    ix = (rgb[:, :, :, 1:] - rgb[:, :, :, :-1]).abs().mean(dim=1)  # (B', H, W-1)
    iy = (rgb[:, :, 1:, :] - rgb[:, :, :-1, :]).abs().mean(dim=1)  # (B', H-1, W)
    return (dx * torch.exp(-ix)).mean(dim=(1, 2)) + (dy * torch.exp(-iy)).mean(dim=(1, 2))


def depth_loss(
    pred: torch.Tensor, gt: torch.Tensor, rgb: torch.Tensor, smooth_weight: float,
    depth_unit: float = 1.0, max_depth: float | None = None,
) -> torch.Tensor:
    """Eq. 11, mean over all robots of all frames.

    The smooth L1 is taken on depths in units of ``depth_unit`` metres (the trainer passes
    ``--depth-scale``, 10 m). In metres, a harbour's depths (20 m below the drone to 1 km at
    the horizon) give an L1 of tens, which drowns the cross entropy (about 1-2) of ``--task
    both`` and leaves segmentation at two or three classes; in 10 m units both are O(1).
    Ground truth beyond ``max_depth`` metres is left out (None = no cap).

    Shapes:
        pred, gt (B, N, H, W) metres, rgb (B, N, 3, H, W) in [0, 1] (None when
        ``smooth_weight`` is 0) -> scalar.
    """
    p, g = pred.flatten(0, 1), gt.flatten(0, 1)
    cap = None if max_depth is None else max_depth / depth_unit
    per_robot = smooth_l1_valid(p / depth_unit, g / depth_unit, cap)
    if smooth_weight:
        per_robot = per_robot + smooth_weight * edge_aware_smoothness(p, rgb.flatten(0, 1))
    return per_robot.mean()


def seg_loss(logits: torch.Tensor, gt: torch.Tensor,
             class_weights: torch.Tensor | None = None) -> torch.Tensor:
    """Cross entropy (eq. 14); every robot image has H x W pixels, so the pixel mean equals the
    mean over robots of each robot's mean.

    With ``class_weights`` each pixel's term is weighted by its true class's weight and the
    sum divided by the sum of those weights (torch's weighted mean), so the loss stays a mean.

    Shapes:
        logits (B, N, K, H, W), gt (B, N, H, W) int64, class_weights (K,) -> scalar.
    """
    x, y = logits.flatten(0, 1), gt.flatten(0, 1)  # (B', K, H, W), (B', H, W)
    # Over dim 1 in whatever layout the logits come (channels-last included): torch 2.13's
    # log-softmax over rows of K = 11 classes, the (B' H W, K) view of channels-last logits,
    # takes 3.7x as long forward and backward (63 against 17 ms for 20 images of 128 x 160
    # on 2 cores; bench/train.py --paired prints the loss in `step_ms`).
    return F.cross_entropy(x, y, weight=class_weights, ignore_index=IGNORE_INDEX)


def sqrt_inverse_weights(counts: torch.Tensor) -> torch.Tensor:
    r"""Class weights :math:`w_k \propto 1 / \sqrt{f_k}` from pixel counts, normalised so that
    the pixel-weighted mean weight is 1 (:math:`\sum_k f_k w_k = 1`): the loss keeps its
    scale, and a rare class weighs more per pixel without the common ones vanishing.

    A class with no pixel gets the weight of the rarest class that has some.

    Shapes:
        counts (K,) pixels per class -> (K,) float32.
    """
    counts = counts.double()
    share = counts / counts.sum().clamp(min=1.0)  # f_k
    present = share > 0
    if not bool(present.any()):
        return torch.ones_like(share, dtype=torch.float32)
    w = torch.where(present, share.clamp(min=1e-12).rsqrt(), torch.zeros_like(share))
    w[~present] = w[present].max()
    return (w / (share * w).sum()).float()


def total_loss(
    outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], rgb: torch.Tensor,
    smooth_weight: float, depth_unit: float = 1.0, max_depth: float | None = None,
    class_weights: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Losses of the heads present in ``outputs``, and their sum under ``"loss"``.

    Computed in float32 whatever the outputs' dtype (bf16 / fp16 autocast).
    """
    parts: dict[str, torch.Tensor] = {}
    if "depth" in outputs:
        parts["depth_loss"] = depth_loss(outputs["depth"].float(), batch["depth"], rgb,
                                         smooth_weight, depth_unit, max_depth)
    if "seg" in outputs:
        parts["seg_loss"] = seg_loss(outputs["seg"].float(), batch["seg"], class_weights)
    parts["loss"] = sum(parts.values())
    return parts
