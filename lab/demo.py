"""``simgen demo``: the whole pipeline, small, in minutes on a CPU (a GPU when there is one).

1. render a small ``circle`` dataset and its 1- and 2-noisy-camera versions;
2. train ``baseline`` on the clean data and ``mp-pose`` on all three together, briefly;
3. test both on the held-out end of the trajectory at 0, 1 and 2 noisy cameras;
4. print the table and write ``report.png``: the table as a chart, then per noise level one
   test frame of camera 0 (the first camera to be corrupted): the input, ground-truth depth and
   segmentation, and both models' predictions;
5. one failure row: both models tested with camera 0 failed (blackout, frozen, occlusion or
   dropout per image; a dropped robot sends nothing and is not scored), in ``failures.md``.

Everything goes under ``--out`` (default ``demo/``): ``report.png``, ``table.md``,
``failures.md``, ``results.json``, ``data/`` and ``runs/``. Running it again reuses what is
finished (the report is drawn again); ``--force`` starts over. ``--tiny`` is the same in
seconds (two frames, one training step), for the tests. The machinery is :mod:`lab`, shared with
``simgen experiment``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path

from lab.failures import ensure_failure_dataset, failure_dataset, failure_metrics, failure_tables
from lab.figures import new_figure, plot_metrics, qualitative_rows, save_figure
from lab.result import RunResult
from lab.runs import run_all
from lab.scale import DATASET_LABELS, NOISE_LEVELS, TINY, RunSpec, Scale
from lab.session import (
    add_common_arguments,
    job_threads,
    report_header,
    results_document,
    setup,
)
from lab.stages import Stages
from lab.tables import markdown_table, results_value
from lab.workspace import Workspace, check_split, prepare_datasets
from simgen.core.files import write_json_atomic, write_text_atomic
from simgen.core.flags import add_shared_argument
from train.predict import Prediction, predict

FORMATION = "circle"
RUNS: tuple[RunSpec, ...] = (RunSpec(FORMATION, "baseline"), RunSpec(FORMATION, "mp-pose"))
#: Sized for at most 15 minutes on a 2-core CPU, rendering and corrupting included.
DEMO = Scale(
    name="demo", frames=60, frames_per_shard=10, height=96, width=128, resize=None,
    width_mult=0.35, feature_channels=128, decoder_channels=(64, 32, 16, 16, 8),
    film_hidden=32, steps=1200, steps_per_epoch=None, batch_size=2, lr=1e-3,
    budget="at most 15 min on a 2-core CPU",
)
OUTPUTS: tuple[str, ...] = ("report.png", "table.md", "failures.md", "results.json")
#: The failure row: cameras failed.
FAILED_CAMERAS = 1
#: Report layout in pixels: one image panel's width, the chart row's height.
PANEL_PX = 190
CHART_PX = 300


def report_png(results: Mapping[RunSpec, RunResult],
               predictions: Mapping[int, Mapping[str, Prediction]], path: Path) -> None:
    """``report.png``: the chart of the table on top, one qualitative row per noise level."""
    first = next(iter(next(iter(predictions.values())).values()))
    h, w = first.rgb.shape[1:3]
    panels = 3 + 2 * len(RUNS)
    row_px = int(PANEL_PX * h / w) + 40
    fig = new_figure(panels * PANEL_PX, CHART_PX + row_px * len(predictions) + 40)
    grid = fig.add_gridspec(1 + len(predictions), 1,
                            height_ratios=[CHART_PX] + [row_px] * len(predictions),
                            left=0.04, right=0.99, top=0.92, bottom=0.02, hspace=0.45)
    chart_axes = [fig.add_subplot(s) for s in grid[0].subgridspec(1, 4, wspace=0.3)]
    plot_metrics(chart_axes, results, FORMATION)
    qualitative_rows(fig, [grid[1 + i] for i in range(len(predictions))], predictions)
    fig.suptitle(f"simgen demo: baseline (clean training) vs mp-pose (0/1/2 noisy training), "
                 f"{DATASET_LABELS[FORMATION]} test split", fontsize=11)
    save_figure(fig, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simgen demo``."""
    parser.add_argument("--tiny", action="store_true",
                        help="two frames, tiny images, one training step: seconds (tests)")
    parser.add_argument("--out", type=Path, default=Path("demo"), help="workspace")
    add_shared_argument(parser, "force",
                        help="start over; without it, what an earlier demo finished is reused")
    add_common_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen demo``; returns the exit status."""
    setup(args)
    scale = TINY if args.tiny else DEMO
    check_split(scale)
    ws = Workspace(args.out, "demo", scale, args.seed, args.force, OUTPUTS,
                   renderer=args.renderer)
    ws.open()
    progress = not args.no_progress
    stages = Stages(len(NOISE_LEVELS) + len(RUNS) + 3)
    stages.say(f"simgen demo ({scale.budget}) in {args.out}: render, corrupt, train baseline "
               "and mp-pose, test, report")
    prepare_datasets(ws, (FORMATION,), stages, progress, jobs=args.jobs)
    stages.begin(f"fail {failure_dataset(ws, FORMATION, FAILED_CAMERAS)} (camera 0)")
    if not ensure_failure_dataset(ws, FORMATION, FAILED_CAMERAS, progress)[1]:
        stages.say("  already failed; kept")
    results = run_all(ws, RUNS, stages, args.device, progress, jobs=args.jobs,
                      threads=job_threads(args))
    stages.begin(f"test both with {FAILED_CAMERAS} failed camera")
    failed = failure_metrics(ws, results, FORMATION, [s.model for s in RUNS], args.device,
                             progress, stages.say, levels=(FAILED_CAMERAS,))
    failures_md = failure_tables(failed, FORMATION, levels=(FAILED_CAMERAS,))

    stages.begin(f"predict one test frame per noise level and draw {args.out / 'report.png'}")
    predictions = {
        k: {spec.model: predict(results[spec].directory / "best.pt", ws.dataset(FORMATION, k),
                                device=args.device) for spec in RUNS}
        for k in NOISE_LEVELS
    }
    report_png(results, predictions, args.out / "report.png")
    seconds = stages.elapsed()
    table = markdown_table([(DATASET_LABELS[FORMATION], s.model) for s in RUNS],
                           results_value(results))
    header = report_header("demo" + (" --tiny" if args.tiny else ""), scale, seconds,
                           results)
    write_text_atomic(args.out / "table.md",
                      "# simgen demo\n\n" + header + "\n[k] = number of noisy cameras\n\n" + table)
    write_text_atomic(args.out / "failures.md",
                      "# simgen demo: camera failures\n\n" + header + "\n[k] = number of "
                      "failed cameras; figures over the cameras that sent data\n\n"
                      + failures_md)
    doc = results_document(ws, results, seconds)
    doc["failures"] = {m: {str(k): v for k, v in by.items()} for m, by in failed.items()}
    write_json_atomic(args.out / "results.json", ws.relative(doc))
    print(table)
    print(f"with {FAILED_CAMERAS} failed camera:\n" + failures_md)
    print(f"wrote {args.out / 'report.png'}, {args.out / 'table.md'}, "
          f"{args.out / 'failures.md'} and {args.out / 'results.json'} in "
          f"{seconds / 60:.1f} min")
    return 0
