"""``simgen corrupt``: perturb cameras of a dataset into a new dataset (labels untouched).

The paper's Industrial datasets degrade the first N (0..2) of five cameras with corruptions of
Hendrycks & Dietterich (ICLR 2019) through the ``imagecorruptions`` package; its Airsim-MAP
dataset (from When2com) blurs and adds noise to random cameras. Both are here:

- ``first-n`` (default): cameras 0..N-1 perturbed in every frame; each (frame, camera) draws one
  corruption from ``corruptions`` and a severity (uniform 1..5 unless fixed).
- ``airsim-map``: each camera perturbed with probability ``p`` (at least one per frame) by a
  Gaussian blur with a random odd kernel of 1..99 pixels plus Gaussian noise (OpenCV).

Beyond the library's 2-D noise (``--list`` shows each family): depth-aware corruptions after
3D Common Corruptions (:mod:`simgen.corrupt.depth`: fog_3d, near/far_focus, motion_blur_3d,
which read the clean shard's depth, K and poses), 3DCC's sensor noise
(:mod:`simgen.corrupt.sensor`) and camera failures (:mod:`simgen.corrupt.failures`: blackout,
frozen, occlusion, dropout).

Output (docs/schema.md): a new dataset whose shards are the clean shards with ``rgb``
replaced, ``noisy``/``corruption``/``severity``/``available`` (F, N) added, the attrs
``corruption_names``, ``noisy_cameras``, ``corruption_mode``, ``source`` and
``corruption_settings`` added, and ``rgb_clean`` with ``keep_clean``. Every other dataset and
attr is copied unchanged (HDF5 object copy: the same compressed bytes). The input is only
ever opened read-only.

Seeding: the corruption of (frame, camera) draws only from
``SeedSequence([seed, shard_index, frame, camera])``, so the output is the same for any number
of workers. imagecorruptions draws from numpy's global random state; the compatibility layer
(:mod:`simgen._imagecorruptions_compat`) gives it the call's own RandomState instead.
"""

from simgen.corrupt.dataset import corrupt_dataset, default_output
from simgen.corrupt.depth import CameraContext
from simgen.corrupt.image import (
    CameraPlan,
    airsim_map_corruption,
    airsim_severity,
    apply_plan,
    corrupt_image,
    plan_frame,
)
from simgen.corrupt.settings import (
    AIRSIM_CORRUPTION,
    ALL_CORRUPTIONS,
    CORRUPTION_CODE,
    CORRUPTION_NAMES,
    DEPTH_CORRUPTIONS,
    FAILURES,
    LIBRARY_CORRUPTIONS,
    OWN_CORRUPTIONS,
    PAPER_CORRUPTIONS,
    SENSOR_CORRUPTIONS,
    CorruptSettings,
)

__all__ = [
    "AIRSIM_CORRUPTION",
    "ALL_CORRUPTIONS",
    "CORRUPTION_CODE",
    "CORRUPTION_NAMES",
    "DEPTH_CORRUPTIONS",
    "FAILURES",
    "LIBRARY_CORRUPTIONS",
    "OWN_CORRUPTIONS",
    "PAPER_CORRUPTIONS",
    "SENSOR_CORRUPTIONS",
    "CameraContext",
    "CameraPlan",
    "CorruptSettings",
    "airsim_map_corruption",
    "airsim_severity",
    "apply_plan",
    "corrupt_dataset",
    "corrupt_image",
    "default_output",
    "plan_frame",
]
