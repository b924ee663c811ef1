"""Where and how the network runs: device, DDP environment, precision, memory layout.

Chosen once here and imported by the loop, evaluation and prediction, so every path runs a
model the same way.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import torch

from simgen.core.errors import UsageError
from train.config import ConfigError

_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def dist_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; (0, 1, 0) without it."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0"))


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA when available, else CPU.

    Raises:
        UsageError: an unknown name, or ``cuda`` asked for on a machine without it.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise UsageError("--device cuda: no CUDA device here; use --device cpu or auto")
        return torch.device("cuda", local_rank)
    if name != "cpu":
        raise UsageError(f"device {name!r} is not one of: auto, cpu, cuda")
    return torch.device("cpu")


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX); without either,
    oneDNN emulates it, slower than float32."""
    cpu = torch.cpu
    return any(getattr(cpu, name, lambda: False)() for name in
               ("_is_avx512_bf16_supported", "_is_amx_tile_supported"))


def check_precision(precision: str, device: torch.device) -> None:
    """Refuse a precision the device cannot run well.

    Raises:
        ConfigError: fp16 off CUDA (its GradScaler is for CUDA), bf16 on a device without
            native bfloat16.
    """
    if precision == "fp16" and device.type != "cuda":
        raise ConfigError("precision", precision, "needs CUDA (float16 autocast with a "
                          "GradScaler); on the CPU use bf16 or fp32")
    if precision == "bf16":
        native = (torch.cuda.is_bf16_supported() if device.type == "cuda" else cpu_has_bf16())
        if not native:
            raise ConfigError("precision", precision, f"this {device.type.upper()} has no "
                              "native bfloat16 (it would be emulated, slower than fp32); "
                              "use fp32")


def inference_precision(precision: str, device: torch.device) -> str:
    """The run's precision where ``device`` can run it, else fp32 (a CUDA fp16 run evaluated
    on a CPU)."""
    try:
        check_precision(precision, device)
    except ConfigError:
        return "fp32"
    return precision


@contextlib.contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """Mixed precision for the forward pass (nothing for fp32)."""
    if precision == "fp32":
        yield
        return
    with torch.autocast(device.type, dtype=_DTYPES[precision]):
        yield


def grad_scaler(device: torch.device, precision: str) -> torch.amp.GradScaler:
    """A loss scaler, enabled for fp16 only (bf16 has float32's exponent range)."""
    return torch.amp.GradScaler(device.type, enabled=precision == "fp16")


def memory_format(name: str) -> torch.memory_format:
    """``channels_last`` or ``contiguous`` as a torch memory format."""
    return torch.channels_last if name == "channels_last" else torch.contiguous_format


def check_sync_bn(sync_bn: bool, device: torch.device, distributed: bool) -> None:
    """Raises ConfigError for ``sync_bn`` under DDP off CUDA (SyncBatchNorm has no CPU
    kernels). In one process there is nothing to synchronise and the flag does nothing."""
    if sync_bn and distributed and device.type != "cuda":
        raise ConfigError("sync_bn", sync_bn, "needs CUDA (SyncBatchNorm has no CPU kernels); "
                          "leave it off under gloo")


def convert_sync_bn(model: torch.nn.Module) -> torch.nn.Module:
    """Every BatchNorm of ``model`` as a SyncBatchNorm (same parameters and buffers, so its
    state dict still loads into the plain model)."""
    return torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)


def distribute(model: torch.nn.Module, device: torch.device,
               sync_bn: bool) -> tuple[torch.nn.Module, torch.nn.Module]:
    """Wrap ``model`` in DDP, its BatchNorm layers synchronised when ``sync_bn``.

    Returns:
        (the DDP module to train, the module whose ``state_dict`` is saved).
    """
    if sync_bn:
        model = convert_sync_bn(model)
    net = torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[device.index] if device.type == "cuda" else None)
    return net, model
