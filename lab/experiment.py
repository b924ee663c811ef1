"""``simgen experiment paper``: the paper's Tables I and II, re-run on simgen's own datasets.

Zhou et al. (RA-L 2022), Sec. V: five robots over an industrial harbour, three datasets
(Industrial-pose, -circle, -rotation), each clean and with the first 1 and 2 cameras perturbed
by six corruptions (motion blur, Gaussian, shot and impulse noise, snow, JPEG). Protocol:
``baseline`` is trained on clean data, ``baseline-mp``, ``mp``, ``mp-pose`` and ``mp-att`` on
all noise levels together; every model is tested on the held-out end of the trajectory at 0, 1
and 2 noisy cameras with Abs Rel, Sq Rel, RMSE (depth) and mIoU (segmentation).

- Table I: Industrial-pose, all five methods.
- Table II: Industrial-circle and Industrial-rotation: baseline, baseline-mp, mp-pose, mp.
- Beyond the paper, camera failures: the Table I models (trained on noise, never on failures)
  tested on Industrial-pose with the first 1 and 2 cameras failed (``simgen corrupt
  --corruptions failures``: blackout, frozen, occlusion, dropout drawn per image); a dropped
  robot sends nothing and is not scored; figures per failure kind beside.

Outputs in ``--out`` (default ``experiments/paper-<scale>``): ``tables.md`` (both tables in
the paper's layout, the paper's numbers beside ours, the formations' overlap, and the paper's
claims checked on our numbers and on the paper's), ``results.json`` (every number with its
config), ``chart.png``, ``curves.png`` (training and validation curves), and ``data/`` and
``runs/``. Rerunning the command skips what is finished (see :mod:`lab`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lab.figures import chart, learning_curves
from lab.runs import RunResult, run_all
from lab.scale import DATASET_LABELS, NOISE_LEVELS, TINY, RunSpec, Scale
from lab.session import (
    Stages,
    add_common_arguments,
    job_threads,
    report_header,
    results_document,
    setup,
)
from lab.tables import METRICS, markdown_table, results_value
from lab.workspace import Workspace, check_split, ensure_copy, prepare_datasets
from simgen.files import write_json_atomic, write_text_atomic
from simgen.overlap import PAPER_OVERLAP_RATIO
from simgen.shards import DATASET_JSON

EXPERIMENTS: tuple[str, ...] = ("paper",)
FORMATIONS: tuple[str, ...] = ("pose", "circle", "rotation")
#: Rows of the paper's tables, in its order.
TABLE_I: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("pose", ("baseline", "baseline-mp", "mp-pose", "mp-att", "mp")),
)
TABLE_II: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("circle", ("baseline", "baseline-mp", "mp-pose", "mp")),
    ("rotation", ("baseline", "baseline-mp", "mp-pose", "mp")),
)
#: Runs of the experiment: every row of both tables, Table I first.
RUNS: tuple[RunSpec, ...] = tuple(
    RunSpec(formation, model) for formation, models in TABLE_I + TABLE_II for model in models
)

#: The paper's numbers (Tables I and II, Industrial datasets): per noise level 0, 1, 2 the
#: values Abs Rel, Sq Rel, RMSE, mIoU.
PAPER: dict[tuple[str, str], tuple[float, ...]] = {
    ("pose", "baseline"): (0.1290, 0.5918, 3.8945, 0.7718, 0.2184, 3.9593, 13.6328, 0.6853,
                           0.3085, 7.5872, 19.8783, 0.6000),
    ("pose", "baseline-mp"): (0.3515, 3.9684, 10.5106, 0.5096, 0.3793, 5.0247, 12.7207, 0.4903,
                              0.4147, 6.5149, 15.8023, 0.4654),
    ("pose", "mp-pose"): (0.1174, 0.5608, 3.7336, 0.7808, 0.1251, 0.6564, 4.1251, 0.7446,
                          0.1277, 0.6276, 4.1556, 0.7436),
    ("pose", "mp-att"): (0.1214, 0.5817, 3.7995, 0.7800, 0.1287, 0.5881, 4.1064, 0.7681,
                         0.1385, 0.6551, 4.2095, 0.7403),
    ("pose", "mp"): (0.1262, 0.6032, 3.8019, 0.7791, 0.1294, 0.6322, 4.1794, 0.7469,
                     0.1317, 0.6360, 4.2854, 0.7380),
    ("circle", "baseline"): (0.0596, 0.0995, 0.7935, 0.7623, 0.1741, 0.4763, 1.9639, 0.6895,
                             0.2941, 0.8912, 2.7556, 0.6144),
    ("circle", "baseline-mp"): (0.4376, 1.4737, 2.4441, 0.5397, 0.5530, 2.4935, 2.7593, 0.5132,
                                0.7293, 4.1689, 3.3767, 0.4886),
    ("circle", "mp-pose"): (0.0576, 0.0930, 0.7880, 0.7662, 0.0827, 0.1359, 0.8923, 0.7362,
                            0.1269, 0.2934, 0.9288, 0.7340),
    ("circle", "mp"): (0.0582, 0.0914, 0.7939, 0.7597, 0.0851, 0.1564, 0.9111, 0.7355,
                       0.1314, 0.2714, 0.9415, 0.7220),
    ("rotation", "baseline"): (0.1107, 0.1340, 0.7338, 0.7631, 0.3182, 0.5354, 1.5238, 0.7107,
                               0.4531, 0.8693, 2.0525, 0.6618),
    ("rotation", "baseline-mp"): (0.4761, 0.8329, 1.8128, 0.6524, 0.7458, 1.3347, 2.0131,
                                  0.6259, 1.1000, 2.0564, 2.3251, 0.5985),
    ("rotation", "mp-pose"): (0.1173, 0.1259, 0.7295, 0.7657, 0.2228, 0.4834, 0.9540, 0.7387,
                              0.2277, 0.2918, 1.0274, 0.7276),
    ("rotation", "mp"): (0.1157, 0.1349, 0.7432, 0.7639, 0.2115, 0.2893, 0.9812, 0.7368,
                         0.2307, 0.2706, 1.0404, 0.7212),
}

#: Scales. Every model gets the same number of optimiser steps at a scale (see Scale).
SCALES: dict[str, Scale] = {
    "tiny": TINY,
    "quick": Scale(
        name="quick", frames=60, frames_per_shard=10, height=96, width=128, resize=None,
        width_mult=0.35, feature_channels=128, decoder_channels=(64, 32, 16, 16, 8),
        film_hidden=32, steps=400, steps_per_epoch=None, batch_size=2, lr=1e-3,
        budget="at most 25 min on a 2-core CPU",
    ),
    "cpu": Scale(
        name="cpu", frames=200, frames_per_shard=20, height=128, width=160, resize=None,
        width_mult=0.5, feature_channels=256, decoder_channels=(128, 64, 32, 16, 16),
        film_hidden=64, steps=800, steps_per_epoch=None, batch_size=4, lr=1e-3,
        budget="about 1.9 h on a 2-core CPU with --jobs 2",
    ),
    # 256x256, MobileNetV2 at full width, the trainer's default Adam at 2e-4 and batch 4; the
    # paper gives no schedule: 3000 steps are 20 passes over the clean training split.
    "paper": Scale(
        name="paper", frames=1000, frames_per_shard=50, height=256, width=256, resize=None,
        width_mult=1.0, feature_channels=None, decoder_channels=(256, 128, 64, 32, 16),
        film_hidden=128, steps=3000, steps_per_epoch=None, batch_size=4, lr=2e-4,
        budget="hours on one GPU",
    ),
}
OUTPUTS: tuple[str, ...] = ("tables.md", "results.json", "chart.png", "curves.png")

#: Camera failures: the failed-camera counts tested, the formation and the models (Table I's).
FAILURE_LEVELS: tuple[int, ...] = (1, 2)
FAILURE_FORMATION = "pose"
FAILURE_MODELS: tuple[str, ...] = ("baseline", "mp", "mp-pose", "mp-att")


# ---------------------------------------------------------------------------------------------
# Numbers: ours and the paper's, behind one accessor


Value = Callable[[str, str, int, str], "float | None"]


def paper_value(dataset: str, method: str, noisy: int, key: str) -> float | None:
    """The paper's number of (dataset label, method, noisy cameras, metric key)."""
    formation = {v: k for k, v in DATASET_LABELS.items()}.get(dataset, dataset)
    row = PAPER.get((formation, method))
    if row is None:
        return None
    keys = [k for k, _, _ in METRICS]
    return row[NOISE_LEVELS.index(noisy) * len(keys) + keys.index(key)]


def table_rows(table: Sequence[tuple[str, Sequence[str]]]) -> list[tuple[str, str]]:
    return [(DATASET_LABELS[f], m) for f, models in table for m in models]


def side_by_side(table: Sequence[tuple[str, Sequence[str]]], ours: Value) -> str:
    """Our row and the paper's, one under the other; each source ranked on its own."""
    rows = [(d, f"{m} ({src})") for d, m in table_rows(table) for src in ("ours", "paper")]

    def value(dataset: str, label: str, noisy: int, key: str) -> float | None:
        method, src = label.rsplit(" (", 1)
        return (ours if src == "ours)" else paper_value)(dataset, method, noisy, key)

    return markdown_table(rows, value, rank_groups=lambda d, label: d + label.rsplit(" ", 1)[1])


# ---------------------------------------------------------------------------------------------
# The paper's claims, checked on a set of numbers


def _better(a: float | None, b: float | None, higher: bool) -> bool | None:
    if a is None or b is None:
        return None
    return a > b if higher else a < b


def claims(value: Value, overlap: Mapping[str, float | None]) -> list[str]:
    """The paper's findings (Sec. V-C) as counts on ``value``'s numbers.

    1. Message passing with spatial encoding beats the single-robot baseline under noise.
    2. baseline-mp is the worst method.
    3. The spatial encoding (mp-pose over mp) helps more where the views overlap more.

    Returns:
        One Markdown bullet per claim and dataset.
    """
    lines = []
    noisy_cells = [(k, m) for k in NOISE_LEVELS[1:] for m in METRICS]
    for formation, models in TABLE_I + TABLE_II:
        d = DATASET_LABELS[formation]
        wins = [_better(value(d, "mp-pose", k, key), value(d, "baseline", k, key), higher)
                for k, (key, _, higher) in noisy_cells]
        lines.append(f"- {d}: mp-pose beats baseline in {sum(w is True for w in wins)} of "
                     f"{sum(w is not None for w in wins)} cells with 1 or 2 noisy cameras")
        worst, cells = 0, 0
        for k in NOISE_LEVELS:
            for key, _, higher in METRICS:
                vals = {m: value(d, m, k, key) for m in models}
                if any(v is None for v in vals.values()):
                    continue
                cells += 1
                pick = min if higher else max
                worst += vals["baseline-mp"] == pick(vals.values())
        lines.append(f"- {d}: baseline-mp is the worst method in {worst} of {cells} cells")
    gains = {}
    for formation in ("circle", "rotation"):
        d = DATASET_LABELS[formation]
        rel = []
        for k in NOISE_LEVELS:
            for key, _, higher in METRICS:
                a, b = value(d, "mp-pose", k, key), value(d, "mp", k, key)
                if a is not None and b is not None and b != 0:
                    rel.append((a - b) / abs(b) if higher else (b - a) / abs(b))
        gains[formation] = sum(rel) / len(rel) if rel else None
    parts = []
    for formation in ("circle", "rotation"):
        o, g = overlap.get(formation), gains[formation]
        parts.append(f"{DATASET_LABELS[formation]} (overlap "
                     f"{'n/a' if o is None else f'{100 * o:.1f}%'}): "
                     f"{'n/a' if g is None else f'{100 * g:+.1f}%'}")
    verdict = ""
    if None not in (*gains.values(), overlap.get("circle"), overlap.get("rotation")):
        d_overlap = overlap["circle"] - overlap["rotation"]
        d_gain = gains["circle"] - gains["rotation"]
        if d_overlap == 0 or d_gain == 0:
            verdict = " -> no difference to compare"
        else:
            verdict = (" -> the larger gain is where the views overlap "
                       + ("more" if (d_overlap > 0) == (d_gain > 0) else "less"))
    lines.append("- mean relative gain of mp-pose over mp (all 12 cells): " + "; ".join(parts)
                 + verdict)
    return lines


# ---------------------------------------------------------------------------------------------
# Camera failures


def failure_dataset(ws: Workspace, formation: str, failed: int) -> Path:
    """``data/<formation>-failed<k>``: the first k cameras failed."""
    return ws.root / "data" / f"{formation}-failed{failed}"


def ensure_failure_dataset(ws: Workspace, formation: str, failed: int,
                           progress: bool) -> tuple[Path, bool]:
    """The clean dataset with its first ``failed`` cameras failed in every frame (one of
    blackout, frozen, occlusion, dropout drawn per image, severity uniform 1..5), unless done.

    Returns:
        (directory, whether it was written now).
    """
    from simgen.corrupt import FAILURES, CorruptSettings

    settings = CorruptSettings(noisy=failed, corruptions=FAILURES, seed=ws.seed)
    return ensure_copy(ws.dataset(formation, 0), failure_dataset(ws, formation, failed),
                       settings, progress)


def failure_metrics(ws: Workspace, results: Mapping[RunSpec, RunResult], formation: str,
                    models: Sequence[str], device: str, progress: bool,
                    say: Callable[[str], None] = print,
                    levels: Sequence[int] = FAILURE_LEVELS) -> dict[str, dict[int, dict[str, Any]]]:
    """``evaluate`` of each model's ``best.pt`` on the test split of the failure datasets,
    cached in the run folder's ``failures.json`` (kept while the run and the datasets are the
    same).

    Returns:
        ``{model: {failed cameras: evaluate() result}}``.
    """
    import json

    from train import api

    out: dict[str, dict[int, dict[str, Any]]] = {}
    for model in models:
        spec = RunSpec(formation, model)
        if spec not in results:
            continue
        run = results[spec]
        cache = run.directory / "failures.json"
        key = {"run": run.config, "data": {
            str(k): json.loads((failure_dataset(ws, formation, k) / DATASET_JSON).read_text())
            ["shards"] for k in levels}}
        if cache.is_file():
            stored = json.loads(cache.read_text())
            if stored.get("key") == json.loads(json.dumps(key)):
                out[model] = {int(k): v for k, v in stored["metrics"].items()}
                say(f"  {model}: failures evaluated earlier; kept")
                continue
        metrics = {k: api.evaluate(run.directory / "best.pt", [failure_dataset(ws, formation, k)],
                                   split="test", device=device, progress=progress)
                   for k in levels}
        write_json_atomic(cache, {"key": key, "metrics": {str(k): v for k, v in metrics.items()}})
        out[model] = metrics
    return out


def failure_tables(metrics: Mapping[str, Mapping[int, Mapping[str, Any]]],
                   formation: str, levels: Sequence[int] = FAILURE_LEVELS) -> str:
    """The failure table (the paper's layout, [k] = failed cameras; figures over the cameras
    that sent data) and, per failure kind, Abs Rel and mIoU of the failed cameras and of the
    healthy cameras of the frames with that failure (on the dataset of the most failed
    cameras)."""
    from simgen.corrupt import FAILURES

    label = DATASET_LABELS[formation]
    rows = [(label, m) for m in metrics]

    def value(dataset: str, method: str, failed: int, key: str) -> float | None:
        v = metrics.get(method, {}).get(failed, {}).get(key)
        return None if v is None or not math.isfinite(v) else float(v)

    def fmt(v: Any) -> str:
        return "n/a" if v is None or not math.isfinite(v) else f"{v:.4f}"

    head = ["method"] + [f"{kind} {what}" for kind in FAILURES
                         for what in ("Abs Rel↓ failed", "Abs Rel↓ others", "mIoU↑ others")]
    lines = ["| " + " | ".join(head) + " |", "|:--|" + "--:|" * (len(head) - 1)]
    for model, by_level in metrics.items():
        kinds = by_level.get(max(levels), {}).get("by_kind", {})
        cells = []
        for kind in FAILURES:
            k = kinds.get(kind, {})
            cells += [fmt(k.get("cameras", {}).get("abs_rel")),
                      fmt(k.get("others", {}).get("abs_rel")),
                      fmt(k.get("others", {}).get("miou"))]
        lines.append("| " + " | ".join([model, *cells]) + " |")
    return (markdown_table(rows, value, noise_levels=levels) + "\n"
            f"Per failure kind, {max(levels)} failed camera(s) ('failed': the cameras "
            "with that failure, n/a for dropout, whose robot sends nothing and is not scored; "
            "'others': the healthy cameras of the frames it hit):\n\n" + "\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------------------
# Reports


def overlap_figures(ws: Workspace) -> dict[str, dict[str, Any]]:
    """``simgen overlap`` of each formation's clean dataset (its rendered poses)."""
    from simgen.overlap import overlap_of_dataset

    out = {}
    for formation in FORMATIONS:
        j = overlap_of_dataset(ws.dataset(formation, 0)).to_json()
        out[formation] = {k: j[k] for k in ("overlap_ratio", "union_over_sum", "union_m2",
                                           "sum_m2", "frames", "max_range_m")}
        out[formation]["paper_overlap_ratio"] = PAPER_OVERLAP_RATIO.get(formation)
    return out


def overlap_table(overlap: Mapping[str, Mapping[str, Any]]) -> str:
    def pct(x: float | None) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"

    lines = ["| dataset | overlap 1 − union/sum (ours) | (paper) | union/sum (ours) |",
             "|:--|--:|--:|--:|"]
    for formation, o in overlap.items():
        lines.append(f"| {DATASET_LABELS[formation]} | {pct(o['overlap_ratio'])} | "
                     f"{pct(o['paper_overlap_ratio'])} | {pct(o['union_over_sum'])} |")
    return "\n".join(lines) + "\n"


def tables_markdown(results: Mapping[RunSpec, RunResult], overlap: Mapping[str, Any],
                    header: str, failures: str | None = None) -> str:
    ours = results_value(results)
    ratio = {f: o["overlap_ratio"] for f, o in overlap.items()}
    note = ("\nBest in **bold**, second <u>underlined</u> (per dataset and column); "
            "[k] = number of noisy cameras; RMSE in metres, Sq Rel in metres.\n\n")
    parts = [
        "# The paper's Tables I and II on simgen data\n\n", header,
        "\n## Table I: effects of spatial encoding and cross attention (Industrial-pose)\n",
        note, markdown_table(table_rows(TABLE_I), ours),
        "\n## Table II: effect of the overlap between the robots' views\n",
        note, markdown_table(table_rows(TABLE_II), ours),
        "\n## Overlap of the formations (footprints on the ground plane)\n\n",
        overlap_table(overlap),
        *(("\n## Camera failures (beyond the paper; models trained on noise)\n\n"
           "[k] = number of failed cameras (each image: blackout, frozen, occlusion or "
           "dropout); figures over the cameras that sent data.\n\n", failures)
          if failures else ()),
        "\n## Side by side with the paper (Flightmare data; each source ranked on its own)\n",
        "\n### Table I\n\n", side_by_side(TABLE_I, ours),
        "\n### Table II\n\n", side_by_side(TABLE_II, ours),
        "\n## The paper's claims, counted\n",
        "\nOn our numbers:\n\n", "\n".join(claims(ours, ratio)) + "\n",
        "\nOn the paper's numbers:\n\n",
        "\n".join(claims(paper_value, PAPER_OVERLAP_RATIO)) + "\n",
    ]
    return "".join(parts)


def paper_json() -> dict[str, Any]:
    """The paper's numbers as ``{"<formation>/<model>": {"<k>": {metric: value}}}``."""
    keys = [key for key, _, _ in METRICS]
    return {f"{f}/{m}": {str(k): dict(zip(keys, v[4 * i:4 * i + 4], strict=True))
                         for i, k in enumerate(NOISE_LEVELS)}
            for (f, m), v in PAPER.items()}


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simgen experiment``."""
    parser.add_argument("name", choices=EXPERIMENTS, help="the experiment (paper: Tables I, II)")
    size = parser.add_mutually_exclusive_group()
    # Without a size flag: the CPU scale (about 1.9 h on a 2-core CPU). SUPPRESS keeps the
    # help free of "(default: None)"; main() fills in what is absent.
    size.add_argument("--tiny", action="store_const", const="tiny", dest="scale",
                      default=argparse.SUPPRESS, help="a few frames and steps: seconds (tests)")
    size.add_argument("--quick", action="store_const", const="quick", dest="scale",
                      default=argparse.SUPPRESS,
                      help=f"reduced size and schedule, {SCALES['quick'].budget}")
    size.add_argument("--paper-scale", action="store_const", const="paper", dest="scale",
                      default=argparse.SUPPRESS,
                      help="256x256 images, full MobileNetV2 width, 3000 steps: for a GPU; "
                      f"without a size flag: {SCALES['cpu'].budget}")
    parser.add_argument("--out", type=Path, default=argparse.SUPPRESS,
                        help="workspace; without it experiments/paper-<scale>")
    parser.add_argument("--force", action="store_true",
                        help="start the workspace over; without it, what is finished is kept")
    parser.add_argument("--encoder-weights", default=argparse.SUPPRESS,
                        help="torchvision MobileNetV2 state dict to start every encoder from")
    add_common_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen experiment``; returns the exit status."""
    setup(args)
    scale = SCALES[getattr(args, "scale", "cpu")]
    check_split(scale)
    out = getattr(args, "out", None) or Path("experiments") / f"paper-{scale.name}"
    ws = Workspace(out, f"experiment {args.name}", scale, args.seed, args.force, OUTPUTS,
                   renderer=args.renderer)
    ws.open()
    progress = not args.no_progress
    stages = Stages(3 * len(FORMATIONS) + len(FAILURE_LEVELS) + len(RUNS) + 2)
    stages.say(f"simgen experiment {args.name} at scale {scale.name} ({scale.budget}) in {out}: "
               f"{3 * len(FORMATIONS)} datasets, {len(RUNS)} training runs; finished steps are "
               "kept, so an interrupted experiment continues where it stopped")
    prepare_datasets(ws, FORMATIONS, stages, progress)
    weights = getattr(args, "encoder_weights", None)
    for k in FAILURE_LEVELS:
        stages.begin(f"fail {failure_dataset(ws, FAILURE_FORMATION, k)} (first {k} camera(s))")
        if not ensure_failure_dataset(ws, FAILURE_FORMATION, k, progress)[1]:
            stages.say("  already failed; kept")
    results = run_all(ws, RUNS, stages, args.device, progress, weights, jobs=args.jobs,
                      threads=job_threads(args))
    stages.begin(f"test {', '.join(FAILURE_MODELS)} with 1 and 2 failed cameras")
    failed = failure_metrics(ws, results, FAILURE_FORMATION, FAILURE_MODELS, args.device,
                             progress, stages.say)
    stages.begin(f"overlap, tables, chart -> {out}")
    overlap = overlap_figures(ws)
    seconds = stages.elapsed()
    flag = {"tiny": " --tiny", "quick": " --quick", "paper": " --paper-scale"}.get(scale.name, "")
    header = report_header(f"experiment {args.name}{flag}", scale, seconds, results)
    text = tables_markdown(results, overlap, header, failure_tables(failed, FAILURE_FORMATION))
    write_text_atomic(out / "tables.md", text)
    doc = results_document(ws, results, seconds)
    doc.update(overlap=overlap, paper=paper_json(),
               failures={m: {str(k): v for k, v in by.items()} for m, by in failed.items()})
    write_json_atomic(out / "results.json", doc)
    chart(results, FORMATIONS, out / "chart.png")
    learning_curves(results, FORMATIONS, out / "curves.png")
    print(text)
    print(f"wrote {', '.join(str(out / name) for name in OUTPUTS)} in {seconds / 60:.1f} min")
    return 0


__all__ = ["FAILURE_LEVELS", "PAPER", "RUNS", "SCALES", "add_arguments", "claims",
           "ensure_failure_dataset", "failure_metrics", "failure_tables", "main", "paper_value"]
