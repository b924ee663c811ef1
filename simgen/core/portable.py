"""Transcendental functions whose float64 results are the same bits on every x86-64 host.

numpy dispatches some float64 ufuncs by CPU: on a host with AVX-512 (numpy's ``X86_V4``
group) ``np.arctan2``, ``np.arctan``, ``np.tan``, ``np.exp``, ``np.log``, ``np.power``,
``np.arcsin`` and ``np.arccos`` take Intel SVML's code, on other hosts the C library's, and
the two differ in the last bit in 0.05-9 % of the values (``np.sin``, ``np.cos`` and
``np.sqrt`` are numpy's own everywhere). Geometry and labels go through these functions (the
cameras' headings, the field of view, a fisheye's map), so simgen computes them with the C
library's functions (:mod:`math`): the same bits on every host with FMA (every x86-64 CPU
since 2013; docs/determinism.md), and the bits numpy gives on an AVX2 host.

Where numpy itself computes them with the C library (a process whose dispatch has no AVX-512
target, as the ``simgen`` command pins it: :mod:`simgen.core.dispatch`), numpy's loop is used,
about 6 times faster than calling :mod:`math` value by value; elsewhere the values go through
:mod:`math` one by one. numpy is trusted only after it gave the C library's bits on a probe of
each function (:func:`numpy_is_c_library`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from simgen.core.dispatch import numpy_dispatch

#: numpy's dispatch targets under which its float64 arctan2, arctan and tan are Intel SVML's.
SVML_TARGETS = frozenset({"X86_V4", "AVX512_SKX", "AVX512F", "AVX512_ICL", "AVX512_SPR"})
#: Values of the probe (SVML's arctan, the closest of the three to the C library's, differs
#: in 0.16 % of such values: a probe this size misses that with probability 0.2 %).
PROBE_SIZE = 4096


@functools.cache
def numpy_is_c_library() -> bool:
    """Whether this process's ``np.arctan2``, ``np.arctan`` and ``np.tan`` are the C
    library's: no SVML target in numpy's dispatch, and the same bits as :mod:`math` on a
    probe of :data:`PROBE_SIZE` values of each."""
    dispatch = set(numpy_dispatch())
    if "unknown" in dispatch or dispatch & SVML_TARGETS:
        return False
    y, x = np.random.default_rng(0).uniform(-4.0, 4.0, (2, PROBE_SIZE))
    return (np.array_equal(np.arctan2(y, x), _elementwise(math.atan2, y, x))
            and np.array_equal(np.arctan(x), _elementwise(math.atan, x))
            and np.array_equal(np.tan(x), _elementwise(_tan, x)))


def _elementwise(fn, *args) -> np.ndarray:
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
    shape = arrays[0].shape
    flat = [a.ravel() for a in arrays]
    return np.fromiter(map(fn, *flat), dtype=np.float64, count=flat[0].size).reshape(shape)


def _apply(fn, ufunc, *args) -> np.ndarray:
    if numpy_is_c_library():
        return np.asarray(ufunc(*(np.asarray(a, dtype=np.float64) for a in args)))
    return _elementwise(fn, *args)


def arctan2(y, x) -> np.ndarray:
    """``np.arctan2(y, x)`` with the C library's ``atan2``: float64, broadcast."""
    return _apply(math.atan2, np.arctan2, y, x)


def arctan(x) -> np.ndarray:
    """``np.arctan(x)`` with the C library's ``atan``."""
    return _apply(math.atan, np.arctan, x)


def _tan(v: float) -> float:
    return math.tan(v) if math.isfinite(v) else math.nan  # math.tan(inf) raises; numpy: NaN


def tan(x) -> np.ndarray:
    """``np.tan(x)`` with the C library's ``tan`` (NaN at infinity, as numpy)."""
    return _apply(_tan, np.tan, x)


__all__ = ["arctan", "arctan2", "tan"]
