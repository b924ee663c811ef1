r"""The whole network: encoder -> L levels of messages -> decoder, for every robot at once.

=============  ================================================================================
model          node update
=============  ================================================================================
baseline       none: each robot alone, :math:`h^L = h^0` (zero levels)
baseline-mp    :class:`~train.models.message.ConcatMixer` over all robots, no graph
mp             :class:`~train.models.message.PlainMessage`, L levels
mp-pose        :class:`~train.models.message.PoseMessage` (FiLM of p_ij), L levels
mp-att         :class:`~train.models.message.AttentionMessage` (D heads), L levels
=============  ================================================================================

All share one interface, so the trainer never branches on the model. Every model takes either
decoder (``--decoder paper|skip``): the skips carry each robot's own encoder features, never
another robot's, so what travels between robots is the stride-32 node feature in both.
"""

from __future__ import annotations

import torch
from torch import nn

from train.config import DECODERS, TrainConfig
from train.models.decoder import Decoder
from train.models.encoder import MobileNetV2Encoder, feature_size
from train.models.message import AttentionMessage, ConcatMixer, PlainMessage, PoseMessage


class CollaborativeNet(nn.Module):
    r"""Multi-robot perception network :math:`y_i = f_{dec}([h_i^0 \| h_i^L])`.

    Args:
        model: ``baseline | baseline-mp | mp | mp-pose | mp-att``.
        tasks: ``("depth",)``, ``("seg",)`` or both.
        num_cameras: N (``baseline-mp`` has weights per robot slot).
        num_classes: K.
        image_size: (H, W) (``mp-att``'s score layer depends on the feature size).
        width_mult, feature_channels: of the encoder.
        levels: L.
        heads: D of ``mp-att``.
        film_hidden: of ``mp-pose``.
        decoder_channels: 5 widths.
        depth_scale: metres.
        decoder: ``paper`` or ``skip`` (:mod:`train.models.decoder`).
        seg_head: ``shared`` or ``separate`` (a second decoder for segmentation; two tasks).

    Each default is :class:`~train.config.TrainConfig`'s (what ``simgen train`` runs).

    Shapes:
        image (B, N, 3, H, W), p_ij (B, N, N, 9), adjacency (B, N, N) bool ->
        {"depth": (B, N, H, W) metres, "seg": (B, N, K, H, W) logits}.
    """

    def __init__(
        self,
        model: str,
        tasks: tuple[str, ...],
        num_cameras: int,
        num_classes: int,
        image_size: tuple[int, int],
        width_mult: float = TrainConfig.width_mult,
        feature_channels: int | None = TrainConfig.feature_channels,
        levels: int = TrainConfig.levels,
        heads: int = TrainConfig.heads,
        film_hidden: int = TrainConfig.film_hidden,
        decoder_channels: tuple[int, ...] = TrainConfig.decoder_channels,
        depth_scale: float = TrainConfig.depth_scale,
        decoder: str = TrainConfig.decoder,
        seg_head: str = TrainConfig.seg_head,
        message_init: str = TrainConfig.message_init,
    ) -> None:
        super().__init__()
        if decoder not in DECODERS:
            raise ValueError(f"unknown decoder {decoder!r}: one of {', '.join(DECODERS)}")
        self.model = model
        self.image_size = tuple(image_size)
        self.encoder = MobileNetV2Encoder(width_mult, feature_channels)
        c = self.encoder.out_channels
        size = feature_size(*image_size)
        layers: list[nn.Module]
        if model == "baseline":
            layers = []
        elif model == "baseline-mp":
            layers = [ConcatMixer(c, num_cameras)]
        elif model == "mp":
            layers = [PlainMessage() for _ in range(levels)]
        elif model == "mp-pose":
            layers = [PoseMessage(c, film_hidden) for _ in range(levels)]
        elif model == "mp-att":
            layers = [AttentionMessage(c, size, heads) for _ in range(levels)]
        else:
            raise ValueError(f"unknown model {model!r}")
        self.levels = nn.ModuleList(layers)
        # message_init identity: h + P_l (level_l(h) - h), P_l a 1x1 convolution from zero
        self.mixers = nn.ModuleList(_zero_conv(c) for _ in layers) \
            if message_init == "identity" and layers else None
        skips = self.encoder.skip_channels if decoder == "skip" else None
        separate = seg_head == "separate" and "seg" in tasks and "depth" in tasks
        self.decoder = Decoder(2 * c, tuple(decoder_channels),
                               num_classes if "seg" in tasks and not separate else None,
                               "depth" in tasks, depth_scale, skips)
        self.seg_decoder = (Decoder(2 * c, tuple(decoder_channels), num_classes, False,
                                    depth_scale, skips) if separate else None)

    def forward(
        self, image: torch.Tensor, p_ij: torch.Tensor, adjacency: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        b, n = image.shape[:2]
        skips = None
        if self.decoder.lateral:
            h0, skips = self.encoder(image.flatten(0, 1), skips=True)  # (B*N, C, h, w)
        else:
            h0 = self.encoder(image.flatten(0, 1))  # (B*N, C, h, w)
        h0 = h0.view(b, n, *h0.shape[1:])  # (B, N, C, h, w)
        h = h0
        for i, layer in enumerate(self.levels):
            out = layer(h, p_ij, adjacency)  # (B, N, C, h, w)
            if self.mixers is None:
                h = out
            else:
                h = h + self.mixers[i]((out - h).flatten(0, 1)).reshape(h.shape)
        x = torch.cat([h0, h], dim=2).flatten(0, 1)  # (B*N, 2C, h, w)
        out = self.decoder(x, image.shape[-2:], skips)
        if self.seg_decoder is not None:
            out.update(self.seg_decoder(x, image.shape[-2:], skips))
        return {k: v.view(b, n, *v.shape[1:]) for k, v in out.items()}


def _zero_conv(channels: int) -> nn.Conv2d:
    """A 1x1 convolution whose weights start at zero: its level starts as the identity, and its
    gradient is the message's from the first step (a scalar gate from zero leaves the level's
    own weights without one and, in the default-scale runs, stayed within 0.035 of zero)."""
    conv = nn.Conv2d(channels, channels, 1, bias=False)
    nn.init.zeros_(conv.weight)
    return conv


def build_model(config: TrainConfig) -> CollaborativeNet:
    """The network a (data-completed) config describes."""
    if config.image_size is None or config.num_classes is None or config.num_cameras is None:
        raise ValueError("config.image_size, num_classes and num_cameras come from the data")
    net = CollaborativeNet(
        model=config.model, tasks=config.tasks, num_cameras=config.num_cameras,
        num_classes=config.num_classes, image_size=config.image_size,
        width_mult=config.width_mult, feature_channels=config.feature_channels,
        levels=config.levels, heads=config.heads, film_hidden=config.film_hidden,
        decoder_channels=config.decoder_channels, depth_scale=config.depth_scale,
        decoder=config.decoder, seg_head=config.seg_head, message_init=config.message_init,
    )
    if config.encoder_weights:
        net.encoder.load_torchvision(config.encoder_weights)
    return net


def bandwidth(config: TrainConfig, feature_bytes: int = 4) -> dict[str, float | int]:
    """What the configuration sends per frame, against sharing raw images (paper, Sec. V-E).

    A message is one C x h x w feature map (float32 by default); a level sends one message per
    directed edge of the fully connected graph (N (N - 1)); a raw image is H x W x 3 uint8.
    ``--comm-range`` only ever removes edges, so the figures are upper bounds. ``baseline``
    sends nothing; ``baseline-mp`` gathers every robot's feature once (N messages).

    Returns:
        ``message_bytes``, ``messages_per_frame``, ``bytes_per_frame``, ``raw_image_bytes``,
        ``raw_bytes_per_frame`` (every robot sending its image to every other) and
        ``ratio_message_to_image``.
    """
    from train.models.encoder import make_divisible

    h, w = config.image_size or (0, 0)
    fh, fw = feature_size(h, w)
    c = config.feature_channels or make_divisible(1280 * max(1.0, config.width_mult))
    n = config.num_cameras or 0
    message = c * fh * fw * feature_bytes
    edges = n * (n - 1)
    per_frame = {"baseline": 0, "baseline-mp": n}.get(config.model, edges * config.levels)
    raw = h * w * 3
    return {
        "message_bytes": message,
        "messages_per_frame": per_frame,
        "bytes_per_frame": message * per_frame,
        "raw_image_bytes": raw,
        "raw_bytes_per_frame": raw * edges,
        "ratio_message_to_image": message / raw if raw else float("nan"),
    }
