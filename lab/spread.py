"""Beside the tables: the seed spread (the same run at several training seeds, mean ± std)
and the decoder ablation (the paper's decoder against the skip decoder)."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

from lab.result import RunResult, unseen_key
from lab.scale import DATASET_LABELS, NOISE_LEVELS, RunSpec
from lab.tables import markdown_table

#: The runs of the seed spread and of the decoder ablation: the formation and the models.
SPREAD_FORMATION = "pose"
SPREAD_MODELS: tuple[str, ...] = ("baseline", "mp-pose")
#: The columns of the spread: (metrics key, heading, higher is better).
SPREAD_METRICS: tuple[tuple[str, str, bool], ...] = (("abs_rel", "Abs Rel↓", False),
                                                     ("miou", "mIoU↑", True))


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for a single value)."""
    mean = statistics.fmean(values)
    return mean, statistics.stdev(values) if len(values) > 1 else 0.0


def seed_values(results: Mapping[RunSpec, RunResult], model: str, column: int | str,
                key: str) -> list[float]:
    """The figure of every seed of ``model`` on the spread's formation (scale decoder)."""
    out = []
    for spec, r in results.items():
        if (spec.formation, spec.model, spec.decoder) == (SPREAD_FORMATION, model, None):
            v = r.value(column, key)
            if v is not None:
                out.append(v)
    return out


def spread_table(results: Mapping[RunSpec, RunResult], columns: Sequence[int | str]) -> str:
    """Markdown: per model, mean ± std over its seeds of Abs Rel and mIoU at each column
    (noise level or unseen harbour), then mp-pose's margin over the baseline against the
    noise of its seeds."""
    def cell(values: list[float]) -> str:
        if not values:
            return "n/a"
        m, s = mean_std(values)
        return f"{m:.4f} ± {s:.4f}"

    head = ["method", "seeds"] + [f"{label} [{c}]" for c in columns
                                  for _, label, _ in SPREAD_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|:--|--:|" + "--:|" * (len(head) - 2)]
    for model in SPREAD_MODELS:
        n = len(seed_values(results, model, columns[0], "miou"))
        cells = [cell(seed_values(results, model, c, key)) for c in columns
                 for key, _, _ in SPREAD_METRICS]
        lines.append("| " + " | ".join([model, str(n), *cells]) + " |")
    notes = []
    for c in columns:
        a, b = (seed_values(results, m, c, "miou") for m in SPREAD_MODELS)
        if len(a) > 1 and len(b) > 1:
            margin = statistics.fmean(b) - statistics.fmean(a)
            noise = math.hypot(mean_std(a)[1], mean_std(b)[1])
            verdict = "exceeds" if abs(margin) > noise else "does not exceed"
            notes.append(f"[{c}] {margin:+.4f} ({verdict} the seeds' spread, "
                         f"√(σ²+σ²) = {noise:.4f})")
    text = "\n".join(lines) + "\n"
    if notes:
        text += ("\nmIoU margin of mp-pose over the baseline (mean over seeds): "
                 + "; ".join(notes) + ".\n")
    return text


def ablation_table(results: Mapping[RunSpec, RunResult], decoder: str | None,
                   other: str, columns: Sequence[int | str]) -> str:
    """The paper's layout for the ablation runs: each spread model with the scale's decoder
    (``decoder``, the table's run) and with ``other``."""
    label = DATASET_LABELS[SPREAD_FORMATION]
    by_row = {}
    for spec, r in results.items():
        if spec.formation != SPREAD_FORMATION or spec.model not in SPREAD_MODELS or spec.seed:
            continue
        name = spec.decoder or decoder or "default"
        by_row[(label, f"{spec.model} ({name} decoder)")] = r
    rows = [(label, f"{m} ({d} decoder)") for m in SPREAD_MODELS
            for d in (decoder or "default", other) if (label, f"{m} ({d} decoder)") in by_row]

    def value(dataset: str, method: str, column: int | str, key: str) -> float | None:
        r = by_row.get((dataset, method))
        return None if r is None else r.value(column, key)

    return markdown_table(rows, value, noise_levels=columns)


def columns_of(results: Mapping[RunSpec, RunResult]) -> list[int | str]:
    """The noise levels, then the unseen harbour's columns the runs have."""
    extra = [unseen_key(k) for k in NOISE_LEVELS
             if any(unseen_key(k) in r.metrics for r in results.values())]
    return [*NOISE_LEVELS, *extra]
