"""Learning rate over a run: ``constant``, ``cosine`` or ``onecycle``, with linear warm-up.

The rate of every optimiser step is a pure function of the step's index
(:func:`lr_factor`), so a resumed run continues on the same curve with no scheduler state.
"""

from __future__ import annotations

import math

#: ``onecycle`` starts at lr / ONECYCLE_DIV and ends at lr / (ONECYCLE_DIV * ONECYCLE_FINAL_DIV)
#: (torch's ``OneCycleLR`` defaults: ``div_factor=25``, ``final_div_factor=1e4``).
ONECYCLE_DIV = 25.0
ONECYCLE_FINAL_DIV = 1e4
#: ``onecycle`` without ``warmup_steps``: the rising share of the run (``OneCycleLR``'s
#: ``pct_start``).
ONECYCLE_RISE = 0.3


def _cos(start: float, end: float, t: float) -> float:
    """Cosine from ``start`` (t = 0) to ``end`` (t = 1)."""
    return end + (start - end) / 2 * (1 + math.cos(math.pi * min(max(t, 0.0), 1.0)))


def lr_factor(schedule: str, step: int, total_steps: int, warmup_steps: int = 0) -> float:
    """Multiplier of the peak learning rate at optimiser step ``step`` (0-based).

    ``constant``: ``(step + 1) / warmup`` during warm-up, then 1.
    ``cosine``: the same warm-up, then ``(1 + cos(pi t)) / 2`` with
    ``t = (step - warmup) / (total - warmup)``, towards 0 at the end of the run.
    ``onecycle``: cosine from 1/25 at step 0 up to 1 at step ``warmup - 1`` (``warmup`` 0 =
    30 % of the run), then cosine down to 1/25e4 at the last step: torch's ``OneCycleLR``
    (``anneal_strategy="cos"``, ``pct_start = warmup / total``).

    Args:
        schedule: ``constant | cosine | onecycle``.
        step: index of the step, 0 .. total_steps - 1.
        total_steps: optimiser steps of the whole run.
        warmup_steps: linear warm-up (``onecycle``: the rising part).
    """
    if schedule == "onecycle":
        peak = (warmup_steps or ONECYCLE_RISE * total_steps) - 1  # step of the peak (float)
        low = 1 / ONECYCLE_DIV
        if step <= peak:
            return _cos(low, 1.0, step / peak if peak > 0 else 1.0)
        return _cos(1.0, low / ONECYCLE_FINAL_DIV, (step - peak) / max(total_steps - 1 - peak, 1))
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if schedule == "cosine":
        return _cos(1.0, 0.0, (step - warmup_steps) / max(1, total_steps - warmup_steps))
    return 1.0
