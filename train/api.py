"""Python API of the trainer: :func:`train` and :func:`evaluate` (the CLI is a thin layer).

::

    from train.api import TrainConfig, train, evaluate
    run = train(TrainConfig(data=("data/circle", "data/circle-noisy2"), model="mp-pose"))
    metrics = evaluate(run / "best.pt", ["data/circle-noisy2"], split="test")

A run folder holds ``config.json`` (the :class:`TrainConfig`, completed from the data),
``run.json`` (shards of each split, bandwidth, parameter count, versions), ``metrics.jsonl``
(one object per epoch), ``last.pt`` (every epoch) and ``best.pt`` (lowest validation loss).
A checkpoint holds weights, config, class names and the input normalisation: enough to
evaluate with no other file.

Under ``torchrun`` (``WORLD_SIZE > 1``) training runs as PyTorch DDP: gloo on CPU, nccl on
CUDA; ``--batch-size`` is per process; validation is split across processes and its sums are
all-reduced; rank 0 alone writes.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler, Subset

from simgen.errors import UsageError
from train.config import TrainConfig
from train.data import IMAGENET_MEAN, IMAGENET_STD, FrameDataset, denormalize, open_datasets
from train.data import native_size as _native_size
from train.losses import total_loss
from train.metrics import ConfusionMatrix, DepthErrors
from train.models import bandwidth, build_model

__all__ = ["TrainConfig", "TrainingError", "evaluate", "load_checkpoint", "train"]

CHECKPOINT_FORMAT = "simgen-train/1"
RUN_FILES = ("config.json", "run.json", "metrics.jsonl", "last.pt", "best.pt")
GROUPS = ("all", "noisy", "clean")


class TrainingError(UsageError):
    """The run cannot go on (a NaN loss); the message names where, and what was kept."""


# ---------------------------------------------------------------------------------------------
# setup


def _dist_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; (0, 1, 0) without it."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0"))


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA when available, else CPU.

    Raises:
        UsageError: ``cuda`` asked for on a machine without it.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise UsageError("--device cuda: no CUDA device here; use --device cpu or auto")
        return torch.device("cuda", local_rank)
    return torch.device("cpu")


def complete_config(config: TrainConfig) -> tuple[TrainConfig, list]:
    """Fill in what the data decides (image size, classes, cameras) and the default ``out``."""
    specs = open_datasets(config.data)
    size = config.resize or _native_size(specs)
    out = config.out or str(Path("runs") / f"{config.model}-{config.task}")
    done = config.replace(image_size=size, num_classes=len(specs[0].class_names),
                          num_cameras=specs[0].num_cameras, out=out)
    return done, specs


def _loader(dataset, batch_size: int, workers: int, device: torch.device,
            sampler=None) -> DataLoader:
    return DataLoader(
        dataset, batch_size=batch_size, sampler=sampler, shuffle=False, num_workers=workers,
        pin_memory=device.type == "cuda", persistent_workers=workers > 0, drop_last=False,
    )


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


# ---------------------------------------------------------------------------------------------
# evaluation (shared by validation during training and by evaluate)


class GroupMetrics:
    """Depth errors and a confusion matrix for all cameras, noisy ones and clean ones."""

    def __init__(self, tasks: tuple[str, ...], num_classes: int) -> None:
        self.tasks = tasks
        self.depth = {g: DepthErrors() for g in GROUPS}
        self.conf = {g: ConfusionMatrix(num_classes) for g in GROUPS}
        self.loss_sum = 0.0
        self.frames = 0

    def update(self, out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> None:
        noisy = batch["noisy"].cpu()  # (B, N)
        masks = {"all": torch.ones_like(noisy), "noisy": noisy, "clean": ~noisy}
        pred_seg = out["seg"].argmax(dim=2).cpu() if "seg" in out else None  # (B, N, H, W)
        for g, m in masks.items():
            if "depth" in out:
                self.depth[g].update(out["depth"].cpu()[m], batch["depth"].cpu()[m])
            if pred_seg is not None:
                self.conf[g].update(pred_seg[m], batch["seg"].cpu()[m])

    def all_reduce(self) -> None:
        """Sum the accumulators over DDP processes (no-op without a process group)."""
        if not (dist.is_available() and dist.is_initialized()):
            return
        for g in GROUPS:
            d = self.depth[g]
            t = torch.cat([d.sums, torch.tensor([float(d.count)], dtype=torch.float64)])
            dist.all_reduce(t)
            d.sums, d.count = t[:-1], int(t[-1].item())
            dist.all_reduce(self.conf[g].mat)
        t = torch.tensor([self.loss_sum, float(self.frames)], dtype=torch.float64)
        dist.all_reduce(t)
        self.loss_sum, self.frames = float(t[0]), int(t[1])

    def result(self, group: str, class_names: Sequence[str]) -> dict[str, Any]:
        """Metrics of one group: depth errors and/or ``miou``, ``per_class_iou``, counts."""
        out: dict[str, Any] = {}
        if "depth" in self.tasks:
            out.update(self.depth[group].compute())
            out["images"] = self.depth[group].count
        if "seg" in self.tasks:
            c = self.conf[group]
            out["miou"] = c.miou()
            out["per_class_iou"] = dict(zip(class_names, c.iou().tolist(), strict=True))
            out["pixels"] = int(c.mat.sum())
        return out


@torch.no_grad()
def run_evaluation(model: torch.nn.Module, loader: Iterable, tasks: tuple[str, ...],
                   num_classes: int, smooth_weight: float, device: torch.device,
                   progress: bool = False, desc: str = "eval",
                   depth_unit: float = 1.0) -> GroupMetrics:
    """Metrics and mean loss of ``model`` over ``loader`` (reduced over DDP processes)."""
    from tqdm import tqdm

    model.eval()
    acc = GroupMetrics(tasks, num_classes)
    for batch in tqdm(loader, desc=desc, disable=not progress, leave=False, dynamic_ncols=True):
        batch = _to(batch, device)
        out = model(batch["image"], batch["p_ij"], batch["adjacency"])
        loss = total_loss(out, batch, denormalize(batch["image"]), smooth_weight,
                          depth_unit)["loss"]
        n = batch["image"].shape[0]
        acc.loss_sum += float(loss) * n
        acc.frames += n
        acc.update(out, batch)
    acc.all_reduce()
    return acc


def _json_safe(obj: Any) -> Any:
    """NaN -> None (strict JSON), recursively."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------------
# checkpoints


def _save_atomic(obj: dict, path: Path) -> None:
    tmp = path.with_name("." + path.name + ".partial")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load a checkpoint written by :func:`train` (on the CPU).

    Returns:
        The checkpoint dict; ``["config"]`` is a :class:`TrainConfig`.

    Raises:
        UsageError: a missing file or one that is not a simgen-train checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"--checkpoint {path}: no such file (a run folder has best.pt, last.pt)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means "not ours"
        raise UsageError(f"{path}: not a simgen-train checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise UsageError(f"{path}: not a simgen-train checkpoint (format {CHECKPOINT_FORMAT})")
    ckpt["config"] = TrainConfig.from_dict(ckpt["config"])
    return ckpt


def _load_weights(model: torch.nn.Module, state: dict, path: Path | str) -> None:
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0]
        raise UsageError(
            f"{path}: its weights do not fit the model its config describes ({first})"
        ) from None


# ---------------------------------------------------------------------------------------------
# training


def _prepare_out(config: TrainConfig, rank: int) -> Path:
    """Check the run folder against --resume / --force (raises before anything is written)."""
    out = Path(config.out)
    existing = [n for n in RUN_FILES if (out / n).exists()]
    if config.resume:
        if not (out / "last.pt").is_file():
            raise UsageError(f"--resume: {out}/last.pt does not exist; start without --resume")
    elif existing and not config.force:
        raise UsageError(
            f"--out {out} already holds a run ({', '.join(existing)}): pass --resume to "
            "continue it, --force to overwrite it, or another --out"
        )
    return out


def _clear_out(config: TrainConfig) -> None:
    """Create the run folder; with ``--force``, remove the previous run's files (only those)."""
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    if not config.resume:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)


def _checkpoint(model, optimizer, config, epoch, best, class_names, val) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "config": config.to_dict(),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "epoch": epoch,
        "best_val_loss": best,
        "class_names": list(class_names),
        "normalization": {"mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD)},
        "val": _json_safe(val),
        "torch_version": str(torch.__version__),
    }


def _val_record(acc: GroupMetrics, class_names: Sequence[str]) -> dict[str, Any]:
    res = acc.result("all", class_names)
    rec: dict[str, Any] = {"val_loss": acc.loss_sum / max(acc.frames, 1)}
    rec.update({f"val_{k}": v for k, v in res.items()})
    return rec


def train(config: TrainConfig) -> Path:
    """Train a model as ``config`` says; returns the run folder.

    Raises:
        UsageError: bad datasets, an existing run folder without --force/--resume, a
            ``--resume`` whose checkpoint has another architecture.
        TrainingError: the loss became NaN or infinite (``last.pt`` keeps the last good epoch).
    """
    from tqdm import tqdm

    rank, world, local_rank = _dist_env()
    device = resolve_device(config.device, local_rank)
    config, specs = complete_config(config)
    out = _prepare_out(config, rank)  # every rank checks before any rank writes
    distributed = world > 1
    if distributed and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if rank == 0:
        _clear_out(config)
    if distributed:
        dist.barrier()
    try:
        return _train(config, specs, out, rank, world, device, distributed, tqdm)
    finally:
        if distributed and dist.is_initialized():
            dist.destroy_process_group()


def _train(config, specs, out, rank, world, device, distributed, tqdm) -> Path:
    class_names = specs[0].class_names
    kw = dict(val_fraction=config.val_fraction, test_fraction=config.test_fraction,
              size=config.image_size, comm_range=config.comm_range)
    train_set = FrameDataset(specs, "train", **kw)
    val_set = FrameDataset(specs, "val", **kw) if config.val_fraction > 0 else None

    torch.manual_seed(config.seed)
    model = build_model(config).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr,
                                 weight_decay=config.weight_decay)
    start, best = 1, math.inf
    if config.resume:
        ckpt = load_checkpoint(out / "last.pt")
        if ckpt["config"].architecture() != config.architecture():
            old, new = ckpt["config"].architecture(), config.architecture()
            diff = ", ".join(f"{k} {old[k]!r} (now {new[k]!r})" for k in old if old[k] != new[k])
            raise UsageError(f"--resume: {out}/last.pt was trained with {diff}; "
                             "use the same flags or another --out")
        _load_weights(model, ckpt["model"], out / "last.pt")
        optimizer.load_state_dict(ckpt["optimizer"])
        start, best = int(ckpt["epoch"]) + 1, float(ckpt["best_val_loss"])
    net = model
    if distributed:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None)

    if rank == 0:
        (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
        run_info = {
            "splits": {"train": train_set.shards, "val": val_set.shards if val_set else {},
                       "test": FrameDataset(specs, "test", **kw).shards},
            "frames": {"train": len(train_set), "val": len(val_set) if val_set else 0},
            "bandwidth": bandwidth(config),
            "parameters": sum(p.numel() for p in model.parameters()),
            "class_names": list(class_names),
            "world_size": world, "device": str(device), "torch_version": str(torch.__version__),
        }
        (out / "run.json").write_text(json.dumps(_json_safe(run_info), indent=2) + "\n")
        bw = run_info["bandwidth"]
        print(f"simgen train: {config.model} / {config.task} on {len(train_set)} train and "
              f"{run_info['frames']['val']} val frames, {run_info['parameters']:,} parameters; "
              f"message {bw['message_bytes'] / 1e6:.3f} MB vs raw image "
              f"{bw['raw_image_bytes'] / 1e6:.3f} MB; run folder {out}", flush=True)

    sampler = DistributedSampler(train_set, num_replicas=world, rank=rank, shuffle=True,
                                 seed=config.seed)
    loader = _loader(train_set, config.batch_size, config.workers, device, sampler)
    val_loader = None
    if val_set is not None:
        val_loader = _loader(Subset(val_set, range(rank, len(val_set), world)),
                             config.batch_size, config.workers, device)
    steps = len(loader) if config.steps_per_epoch is None else min(len(loader),
                                                                   config.steps_per_epoch)
    for epoch in range(start, config.epochs + 1):
        sampler.set_epoch(epoch)
        net.train()
        t0 = time.perf_counter()
        wait, loss_sum, seen = 0.0, 0.0, 0
        bar = tqdm(total=steps, desc=f"epoch {epoch}/{config.epochs}", dynamic_ncols=True,
                   disable=not (config.progress and rank == 0), file=sys.stderr)
        it = iter(loader)
        for step in range(1, steps + 1):
            t_wait = time.perf_counter()
            batch = _to(next(it), device)
            wait += time.perf_counter() - t_wait
            out_ = net(batch["image"], batch["p_ij"], batch["adjacency"])
            loss = total_loss(out_, batch, denormalize(batch["image"]),
                              config.smooth_weight, config.depth_scale)["loss"]
            value = loss.detach().clone()
            if distributed:
                dist.all_reduce(value)
                value /= world
            if not torch.isfinite(value):
                bar.close()
                kept = (f"{out}/last.pt keeps epoch {epoch - 1}" if epoch > 1
                        else "no checkpoint was written")
                raise TrainingError(f"loss became {float(value)} at epoch {epoch}, step {step}; "
                                    f"stopped ({kept}); try a lower --lr")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            n = batch["image"].shape[0]
            loss_sum += float(value) * n
            seen += n
            bar.set_postfix(loss=f"{float(value):.4f}")
            bar.update()
        bar.close()
        del it
        train_seconds = time.perf_counter() - t0
        record: dict[str, Any] = {"epoch": epoch, "train_loss": loss_sum / max(seen, 1)}
        val = None
        if val_loader is not None:
            acc = run_evaluation(model, val_loader, config.tasks, config.num_classes,
                                 config.smooth_weight, device, depth_unit=config.depth_scale)
            val = _val_record(acc, class_names)
            record.update(val)
        score = record.get("val_loss", record["train_loss"])
        improved = score < best
        best = min(best, score)
        record.update({
            "best": improved, "lr": optimizer.param_groups[0]["lr"],
            "seconds": time.perf_counter() - t0, "train_seconds": train_seconds,
            "train_samples_per_s": seen * world / max(train_seconds, 1e-9),
            "data_wait_share": wait / max(train_seconds, 1e-9), "steps": steps,
        })
        if rank == 0:
            ckpt = _checkpoint(model, optimizer, config, epoch, best, class_names, val)
            _save_atomic(ckpt, out / "last.pt")
            if improved:
                _save_atomic(ckpt, out / "best.pt")
            with open(out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(_json_safe(record)) + "\n")
            shown = " ".join(f"{k}={record[k]:.4g}" for k in
                             ("train_loss", "val_loss", "val_abs_rel", "val_miou") if k in record
                             and record[k] is not None and math.isfinite(record[k]))
            print(f"epoch {epoch}/{config.epochs}: {shown}{' (best)' if improved else ''}",
                  flush=True)
    if distributed:
        dist.barrier()
    return out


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
        ``{abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3, images}`` (depth models) and
        ``{miou, per_class_iou, pixels}`` (segmentation models) at the top level for all
        cameras, the same under ``"noisy"`` and ``"clean"``, plus ``loss``, ``frames``,
        ``checkpoint``, ``data``, ``split``, ``model``, ``task``. NaN (no image in a group, or a
        class absent) is None.

    Raises:
        UsageError: a bad checkpoint, datasets whose class table or camera count differs from
            the model's.
    """
    ckpt = load_checkpoint(checkpoint)
    config: TrainConfig = ckpt["config"]
    specs = open_datasets([str(d) for d in data])
    if tuple(specs[0].class_names) != tuple(ckpt["class_names"]):
        raise UsageError(f"{specs[0].directory} has class table {list(specs[0].class_names)}, "
                         f"the model was trained on {ckpt['class_names']}")
    if specs[0].num_cameras != config.num_cameras:
        raise UsageError(f"{specs[0].directory} has {specs[0].num_cameras} cameras, the model "
                         f"was trained with {config.num_cameras}")
    dev = resolve_device(device)
    dataset = FrameDataset(specs, split, config.val_fraction, config.test_fraction,
                           size=config.image_size, comm_range=config.comm_range)
    if len(dataset) == 0:
        raise UsageError(f"--split {split}: no frames of {', '.join(map(str, data))} fall in it "
                         "(too few shards); use --split all")
    model = build_model(config.replace(encoder_weights=None))
    _load_weights(model, ckpt["model"], checkpoint)
    model.to(dev)
    loader = _loader(dataset, batch_size or config.batch_size, workers, dev)
    acc = run_evaluation(model, loader, config.tasks, config.num_classes,
                         config.smooth_weight, dev, progress=progress,
                         depth_unit=config.depth_scale)
    result: dict[str, Any] = acc.result("all", ckpt["class_names"])
    for g in ("noisy", "clean"):
        result[g] = acc.result(g, ckpt["class_names"])
    result.update({
        "loss": acc.loss_sum / max(acc.frames, 1), "frames": acc.frames,
        "checkpoint": str(checkpoint), "data": [str(d) for d in data], "split": split,
        "model": config.model, "task": config.task, "epoch": ckpt["epoch"],
    })
    return _json_safe(result)

