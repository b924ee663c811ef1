"""One image: a corruption with its own seeded random state, and the plan of a frame
(which camera gets which corruption at which severity)."""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np

from simgen import _imagecorruptions_compat as compat
from simgen.corrupt import depth as depth_aware
from simgen.corrupt import failures, sensor
from simgen.corrupt.depth import CameraContext
from simgen.corrupt.settings import (
    AIRSIM_CORRUPTION,
    AIRSIM_KERNEL_SIZES,
    AIRSIM_NOISE_STD,
    ALL_CORRUPTIONS,
    CORRUPTION_CODE,
    CORRUPTION_NAMES,
    DEPTH_CORRUPTIONS,
    MIN_IMAGE_SIDE,
    OWN_CORRUPTIONS,
    SEVERITIES,
    WHOLE_FRAME,
    CorruptSettings,
)

#: simgen's own corruptions that need more than the image (a :class:`CameraContext`).
NEEDS_CONTEXT: frozenset[str] = frozenset((*DEPTH_CORRUPTIONS, "frozen"))
#: Cameras whose robot sends nothing (``available`` False).
UNAVAILABLE: frozenset[str] = frozenset(("dropout",))

# ---------------------------------------------------------------------------------------------
# One image

#: uint32 words that seed an image's noise (MT19937 ``init_by_array``): 128 bits.
NOISE_SEED_WORDS = 4
_SCRATCH = threading.local()


def legacy_state(words: np.ndarray) -> np.random.RandomState:
    """This thread's scratch RandomState, reseeded from ``words``.

    ``RandomState(words)`` would give the same stream but costs about 0.1 ms (it first seeds
    itself from OS entropy), as much as a whole pixelate or JPEG corruption; reseeding an
    existing one costs about 8 us. ``np.random.seed(words)`` gives the same stream.
    """
    state = getattr(_SCRATCH, "state", None)
    if state is None:
        state = _SCRATCH.state = np.random.RandomState(0)
    state.seed(words)
    return state


def corrupt_image(
    image: np.ndarray,
    name: str,
    severity: int,
    rng: np.random.Generator | np.random.RandomState,
    context: CameraContext | None = None,
) -> np.ndarray:
    """Apply one corruption, drawing only from ``rng``.

    Args:
        image: (H, W, 3) uint8 RGB, H and W >= 32.
        name: one of :data:`ALL_CORRUPTIONS` (imagecorruptions' or simgen's own).
        severity: 1..5.
        rng: a Generator (a RandomState is seeded from it), or a RandomState the library draws
            from directly: ``np.random.RandomState(s)`` gives what ``np.random.seed(s)``
            followed by ``imagecorruptions.corrupt`` gave on its original stack. Not used
            (nor drawn from) by the corruptions that draw nothing
            (:data:`~simgen._imagecorruptions_compat.DRAWS_NOTHING`, e.g. pixelate).
            simgen's own corruptions take a Generator.
        context: depth, K, motion and the past image: required by the depth-aware
            corruptions and ``frozen`` (:data:`NEEDS_CONTEXT`), unused by the others.

    Returns:
        (H, W, 3) uint8, the corrupted image. numpy's global random state is not touched.
    """
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {image.dtype} {image.shape}")
    if min(image.shape[:2]) < MIN_IMAGE_SIDE:
        raise ValueError(
            f"image: {image.shape[0]}x{image.shape[1]}; imagecorruptions needs at least "
            f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}"
        )
    if name not in ALL_CORRUPTIONS:
        raise ValueError(f"unknown corruption {name!r}; valid: {', '.join(ALL_CORRUPTIONS)}")
    if severity not in SEVERITIES:
        raise ValueError(f"severity {severity}: must be 1..5")
    if name in OWN_CORRUPTIONS:
        if isinstance(rng, np.random.RandomState):
            raise ValueError(f"{name}: pass a numpy Generator (simgen's own corruptions "
                             "draw from one), not a RandomState")
        return corrupt_own(image, name, severity, rng, context)
    if name in compat.DRAWS_NOTHING:  # nothing to seed (and ``rng`` is not drawn from)
        state = compat.NO_RANDOMNESS
    elif isinstance(rng, np.random.RandomState):
        state = rng
    else:
        state = legacy_state(rng.integers(0, 2**32, size=NOISE_SEED_WORDS, dtype=np.uint32))
    if name == "glass_blur":
        return compat.glass_blur(image, severity, state)
    return compat.corrupt(image, name, severity, state)


def corrupt_own(image: np.ndarray, name: str, severity: int, rng: np.random.Generator,
                context: CameraContext | None = None) -> np.ndarray:
    """One of simgen's own corruptions (:data:`OWN_CORRUPTIONS`), (H, W, 3) uint8 both.

    Raises:
        ValueError: a corruption of :data:`NEEDS_CONTEXT` without ``context`` (or, for
            ``frozen``, without ``context.past``).
    """
    if name in NEEDS_CONTEXT and (context is None or (name == "frozen" and context.past is None)):
        what = "the past image (context.past)" if name == "frozen" else "depth, K and motion"
        raise ValueError(f"{name} needs {what}: pass a CameraContext")
    if name == "fog_3d":
        return depth_aware.fog_3d(image, severity, rng, context)
    if name == "near_focus":
        return depth_aware.near_focus(image, severity, rng, context)
    if name == "far_focus":
        return depth_aware.far_focus(image, severity, rng, context)
    if name == "motion_blur_3d":
        return depth_aware.motion_blur_3d(image, severity, rng, context)
    if name == "low_light":
        return sensor.low_light(image, severity, rng)
    if name == "iso_noise":
        return sensor.iso_noise(image, severity, rng)
    if name == "color_quant":
        return sensor.color_quant(image, severity)
    if name == "occlusion":
        return failures.occlusion(image, severity, rng)
    if name == "frozen":
        return np.array(context.past, dtype=np.uint8, copy=True)
    if name in ("blackout", "dropout"):
        return failures.blackout(image)
    raise ValueError(f"unknown corruption {name!r}; valid: {', '.join(OWN_CORRUPTIONS)}")


def airsim_map_corruption(image: np.ndarray, kernel: int, rng: np.random.Generator) -> np.ndarray:
    """Airsim-MAP's sensor noise: Gaussian blur with a ``kernel``-pixel kernel, Gaussian noise.

    The blur's sigma is OpenCV's for the kernel size (``0.3 * ((k - 1) / 2 - 1) + 0.8``); the
    noise's standard deviation is drawn uniformly from :data:`AIRSIM_NOISE_STD` grey levels.

    Args:
        image: (H, W, 3) uint8 RGB.
        kernel: odd kernel size, 1 = no blur.
        rng: noise draws.

    Returns:
        (H, W, 3) uint8.
    """
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"kernel {kernel}: must be odd and >= 1")
    x = np.asarray(image, dtype=np.float32)  # (H, W, 3), grey levels
    if kernel > 1:
        import cv2

        x = cv2.GaussianBlur(x, (kernel, kernel), 0)
    std = rng.uniform(*AIRSIM_NOISE_STD)
    x = x + rng.normal(0.0, std, size=x.shape)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def airsim_severity(kernel: int) -> int:
    """Severity code 1..5 of an airsim-map image: the quintile of its kernel size 1..99."""
    return 1 + (kernel - 1) // 20


# ---------------------------------------------------------------------------------------------
# What happens to each camera of a frame


class CameraPlan(NamedTuple):
    """The corruption of one (frame, camera).

    Attributes:
        code: index into :data:`CORRUPTION_NAMES`, 0 = untouched.
        severity: 1..5, 0 = untouched.
        kernel: airsim-map blur kernel size (0 otherwise).
        noise: (NOISE_SEED_WORDS,) uint32 seed of the corruption's own random draws.
    """

    code: int
    severity: int
    kernel: int
    noise: np.ndarray | None


_UNTOUCHED = CameraPlan(0, 0, 0, None)


def plan_frame(
    settings: CorruptSettings, shard_index: int, frame: int, num_cameras: int
) -> list[CameraPlan]:
    """Which cameras of a frame are perturbed, how, and with which random draws.

    Depends only on the settings, the shard index, the frame and the camera (each camera's
    draws come from ``SeedSequence([seed, shard_index, frame, camera])``), never on the order
    or process in which frames are handled.

    Args:
        settings: the corruption settings.
        shard_index: the clean shard's ``shard_index`` attr.
        frame: global frame index (the shard's ``frame`` dataset).
        num_cameras: N.

    Returns:
        One :class:`CameraPlan` per camera.
    """
    eligible = settings.noisy_cameras(num_cameras)
    if settings.mode == "first-n":
        perturbed = np.arange(num_cameras) < eligible
    else:
        frame_rng = np.random.default_rng(
            np.random.SeedSequence([settings.seed, shard_index, frame, WHOLE_FRAME])
        )
        perturbed = np.zeros(num_cameras, dtype=bool)
        perturbed[:eligible] = frame_rng.random(eligible) < settings.p
        if not perturbed.any():  # Airsim-MAP: at least one noisy camera per frame
            perturbed[frame_rng.integers(eligible)] = True
    plans = []
    for camera in range(num_cameras):
        if not perturbed[camera]:
            plans.append(_UNTOUCHED)
            continue
        rng = np.random.default_rng([settings.seed, shard_index, frame, camera])
        noise = rng.integers(0, 2**32, size=NOISE_SEED_WORDS, dtype=np.uint32)
        if settings.mode == "first-n":
            name = settings.corruptions[rng.integers(len(settings.corruptions))]
            severity = settings.severity or int(rng.integers(1, 6))
            plans.append(CameraPlan(CORRUPTION_CODE[name], severity, 0, noise))
        else:
            kernel = AIRSIM_KERNEL_SIZES[rng.integers(len(AIRSIM_KERNEL_SIZES))]
            plans.append(CameraPlan(CORRUPTION_CODE[AIRSIM_CORRUPTION], airsim_severity(kernel),
                                    kernel, noise))
    return plans


def apply_plan(image: np.ndarray, plan: CameraPlan,
               context: CameraContext | None = None) -> np.ndarray:
    """The image of one camera after its :class:`CameraPlan` ((H, W, 3) uint8 both).

    ``context`` is needed by the plans of :data:`NEEDS_CONTEXT` corruptions only; simgen's own
    corruptions draw from ``default_rng(plan.noise)``.
    """
    if plan.code == 0:
        return image
    if plan.code == CORRUPTION_CODE[AIRSIM_CORRUPTION]:
        return airsim_map_corruption(image, plan.kernel, np.random.default_rng(plan.noise))
    name = CORRUPTION_NAMES[plan.code]
    if name in OWN_CORRUPTIONS:
        return corrupt_own(image, name, plan.severity, np.random.default_rng(plan.noise),
                           context)
    state = compat.NO_RANDOMNESS if name in compat.DRAWS_NOTHING else legacy_state(plan.noise)
    return corrupt_image(image, name, plan.severity, state)


