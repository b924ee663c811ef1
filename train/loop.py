"""The training loop and the evaluation loop, and :func:`train` / :func:`evaluate` on them.

Under ``torchrun`` (``WORLD_SIZE > 1``) training runs as PyTorch DDP: gloo on CPU, nccl on
CUDA; ``--batch-size`` is per process; validation is split across processes and its sums are
all-reduced; rank 0 alone writes.

A step does only the work a bare forward + backward + Adam loop does, plus the loss: the
tensors it needs go to the device (not the poses or noise flags), and the loss stays on the
device until every :data:`SYNC_EVERY` steps, when one host transfer checks it is finite,
adds it up and updates the progress bar. The next batch is read by one prefetch thread while
the current one computes, in training and in evaluation (with ``--workers 0`` the read would
otherwise add to every step; torch's kernels and the backward pass release the GIL, so the
read runs beside them). The
batches and their order are those of a serial loop, so a run stays bit-deterministic.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler, Subset

from simgen.core.errors import DatasetError, UsageError
from simgen.core.files import write_json_atomic
from simgen.core.limits import check_frame_pixels
from train.checkpoint import (
    check_init,
    clear_out,
    init_encoder,
    json_safe,
    load_checkpoint,
    load_weights,
    make_checkpoint,
    open_checkpoint,
    prepare_out,
    save_atomic,
)
from train.config import SELECT_LOWER_IS_BETTER, TrainConfig
from train.data import (
    FrameDataset,
    class_pixel_counts,
    denormalize,
    loader_error,
    open_datasets,
    split_datasets,
)
from train.data import native_size as _native_size
from train.device import (
    autocast,
    check_precision,
    check_sync_bn,
    dist_env,
    distribute,
    grad_scaler,
    inference_precision,
    memory_format,
    resolve_device,
)
from train.losses import sqrt_inverse_weights, total_loss
from train.metrics import GroupMetrics
from train.models import bandwidth, build_model
from train.schedule import lr_factor

#: Steps between host syncs of the training loss (NaN check, running mean, progress bar).
SYNC_EVERY = 10
#: What a training step reads from a sample; evaluation also needs the noise flags and codes.
TRAIN_KEYS = ("image", "p_ij", "adjacency", "depth", "seg", "available")
EVAL_KEYS = (*TRAIN_KEYS, "noisy", "corruption")


class TrainingError(UsageError):
    """The run cannot go on (a NaN loss); the message names where, and what was kept."""


# ---------------------------------------------------------------------------------------------
# one step's pieces


def complete_config(config: TrainConfig) -> tuple[TrainConfig, list]:
    """Fill in what the data decides (image size, classes, cameras) and the default ``out``."""
    specs = open_datasets(config.data, config.verify)
    size = config.resize or _native_size(specs)
    check_frame_pixels(specs[0].num_cameras, *size, batch=config.batch_size,
                       flags="--batch-size {batch} x {cameras} cameras x "
                       + ("--resize" if config.resize else "images of") + " {height} {width}")
    out = config.out or str(Path("runs") / f"{config.model}-{config.task}")
    done = config.replace(image_size=size, num_classes=len(specs[0].class_names),
                          num_cameras=specs[0].num_cameras, out=out)
    return done, specs


def make_loader(dataset, batch_size: int, workers: int, device: torch.device,
                sampler=None) -> DataLoader:
    """Batches of whole frames; pinned memory on CUDA."""
    return DataLoader(
        dataset, batch_size=batch_size, sampler=sampler, shuffle=False, num_workers=workers,
        pin_memory=device.type == "cuda", persistent_workers=workers > 0, drop_last=False,
    )


#: Keys that stay on the host: the loop branches on them (a device tensor would cost a sync).
HOST_KEYS = ("available",)


def to_device(batch: dict[str, torch.Tensor], device: torch.device,
              keys: Sequence[str]) -> dict[str, torch.Tensor]:
    """The ``keys`` of a batch on ``device``, asynchronously from pinned memory (those of
    :data:`HOST_KEYS` stay where they are); a key the batch lacks is skipped."""
    return {k: batch[k] if k in HOST_KEYS else batch[k].to(device, non_blocking=True)
            for k in keys if k in batch}


def forward(net: torch.nn.Module, batch: dict[str, torch.Tensor], device: torch.device,
            precision: str) -> dict[str, torch.Tensor]:
    """The network on a batch, under the run's precision."""
    with autocast(device, precision):
        return net(batch["image"], batch["p_ij"], batch["adjacency"])


def available_only(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]
                   ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """Outputs and batch restricted to the available robots, as one frame of M robots.

    A robot that sent nothing (``available`` False, the ``dropout`` failure) has no image to
    be judged on: it leaves the loss (the losses are means over robots, so the mean is then
    over the M available robots of the batch).

    Shapes:
        out / batch tensors (B, N, ...) -> (1, M, ...); unchanged when all are available.
    """
    available = batch.get("available")
    if available is None or bool(available.all()):
        return out, batch
    keep = available.bool()  # (B, N), on the host

    def pick(t: torch.Tensor) -> torch.Tensor:
        return t[keep.to(t.device)][None]  # (1, M, ...)

    return ({k: pick(v) for k, v in out.items()},
            {k: pick(batch[k]) for k in ("image", "depth", "seg") if k in batch})


def loss_of(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor],
            config: TrainConfig, class_weights: torch.Tensor | None = None) -> torch.Tensor:
    """The training loss (float32) of a batch, over its available robots; ``class_weights``
    (K,) weigh the cross entropy (``--class-weights``)."""
    out, batch = available_only(out, batch)
    if batch["image"].shape[1] == 0:  # nobody sent anything: no loss, a zero with a graph
        return sum(v.sum() for v in out.values()) * 0.0
    rgb = denormalize(batch["image"]) if config.smooth_weight and "depth" in out else None
    return total_loss(out, batch, rgb, config.smooth_weight, config.depth_scale,
                      config.max_depth, class_weights)["loss"]


# ---------------------------------------------------------------------------------------------
# loops


@dataclass
class EpochStats:
    """What one training epoch measured."""

    loss_sum: float = 0.0  # sum over frames of the (process-averaged) loss
    frames: int = 0  # frames this process trained on
    data_wait: float = 0.0  # seconds waiting for the DataLoader
    last_lr: float = 0.0
    seconds: float = 0.0  # wall time of the epoch's steps


def train_one_epoch(net: torch.nn.Module, loader: Iterable, optimizer: torch.optim.Optimizer,
                    scaler: torch.amp.GradScaler, config: TrainConfig, device: torch.device,
                    epoch: int, steps: int, world: int, bar, kept: str,
                    class_weights: torch.Tensor | None = None) -> EpochStats:
    """``steps`` optimiser steps over ``loader``.

    Args:
        epoch: 1-based; with ``steps`` it places each step on the lr schedule.
        world: DDP processes (losses are averaged over them before the NaN check, so every
            process stops together).
        bar: a tqdm bar to advance.
        kept: what the run keeps, for the error message of a NaN loss.
        class_weights: (K,) of the cross entropy, or None.

    Raises:
        TrainingError: the loss became NaN or infinite.
    """
    net.train()
    t0 = time.perf_counter()
    stats = EpochStats()
    total_steps = config.epochs * steps
    pending: list[torch.Tensor] = []  # loss x frames of the steps since the last sync
    frames: list[int] = []  # frames of those steps
    it = iter(loader)
    with ThreadPoolExecutor(1, thread_name_prefix="simgen-prefetch",
                            initializer=_prefetch_threads,
                            initargs=(torch.get_num_threads(),)) as prefetch:
        upcoming = prefetch.submit(next, it)
        for step in range(1, steps + 1):
            t_wait = time.perf_counter()
            batch = to_device(upcoming.result(), device, TRAIN_KEYS)
            stats.data_wait += time.perf_counter() - t_wait
            global_step = (epoch - 1) * steps + step - 1
            stats.last_lr = config.lr * lr_factor(config.schedule, global_step, total_steps,
                                                  config.warmup_steps)
            for group in optimizer.param_groups:
                group["lr"] = stats.last_lr
            loss = loss_of(forward(net, batch, device, config.precision), batch, config,
                           class_weights)
            if step < steps:  # the next batch is read while backward runs (no GIL needed)
                upcoming = prefetch.submit(next, it)
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(optimizer)
            scaler.update()
            n = batch["image"].shape[0]
            pending.append(loss.detach() * n)
            frames.append(n)
            stats.frames += n
            if len(pending) == SYNC_EVERY or step == steps:
                _sync(pending, frames, stats, world, bar, epoch, step, kept)
    stats.seconds = time.perf_counter() - t0
    return stats


_END = object()


def prefetched(loader: Iterable) -> Iterable:
    """The batches of ``loader`` in order, each next one read by a thread while the caller
    computes on the one it holds (the evaluation loop's form of the training loop's prefetch:
    the same batches, so the same metrics)."""
    it = iter(loader)
    with ThreadPoolExecutor(1, thread_name_prefix="simgen-prefetch",
                            initializer=_prefetch_threads,
                            initargs=(torch.get_num_threads(),)) as prefetch:
        upcoming = prefetch.submit(next, it, _END)
        while (batch := upcoming.result()) is not _END:
            upcoming = prefetch.submit(next, it, _END)
            yield batch


def _prefetch_threads(compute_threads: int) -> None:
    """The prefetch thread's own torch work (arrays into tensors, the resize, the collation's
    copies) runs on one intra-op thread when the compute threads hold every core: with torch's
    default it starts an OpenMP team of its own, whose threads spin against them. Measured on
    2 cores (docs/performance.md, *Training*): trainer / bare 0.87-0.95 against 0.68-0.87 with
    two threads of compute; with one (``--jobs 2``) the default was the faster, so it stays
    there."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity API (macOS, Windows)
        cores = os.cpu_count() or 1
    if compute_threads >= cores:
        torch.set_num_threads(1)


def _sync(pending: list[torch.Tensor], frames: list[int], stats: EpochStats, world: int, bar,
          epoch: int, step: int, kept: str) -> None:
    """The one host sync of the last steps: average over processes, check every loss is
    finite, add them up, advance the bar; empties ``pending`` and ``frames``.

    Raises:
        TrainingError: a loss was NaN or infinite (naming its epoch and step).
    """
    values = torch.stack(pending)
    if world > 1:
        dist.all_reduce(values)
        values /= world
    values = values.cpu().double()
    bad = (~torch.isfinite(values)).nonzero()
    if len(bad):
        bar.close()
        i = int(bad[0])
        raise TrainingError(f"loss became {float(values[i]) / frames[i]} at epoch {epoch}, "
                            f"step {step - len(pending) + 1 + i}; stopped ({kept}); try a "
                            "lower --lr")
    stats.loss_sum += float(values.sum())
    bar.set_postfix(loss=f"{float(values[-1]) / frames[-1]:.4f}")
    bar.update(len(pending))
    pending.clear()
    frames.clear()


@torch.no_grad()
def run_evaluation(model: torch.nn.Module, loader: Iterable, config: TrainConfig,
                   device: torch.device, precision: str = "fp32", progress: bool = False,
                   desc: str = "eval", class_weights: torch.Tensor | None = None
                   ) -> GroupMetrics:
    """Metrics and mean loss of ``model`` over ``loader`` (reduced over DDP processes); the
    loss weighs classes by ``class_weights`` (K,) as training did."""
    from tqdm import tqdm

    model.eval()
    acc = GroupMetrics(config.tasks, config.num_classes, config.max_depth)
    loss_sum = torch.zeros((), dtype=torch.float64, device=device)
    total = len(loader) if hasattr(loader, "__len__") else None
    for batch in tqdm(prefetched(loader), total=total, desc=desc, disable=not progress,
                      leave=False, dynamic_ncols=True):
        batch = to_device(batch, device, EVAL_KEYS)
        out = {k: v.float() for k, v in forward(model, batch, device, precision).items()}
        n = batch["image"].shape[0]
        loss_sum += loss_of(out, batch, config, class_weights).double() * n
        acc.frames += n
        acc.update(out, batch)
    acc.loss_sum = float(loss_sum)
    acc.all_reduce()
    return acc


# ---------------------------------------------------------------------------------------------
# train


def _val_record(acc: GroupMetrics, class_names: Sequence[str]) -> dict[str, Any]:
    res = acc.result("all", class_names)
    rec: dict[str, Any] = {"val_loss": acc.loss_sum / max(acc.frames, 1)}
    rec.update({f"val_{k}": v for k, v in res.items()})
    return rec


def _improves(value: Any, best: Any, metric: str) -> bool:
    """Whether ``value`` of the selected figure beats ``best`` (None: nothing saved yet)."""
    if best is None:
        return True
    if value is None or not math.isfinite(value):
        return False
    lower = SELECT_LOWER_IS_BETTER.get(metric, True)
    return value < best if lower else value > best


def train(config: TrainConfig) -> Path:
    """Train a model as ``config`` says; returns the run folder.

    Raises:
        UsageError: bad datasets, an existing run folder without --force/--resume, a
            ``--resume`` whose checkpoint has another architecture.
        ConfigError: a precision or ``sync_bn`` this device cannot run.
        TrainingError: the loss became NaN or infinite (``last.pt`` keeps the last good epoch).
    """
    rank, world, local_rank = dist_env()
    distributed = world > 1
    device = resolve_device(config.device, local_rank)
    check_precision(config.precision, device)
    check_sync_bn(config.sync_bn, device, distributed)
    config, specs = complete_config(config)
    if config.init and not config.resume:
        check_init(config)
    out = prepare_out(config)  # every rank checks before any rank writes
    if distributed and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if rank == 0:
        clear_out(config)
    if distributed:
        dist.barrier()
    try:
        return _train(config, specs, out, rank, world, device)
    finally:
        if distributed and dist.is_initialized():
            dist.destroy_process_group()


def _train(config: TrainConfig, specs: list, out: Path, rank: int, world: int,
           device: torch.device) -> Path:
    """One run, phase by phase (as torchvision's reference ``main`` reads): data, model and
    optimiser, then per epoch: train, validate, checkpoint and log."""
    data = get_data(config, specs, rank, world, device)
    parts = build_parts(config, data, out, world, device)
    if rank == 0:
        write_run_info(config, data, parts, out, world, device)
    for epoch in range(parts.start, config.epochs + 1):
        record, val = run_epoch(config, data, parts, epoch, out, rank, world, device)
        if rank == 0:
            save_epoch(config, data, parts, epoch, record, val, out)
    if world > 1:
        dist.barrier()
    return out


@dataclass
class RunData:
    """What a run reads: its splits, their loaders and the criterion's class weights."""

    train_set: FrameDataset
    val_set: FrameDataset | None
    test_shards: dict[str, list[str]]
    sampler: DistributedSampler
    loader: DataLoader
    val_loader: DataLoader | None
    steps: int  # optimiser steps per epoch
    class_names: tuple[str, ...]
    class_weights: torch.Tensor | None  # (K,) on the device; None: plain cross entropy
    metric: str  # the figure that picks best.pt


def get_data(config: TrainConfig, specs: list, rank: int, world: int,
             device: torch.device) -> RunData:
    """The splits, their loaders (training sharded over DDP processes) and class weights."""
    sets = split_datasets(config, specs)  # by shard fraction, or --val-data/--test-data
    train_set, val_set, test_set = sets["train"], sets["val"], sets["test"]
    sampler = DistributedSampler(train_set, num_replicas=world, rank=rank, shuffle=True,
                                 seed=config.seed)
    loader = make_loader(train_set, config.batch_size, config.workers, device, sampler)
    val_loader = None
    if val_set is not None:
        val_loader = make_loader(Subset(val_set, range(rank, len(val_set), world)),
                                 config.batch_size, config.workers, device)
    steps = len(loader) if config.steps_per_epoch is None else min(len(loader),
                                                                   config.steps_per_epoch)
    weights = None
    if config.class_weights == "sqrt-inv":
        weights = sqrt_inverse_weights(class_pixel_counts(train_set)).to(device)
    return RunData(
        train_set=train_set, val_set=val_set,
        test_shards=test_set.shards if test_set else {}, sampler=sampler, loader=loader,
        val_loader=val_loader, steps=steps, class_names=specs[0].class_names,
        class_weights=weights, metric=config.selected if val_set is not None else "train_loss",
    )


@dataclass
class RunParts:
    """What a run trains: the model (``net`` is its DDP wrapper, or itself), the optimiser and
    grad scaler, and where it starts (1, or after the epoch of ``--resume``'s checkpoint)."""

    model: torch.nn.Module
    net: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scaler: torch.amp.GradScaler
    start: int
    best: Any  # the best value of the selected figure so far (None: none yet)


def build_parts(config: TrainConfig, data: RunData, out: Path, world: int,
                device: torch.device) -> RunParts:
    """Model (seeded; ``--init``'s encoder or ``--resume``'s weights), optimiser and scaler.

    Raises:
        UsageError: a ``--resume`` checkpoint of another architecture, or an ``--init``
            checkpoint whose encoder does not fit.
    """
    torch.manual_seed(config.seed)
    model = build_model(config)
    start, best, resumed = 1, None, None
    if config.resume:
        resumed = load_checkpoint(out / "last.pt")
        if resumed["config"].architecture() != config.architecture():
            old, new = resumed["config"].architecture(), config.architecture()
            diff = ", ".join(f"{k} {old[k]!r} (now {new[k]!r})" for k in old if old[k] != new[k])
            raise UsageError(f"--resume: {out}/last.pt was trained with {diff}; "
                             "use the same flags or another --out")
        load_weights(model, resumed["model"], out / "last.pt")
        start = int(resumed["epoch"]) + 1
        saved = resumed.get("best") or {"metric": "val_loss",
                                        "value": resumed.get("best_val_loss")}
        best = saved["value"] if saved["metric"] == data.metric else None
    elif config.init:
        init_encoder(model, config.init, config.init_parts)
    model = model.to(device, memory_format=memory_format(config.memory_format))
    scaler = grad_scaler(device, config.precision)
    net = model
    if world > 1:
        net, model = distribute(model, device, config.sync_bn)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr,
                                 weight_decay=config.weight_decay)
    if resumed is not None:
        optimizer.load_state_dict(resumed["optimizer"])
        if "scaler" in resumed:
            scaler.load_state_dict(resumed["scaler"])
    return RunParts(model, net, optimizer, scaler, start, best)


def write_run_info(config: TrainConfig, data: RunData, parts: RunParts, out: Path, world: int,
                   device: torch.device) -> None:
    """``config.json`` and ``run.json`` of the run folder, and the one line that opens a run."""
    write_json_atomic(out / "config.json", config.to_json())
    weights = data.class_weights
    run_info = {
        "splits": {"train": data.train_set.shards,
                   "val": data.val_set.shards if data.val_set else {}, "test": data.test_shards},
        "frames": {"train": len(data.train_set), "val": len(data.val_set) if data.val_set else 0},
        "bandwidth": bandwidth(config),
        "parameters": sum(p.numel() for p in parts.model.parameters()),
        "class_names": list(data.class_names),
        "class_weights": None if weights is None else weights.tolist(),
        "select": data.metric, "precision": config.precision,
        "memory_format": config.memory_format, "max_depth": config.max_depth,
        "world_size": world, "device": str(device), "torch_version": str(torch.__version__),
    }
    write_json_atomic(out / "run.json", json_safe(run_info))
    bw = run_info["bandwidth"]
    print(f"simgen train: {config.model} / {config.task} ({config.decoder} decoder) on "
          f"{len(data.train_set)} train and {run_info['frames']['val']} val frames, "
          f"{run_info['parameters']:,} parameters; message {bw['message_bytes'] / 1e6:.3f} MB "
          f"vs raw image {bw['raw_image_bytes'] / 1e6:.3f} MB; best.pt by {data.metric}; "
          f"run folder {out}", flush=True)


def run_epoch(config: TrainConfig, data: RunData, parts: RunParts, epoch: int, out: Path,
              rank: int, world: int, device: torch.device
              ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Train one epoch, then validate: the epoch's ``metrics.jsonl`` record and the
    validation figures (None without a validation split); updates ``parts.best``.

    Raises:
        DatasetError: a damaged chunk (one line; the last checkpoint stays).
        TrainingError: a NaN loss.
    """
    from tqdm import tqdm

    data.sampler.set_epoch(epoch)
    t0 = time.perf_counter()
    bar = tqdm(total=data.steps, desc=f"epoch {epoch}/{config.epochs}", dynamic_ncols=True,
               disable=not (config.progress and rank == 0), file=sys.stderr)
    kept = (f"{out}/last.pt keeps epoch {epoch - 1}" if epoch > 1
            else "no checkpoint was written")
    try:
        stats = train_one_epoch(parts.net, data.loader, parts.optimizer, parts.scaler, config,
                                device, epoch, data.steps, world, bar, kept,
                                data.class_weights)
        bar.close()
        val = None
        if data.val_loader is not None:
            acc = run_evaluation(parts.model, data.val_loader, config, device,
                                 inference_precision(config.precision, device),
                                 class_weights=data.class_weights)
            val = _val_record(acc, data.class_names)
    except Exception as e:  # a damaged chunk: one line, the last checkpoint stays
        bar.close()
        damaged = loader_error(e)
        if damaged is None:
            raise
        raise DatasetError(f"{damaged} (epoch {epoch}; {kept})") from None
    train_seconds = stats.seconds
    record: dict[str, Any] = {"epoch": epoch,
                              "train_loss": stats.loss_sum / max(stats.frames, 1)}
    if val is not None:
        record.update(val)
    score = record.get(data.metric)
    improved = _improves(score, parts.best, data.metric)
    if improved:
        parts.best = score
    record.update({
        "best": improved, "select": data.metric, "lr": stats.last_lr,
        "seconds": time.perf_counter() - t0, "train_seconds": train_seconds,
        "train_samples_per_s": stats.frames * world / max(train_seconds, 1e-9),
        "data_wait_share": stats.data_wait / max(train_seconds, 1e-9), "steps": data.steps,
    })
    return record, val


def save_epoch(config: TrainConfig, data: RunData, parts: RunParts, epoch: int,
               record: dict[str, Any], val: dict[str, Any] | None, out: Path) -> None:
    """``last.pt`` (and ``best.pt`` when the epoch improved), its ``metrics.jsonl`` line and
    the printed summary (rank 0)."""
    ckpt = make_checkpoint(parts.model, parts.optimizer, parts.scaler, config, epoch,
                           {"metric": data.metric, "value": parts.best}, data.class_names, val,
                           data.class_weights)
    save_atomic(ckpt, out / "last.pt")
    if record["best"]:
        save_atomic(ckpt, out / "best.pt")
    with open(out / "metrics.jsonl", "a") as f:
        f.write(json.dumps(json_safe(record)) + "\n")
    shown = " ".join(f"{k}={record[k]:.4g}" for k in
                     ("train_loss", "val_loss", "val_abs_rel", "val_miou") if k in record
                     and record[k] is not None and math.isfinite(record[k]))
    print(f"epoch {epoch}/{config.epochs}: {shown}{' (best)' if record['best'] else ''}",
          flush=True)


# ---------------------------------------------------------------------------------------------
# evaluate


def evaluate(
    checkpoint: str | os.PathLike,
    data: Sequence[str | os.PathLike],
    split: str = "all",
    device: str = "auto",
    batch_size: int | None = None,
    workers: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Metrics of a checkpoint on datasets, for all cameras and for noisy / clean ones.

    Args:
        checkpoint: ``best.pt`` or ``last.pt`` of a run.
        data: dataset directories (their class table and camera count must be the model's).
        split: ``all`` (default: every frame, for a dataset the model never trained on) or
            ``train | val | test``, recomputed exactly as in training from the checkpoint's
            fractions.
        device: ``auto | cpu | cuda``.
        batch_size: default the checkpoint's.
        workers: DataLoader workers.
        progress: show a progress bar.

    Returns:
        ``{abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3, images, uncapped}`` (depth models;
        ground truth beyond ``max_depth`` metres left out, ``uncapped`` the same errors without
        the cap) and ``{miou, per_class_iou, pixels}`` (segmentation models) at the top level
        for all cameras, the same under ``"noisy"`` and ``"clean"``, per corruption kind
        under ``"by_kind"`` (``{name: {"frames", "cameras", "others"}}``: the cameras the kind
        hit, and the unperturbed cameras of the frames it hit; failures included), the
        number of ``"unavailable"`` camera-images left out (``dropout``), plus ``loss``,
        ``frames``, ``max_depth``, ``precision``, ``checkpoint``, ``data``, ``split``,
        ``model``, ``task``, ``epoch``. NaN (no image in a group, or a class absent) is None.

    Raises:
        UsageError: a bad checkpoint, datasets whose class table or camera count differs from
            the model's.
    """
    run = open_checkpoint(checkpoint, data, split, device)
    config, names = run.config, run.ckpt["class_names"]
    precision = inference_precision(config.precision, run.device)
    loader = make_loader(run.dataset, batch_size or config.batch_size, workers, run.device)
    weights = run.ckpt.get("class_weights")
    weights = None if weights is None else torch.tensor(weights, device=run.device)
    acc = run_evaluation(run.model, loader, config, run.device, precision, progress=progress,
                         class_weights=weights)
    run.dataset.close()
    result: dict[str, Any] = acc.result("all", names)
    for g in ("noisy", "clean"):
        result[g] = acc.result(g, names)
    result["by_kind"] = acc.by_kind(names)
    result["unavailable"] = acc.unavailable
    result.update({
        "loss": acc.loss_sum / max(acc.frames, 1), "frames": acc.frames,
        "max_depth": config.max_depth, "precision": precision,
        "checkpoint": str(checkpoint), "data": [str(d) for d in data], "split": split,
        "model": config.model, "task": config.task, "epoch": run.ckpt["epoch"],
    })
    return json_safe(result)
