"""imagecorruptions 1.1.2 on today's numpy, scikit-image and setuptools, seeded explicitly.

imagecorruptions 1.1.2 (2020, the last release) is the reference implementation of the
Hendrycks & Dietterich corruptions. On a current stack it breaks in four places; this module
makes it run unchanged, with every fix scoped to the library's own module namespace
(``imagecorruptions.corruptions``): nothing in numpy, scikit-image or ``sys.modules`` is patched.

=====================================  ==========================================================
what 1.1.2 does                        what this layer gives it
=====================================  ==========================================================
``from pkg_resources import            a stand-in ``pkg_resources`` module with only
resource_filename`` (setuptools >= 82  ``resource_filename``, present in ``sys.modules`` during
removed ``pkg_resources``)             the import only (frost reads its six frost images by it)
``from scipy.ndimage.interpolation     the real module while SciPy still has it (its deprecation
import map_coordinates``               warning silenced for the import), a stand-in after 2.0
``gaussian(..., multichannel=True)``   a ``gaussian`` that passes ``channel_axis=-1``: the same
(removed in scikit-image 0.20;         filter, sigma 0 along the colour axis (dropping the
glass_blur, gaussian_blur)             argument would blur across channels)
``np.float_`` (removed in numpy 2;     a numpy view in the library's namespace where ``float_``
fog's plasma fractal)                  is ``float64``, what it always was
``np.random.*`` (global state)         the same view's ``random`` is the RandomState of the
                                       current :func:`corrupt` call
``sk.util.random_noise(mode='s&p')``   scikit-image >= 0.19 ignores numpy's random state here;
(impulse_noise)                        it gets the draws of scikit-image <= 0.18 (two
                                       ``random.choice`` masks) from the call's RandomState
=====================================  ==========================================================

So for a ``numpy.random.RandomState`` seeded like the global state was (``np.random.seed(s)``
on the original stack), :func:`corrupt` gives what ``imagecorruptions.corrupt`` gave on its
original stack, up to the numerics of OpenCV, Pillow and SciPy themselves; the global random
state is never read or changed.

:func:`glass_blur` is a vectorised replacement for 1.1.2's per-pixel Python loop (seconds per
image): the same random draws in the same order, the same result array (tests compare them).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import importlib
import importlib.util
import inspect
import sys
import types
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

LIBRARY = "imagecorruptions"
LIBRARY_VERSION = "1.1.2"
INSTALL_HINT = f"pip install --no-deps {LIBRARY}=={LIBRARY_VERSION}"

#: The RandomState the library's ``np.random`` resolves to, set by :func:`corrupt` per call.
_STATE: contextvars.ContextVar[np.random.RandomState | None] = contextvars.ContextVar(
    "imagecorruptions_random_state", default=None
)


#: The corruptions of 1.1.2 that draw no random numbers: their output depends on the image and
#: the severity only, so a call needs no seeded state (tests run each with
#: :data:`NO_RANDOMNESS` and every other corruption fails with it).
DRAWS_NOTHING: frozenset[str] = frozenset({
    "defocus_blur", "zoom_blur", "gaussian_blur", "brightness", "contrast", "saturate",
    "pixelate", "jpeg_compression",
})


class _NoRandomness:
    """The random state of a :data:`DRAWS_NOTHING` call: any draw from it is an error, so a
    corruption that does draw can never take an unseeded, history-dependent stream."""

    def __getattr__(self, name: str) -> Any:
        raise RuntimeError(f"imagecorruptions drew np.random.{name} in a corruption that simgen "
                           "lists as drawing nothing (DRAWS_NOTHING)")


NO_RANDOMNESS: Any = _NoRandomness()


class LibraryMissingError(ImportError):
    """imagecorruptions is not installed (the message says how to install it)."""


# ---------------------------------------------------------------------------------------------
# Stand-ins present only while the library is imported


def _resource_filename(package_or_requirement: str, resource_name: str) -> str:
    """``pkg_resources.resource_filename`` for a module of an installed, unzipped package.

    Like the original, a module name resolves relative to the module's directory.
    """
    module = importlib.import_module(package_or_requirement)
    return str(Path(module.__file__).parent / resource_name)


def _stand_in(name: str, **attrs: Any) -> types.ModuleType:
    module = types.ModuleType(name, f"simgen stand-in for {name}, used while importing {LIBRARY}")
    module.__dict__.update(attrs)
    return module


@contextlib.contextmanager
def _import_shims() -> Iterator[None]:
    """Provide what the library imports and this stack lacks, for the import only.

    A stand-in is added to ``sys.modules`` only where the real module is absent, and removed
    again afterwards (unless something replaced it meanwhile).
    """
    added: dict[str, types.ModuleType] = {}
    if "pkg_resources" not in sys.modules:
        # Even where setuptools still ships it, the real pkg_resources takes a second to import
        # and warns; the library uses nothing of it but resource_filename.
        added["pkg_resources"] = _stand_in("pkg_resources", resource_filename=_resource_filename)
    try:
        has_interpolation = importlib.util.find_spec("scipy.ndimage.interpolation") is not None
    except ModuleNotFoundError:
        has_interpolation = False
    if not has_interpolation:  # SciPy >= 2.0
        from scipy.ndimage import map_coordinates

        added["scipy.ndimage.interpolation"] = _stand_in(
            "scipy.ndimage.interpolation", map_coordinates=map_coordinates
        )
    sys.modules.update(added)
    try:
        with warnings.catch_warnings():
            # "Please import map_coordinates from the scipy.ndimage namespace": the library's,
            # not ours to fix.
            warnings.simplefilter("ignore", DeprecationWarning)
            yield
    finally:
        for name, module in added.items():
            if sys.modules.get(name) is module:
                del sys.modules[name]


# ---------------------------------------------------------------------------------------------
# What the library's namespace sees instead of numpy, skimage and skimage.filters.gaussian


def _library_random() -> Any:
    """What the library's ``np.random`` is now: the call's RandomState, else numpy.random."""
    state = _STATE.get()
    return np.random if state is None else state


class _NumpyForLibrary(types.ModuleType):
    """numpy as imagecorruptions expects it: ``float_`` and a per-call ``random``.

    Every other attribute is numpy's own; numpy itself is untouched.
    """

    def __init__(self) -> None:
        super().__init__("numpy", "numpy seen from imagecorruptions (simgen compatibility layer)")

    def __getattr__(self, name: str) -> Any:
        if name == "random":
            return _library_random()
        if name == "float_":  # removed in numpy 2.0; it was always an alias of float64
            return getattr(np, "float_", np.float64)
        return getattr(np, name)


def _random_noise_legacy(
    image: np.ndarray, mode: str = "gaussian", seed: int | None = None, clip: bool = True,
    **kwargs: Any,
) -> np.ndarray:
    """``skimage.util.random_noise(mode='s&p')`` as scikit-image <= 0.18 drew it.

    Up to 0.18 the salt-and-pepper masks came from numpy's global random state, which is what
    imagecorruptions seeds; from 0.19 on, scikit-image draws from its own unseeded Generator.
    Here the two masks are drawn, in 0.18's order and manner, from the library's current
    random state (the RandomState of the :func:`corrupt` call).

    Args:
        image: float image in [0, 1] (or [-1, 1]), any shape.
        mode: only ``'s&p'``, the one mode imagecorruptions uses.
        seed: must be None (imagecorruptions never passes it).
        clip: clip the result to the input's range.
        **kwargs: ``amount`` (default 0.05) and ``salt_vs_pepper`` (default 0.5).

    Returns:
        Float array of the image's shape.
    """
    if mode != "s&p" or seed is not None or set(kwargs) - {"amount", "salt_vs_pepper"}:
        raise NotImplementedError(
            f"simgen's stand-in for random_noise does only what {LIBRARY} calls "
            f"(mode='s&p', amount=...), not mode={mode!r}, seed={seed!r}, {sorted(kwargs)}"
        )
    import skimage

    random = _library_random()
    low_clip = -1.0 if image.min() < 0 else 0.0
    image = skimage.img_as_float(image)
    amount = kwargs.get("amount", 0.05)
    salt_vs_pepper = kwargs.get("salt_vs_pepper", 0.5)
    out = image.copy()
    flipped = random.choice([True, False], size=image.shape, p=[amount, 1 - amount])
    salted = random.choice([True, False], size=image.shape, p=[salt_vs_pepper, 1 - salt_vs_pepper])
    peppered = ~salted
    out[flipped & salted] = 1
    out[flipped & peppered] = low_clip
    if clip:
        out = np.clip(out, low_clip, 1.0)
    return out


class _ModuleView(types.ModuleType):
    """A module with some attributes replaced; the rest are the real module's."""

    def __init__(self, real: types.ModuleType, **overrides: Any) -> None:
        super().__init__(real.__name__, f"{real.__name__} seen from {LIBRARY} (simgen)")
        self._real = real
        self.__dict__.update(overrides)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


def _gaussian_accepting_multichannel(gaussian: Callable[..., np.ndarray]) -> Callable[..., Any]:
    """Wrap scikit-image's ``gaussian`` so that ``multichannel=`` (removed in 0.20) works.

    ``multichannel=True`` meant: the last axis holds channels, sigma 0 along it; that is
    ``channel_axis=-1``. ``multichannel=False`` is ``channel_axis=None``.
    """
    if "multichannel" in inspect.signature(gaussian).parameters:  # scikit-image < 0.20
        return gaussian

    @functools.wraps(gaussian)
    def translated(image: np.ndarray, *args: Any, multichannel: bool | None = None,
                   **kwargs: Any) -> np.ndarray:
        if multichannel is not None:
            kwargs["channel_axis"] = -1 if multichannel else None
        return gaussian(image, *args, **kwargs)

    return translated


# ---------------------------------------------------------------------------------------------
# Loading


def check_installed() -> None:
    """Raise :class:`LibraryMissingError` (saying how to install it) if the package is absent;
    imports nothing."""
    if importlib.util.find_spec(LIBRARY) is None:
        raise LibraryMissingError(f"{LIBRARY} is not installed; install it with: {INSTALL_HINT}")


@functools.cache
def load() -> types.ModuleType:
    """Import imagecorruptions with its imports provided and its calls translated.

    Returns:
        The ``imagecorruptions`` package (its ``corruptions`` module adapted in place).

    Raises:
        LibraryMissingError: if the package is not installed.
    """
    check_installed()
    with _import_shims():
        package = importlib.import_module(LIBRARY)
    lib = package.corruptions
    # Rebind names in the library's module namespace only; numpy and skimage stay as they are.
    import skimage
    import skimage.util

    lib.np = _NumpyForLibrary()
    lib.gaussian = _gaussian_accepting_multichannel(lib.gaussian)
    lib.sk = _ModuleView(
        skimage, util=_ModuleView(skimage.util, random_noise=_random_noise_legacy)
    )
    return package


def corruption_names() -> list[str]:
    """The 19 corruption names of imagecorruptions, in its order."""
    return list(load().get_corruption_names("all"))


def corrupt(
    image: np.ndarray, name: str, severity: int, random_state: np.random.RandomState
) -> np.ndarray:
    """``imagecorruptions.corrupt`` drawing from ``random_state`` instead of the global state.

    Args:
        image: (H, W, 3) uint8 RGB, H and W >= 32.
        name: one of :func:`corruption_names`.
        severity: 1..5.
        random_state: the random state the library draws from (``np.random.RandomState(s)``
            reproduces ``np.random.seed(s)`` on the original stack); :data:`NO_RANDOMNESS`
            for a corruption in :data:`DRAWS_NOTHING`.

    Returns:
        (H, W, 3) uint8, the corrupted image.
    """
    package = load()
    token = _STATE.set(random_state)
    try:
        return package.corrupt(image, severity=severity, corruption_name=name)
    finally:
        _STATE.reset(token)


# ---------------------------------------------------------------------------------------------
# glass_blur without the per-pixel Python loop

#: glass_blur's (sigma, max_delta, iterations) per severity, as in imagecorruptions 1.1.2.
GLASS_BLUR_PARAMS = ((0.7, 1, 2), (0.9, 2, 1), (1, 2, 3), (1.1, 3, 2), (1.5, 4, 2))


def _shuffle_pass(x: np.ndarray, delta: int, random_state: np.random.RandomState) -> None:
    """One pass of glass_blur's local pixel shuffle, in place, vectorised.

    1.1.2 visits pixels (h, w) for h = H-d .. d+1 and, inside, w = W-d .. d+1 (d = max_delta),
    draws ``(dx, dy) = randint(-d, d, size=2)`` and runs
    ``x[h, w], x[h', w'] = x[h', w'], x[h, w]``. On an (H, W, 3) array both right-hand items
    are views, so that line copies pixel (h', w') = (h + dy, w + dx) into (h, w) and then
    writes it back onto itself: each visited pixel takes the value its source holds at that
    moment. A source visited earlier in the pass holds what it took itself, so a pixel's value
    is found by following sources back to one not yet visited, whose value is the pass's
    input. This does exactly that, with the same draws (one ``randint`` call of n x 2 gives
    the stream of n calls of 2) and pointer jumping instead of the loop.

    Args:
        x: (H, W, C) image, modified in place.
        delta: max_delta d.
        random_state: drawn from as the loop would.
    """
    height, width = x.shape[:2]
    rows = np.arange(height - delta, delta, -1)
    cols = np.arange(width - delta, delta, -1)
    n = rows.size * cols.size
    if n == 0:
        return
    draws = random_state.randint(-delta, delta, size=(n, 2))  # (n, 2): dx, dy in visiting order
    h = np.repeat(rows, cols.size)
    w = np.tile(cols, rows.size)
    target = h * width + w  # (n,) flat pixel written at step t
    source = (h + draws[:, 1]) * width + (w + draws[:, 0])  # (n,) flat pixel read at step t
    step_of = np.full(height * width, n, dtype=np.int64)  # step that writes each pixel; n: none
    step_of[target] = np.arange(n)
    steps = np.arange(n)
    # link[t]: the earlier step whose value step t reads, or t itself if it reads the input.
    link = np.where(step_of[source] < steps, step_of[source], steps)
    while True:
        jumped = link[link]
        if np.array_equal(jumped, link):
            break
        link = jumped
    flat = x.reshape(height * width, *x.shape[2:])
    flat[target] = flat[source[link]]


def glass_blur(image: np.ndarray, severity: int, random_state: np.random.RandomState) -> np.ndarray:
    """imagecorruptions' glass_blur, vectorised; the same output for the same random state.

    Gaussian blur, ``iterations`` passes of local pixel shuffling (:func:`_shuffle_pass`),
    Gaussian blur again, as 1.1.2 does; only the shuffle's Python loop is replaced.

    Args:
        image: (H, W, 3) uint8 RGB.
        severity: 1..5.
        random_state: the random state the shuffle draws from.

    Returns:
        (H, W, 3) uint8.
    """
    from skimage.filters import gaussian

    sigma, delta, iterations = GLASS_BLUR_PARAMS[severity - 1]
    x = np.uint8(gaussian(np.asarray(image) / 255.0, sigma=sigma, channel_axis=-1) * 255)
    for _ in range(iterations):
        _shuffle_pass(x, delta, random_state)
    out = np.clip(gaussian(x / 255.0, sigma=sigma, channel_axis=-1), 0, 1) * 255
    return np.uint8(out)
