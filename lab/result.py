"""A finished training run of a workspace: its spec, the config it trained with, its test
metrics at every noise level and its seconds, as ``result.json`` and ``results.json`` hold it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lab.scale import DATASET_LABELS, RunSpec


def unseen_key(noisy: int) -> str:
    """The metrics key of the unseen harbour's flights at ``noisy`` cameras."""
    return "unseen" if noisy == 0 else f"unseen{noisy}"


@dataclass
class RunResult:
    """A finished run: its spec, config and the test metrics of every noise level (keys 0, 1,
    2) and of the unseen harbour (:func:`unseen_key`)."""

    spec: RunSpec
    directory: Path
    config: dict[str, Any]
    metrics: dict[int | str, dict[str, Any]]
    seconds: dict[str, float] = field(default_factory=dict)

    def value(self, noisy: int | str, key: str) -> float | None:
        v = self.metrics.get(noisy, {}).get(key)
        return None if v is None or not math.isfinite(v) else float(v)

    def class_miou(self, noisy: int | str, classes) -> float | None:
        """mIoU over ``classes`` only (those present in every formation, say)."""
        per = self.metrics.get(noisy, {}).get("per_class_iou") or {}
        values = [per.get(c) for c in classes]
        if not values or any(v is None or not math.isfinite(v) for v in values):
            return None
        return float(sum(values) / len(values))

    def to_json(self) -> dict[str, Any]:
        return {
            "formation": self.spec.formation, "model": self.spec.model,
            "seed_offset": self.spec.seed, "decoder_override": self.spec.decoder,
            "noise_override": self.spec.noise,
            "dataset": DATASET_LABELS.get(self.spec.formation, self.spec.formation),
            "trained_on_noise_levels": list(self.spec.train_levels),
            "directory": str(self.directory), "config": self.config,
            "metrics": {str(k): v for k, v in self.metrics.items()}, "seconds": self.seconds,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> RunResult:
        return cls(spec_from_json(obj), Path(obj["directory"]), obj["config"],
                   {int(k) if k.isdigit() else k: v for k, v in obj["metrics"].items()},
                   obj.get("seconds", {}))


def spec_from_json(obj: Mapping[str, Any]) -> RunSpec:
    """The :class:`RunSpec` of one run of ``results.json``: formation, model, seed offset,
    decoder and training data (the keys every version of the file holds)."""
    return RunSpec(obj["formation"], obj["model"], obj.get("seed_offset", 0),
                   obj.get("decoder_override"), obj.get("noise_override"))
