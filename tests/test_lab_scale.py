"""The cost model reproduces the committed default-scale run it was measured on, and every
model of a scale gets the scale's optimiser steps."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from lab.experiment import SCALES, experiment_runs
from lab.failures import FAILURE_LEVELS, FAILURE_MODELS
from lab.scale import RunSpec, Scale, estimate_seconds

REPO = Path(__file__).resolve().parents[1]
FAILURES = len(FAILURE_MODELS) * len(FAILURE_LEVELS)
#: The committed default-scale run the costs are measured on (lab/scale.py): results/paper-cpu
#: at look revision 6, kept beside the host spread it pairs with.
COMMITTED = REPO / "results" / "avx2-dispatch" / "paper-cpu-rev6.json"


def test_cost_model_reproduces_the_committed_default_scale_run() -> None:
    doc = json.loads(COMMITTED.read_text())
    scale = Scale.from_json(doc["scale"])
    assert dataclasses.replace(scale, budget="") == dataclasses.replace(SCALES["cpu"], budget="")
    runs = experiment_runs(scale)
    # the tables, the spread's extra seeds, the ablation, the 2 x 2 control's other cells
    assert len(runs) == len(doc["runs"]) == 13 + 2 * (scale.seeds - 1) + 2 + 2 * scale.seeds + 2
    jobs = doc["provenance"]["training"]["jobs"]
    estimate = estimate_seconds(scale, runs, formations=3, jobs=jobs,
                                failure_evaluations=FAILURES)
    wall = doc["wall_seconds"]
    assert abs(estimate["total"] - wall) < 0.1 * wall, (estimate, wall)
    # and the training part alone: the runs' own seconds, two at a time, and the warm start
    trained = sum(r["seconds"]["train"] for r in doc["runs"]) / 2 + doc["warm_start"]["seconds"]
    assert abs(estimate["train"] - trained) < 0.1 * trained, (estimate, trained)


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
