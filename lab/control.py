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
from lab.stats import HostSpread, beyond, p_text, welch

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


#: The control's metrics: (results key, name, which way is better).
CONTROL_METRICS: tuple[tuple[str, str, str], ...] = (("miou", "mIoU", "↑"),
                                                     ("abs_rel", "Abs Rel", "↓"))
#: Each factor's margin: (label, the cell subtracted, the cell it is subtracted from), a cell
#: being (model, trained on noise).
FACTORS: tuple[tuple[str, tuple[str, bool], tuple[str, bool]], ...] = (
    ("message passing (mp-pose - baseline), trained clean", ("baseline", False),
     ("mp-pose", False)),
    ("message passing (mp-pose - baseline), trained on noise", ("baseline", True),
     ("mp-pose", True)),
    ("noise exposure (noisy - clean), baseline", ("baseline", False), ("baseline", True)),
    ("noise exposure (noisy - clean), mp-pose", ("mp-pose", False), ("mp-pose", True)),
)


def _margin(a: list[float], b: list[float], column: int | str, key: str,
            host: HostSpread) -> str:
    """``[c] margin (p; counts or not)`` of ``b`` over ``a``."""
    if not a or not b:
        return f"[{column}] n/a"
    margin, p = welch(a, b)
    seeds = len(a) > 1 and len(b) > 1
    noise = (statistics.stdev(a) ** 2 + statistics.stdev(b) ** 2) ** 0.5 if seeds else 0
    ok = beyond(margin, key, host, noise, p, seeds=seeds)
    tag = "" if seeds else ", single seed"
    return f"[{column}] {margin:+.4f} ({p_text(p)}{tag}; {'counts' if ok else 'does not count'})"


def control_table(results: Mapping[RunSpec, RunResult], columns: Sequence[int | str],
                  host: HostSpread, source: str) -> str:
    """Markdown: the four cells' mIoU and Abs Rel (mean ± std over seeds) per column, then each
    factor's margin (message passing at fixed training data; noise exposure at a fixed model)
    with its Welch test, against the seeds' and the host spread ``host`` of that metric
    (``source``: where it comes from); then circle and rotation at one seed."""
    head = ["trained on", "method", "seeds"] + [f"{name}{arrow} [{c}]"
                                                for _, name, arrow in CONTROL_METRICS
                                                for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|:--|:--|--:|" + "--:|" * (len(head) - 3)]
    for noise in (False, True):
        for model in CONTROL_MODELS:
            cells = [cell_values(results, SPREAD_FORMATION, model, noise, c, key)
                     for key, _, _ in CONTROL_METRICS for c in columns]
            text = [("n/a" if not v else "{:.4f} ± {:.4f}".format(*mean_std(v))) for v in cells]
            lines.append("| " + " | ".join(["clean + noisy" if noise else "clean", model,
                                            str(len(cells[0])), *text]) + " |")
    notes = []
    for key, name, _ in CONTROL_METRICS:
        for label, a, b in FACTORS:
            parts = [_margin(cell_values(results, SPREAD_FORMATION, *a, c, key),
                             cell_values(results, SPREAD_FORMATION, *b, c, key), c, key,
                             host)
                     for c in columns]
            notes.append(f"- {name}, {label}: " + "; ".join(parts))
    for f in CONTROL_SINGLE:
        for key, name, _ in CONTROL_METRICS:
            row = []
            for c in columns:
                clean, noisy, mp = (cell_values(results, f, m, n, c, key) for m, n in
                                    (("baseline", False), ("baseline", True), ("mp-pose", True)))
                if clean and noisy and mp:
                    row.append(f"[{c}] noise {noisy[0] - clean[0]:+.4f}, "
                               f"message passing {mp[0] - noisy[0]:+.4f}")
            if row:
                notes.append(f"- {DATASET_LABELS[f]} (single seed), {name}: " + "; ".join(row))
    spread = ", ".join(f"{name} {host[key]:.4f}" for key, name, _ in CONTROL_METRICS)
    return ("\n".join(lines) + "\n\nEach factor's margin, mean over seeds, with a Welch test "
            "(mIoU: positive is better; Abs Rel: negative is better); it counts when it is "
            "significant (p < 0.05) and larger than the seeds' spread and the host-to-host "
            f"spread ({spread}; {source}):\n\n" + "\n".join(notes) + "\n")
