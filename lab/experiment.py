"""``simgen experiment paper``: the paper's Tables I and II, re-run on simgen's own datasets.

Zhou et al. (RA-L 2022), Sec. V: five robots over an industrial harbour, three datasets
(Industrial-pose, -circle, -rotation), each clean and with the first 1 and 2 cameras perturbed
by six corruptions (motion blur, Gaussian, shot and impulse noise, snow, JPEG). Protocol:
``baseline`` is trained on clean data, ``baseline-mp``, ``mp``, ``mp-pose`` and ``mp-att`` on
all noise levels together; every model is tested at 0, 1 and 2 noisy cameras with Abs Rel,
Sq Rel, RMSE (depth) and mIoU (segmentation).

Each formation flies several trajectories (:class:`~lab.scale.Flights`): training flights,
a validation flight and a test flight on different paths over one harbour, and a flight over
another harbour that no model trained on (the unseen-harbour column). Splits fall between
flights, never inside one.

Beside the tables: the stride-oracle ceiling (:mod:`lab.oracle`), the seed spread and the
decoder ablation (:mod:`lab.spread`), camera failures (:mod:`lab.failures`), the overlap
(:mod:`lab.overlap_figures`), the paper's numbers (:mod:`lab.paper`) and its claims counted
with a verdict (:mod:`lab.claims`), laid out by :mod:`lab.report`; what made the numbers
(:mod:`lab.provenance`) goes into ``results.json``. This module holds the experiment's
definition (scales, runs) and its command line.

Outputs in ``--out`` (default ``experiments/paper-<scale>``): ``tables.md``, ``results.json``
(every number with its config and provenance), ``chart.png``, ``curves.png``, and ``data/`` and
``runs/``. Rerunning the command skips what is finished (see :mod:`lab`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from lab.control import control_runs, control_table
from lab.failures import (
    FAILURE_FORMATION,
    FAILURE_LEVELS,
    FAILURE_MODELS,
    ensure_failure_dataset,
    failure_dataset,
    failure_metrics,
    failure_tables,
)
from lab.figures import chart, learning_curves
from lab.oracle import ceiling_line, stride_ceilings
from lab.overlap_figures import overlap_figures
from lab.paper import TABLE_I, TABLE_II, paper_json
from lab.provenance import provenance
from lab.report import tables_markdown
from lab.result import RunResult
from lab.runs import run_all
from lab.scale import (
    TINY,
    Flights,
    RunSpec,
    Scale,
    estimate_seconds,
)
from lab.session import (
    add_common_arguments,
    job_threads,
    report_header,
    results_document,
    setup,
)
from lab.spread import (
    SPREAD_FORMATION,
    SPREAD_MODELS,
    ablation_table,
    columns_of,
    common_classes_table,
    spread_table,
)
from lab.stages import Stages
from lab.stats import host_spread, host_spread_words
from lab.warm import ensure_warm_start, warm_start_summary
from lab.workspace import Workspace, check_split, dataset_stages, prepare_datasets
from simgen import __version__
from simgen.core.errors import UsageError
from simgen.core.files import write_json_atomic, write_text_atomic
from simgen.core.flags import add_shared_argument
from train.config import TrainConfig

EXPERIMENTS: tuple[str, ...] = ("paper",)
FORMATIONS: tuple[str, ...] = ("pose", "circle", "rotation")
#: Runs of the tables: every row of both tables, Table I first.
RUNS: tuple[RunSpec, ...] = tuple(
    RunSpec(formation, model) for formation, models in TABLE_I + TABLE_II for model in models
)
#: The decoders of the ablation; the scales' default is the first (see :data:`SCALES`).
DECODERS: tuple[str, ...] = ("skip", "paper")

#: Scales. Every model gets the same number of optimiser steps at a scale (see Scale). The
#: lab's decoder is ``skip`` (lateral connections from the encoder, output stride <= 8): a
#: 300-step A/B test on pose measured test mIoU 0.068 (paper) -> 0.161 (skip), at the same
#: step time, and the stride-8 oracle's ceiling is 0.56 against stride 32's 0.23.
SCALES: dict[str, Scale] = {
    # One frame per flight: a train, a test and an unseen-harbour flight, two seeds.
    "tiny": replace(TINY, frames=1, flights=Flights(train=1, val=0, test=1, unseen=1),
                    seeds=2, decoder="skip", warm_start=1),
    "quick": Scale(
        name="quick", frames=40, frames_per_shard=10, height=96, width=128, resize=None,
        width_mult=0.35, feature_channels=128, decoder_channels=(64, 32, 16, 16, 8),
        film_hidden=32, steps=300, steps_per_epoch=None, batch_size=2, lr=1e-3,
        flights=Flights(), seeds=2, decoder="skip", warm_start=600,
        budget="about 30 min on a 2-core CPU with --jobs 2 (measured)",
    ),
    # What estimate_seconds gives (its costs are measured on this scale's committed run,
    # results/paper-cpu): 39 datasets 7.6 min (two at a time), the warm start 7.5 min, 27 runs
    # of 360 steps (whole epochs of both the clean and the noisy runs) 41 min, tests 3.3 min:
    # 1.0 h; the committed run took 60.1 min.
    "cpu": Scale(
        name="cpu", frames=80, frames_per_shard=20, height=128, width=160, resize=None,
        width_mult=0.5, feature_channels=256, decoder_channels=(128, 64, 32, 16, 16),
        film_hidden=64, steps=360, steps_per_epoch=None, batch_size=4, lr=1e-3,
        flights=Flights(), seeds=3, decoder="skip", warm_start=1440,
        budget="about 1 h on a 2-core CPU with --jobs 2 (measured)",
    ),
    # 256x256, MobileNetV2 at full width, the trainer's default Adam at 2e-4 and batch 4; the
    # paper gives no schedule.
    "paper": Scale(
        name="paper", frames=300, frames_per_shard=50, height=256, width=256, resize=None,
        width_mult=1.0, feature_channels=None, decoder_channels=(256, 128, 64, 32, 16),
        film_hidden=128, steps=3000, steps_per_epoch=None, batch_size=4, lr=2e-4,
        flights=Flights(train=3), seeds=3, decoder="skip", budget="hours on one GPU",
    ),
}
OUTPUTS: tuple[str, ...] = ("tables.md", "results.json", "chart.png", "curves.png")


def support_note(scale: Scale) -> str:
    """Whether the scale's numbers can carry a claim, against the host-to-host spread."""
    spread = host_spread(scale.name)
    host, source = spread["miou"], host_spread_words(spread, scale.name)
    if scale.name in ("tiny", "quick"):
        return (f"**None of the paper's claims can be told at the {scale.name} scale.** The "
                f"host-to-host spread of one test mIoU is {host:.4f} here ({source}"
                "); the margins the claims rest on are of that size (the seed-spread margin of "
                "mp-pose over the baseline at 0 noisy cameras was -0.011 on one host and "
                "+0.023 on the other, each beyond its own seeds' spread). Read these tables "
                "as a check that the pipeline runs, not as evidence.\n")
    return (f"A margin counts only beyond the seeds' spread (a Welch test where there are "
            f"seeds) and the host-to-host spread, mIoU {host:.4f} ({source}).\n")


def other_decoder(scale: Scale) -> str:
    """The ablation's decoder: the one the scale does not use."""
    return next(d for d in DECODERS if d != (scale.decoder or TrainConfig.decoder))


def experiment_runs(scale: Scale) -> tuple[RunSpec, ...]:
    """Every run: the tables' rows, then the spread's extra seeds, then the decoder
    ablation, then the 2 x 2 control's other cells (:mod:`lab.control`)."""
    seeds = tuple(RunSpec(SPREAD_FORMATION, m, seed=s) for s in range(1, scale.seeds)
                  for m in SPREAD_MODELS)
    ablation = tuple(RunSpec(SPREAD_FORMATION, m, decoder=other_decoder(scale))
                     for m in SPREAD_MODELS)
    return RUNS + seeds + ablation + control_runs(scale.seeds)


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simgen experiment``."""
    parser.add_argument("name", choices=EXPERIMENTS, help="the experiment (paper: Tables I, II)")
    size = parser.add_mutually_exclusive_group()
    # Without a size flag: the CPU scale (about 1 h on a 2-core CPU). SUPPRESS keeps the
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
    add_shared_argument(parser, "force",
                        help="start the workspace over; without it, what is finished is kept")
    parser.add_argument("--encoder-weights", default=argparse.SUPPRESS,
                        help="torchvision MobileNetV2 state dict to start every encoder from")
    parser.add_argument("--report", action="store_true", default=argparse.SUPPRESS,
                        help="rewrite tables.md and chart.png (curves.png too where the runs' "
                        "folders are kept) from --out's results.json alone, with this "
                        "version's claim rules and host-to-host spread; renders and trains "
                        "nothing")
    add_common_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen experiment``; returns the exit status."""
    import torch

    setup(args)
    scale = SCALES[getattr(args, "scale", "cpu")]
    check_split(scale)
    out = getattr(args, "out", None) or Path("experiments") / f"paper-{scale.name}"
    if getattr(args, "report", False):
        return report_from_results(out, args.name, getattr(args, "scale", None))
    ws = Workspace(out, f"experiment {args.name}", scale, args.seed, args.force, OUTPUTS,
                   renderer=args.renderer)
    ws.open()
    progress = not args.no_progress
    runs = experiment_runs(scale)
    estimate = estimate_seconds(scale, runs, len(FORMATIONS), args.jobs,
                                len(FAILURE_MODELS) * len(FAILURE_LEVELS))
    stages = Stages(dataset_stages(ws, FORMATIONS) + len(FAILURE_LEVELS) + len(runs) + 2
                    + bool(scale.warm_start))
    # The cost model is measured on the cpu scale; its pixel scaling misses a small batch's
    # fixed costs (the quick scale took 30.5 min against its 20 min estimate), so the other
    # scales print their budget alone.
    guess = f"; estimate {estimate['total'] / 3600:.1f} h on 2 cores" if scale.name == "cpu" \
        else ""
    stages.say(f"simgen experiment {args.name} at scale {scale.name} ({scale.budget}{guess}) "
               f"in {out}: "
               f"{dataset_stages(ws, FORMATIONS)} datasets, {len(runs)} training runs; "
               "finished steps are kept, so an interrupted experiment continues where it "
               "stopped")
    prepare_datasets(ws, FORMATIONS, stages, progress, jobs=args.jobs)
    weights = getattr(args, "encoder_weights", None)
    for k in FAILURE_LEVELS:
        stages.begin(f"fail {failure_dataset(ws, FAILURE_FORMATION, k)} (first {k} camera(s))")
        if not ensure_failure_dataset(ws, FAILURE_FORMATION, k, progress)[1]:
            stages.say("  already failed; kept")
    init = ensure_warm_start(ws, FORMATIONS, stages, args.device, progress, weights)
    results = run_all(ws, runs, stages, args.device, progress, weights, jobs=args.jobs,
                      threads=job_threads(args), init=init)
    tables = {spec: r for spec, r in results.items() if spec.in_tables}
    stages.begin(f"test {', '.join(FAILURE_MODELS)} with 1 and 2 failed cameras")
    failed = failure_metrics(ws, tables, FAILURE_FORMATION, FAILURE_MODELS, args.device,
                             progress, stages.say)
    stages.begin(f"oracle, overlap, tables, chart -> {out}")
    overlap = overlap_figures(ws, FORMATIONS)
    oracle = {f: stride_ceilings(ws.test_data(f, 0), split=ws.test_split) for f in FORMATIONS}
    seconds = stages.elapsed()
    doc = results_document(ws, results, seconds)
    doc.update(overlap=overlap, paper=paper_json(),
               failures={m: {str(k): v for k, v in by.items()} for m, by in failed.items()},
               oracle={f: {str(k): v for k, v in c.items()} for f, c in oracle.items()},
               estimate_seconds={k: round(v) for k, v in estimate.items()},
               decoder={"scale": scale.decoder},
               warm_start=warm_start_summary(ws, FORMATIONS),
               host_spread=host_spread(scale.name).to_json(),
               report_torch_threads=torch.get_num_threads(),
               provenance=provenance(sorted(p for p in (out / "data").iterdir() if p.is_dir()),
                                     ws.renderer))
    # The thread count changes torch's float sums (bench/rerun.py): record it beside the data.
    doc["provenance"]["training"] = {
        "jobs": args.jobs,
        "torch_threads_per_job": job_threads(args) if args.jobs > 1 else torch.get_num_threads()}
    doc = ws.relative(doc)
    text = write_report(out, args.name, scale, results, doc)
    write_json_atomic(out / "results.json", doc)
    print(text)
    print(f"wrote {', '.join(str(out / name) for name in OUTPUTS)} in {seconds / 60:.1f} min")
    return 0


def write_report(out: Path, name: str, scale: Scale, results: Mapping[RunSpec, RunResult],
                 doc: Mapping[str, Any], rewritten: bool = False) -> str:
    """Write ``tables.md`` and ``chart.png`` into ``out`` from the runs and ``doc`` (what
    ``results.json`` holds), and ``curves.png`` where the runs' folders are there; returns
    the text of ``tables.md``. The claims count against this simgen's host spread of the
    scale (:func:`lab.stats.host_spread`); ``rewritten`` says so in the header (``--report``).
    Sections whose runs ``doc`` lacks (a results.json of an older plan) are left out."""
    tables = {spec: r for spec, r in results.items() if spec.in_tables}
    failed = {m: {int(k): v for k, v in by.items()} for m, by in doc["failures"].items()}
    ceilings = {f: ceiling_line({int(k): v for k, v in c.items()}, f"the {f} test flight")
                for f, c in doc["oracle"].items()}
    host = host_spread(scale.name)
    source = host_spread_words(host, scale.name)
    columns = columns_of(tables)
    extra = [("What this scale can support", support_note(scale))]
    extra += [("Seed spread (beside the paper: mean ± std over training seeds)",
              f"{SPREAD_FORMATION}, {scale.seeds} seeds (training seed {doc['seed']} + 0.."
              f"{scale.seeds - 1}; same data):\n\n"
               + spread_table(results, columns, host, source))]
    if any(spec.noise is not None for spec in results):
        extra.append(("Trained on noise x message passing (the 2 x 2 control)",
                      f"{SPREAD_FORMATION}, {scale.seeds} seeds, every run from the same warm "
                      "start for the same steps; the baseline and mp-pose each trained on "
                      "clean data only and on clean + noisy data:\n\n"
                      + control_table(results, columns, host, source)))
    extra.append(("mIoU over the classes present in every formation",
                  common_classes_table(tables, columns)))
    if any(spec.decoder for spec in results):
        started = ("" if not doc.get("warm_start") else
                   f"Every run started from the warm start ({scale.warm_start} steps of a "
                   f"{scale.decoder}-decoder baseline): the {scale.decoder}-decoder rows took "
                   f"its {scale.warm_start_parts.replace('+', ' and ')}, the "
                   f"{other_decoder(scale)}-decoder rows its encoder only (their decoder "
                   "started fresh).\n\n")
        extra.append(("Decoder ablation (beside the paper)", started
                      + ablation_table(results, scale.decoder, other_decoder(scale), columns)))
    extra.append(("Camera failures (beyond the paper; models trained on noise)",
                  "[k] = number of failed cameras (each image: blackout, frozen, occlusion or "
                  "dropout); figures over the cameras that sent data.\n\n"
                  + failure_tables(failed, FAILURE_FORMATION)))
    flag = {"tiny": " --tiny", "quick": " --quick", "paper": " --paper-scale"}.get(scale.name, "")
    header = report_header(f"experiment {name}{flag}", scale, doc["wall_seconds"], results,
                           made=doc)
    if rewritten:
        header += ("\nThese tables were rewritten from results.json by `simgen experiment "
                   f"{name} --report` (simgen {__version__}): the claims count against its "
                   "host-to-host spread.\n")
    text = tables_markdown(tables, doc["overlap"], header, ceilings, columns, host, extra)
    write_text_atomic(out / "tables.md", text)
    chart(tables, FORMATIONS, out / "chart.png")
    if all((r.directory / "metrics.jsonl").is_file() for r in tables.values()):
        learning_curves(tables, FORMATIONS, out / "curves.png")
    return text


def report_from_results(out: Path, name: str, scale_flag: str | None = None) -> int:
    """``simgen experiment paper --report``: rewrite ``tables.md`` and ``chart.png`` (and
    ``curves.png`` where the runs' folders are kept) from ``out/results.json`` alone, with
    this simgen's claim rules and host spread; trains and renders nothing. ``scale_flag``:
    the size flag given, which must name the scale of the results. Returns the exit status."""
    path = out / "results.json"
    if not path.is_file():
        raise UsageError(f"--report: {path} does not exist; run the experiment into {out} "
                         "first, or name the folder that holds its results.json with --out")
    try:
        doc = json.loads(path.read_text())
        scale = Scale.from_json(doc["scale"])
        results = {}
        for obj in doc["runs"]:
            r = RunResult.from_json(obj)
            r.directory = out / r.directory
            results[r.spec] = r
        missing = [k for k in ("failures", "oracle", "overlap", "wall_seconds", "date",
                               "machine", "seed") if k not in doc]
        if missing:
            raise KeyError(", ".join(missing))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise UsageError(f"--report: {path} is not a results.json of simgen experiment "
                         f"({type(e).__name__}: {e}); rerun the experiment into {out}") from e
    if scale_flag is not None and scale_flag != scale.name:
        raise UsageError(f"--report: {path} holds the {scale.name} scale, not the {scale_flag} "
                         "scale; drop the size flag (--report reads the scale from the file)")
    text = write_report(out, name, scale, results, doc, rewritten=True)
    print(text)
    print(f"rewrote {out / 'tables.md'} and {out / 'chart.png'} from {path}")
    return 0


__all__ = ["EXPERIMENTS", "RUNS", "SCALES", "add_arguments", "experiment_runs", "main"]
