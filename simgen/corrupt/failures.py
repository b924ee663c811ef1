"""Camera failures: ``blackout``, ``frozen``, ``occlusion``, ``dropout``.

The paper motivates collaboration with "sensor noise or failures"; these are the failures:

- **blackout**: a dead sensor, every pixel 0 (the same at every severity).
- **frozen**: a stuck pipeline repeating an old frame: the clean image of the same camera
  :data:`FROZEN_STEPS` = 1, 2, 4, 8, 16 frames earlier (0.2 .. 3.2 s at 5 frames/s), read from
  the same clean shard; frames near a shard's start repeat the shard's first frame (frame 0
  of a shard is therefore its own image).
- **occlusion**: something on or in front of the lens covers about :data:`OCCLUDED_SHARE` =
  5, 10, 20, 30, 45 % of the view; each image draws one of :data:`OCCLUDERS`: ``dirt``
  (opaque brown smudges with soft edges), ``drop`` (water drops: each refracts an inverted,
  blurred patch of the scene behind it, darker at the rim) or ``propeller`` (the drone's own
  spinning blade, a dark translucent disk sector entering from the top edge, streaked).
- **dropout**: the robot sends nothing this frame: the shard's ``available`` flag is False
  and its ``rgb`` is stored black (the same at every severity); the trainer leaves it out.
"""

from __future__ import annotations

import math

import numpy as np

#: frozen: frames back, per severity.
FROZEN_STEPS = (1, 2, 4, 8, 16)
#: occlusion: target share of the image covered, per severity.
OCCLUDED_SHARE = (0.05, 0.10, 0.20, 0.30, 0.45)
OCCLUDERS: tuple[str, ...] = ("dirt", "drop", "propeller")
#: dirt: colour (sRGB) and opacity of the smudges.
DIRT_RGB = (72.0, 60.0, 44.0)
DIRT_OPACITY = 0.92
#: propeller: colour and opacity of the blurred blade disk; blades (streaks per turn).
PROPELLER_RGB = (28.0, 28.0, 30.0)
PROPELLER_OPACITY = 0.8
PROPELLER_BLADES = 2


def blackout(image: np.ndarray) -> np.ndarray:
    """A dead sensor: (H, W, 3) uint8 zeros."""
    return np.zeros_like(image)


def frozen_source(local_frame: int, severity: int) -> int:
    """The shard-local frame whose clean image ``frozen`` repeats (clamped at the shard's 0)."""
    return max(0, local_frame - FROZEN_STEPS[severity - 1])


def _soft_edge(mask: np.ndarray, width_px: float) -> np.ndarray:
    """A hard 0/1 mask with its edge softened by a Gaussian of ``width_px`` ((H, W) float32)."""
    import cv2

    return cv2.GaussianBlur(mask.astype(np.float32), (0, 0), max(width_px, 0.5))


def _dirt(image: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """Smudges: low-frequency noise thresholded at the share's quantile."""
    import cv2

    h, w = image.shape[:2]
    coarse = rng.normal(size=(max(2, h // 24), max(2, w // 24))).astype(np.float32)
    field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    mask = field > np.quantile(field, 1.0 - share)
    alpha = DIRT_OPACITY * _soft_edge(mask, 0.01 * h)[..., None]
    grain = rng.normal(1.0, 0.08, size=(h, w, 1)).astype(np.float32)
    return image * (1.0 - alpha) + alpha * np.asarray(DIRT_RGB, np.float32) * grain


def _drops(image: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """Water drops: discs of total area ``share``; inside, the scene inverted (a ball lens)
    and blurred, a little brighter, darker towards the rim."""
    import cv2

    h, w = image.shape[:2]
    count = int(rng.integers(1, 4))
    radius = math.sqrt(share * h * w / (count * math.pi))
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    map_u, map_v = u.copy(), v.copy()
    inside = np.zeros((h, w), bool)
    rim = np.zeros((h, w), np.float32)
    for _ in range(count):
        cu, cv = rng.uniform(0, w), rng.uniform(0, h)
        r = np.hypot(u - cu, v - cv) / radius  # (H, W) 0 at the centre, 1 at the edge
        disc = r < 1.0
        inside |= disc
        # A ball lens inverts what lies behind it and shrinks it: sample at c - 0.6 (p - c).
        map_u[disc] = (cu - 0.6 * (u - cu))[disc]
        map_v[disc] = (cv - 0.6 * (v - cv))[disc]
        rim = np.maximum(rim, np.where(disc, r, 0.0) ** 4)
    seen = cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    seen = cv2.GaussianBlur(seen, (0, 0), max(1.0, 0.08 * radius))
    drop = seen * (1.08 - 0.55 * rim[..., None])
    alpha = _soft_edge(inside, 0.03 * radius)[..., None]
    return image * (1.0 - alpha) + alpha * drop


def _propeller(image: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """The drone's own blade: a disk centred above the top edge, cut to cover ``share``,
    translucent and streaked by the blades' rotation."""
    h, w = image.shape[:2]
    cu = rng.uniform(0.1 * w, 0.9 * w)
    cv = -rng.uniform(0.1, 0.4) * h  # the hub, above the image
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    dist = np.hypot(u - cu, v - cv)
    radius = float(np.quantile(dist, share))  # the disk that covers the share
    theta = np.arctan2(v - cv, u - cu)
    streak = 0.75 + 0.25 * np.cos(PROPELLER_BLADES * 6 * theta)  # blur streaks of the blades
    alpha = PROPELLER_OPACITY * _soft_edge(dist < radius, 0.015 * h) * streak
    return image * (1.0 - alpha[..., None]) + alpha[..., None] * np.asarray(PROPELLER_RGB,
                                                                            np.float32)


def occlusion(image: np.ndarray, severity: int, rng: np.random.Generator) -> np.ndarray:
    """One occluder of :data:`OCCLUDERS`, drawn from ``rng``, over about
    :data:`OCCLUDED_SHARE` of the view ((H, W, 3) uint8 both)."""
    kind = OCCLUDERS[int(rng.integers(len(OCCLUDERS)))]
    share = OCCLUDED_SHARE[severity - 1]
    x = np.asarray(image, dtype=np.float32)
    out = {"dirt": _dirt, "drop": _drops, "propeller": _propeller}[kind](x, share, rng)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
