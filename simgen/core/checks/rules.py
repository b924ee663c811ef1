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
  focal lengths, a known lens whose ``distortion`` is there (finite, one row of the model's
  length per camera) exactly where it is not the pinhole, box ids in the object table,
  object classes within ``class_names``.

The per-pixel values (class ids, finite depth) are checked by the readers as they read them
(:func:`check_labels`), and fully by ``simgen info``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from simgen.core.conventions import CLASS_NAMES, SKY, intrinsics
from simgen.core.lens import COEFFICIENT_NAMES, COEFFICIENTS, LENSES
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
from simgen.core.schema import (
    CORRUPTED_JSON_KEYS,
    CORRUPTION_ATTRS,
    CORRUPTION_DATASETS,
    DATASET_JSON_KEYS,
    FIELD,
    INSTANCE_DATASETS,
    LENS_SCHEMA_VERSION,
    READABLE_VERSIONS,
    REQUIRED_ATTRS,
    expected_shapes,
)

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
# Values: one definition of each check, with its cost tier
#
# Every check of a shard is declared once below, with the tier that says what it costs:
#
# - ``manifest``: ``dataset.json`` alone (:func:`manifest_problems`);
# - ``structure``: the HDF5 layout, dtypes and shapes, nothing read (:func:`structure_problems`,
#   :func:`shape_problems`);
# - ``values``: root attributes and the small datasets, read whole (poses, K, times, frame
#   indices, the corruption flags, the object and box tables): :data:`RULES`;
# - ``pixels``: the image datasets, a frame at a time (:func:`pixel_counts`);
# - ``bytes``: every byte (sha256 against ``dataset.json``).
#
# The gate every reader runs (:func:`simgen.core.checks.gate.check_dataset`) runs the first
# three tiers; each reader runs ``pixels`` on every frame it reads (:func:`check_labels`) and
# ``bytes`` with ``--verify``; ``simgen info`` runs them all, from these same functions.

#: The cost tiers, cheapest first.
TIERS = ("manifest", "structure", "values", "pixels", "bytes")
#: The tiers the gate runs before a reader reads a pixel.
GATE_TIERS = ("manifest", "structure", "values")
#: Intrinsics agree with ``intrinsics(fovy_deg, H, W)`` to this relative tolerance.
INTRINSICS_RTOL = 1e-6
#: Severity of a perturbed camera is 1..5 (imagecorruptions' scale), 0 = none.
MAX_SEVERITY = 5


class ShardView:
    """What the values rules see of one open shard whose structure and shapes passed.

    Args:
        f: the open shard.
        attrs: its root attributes (:func:`simgen.core.shards.read_attrs`).
        frames, cameras, height, width: F, N, H, W.
        expect: what ``dataset.json`` says of it (``shard_index``, ``first_frame``); empty for
            a lone shard.
    """

    def __init__(self, f: h5py.File, attrs: Mapping[str, Any], frames: int, cameras: int,
                 height: int, width: int, expect: Mapping[str, Any] | None = None) -> None:
        self.f, self.attrs, self.expect = f, attrs, expect or {}
        self.frames, self.cameras, self.height, self.width = frames, cameras, height, width
        names = attrs.get("class_names")
        self.class_names = list(names) if isinstance(names, list) else list(CLASS_NAMES)
        self._arrays: dict[str, np.ndarray] = {}

    def has(self, *names: str) -> bool:
        return all(isinstance(self.f.get(n), h5py.Dataset) for n in names)

    def __getitem__(self, name: str) -> np.ndarray:
        """A small dataset, read whole once."""
        if name not in self._arrays:
            self._arrays[name] = self.f[name][()]
        return self._arrays[name]

    @property
    def instances(self) -> bool:
        return bool(self.attrs.get("instances")) or any(n in self.f for n in INSTANCE_DATASETS)


class Rule:
    """One check: its name, its tier, the datasets it needs, and the function that yields
    ``(field, message)`` for every problem it finds."""

    def __init__(self, name: str, tier: str, needs: tuple[str, ...],
                 check: Callable[[ShardView], Iterator[tuple[str, str]]]) -> None:
        assert tier in TIERS, tier
        self.name, self.tier, self.needs, self.check = name, tier, needs, check

    def __repr__(self) -> str:
        return f"Rule({self.name!r}, {self.tier!r})"


#: Every values-tier rule, in the order problems are reported.
RULES: list[Rule] = []


def _rule(tier: str, *needs: str):
    def register(check):
        RULES.append(Rule(check.__name__.lstrip("_"), tier, needs, check))
        return check
    return register


def _count(field_name: str, count: int, what: str) -> Iterator[tuple[str, str]]:
    if count:
        yield field_name, f"{count} {what}"


@_rule("values")
def _attributes(s: ShardView) -> Iterator[tuple[str, str]]:
    a = s.attrs
    for key in REQUIRED_ATTRS:
        if key not in a:
            yield f"attr {key}", "missing"
    if "schema_version" in a and a["schema_version"] not in READABLE_VERSIONS:
        yield "attr schema_version", (f"{shown(a['schema_version'])}, this simgen reads "
                                      f"{' and '.join(map(str, READABLE_VERSIONS))}")
    if a.get("instances") and a.get("schema_version", 2) < 2:
        yield "attr instances", "instance labels need schema_version 2"
    if "class_names" in a and (why := _class_names(a["class_names"])) is not None:
        yield "attr class_names", why
    for key in ("num_cameras", "height", "width"):
        if key in a and not (_is_int(a[key]) and a[key] > 0):
            yield f"attr {key}", f"{shown(a[key])}, expected a positive integer"
    if "shard_index" in s.expect and a.get("shard_index") != s.expect["shard_index"]:
        yield "attr shard_index", (f"{shown(a.get('shard_index'))}, expected "
                                   f"{s.expect['shard_index']} (its place in dataset.json)")
    if any(k in s.f for k in CORRUPTION_DATASETS) or "corruption_names" in a:
        for key in CORRUPTION_ATTRS:
            if key not in a:
                yield f"attr {key}", "missing (required in a corrupted shard)"


@_rule("values", "pose")
def _pose(s: ShardView) -> Iterator[tuple[str, str]]:
    pose = s["pose"]
    if not np.isfinite(pose).all():
        yield "pose", f"{int((~np.isfinite(pose)).sum())} NaN/inf value(s)"
        return
    if not pose.size:
        return
    R = pose[..., :3, :3]
    gram = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    bad = (gram > ROTATION_TOL) | (det > ROTATION_TOL)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        yield "pose", (f"{int(bad.sum())} of {bad.size} rotation(s) not orthonormal with det "
                       f"+1 (first: frame {first[0]}, camera {first[1]}, |R^T R - I| = "
                       f"{gram[first]:.2g}, det = {np.linalg.det(R[first]):.6g})")
    if not (pose[..., 3, :] == (0.0, 0.0, 0.0, 1.0)).all():
        yield "pose", "last row is not (0, 0, 0, 1)"


@_rule("values", "K")
def _intrinsics(s: ShardView) -> Iterator[tuple[str, str]]:
    K = s["K"]
    if not np.isfinite(K).all():
        yield "K", "NaN/inf value(s)"
        return
    if not ((K[:, 0, 0] > 0) & (K[:, 1, 1] > 0)).all():
        yield "K", "a focal length fx or fy <= 0"
        return
    if not (K[:, 2] == (0, 0, 1)).all():
        yield "K", "a last row other than (0, 0, 1)"
    fovy = s.attrs.get("fovy_deg")
    if isinstance(fovy, (int, float)) and not isinstance(fovy, bool) and 0 < fovy < 180:
        expected = intrinsics(float(fovy), s.height, s.width)
        off = [i for i in range(len(K)) if not np.allclose(K[i], expected,
                                                           rtol=INTRINSICS_RTOL, atol=1e-9)]
        if off:
            yield "K", (f"camera(s) {off} differ from the pinhole of fovy_deg {fovy} at "
                        f"{s.height} x {s.width} (fx = fy = {expected[0, 0]:.4f}, "
                        f"cx = {expected[0, 2]}, cy = {expected[1, 2]})")


@_rule("values")
def _lens(s: ShardView) -> Iterator[tuple[str, str]]:
    """Attr ``lens`` and dataset ``distortion``: the model is one simgen knows, and its
    coefficients are there (one finite row of the model's length per camera) exactly where it
    is not the pinhole (docs/lens.md)."""
    model = s.attrs.get("lens", "pinhole")
    d = s.f.get("distortion")
    if model not in LENSES:
        yield "attr lens", f"{shown(model)}, expected one of: {', '.join(LENSES)}"
        return
    if model == "pinhole":
        if d is not None:
            yield "distortion", "present, but attr lens is pinhole (a pinhole has none)"
        return
    if not isinstance(d, h5py.Dataset):
        yield "distortion", f"missing dataset (attr lens is {model}, whose coefficients it holds)"
        return
    width = max(COEFFICIENTS[model])
    if d.dtype != FIELD["distortion"].dtype or d.shape != (s.cameras, width):
        yield "distortion", (f"{d.dtype} {d.shape}, expected float64 ({s.cameras}, {width}) "
                             f"(a row of {COEFFICIENT_NAMES[model]} per camera for {model})")
        return
    if not np.isfinite(d[()]).all():
        yield "distortion", "NaN/inf value(s)"
    elif s.attrs.get("schema_version", 0) < LENS_SCHEMA_VERSION:
        yield "attr schema_version", (f"{shown(s.attrs.get('schema_version'))}, a {model} "
                                      f"lens needs schema_version {LENS_SCHEMA_VERSION}")


@_rule("values", "time")
def _time(s: ShardView) -> Iterator[tuple[str, str]]:
    time = s["time"]
    if not np.isfinite(time).all():
        yield "time", "NaN/inf value(s)"
    elif (np.diff(time) < 0).any():
        yield "time", "decreases between frames"


@_rule("values", "frame")
def _frame(s: ShardView) -> Iterator[tuple[str, str]]:
    frame = s["frame"]
    if len(frame):
        first = s.expect.get("first_frame", int(frame[0]))
        if not np.array_equal(frame, np.arange(first, first + len(frame))):
            yield "frame", (f"{frame[:4].tolist()}..., expected consecutive global indices "
                            f"from {first}")


@_rule("values", *CORRUPTION_DATASETS[:3])
def _corruption(s: ShardView) -> Iterator[tuple[str, str]]:
    noisy, kind, sev = (s[k] for k in CORRUPTION_DATASETS[:3])
    names = s.attrs.get("corruption_names")
    if isinstance(names, list):
        yield from _count("corruption", int((kind >= len(names)).sum()),
                          f"index(es) >= {len(names)} (the number of corruption_names)")
    yield from _count("severity", int((sev > MAX_SEVERITY).sum()), f"value(s) > {MAX_SEVERITY}")
    yield from _count("severity", int((noisy & (sev == 0)).sum()),
                      "noisy camera-frame(s) with severity 0 (expected 1..5)")
    yield from _count("severity", int((~noisy & (sev != 0)).sum()),
                      "clean camera-frame(s) with severity != 0")
    yield from _count("corruption", int((~noisy & (kind != 0)).sum()),
                      "clean camera-frame(s) with a corruption index != 0 (\"none\")")
    if s.has("available"):
        available = s["available"]
        if available.shape == noisy.shape:
            yield from _count("available", int((~available & ~noisy).sum()),
                              "unavailable camera-frame(s) not flagged noisy (a dropout is a "
                              "corruption: noisy True, corruption \"dropout\")")
            if isinstance(names, list) and "dropout" in names:
                dropout = names.index("dropout")
                yield from _count("available", int((~available & (kind != dropout)).sum()),
                                  "unavailable camera-frame(s) whose corruption is not dropout")
                yield from _count("available", int((available & (kind == dropout)).sum()),
                                  "dropout camera-frame(s) flagged available")


@_rule("values", "object_id", "object_class")
def _objects_table(s: ShardView) -> Iterator[tuple[str, str]]:
    ids, classes = s["object_id"].astype(np.int64), s["object_class"].astype(np.int64)
    if ids.ndim != 1 or classes.shape != ids.shape:
        yield "object_class", "not one class per object_id"
        return
    yield from _count("object_id", len(ids) - len(np.unique(ids)), "repeated id(s)")
    yield from _count("object_id", int((ids == 0).sum()), "id(s) 0 (0 means no object)")
    num_classes = len(s.class_names)
    yield from _count("object_class", int((classes >= num_classes).sum()),
                      f"class(es) >= {num_classes} (the number of class_names)")
    thing = s.attrs.get("thing_classes")
    if isinstance(thing, list) and thing:
        idx = [s.class_names.index(c) for c in thing if c in s.class_names]
        yield from _count("object_class", int((~np.isin(classes, idx)).sum()),
                          "object(s) of a class not in attr thing_classes")


@_rule("values", "object_name")
def _object_names(s: ShardView) -> Iterator[tuple[str, str]]:
    if any(max(n, default=0) > 127 for n in map(bytes, np.atleast_1d(s["object_name"]))):
        yield "object_name", "non-ASCII name(s) (the schema stores ASCII)"


@_rule("values", "object_box")
def _object_box(s: ShardView) -> Iterator[tuple[str, str]]:
    box = s["object_box"]
    finite = np.isfinite(box)
    yield from _count("object_box", int((~finite).sum()), "NaN/inf value(s)")
    if box.ndim and box.shape[-1] >= 6:
        yield from _count("object_box", int((np.where(finite, box, 1)[..., 3:6] <= 0).sum()),
                          "size(s) <= 0")


@_rule("values", "box_id", "object_id")
def _box_ids(s: ShardView) -> Iterator[tuple[str, str]]:
    unknown = ~np.isin(s["box_id"].astype(np.int64), s["object_id"].astype(np.int64))
    yield from _count("box_id", int(unknown.sum()), "id(s) not in object_id")


@_rule("values", "box_frame", "box_camera", "box_xyxy", "box_pixels", "box_truncation",
       "box_visibility")
def _boxes(s: ShardView) -> Iterator[tuple[str, str]]:
    yield from _count("box_frame", int((s["box_frame"] >= s.frames).sum()),
                      f"frame(s) >= {s.frames} (the shard's frames)")
    yield from _count("box_camera", int((s["box_camera"] >= s.cameras).sum()),
                      f"camera(s) >= {s.cameras}")
    xyxy = s["box_xyxy"]
    finite = np.isfinite(xyxy).all(axis=-1)
    yield from _count("box_xyxy", int((~np.isfinite(xyxy)).sum()), "NaN/inf value(s)")
    x0, y0, x1, y1 = xyxy[finite].T
    yield from _count("box_xyxy", int(((x0 < 0) | (y0 < 0) | (x1 > s.width)
                                       | (y1 > s.height)).sum()),
                      f"box(es) outside the {s.width} x {s.height} image")
    yield from _count("box_xyxy", int(((x1 <= x0) | (y1 <= y0)).sum()), "empty box(es)")
    yield from _count("box_pixels", int((s["box_pixels"] <= 0).sum()), "box(es) of no pixel")
    for name in ("box_truncation", "box_visibility"):
        v = s[name]
        yield from _count(name, int(((v < 0) | (v > 1) | ~np.isfinite(v)).sum()),
                          "value(s) outside [0, 1]")


def value_problems(s: ShardView) -> list[tuple[str, str]]:
    """Every problem the values tier (:data:`RULES`) finds in one shard.

    Each rule runs when the datasets it needs are there (their presence and shapes are the
    structure tier's); a read error is the shard's damage, named.

    Returns:
        ``(field, message)`` pairs.
    """
    problems: list[tuple[str, str]] = []
    for r in RULES:
        if r.tier != "values" or not s.has(*r.needs):
            continue
        try:
            problems += list(r.check(s))
        except (OSError, RuntimeError) as e:
            problems.append((r.needs[0] if r.needs else "attrs",
                             f"cannot be read ({_first_line(e)}); the file is damaged"))
    return problems


def labels_problem(first: tuple[str, bool], name: str, labelled: bool) -> str | None:
    """Why shard ``name`` does not belong beside the dataset's first shard (None: it does):
    a dataset is labelled with ``--instances`` throughout or not at all (readers take the
    first shard's word for every frame).

    Args:
        first: the first shard's file name and whether it holds instance labels.
        name: this shard's file name.
        labelled: whether this one does.
    """
    if labelled == first[1]:
        return None
    this, other = ("holds", "does not") if labelled else ("holds no", "does")
    return (f"{this} instance labels but {first[0]} {other}: a dataset mixes labelled "
            "(--instances) and unlabelled shards")


def shape_problems(f: h5py.File, frames: int, n: int, h: int, w: int,
                   attrs: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The structure tier's shapes: every dataset of the schema (and the optional ones that
    are there) with the dtype and shape ``(F, N, H, W, ...)`` implies."""
    corrupted = any(k in f for k in CORRUPTION_DATASETS) or "corruption_names" in attrs
    instances = bool(attrs.get("instances")) or any(k in f for k in INSTANCE_DATASETS)
    objects, boxes = (f[k].shape[0] if isinstance(f.get(k), h5py.Dataset) and f[k].ndim
                      else None for k in ("object_id", "box_id"))
    spec = expected_shapes(frames, n, h, w, corrupted, instances, objects, boxes)
    for optional in ("rgb_clean", "available"):
        if optional in f:
            spec[optional] = (FIELD[optional].dtype, FIELD[optional].shape(frames, n, h, w))
    problems = []
    for name, (dtype, shape) in spec.items():
        if name not in f:
            problems.append((name, "missing dataset" + (" (required in a corrupted shard)"
                                                        if name in CORRUPTION_DATASETS else "")))
            continue
        d = f[name]
        if not isinstance(d, h5py.Dataset):
            problems.append((name, "is a group, expected a dataset"))
            continue
        if d.dtype != np.dtype(dtype) or len(d.shape) != len(shape):
            problems.append((name, f"dtype {d.dtype}, expected {np.dtype(dtype)}"))
        elif None not in shape and d.shape != shape:
            problems.append((name, f"shape {d.shape}, expected {shape} (F, N, H, W from the "
                                   "attrs, K rows of object_id, M of box_id)"))
    return problems


# ---------------------------------------------------------------------------------------------
# Pixels: checked by each reader on every frame it reads, and by simgen info on all


def object_classes(f: h5py.File) -> np.ndarray | None:
    """A lookup of a shard's instance ids to their classes (-1: no such object), or None for
    a shard without instance labels: what :func:`pixel_counts` checks ``instance`` against."""
    if not all(isinstance(f.get(k), h5py.Dataset) for k in ("object_id", "object_class")):
        return None
    lut = np.full(65536, -1, np.int64)
    lut[f["object_id"][()].astype(np.int64) % 65536] = f["object_class"][()]
    return lut


def pixel_counts(seg: np.ndarray | None, depth: np.ndarray | None, num_classes: int,
                 instance: np.ndarray | None = None, lut: np.ndarray | None = None,
                 ) -> list[tuple[str, int, str]]:
    """The pixels tier: every per-pixel problem of one frame (or camera image).

    Args:
        seg: (..., H, W) uint8 class indices, or None.
        depth: (..., H, W) float32 metres, or None.
        num_classes: the length of ``class_names``.
        instance: (..., H, W) uint16 ids, or None.
        lut: :func:`object_classes` of the shard (needed to check ``instance``).

    Returns:
        ``(field, count, what)`` for each check, counts possibly 0.
    """
    out: list[tuple[str, int, str]] = []
    if depth is not None:
        finite = np.isfinite(depth)
        out.append(("depth", int(depth.size - np.count_nonzero(finite)), "NaN/inf pixel(s)"))
        out.append(("depth", int(np.count_nonzero(depth < 0)), "negative pixel(s)"))
    if seg is not None:
        out.append(("seg", int(np.count_nonzero(seg >= num_classes)),
                    f"pixel(s) with a class index >= {num_classes} (the number of "
                    "class_names)"))
        if depth is not None:
            out.append(("depth", int(np.count_nonzero((seg == SKY) & (depth != 0))),
                        "sky pixel(s) with depth != 0 (sky must be 0 = invalid)"))
    if instance is not None and lut is not None:
        labelled = instance > 0
        cls = lut[instance[labelled]]
        out.append(("instance", int(np.count_nonzero(cls < 0)),
                    "pixel(s) whose id is not in object_id"))
        if seg is not None:
            out.append(("instance", int(np.count_nonzero((cls >= 0) & (cls != seg[labelled]))),
                        "pixel(s) whose object's class differs from seg"))
    return out


def check_labels(seg: np.ndarray | None, depth: np.ndarray | None, num_classes: int,
                 instance: np.ndarray | None = None, lut: np.ndarray | None = None,
                 ) -> str | None:
    """The first per-pixel problem of what a reader read (None: nothing): the pixels tier
    (:func:`pixel_counts`) as one line, e.g. ``seg holds 16 pixel(s) with a class index >=
    11``."""
    for name, count, what in pixel_counts(seg, depth, num_classes, instance, lut):
        if count:
            highest = f", the highest {int(seg.max())}" if name == "seg" else ""
            return f"{name} holds {count} {what}{highest}"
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
