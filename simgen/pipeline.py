"""The machinery ``simgen demo`` and ``simgen experiment`` share: datasets, runs, tables, figures.

Both commands walk the paper's protocol (Sec. V-B) over a workspace directory:

1. **Datasets**: for each formation, render the clean dataset and corrupt its first 1 and 2
   cameras with the paper's six corruptions (``simgen render`` / ``simgen corrupt`` as
   libraries), into ``<out>/data/<formation>[-noisy<k>]``.
2. **Runs**: train each :class:`RunSpec` (``baseline`` on clean data, every other model on
   all noise levels together) and evaluate its ``best.pt`` on the test split (the last shards
   of the trajectory) of each noise level, into ``<out>/runs/<formation>-<model>/``.
3. **Tables and figures**: Markdown tables in the paper's layout (best **bold**, second
   <u>underlined</u>), a chart of every metric over the number of noisy cameras, and the
   qualitative rows of the demo's report.

Resuming: every finished step leaves a marker written atomically: a dataset its
``dataset.json``, a run its ``result.json`` (training config, metrics of every noise level,
seconds). Running the same command again skips what is finished, continues an interrupted
training from its ``last.pt`` and redoes only the rest. ``<out>/workspace.json`` records the
command and scale; a workspace made at another scale is refused unless ``--force``, which
deletes what an earlier run wrote there (only that) and starts over.

``simgen`` does not import torch: the trainer (:mod:`train`) is imported inside the functions
that train, evaluate or predict.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from simgen import __version__
from simgen.errors import UsageError
from simgen.shards import DATASET_JSON, write_json_atomic

#: Numbers of noisy cameras of the paper's Industrial datasets (the first N cameras perturbed).
NOISE_LEVELS: tuple[int, ...] = (0, 1, 2)
#: Table columns per noise level: (evaluate() key, heading, higher is better).
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("abs_rel", "Abs Rel↓", False),
    ("sq_rel", "Sq Rel↓", False),
    ("rmse", "RMSE↓", False),
    ("miou", "mIoU↑", True),
)
#: The paper's dataset names (Sec. V-A) of simgen's formations.
DATASET_LABELS: dict[str, str] = {
    "pose": "Industrial-pose", "circle": "Industrial-circle", "rotation": "Industrial-rotation",
}
#: One colour per model in every chart (matplotlib's tab10), so rows and reports compare.
MODEL_COLOURS: dict[str, str] = {
    "baseline": "tab:blue", "baseline-mp": "tab:orange", "mp-pose": "tab:green",
    "mp-att": "tab:red", "mp": "tab:purple",
}
#: Marker files: a finished workspace step writes these last, atomically.
WORKSPACE_JSON = "workspace.json"
RESULT_JSON = "result.json"
#: TrainConfig fields that do not change what a run computes (ignored when resuming).
_RUN_KEY_IGNORED = ("progress", "resume", "force", "device", "workers")


# ---------------------------------------------------------------------------------------------
# 1. Scale: how big everything is


@dataclass(frozen=True)
class Scale:
    """Sizes of one workspace: the data rendered and the networks trained on it.

    Every model of a workspace gets the same number of optimiser steps, ``steps`` (rounded up
    to whole epochs), so ``baseline`` (trained on the clean third of the data) and the
    message-passing models (trained on all three noise levels) get equal compute; an epoch is
    one pass over a run's training split, or ``steps_per_epoch`` steps of it when that is
    fewer, and ends with a validation pass that picks ``best.pt``.

    Args:
        name: ``tiny``, ``quick``, ... (names the default output directory).
        frames: frames per formation (one trajectory).
        frames_per_shard: frames per shard; the train/val/test split is by shard.
        height, width: rendered image size (``simgen corrupt`` needs at least 32x32).
        resize: (H, W) the networks see; None = the rendered size.
        width_mult: MobileNetV2 width multiplier.
        feature_channels: node feature channels C (None = MobileNetV2's 1280).
        decoder_channels: widths of the decoder's 5 stages.
        film_hidden: hidden width of mp-pose's FiLM network.
        steps: optimiser steps of every run.
        steps_per_epoch: cap on the steps of one epoch (None = a whole pass).
        batch_size: frames (all robots) per step.
        lr: Adam learning rate.
        val_fraction, test_fraction: shares of shards held out (validation picks best.pt).
        budget: the wall time this scale is sized for, in words (printed at the start).
    """

    name: str
    frames: int
    frames_per_shard: int
    height: int
    width: int
    resize: tuple[int, int] | None
    width_mult: float
    feature_channels: int | None
    decoder_channels: tuple[int, ...]
    film_hidden: int
    steps: int
    steps_per_epoch: int | None
    batch_size: int
    lr: float = 2e-4
    val_fraction: float = 0.2
    test_fraction: float = 0.2
    budget: str = ""

    def __post_init__(self) -> None:
        if self.frames < self.frames_per_shard or self.frames_per_shard < 1:
            raise ValueError(f"scale {self.name}: frames {self.frames} < frames_per_shard "
                             f"{self.frames_per_shard}")

    @property
    def num_shards(self) -> int:
        return -(-self.frames // self.frames_per_shard)

    def train_frames(self) -> int:
        """Frames of one dataset's training split (the split is by shard, as in training)."""
        from train.data import split_shards

        split = split_shards(self.num_shards, self.val_fraction, self.test_fraction)
        return sum(min(self.frames_per_shard, self.frames - i * self.frames_per_shard)
                   for i in split["train"])

    def schedule(self, datasets: int) -> tuple[int, int]:
        """(epochs, steps per epoch) that give :attr:`steps` steps on ``datasets`` datasets."""
        batches = -(-self.train_frames() * datasets // self.batch_size)
        per_epoch = min(batches, self.steps_per_epoch or batches)
        return -(-self.steps // per_epoch), per_epoch

    def formation_config(self, formation: str, seed: int):
        """The :class:`~simgen.formations.FormationConfig` of one formation's trajectory."""
        from simgen.formations import FormationConfig

        return FormationConfig(formation=formation, frames=self.frames, height=self.height,
                               width=self.width, seed=seed)

    def train_config(self, data: Sequence[Path], model: str, out: Path, seed: int,
                     device: str, progress: bool, encoder_weights: str | None = None):
        """The :class:`~train.config.TrainConfig` of one run (task ``both``: one network
        predicts depth and segmentation, as each row of the paper's tables reports both)."""
        from train.config import TrainConfig

        epochs, per_epoch = self.schedule(len(data))
        return TrainConfig(
            data=tuple(str(d) for d in data), model=model, task="both", out=str(out),
            epochs=epochs, batch_size=self.batch_size, lr=self.lr, seed=seed,
            device=device, width_mult=self.width_mult, feature_channels=self.feature_channels,
            encoder_weights=encoder_weights, decoder_channels=self.decoder_channels,
            film_hidden=self.film_hidden, resize=self.resize, val_fraction=self.val_fraction,
            test_fraction=self.test_fraction, steps_per_epoch=per_epoch,
            progress=progress,
        )

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


#: Seconds per command, for the tests: 2 one-frame shards (train / test) of 32x40 images (the
#: smallest ``simgen corrupt`` takes), a tiny network, one optimiser step.
TINY = Scale(
    name="tiny", frames=2, frames_per_shard=1, height=32, width=40, resize=None,
    width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8), film_hidden=8,
    steps=1, steps_per_epoch=1, batch_size=1, lr=1e-3, val_fraction=0.0, test_fraction=0.5,
    budget="seconds",
)


@dataclass(frozen=True)
class RunSpec:
    """One row of a table: a model trained on one formation's data.

    ``baseline`` is trained on the clean dataset only; every other model on all noise levels
    together (the paper's protocol, Sec. V-B). Both are tested at every noise level.
    """

    formation: str
    model: str

    @property
    def name(self) -> str:
        return f"{self.formation}-{self.model}"

    @property
    def train_levels(self) -> tuple[int, ...]:
        return (0,) if self.model == "baseline" else NOISE_LEVELS


# ---------------------------------------------------------------------------------------------
# 2. Progress


class Stages:
    """Numbered, timed stage lines on stdout (``[3/17 0:42] train ...``); the libraries'
    progress bars go to stderr."""

    def __init__(self, total: int, quiet: bool = False) -> None:
        self.total, self.done, self.quiet = total, 0, quiet
        self.t0 = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def clock(self) -> str:
        s = int(self.elapsed())
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else \
            f"{s // 60}:{s % 60:02d}"

    def begin(self, text: str) -> None:
        self.done += 1
        self.say(f"[{self.done}/{self.total} {self.clock()}] {text}")

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, flush=True)


# ---------------------------------------------------------------------------------------------
# 3. Command-line options both commands share, and the workspace


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """``--device``, ``--threads``, ``--seed``, ``--no-progress``."""
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                        help="where to train and evaluate (auto: CUDA when present)")
    parser.add_argument("--threads", type=int, default=argparse.SUPPRESS,
                        help="CPU threads of torch; without it torch's choice (one per core); "
                             "on a machine busy with other jobs, 1 is often several times "
                             "faster (OpenMP threads wait on each other)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="training runs at once, each in its own process (default 1); "
                             "on a CPU, --jobs 2 on two cores finishes sooner than one run "
                             "with two threads; each job gets --threads threads (default: "
                             "the cores divided among the jobs)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of rendering, corruption and training")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def setup(args: argparse.Namespace) -> None:
    """Process-wide setup at the top of a command: check the trainer is there, choose the GL
    backend (before anything imports mujoco), set torch's thread count.

    Raises:
        UsageError: no trainer, or a bad ``--threads``.
    """
    from simgen.render import select_gl_backend

    try:
        import torch  # noqa: F401

        import train.api  # noqa: F401
    except ModuleNotFoundError as e:
        raise UsageError(f"the trainer cannot be imported ({e}); install it with: "
                         "pip install 'simgen[train]'") from None
    select_gl_backend()
    threads = getattr(args, "threads", None)
    if threads is not None:
        if threads < 1:
            raise UsageError(f"--threads {threads} must be at least 1")
        import torch

        torch.set_num_threads(threads)
    jobs = getattr(args, "jobs", 1)
    if jobs < 1:
        raise UsageError(f"--jobs {jobs} must be at least 1")


def job_threads(args: argparse.Namespace) -> int:
    """Torch threads of each training job: ``--threads``, else the cores divided among
    ``--jobs`` (at least one)."""
    threads = getattr(args, "threads", None)
    if threads is not None:
        return threads
    return max(1, (os.cpu_count() or 1) // max(1, getattr(args, "jobs", 1)))



def machine_description() -> dict[str, Any]:
    """Where the numbers were made: host, CPU count, Python, and the GPU when there is one."""
    info: dict[str, Any] = {
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "simgen_version": __version__,
    }
    try:
        import torch

        info["torch_version"] = str(torch.__version__)
        info["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:
        info["gpu"] = None
    return info


class Workspace:
    """An output directory of ``simgen demo`` or ``simgen experiment``.

    Layout: ``data/`` (datasets), ``runs/`` (training runs, each with ``result.json`` once
    evaluated), ``workspace.json`` (command and scale) and the command's reports.

    Args:
        root: the directory.
        command: ``demo`` or ``experiment paper``.
        scale: the sizes.
        seed: render, corruption and training seed.
        force: delete what an earlier run wrote here first.
        outputs: report file names this command writes (deleted by ``force``).

    Raises:
        UsageError: ``root`` is a file, holds files that no simgen command wrote, or holds a
            workspace of another command, scale or seed (without ``force``).
    """

    def __init__(self, root: str | os.PathLike, command: str, scale: Scale, seed: int,
                 force: bool, outputs: Sequence[str]) -> None:
        self.root = Path(root)
        self.command, self.scale, self.seed = command, scale, seed
        self.outputs = tuple(outputs)
        self.settings = {"command": command, "scale": scale.to_json(), "seed": seed}
        self._check(force)

    def _owned(self) -> list[Path]:
        names = {"data", "runs", WORKSPACE_JSON, *self.outputs}
        return [p for p in self.root.iterdir() if p.name in names or p.name.startswith(".")]

    def _check(self, force: bool) -> None:
        root = self.root
        if root.exists() and not root.is_dir():
            raise UsageError(f"--out {root} exists and is not a directory; choose another --out")
        if not root.is_dir() or not any(root.iterdir()):
            return
        marker = root / WORKSPACE_JSON
        if not marker.is_file():
            foreign = sorted(p.name for p in root.iterdir())
            raise UsageError(
                f"--out {root} already holds files that no simgen {self.command} wrote "
                f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); "
                "choose another --out"
            )
        if force:
            for p in self._owned():
                shutil.rmtree(p) if p.is_dir() else p.unlink()
            return
        old = json.loads(marker.read_text())
        if _settings_key(old) != _settings_key(self.settings):
            what = [k for k in ("command", "scale", "seed") if old.get(k) != self.settings[k]]
            scale = old.get("scale", {}).get("name", "?")
            raise UsageError(
                f"--out {root} holds a {old.get('command')} workspace of scale {scale} with "
                f"another {', '.join(what)}; pass --force to start it over, or choose another "
                "--out"
            )

    def open(self) -> None:
        """Create the directory and its ``workspace.json`` (rewritten: a resumed workspace takes
        this version's wording of the scale)."""
        self.root.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.root / WORKSPACE_JSON, self.settings)

    def dataset(self, formation: str, noisy: int) -> Path:
        """``data/<formation>`` (clean) or ``data/<formation>-noisy<k>``."""
        name = formation if noisy == 0 else f"{formation}-noisy{noisy}"
        return self.root / "data" / name

    def run_dir(self, spec: RunSpec) -> Path:
        return self.root / "runs" / spec.name


def _settings_key(settings: Mapping[str, Any]) -> dict[str, Any]:
    """What must match to resume a workspace: its settings without the scale's ``budget``
    (a description, which may be reworded between versions)."""
    scale = {k: v for k, v in settings.get("scale", {}).items() if k != "budget"}
    return {**settings, "scale": scale}


def write_text_atomic(path: Path, text: str) -> None:
    """Write a text file through a temporary name and a rename."""
    tmp = path.with_name("." + path.name + ".partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def check_split(scale: Scale) -> None:
    """Raise if the scale's shards leave no test shard (a programming error in a scale)."""
    from train.data import split_shards

    split = split_shards(scale.num_shards, scale.val_fraction, scale.test_fraction)
    if not split["test"]:
        raise ValueError(f"scale {scale.name}: {scale.num_shards} shards leave no test shard")


# ---------------------------------------------------------------------------------------------
# 4. Datasets


def _same(a: Any, b: Any) -> bool:
    """Equal once both went through JSON (tuples vs lists, int vs float keys)."""
    return json.loads(json.dumps(a)) == json.loads(json.dumps(b))


def ensure_clean_dataset(ws: Workspace, formation: str, progress: bool) -> tuple[Path, bool]:
    """Render ``formation``'s clean dataset unless it is already there.

    Returns:
        (directory, whether it was rendered now).
    """
    from simgen.render import RenderPlan, render_dataset

    out = ws.dataset(formation, 0)
    plan = RenderPlan(ws.scale.formation_config(formation, ws.seed),
                      frames_per_shard=ws.scale.frames_per_shard, out=out)
    meta_path = out / DATASET_JSON
    if meta_path.is_file() and _same(json.loads(meta_path.read_text()).get("render"),
                                     plan.settings_json()):
        return out, False
    # resume=True keeps finished shards of an interrupted render and redoes the rest.
    render_dataset(plan, workers=1, resume=True, progress=progress)
    return out, True


def ensure_corrupted_dataset(ws: Workspace, formation: str, noisy: int,
                             progress: bool) -> tuple[Path, bool]:
    """Corrupt the first ``noisy`` cameras of the clean dataset (the paper's six corruptions,
    severity uniform in 1..5 per image) unless that is already done.

    Returns:
        (directory, whether it was written now).
    """
    from simgen.corrupt import CorruptSettings, corrupt_dataset

    source, out = ws.dataset(formation, 0), ws.dataset(formation, noisy)
    settings = CorruptSettings(noisy=noisy, seed=ws.seed)
    meta_path = out / DATASET_JSON
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        if _same(meta.get("corruption"), settings.to_json()) and \
                Path(meta.get("source", "")).resolve() == source.resolve():
            return out, False
    # force=True: anything here is ours (an interrupted corruption, or a stale copy).
    corrupt_dataset(source, out, settings, workers=1, force=True, progress=progress)
    return out, True


def prepare_datasets(ws: Workspace, formations: Iterable[str], stages: Stages,
                     progress: bool) -> None:
    """Every formation's clean, 1-noisy and 2-noisy datasets (one stage each)."""
    for formation in formations:
        stages.begin(f"render {ws.dataset(formation, 0)} ({ws.scale.frames} frames, "
                     f"{ws.scale.height}x{ws.scale.width})")
        _, made = ensure_clean_dataset(ws, formation, progress)
        if not made:
            stages.say("  already rendered; kept")
        for k in NOISE_LEVELS[1:]:
            stages.begin(f"corrupt {ws.dataset(formation, k)} (first {k} camera(s) noisy)")
            _, made = ensure_corrupted_dataset(ws, formation, k, progress)
            if not made:
                stages.say("  already corrupted; kept")


# ---------------------------------------------------------------------------------------------
# 5. Runs


def run_key(config: Mapping[str, Any]) -> dict[str, Any]:
    """What decides a run's numbers: a TrainConfig dict without the fields that do not, the
    ones the trainer fills in from the data, and the paths (datasets by name, so a workspace
    may be moved or named differently on the command line)."""
    skip = {*_RUN_KEY_IGNORED, "out", "image_size", "num_classes", "num_cameras"}
    key = {k: v for k, v in config.items() if k not in skip}
    key["data"] = [Path(d).name for d in config["data"]]
    return json.loads(json.dumps(key))


def _stored_key(config_path: Path) -> dict[str, Any] | None:
    """:func:`run_key` of a run folder's ``config.json``, None when there is none."""
    if not config_path.is_file():
        return None
    return run_key(json.loads(config_path.read_text()))


@dataclass
class RunResult:
    """A finished run: its spec, config and the test metrics of every noise level."""

    spec: RunSpec
    directory: Path
    config: dict[str, Any]
    metrics: dict[int, dict[str, Any]]
    seconds: dict[str, float] = field(default_factory=dict)

    def value(self, noisy: int, key: str) -> float | None:
        v = self.metrics[noisy].get(key)
        return None if v is None or not math.isfinite(v) else float(v)

    def to_json(self) -> dict[str, Any]:
        return {
            "formation": self.spec.formation, "model": self.spec.model,
            "dataset": DATASET_LABELS.get(self.spec.formation, self.spec.formation),
            "trained_on_noise_levels": list(self.spec.train_levels),
            "directory": str(self.directory), "config": self.config,
            "metrics": {str(k): v for k, v in self.metrics.items()}, "seconds": self.seconds,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> RunResult:
        return cls(RunSpec(obj["formation"], obj["model"]), Path(obj["directory"]),
                   obj["config"], {int(k): v for k, v in obj["metrics"].items()},
                   obj.get("seconds", {}))


def ensure_run(ws: Workspace, spec: RunSpec, device: str, progress: bool,
               encoder_weights: str | None = None) -> tuple[RunResult, bool]:
    """Train ``spec`` and evaluate it at every noise level, unless ``result.json`` says done.

    An interrupted run with the same config continues from its ``last.pt``; anything else in
    its folder is replaced.

    Args:
        ws: the workspace.
        spec: model and formation.
        device: ``auto | cpu | cuda``.
        progress: progress bars.
        encoder_weights: torchvision MobileNetV2 weights to start the encoder from.

    Returns:
        (result, whether anything was computed now).

    Raises:
        UsageError: a finished run of other settings is in the way (pass ``--force``).
    """
    from train import api

    out = ws.run_dir(spec)
    data = [ws.dataset(spec.formation, k) for k in spec.train_levels]
    config = ws.scale.train_config(data, spec.model, out, ws.seed, device, progress,
                                   encoder_weights)
    key = run_key(config.to_dict())
    marker = out / RESULT_JSON
    if marker.is_file():
        stored = RunResult.from_json(json.loads(marker.read_text()))
        if run_key(stored.config) != key:
            raise UsageError(f"{out} holds a finished run of other settings; pass --force to "
                             "start the workspace over, or choose another --out")
        stored.directory = out  # where it is now, if the workspace was moved
        return stored, False
    resume = (out / "last.pt").is_file() and _stored_key(out / "config.json") == key
    t0 = time.perf_counter()
    run_dir = Path(api.train(config.replace(resume=resume, force=not resume)))
    t1 = time.perf_counter()
    metrics = {}
    for k in NOISE_LEVELS:
        metrics[k] = api.evaluate(run_dir / "best.pt", [ws.dataset(spec.formation, k)],
                                  split="test", device=device)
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
    summary = "; ".join(
        f"{k} noisy: abs_rel {fmt(result.value(k, 'abs_rel'))} "
        f"mIoU {fmt(result.value(k, 'miou'))}" for k in NOISE_LEVELS)
    return f"{'done' if made else 'finished earlier; kept'}: {summary}"


def _run_job(ws: Workspace, spec: RunSpec, device: str, encoder_weights: str | None,
             threads: int) -> tuple[RunResult, bool]:
    """:func:`ensure_run` in a worker process of ``run_all(jobs > 1)``."""
    import torch

    torch.set_num_threads(threads)
    return ensure_run(ws, spec, device, False, encoder_weights)


def run_all(ws: Workspace, specs: Sequence[RunSpec], stages: Stages, device: str,
            progress: bool, encoder_weights: str | None = None, jobs: int = 1,
            threads: int = 1) -> dict[RunSpec, RunResult]:
    """:func:`ensure_run` of every spec, one stage each; prints each run's test metrics.

    With ``jobs > 1`` that many runs train at once, each in a spawned process with ``threads``
    torch threads and no progress bar; a line marks each start and end. Runs are independent
    (own folder, own seed), so the results are those of ``jobs = 1``.
    """
    results: dict[RunSpec, RunResult] = {}
    if jobs <= 1:
        for spec in specs:
            stages.begin(_run_line(ws, spec))
            result, made = ensure_run(ws, spec, device, progress, encoder_weights)
            results[spec] = result
            stages.say(f"  {_result_line(result, made)}")
        return results

    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    todo = list(specs)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        # Submitted one at a time as jobs free up, so that each start line is true; on an
        # error nothing is queued beyond the runs already training.
        running: dict[Any, RunSpec] = {}
        while todo or running:
            while todo and len(running) < jobs:
                spec = todo.pop(0)
                stages.begin(f"{_run_line(ws, spec)} (job started)")
                running[pool.submit(_run_job, ws, spec, device, encoder_weights, threads)] = spec
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                spec = running.pop(future)
                result, made = future.result()
                results[spec] = result
                stages.say(f"  [{stages.clock()}] {spec.name} {_result_line(result, made)}")
    return {spec: results[spec] for spec in specs}


# ---------------------------------------------------------------------------------------------
# 6. Tables


def fmt(value: float | None) -> str:
    """Four decimals, as the paper prints; ``n/a`` for a missing number."""
    return "n/a" if value is None else f"{value:.4f}"


def _ranks(values: Sequence[float | None], higher_is_better: bool) -> list[int | None]:
    """1 for the best value, 2 for the second-best distinct value, None otherwise (ties share
    a rank)."""
    distinct = sorted({v for v in values if v is not None}, reverse=higher_is_better)
    order = {v: i + 1 for i, v in enumerate(distinct[:2])}
    return [order.get(v) if v is not None else None for v in values]


def markdown_table(
    rows: Sequence[tuple[str, str]],
    value: Callable[[str, str, int, str], float | None],
    noise_levels: Sequence[int] = NOISE_LEVELS,
    rank_groups: Callable[[str, str], str] | None = None,
) -> str:
    """A table in the paper's layout: one row per (dataset, method), per noise level the
    columns Abs Rel, Sq Rel, RMSE and mIoU; per dataset and column the best value **bold**
    and the second <u>underlined</u>.

    Args:
        rows: (dataset label, method label) in display order.
        value: ``value(dataset, method, noisy, metric key)`` -> number or None.
        noise_levels: the column groups.
        rank_groups: rows with the same ``rank_groups(dataset, method)`` are ranked together
            (default: the dataset).

    Returns:
        Markdown, header and rows.
    """
    group_of = rank_groups or (lambda d, m: d)
    # Markdown has no column spans: the paper's "# noisy cameras" header row becomes the
    # number in brackets after each metric.
    head = ["dataset", "method"] + [f"{label} [{k}]" for k in noise_levels
                                    for _, label, _ in METRICS]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join([":--", ":--"] + ["--:"] * (len(head) - 2)) + "|",
    ]
    cells = {r: [fmt(value(*r, k, key)) for k in noise_levels for key, _, _ in METRICS]
             for r in rows}
    for col, (k, (key, _, higher)) in enumerate(
            (k, m) for k in noise_levels for m in METRICS):
        groups: dict[str, list[tuple[str, str]]] = {}
        for r in rows:
            groups.setdefault(group_of(*r), []).append(r)
        for members in groups.values():
            ranks = _ranks([value(*r, k, key) for r in members], higher)
            for r, rank in zip(members, ranks, strict=True):
                if rank == 1:
                    cells[r][col] = f"**{cells[r][col]}**"
                elif rank == 2 and len(members) > 2:
                    cells[r][col] = f"<u>{cells[r][col]}</u>"
    previous = None
    for r in rows:
        shown = r[0] if r[0] != previous else ""
        previous = r[0]
        lines.append("| " + " | ".join([shown, r[1], *cells[r]]) + " |")
    return "\n".join(lines) + "\n"


def results_value(results: Mapping[RunSpec, RunResult]) -> Callable[..., float | None]:
    """``value(dataset label, model, noisy, key)`` over finished runs (for
    :func:`markdown_table`)."""
    by_label = {(DATASET_LABELS.get(s.formation, s.formation), s.model): r
                for s, r in results.items()}

    def value(dataset: str, method: str, noisy: int, key: str) -> float | None:
        r = by_label.get((dataset, method))
        return None if r is None else r.value(noisy, key)

    return value


# ---------------------------------------------------------------------------------------------
# 7. Figures


def new_figure(width_px: int, height_px: int, dpi: int = 100):
    """An off-screen matplotlib figure of the given size in pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    FigureCanvasAgg(fig)  # off-screen, no pyplot state
    return fig


def save_figure(fig, path: Path) -> None:
    """PNG through a temporary name and a rename."""
    tmp = path.with_name("." + path.name + ".partial.png")
    fig.savefig(tmp, format="png", dpi=fig.dpi)
    os.replace(tmp, path)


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


@dataclass
class Prediction:
    """One test frame through one model, all robots.

    Attributes:
        rgb: (N, H, W, 3) uint8, the (possibly corrupted) input at the network's size.
        depth: (N, H, W) float32 metres, ground truth (0 = invalid).
        seg: (N, H, W) int64 ground-truth classes.
        pred_depth: (N, H, W) float32 metres.
        pred_seg: (N, H, W) int64 classes.
        noisy: (N,) bool, cameras perturbed in this frame.
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    pred_depth: np.ndarray
    pred_seg: np.ndarray
    noisy: np.ndarray


def predict(checkpoint: Path, data: Path, index: int = 0, split: str = "test",
            device: str = "auto") -> Prediction:
    """Run a checkpoint on sample ``index`` of ``split`` of one dataset.

    The model is rebuilt from the checkpoint's own config (no other file is read), and the
    sample is read the way training read it (same split, size and normalisation).
    """
    import torch

    from train.api import load_checkpoint, resolve_device
    from train.data import FrameDataset, denormalize, open_datasets
    from train.models import build_model

    ckpt = load_checkpoint(checkpoint)
    config = ckpt["config"]
    model = build_model(config.replace(encoder_weights=None))
    model.load_state_dict(ckpt["model"])
    dev = resolve_device(device)
    model.to(dev).eval()
    dataset = FrameDataset(open_datasets([str(data)]), split, config.val_fraction,
                           config.test_fraction, size=config.image_size,
                           comm_range=config.comm_range)
    sample = dataset[index]
    dataset.close()
    with torch.no_grad():
        out = model(sample["image"][None].to(dev), sample["p_ij"][None].to(dev),
                    sample["adjacency"][None].to(dev))
    rgb = (denormalize(sample["image"]).clamp(0, 1) * 255).round().byte()  # (N, 3, H, W)
    return Prediction(
        rgb=rgb.permute(0, 2, 3, 1).numpy(),
        depth=sample["depth"].numpy(), seg=sample["seg"].numpy(),
        pred_depth=out["depth"][0].float().cpu().numpy(),
        pred_seg=out["seg"][0].argmax(dim=1).cpu().numpy(),
        noisy=sample["noisy"].numpy(),
    )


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

    from simgen.preview import colorize_seg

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


def report_header(command: str, scale: Scale, seconds: float,
                  results: Mapping[RunSpec, RunResult]) -> str:
    """Markdown lines: the command, the date, the machine, the scale, the times.

    ``seconds`` is this invocation's wall time; a resumed workspace also reports the training
    and evaluation time its runs recorded when they were made.
    """
    import torch

    m = machine_description()
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    hw = f"{m['cpu_count']} CPU cores" + (f", GPU {m['gpu']}" if m.get("gpu") else ", no GPU")
    run_seconds = sum(sum(r.seconds.values()) for r in results.values())
    return (
        f"Command: `simgen {command}`  \n"
        f"Date: {when}; machine: {m['platform']}, {hw}, torch threads "
        f"{torch.get_num_threads()}; simgen {__version__}, torch {m.get('torch_version', '?')}"
        "  \n"
        f"Scale `{scale.name}`: {scale.frames} frames per formation at "
        f"{scale.height}x{scale.width} in {scale.num_shards} shards (split by shard: test = "
        f"the last {scale.test_fraction:.0%} of the trajectory); networks at "
        f"{'x'.join(map(str, scale.resize)) if scale.resize else 'that size'}, width "
        f"{scale.width_mult}, {scale.steps} optimiser steps of {scale.batch_size} frames "
        f"per model  \n"
        f"Wall time of this invocation {seconds / 60:.1f} min; training and evaluation of the "
        f"{len(results)} runs {run_seconds / 60:.1f} min, summed over the runs as each recorded "
        "it (runs trained side by side with --jobs overlap)\n"
    )


def results_document(ws: Workspace, results: Mapping[RunSpec, RunResult],
                     seconds: float) -> dict[str, Any]:
    """``results.json``: every number with the config that made it, and where and when."""
    return {
        "command": f"simgen {ws.command}", "scale": ws.scale.to_json(), "seed": ws.seed,
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine_description(), "wall_seconds": round(seconds, 1),
        "protocol": {
            "noise_levels": list(NOISE_LEVELS), "metrics": [k for k, _, _ in METRICS],
            "baseline": "trained on the clean dataset",
            "others": "trained on the clean, 1-noisy and 2-noisy datasets together",
            "test_split": "the last shards of each trajectory (train.data.split_shards); "
                          "metrics over all cameras, and under noisy/clean per camera group",
        },
        "runs": [r.to_json() for r in results.values()],
    }
