"""Training runs of a workspace: train, evaluate at every noise level, resume, ``--jobs``.

A run's ``result.json`` (training config, metrics of every noise level, seconds) is its
marker; an interrupted run with the same config continues from its ``last.pt``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from lab.result import RunResult, unseen_key
from lab.scale import NOISE_LEVELS, RunSpec
from lab.stages import Stages
from lab.tables import fmt
from lab.workspace import RESULT_JSON, Workspace
from simgen.core.errors import UsageError
from simgen.core.files import write_json_atomic
from simgen.core.parallel import as_jobs_free, process_pool

#: TrainConfig fields that do not change what a run computes (ignored when resuming).
_RUN_KEY_IGNORED = ("progress", "resume", "force", "device", "workers", "memory_format",
                    "cache_mb")


def run_key(config: Mapping[str, Any]) -> dict[str, Any]:
    """What decides a run's numbers: a TrainConfig dict without the fields that do not, the
    ones the trainer fills in from the data, and the paths (datasets by name, so a workspace
    may be moved or named differently on the command line)."""
    skip = {*_RUN_KEY_IGNORED, "out", "image_size", "num_classes", "num_cameras"}
    key = {k: v for k, v in config.items() if k not in skip}
    for name in ("data", "val_data", "test_data"):
        if name in config:
            key[name] = [Path(d).name for d in config[name] or ()]
    if config.get("init"):  # the warm start's checkpoint, by its run folder and file
        key["init"] = "/".join(Path(config["init"]).parts[-2:])
    return json.loads(json.dumps(key))


def resumable(out: Path, key: Mapping[str, Any]) -> bool:
    """Whether the run folder ``out`` holds an interrupted run of :func:`run_key` ``key``
    (its ``last.pt`` continues it)."""
    return (out / "last.pt").is_file() and _stored_key(out / "config.json") == key


def _stored_key(config_path: Path) -> dict[str, Any] | None:
    """:func:`run_key` of a run folder's ``config.json``, None when there is none."""
    if not config_path.is_file():
        return None
    return run_key(json.loads(config_path.read_text()))


def ensure_run(ws: Workspace, spec: RunSpec, device: str, progress: bool,
               encoder_weights: str | None = None,
               init: str | Path | None = None) -> tuple[RunResult, bool]:
    """Train ``spec`` and evaluate it at every noise level, unless ``result.json`` says done.

    An interrupted run with the same config continues from its ``last.pt``; anything else in
    its folder is replaced.

    Args:
        ws: the workspace.
        spec: model and formation.
        device: ``auto | cpu | cuda``.
        progress: progress bars.
        encoder_weights: torchvision MobileNetV2 weights to start the encoder from.
        init: the warm start's checkpoint (:mod:`lab.warm`); the run takes the parts the
            scale names (``Scale.warm_start_parts``).

    Returns:
        (result, whether anything was computed now).

    Raises:
        UsageError: a finished run of other settings is in the way (pass ``--force``).
    """
    from train import api

    out = ws.run_dir(spec)
    data = ws.split_data(spec)
    config = ws.scale.train_config(data["train"], spec.model, out, ws.seed + spec.seed, device,
                                   progress, encoder_weights, val_data=data["val"],
                                   test_data=data["test"], decoder=spec.decoder, init=init)
    key = run_key(config.to_json())
    marker = out / RESULT_JSON
    if marker.is_file():
        stored = RunResult.from_json(json.loads(marker.read_text()))
        if run_key(stored.config) != key:
            raise UsageError(f"{out} holds a finished run of other settings; pass --force to "
                             "start the workspace over, or choose another --out")
        stored.directory = out  # where it is now, if the workspace was moved
        return stored, False
    resume = resumable(out, key)
    t0 = time.perf_counter()
    run_dir = Path(api.train(config.replace(resume=resume, force=not resume)))
    t1 = time.perf_counter()
    metrics: dict[int | str, dict[str, Any]] = {}
    for k in NOISE_LEVELS:
        metrics[k] = api.evaluate(run_dir / "best.pt", ws.test_data(spec.formation, k),
                                  split=ws.test_split, device=device)
    unseen = ws.flights("unseen")
    for k in ws.levels(unseen[0]) if unseen and unseen[0] is not None else ():
        metrics[unseen_key(k)] = api.evaluate(
            run_dir / "best.pt", ws.test_data(spec.formation, k, "unseen"), split="all",
            device=device)
    completed = json.loads((run_dir / "config.json").read_text())
    result = RunResult(spec, run_dir, completed, metrics,
                       {"train": round(t1 - t0, 2), "evaluate": round(time.perf_counter() - t1, 2)})
    write_json_atomic(marker, result.to_json())
    return result, True


def _run_line(ws: Workspace, spec: RunSpec) -> str:
    levels = ",".join(map(str, spec.train_levels))
    return (f"train {spec.model} on {spec.formation} (noisy cameras {levels}), then test at "
            f"{', '.join(map(str, NOISE_LEVELS))} noisy -> {ws.run_dir(spec)}")


def _result_line(result: RunResult, made: bool) -> str:
    names = {k: f"{k} noisy" if isinstance(k, int) else k for k in result.metrics}
    summary = "; ".join(
        f"{names[k]}: abs_rel {fmt(result.value(k, 'abs_rel'))} "
        f"mIoU {fmt(result.value(k, 'miou'))}" for k in result.metrics)
    return f"{'done' if made else 'finished earlier; kept'}: {summary}"


def _run_job(ws: Workspace, spec: RunSpec, device: str, encoder_weights: str | None,
             threads: int, init: Path | None) -> tuple[RunResult, bool]:
    """:func:`ensure_run` in a worker process of ``run_all(jobs > 1)``."""
    import torch

    torch.set_num_threads(threads)
    return ensure_run(ws, spec, device, False, encoder_weights, init)


def run_all(ws: Workspace, specs: Sequence[RunSpec], stages: Stages, device: str,
            progress: bool, encoder_weights: str | None = None, jobs: int = 1,
            threads: int = 1, init: Path | None = None) -> dict[RunSpec, RunResult]:
    """:func:`ensure_run` of every spec, one stage each; prints each run's test metrics.
    ``init``: the warm start's checkpoint, which every run starts from.

    With ``jobs > 1`` that many runs train at once, each in a spawned process with ``threads``
    torch threads and no progress bar; a line marks each start and end. Runs are independent
    (own folder, own seed), so the results are those of ``jobs = 1``.
    """
    results: dict[RunSpec, RunResult] = {}
    if jobs <= 1:
        for spec in specs:
            stages.begin(_run_line(ws, spec))
            result, made = ensure_run(ws, spec, device, progress, encoder_weights, init)
            results[spec] = result
            stages.say(f"  {_result_line(result, made)}")
        return results

    with process_pool(jobs) as pool:
        def submit(spec: RunSpec):
            stages.begin(f"{_run_line(ws, spec)} (job started)")
            return pool.submit(_run_job, ws, spec, device, encoder_weights, threads, init)

        for spec, (result, made) in as_jobs_free(list(specs), jobs, submit):
            results[spec] = result
            stages.say(f"  [{stages.clock()}] {spec.name} {_result_line(result, made)}")
    return {spec: results[spec] for spec in specs}

