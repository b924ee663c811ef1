r"""Feature decoder (paper, Sec. III-E and IV): :math:`y_i = f_{dec}([h_i^0 \| h_i^L])`.

Two kinds (``--decoder``):

- ``paper``: five transposed convolutions from the stride-32 node feature, as the paper
  describes it. Its output can only be as fine as what a 4 x 5 map (at 128 x 160) encodes.
- ``skip``: the same stages, and after each of the first three a 1x1 lateral projection of
  the encoder's own stride-16, 8 and 4 feature is added (FPN / U-Net style), so the map the
  last stages refine is the robot's stride-4 view; message passing still works on the
  stride-32 node features alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: Stride of the map after each of the 5 stages (the input is at stride 32).
STAGE_STRIDES: tuple[int, ...] = (16, 8, 4, 2, 1)


class Decoder(nn.Module):
    r"""Five transposed-conv stages with ReLU, each doubling the map, then one 3x3 conv head per
    task; with ``skip_channels``, lateral 1x1 convolutions of encoder features added after the
    stages at those strides (before the stage's ReLU):

    .. math::
        y_k = \mathrm{ReLU}\big(\mathrm{ConvT}_k(y_{k-1}) + W_k * e_{s_k}\big)

    ``depth = depth_scale * softplus(x)``: positive metres; the scale starts a fresh network in
    the scene's range. Segmentation logits are unnormalised. When the image size is not a
    multiple of the stride the output is resized (bilinear, ``paper``) or cropped (``skip``,
    whose maps are aligned to the encoder's top-left) to exactly (H, W).

    Args:
        in_channels: 2C (``[h^0 || h^L]``).
        channels: widths of the 5 stages.
        num_classes: segmentation classes K (None without a segmentation head).
        depth: whether to build the depth head.
        depth_scale: metres.
        skip_channels: ``{stride: channels}`` of the encoder features to add (None: the
            paper's decoder); strides among :data:`STAGE_STRIDES`.

    Shapes:
        x (B', 2C, h, w), size (H, W), skips ``{s: (B', c_s, ceil(H / s), ceil(W / s))}`` ->
        {"depth": (B', H, W), "seg": (B', K, H, W)}.
    """

    def __init__(
        self,
        in_channels: int,
        channels: tuple[int, ...],
        num_classes: int | None,
        depth: bool,
        depth_scale: float = 10.0,
        skip_channels: dict[int, int] | None = None,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        cin = in_channels
        for c in channels:
            layers += [nn.ConvTranspose2d(cin, c, kernel_size=4, stride=2, padding=1),
                       nn.ReLU(inplace=True)]
            cin = c
        self.up = nn.Sequential(*layers)
        #: lateral projections by stride (empty: the paper's decoder)
        self.lateral = nn.ModuleDict({
            str(s): nn.Conv2d(skip_channels[s], channels[k], kernel_size=1)
            for k, s in enumerate(STAGE_STRIDES) if skip_channels and s in skip_channels
        })
        self.depth_scale = depth_scale
        self.depth_head = nn.Conv2d(cin, 1, 3, padding=1) if depth else None
        self.seg_head = nn.Conv2d(cin, num_classes, 3, padding=1) if num_classes else None

    @property
    def skip_strides(self) -> tuple[int, ...]:
        """Strides of the encoder features this decoder adds (empty for ``paper``)."""
        return tuple(int(s) for s in self.lateral)

    def forward(self, x: torch.Tensor, size: tuple[int, int],
                skips: dict[int, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        size = tuple(int(v) for v in size)
        if self.lateral:
            y = x
            for k, s in enumerate(STAGE_STRIDES):
                y = self.up[2 * k](y)  # (B', c_k, 2 h_k, 2 w_k)
                if str(s) in self.lateral:
                    e = skips[s]  # (B', c_s, ceil(H / s), ceil(W / s)), at most 2 h_k
                    y = y[..., :e.shape[-2], :e.shape[-1]] + self.lateral[str(s)](e)
                y = self.up[2 * k + 1](y)
        else:
            y = self.up(x)  # (B', c_5, 32 h, 32 w)
        out = {}
        if self.depth_head is not None:
            out["depth"] = self.depth_scale * F.softplus(self._fit(self.depth_head(y), size)[:, 0])
        if self.seg_head is not None:
            out["seg"] = self._fit(self.seg_head(y), size)  # (B', K, H, W)
        return out

    def _fit(self, y: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """``y`` at exactly ``size``: cropped when the skips aligned it, else resized."""
        if tuple(y.shape[-2:]) == size:
            return y
        if self.lateral and y.shape[-2] >= size[0] and y.shape[-1] >= size[1]:
            return y[..., :size[0], :size[1]]
        return F.interpolate(y, size=size, mode="bilinear", align_corners=False)
