"""Beside the tables: the seed spread (the same run at several training seeds, mean ± std)
and the decoder ablation (the paper's decoder against the skip decoder)."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

from lab.result import RunResult, unseen_key
from lab.scale import DATASET_LABELS, NOISE_LEVELS, RunSpec
from lab.stats import HostSpread, beyond, p_text, welch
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
        if (spec.formation, spec.model, spec.decoder, spec.noise) == (SPREAD_FORMATION, model,
                                                                       None, None):
            v = r.value(column, key)
            if v is not None:
                out.append(v)
    return out


def spread_table(results: Mapping[RunSpec, RunResult], columns: Sequence[int | str],
                 host_spread: HostSpread, source: str) -> str:
    """Markdown: per model, mean ± std over its seeds of Abs Rel and mIoU at each column
    (noise level or unseen harbour), then mp-pose's margin over the baseline against the
    noise of its seeds and ``host_spread`` (``source``: where it comes from)."""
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
    host = host_spread["miou"]
    for c in columns:
        a, b = (seed_values(results, m, c, "miou") for m in SPREAD_MODELS)
        if len(a) > 1 and len(b) > 1:
            margin, p = welch(a, b)
            noise = math.hypot(mean_std(a)[1], mean_std(b)[1])
            verdict = "exceeds" if abs(margin) > noise else "does not exceed"
            host_word = "exceeds" if abs(margin) > host else "does not exceed"
            counts = "counts" if beyond(margin, "miou", host_spread, noise, p, seeds=True) else \
                "does not count"
            notes.append(f"[{c}] {margin:+.4f} ({verdict} the seeds' spread, "
                         f"√(σ²+σ²) = {noise:.4f}; {host_word} the host spread {host:.4f}; "
                         f"Welch {p_text(p)}; {counts})")
    text = "\n".join(lines) + "\n"
    if notes:
        text += ("\nmIoU margin of mp-pose over the baseline (mean over seeds): "
                 + "; ".join(notes) + ".\n\nA margin counts when the Welch test is "
                 "significant (p < 0.05) and it exceeds both the seeds' spread and the "
                 f"host-to-host spread ({source}).\n")
    return text


def common_classes(results: Mapping[RunSpec, RunResult]) -> list[str]:
    """The classes with an IoU on the clean test flight of every formation's runs (pose has
    sky, circle and rotation may not)."""
    present: dict[str, set[str]] = {}
    for spec, r in results.items():
        per = r.metrics.get(0, {}).get("per_class_iou") or {}
        have = {c for c, v in per.items() if v is not None}
        present[spec.formation] = present.get(spec.formation, have) & have
    sets = list(present.values())
    first = next(iter(results.values()), None)
    order = list(first.metrics.get(0, {}).get("per_class_iou") or {}) if first else []
    return [c for c in order if sets and all(c in s for s in sets)]


def common_classes_table(results: Mapping[RunSpec, RunResult],
                         columns: Sequence[int | str]) -> str:
    """Markdown: per table row, mIoU over all its classes and over the classes present in
    every formation, at each column."""
    classes = common_classes(results)
    head = ["dataset", "method"] + [f"{w} [{c}]" for c in columns for w in ("all", "common")]
    lines = ["| " + " | ".join(head) + " |", "|:--|:--|" + "--:|" * (len(head) - 2)]

    def f(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.4f}"

    for spec, r in results.items():
        cells = [f(x) for c in columns for x in (r.value(c, "miou"), r.class_miou(c, classes))]
        lines.append("| " + " | ".join([DATASET_LABELS.get(spec.formation, spec.formation),
                                        spec.model, *cells]) + " |")
    return (f"common = the mean IoU over the {len(classes)} classes present in every "
            f"formation's test flight ({', '.join(classes) or 'none'}); all = every class the "
            "flight has (the tables' mIoU).\n\n" + "\n".join(lines) + "\n")


def ablation_table(results: Mapping[RunSpec, RunResult], decoder: str | None,
                   other: str, columns: Sequence[int | str]) -> str:
    """The paper's layout for the ablation runs: each spread model with the scale's decoder
    (``decoder``, the table's run) and with ``other``."""
    label = DATASET_LABELS[SPREAD_FORMATION]
    by_row = {}
    for spec, r in results.items():
        if spec.formation != SPREAD_FORMATION or spec.model not in SPREAD_MODELS or spec.seed \
                or spec.noise is not None:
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
