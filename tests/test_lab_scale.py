"""The default CPU scale fits its budget by the cost model, and the cost model reproduces the
committed default-scale run it was measured on."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from lab.experiment import RUNS, SCALES, experiment_runs
from lab.failures import FAILURE_LEVELS, FAILURE_MODELS
from lab.scale import RunSpec, estimate_seconds

REPO = Path(__file__).resolve().parents[1]
FAILURES = len(FAILURE_MODELS) * len(FAILURE_LEVELS)


def test_default_scale_fits_two_hours_on_two_cores() -> None:
    scale = SCALES["cpu"]
    runs = experiment_runs(scale)
    # the tables, the spread's extra seeds, the ablation, the 2 x 2 control's other cells
    assert len(runs) == 13 + 2 * (scale.seeds - 1) + 2 + 2 * scale.seeds + 2
    estimate = estimate_seconds(scale, runs, formations=3, jobs=2, failure_evaluations=FAILURES)
    assert estimate["total"] <= 2 * 3600, estimate


#: Wall seconds of the run the render and evaluation costs were measured on (the default scale
#: of 2026-12-15: 13 runs of 800 steps on one 200-frame trajectory per formation; its
#: results.json is in git history, results/paper-cpu/results.json at commit 96748eb), and the
#: step cost it measured (the machine busy with other work part of the time).
MEASURED_RUN_SECONDS = 6830.4
MEASURED_STEP_SECONDS = 1.2


def test_cost_model_reproduces_the_run_it_was_measured_on() -> None:
    old = dataclasses.replace(SCALES["cpu"], frames=200, flights=None, steps=800, seeds=1,
                              warm_start=0)
    estimate = estimate_seconds(old, RUNS, formations=3, jobs=2, failure_evaluations=FAILURES,
                                step_seconds=MEASURED_STEP_SECONDS, dataset_jobs=1)
    assert abs(estimate["total"] - MEASURED_RUN_SECONDS) < 0.1 * MEASURED_RUN_SECONDS, estimate


def test_every_model_gets_the_scales_steps(tmp_path) -> None:
    """The baseline (clean data) and the message-passing models (three noise levels) train for
    the same number of optimiser steps, the scale's, counted from the frames their training
    datasets really hold (a run's datasets are its flights x its noise levels)."""
    from lab.workspace import Workspace

    for name, scale in SCALES.items():
        ws = Workspace(tmp_path / name, "experiment", scale, seed=0, force=False, outputs=())
        for model in ("baseline", "mp-pose"):
            data = ws.split_data(RunSpec("pose", model))["train"]
            config = scale.train_config(data, model, tmp_path / "run", seed=0, device="cpu",
                                        progress=False)
            frames = scale.dataset_train_frames() * len(data)
            batches = -(-frames // scale.batch_size)  # what one pass over the data holds
            per_epoch = min(batches, config.steps_per_epoch)
            steps = config.epochs * per_epoch
            assert scale.steps <= steps < scale.steps + per_epoch, (name, model, steps)
            if scale.flights is not None:  # each training dataset is one whole flight
                assert frames == scale.frames * scale.flights.train * len(
                    RunSpec("pose", model).train_levels)
