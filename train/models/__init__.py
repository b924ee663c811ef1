"""Networks of the trainer: MobileNetV2 encoder, message passing, decoder."""

from train.models.net import CollaborativeNet, bandwidth, build_model

__all__ = ["CollaborativeNet", "bandwidth", "build_model"]
