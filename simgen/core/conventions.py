"""Conventions shared by every part of simgen (docs/schema.md, "Conventions").

- World frame: z up, metres; the quay/yard surface is the plane z = 0.
- Camera frame: OpenCV axes (x right, y down, z forward).
- ``pose``: 4x4 camera-to-world transform, float64.
- ``K``: 3x3 pinhole intrinsics; pixel (u = column, v = row) has its centre on ``K^-1 [u, v, 1]``.
- ``depth``: z-depth along the optical axis in metres, float32, 0 = invalid (sky, beyond far).
- ``seg``: uint8 class index into :data:`CLASS_NAMES`.
"""

from __future__ import annotations

import math

import numpy as np

#: Semantic classes, index -> name. Stored in every shard; add classes only at the end.
CLASS_NAMES: tuple[str, ...] = (
    "sky",
    "water",
    "ground",
    "road",
    "container",
    "building",
    "crane",
    "ship",
    "vehicle",
    "drone",
    "clutter",
)
CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}
SKY = CLASS_INDEX["sky"]

#: MuJoCo cameras look along -z with y up; OpenCV cameras look along +z with y down.
#: ``R_cv = R_mujoco @ MUJOCO_TO_CV``.
MUJOCO_TO_CV = np.diag([1.0, -1.0, -1.0])


#: Camera models of ``simgen render --camera``: ``paper`` keeps the formation's vertical field
#: of view (90 deg in the paper); ``drone`` is a mapping drone's camera, about 84 deg across
#: the image diagonal (a 24 mm-equivalent lens, as on DJI Mavic/Phantom-class drones).
CAMERAS: tuple[str, ...] = ("paper", "drone")
DRONE_DIAGONAL_FOV_DEG = 84.0


def camera_fovy(camera: str, height: int, width: int, fovy_deg: float = 90.0) -> float:
    """Vertical field of view, degrees, of camera model ``camera`` at ``height`` x ``width``.

    ``paper`` returns ``fovy_deg``; ``drone`` spreads DRONE_DIAGONAL_FOV_DEG over the image
    diagonal: ``tan(fovy / 2) = tan(dfov / 2) H / sqrt(H^2 + W^2)`` (56.7 deg at 4:3).

    Raises:
        ValueError: an unknown camera; the message names the valid ones.
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera {camera!r} is not one of: {', '.join(CAMERAS)}")
    if camera == "paper":
        return float(fovy_deg)
    # math, not numpy: the same bits on every host (simgen.core.portable)
    t = math.tan(math.radians(DRONE_DIAGONAL_FOV_DEG) / 2.0) * height / math.hypot(height, width)
    return math.degrees(2.0 * math.atan(t))


def intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """Pinhole intrinsics of a MuJoCo camera with vertical field of view ``fovy_deg``.

    MuJoCo spreads ``fovy`` over the full image height H, so ``fy = H / (2 tan(fovy / 2))``;
    pixels are square (``fx = fy``) and the principal point is the image centre in the
    OpenCV pixel-centre convention, ``((W - 1) / 2, (H - 1) / 2)``.

    Returns:
        (3, 3) float64.
    """
    f = height / (2.0 * math.tan(math.radians(fovy_deg) / 2.0))
    return np.array(
        [[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]],
        dtype=np.float64,
    )


def pose_from_mujoco(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Camera-to-world 4x4 (OpenCV axes) from MuJoCo's camera position and 3x3 frame."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(xmat, dtype=np.float64).reshape(3, 3) @ MUJOCO_TO_CV
    pose[:3, 3] = xpos
    return pose


def backproject(depth: np.ndarray, K: np.ndarray, pose: np.ndarray,
                rays: np.ndarray | None = None) -> np.ndarray:
    """World points of every pixel from z-depth.

    Args:
        depth: (H, W) z-depth in metres (0 = invalid; those rows come back as NaN).
        K: (3, 3) intrinsics.
        pose: (4, 4) camera-to-world.
        rays: (H, W, 2) each pixel's undistorted ray ``(x, y)`` (z = 1) under a lens
            (:meth:`simgen.core.lens.Lens.rays`); None: the pinhole's, from ``K``.

    Returns:
        (H, W, 3) float64 world coordinates, NaN where depth is 0.
    """
    h, w = depth.shape
    if rays is None:
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T  # z = 1
    else:
        rays = np.concatenate([rays, np.ones((h, w, 1))], axis=-1)
    cam = rays * depth[..., None].astype(np.float64)  # (H, W, 3) camera frame
    world = cam @ pose[:3, :3].T + pose[:3, 3]
    world[depth <= 0] = np.nan
    return world
