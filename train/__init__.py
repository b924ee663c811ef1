"""The GNN trainer of simgen: baseline, baseline-mp, mp, mp-pose and mp-att (Zhou et al., RA-L
2022) for collaborative depth estimation and semantic segmentation on simgen shards.

Modules: :mod:`train.data` (shards -> samples), :mod:`train.models` (encoder, message passing,
decoder), :mod:`train.losses`, :mod:`train.metrics`, :mod:`train.api` (train / evaluate),
:mod:`train.cli`. Importing this package does not import torch.
"""
