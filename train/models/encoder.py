"""MobileNetV2 feature extractor (Sandler et al. 2018) in plain torch.

The module tree mirrors torchvision's ``mobilenet_v2().features`` exactly (same nesting of
``nn.Sequential``, same layer order), so its ``state_dict`` keys and shapes are torchvision's:
``features.0.0.weight`` ... ``features.18.1.running_var``. A user who downloaded the ImageNet
weights can load them with ``strict=True`` (``--encoder-weights FILE``); torchvision itself is
not needed.
"""

from __future__ import annotations

import torch
from torch import nn

#: (expansion t, output channels c, repeats n, first stride s) of each stage (paper, Table 2).
INVERTED_RESIDUAL_SETTING: tuple[tuple[int, int, int, int], ...] = (
    (1, 16, 1, 1),
    (6, 24, 2, 2),
    (6, 32, 3, 2),
    (6, 64, 4, 2),
    (6, 96, 3, 1),
    (6, 160, 3, 2),
    (6, 320, 1, 1),
)
#: Channels are rounded to multiples of this (torchvision's ``round_nearest``).
ROUND_NEAREST = 8


#: Strides whose features a skip decoder receives (U-Net / FPN laterals).
SKIP_STRIDES: tuple[int, ...] = (16, 8, 4)


def _layer_stride(layer: nn.Module) -> int:
    """The spatial stride of one layer of ``features`` (1 or 2)."""
    convs = [m for m in layer.modules() if isinstance(m, nn.Conv2d)]
    return max(int(m.stride[0]) for m in convs)


def _layer_channels(layer: nn.Module) -> int:
    """Output channels of one layer of ``features``."""
    convs = [m for m in layer.modules() if isinstance(m, nn.Conv2d)]
    return int(convs[-1].out_channels)


def make_divisible(v: float, divisor: int = ROUND_NEAREST) -> int:
    """Round ``v`` to the nearest multiple of ``divisor``, never more than 10% down.

    The rule of the TensorFlow reference that torchvision's ``_make_divisible`` copies; it has
    to match exactly for the channel counts (and so the weights) to match.
    """
    new_v = max(divisor, int(v + divisor / 2) // divisor * divisor)
    if new_v < 0.9 * v:
        new_v += divisor
    return new_v


class ConvBNReLU(nn.Sequential):
    """Conv2d (no bias) -> BatchNorm2d -> ReLU6, keys ``0.weight`` and ``1.*`` like torchvision's
    ``Conv2dNormActivation``."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, groups: int = 1):
        super().__init__(
            nn.Conv2d(cin, cout, kernel, stride, (kernel - 1) // 2, groups=groups, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU6(inplace=True),
        )


class InvertedResidual(nn.Module):
    """Expand (1x1) -> depthwise (3x3) -> project (1x1, linear), residual when shapes allow.

    Shapes:
        input (B, cin, h, w) -> output (B, cout, ceil(h / stride), ceil(w / stride)).
    """

    def __init__(self, cin: int, cout: int, stride: int, expand_ratio: int) -> None:
        super().__init__()
        hidden = int(round(cin * expand_ratio))
        self.use_res_connect = stride == 1 and cin == cout
        layers: list[nn.Module] = []
        if expand_ratio != 1:
            layers.append(ConvBNReLU(cin, hidden, kernel=1))
        layers += [
            ConvBNReLU(hidden, hidden, stride=stride, groups=hidden),
            nn.Conv2d(hidden, cout, 1, 1, 0, bias=False),
            nn.BatchNorm2d(cout),
        ]
        self.conv = nn.Sequential(*layers)
        self.out_channels = cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv(x) if self.use_res_connect else self.conv(x)


class MobileNetV2Encoder(nn.Module):
    """``features`` of MobileNetV2: image -> node feature ``h_i^0``.

    Args:
        width_mult: channel multiplier (1.0 = ImageNet model; 0.25 for tiny CPU tests).
        feature_channels: output channels C; None = torchvision's ``1280 * max(1, width_mult)``.
            Other values change the last 1x1 conv, so ImageNet weights no longer load.

    Shapes:
        input (B, 3, H, W) normalised RGB -> output (B, C, ceil(H / 32), ceil(W / 32)).
        With ``skips=True`` also the lateral features for a skip decoder (:data:`SKIP_STRIDES`):
        ``{16: (B, c16, H/16, W/16), 8: (B, c8, H/8, W/8), 4: (B, c4, H/4, W/4)}``, each
        rounded up like the output.
    """

    def __init__(self, width_mult: float = 1.0, feature_channels: int | None = None) -> None:
        super().__init__()
        cin = make_divisible(32 * width_mult)
        last = feature_channels or make_divisible(1280 * max(1.0, width_mult))
        layers: list[nn.Module] = [ConvBNReLU(3, cin, stride=2)]
        for t, c, n, s in INVERTED_RESIDUAL_SETTING:
            cout = make_divisible(c * width_mult)
            for k in range(n):
                layers.append(InvertedResidual(cin, cout, s if k == 0 else 1, t))
                cin = cout
        layers.append(ConvBNReLU(cin, last, kernel=1))
        self.features = nn.Sequential(*layers)
        self.out_channels = last
        #: {stride: (index of the last layer at that stride, its channels)} for the skips.
        self.taps: dict[int, tuple[int, int]] = {}
        stride = 1
        for i, layer in enumerate(layers):
            stride *= _layer_stride(layer)
            if stride in SKIP_STRIDES:
                self.taps[stride] = (i, _layer_channels(layer))
        # torchvision's initialisation, so a fresh encoder trains like theirs.
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def skip_channels(self) -> dict[int, int]:
        """Channels of the lateral feature at each stride of :data:`SKIP_STRIDES`."""
        return {s: c for s, (_, c) in self.taps.items()}

    def forward(self, x: torch.Tensor, skips: bool = False
                ) -> torch.Tensor | tuple[torch.Tensor, dict[int, torch.Tensor]]:
        if not skips:
            return self.features(x)
        at = {i: s for s, (i, _) in self.taps.items()}
        lateral: dict[int, torch.Tensor] = {}
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in at:
                lateral[at[i]] = x  # the last (deepest) feature at this stride
        return x, lateral

    def load_torchvision(self, path: str) -> None:
        """Load a torchvision MobileNetV2 state dict (``features.*`` keys; a full model's
        ``classifier.*`` keys are dropped) with ``strict=True``."""
        state = torch.load(path, map_location="cpu", weights_only=True)
        state = {k: v for k, v in state.items() if k.startswith("features.")}
        self.load_state_dict(state, strict=True)


def feature_size(height: int, width: int) -> tuple[int, int]:
    """(h, w) of the node feature for an (H, W) image: each stride-2 conv rounds up."""
    h, w = height, width
    for _ in range(5):
        h, w = (h + 1) // 2, (w + 1) // 2
    return h, w
