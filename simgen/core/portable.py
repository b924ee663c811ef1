"""Transcendental functions whose float64 results are the same bits on every x86-64 host.

numpy dispatches some float64 ufuncs by CPU: on a host with AVX-512 (numpy's ``X86_V4``
group) ``np.arctan2``, ``np.arctan``, ``np.tan``, ``np.exp``, ``np.log``, ``np.power``,
``np.arcsin`` and ``np.arccos`` take Intel SVML's code, on other hosts the C library's, and
the two differ in the last bit in 0.05-9 % of the values (``np.sin``, ``np.cos`` and
``np.sqrt`` are numpy's own everywhere). Geometry and labels go through these functions (the
cameras' headings, the field of view, a fisheye's map), so simgen computes them with the C
library's functions (:mod:`math`), value by value: the same bits on every host with FMA (every
x86-64 CPU since 2013; docs/determinism.md), and the bits numpy gives on an AVX2 host.
"""

from __future__ import annotations

import math

import numpy as np


def _elementwise(fn, *args) -> np.ndarray:
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
    shape = arrays[0].shape
    flat = [a.ravel() for a in arrays]
    return np.fromiter(map(fn, *flat), dtype=np.float64, count=flat[0].size).reshape(shape)


def arctan2(y, x) -> np.ndarray:
    """``np.arctan2(y, x)`` with the C library's ``atan2``: float64, broadcast."""
    return _elementwise(math.atan2, y, x)


def arctan(x) -> np.ndarray:
    """``np.arctan(x)`` with the C library's ``atan``."""
    return _elementwise(math.atan, x)


def tan(x) -> np.ndarray:
    """``np.tan(x)`` with the C library's ``tan``."""
    return _elementwise(math.tan, x)


__all__ = ["arctan", "arctan2", "tan"]
