"""The stride-oracle ceiling beside each table: the test mIoU of a perfect map at output
strides 32, 16 and 8 (each cell's true class shares, upsampled), i.e. the most a decoder of
that stride can score on these test flights.

The trainer computes it (``train.oracle``, with ``scripts/stride_oracle.py``). This module is
the lab's hook: :func:`stride_ceilings` calls the trainer's function when this trainer has it
and returns None otherwise, and the tables then say the ceiling is not available.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

#: Output strides of the ceiling: the paper's decoder (32) and the skip decoder's (<= 8).
STRIDES: tuple[int, ...] = (32, 16, 8)


def oracle_function():
    """The trainer's ``dataset_oracle(directories, split, strides=...)`` (train.oracle), or
    None when this trainer has none."""
    try:
        from train.oracle import dataset_oracle
    except ImportError:
        return None
    return dataset_oracle


def stride_ceilings(datasets: Sequence[Path], split: str = "all",
                    strides: Sequence[int] = STRIDES) -> dict[int, float] | None:
    """mIoU of the stride oracle on ``datasets`` (their ``split``) per stride; None when the
    trainer has no oracle."""
    oracle = oracle_function()
    if oracle is None:
        return None
    result = oracle([str(d) for d in datasets], split=split, strides=tuple(strides))
    return {int(s): float(v["miou"]) for s, v in result["strides"].items()}


def ceiling_line(ceilings: Mapping[int, float] | None, what: str) -> str:
    """One Markdown line: the ceilings of ``what``, or why there are none."""
    if ceilings is None:
        return (f"Stride-oracle ceiling of {what}: not available (this trainer has no "
                "`train.oracle.dataset_oracle`).\n")
    parts = ", ".join(f"stride {s}: {v:.3f}" for s, v in sorted(ceilings.items(), reverse=True))
    return f"Stride-oracle ceiling of {what} (mIoU of a perfect map at that stride): {parts}.\n"
