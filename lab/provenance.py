"""What made a set of results: each dataset's manifest checksum, the renderer with its driver
string, the CPU and the versions of the libraries, for ``results.json``.

Two runs of the same command can be compared only when these agree; where they do and the
numbers still move, the difference lies in the training (``--jobs``, threads), not the data.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from simgen.core.shards import DATASET_JSON
from simgen.render.backend import render_driver

#: Where Vulkan drivers (ICDs) are declared; lavapipe's is ``lvp_icd.*.json``.
_VULKAN_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")


def manifest_sha256(directory: Path) -> str:
    """sha256 of a dataset's ``dataset.json``, which lists every shard's own sha256: one
    checksum for the whole dataset."""
    return hashlib.sha256((Path(directory) / DATASET_JSON).read_bytes()).hexdigest()


def dataset_records(directories: Iterable[Path]) -> dict[str, dict[str, Any]]:
    """Per dataset (by directory name): manifest sha256, frames, renderer, seeds."""
    out = {}
    for d in directories:
        d = Path(d)
        meta = json.loads((d / DATASET_JSON).read_text())
        render = meta.get("render") or {}
        formation = render.get("formation", {})
        out[d.name] = {
            "manifest_sha256": manifest_sha256(d), "frames": meta.get("frames"),
            "renderer": render.get("renderer"), "harbour_seed": formation.get("seed"),
            "path_seed": formation.get("path_seed", formation.get("seed")),
            "noisy_cameras": meta.get("noisy_cameras", 0),
            "shard_sha256": [s["sha256"] for s in meta.get("shards", [])],
        }
    return out


def _package_version(name: str) -> str | None:
    """A Debian package's version (``mesa-vulkan-drivers``), None where there is no dpkg."""
    if shutil.which("dpkg-query") is None:
        return None
    done = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", name], capture_output=True,
                          text=True)
    return done.stdout.strip() or None if done.returncode == 0 else None


def renderer_description(renderer: str) -> dict[str, Any]:
    """The renderer and its driver (:func:`simgen.render.backend.render_driver`: the Vulkan
    device and Mesa for Filament, the OpenGL renderer and version for classic), the Vulkan ICDs
    installed and the Mesa Vulkan package (lavapipe) for Filament, and ``MUJOCO_GL``."""
    info: dict[str, Any] = {"renderer": renderer, "mujoco_gl": os.environ.get("MUJOCO_GL"),
                            "driver": render_driver(renderer)}
    if renderer == "filament":
        icds = sorted(p.name for d in _VULKAN_ICD_DIRS if Path(d).is_dir()
                      for p in Path(d).glob("*.json"))
        info["vulkan_icds"] = icds
        info["mesa_vulkan_drivers"] = _package_version("mesa-vulkan-drivers")
    return info


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` says."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def versions() -> dict[str, str]:
    """Versions of simgen, mujoco, torch and numpy."""
    import mujoco
    import numpy
    import torch

    from simgen import __version__

    return {"simgen": __version__, "mujoco": mujoco.__version__,
            "torch": str(torch.__version__), "numpy": numpy.__version__}


def provenance(datasets: Iterable[Path], renderer: str) -> dict[str, Any]:
    """``results.json``'s ``provenance``: datasets, renderer and driver, CPU, versions."""
    return {"datasets": dataset_records(datasets), "renderer": renderer_description(renderer),
            "cpu": {"model": cpu_model(), "count": os.cpu_count()}, "versions": versions()}
