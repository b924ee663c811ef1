"""The default CPU scale fits its budget by the cost model, and the cost model reproduces the
committed default-scale run it was measured on."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from lab.experiment import DECODERS, RUNS, SCALES, experiment_runs
from lab.failures import FAILURE_LEVELS, FAILURE_MODELS
from lab.scale import RunSpec, estimate_seconds

REPO = Path(__file__).resolve().parents[1]
FAILURES = len(FAILURE_MODELS) * len(FAILURE_LEVELS)


def _all_runs(scale) -> tuple[RunSpec, ...]:
    """Every run, the decoder ablation included whether or not this trainer has it."""
    runs = experiment_runs(scale)
    ablation = tuple(RunSpec("pose", m, decoder=DECODERS[1]) for m in ("baseline", "mp-pose"))
    return runs if any(s.decoder for s in runs) else runs + ablation


def test_default_scale_fits_two_hours_on_two_cores() -> None:
    scale = SCALES["cpu"]
    runs = _all_runs(scale)
    assert len(runs) == 13 + 2 * (scale.seeds - 1) + 2
    estimate = estimate_seconds(scale, runs, formations=3, jobs=2, failure_evaluations=FAILURES)
    assert estimate["total"] <= 2 * 3600, estimate


def test_cost_model_reproduces_the_run_it_was_measured_on() -> None:
    """results/paper-cpu: 13 runs of 800 steps on one 200-frame trajectory per formation."""
    measured = json.loads((REPO / "results/paper-cpu/results.json").read_text())
    old = dataclasses.replace(SCALES["cpu"], frames=200, flights=None, steps=800, seeds=1)
    estimate = estimate_seconds(old, RUNS, formations=3, jobs=2, failure_evaluations=FAILURES)
    assert abs(estimate["total"] - measured["wall_seconds"]) < 0.1 * measured["wall_seconds"]
