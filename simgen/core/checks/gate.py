"""Check what a command will read before it reads it: damaged, missing or foreign shards.

Every command that reads shards (``corrupt``, ``overlap``, ``preview``, ``train``,
``evaluate``, the lab) calls :func:`check_dataset` first. It costs a few milliseconds per
shard: ``dataset.json`` parses and adds up, every listed shard is there, opens as HDF5 (a
truncated file or a damaged superblock does not), holds every dataset of the schema with the
dtype and shape ``dataset.json`` implies and all of its image chunks, and carries the
dataset's own settings (a shard of another seed or size dropped in is caught). ``verify=True``
adds each shard's sha256 against ``dataset.json``, which reads every byte; only that finds a
flipped byte inside a compressed chunk up front.

A problem is one line, ``<file>: <what is wrong>; <the exact command that remakes it>``, raised
as :class:`~simgen.core.errors.DatasetError` (exit status 2).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py

from simgen.core.checks import rules
from simgen.core.errors import DatasetError
from simgen.core.schema import CORRUPTION_DATASETS, REMAKE_OUT, REMAKE_SOURCE, SHARED_KEYS
from simgen.core.shards import DATASET_JSON, read_attrs, read_dataset_json, sha256_file


def remake_command(directory: Path, meta: Mapping[str, Any] | None,
                   attrs: Mapping[str, Any] | None = None) -> str:
    """The command that makes ``directory``'s data again, as its writer recorded it
    (``dataset.json``'s ``remake``, else the shard's attribute), with ``directory`` for
    :data:`~simgen.core.schema.REMAKE_OUT` and ``dataset.json``'s ``source`` for
    :data:`~simgen.core.schema.REMAKE_SOURCE`; the generic form for data that records none."""
    source = (meta or {}).get("source")
    source = source if isinstance(source, str) and "\n" not in source else "CLEAN_DIR"
    for record in (meta, attrs):
        command = (record or {}).get("remake")
        if isinstance(command, str) and command.startswith("simgen ") and "\n" not in command:
            return command.replace(REMAKE_OUT, str(directory)).replace(REMAKE_SOURCE, source)
    return f"simgen render ... --out {directory} --resume (with the flags that made it)"


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _shard_problem(path: Path, entry: Mapping[str, Any] | None, meta: Mapping[str, Any] | None,
                   verify: bool, expect: Mapping[str, Any] | None = None,
                   found: dict[str, Any] | None = None) -> tuple[str, dict | None] | None:
    """What is wrong with one shard (None: nothing), and its attributes where readable.

    The quick gate: the tiers :data:`~simgen.core.checks.rules.GATE_TIERS` of
    :mod:`simgen.core.checks.rules` (the file, its HDF5 structure: nothing outside the shard,
    sizes the file backs; the schema's datasets and shapes; the dataset's settings; every
    values rule), the same definitions ``simgen info`` runs; with ``verify`` its sha256.
    ``expect``: its place in the dataset (``shard_index``, ``first_frame``); ``found`` gets
    ``instances``: whether it holds instance labels.
    """
    if not path.is_file():
        return "missing (dataset.json lists it)", None
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        return f"cannot be read as HDF5, truncated or damaged ({_first_line(e)})", None
    with f:
        try:
            structure = rules.structure_problems(f, path.stat().st_size)
        except (OSError, RuntimeError) as e:
            return f"its structure cannot be read ({_first_line(e)})", None
        if structure:
            name, what = structure[0]
            return f"{name}: {what}", None
        try:
            attrs = read_attrs(f)
        except (OSError, RuntimeError, UnicodeDecodeError) as e:
            return f"its attributes cannot be read ({_first_line(e)})", None
        if meta is not None:
            for key in SHARED_KEYS:
                if key in meta and key in attrs and attrs[key] != meta[key]:
                    return (f"{key} {rules.shown(attrs[key])} but dataset.json says "
                            f"{rules.shown(meta[key])}: a shard of another dataset"), attrs
        else:
            problems = [(k, why) for k, check in rules.MANIFEST_KEYS.items()
                        if k in ("num_cameras", "height", "width", "class_names")
                        and k in attrs and (why := check(attrs[k])) is not None]
            if problems:
                key, why = problems[0]
                return f"attr {key} {rules.shown(attrs[key])}: {why}", attrs
        frames = entry.get("frames") if entry else None
        n, h, w = (meta or attrs).get("num_cameras"), (meta or attrs).get("height"), \
            (meta or attrs).get("width")
        if frames is None:
            frames = f["frame"].shape[0] if isinstance(f.get("frame"), h5py.Dataset) \
                and f["frame"].ndim == 1 else None
        if None in (frames, n, h, w):
            return "not a simgen shard (no frame count or image size)", attrs
        if meta and "noisy_cameras" in meta and not any(k in f for k in CORRUPTION_DATASETS):
            return f"not a simgen shard: missing {', '.join(CORRUPTION_DATASETS)}", attrs
        shapes = rules.shape_problems(f, frames, n, h, w, attrs)
        if shapes:
            name, what = shapes[0]
            if what.startswith("missing"):  # every missing dataset, in the schema's order
                names = [n for n, why in shapes if why.startswith("missing")]
                return f"not a simgen shard: missing {', '.join(names)}", attrs
            return f"{name}: {what} (from dataset.json)", attrs
        view = rules.ShardView(f, attrs, frames, n, h, w, expect)
        if found is not None:
            found["instances"] = view.instances
        values = rules.value_problems(view)
        if values:
            name, what = values[0]
            return f"{name}: {what}", attrs
    if verify and entry and entry.get("sha256") and sha256_file(path) != entry["sha256"]:
        return "sha256 differs from dataset.json (bytes changed since it was written)", attrs
    return None


def check_shard(path: str | os.PathLike, verify: bool = False) -> None:
    """Raise :class:`DatasetError` (one line with the remedy) if a lone shard is unreadable."""
    path = Path(path)
    if path.is_file() and not h5py.is_hdf5(path):
        raise DatasetError(f"{path}: not an HDF5 shard (expected a shard-*.h5 file or a dataset "
                           "directory)")
    problem = _shard_problem(path, None, None, verify)
    if problem is not None:
        what, attrs = problem
        raise DatasetError(f"{path}: {what}; remake it with: "
                           f"{_remake(path.parent, None, attrs)}")


def check_manifest(directory: str | os.PathLike) -> dict:
    """``dataset.json`` of ``directory``, refused unless every key has its type and range.

    Raises:
        DatasetError: the first problem, ``<dir>/dataset.json: <key>: <value>: <expected>``.
    """
    directory = Path(directory)
    meta = read_dataset_json(directory)
    problems = rules.manifest_problems(directory, meta)
    if problems:
        key, what = problems[0]
        remedy = _remake(directory, meta)
        raise DatasetError(f"{directory / DATASET_JSON}: {key}: {what}; remake the dataset "
                           f"with: {remedy}")
    return meta


def check_dataset(path: str | os.PathLike, verify: bool = False) -> tuple[list[Path], dict | None]:
    """Check a dataset directory (or one shard) before reading it: the quick gate.

    Args:
        path: a dataset directory or a ``shard-*.h5`` file.
        verify: also compare every shard's sha256 with ``dataset.json`` (reads every byte).

    Returns:
        (shard paths in order, ``dataset.json`` or None for a lone shard).

    Raises:
        DatasetError: the first problem, as ``<file>: <what>; remake it with: <command>``.
    """
    path = Path(path)
    if path.is_file():
        check_shard(path, verify)
        return [path], None
    meta = check_manifest(path)
    paths = []
    inodes: dict[tuple[int, int], Path] = {}
    first_frame = 0
    labelled: tuple[str, bool] | None = None  # the first shard's name, and its labels
    for index, entry in enumerate(meta["shards"]):
        shard = path / entry["file"]
        try:
            st = shard.stat()
        except OSError:
            st = None
        if st is not None and (st.st_dev, st.st_ino) in inodes:
            raise DatasetError(f"{shard}: the same file as {inodes[st.st_dev, st.st_ino].name} "
                               "(a hard link or symlink): one shard listed twice; remake the "
                               f"dataset with: {_remake(path, meta)}")
        if st is not None:
            inodes[st.st_dev, st.st_ino] = shard
        expect = {"shard_index": index, "first_frame": first_frame}
        first_frame += entry["frames"]
        found: dict[str, Any] = {}
        problem = _shard_problem(shard, entry, meta, verify, expect, found)
        if problem is None:
            this = found["instances"]
            if labelled is None:
                labelled = (entry["file"], this)
            elif (why := rules.labels_problem(labelled, entry["file"], this)) is not None:
                problem = why, None
        if problem is not None:
            what, _ = problem
            redo = what.startswith("missing") or "corruption" in meta
            fix = "" if redo else "delete it, then "
            raise DatasetError(f"{shard}: {what}; {fix}remake it with: "
                               f"{_remake(path, meta)}")
        paths.append(shard)
    return paths, meta


def _remake(directory: Path, meta: Any, attrs: Mapping[str, Any] | None = None) -> str:
    """:func:`remake_command`, or its generic form where the recorded settings are not a
    command's (a hand-edited or foreign dataset.json must not turn a refusal into a crash)."""
    try:
        return remake_command(directory, meta if isinstance(meta, Mapping) else None, attrs)
    except Exception:  # noqa: BLE001 - settings from a file anyone may have written
        return remake_command(directory, None)


def _remedy_for(shard: Path) -> str:
    """The remake command of a shard's dataset (its dataset.json where readable)."""
    try:
        meta = read_dataset_json(shard.parent)
    except DatasetError:
        meta = None
    return _remake(shard.parent, meta)


def damaged(shard: str | os.PathLike, what: str, error: BaseException) -> DatasetError:
    """The one damaged-read message: ``<shard>: damaged, a read failed (<what>): <reason>;
    delete it, then remake it with: <command>``.

    Args:
        shard: the shard being read.
        what: what was being read, e.g. ``"frame 3, camera 2 (rgb)"`` ("" if unknown).
        error: the read error (h5py's "filter returned failure during read", ...).
    """
    shard = Path(shard)
    where = f" ({what})" if what else ""
    return DatasetError(f"{shard}: damaged, a read failed{where}: {_first_line(error)}; delete "
                        f"it, then remake it with: {_remedy_for(shard)}")


@contextmanager
def reading(shard: str | os.PathLike, what: str = "") -> Iterator[None]:
    """Turn a read error inside a shard (a damaged compressed chunk: h5py's "filter returned
    failure during read") into a one-line :class:`DatasetError` naming the shard and the remedy.

    Args:
        shard: the shard being read.
        what: what was being read, e.g. ``"frame 3"``.
    """
    try:
        yield
    except (OSError, RuntimeError) as e:
        raise damaged(shard, what, e) from None


def check_frame(shard: str | os.PathLike, f: h5py.File, frame: int, *,
                seg: Any = None, depth: Any = None, instance: Any = None) -> None:
    """The pixels tier (:func:`simgen.core.checks.rules.pixel_counts`) on what a reader read of
    in-shard frame ``frame``: every reader runs it on each frame it reads, before it uses it.

    Args:
        shard: the shard's path, for the message.
        f: the open shard.
        frame: the in-shard frame index.
        seg, depth, instance: the frame's arrays that were read (None: not read).

    Raises:
        DatasetError: ``<shard>: frame <k>: seg holds 48 pixel(s) with a class index >= 11
            ...: damaged data; check it with `simgen info DIR` and remake it with: ...``.
    """
    names = read_attrs(f).get("class_names")
    lut = rules.object_classes(f) if instance is not None else None
    problem = rules.check_labels(seg, depth, len(names) if isinstance(names, list) else 256,
                                 instance, lut)
    if problem is not None:
        shard = Path(shard)
        raise DatasetError(f"{shard}: frame {frame}: {problem}: damaged data; check it with "
                           f"`simgen info {shard.parent}` and remake it with: "
                           f"{_remedy_for(shard)}")
