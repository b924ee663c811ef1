"""The GNN trainer of simgen: baseline, baseline-mp, mp, mp-pose and mp-att (Zhou et al., RA-L
2022) for collaborative depth estimation and semantic segmentation on simgen shards.

Modules: :mod:`train.config` (the settings), :mod:`train.data` (shards -> samples),
:mod:`train.models` (encoder, message passing, decoder), :mod:`train.losses`,
:mod:`train.metrics`, :mod:`train.schedule` (learning rate), :mod:`train.device` (device,
precision, DDP), :mod:`train.checkpoint` (run folders, checkpoints), :mod:`train.loop`
(training and evaluation loops), :mod:`train.predict` (one frame), :mod:`train.api` (what
Python callers import), :mod:`train.cli`. Importing this package does not import torch.
"""
