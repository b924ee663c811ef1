"""Figures: the chart of every metric over noisy cameras, learning curves, qualitative rows."""

from __future__ import annotations

from typing import TYPE_CHECKING

from lab.scale import DATASET_LABELS, NOISE_LEVELS
from lab.tables import METRICS
from simgen.core.files import atomic_path
from train.predict import Prediction

if TYPE_CHECKING:
    from lab.result import RunResult
    from lab.scale import RunSpec

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

MODEL_COLOURS: dict[str, str] = {
    "baseline": "tab:blue", "baseline-mp": "tab:orange", "mp-pose": "tab:green",
    "mp-att": "tab:red", "mp": "tab:purple",
}


def new_figure(width_px: int, height_px: int, dpi: int = 100):
    """An off-screen matplotlib figure of the given size in pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    FigureCanvasAgg(fig)  # off-screen, no pyplot state
    return fig


def save_figure(fig, path: Path) -> None:
    """PNG through a temporary name and a rename."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi)


def plot_metrics(axes_row, results: Mapping[RunSpec, RunResult], formation: str,
                 title: str | None = None) -> None:
    """One axis per metric: the value over the number of noisy cameras, a line per model."""
    for ax, (key, label, _) in zip(axes_row, METRICS, strict=True):
        for spec, r in results.items():
            if spec.formation != formation:
                continue
            ys = [r.value(k, key) for k in NOISE_LEVELS]
            ys = [np.nan if y is None else y for y in ys]
            ax.plot(NOISE_LEVELS, ys, marker="o", label=spec.model,
                    color=MODEL_COLOURS.get(spec.model))
        ax.set_xticks(NOISE_LEVELS)
        ax.set_xlabel("noisy cameras")
        ax.set_title(f"{title + ': ' if title else ''}{label}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    axes_row[0].legend(fontsize=7)


def chart(results: Mapping[RunSpec, RunResult], formations: Sequence[str], path: Path) -> None:
    """``chart.png``: a row per formation, a column per metric."""
    fig = new_figure(4 * 300, 260 * len(formations) + 40)
    axes = fig.subplots(len(formations), len(METRICS), squeeze=False)
    for row, formation in zip(axes, formations, strict=True):
        plot_metrics(row, results, formation, DATASET_LABELS.get(formation, formation))
    fig.tight_layout()
    save_figure(fig, path)


#: Validation curves of :func:`learning_curves`: (metrics.jsonl key, heading).
CURVES: tuple[tuple[str, str], ...] = (
    ("train_loss", "training loss"), ("val_loss", "validation loss"),
    ("val_abs_rel", "validation Abs Rel"), ("val_miou", "validation mIoU"),
)


def read_curves(run_dir: Path) -> list[dict[str, Any]]:
    """The per-epoch records of a run's ``metrics.jsonl`` (empty when there is none)."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def learning_curves(results: Mapping[RunSpec, RunResult], formations: Sequence[str],
                    path: Path) -> None:
    """``curves.png``: per formation (row) training and validation curves over optimiser
    steps, a line per model: whether a run had converged when it stopped, at a glance."""
    fig = new_figure(4 * 300, 260 * len(formations) + 40)
    axes = fig.subplots(len(formations), len(CURVES), squeeze=False)
    for row, formation in zip(axes, formations, strict=True):
        for ax, (key, label) in zip(row, CURVES, strict=True):
            for spec, r in results.items():
                if spec.formation != formation:
                    continue
                records = read_curves(r.directory)
                per_epoch = r.config.get("steps_per_epoch") or 1
                steps = [rec["epoch"] * per_epoch for rec in records if key in rec]
                values = [rec[key] for rec in records if key in rec]
                ax.plot(steps, values, label=spec.model, color=MODEL_COLOURS.get(spec.model),
                        marker="o", markersize=2)
            ax.set_xlabel("optimiser steps")
            ax.set_title(f"{DATASET_LABELS.get(formation, formation)}: {label}", fontsize=9)
            ax.grid(alpha=0.3)
        if row[-1].get_legend_handles_labels()[0]:
            row[-1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def qualitative_rows(fig, grid_rows, predictions: Mapping[int, Mapping[str, Prediction]],
                     camera: int = 0) -> None:
    """Per noise level one row: input, GT depth, GT seg, then depth and seg of each model.

    Args:
        fig: the matplotlib figure.
        grid_rows: one GridSpec row (subplot spec) per noise level.
        predictions: ``predictions[noisy][model]`` (every model saw the same frame).
        camera: the robot shown (camera 0 is noisy whenever any camera is).
    """
    import matplotlib
    from matplotlib.colors import LogNorm

    from simgen.core.palette import colorize_seg

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="black")
    for spec_row, (k, by_model) in zip(grid_rows, predictions.items(), strict=True):
        first = next(iter(by_model.values()))
        gt = first.depth[camera]
        valid = gt[gt > 0]
        lo, hi = (float(valid.min()), float(valid.max())) if valid.size else (0.0, 1.0)
        panels = [(first.rgb[camera], f"input, {k} noisy"
                   + (" (this camera noisy)" if first.noisy[camera] else "")),
                  (np.ma.masked_equal(gt, 0), f"GT depth ({lo:.0f}-{hi:.0f} m, log)"),
                  (colorize_seg(first.seg[camera]), "GT segmentation")]
        for model, p in by_model.items():
            panels.append((np.ma.masked_where(gt <= 0, p.pred_depth[camera]), f"{model} depth"))
            panels.append((colorize_seg(p.pred_seg[camera]), f"{model} segmentation"))
        cells = spec_row.subgridspec(1, len(panels), wspace=0.05)
        for c, (img, title) in enumerate(panels):
            ax = fig.add_subplot(cells[0, c])
            if img.ndim == 2:
                # Log scale: depths span 20..300+ m, and the near field is what shows detail.
                ax.imshow(img, cmap=cmap, norm=LogNorm(max(lo, 0.1), max(hi, lo * 1.01, 0.2)),
                          interpolation="nearest")
            else:
                ax.imshow(img, interpolation="nearest")
            ax.set_title(title, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
