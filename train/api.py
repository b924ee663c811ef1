"""Python API of the trainer (the CLI is a thin layer on it).

::

    from train.api import TrainConfig, train, evaluate
    run = train(TrainConfig(data=("data/circle", "data/circle-noisy2"), model="mp-pose"))
    metrics = evaluate(run / "best.pt", ["data/circle-noisy2"], split="test")

:func:`train` and :func:`evaluate` live in :mod:`train.loop`, checkpoints and run folders in
:mod:`train.checkpoint`, devices in :mod:`train.device`, single-frame inference in
:mod:`train.predict`; this module gathers what callers need.
"""

from __future__ import annotations

from train.checkpoint import load_checkpoint
from train.config import ConfigError, TrainConfig
from train.device import resolve_device
from train.loop import TrainingError, evaluate, train

__all__ = ["ConfigError", "TrainConfig", "TrainingError", "evaluate", "load_checkpoint",
           "resolve_device", "train"]
