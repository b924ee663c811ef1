"""Which frames and cameras a command reads: ``--frames A:B`` and ``--cameras 0,2``.

Shared by ``simgen view`` and ``simgen export hf``. A dataset's frames are counted over the
whole dataset (0 .. frames - 1, in shard order); a lone shard's within the shard.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simgen.core.errors import UsageError


def parse_frames(text: str | None) -> slice:
    """``--frames A:B`` as a slice (Python's rules: ``A`` and ``B`` optional, ``B`` excluded,
    negative counts from the end); a bare ``A`` is that one frame.

    Raises:
        UsageError: not of the form ``A:B``, or a step given.
    """
    if text is None or text.strip() in ("", ":"):
        return slice(None)
    parts = text.split(":")
    try:
        if len(parts) == 1:
            a = int(parts[0])
            return slice(a, a + 1 if a != -1 else None)
        if len(parts) == 2:
            return slice(*(int(p) if p.strip() else None for p in parts))
    except ValueError:
        pass
    raise UsageError(f"--frames {text!r}: expected A:B (e.g. 0:50, 10:, :20) or one frame index")


def parse_cameras(text: str | None, num_cameras: int) -> list[int]:
    """``--cameras 0,2,4`` as a sorted list of camera indices (None: every camera).

    Raises:
        UsageError: not integers, or an index outside ``0 .. num_cameras - 1``.
    """
    if text is None:
        return list(range(num_cameras))
    try:
        cameras = sorted({int(c) for c in text.split(",") if c.strip()})
    except ValueError:
        raise UsageError(f"--cameras {text!r}: expected camera indices such as 0,2,4") from None
    bad = [c for c in cameras if not 0 <= c < num_cameras]
    if bad or not cameras:
        raise UsageError(f"--cameras {text!r}: cameras are 0..{num_cameras - 1} in this dataset")
    return cameras


@dataclass(frozen=True)
class ShardFrames:
    """The frames of one shard a command reads.

    Attributes:
        shard: the shard file.
        first: global index (over the dataset) of the shard's frame 0.
        local: in-shard indices to read, ascending.
    """

    shard: Path
    first: int
    local: range


def plan_frames(shards: list[Path], meta: Mapping[str, Any] | None, frames: slice,
                frame_counts: list[int] | None = None) -> list[ShardFrames]:
    """The shards and in-shard frames of ``frames`` (global over a dataset).

    Args:
        shards: the dataset's shards in order (one for a lone shard).
        meta: ``dataset.json`` (None for a lone shard: ``frame_counts`` gives its count).
        frames: the global frames to read.
        frame_counts: frames per shard where ``meta`` is None.

    Raises:
        UsageError: the selection holds no frame.
    """
    counts = ([int(s["frames"]) for s in meta["shards"]] if meta is not None
              else list(frame_counts or []))
    total = sum(counts)
    wanted = range(total)[frames]
    if len(wanted) == 0 or wanted.step != 1:
        raise UsageError(f"--frames selects no frame of the {total} there are (0..{total - 1})")
    plan, first = [], 0
    for shard, count in zip(shards, counts, strict=True):
        lo, hi = max(wanted.start, first), min(wanted.stop, first + count)
        if lo < hi:
            plan.append(ShardFrames(shard, first, range(lo - first, hi - first)))
        first += count
    return plan


def iter_frames(plan: list[ShardFrames]) -> Iterator[tuple[Path, int, int]]:
    """(shard, in-shard index, global index) of every planned frame, in order."""
    for part in plan:
        for f in part.local:
            yield part.shard, f, part.first + f


def split_shards(num_shards: int, val_fraction: float, test_fraction: float,
                 remedy: str = "pass --split NAME (e.g. --split train) to put every frame in "
                               "one split, or render more shards") -> dict[str, list[int]]:
    """The split of shard indices into train / val / test, deterministically: the trainer's,
    the lab's and ``export hf``'s (``train.data.split_shards`` is this function).

    The test shards are the last ``S * test_fraction`` (rounded half up), validation the
    ``max(1, S * val_fraction)`` before them (when ``val_fraction > 0``); training gets the
    rest, at least one. Splitting by index means the same trajectory segment lands in the
    same split in a clean dataset and in its corrupted copies (same shard count), so training
    on 0, 1 and 2 noisy cameras together never validates on frames it trained on.

    Args:
        num_shards: shards of the dataset.
        val_fraction, test_fraction: shares of the shards held out.
        remedy: what the error tells the user to do (the calling command's flags).

    Raises:
        UsageError: with fewer shards than the split needs.
    """
    def half_up(x: float) -> int:  # not round(): banker's rounding makes round(2.5) == 2
        return int(x + 0.5)

    n_test = half_up(num_shards * test_fraction)
    n_val = max(1, half_up(num_shards * val_fraction)) if val_fraction > 0 else 0
    if num_shards - n_test - n_val < 1:
        n_test = max(0, num_shards - n_val - 1)
    if num_shards - n_val < 1:
        raise UsageError(f"{num_shards} shard(s) cannot be split into train and validation: "
                         f"{remedy}")
    train = list(range(num_shards - n_test - n_val))
    val = list(range(len(train), len(train) + n_val))
    test = list(range(len(train) + n_val, num_shards))
    return {"train": train, "val": val, "test": test, "all": list(range(num_shards))}
