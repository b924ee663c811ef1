r"""Feature decoder (paper, Sec. III-E and IV): :math:`y_i = f_{dec}([h_i^0 \| h_i^L])`."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Decoder(nn.Module):
    r"""Five transposed-conv stages with ReLU, each doubling the map, then one 3x3 conv head per
    task.

    ``depth = depth_scale * softplus(x)``: positive metres; the scale starts a fresh network in
    the scene's range. Segmentation logits are unnormalised. When the image size is not a
    multiple of 32 the output is resized (bilinear) to exactly (H, W).

    Args:
        in_channels: 2C (``[h^0 || h^L]``).
        channels: widths of the 5 stages.
        num_classes: segmentation classes K (None without a segmentation head).
        depth: whether to build the depth head.
        depth_scale: metres.

    Shapes:
        x (B', 2C, h, w), size (H, W) -> {"depth": (B', H, W), "seg": (B', K, H, W)}.
    """

    def __init__(
        self,
        in_channels: int,
        channels: tuple[int, ...],
        num_classes: int | None,
        depth: bool,
        depth_scale: float = 10.0,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        cin = in_channels
        for c in channels:
            layers += [nn.ConvTranspose2d(cin, c, kernel_size=4, stride=2, padding=1),
                       nn.ReLU(inplace=True)]
            cin = c
        self.up = nn.Sequential(*layers)
        self.depth_scale = depth_scale
        self.depth_head = nn.Conv2d(cin, 1, 3, padding=1) if depth else None
        self.seg_head = nn.Conv2d(cin, num_classes, 3, padding=1) if num_classes else None

    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> dict[str, torch.Tensor]:
        y = self.up(x)  # (B', c_5, 32 h, 32 w)
        out = {}
        if self.depth_head is not None:
            d = self.depth_head(y)
            if tuple(d.shape[-2:]) != tuple(size):
                d = F.interpolate(d, size=size, mode="bilinear", align_corners=False)
            out["depth"] = self.depth_scale * F.softplus(d[:, 0])  # (B', H, W) metres
        if self.seg_head is not None:
            s = self.seg_head(y)
            if tuple(s.shape[-2:]) != tuple(size):
                s = F.interpolate(s, size=size, mode="bilinear", align_corners=False)
            out["seg"] = s  # (B', K, H, W)
        return out
