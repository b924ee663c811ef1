"""Compiled harbours kept on disk, so that a process renders without rebuilding one.

Building the physically based harbour is seconds of CPU in every process that renders it
(its textures, normal and roughness maps and the sky are made from noise), and every
``simgen render`` and every worker is a new process: the lab's 15 flights over two harbours
built 15 of them. A compiled model is written once as MuJoCo's binary model (``.mjb``, every
texture, mesh and material of it) and read back by the next process that asks for the same
one. The model read back is the model compiled: renders from it are byte-identical (tested
for both renderers).

An entry is found by the sha256 of what the build depends on: the scene, the look, of the
formation only what the model holds (drones, fovy, image size), the versions of simgen, MuJoCo
and NumPy, numpy's CPU dispatch (its textures' last bits follow it: :mod:`simgen.core.dispatch`),
and the source of the code that builds it (:data:`BUILD_SOURCES`), so an edited
texture or a new release never reads an old harbour. A process whose build sources changed
after it started (an edit while renders run) neither reads nor writes the cache: its code may
be older than the files the key hashes (:func:`sources_changed`). Each entry ``KEY.mjb`` has a
record ``KEY.json`` beside it that binds it to what the build read: the key itself, the entry's
size and its sha256. The record is read with a size bound and must name the key it is read for;
the entry's size and sha256 must be the record's. An entry that fails any of these, or that
MuJoCo cannot read, is deleted and the harbour rebuilt, so a file dropped into a shared
``$SIMGEN_CACHE`` under another entry's name is never loaded. Entries are written under a
temporary name and renamed, so two processes building the same harbour at once leave one whole
file. The cache keeps its :data:`MAX_ENTRIES` newest entries.

Where: ``$SIMGEN_CACHE/models``, else ``$XDG_CACHE_HOME/simgen/models``, else
``~/.cache/simgen/models``. ``SIMGEN_CACHE=off`` turns it off. A cache that cannot be written
(a read-only home, a full disk) is skipped: the build then happens in every process, as
without a cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

from simgen import __version__
from simgen.core.files import sha256_file

#: Environment variable naming the cache's directory (``off`` turns the cache off).
CACHE_ENV = "SIMGEN_CACHE"
#: Entries kept (the newest by last use); one harbour is about as large as its textures.
MAX_ENTRIES = 8
#: A record is a few hundred bytes; more is not a record this module wrote.
MAX_RECORD_BYTES = 4096
#: Source the build depends on, relative to the simgen package: its hash is part of the key.
BUILD_SOURCES = ("harbour", "scenes", "formations.py", "core/conventions.py", "core/flags.py",
                 "render/model_cache.py")

_PACKAGE = Path(__file__).resolve().parents[1]


def cache_dir() -> Path | None:
    """The directory of the model cache, None when ``$SIMGEN_CACHE`` is ``off``."""
    root = os.environ.get(CACHE_ENV, "").strip()
    if root.lower() == "off":
        return None
    if not root:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or
                            os.path.join(os.path.expanduser("~"), ".cache"), "simgen")
    return Path(root) / "models"


@functools.cache
def source_hash() -> str:
    """sha256 of every file of :data:`BUILD_SOURCES` (names and bytes, sorted)."""
    digest = hashlib.sha256()
    for f in _source_files():
        digest.update(str(f.relative_to(_PACKAGE)).encode() + b"\0")
        digest.update(f.read_bytes() + b"\0")
    return digest.hexdigest()


def _source_files() -> list[Path]:
    """Every file of :data:`BUILD_SOURCES`, sorted within each entry (no ``.pyc``)."""
    files: list[Path] = []
    for name in BUILD_SOURCES:
        path = _PACKAGE / name
        files += sorted(p for p in path.rglob("*") if p.is_file() and p.suffix != ".pyc") \
            if path.is_dir() else [path]
    return files


def _process_start() -> float | None:
    """When this process started (epoch seconds, from Linux's ``/proc``), None where unknown."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        boot = next(int(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def sources_changed() -> bool:
    """Whether a file of :data:`BUILD_SOURCES` changed after this process started: the code
    it runs may then be older than the files the key hashes, and an entry it wrote under that
    key would hold another build (a developer editing the harbour while renders run). The
    cache is then neither read nor written."""
    start = _process_start()
    if start is None:
        return False
    try:  # btime is whole seconds: a second's margin
        return any(f.stat().st_mtime > start + 1.0 for f in _source_files())
    except OSError:
        return True


def model_key(scene: dict, look: dict | None, formation: dict) -> str:
    """The entry's name: sha256 of what the compiled model depends on."""
    import mujoco
    import numpy

    from simgen.core.dispatch import numpy_dispatch

    what = {"scene": scene, "look": look, "formation": formation, "simgen": __version__,
            "mujoco": mujoco.__version__, "numpy": numpy.__version__,
            "numpy_dispatch": numpy_dispatch(), "source": source_hash()}
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()


def load(key: str):
    """The cached ``MjModel`` of ``key``, or None (absent, damaged: then deleted)."""
    import mujoco

    root = cache_dir()
    if root is None or sources_changed():
        return None
    path = root / f"{key}.mjb"
    record = _record(root, key)
    if record is None:
        return None
    try:
        trusted = (record.get("key") == key and path.stat().st_size == record.get("bytes")
                   and sha256_file(path) == record.get("sha256"))
    except OSError:
        return None
    if not trusted:
        _forget(root, key)
        return None
    try:
        # From the path (0.2 s for 139 MB; through an in-memory asset, 0.85 s). An entry
        # replaced since the check holds the same bytes: a key's build is deterministic and
        # every write is a rename of a whole file.
        model = mujoco.MjModel.from_binary_path(str(path))
    except Exception:
        _forget(root, key)
        return None
    try:
        os.utime(path)  # last use: what the eviction keeps
    except OSError:
        pass
    return model


def store(key: str, model) -> bool:
    """Write ``model`` under ``key``; False when the cache is off or cannot be written."""
    import mujoco
    import numpy as np

    root = cache_dir()
    if root is None or sources_changed():
        return False
    try:
        root.mkdir(parents=True, exist_ok=True)
        buffer = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
        mujoco.mj_saveModel(model, None, buffer)
        data = buffer.tobytes()
        record = json.dumps({"key": key, "bytes": len(data),
                             "sha256": hashlib.sha256(data).hexdigest()}).encode()
        # The record first: an .mjb beside no record (or a stale one) is never read.
        # A temporary name of its own per writer (not simgen.core.files.atomic_path's one fixed
        # name): two processes may write the same entry at once.
        for name, content in ((f"{key}.json", record),
                              (f"{key}.mjb", data)):
            fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{name}.")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(content)
                os.replace(tmp, root / name)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        _evict(root)
        return True
    except OSError:
        return False


def _record(root: Path, key: str) -> dict | None:
    """``KEY.json``, read with a size bound (None: absent, too large, or not a record)."""
    try:
        with open(root / f"{key}.json", "rb") as f:
            text = f.read(MAX_RECORD_BYTES + 1)
        record = json.loads(text) if len(text) <= MAX_RECORD_BYTES else None
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _forget(root: Path, key: str) -> None:
    for suffix in (".mjb", ".json", ".sha256"):
        (root / f"{key}{suffix}").unlink(missing_ok=True)


def _evict(root: Path) -> None:
    """Keep the :data:`MAX_ENTRIES` entries used last."""
    entries = []
    for p in root.glob("*.mjb"):
        try:
            entries.append((p.stat().st_mtime, p))
        except OSError:  # deleted by another process meanwhile
            pass
    for _, p in sorted(entries, reverse=True)[MAX_ENTRIES:]:
        _forget(root, p.stem)
