"""The graphics backend, chosen once, before MuJoCo is imported.

MuJoCo binds its OpenGL backend (``MUJOCO_GL``) when it is imported, so every command that
renders calls :func:`select_gl_backend` first; the choice goes into the environment, where
worker processes inherit it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import subprocess
import sys

from simgen.core.errors import RenderError, UsageError


def _probe_backend(name: str) -> str | None:
    """None if an offscreen context of ``MUJOCO_GL=name`` can be created, else the error."""
    code = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"
    env = {**os.environ, "MUJOCO_GL": name, "PYOPENGL_PLATFORM": name}
    try:
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                              text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "timed out"
    if proc.returncode == 0:
        return None
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {proc.returncode}"


#: Offscreen backends simgen renders with (``MUJOCO_GL``), the first that works when unset.
OFFSCREEN_BACKENDS = ("egl", "osmesa", "glx", "glfw")
#: Every value MuJoCo accepts for ``MUJOCO_GL`` on Linux (mujoco/rendering/classic/gl_context.py);
#: any other stops its import with a traceback.
USER_BACKENDS = OFFSCREEN_BACKENDS + ("enable", "enabled", "on", "true", "1", "disable",
                                      "disabled", "off", "false", "0")


def select_gl_backend() -> str:
    """Choose MuJoCo's offscreen backend before ``mujoco`` is imported.

    ``MUJOCO_GL`` from the user wins. Otherwise EGL is tried, then OSMesa, each in a short
    subprocess (MuJoCo binds the backend at import, so a failed try cannot be undone in this
    process). The choice goes into the environment, so worker processes inherit it.

    Returns:
        The backend name.

    Raises:
        UsageError: ``MUJOCO_GL`` is set to a value MuJoCo does not know.
        RenderError: naming both backends and their errors when neither works.
    """
    if os.environ.get("MUJOCO_GL"):
        chosen = os.environ["MUJOCO_GL"]
        if chosen.lower().strip() not in USER_BACKENDS:
            raise UsageError(f"MUJOCO_GL={chosen!r} is not an OpenGL backend MuJoCo knows; "
                             f"set it to one of {', '.join(OFFSCREEN_BACKENDS)} (or "
                             f"{', '.join(b for b in USER_BACKENDS if b not in OFFSCREEN_BACKENDS)}"
                             "), or unset it to let simgen choose")
        return chosen
    if "mujoco" in sys.modules:
        # Already imported by the caller: it bound whatever backend its environment named.
        return "default"
    errors = {}
    for name in ("egl", "osmesa"):
        error = _probe_backend(name)
        if error is None:
            os.environ["MUJOCO_GL"] = name
            os.environ["PYOPENGL_PLATFORM"] = name
            return name
        errors[name] = error
    raise RenderError(
        "no offscreen OpenGL backend works: MUJOCO_GL=egl failed ({egl}); MUJOCO_GL=osmesa "
        "failed ({osmesa}). Install EGL (Debian: libegl1) or OSMesa (libosmesa6), or set "
        "MUJOCO_GL yourself.".format(**errors)
    )


def release_freed_memory() -> None:
    """Give the heap memory freed so far back to the system (glibc's ``malloc_trim``).

    glibc keeps freed blocks mapped for reuse. A closed Filament renderer frees a few hundred
    MB of small blocks (lavapipe's copies of the textures, render targets, pipelines); left
    mapped they fragment, and the next shard's renderer maps fresh memory beside them (about
    100 MB a shard in RSS). A no-op where the C library is not glibc.
    """
    trim = _libc("malloc_trim")
    if trim is not None:
        trim(0)


#: glibc's ``mallopt`` parameter for the most heaps (arenas) threads may use (malloc.h).
M_ARENA_MAX = -8


def share_one_heap() -> None:
    """Make every thread of this process allocate from glibc's main heap
    (``mallopt(M_ARENA_MAX, 1)``; arenas made before stay in use). By default glibc gives
    threads heaps (arenas) of their own, and what one heap frees the others cannot reuse: two
    Filament renderers open at once, each with its threads (:class:`simgen.render.FrameSource`
    opening the next shard's ahead), made a process's peak climb about 200 MB over its first
    shards at 240 x 320, against 70 MB on one heap, with no time lost. A no-op where the C
    library is not glibc."""
    mallopt = _libc("mallopt")
    if mallopt is not None:
        mallopt(M_ARENA_MAX, 1)


@functools.cache
def _libc(name: str):
    """The C library's function ``name``, or None (no such function, or no C library)."""
    lib = ctypes.util.find_library("c")
    try:
        return getattr(ctypes.CDLL(lib), name, None) if lib else None
    except OSError:
        return None


# ---------------------------------------------------------------------------------------------
# The renderer: Filament (physically based, Vulkan) or classic (OpenGL)

#: The renderers ``simgen render --renderer`` takes; the first that works is the default.
RENDERERS: tuple[str, ...] = ("filament", "classic")
#: What a Debian or Ubuntu machine needs for Filament without a GPU (Mesa's lavapipe).
VULKAN_PACKAGES = "mesa-vulkan-drivers libvulkan1"
#: Set once Filament was found to start, so worker processes need not probe again.
_FILAMENT_OK_ENV = "SIMGEN_FILAMENT_OK"

#: Set with it: the Vulkan driver Filament draws with (:func:`render_driver`).
_FILAMENT_DRIVER_ENV = "SIMGEN_FILAMENT_DRIVER"
#: Set once asked: the OpenGL renderer and version the classic renderer draws with.
_CLASSIC_DRIVER_ENV = "SIMGEN_CLASSIC_DRIVER"

_FILAMENT_PROBE = (
    "from mujoco import mjrf\n"
    "mjrf.Context(mjrf.ContextConfig(graphics_api=mjrf.GraphicsApi.GRAPHICS_API_VULKAN))\n"
    "print('FILAMENT_OK', flush=True)\n"
    "try:\n"
    "    from simgen.render.vulkan import vulkan_driver\n"
    "    print('DRIVER', vulkan_driver())\n"
    "except Exception:\n"  # the driver's name is a record, not a reason to refuse Filament
    "    pass\n"
)
_VULKAN_PROBE = "from simgen.render.vulkan import vulkan_driver\nprint('DRIVER', vulkan_driver())\n"
#: The OpenGL renderer and version strings of an offscreen MuJoCo context (``MUJOCO_GL``).
_GL_PROBE = (
    "import mujoco\n"
    "ctx = mujoco.GLContext(8, 8)\n"
    "ctx.make_current()\n"
    "from OpenGL import GL\n"
    "print('DRIVER', GL.glGetString(GL.GL_RENDERER).decode() + '; '\n"
    "      + GL.glGetString(GL.GL_VERSION).decode())\n"
    "ctx.free()\n"
)


def _driver_line(stdout: str) -> str | None:
    """What follows the last ``DRIVER`` a probe printed, None if it printed none."""
    lines = [ln[7:].strip() for ln in stdout.splitlines() if ln.startswith("DRIVER ")]
    return lines[-1] if lines else None


def _probe_driver(code: str) -> str | None:
    """The driver a probe prints in a subprocess (:func:`_driver_line`)."""
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return _driver_line(proc.stdout)


def filament_problem() -> str | None:
    """None if a headless Filament (Vulkan) context can be created, else why not, in a line.

    Probed in a subprocess: a missing Vulkan driver makes Filament abort the whole process
    (SIGABRT), which no ``try`` can catch.
    """
    if os.environ.get(_FILAMENT_OK_ENV) == "1":
        return None
    try:
        proc = subprocess.run([sys.executable, "-c", _FILAMENT_PROBE], capture_output=True,
                              text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "starting Filament timed out"
    if proc.returncode == 0 and "FILAMENT_OK" in proc.stdout:
        os.environ[_FILAMENT_OK_ENV] = "1"
        if (driver := _driver_line(proc.stdout)) is not None:
            os.environ[_FILAMENT_DRIVER_ENV] = driver
        return None
    lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
    why = next((ln for ln in lines if ln.startswith("reason:")), None) \
        or next((ln for ln in lines if "Vulkan" in ln), None) \
        or (lines[-1] if lines else f"exit status {proc.returncode}")
    return why[:160]


def render_driver(renderer: str) -> str:
    """The driver that draws a renderer's pixels, for the shards (attribute ``render_driver``)
    and ``results.json``:

    - ``filament``: the Vulkan device and driver, ``llvmpipe (LLVM 15.0.6, 256 bits); Mesa
      25.0.7-2~bpo12+1 (LLVM 15.0.6)`` on lavapipe (:mod:`simgen.render.vulkan`);
    - ``classic``: the OpenGL renderer and version, ``llvmpipe (LLVM 15.0.6, 256 bits); 4.5
      (Compatibility Profile) Mesa 25.0.7-2~bpo12+1``.

    Asked once per process tree, in a subprocess (the answer goes into the environment, where
    workers inherit it); ``unknown`` if the probe printed nothing.
    """
    env = _FILAMENT_DRIVER_ENV if renderer == "filament" else _CLASSIC_DRIVER_ENV
    if not os.environ.get(env):
        found = _probe_driver(_VULKAN_PROBE if renderer == "filament" else _GL_PROBE)
        os.environ[env] = found or "unknown"
    return os.environ[env]


def choose_renderer(requested: str | None) -> tuple[str, str | None]:
    """The renderer to use and a notice for the user (None: nothing to say).

    Args:
        requested: ``"filament"``, ``"classic"`` or None (Filament where it works, else the
            classic renderer, with a notice naming what to install).

    Raises:
        RenderError: ``"filament"`` was asked for and cannot start.
    """
    if requested not in (None, *RENDERERS):
        raise UsageError(f"--renderer {requested!r} is not one of: {', '.join(RENDERERS)}")
    if requested == "classic":
        return "classic", None
    problem = filament_problem()
    if problem is None:
        return "filament", _leaking_driver_notice()
    advice = (f"the Filament renderer cannot start ({problem}); install Vulkan (Debian: "
              f"apt-get install {VULKAN_PACKAGES})")
    if requested == "filament":
        raise RenderError(f"{advice}, or pass --renderer classic")
    return "classic", f"{advice}; rendering with --renderer classic (MuJoCo's OpenGL look)"


def _leaking_driver_notice() -> str | None:
    """A line for a user whose lavapipe keeps memory per frame (before Mesa 25), else None."""
    from simgen.render.vulkan import driver_frames_per_process

    driver = render_driver("filament")
    if "llvmpipe" not in driver or (frames := driver_frames_per_process(driver)) is None:
        return None
    return (f"Filament draws with {driver}, which keeps ~7.5 MB a frame until its process "
            f"exits, so a fresh process takes over every {frames} frames (slower); lavapipe of "
            "Mesa 25 keeps nothing and is the look's pinned driver (scripts/setup.sh as root "
            "installs it; Debian 12: apt-get install -t bookworm-backports mesa-vulkan-drivers)")
