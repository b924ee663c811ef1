"""The stride-oracle ceiling beside each table: the test mIoU of a perfect map at output
strides 32, 16 and 8 (each cell's true class shares, upsampled), i.e. the most a decoder of
that stride can score on these test flights.

The trainer computes it (:func:`train.oracle.dataset_oracle`, also behind
``scripts/stride_oracle.py``); this module asks it per stride and words the line beside the
tables.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from train.oracle import dataset_oracle

#: Output strides of the ceiling: the paper's decoder (32) and the skip decoder's (<= 8).
STRIDES: tuple[int, ...] = (32, 16, 8)


def stride_ceilings(datasets: Sequence[Path], split: str = "all",
                    strides: Sequence[int] = STRIDES) -> dict[int, float]:
    """mIoU of the stride oracle on ``datasets`` (their ``split``) per stride."""
    result = dataset_oracle([str(d) for d in datasets], split=split, strides=tuple(strides))
    return {int(s): float(v["miou"]) for s, v in result["strides"].items()}


def ceiling_line(ceilings: Mapping[int, float], what: str) -> str:
    """One Markdown line: the ceilings of ``what``."""
    parts = ", ".join(f"stride {s}: {v:.3f}" for s, v in sorted(ceilings.items(), reverse=True))
    return f"Stride-oracle ceiling of {what} (mIoU of a perfect map at that stride): {parts}.\n"
