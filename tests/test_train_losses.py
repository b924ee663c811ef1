"""Losses: valid-pixel smooth L1, edge-aware smoothness, mean over robots; overfit a batch."""

from __future__ import annotations

import pytest
import torch

from train.data import FrameDataset, denormalize, open_datasets
from train.losses import depth_loss, edge_aware_smoothness, seg_loss, smooth_l1_valid, total_loss
from train.models import CollaborativeNet

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_smooth_l1_ignores_invalid_pixels():
    gt = torch.tensor([[[0.0, 2.0], [2.0, 2.0]]])
    pred = torch.tensor([[[100.0, 2.5], [2.0, 4.0]]])
    # valid: 0.5 -> 0.5 * 0.25 = 0.125 (quadratic), 0 -> 0, 2 -> 2 - 0.5 = 1.5 (linear)
    assert smooth_l1_valid(pred, gt).item() == pytest.approx((0.125 + 0 + 1.5) / 3)
    assert smooth_l1_valid(pred, torch.zeros_like(gt)).item() == 0.0


def test_smoothness_is_zero_for_constant_depth_and_lower_at_image_edges():
    rgb = torch.zeros(1, 3, 4, 4)
    assert edge_aware_smoothness(torch.full((1, 4, 4), 5.0), rgb).item() == 0.0
    depth = torch.zeros(1, 4, 4) + 1.0
    depth[:, :, 2:] = 3.0  # a step in x
    flat = edge_aware_smoothness(depth, rgb)
    edged = rgb.clone()
    edged[:, :, :, 2:] = 1.0  # the image has an edge at the same place
    assert edge_aware_smoothness(depth, edged) < flat


def test_depth_loss_is_mean_over_robots():
    gt = torch.full((1, 2, 2, 2), 2.0)
    pred = gt.clone()
    pred[0, 1] = 2.5  # robot 1 off by 0.5 everywhere: 0.125; robot 0 perfect
    rgb = torch.zeros(1, 2, 3, 2, 2)
    assert depth_loss(pred, gt, rgb, smooth_weight=0.0).item() == pytest.approx(0.0625)


def test_seg_loss_and_total():
    logits = torch.zeros(1, 2, 3, 2, 2)
    gt = torch.zeros(1, 2, 2, 2, dtype=torch.long)
    assert seg_loss(logits, gt).item() == pytest.approx(torch.log(torch.tensor(3.0)).item())
    parts = total_loss({"seg": logits, "depth": torch.ones(1, 2, 2, 2)},
                       {"seg": gt, "depth": torch.ones(1, 2, 2, 2)},
                       torch.zeros(1, 2, 3, 2, 2), 0.0)
    assert parts["loss"].item() == pytest.approx(parts["seg_loss"].item())


def test_tiny_model_overfits_one_batch(synthetic_dataset):
    ds = synthetic_dataset(frames=2, frames_per_shard=2, cameras=3, height=32, width=32)
    data = FrameDataset(open_datasets([str(ds)]), "all")
    batch = torch.utils.data.default_collate([data[0], data[1]])
    torch.manual_seed(0)
    net = CollaborativeNet("mp-pose", ("depth", "seg"), 3, 11, (32, 32), width_mult=0.25,
                           feature_channels=16, decoder_channels=(16, 16, 16, 16, 16))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    rgb = denormalize(batch["image"])
    losses = []
    for _ in range(30):
        out = net(batch["image"], batch["p_ij"], batch["adjacency"])
        loss = total_loss(out, batch, rgb, 1e-3)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses[::10]


def test_depth_loss_in_units_of_the_depth_scale():
    """An error of 30 m everywhere: smooth L1 29.5 in metres, 2.5 in units of 10 m."""
    gt = torch.full((1, 2, 4, 4), 50.0)
    pred = gt + 30.0
    rgb = torch.zeros(1, 2, 3, 4, 4)
    assert depth_loss(pred, gt, rgb, smooth_weight=0.0).item() == pytest.approx(29.5)
    assert depth_loss(pred, gt, rgb, 0.0, depth_unit=10.0).item() == pytest.approx(2.5)
