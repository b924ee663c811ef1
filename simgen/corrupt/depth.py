r"""Depth-aware corruptions: ``fog_3d``, ``near_focus``, ``far_focus``, ``motion_blur_3d``.

After 3D Common Corruptions (Kar et al., CVPR 2022), with the geometry the shards hold exactly:
z-depth in metres (0 = sky, taken as infinitely far), the intrinsics K and the camera poses.
Everything mixes radiance, so it happens in linear light (:mod:`simgen.corrupt.light`).

- **fog_3d** (Koschmieder's law): :math:`I = I_0\,t + A\,(1 - t)`, :math:`t = e^{-\beta r}`
  with ``r`` the distance along the ray (z-depth times the ray's length per unit z) and the
  airlight ``A``; :math:`\beta = \ln 50 / V` for a meteorological visibility ``V`` (where
  contrast falls to 2 %), chosen for our depths (median 40-52 m, 95th percentile 160-220 m):
  V = 1000, 500, 300, 180, 100 m, so the median pixel keeps 84 % .. 17 % of its contrast.
  Sky is infinitely far: pure airlight.
- **near_focus / far_focus** (thin lens): a point at depth ``d`` seen by a lens of aperture
  diameter ``D`` focused at ``d_f`` blurs to a circle of confusion of diameter
  :math:`c = f\,D\,|1/d - 1/d_f|` pixels (``f`` in pixels, ``f << d_f``); the blur radius
  ``c / 2`` grows with the distance from the focal plane on either side. The focal plane is a
  depth percentile drawn per image (near: 5-20th, far: 80-95th); ``D`` = 0.4 .. 3.2 m by
  severity, a synthetic aperture: a real drone camera at these distances is all in focus.
  Applied as a gather of disk blurs (the image blurred with each of a ladder of radii, each
  pixel interpolated between the two radii around its own), without layered occlusion.
- **motion_blur_3d**: the blur of the camera's real motion during the exposure. Every pixel
  is back-projected with its depth (sky as a direction), moved along the path from this
  frame's pose back towards the previous frame's (rotation by a fraction of the relative
  rotation's angle, translation by the same fraction: a screw-free straight path) and
  reprojected; the exposure averages the image sampled along the path. Severity scales the
  path: the exposure spans 0.5, 1, 2, 3, 4 times the motion between consecutive frames
  (beyond 1: as if the drone flew that much faster); at 240 x 320 one frame's motion moves
  the median pixel about 2 px (rotation of the ring and 0.6 m of flight). Zero motion gives
  the image unchanged.

Under a lens (a shard's attr ``lens``, :mod:`simgen.core.lens`) a pixel's ray is its
undistorted one (:meth:`~simgen.core.lens.Lens.rays`), not ``K^-1 [u, v, 1]``: fog's distance
along it, and motion's back-projection and reprojection (:meth:`~simgen.core.lens.Lens.project`),
follow the lens; a pinhole's are ``K``'s, to the bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from simgen.core.lens import Lens
from simgen.corrupt.light import to_linear, to_srgb

#: fog_3d: meteorological visibility per severity, metres (contrast 2 % at V).
FOG_VISIBILITY_M = (1000.0, 500.0, 300.0, 180.0, 100.0)
#: Koschmieder: contrast threshold 2 % -> beta = ln(50) / V.
KOSCHMIEDER = math.log(50.0)
#: fog_3d: airlight, linear full-scale units, drawn per image (bright grey haze).
FOG_AIRLIGHT = (0.55, 0.75)

#: near/far focus: thin-lens aperture diameter per severity, metres (synthetic: see above).
FOCUS_APERTURE_M = (0.4, 0.8, 1.4, 2.2, 3.2)
#: Depth percentiles the focal plane is drawn between (near_focus, far_focus).
NEAR_FOCUS_PERCENTILES = (5.0, 20.0)
FAR_FOCUS_PERCENTILES = (80.0, 95.0)
#: Blur radii are capped at this share of the image height (10 px at 240 rows).
MAX_BLUR_FRACTION = 1 / 24
#: Radii of the gather's ladder, pixels: half-pixel steps where a step is visible, coarser
#: above (relative steps of about 30 %); radii beyond the last are taken as the last.
RADIUS_LADDER = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 13.0, 16.0)

#: motion_blur_3d: the exposure spans this many inter-frame motions, per severity.
MOTION_SCALE = (0.5, 1.0, 2.0, 3.0, 4.0)
#: Samples along the path: about this many per pixel of the longest displacement ...
SAMPLES_PER_PIXEL = 1.5
#: ... between these bounds.
MIN_SAMPLES, MAX_SAMPLES = 2, 32


class CameraContext(NamedTuple):
    """What a depth-aware corruption knows of one (frame, camera) besides its image.

    Attributes:
        depth: (H, W) float32, metres, z-depth, 0 = invalid (sky: infinitely far).
        K: (3, 3) float64 intrinsics.
        motion: (4, 4) float64, this frame's camera frame -> the previous frame's camera frame
            (``inv(pose[f - 1]) @ pose[f]``; see :mod:`simgen.corrupt.dataset` for frame 0).
        past: (H, W, 3) uint8, the clean image ``frozen`` repeats, or None.
        lens: the shard's lens (:func:`simgen.core.lens.read_lens`); None: the pinhole.
    """

    depth: np.ndarray
    K: np.ndarray
    motion: np.ndarray
    past: np.ndarray | None = None
    lens: Lens | None = None


def _distorted(lens: Lens | None) -> bool:
    return lens is not None and not lens.is_pinhole


def _rays(K: np.ndarray, height: int, width: int, lens: Lens | None = None) -> np.ndarray:
    """(H, W, 3) float64: the ray of each pixel centre per unit z-depth, ``K^-1 [u, v, 1]``
    (through ``lens``, its undistorted ray ``(x, y, 1)``)."""
    if _distorted(lens):
        return np.concatenate([lens.rays(K, height, width), np.ones((height, width, 1))],
                              axis=-1)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T


# ---------------------------------------------------------------------------------------------
# fog


def fog_transmission(depth: np.ndarray, K: np.ndarray, severity: int,
                     lens: Lens | None = None) -> np.ndarray:
    """``t = exp(-beta r)`` per pixel, r the ray distance in metres (along the ray through
    ``lens``, None: the pinhole); 0 where depth is 0 (sky).

    Shapes:
        depth (H, W) metres, K (3, 3) -> (H, W) float32 in [0, 1].
    """
    beta = KOSCHMIEDER / FOG_VISIBILITY_M[severity - 1]  # 1/m
    rays = _rays(K, *depth.shape, lens)
    distance = depth * np.linalg.norm(rays, axis=-1)  # (H, W) metres along the ray
    t = np.exp(-beta * distance)
    return np.where(depth > 0, t, 0.0).astype(np.float32)


def fog_3d(image: np.ndarray, severity: int, rng: np.random.Generator,
           context: CameraContext) -> np.ndarray:
    """Koschmieder fog: ``I = I0 t + A (1 - t)`` in linear light ((H, W, 3) uint8 both)."""
    t = fog_transmission(context.depth, context.K, severity, context.lens)[..., None]  # (H, W, 1)
    airlight = rng.uniform(*FOG_AIRLIGHT)
    return to_srgb(to_linear(image) * t + airlight * (1.0 - t))


# ---------------------------------------------------------------------------------------------
# focus


def focus_radius(depth: np.ndarray, focus_m: float, aperture_m: float,
                 focal_px: float) -> np.ndarray:
    """Thin-lens blur radius ``f D |1/d - 1/d_f| / 2`` in pixels (sky: ``1/d = 0``).

    Shapes:
        depth (H, W) metres -> (H, W) float32 pixels.
    """
    inverse = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)  # 1/m
    return (0.5 * focal_px * aperture_m * np.abs(inverse - 1.0 / focus_m)).astype(np.float32)


def disk_kernel(radius: float) -> np.ndarray:
    """A normalised disk of ``radius`` pixels, antialiased at its edge; radius 0 = identity.

    Returns:
        (2k + 1, 2k + 1) float32, k = ceil(radius).
    """
    k = math.ceil(radius)
    y, x = np.mgrid[-k:k + 1, -k:k + 1]
    weight = np.clip(radius + 0.5 - np.hypot(x, y), 0.0, 1.0).astype(np.float32)
    return weight / weight.sum()


def variable_blur(linear: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Disk blur whose radius varies per pixel: each pixel interpolates linearly between the
    image blurred with the two :data:`RADIUS_LADDER` radii around its own.

    Shapes:
        linear (H, W, 3) float32, radius (H, W) pixels -> (H, W, 3) float32.
    """
    import cv2

    ladder = np.asarray(RADIUS_LADDER)
    r = np.clip(radius, 0.0, ladder[-1])
    upper = np.clip(np.searchsorted(ladder, r, side="right"), 1, len(ladder) - 1)  # (H, W)
    lower = upper - 1
    frac = ((r - ladder[lower]) / (ladder[upper] - ladder[lower])).astype(np.float32)
    out = np.zeros_like(linear)
    for k in range(int(upper.max()) + 1):
        as_lower, as_upper = lower == k, (upper == k) & (frac > 0)
        if not (as_lower.any() or as_upper.any()):
            continue
        blurred = cv2.filter2D(linear, -1, disk_kernel(ladder[k]),
                               borderType=cv2.BORDER_REFLECT) if k else linear
        for mask, weight in ((as_lower, 1.0 - frac), (as_upper, frac)):
            if mask.any():
                out[mask] += weight[mask][:, None] * blurred[mask]
    return out


def defocus(image: np.ndarray, severity: int, rng: np.random.Generator,
            context: CameraContext, near: bool) -> np.ndarray:
    """``near_focus`` (``near=True``) or ``far_focus``: thin-lens defocus from depth.

    The focal plane is the depth percentile drawn uniformly from
    :data:`NEAR_FOCUS_PERCENTILES` or :data:`FAR_FOCUS_PERCENTILES` of the valid pixels
    (an image without valid depth is focused at infinity).
    """
    depth = context.depth
    valid = depth[depth > 0]
    q = rng.uniform(*(NEAR_FOCUS_PERCENTILES if near else FAR_FOCUS_PERCENTILES))
    focus = float(np.percentile(valid, q)) if valid.size else math.inf
    radius = focus_radius(depth, focus, FOCUS_APERTURE_M[severity - 1], float(context.K[1, 1]))
    radius = np.minimum(radius, MAX_BLUR_FRACTION * depth.shape[0])
    return to_srgb(variable_blur(to_linear(image), radius))


def near_focus(image: np.ndarray, severity: int, rng: np.random.Generator,
               context: CameraContext) -> np.ndarray:
    """Focused near (5-20th depth percentile): the far field blurs (:func:`defocus`)."""
    return defocus(image, severity, rng, context, near=True)


def far_focus(image: np.ndarray, severity: int, rng: np.random.Generator,
              context: CameraContext) -> np.ndarray:
    """Focused far (80-95th depth percentile): the near field blurs (:func:`defocus`)."""
    return defocus(image, severity, rng, context, near=False)


# ---------------------------------------------------------------------------------------------
# camera motion


def _rotation_power(R: np.ndarray, alpha: float) -> np.ndarray:
    """``R**alpha``: the rotation about R's axis by alpha times its angle (Rodrigues)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(alpha * Rotation.from_matrix(R).as_rotvec()).as_matrix()


def _points(depth: np.ndarray, K: np.ndarray, lens: Lens | None = None) -> np.ndarray:
    """Homogeneous camera-frame points (H, W, 4): ``[z K^-1 uv1, 1]`` (``[z ray, 1]`` through
    ``lens``); sky as ``[ray, 0]``."""
    rays = _rays(K, *depth.shape, lens)  # (H, W, 3)
    valid = (depth > 0)[..., None]
    xyz = np.where(valid, rays * depth[..., None], rays)
    return np.concatenate([xyz, valid.astype(np.float64)], axis=-1)


def _displacement(points: np.ndarray, here: np.ndarray, K: np.ndarray, motion: np.ndarray,
                  alpha: float, lens: Lens | None = None) -> np.ndarray:
    """(H, W, 2) float32 pixel displacement of ``points`` (H, W, 4) after ``alpha`` of
    ``motion`` (reprojected through ``lens``); 0 for points that would pass behind the
    camera."""
    R = _rotation_power(motion[:3, :3], alpha)
    t = alpha * motion[:3, 3]
    moved = points[..., :3] @ R.T + points[..., 3:] * t  # (H, W, 3); directions ignore t
    z = moved[..., 2]
    front = z > 1e-6
    if _distorted(lens):
        uv = lens.project(np.where(front[..., None], moved, [0.0, 0.0, 1.0]), K)  # (H, W, 2)
    else:
        uvw = moved @ K.T  # (H, W, 3)
        uv = uvw[..., :2] / np.where(front, z, 1.0)[..., None]
    return np.where(front[..., None], uv - here, 0.0).astype(np.float32)


def _pixel_grid(height: int, width: int) -> np.ndarray:
    """(H, W, 2) float64 pixel centres ``(u, v)``."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.stack([u, v], axis=-1)


def motion_displacement(depth: np.ndarray, K: np.ndarray, motion: np.ndarray,
                        alpha: float, lens: Lens | None = None) -> np.ndarray:
    """Where each pixel's scene point appears after ``alpha`` of ``motion``, minus where it is
    (both through ``lens``; None: the pinhole).

    Shapes:
        depth (H, W) metres, K (3, 3), motion (4, 4) -> (H, W, 2) float32 pixels (u, v); 0
        for points that would pass behind the camera.
    """
    K = np.asarray(K, dtype=np.float64)
    return _displacement(_points(depth, K, lens), _pixel_grid(*depth.shape), K,
                         np.asarray(motion, dtype=np.float64), alpha, lens)


def motion_blur_3d(image: np.ndarray, severity: int, rng: np.random.Generator,
                   context: CameraContext) -> np.ndarray:
    """The exposure's average along the camera's own path (draws nothing from ``rng``).

    At path fraction ``a`` a scene point at pixel ``p`` appears at ``p + d_a(p)``, so the
    pixel ``p`` sees what the clean image shows at about ``p - d_a(p)``; the result is the
    mean over ``a`` in ``[0, scale]`` of the image sampled there, in linear light.
    """
    import cv2

    scale = MOTION_SCALE[severity - 1]
    depth = context.depth
    K = np.asarray(context.K, dtype=np.float64)
    motion = np.asarray(context.motion, dtype=np.float64)
    lens = context.lens
    points, here = _points(depth, K, lens), _pixel_grid(*depth.shape)  # computed once
    longest = float(np.abs(_displacement(points, here, K, motion, scale, lens)).max())
    n = int(np.clip(math.ceil(SAMPLES_PER_PIXEL * longest) + 1, MIN_SAMPLES, MAX_SAMPLES))
    u, v = here[..., 0].astype(np.float32), here[..., 1].astype(np.float32)
    linear = to_linear(image)
    total = np.zeros_like(linear)
    for alpha in np.linspace(0.0, scale, n):
        d = _displacement(points, here, K, motion, float(alpha), lens)
        total += cv2.remap(linear, u - d[..., 0], v - d[..., 1], cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
    return to_srgb(total / n)
