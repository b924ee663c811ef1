"""3D Common Corruptions' 2-D sensor corruptions: ``low_light``, ``iso_noise``,
``color_quant`` (Kar et al., CVPR 2022; parameters ours, named by what they model).

Noise is counted in photo-electrons: a pixel whose linear value is ``x`` (1 = full scale)
collects ``x * photons`` electrons, a Poisson draw, plus Gaussian read noise; the result is
divided back by ``photons``. Fewer photons per full scale is a higher ISO gain (or a shorter
exposure): the same brightness, more noise.
"""

from __future__ import annotations

import numpy as np

from simgen.corrupt.light import to_linear, to_srgb

#: low_light: exposure relative to the clean image (the scene gets 2..20 times darker) ...
LOW_LIGHT_EXPOSURE = (1 / 2, 1 / 4, 1 / 7, 1 / 12, 1 / 20)
#: ... with the electrons a full-scale pixel collects at normal exposure (a small sensor)
#: and the read noise, electrons: at 1/20 exposure white collects 50 electrons (SNR ~7).
LOW_LIGHT_FULL_WELL = 1000.0
LOW_LIGHT_READ_NOISE = 3.0
#: iso_noise: electrons per full scale (gain up = fewer electrons per grey level) and the
#: read noise in full-scale units, independent per colour channel (chroma noise).
ISO_PHOTONS = (400.0, 200.0, 100.0, 50.0, 25.0)
ISO_READ_NOISE = (0.004, 0.006, 0.009, 0.013, 0.02)
#: color_quant: bits kept per channel.
QUANT_BITS = (5, 4, 3, 2, 1)


def _photon_noise(linear: np.ndarray, photons: float, read_noise_electrons: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Poisson shot noise of ``linear * photons`` electrons plus Gaussian read noise, in
    full-scale units ((H, W, 3) float, linear light)."""
    electrons = rng.poisson(np.clip(linear, 0.0, None) * photons).astype(np.float32)
    electrons += rng.normal(0.0, read_noise_electrons, size=linear.shape).astype(np.float32)
    return electrons / photons


def low_light(image: np.ndarray, severity: int, rng: np.random.Generator) -> np.ndarray:
    """The scene at a fraction of the light: darker, with photon and read noise.

    Args:
        image: (H, W, 3) uint8 RGB.
        severity: 1..5 (:data:`LOW_LIGHT_EXPOSURE`).
        rng: the noise draws.

    Returns:
        (H, W, 3) uint8.
    """
    exposure = LOW_LIGHT_EXPOSURE[severity - 1]
    linear = to_linear(image) * exposure  # the light that reaches the sensor
    return to_srgb(_photon_noise(linear, LOW_LIGHT_FULL_WELL, LOW_LIGHT_READ_NOISE, rng))


def iso_noise(image: np.ndarray, severity: int, rng: np.random.Generator) -> np.ndarray:
    """High-ISO sensor noise at the same brightness: shot noise and per-channel read noise.

    Args:
        image: (H, W, 3) uint8 RGB.
        severity: 1..5 (:data:`ISO_PHOTONS`, :data:`ISO_READ_NOISE`).
        rng: the noise draws.

    Returns:
        (H, W, 3) uint8.
    """
    photons = ISO_PHOTONS[severity - 1]
    read = ISO_READ_NOISE[severity - 1] * photons  # electrons
    return to_srgb(_photon_noise(to_linear(image), photons, read, rng))


def color_quant(image: np.ndarray, severity: int) -> np.ndarray:
    """Each channel quantised to ``2**bits`` levels, each level's centre (no dithering).

    Args:
        image: (H, W, 3) uint8 RGB.
        severity: 1..5 (:data:`QUANT_BITS`: 5..1 bits).

    Returns:
        (H, W, 3) uint8; draws nothing.
    """
    step = 1 << (8 - QUANT_BITS[severity - 1])  # grey levels per quantisation bin
    x = np.asarray(image, dtype=np.uint16)
    return ((x // step) * step + step // 2).astype(np.uint8)
