"""Offscreen rendering of every drone camera into HDF5 shards (``simgen render``).

One concept a module:

- :mod:`~simgen.render.backend`: the graphics backend, chosen once before MuJoCo is imported;
- :mod:`~simgen.render.classic`: :class:`MultiCameraRenderer`, MuJoCo's classic OpenGL
  renderer: a lit RGB pass, then a flat segmentation pass whose depth buffer gives z-depth;
- :mod:`~simgen.render.shard`: :class:`RenderPlan`, the compiled model and trajectory
  (:class:`FrameSource`) and :func:`render_shard`, deterministic in the seed and shard index;
- :mod:`~simgen.render.dataset`: :func:`render_dataset`: worker processes and slices for
  batch schedulers; the output folder (checks, lock, ``--resume``/``--force``, clean-up,
  ``dataset.json`` last) is :class:`simgen.core.job.DatasetJob`'s, as for ``corrupt``;
- :mod:`~simgen.render.cli`: the ``simgen render`` command.

Nothing here imports MuJoCo at import time, so the backend can still be chosen.
"""

from simgen.core.limits import MAX_IMAGE_SIDE
from simgen.render.backend import RenderError, select_gl_backend
from simgen.render.classic import MultiCameraRenderer
from simgen.render.dataset import render_dataset
from simgen.render.shard import FrameSource, RenderPlan, build_model, render_shard

__all__ = [
    "MAX_IMAGE_SIDE",
    "FrameSource",
    "MultiCameraRenderer",
    "RenderError",
    "RenderPlan",
    "build_model",
    "render_dataset",
    "render_shard",
    "select_gl_backend",
]
