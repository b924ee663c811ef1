"""numpy's CPU dispatch, pinned where simgen starts a process (docs/determinism.md).

numpy picks the SIMD code of some float64 ufuncs by CPU when it is imported: on a host with
AVX-512 (numpy 2.4's dispatch targets ``X86_V4``, ``AVX512_ICL``, ``AVX512_SPR``) ``np.exp``,
``np.log``, ``np.power``, ``np.arctan2`` and others take Intel SVML's code, on an AVX2 host the
C library's, and the two differ in the last bit of a few values. Through the harbour's
procedural textures and the corruptions that moves a few RGB values by one level from host to
host. Disabling those targets (``NPY_DISABLE_CPU_FEATURES``) makes an AVX-512 host compute as
an AVX2 host does, at no measurable cost to a render, a corruption or a training step
(``bench/dispatch.py``).

numpy reads the variable once, when it is imported, so it can only be set by whatever starts
the process before numpy is imported: the ``simgen`` command and ``python -m train`` do
(:func:`pin_numpy_dispatch`), and every worker they spawn inherits it. A program that imports
numpy before it calls simgen's library keeps its own dispatch; the data it renders are then
those of its host (the same on AVX2 hosts, a few RGB values off on AVX-512 hosts).

This module imports nothing heavy: it runs before numpy is imported.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import MutableMapping

#: numpy's environment variable of CPU features to leave out of its dispatch.
DISPATCH_ENV = "NPY_DISABLE_CPU_FEATURES"
#: numpy's dispatch targets above an AVX2 host's (numpy 2.4's names; ``X86_V3`` is AVX2 and
#: FMA): with them disabled an AVX-512 host takes an AVX2 host's code.
AVX512_TARGETS = "X86_V4 AVX512_ICL AVX512_SPR"
#: The numpy releases whose dispatch targets have the names of :data:`AVX512_TARGETS`.
FIRST_NUMPY = (2, 4)


def _numpy_version() -> tuple[int, int] | None:
    """numpy's (major, minor) from its installed metadata (numpy itself is not imported)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = version("numpy").split(".")[:2]
        return int(major), int(minor)
    except (PackageNotFoundError, ValueError):
        return None


def pin_numpy_dispatch(environ: MutableMapping[str, str] | None = None,
                       machine: str | None = None,
                       numpy_version: tuple[int, int] | None = None) -> bool:
    """Set ``NPY_DISABLE_CPU_FEATURES`` to :data:`AVX512_TARGETS` for this process and the
    processes it starts, so numpy computes as on an AVX2 host.

    Nothing is set where numpy is already imported (the process's dispatch is fixed; setting
    the variable then would give its workers another one than itself), where the variable is
    set already (the user's choice; an empty value keeps every target), off x86-64, or for a
    numpy whose targets have other names.

    Args:
        environ: the environment to set (default ``os.environ``).
        machine: the CPU architecture (default ``platform.machine()``).
        numpy_version: numpy's (major, minor) (default: the installed one's).

    Returns:
        whether the variable was set now.
    """
    environ = os.environ if environ is None else environ
    if DISPATCH_ENV in environ or (environ is os.environ and "numpy" in sys.modules):
        return False
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return False
    numpy_version = numpy_version or _numpy_version()
    if numpy_version is None or numpy_version < FIRST_NUMPY:
        return False
    environ[DISPATCH_ENV] = AVX512_TARGETS
    return True


def numpy_dispatch() -> list[str]:
    """The dispatch targets numpy uses in this process (imports numpy), e.g. ``["X86_V3"]``
    on an AVX2 host or a pinned AVX-512 host; ``["unknown"]`` where numpy does not say."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return ["unknown"]
    return [target for target in __cpu_dispatch__ if __cpu_features__.get(target)]
