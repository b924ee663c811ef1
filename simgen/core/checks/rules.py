"""The dataset gate: what every reader checks before it reads a byte of a dataset it is handed.

One schema checker at two depths. This module is the quick depth that every command reading a
dataset runs through :func:`simgen.core.checks.gate.check_dataset` (``corrupt``, ``overlap``,
``preview``, ``export``, ``train``, ``evaluate``, the lab); ``simgen info``
(:mod:`simgen.core.checks.audit`) runs the same checks and then audits every value. What it
refuses, and why (a dataset may come from anyone):

- ``dataset.json``: a JSON object of bounded size and depth whose keys have their types and
  ranges (:func:`manifest_problems`); a key's problem is one line naming the key and value.
- Shard entries: plain file names inside the dataset folder, each listed once
  (:func:`entry_problem`); a symlink that leaves the folder is named.
- HDF5 features that read or write outside the shard: external storage, virtual datasets,
  external and soft links (:func:`structure_problems`).
- Declared sizes the file cannot back: every dataset's chunks must all be stored, its stored
  bytes within the file, its declared bytes within what deflate can expand them to, chunks
  and tables small enough to hold whole, and a frame
  of all cameras small enough to hold (:data:`MAX_FRAME_PIXELS`). Nothing a reader then does
  allocates more than a few hundred MB, whatever the header says.
- Values a reader relies on (:func:`value_problems`): finite poses, finite K with positive
  focal lengths, box ids in the object table, object classes within ``class_names``.

The per-pixel values (class ids, finite depth) are checked by the readers as they read them
(:func:`check_labels`), and fully by ``simgen info``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from simgen.core.limits import (
    EXPANSION_SLACK,
    MAX_ATTR_BYTES,
    MAX_CAMERAS,
    MAX_CHUNK_BYTES,
    MAX_CLASSES,
    MAX_EXPANSION,
    MAX_FRAME_PIXELS,
    MAX_MANIFEST_BYTES,
    MAX_OBJECTS,
    MAX_SHARDS,
    MAX_TABLE_BYTES,
)
from simgen.core.limits import MAX_DECLARED_FRAMES as MAX_FRAMES
from simgen.core.limits import MAX_IMAGE_SIDE as MAX_SIDE
from simgen.core.schema import CORRUPTED_JSON_KEYS, DATASET_JSON_KEYS, FIELD, READABLE_VERSIONS

#: HDF5 filters a simgen shard may use: deflate, shuffle, fletcher32 (h5py's ids).
ALLOWED_FILTERS = {h5py.h5z.FILTER_DEFLATE: "deflate", h5py.h5z.FILTER_SHUFFLE: "shuffle",
                   h5py.h5z.FILTER_FLETCHER32: "fletcher32"}
#: |R^T R - I| and |det R - 1| above this are not rotations (as in ``simgen info``).
ROTATION_TOL = 1e-6
_SHA256 = re.compile(r"[0-9a-f]{64}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def shown(value: Any) -> str:
    """A value for a one-line message: JSON, cut at 60 characters."""
    text = json.dumps(value) if not isinstance(value, float) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# ---------------------------------------------------------------------------------------------
# dataset.json


def load_manifest_text(path: Path) -> Any:
    """Parse ``dataset.json`` (bounded size, no NaN or infinity, bounded nesting).

    Raises:
        ValueError: one line saying why it is not usable JSON.
    """
    size = path.stat().st_size
    if size > MAX_MANIFEST_BYTES:
        raise ValueError(f"{size} bytes, more than any simgen dataset.json "
                         f"({MAX_MANIFEST_BYTES >> 20} MB)")
    text = path.read_bytes()

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not a JSON number")

    try:
        return json.loads(text, parse_constant=constant)
    except RecursionError:
        raise ValueError("nested too deeply to be a simgen dataset.json") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"not valid JSON ({e})") from None


def _int_in(lo: int, hi: int):
    def check(value: Any) -> str | None:
        if not _is_int(value) or not lo <= value <= hi:
            return f"expected an integer in {lo}..{hi}"
        return None
    return check


def _text(value: Any) -> str | None:
    if not isinstance(value, str) or not value or len(value) > 4096:
        return "expected a non-empty string"
    return None


def _class_names(value: Any) -> str | None:
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_CLASSES \
            or not all(isinstance(c, str) and c for c in value):
        return f"expected a list of 1..{MAX_CLASSES} class names"
    return None


#: dataset.json key -> its check (None: fine, else what was expected).
MANIFEST_KEYS = {
    "schema_version": lambda v: None if _is_int(v) and v in READABLE_VERSIONS else
    f"this simgen reads {' and '.join(map(str, READABLE_VERSIONS))}; update simgen "
    "(pip install -U simgen)",
    "formation": _text,
    "seed": _int_in(0, 2**63 - 1),
    "num_cameras": _int_in(1, MAX_CAMERAS),
    "height": _int_in(1, MAX_SIDE),
    "width": _int_in(1, MAX_SIDE),
    "class_names": _class_names,
    "frames": _int_in(1, MAX_FRAMES),
    "noisy_cameras": _int_in(0, MAX_CAMERAS),
    "corruption_mode": _text,
    "source": _text,
    "remake": _text,
}


def entry_problem(directory: Path, name: Any) -> str | None:
    """Why a shard entry's ``file`` is not a plain file name inside ``directory`` (None: it is).

    Refused: a non-string, a path separator, ``.``/``..``, an absolute path, a NUL byte; a
    symlink whose target lies outside the folder is named.
    """
    if not isinstance(name, str) or not name:
        return f"file {shown(name)}: expected a shard's file name"
    if "/" in name or "\\" in name or os.sep in name or name in (".", "..") or "\0" in name \
            or os.path.isabs(name):
        return (f"file {shown(name)}: not a plain file name in the dataset folder (paths, "
                "'..' and absolute names are refused)")
    path = directory / name
    if path.is_symlink():
        target = path.resolve()
        if target.parent != directory.resolve():
            return f"file {shown(name)}: a symlink out of the dataset folder, to {target}"
    return None


def manifest_problems(directory: Path, meta: Any) -> list[tuple[str, str]]:
    """Every way ``meta`` (a parsed ``dataset.json``) departs from the manifest's contract.

    Returns:
        ``(key, message)`` pairs, each message naming the value and what was expected.
    """
    if not isinstance(meta, dict):
        return [("file", f"a JSON {type(meta).__name__}, expected an object with keys "
                         f"{', '.join(DATASET_JSON_KEYS)}")]
    problems = []
    keys = DATASET_JSON_KEYS + (CORRUPTED_JSON_KEYS if "noisy_cameras" in meta else ())
    for key in keys:
        if key not in meta:
            problems.append((key, "missing key"))
    for key, check in MANIFEST_KEYS.items():
        if key in meta and (why := check(meta[key])) is not None:
            problems.append((key, f"{shown(meta[key])}: {why}"))
    n, h, w = (meta.get(k) for k in ("num_cameras", "height", "width"))
    if all(_is_int(v) and v > 0 for v in (n, h, w)) and n * h * w > MAX_FRAME_PIXELS:
        problems.append(("height", f"{n} cameras of {h} x {w} px: more than "
                                   f"{MAX_FRAME_PIXELS} pixels a frame"))
    if _is_int(meta.get("noisy_cameras")) and _is_int(n) and meta["noisy_cameras"] > n:
        problems.append(("noisy_cameras", f"{meta['noisy_cameras']}: more than the {n} cameras"))
    shards = meta.get("shards")
    if "shards" not in meta:
        return problems
    if not isinstance(shards, list) or not 1 <= len(shards) <= MAX_SHARDS:
        problems.append(("shards", f"{shown(shards)}: expected a list of 1..{MAX_SHARDS} "
                                   '{"file", "frames", "sha256"}'))
        return problems
    seen: set[str] = set()
    hashes: dict[str, str] = {}  # sha256 -> the first entry's file
    total = 0
    for i, entry in enumerate(shards):
        where = f"shards[{i}]"
        if not isinstance(entry, dict):
            problems.append((where, f"{shown(entry)}: expected "
                                    '{"file", "frames", "sha256"}'))
            continue
        name = entry.get("file")
        if (why := entry_problem(directory, name)) is not None:
            problems.append((where, why))
        elif name in seen:
            problems.append((where, f"file {shown(name)}: listed twice"))
        else:
            seen.add(name)
        frames = entry.get("frames")
        if not _is_int(frames) or not 1 <= frames <= MAX_FRAMES:
            problems.append((where, f"frames {shown(frames)}: expected an integer in "
                                    f"1..{MAX_FRAMES}"))
        else:
            total += frames
        sha = entry.get("sha256")
        if not (isinstance(sha, str) and _SHA256.fullmatch(sha)):
            problems.append((where, f"sha256 {shown(sha)}: expected 64 hex digits"))
        elif sha in hashes:
            # Two shards of one dataset differ at least in shard_index and frame numbers.
            problems.append((where, f"file {shown(name)} has the sha256 of "
                                    f"{shown(hashes[sha])}: one shard listed twice under two "
                                    "names (a copy or a link)"))
        else:
            hashes[sha] = name
        arrays = entry.get("arrays")
        if arrays is not None and not (isinstance(arrays, dict) and all(
                isinstance(k, str) and isinstance(v, str) and _SHA256.fullmatch(v)
                for k, v in arrays.items())):
            problems.append((where, f"arrays {shown(arrays)}: expected an object of dataset "
                                    "name -> 64 hex digits"))
    if not problems and _is_int(meta.get("frames")) and meta["frames"] != total:
        problems.append(("frames", f"says {meta['frames']} frames but its shards hold "
                                   f"{total}; it was edited by hand"))
    return problems


# ---------------------------------------------------------------------------------------------
# One shard's HDF5 structure


def _objects(group: h5py.Group, prefix: str, out: list, problems: list) -> None:
    """Collect ``(name, dataset)`` under ``group``, refusing links that are not hard links."""
    for key in group:
        name = f"{prefix}{key}"
        if len(out) + len(problems) > MAX_OBJECTS:
            problems.append((name, f"more than {MAX_OBJECTS} objects: not a simgen shard"))
            return
        link = group.get(key, getlink=True)
        if isinstance(link, h5py.SoftLink):
            problems.append((name, f"a soft link (to {link.path}); simgen shards hold none"))
            continue
        if isinstance(link, h5py.ExternalLink):
            problems.append((name, f"an external link (to {link.filename}:{link.path}), which "
                                   "reads another file; simgen shards hold none"))
            continue
        obj = group.get(key)
        if isinstance(obj, h5py.Group):
            _objects(obj, name + "/", out, problems)
        elif isinstance(obj, h5py.Dataset):
            out.append((name, obj))


def _dataset_problem(name: str, d: h5py.Dataset, file_size: int) -> str | None:
    """Why one dataset cannot be read safely (None: it can)."""
    if d.is_virtual:
        return "a virtual dataset (its data lives in other files); simgen shards hold none"
    if d.external:
        files = ", ".join(str(e[0]) for e in d.external)
        return f"stored in external file(s) {files}, outside the shard; simgen shards are " \
               "self-contained"
    dcpl = d.id.get_create_plist()
    for i in range(dcpl.get_nfilters()):
        code = dcpl.get_filter(i)[0]
        if code not in ALLOWED_FILTERS:
            return f"uses HDF5 filter {code}; simgen shards use only deflate, shuffle, fletcher32"
    if d.dtype.kind not in "biufS" or d.dtype.hasobject or d.dtype.itemsize > 64:
        return f"dtype {d.dtype}: not a simgen dataset"
    declared = int(np.prod(d.shape, dtype=object)) * d.dtype.itemsize if d.shape else 0
    if declared == 0:
        return None
    stored = d.id.get_storage_size()
    if stored > file_size:
        return f"claims {stored} stored bytes in a file of {file_size}"
    if d.chunks is None:
        layout = d.id.get_create_plist().get_layout()
        if layout == h5py.h5d.CONTIGUOUS and stored != declared:
            return (f"declares {declared} bytes but {stored} are stored: truncated or never "
                    "written")
    else:
        chunk = int(np.prod(d.chunks, dtype=object)) * d.dtype.itemsize
        if chunk > MAX_CHUNK_BYTES:
            return f"chunks of {chunk} bytes, more than a reader holds ({MAX_CHUNK_BYTES} bytes)"
        want = int(np.prod([-(-s // c) for s, c in zip(d.shape, d.chunks, strict=True)],
                           dtype=object))
        have = d.id.get_num_chunks()
        if have != want:
            return f"holds {have} of {want} chunks: truncated or never written"
        if declared > MAX_EXPANSION * stored + EXPANSION_SLACK * want:
            return (f"declares {declared} bytes from {stored} stored, more than deflate can "
                    "expand them to: a forged header")
    field = FIELD.get(name)
    if field is not None and field.image:
        if d.ndim < 4:
            return f"shape {d.shape}: an image dataset is (F, N, H, W, ...)"
        pixels = d.shape[1] * d.shape[2] * d.shape[3]
        if pixels > MAX_FRAME_PIXELS:
            return f"{d.shape[1]} cameras of {d.shape[2]} x {d.shape[3]} px a frame, more " \
                   f"than {MAX_FRAME_PIXELS} pixels"
    elif declared > MAX_TABLE_BYTES:
        return f"declares {declared} bytes, more than a reader holds ({MAX_TABLE_BYTES} bytes)"
    return None


def structure_problems(f: h5py.File, file_size: int) -> list[tuple[str, str]]:
    """Every way an open shard's HDF5 structure is unsafe to read (see the module docstring).

    Args:
        f: the open shard.
        file_size: its size in bytes on disk.

    Returns:
        ``(dataset or link, message)`` pairs.
    """
    problems: list[tuple[str, str]] = []
    datasets: list[tuple[str, h5py.Dataset]] = []
    _objects(f, "", datasets, problems)
    for key in f.attrs:
        size = f.attrs.get_id(key).get_storage_size()
        if size > MAX_ATTR_BYTES:
            problems.append((f"attr {key}", f"{size} bytes, more than a simgen shard's "
                                            f"attributes ({MAX_ATTR_BYTES >> 20} MB)"))
    for name, d in datasets:
        try:
            why = _dataset_problem(name, d, file_size)
        except (OSError, RuntimeError, ValueError) as e:
            why = f"its layout cannot be read ({_first_line(e)})"
        if why is not None:
            problems.append((name, why))
    return problems


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


# ---------------------------------------------------------------------------------------------
# Values readers rely on


def value_problems(f: h5py.File, num_classes: int) -> list[tuple[str, str]]:
    """Poses, intrinsics and the object/box tables (small datasets, read whole; the structure
    must have passed :func:`structure_problems`).

    Args:
        f: the open shard.
        num_classes: the length of its ``class_names``.

    Returns:
        ``(dataset, message)`` pairs.
    """
    problems = []
    if isinstance(f.get("pose"), h5py.Dataset):
        pose = f["pose"][()]
        if not np.isfinite(pose).all():
            problems.append(("pose", f"{int((~np.isfinite(pose)).sum())} NaN/inf value(s)"))
        elif pose.ndim >= 2 and pose.shape[-2:] == (4, 4) and pose.size:
            R = pose[..., :3, :3]
            gram = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
            if gram > ROTATION_TOL or np.abs(np.linalg.det(R) - 1).max() > ROTATION_TOL:
                problems.append(("pose", "a rotation that is not orthonormal with det +1"))
    if isinstance(f.get("K"), h5py.Dataset):
        K = f["K"][()]
        if not np.isfinite(K).all():
            problems.append(("K", "NaN/inf value(s)"))
        elif K.ndim == 3 and K.shape[1:] == (3, 3) and not ((K[:, 0, 0] > 0)
                                                           & (K[:, 1, 1] > 0)).all():
            problems.append(("K", "a focal length fx or fy <= 0"))
        elif K.ndim == 3 and K.shape[1:] == (3, 3) and not (K[:, 2] == (0, 0, 1)).all():
            problems.append(("K", "a last row other than (0, 0, 1)"))
    if all(isinstance(f.get(k), h5py.Dataset) for k in ("object_id", "object_class", "box_id")):
        ids = f["object_id"][()].astype(np.int64)
        classes = f["object_class"][()].astype(np.int64)
        if ids.ndim != 1 or classes.shape != ids.shape:
            return problems + [("object_class", "not one class per object_id")]
        if (classes >= num_classes).any():
            problems.append(("object_class", f"class(es) >= {num_classes} (the number of "
                                             "class_names)"))
        unknown = ~np.isin(f["box_id"][()].astype(np.int64), ids)
        if unknown.any():
            problems.append(("box_id", f"{int(unknown.sum())} id(s) not in object_id"))
    for name in ("box_xyxy", "object_box"):  # box_corners may be NaN (behind the camera)
        if isinstance(f.get(name), h5py.Dataset):
            values = f[name][()]
            if not np.isfinite(values).all():
                problems.append((name, f"{int((~np.isfinite(values)).sum())} NaN/inf value(s)"))
    if isinstance(f.get("object_name"), h5py.Dataset):
        names = f["object_name"][()]
        if any(max(n, default=0) > 127 for n in map(bytes, np.atleast_1d(names))):
            problems.append(("object_name", "non-ASCII name(s) (the schema stores ASCII)"))
    return problems


def check_labels(seg: np.ndarray, depth: np.ndarray | None, num_classes: int) -> str | None:
    """What is wrong with one frame's labels (None: nothing): classes and finite depth.

    Args:
        seg: (..., H, W) uint8 class indices.
        depth: (..., H, W) float32 metres, or None.
        num_classes: the length of ``class_names``.
    """
    if seg.size and int(seg.max()) >= num_classes:
        return f"seg holds class {int(seg.max())}, beyond the {num_classes} class_names"
    if depth is not None and not np.isfinite(depth).all():
        return f"depth holds {int((~np.isfinite(depth)).sum())} NaN/inf pixel(s)"
    if depth is not None and depth.size and float(depth.min()) < 0:
        return "depth holds negative pixel(s)"
    return None


def source_problem(attrs: Mapping[str, Any], clean: Path, sha256: str) -> str | None:
    """Why ``clean`` is not the shard a corrupted shard was made from (None: it is).

    Args:
        attrs: the corrupted shard's root attributes (``source``: its file name and sha256).
        clean: the candidate clean shard.
        sha256: its sha256.
    """
    source = attrs.get("source")
    want = source.get("sha256") if isinstance(source, dict) else None
    if isinstance(want, str) and want != sha256:
        return (f"{clean} is not the shard it was made from (sha256 {sha256[:12]}..., "
                f"recorded {want[:12]}...): the clean dataset was made again since")
    return None
