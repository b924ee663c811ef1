"""Linear light: the sRGB transfer curve, both ways.

Fog, defocus and motion blur mix radiance, and sensor noise is counted in photons; both happen
before the camera's tone curve, so the depth-aware and sensor corruptions convert the stored
sRGB image to linear light, work there, and convert back (IEC 61966-2-1 curve).
"""

from __future__ import annotations

import numpy as np

#: The sRGB curve: linear below this encoded value (IEC 61966-2-1).
_SRGB_KNEE = 0.04045
_LINEAR_KNEE = 0.0031308


#: Steps of the table :func:`to_srgb` reads: 16 bits of linear light, finer than one sRGB grey
#: level everywhere (the curve's steepest slope, 12.92 * 255 per unit, gives 0.05 per step).
_LUT_STEPS = 65535


def _decode(x: np.ndarray) -> np.ndarray:
    return np.where(x <= _SRGB_KNEE, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _encode(x: np.ndarray) -> np.ndarray:
    return np.where(x <= _LINEAR_KNEE, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


#: uint8 sRGB -> linear (256 entries); 16-bit linear -> uint8 sRGB (65536 entries).
_TO_LINEAR = _decode(np.arange(256) / 255.0).astype(np.float32)
_TO_SRGB = np.clip(np.rint(_encode(np.arange(_LUT_STEPS + 1) / _LUT_STEPS) * 255.0),
                   0, 255).astype(np.uint8)


def to_linear(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 sRGB -> (H, W, 3) float32 linear light in [0, 1] (a table look-up)."""
    return _TO_LINEAR[np.asarray(image, dtype=np.uint8)]


def to_srgb(linear: np.ndarray) -> np.ndarray:
    """(H, W, 3) float linear light -> (H, W, 3) uint8 sRGB (clipped to [0, 1], rounded; a
    look-up in 16-bit steps of linear light). ``to_srgb(to_linear(x)) == x`` exactly."""
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0)
    return _TO_SRGB[np.rint(x * _LUT_STEPS).astype(np.int32)]
