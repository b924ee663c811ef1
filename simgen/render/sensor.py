"""The camera's sensor stage: lens blur, photon and read noise, optional JPEG, on every RGB
image a render writes (depth, segmentation and the labels never see it).

The rendered sRGB image is taken as the exposed picture (white = a full photosite at base
ISO) and turned into what a survey drone's 1-inch camera records:

1. sRGB -> linear light (IEC 61966-2-1, :func:`simgen.corrupt.light.to_linear`);
2. lens MTF: a Gaussian point-spread function of ``sensor_blur`` pixels, sampled at pixel
   centres (MTF50 = 0.1874 / sigma cycles per pixel; the optics blur the light before it
   is counted);
3. photo-electrons: ``e = x * FULL_WELL_ELECTRONS / gain`` (gain = ``sensor_noise``, over
   base ISO); shot noise ``Poisson(e)`` plus Gaussian read noise of READ_NOISE_ELECTRONS,
   back to full-scale units: Foi et al.'s (2008) Poisson-Gaussian model,
   ``var(x) = a x + b`` with ``a = gain / FULL_WELL_ELECTRONS`` and
   ``b = (gain * READ_NOISE_ELECTRONS / FULL_WELL_ELECTRONS)^2``;
4. linear -> sRGB, rounded to 8 bits;
5. optionally a JPEG round trip at ``jpeg_quality`` (Pillow, 4:2:0 chroma, as a camera's).

Every draw comes from a ``numpy.random.Generator`` of (seed, frame, camera,
:data:`SENSOR_STREAM`): a frame's bytes are the same for any ``--workers`` and slice.
"""

from __future__ import annotations

import dataclasses
import io
import math
from dataclasses import dataclass

import numpy as np

from simgen.core.errors import UsageError
from simgen.core.flags import check_bounds, setting
from simgen.corrupt.light import to_linear, to_srgb

#: The help group of the sensor's flags.
SENSOR_GROUP = "camera sensor"
SWITCHES: tuple[str, ...] = ("on", "off")
#: Random stream of the sensor noise, apart from every other use of the seed.
SENSOR_STREAM = 0x5E45
#: Electrons of a full photosite: a 1-inch 20 MP sensor's 2.4 um pixel (Sony IMX183 class,
#: ~15 ke-). At base ISO, mid-grey (sRGB 118) then carries 1.1 levels of 8-bit noise and
#: sRGB 30 1.4 levels (:func:`noise_sigma_levels`, rounding included): the 0.5-1.5 levels in
#: mid-tones, more in shadows, that a survey drone's JPEG shows.
FULL_WELL_ELECTRONS = 15000.0
#: Read noise, electrons rms (such sensors at base gain: 2-3.5 e-): 0.45 levels in black.
READ_NOISE_ELECTRONS = 3.0
#: Below this many electrons shot noise is drawn from the Poisson law itself; above, from its
#: normal approximation (mean = variance = e, skewness 1 / sqrt(e) <= 0.125), which costs a
#: tenth of numpy's Poisson sampler (16 ms a 240 x 320 image) and differs from it by less
#: than the 8-bit rounding.
POISSON_EXACT_BELOW = 64.0
#: The blur kernel reaches this many sigmas each way.
KERNEL_SIGMAS = 3.0
#: What a shard records of the model besides its settings.
MODEL = {"full_well_electrons": FULL_WELL_ELECTRONS,
         "read_noise_electrons": READ_NOISE_ELECTRONS, "psf": "gaussian",
         "noise": "poisson-gaussian", "jpeg": "pillow 4:2:0"}


@dataclass(frozen=True)
class SensorConfig:
    """The camera's sensor stage (:func:`sensor_image`).

    Attributes:
        sensor: ``on`` or ``off``; None: the renderer's default (on for Filament, off for
            the classic renderer).
        sensor_noise: gain over base ISO (ISO 800 on an ISO 100 sensor: 8): fewer electrons
            per grey level, so more noise; 0: none.
        sensor_blur: sigma of the lens's Gaussian PSF, pixels; 0: none.
        jpeg_quality: Pillow JPEG quality 1..100 of a round trip; None: no JPEG.
    """

    sensor: str | None = setting(None, "on: lens blur, photon and read noise (and "
                                 "--jpeg-quality) on every RGB image; off: the renderer's "
                                 "pixels (default: on for filament, off for classic)",
                                 group=SENSOR_GROUP, choices=SWITCHES)
    sensor_noise: float = setting(1.0, "sensor gain over base ISO: 1 is a 1-inch sensor at ISO "
                                  "100 (1.1 levels of noise at mid-grey), 8 at ISO 800; 0: no "
                                  "noise", group=SENSOR_GROUP, metavar="GAIN", low=0.0,
                                  high=64.0)
    sensor_blur: float = setting(0.6, "sigma of the lens's Gaussian blur, pixels (0.6: MTF50 "
                                 "0.31 cycles/pixel); 0: none", group=SENSOR_GROUP,
                                 metavar="PX", low=0.0, high=5.0)
    jpeg_quality: int | None = setting(None, "save each image through JPEG at this quality "
                                       "(1..100; survey drones use 90-95; default: no JPEG)",
                                       group=SENSOR_GROUP, metavar="Q", low=1, high=100,
                                       type=int)

    def __post_init__(self) -> None:
        if self.sensor is not None and self.sensor not in SWITCHES:
            raise UsageError(f"--sensor {self.sensor!r} is not one of: {', '.join(SWITCHES)}")
        check_bounds(self)

    def enabled(self, renderer: str) -> bool:
        """Whether the stage runs on ``renderer``'s images."""
        return self.sensor == "on" or (self.sensor is None and renderer == "filament")

    def to_json(self) -> dict:
        """The settings (``sensor`` resolved to ``on``) and the model's constants, as a
        shard records them."""
        return {**dataclasses.asdict(self), "sensor": "on", "model": dict(MODEL)}


def sensor_flags(recorded: dict | None, renderer: str) -> list[str]:
    """The flags that remake a stage a shard recorded (its ``render``'s ``sensor``; None: the
    stage was off) for ``renderer``."""
    from simgen.core.flags import command_flags

    if recorded is None:
        return ["--sensor off"] if renderer == "filament" else []
    flags = [] if renderer == "filament" else ["--sensor on"]
    return flags + command_flags(SensorConfig, recorded, skip=("sensor",), changed_only=True)


def psf_kernel(sigma: float) -> np.ndarray:
    """(2r + 1,) float32 Gaussian of ``sigma`` pixels sampled at pixel centres, r =
    ceil(KERNEL_SIGMAS sigma), normalised to 1; ``[1]`` for sigma 0."""
    if sigma <= 0.0:
        return np.ones(1, np.float32)
    r = max(1, math.ceil(KERNEL_SIGMAS * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return (k / k.sum()).astype(np.float32)


def blur(linear: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 linear light convolved with the separable ``kernel`` along both
    axes (edges mirrored, OpenCV's BORDER_REFLECT_101)."""
    if kernel.size == 1:
        return linear
    import cv2

    return cv2.sepFilter2D(linear, -1, kernel, kernel, borderType=cv2.BORDER_REFLECT_101)


def add_noise(linear: np.ndarray, gain: float, rng: np.random.Generator) -> np.ndarray:
    """Photon and read noise on (H, W, 3) float32 linear light in [0, 1] at ``gain`` over
    base ISO (0: returned as it is): ``(Poisson(e) + N(0, r^2)) / E`` with ``e = x E`` and
    ``E = FULL_WELL_ELECTRONS / gain`` (see :data:`POISSON_EXACT_BELOW`). Draws one normal
    per value, then a Poisson per value under the threshold."""
    if gain <= 0.0:
        return linear
    full = np.float32(FULL_WELL_ELECTRONS / gain)           # electrons at full scale
    e = np.maximum(linear, 0.0, dtype=np.float32) * full    # (H, W, 3) expected electrons
    z = rng.standard_normal(e.shape, dtype=np.float32)      # one draw per value
    out = e + np.float32(READ_NOISE_ELECTRONS ** 2)         # variance: e + r^2 ...
    np.sqrt(out, out=out)
    out *= z                                                # ... its normal draw
    out += e
    low = np.flatnonzero(e < POISSON_EXACT_BELOW)
    if low.size:                                            # the dark values: exact Poisson
        flat, e_low = out.reshape(-1), e.reshape(-1)[low]
        flat[low] = rng.poisson(e_low).astype(np.float32) \
            + np.float32(READ_NOISE_ELECTRONS) * z.reshape(-1)[low]
    out /= full
    return out


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB through a JPEG at Pillow ``quality`` and back."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="JPEG", quality=int(quality))
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB"))


def sensor_image(image: np.ndarray, config: SensorConfig, rng: np.random.Generator,
                 kernel: np.ndarray | None = None) -> np.ndarray:
    """One camera image through the stage (module docstring: blur, noise, sRGB, JPEG).

    Args:
        image: (H, W, 3) uint8 sRGB.
        config: the stage's settings.
        rng: the noise draws (one camera of one frame).
        kernel: :func:`psf_kernel` of ``config.sensor_blur``, if made already.

    Returns:
        (H, W, 3) uint8 sRGB.
    """
    kernel = psf_kernel(config.sensor_blur) if kernel is None else kernel
    if kernel.size == 1 and config.sensor_noise <= 0.0:
        out = np.asarray(image, np.uint8)
    else:
        linear = blur(to_linear(image), kernel)
        out = to_srgb(add_noise(linear, config.sensor_noise, rng))
    return out if config.jpeg_quality is None else jpeg(out, config.jpeg_quality)


def camera_rng(seed: int, frame: int, camera: int) -> np.random.Generator:
    """The noise draws of camera ``camera`` at global frame ``frame`` of a run of ``seed``."""
    return np.random.default_rng([seed, frame, camera, SENSOR_STREAM])


class SensorStage:
    """The stage of a run: ``stage(rgb, frame)`` applies it to every camera of a frame.

    Args:
        config: the settings.
        seed: the run's seed (the noise depends on it, the frame and the camera only).
    """

    def __init__(self, config: SensorConfig, seed: int) -> None:
        self.config, self.seed = config, seed
        self.kernel = psf_kernel(config.sensor_blur)

    def __call__(self, rgb: np.ndarray, frame: int) -> np.ndarray:
        """(N, H, W, 3) uint8 of global frame ``frame`` -> the same shape, through the stage."""
        return np.stack([sensor_image(image, self.config, camera_rng(self.seed, frame, i),
                                      self.kernel) for i, image in enumerate(rgb)])


def flat_output_stats(level: int, gain: float = 1.0) -> tuple[float, float]:
    """(Mean, standard deviation), in 8-bit levels, of the stage's output for a flat sRGB
    ``level`` (0..255; blur leaves a flat image as it is) at ``gain``, 8-bit rounding
    included: the normal law of the model (mean x, variance ``a x + b``) integrated over each
    output level's bin of linear light. The mean lies a little below ``level`` (the sRGB
    curve is concave); the tests compare a flat patch's residual with both."""
    from scipy.stats import norm

    x = float(to_linear(np.array([[[int(round(level))] * 3]], np.uint8))[0, 0, 0])
    full = FULL_WELL_ELECTRONS / gain
    sd = math.sqrt(x * full + READ_NOISE_ELECTRONS ** 2) / full
    c = (np.arange(255) + 0.5) / 255.0                      # sRGB half-levels -> linear
    edges = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    cdf = norm.cdf((np.concatenate([[-np.inf], edges, [np.inf]]) - x) / sd)
    p = np.diff(cdf)                                         # (256,) P(output level = k)
    k = np.arange(256)
    mean = float(p @ k)
    return mean, math.sqrt(float(p @ (k - mean) ** 2))


def noise_sigma_levels(level: int, gain: float = 1.0) -> float:
    """The noise sigma, in 8-bit levels, of a flat sRGB ``level`` at ``gain``
    (:func:`flat_output_stats`)."""
    return flat_output_stats(level, gain)[1]
