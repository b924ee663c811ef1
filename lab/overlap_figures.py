"""The formations' overlap (``simgen overlap`` of each formation's rendered poses) beside the
paper's ratios (Sec. V-A)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from lab.paper import PAPER_OVERLAP_RATIO
from lab.scale import DATASET_LABELS
from lab.workspace import Workspace


def overlap_figures(ws: Workspace, formations: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``simgen overlap`` of each formation's clean test flight (its rendered poses)."""
    from simgen.overlap import overlap_of_dataset

    out = {}
    for formation in formations:
        j = overlap_of_dataset(ws.dataset(formation, 0)).to_json()
        out[formation] = {k: j[k] for k in ("overlap_ratio", "union_over_sum", "union_m2",
                                           "sum_m2", "frames", "max_range_m")}
        out[formation]["paper_overlap_ratio"] = PAPER_OVERLAP_RATIO.get(formation)
    return out


def overlap_table(overlap: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: per formation our overlap ratio, the paper's, and union over sum."""
    def pct(x: float | None) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"

    lines = ["| dataset | overlap 1 − union/sum (ours) | (paper) | union/sum (ours) |",
             "|:--|--:|--:|--:|"]
    for formation, o in overlap.items():
        lines.append(f"| {DATASET_LABELS[formation]} | {pct(o['overlap_ratio'])} | "
                     f"{pct(o['paper_overlap_ratio'])} | {pct(o['union_over_sum'])} |")
    return "\n".join(lines) + "\n"
