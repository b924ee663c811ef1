"""The 2 x 2 control: trained on noise x message passing, on pose at every seed of
the spread: the baseline and mp-pose each trained on clean data only and on every noise level,
from the same warm start for the same steps; on circle and rotation the noise-trained baseline
at one seed. It tells how much of mp-pose's margin under noise is message passing and how much
having seen noise."""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence

from lab.result import RunResult
from lab.scale import DATASET_LABELS, RunSpec
from lab.spread import SPREAD_FORMATION, mean_std
from lab.stats import HOST_SPREAD, beyond, p_text, welch

CONTROL_MODELS: tuple[str, str] = ("baseline", "mp-pose")
#: Formations with the noise-trained baseline at one seed besides pose.
CONTROL_SINGLE: tuple[str, ...] = ("circle", "rotation")


def control_runs(seeds: int) -> tuple[RunSpec, ...]:
    """The control's runs beyond the tables and the spread: the other cell of each model on
    pose at every seed, then the noise-trained baseline on circle and rotation."""
    pose = tuple(RunSpec(SPREAD_FORMATION, m, seed=s, noise=m == "baseline")
                 for s in range(seeds) for m in CONTROL_MODELS)
    return pose + tuple(RunSpec(f, "baseline", noise=True) for f in CONTROL_SINGLE)


def cell_values(results: Mapping[RunSpec, RunResult], formation: str, model: str, noise: bool,
                column: int | str, key: str = "miou") -> list[float]:
    """The figure of every seed of one cell (the scale's decoder)."""
    out = []
    for spec, r in results.items():
        if (spec.formation, spec.model, spec.decoder) == (formation, model, None) \
                and spec.trained_on_noise == noise:
            v = r.value(column, key)
            if v is not None:
                out.append(v)
    return out


#: The control's metrics: (results key, column label).
CONTROL_METRICS: tuple[tuple[str, str], ...] = (("miou", "mIoU↑"), ("abs_rel", "Abs Rel↓"))


def control_table(results: Mapping[RunSpec, RunResult], columns: Sequence[int | str]) -> str:
    """Markdown: the four cells' mIoU and Abs Rel (mean ± std over seeds) per column, then each
    factor's margin (message passing at fixed training data; noise exposure at a fixed model)
    with its Welch test, against the seeds' and the host spread of that metric; then circle
    and rotation at one seed."""
    head = ["trained on", "method", "seeds"] + [f"{label} [{c}]" for _, label in CONTROL_METRICS
                                                for c in columns]
    width = len(CONTROL_METRICS) * len(columns)
    lines = ["| " + " | ".join(head) + " |", "|:--|:--|--:|" + "--:|" * width]
    for noise in (False, True):
        for model in CONTROL_MODELS:
            cells = [cell_values(results, SPREAD_FORMATION, model, noise, c, key)
                     for key, _ in CONTROL_METRICS for c in columns]
            text = [("n/a" if not v else "{:.4f} ± {:.4f}".format(*mean_std(v))) for v in cells]
            lines.append("| " + " | ".join(["clean + noisy" if noise else "clean", model,
                                            str(len(cells[0])), *text]) + " |")
    notes = []
    factors = [("message passing (mp-pose - baseline), trained clean", False, "mp"),
               ("message passing (mp-pose - baseline), trained on noise", True, "mp"),
               ("noise exposure (noisy - clean), baseline", "baseline", "noise"),
               ("noise exposure (noisy - clean), mp-pose", "mp-pose", "noise")]
    for key, label in CONTROL_METRICS:
        name = label.rstrip("↑↓")
        for text, fixed, factor in factors:
            parts = []
            for c in columns:
                if factor == "mp":
                    a = cell_values(results, SPREAD_FORMATION, "baseline", fixed, c, key)
                    b = cell_values(results, SPREAD_FORMATION, "mp-pose", fixed, c, key)
                else:
                    a = cell_values(results, SPREAD_FORMATION, fixed, False, c, key)
                    b = cell_values(results, SPREAD_FORMATION, fixed, True, c, key)
                if not a or not b:
                    parts.append(f"[{c}] n/a")
                    continue
                margin, p = welch(a, b)
                seeds = len(a) > 1 and len(b) > 1
                noise = ((statistics.stdev(a) ** 2 + statistics.stdev(b) ** 2) ** 0.5
                         if seeds else 0)
                ok = beyond(margin, key, noise, p, seeds=seeds)
                tag = "" if seeds else ", single seed"
                parts.append(f"[{c}] {margin:+.4f} ({p_text(p)}{tag}; "
                             f"{'counts' if ok else 'does not count'})")
            notes.append(f"- {name}, {text}: " + "; ".join(parts))
    single = []
    for f in CONTROL_SINGLE:
        d = DATASET_LABELS[f]
        for key, label in CONTROL_METRICS:
            row = []
            for c in columns:
                clean = cell_values(results, f, "baseline", False, c, key)
                noisy = cell_values(results, f, "baseline", True, c, key)
                mp = cell_values(results, f, "mp-pose", True, c, key)
                if clean and noisy and mp:
                    row.append(f"[{c}] noise {noisy[0] - clean[0]:+.4f}, "
                               f"message passing {mp[0] - noisy[0]:+.4f}")
            if row:
                single.append(f"- {d} (single seed), {label.rstrip('↑↓')}: " + "; ".join(row))
    spread = ", ".join(f"{label.rstrip('↑↓')} {HOST_SPREAD[key]:.4f}"
                       for key, label in CONTROL_METRICS)
    return ("\n".join(lines) + "\n\nEach factor's margin, mean over seeds, with a Welch test "
            "(mIoU: positive is better; Abs Rel: negative is better); it counts when it is "
            "significant (p < 0.05) and larger than the seeds' spread and the host-to-host "
            f"spread ({spread}, one sample):\n\n" + "\n".join(notes + single) + "\n")
