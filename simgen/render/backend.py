"""The graphics backend, chosen once, before MuJoCo is imported.

MuJoCo binds its OpenGL backend (``MUJOCO_GL``) when it is imported, so every command that
renders calls :func:`select_gl_backend` first; the choice goes into the environment, where
worker processes inherit it.
"""

from __future__ import annotations

import os
import subprocess
import sys


class RenderError(Exception):
    """Rendering failed for a reason that is not the user's input (GL, a dead worker)."""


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


def select_gl_backend() -> str:
    """Choose MuJoCo's offscreen backend before ``mujoco`` is imported.

    ``MUJOCO_GL`` from the user wins. Otherwise EGL is tried, then OSMesa, each in a short
    subprocess (MuJoCo binds the backend at import, so a failed try cannot be undone in this
    process). The choice goes into the environment, so worker processes inherit it.

    Returns:
        The backend name.

    Raises:
        RenderError: naming both backends and their errors when neither works.
    """
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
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

