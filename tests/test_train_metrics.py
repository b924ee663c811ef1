"""Metrics against hand-computed cases: depth errors per image, global confusion matrix."""

from __future__ import annotations

import math

import pytest
import torch

from train.metrics import (
    DEPTH_KEYS,
    ConfusionMatrix,
    DepthErrors,
    depth_errors,
    image_confusion,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_perfect_depth():
    gt = torch.rand(2, 4, 5) * 10 + 1
    e = depth_errors(gt.clone(), gt)
    assert set(e) == set(DEPTH_KEYS)
    for k in ("abs_rel", "sq_rel", "rmse", "rmse_log"):
        assert e[k] == pytest.approx(0.0, abs=1e-12)
    assert e["a1"] == e["a2"] == e["a3"] == 1.0


def test_depth_errors_by_hand():
    gt = torch.tensor([[[1.0, 2.0, 0.0, 4.0]]])  # one image, 3 valid pixels (0 = invalid)
    pred = torch.tensor([[[2.0, 2.0, 9.0, 2.0]]])  # ratios 2, 1, 2
    e = depth_errors(pred, gt)
    assert e["abs_rel"] == pytest.approx((1 / 1 + 0 + 2 / 4) / 3)
    assert e["sq_rel"] == pytest.approx((1 / 1 + 0 + 4 / 4) / 3)
    assert e["rmse"] == pytest.approx(math.sqrt((1 + 0 + 4) / 3))
    assert e["rmse_log"] == pytest.approx(math.sqrt(2 * math.log(2) ** 2 / 3))
    assert e["a1"] == pytest.approx(1 / 3)  # only the exact pixel is within 1.25
    assert e["a2"] == pytest.approx(1 / 3)  # 2 > 1.5625
    assert e["a3"] == pytest.approx(1 / 3)  # 1.25**3 = 1.953 < 2 as well


def test_depth_errors_are_per_image_then_mean_over_images():
    gt = torch.zeros(2, 2, 2)
    gt[0] = 1.0  # 4 valid pixels, abs_rel 1 each
    gt[1, 0, 0] = 1.0  # 1 valid pixel, abs_rel 0
    pred = torch.ones(2, 2, 2)
    pred[0] = 2.0
    e = depth_errors(pred, gt)
    assert e["abs_rel"] == pytest.approx(0.5)  # (1 + 0) / 2 images, not 4/5 over pixels


def test_depth_errors_skip_images_without_valid_pixels():
    acc = DepthErrors()
    acc.update(torch.ones(1, 2, 2), torch.zeros(1, 2, 2))
    assert acc.count == 0 and all(math.isnan(v) for v in acc.compute().values())
    acc.update(torch.ones(1, 2, 2), torch.ones(1, 2, 2))
    assert acc.count == 1 and acc.compute()["abs_rel"] == 0.0


def test_confusion_matrix_perfect_and_absent_class():
    cm = ConfusionMatrix(4)
    gt = torch.tensor([[0, 0, 1], [1, 2, 2]])
    cm.update(gt.clone(), gt)
    iou = cm.iou()
    assert iou[:3].tolist() == [1.0, 1.0, 1.0]
    assert math.isnan(iou[3])  # class 3 absent from gt and prediction: NaN, not 1
    assert cm.miou() == 1.0
    assert cm.present().tolist() == [True, True, True, False]


def test_confusion_matrix_by_hand():
    cm = ConfusionMatrix(3, ignore_index=255)
    gt = torch.tensor([0, 0, 1, 1, 255])
    pred = torch.tensor([0, 1, 1, 2, 0])
    cm.update(pred, gt)
    assert cm.mat.tolist() == [[1, 1, 0], [0, 1, 1], [0, 0, 0]]  # ignored pixel not counted
    iou = cm.iou()
    assert iou[0] == pytest.approx(1 / 2)  # tp 1, fn 1
    assert iou[1] == pytest.approx(1 / 3)  # tp 1, fp 1, fn 1
    assert iou[2] == pytest.approx(0.0)  # predicted, never true: union 1, iou 0 (counted)
    assert cm.miou() == pytest.approx((1 / 2 + 1 / 3 + 0) / 3)


def test_confusion_matrix_is_global_not_per_image():
    cm = ConfusionMatrix(2)
    cm.update(torch.tensor([0, 0, 0, 0]), torch.tensor([0, 0, 0, 0]))  # image 1: perfect
    cm.update(torch.tensor([0]), torch.tensor([1]))  # image 2: one pixel wrong
    assert cm.iou()[0] == pytest.approx(4 / 5)
    assert cm.iou()[1] == 0.0
    with pytest.raises(ValueError, match="differ in shape"):
        cm.update(torch.zeros(2), torch.zeros(3))


def test_image_confusion_rows_sum_to_each_groups_matrix():
    """A group's matrix from the per-image rows is the one ConfusionMatrix counts on the group's
    pixels, ignored (255) and out-of-range labels left out alike."""
    g = torch.Generator().manual_seed(0)
    pred = torch.randint(0, 11, (6, 8, 10), generator=g)
    gt = torch.randint(0, 11, (6, 8, 10), generator=g)
    gt[0, :3] = 255
    gt[1, 0, :4] = 11  # not a class of the table
    per_image = image_confusion(pred, gt, 11)
    assert per_image.shape == (6, 11, 11) and per_image.dtype == torch.int64
    assert int(per_image[0].sum()) == 8 * 10 - 3 * 10
    assert int(per_image[1].sum()) == 8 * 10 - 4
    for mask in (torch.ones(6, dtype=torch.bool), torch.tensor([1, 0, 1, 0, 0, 1]).bool(),
                 torch.zeros(6, dtype=torch.bool)):
        direct = ConfusionMatrix(11)
        direct.update(pred[mask], gt[mask])
        summed = ConfusionMatrix(11)
        summed.add(per_image[mask].sum(dim=0))
        assert torch.equal(summed.mat, direct.mat)
    with pytest.raises(ValueError, match="differ in shape"):
        image_confusion(pred, gt[:, :4], 11)
