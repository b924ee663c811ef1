"""The full audit of a dataset or shard: what ``simgen info`` reports.

The quick gate (:mod:`simgen.core.checks.gate`) is what every reader runs before it reads; this
audit reads every value. It reports a summary and every problem.

The summary: formation, frames, cameras, image size, bytes, classes with their pixel shares,
and what corruption (if any) the data went through.

The validation checks everything the schema (docs/schema.md, version 2) promises, reading the shards
one camera image at a time:

- ``dataset.json``: its keys, the listed shards exist, their frame counts, their sha256, the
  total, and that its formation/seed/cameras/size/classes agree with every shard's attrs;
- every shard: the required root attributes; each dataset present with its dtype and shape
  ``(F, N, H, W, ...)``; the corruption datasets and attrs together or not at all;
- contents: no NaN or infinity anywhere; pose rotations orthonormal with determinant +1 and last
  row (0, 0, 0, 1); K the pinhole of ``fovy_deg``; depth >= 0 and exactly 0 on sky pixels;
  class indices below the number of classes; times non-decreasing, global frame indices
  consecutive across shards; corruption indices and severities in range and consistent with
  ``noisy``; every compressed chunk readable.

Each problem is one line, ``FILE: FIELD: what is wrong``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from simgen.core.checks.rules import (
    ShardView,
    entry_problem,
    labels_problem,
    load_manifest_text,
    manifest_problems,
    object_classes,
    pixel_counts,
    shape_problems,
    structure_problems,
    value_problems,
)
from simgen.core.conventions import CLASS_NAMES
from simgen.core.errors import DatasetError
from simgen.core.schema import (
    CORRUPTION_DATASETS,
    FIELD,
    INSTANCE_DATASETS,
    READABLE_VERSIONS,
    SCHEMA_VERSION,
    SHARED_KEYS,
)
from simgen.core.shards import (
    DATASET_JSON,
    SHARD_GLOB,
    read_attrs,
    read_dataset_json,
    sha256_file,
    shard_array_sha256s,
    shard_paths,
)

#: |R^T R - I| and |det R - 1| above this are not rotations (float64 poses from MuJoCo's
#: float64 frames are orthonormal to ~1e-12; 1e-6 leaves room for any careful arithmetic).
ROTATION_TOL = 1e-6
#: Relative tolerance of K against ``intrinsics(fovy_deg, H, W)``.
INTRINSICS_RTOL = 1e-6
#: Severity of a perturbed camera is 1..5 (imagecorruptions' scale), 0 = none.
MAX_SEVERITY = 5


@dataclass(frozen=True)
class Problem:
    """One way a dataset departs from the schema.

    Attributes:
        file: the file at fault (``dataset.json`` or a shard's path).
        field: the dataset, attribute or key at fault.
        message: what is wrong, with the expected value.
    """

    file: str
    field: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.message}"


@dataclass
class Report:
    """What :func:`inspect` found.

    Attributes:
        path: the dataset directory or shard inspected.
        summary: formation, frames, cameras, size, classes, corruption (JSON-ready).
        problems: every schema violation found, in file order.
    """

    path: Path
    summary: dict[str, Any] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    @property
    def valid(self) -> bool:
        """True when no problem was found."""
        return not self.problems

    def format(self) -> str:
        """The summary and the problems as text, one problem per line."""
        s = self.summary
        lines = [f"{self.path}: {s.get('kind', 'simgen data')}, schema_version "
                 f"{s.get('schema_version', '?')}"]

        def row(name: str, text: str) -> None:
            lines.append(f"  {name:<11} {text}")

        row("formation", f"{s.get('formation', '?')} (seed {s.get('seed', '?')})")
        per_shard = ", ".join("?" if n is None else str(n) for n in s.get("frames_per_shard", []))
        row("frames", f"{s.get('frames', '?')} in {s.get('shards', '?')} shard(s) ({per_shard})")
        row("cameras", f"{s.get('num_cameras', '?')}, {s.get('height', '?')} x "
                       f"{s.get('width', '?')} px, fovy {s.get('fovy_deg', '?')} deg")
        if "lens" in s:
            row("lens", s["lens"])
        row("size", f"{s.get('bytes', 0) / 1e6:.1f} MB on disk")
        shares = s.get("class_shares", {})
        if shares:
            row("classes", ", ".join(f"{name} {100 * share:.1f}%"
                                     for name, share in sorted(shares.items(),
                                                               key=lambda kv: -kv[1])))
        c = s.get("corruption")
        if c:
            counts = ", ".join(f"{k} {v}" for k, v in c["camera_frames"].items())
            sev = ", ".join(f"s{k}: {v}" for k, v in c["severity"].items())
            source = c.get("source")
            if isinstance(source, dict):  # a shard's attr: the clean shard's file and sha256
                source = source.get("file", source)
            row("corruption", f"{c.get('noisy_cameras', '?')} noisy camera(s), mode "
                              f"{c.get('corruption_mode', '?')}, from {source}")
            row("", f"perturbed camera-frames: {counts or 'none'}; severity {sev or 'none'}")
        else:
            row("corruption", "none (clean data)")
        inst = s.get("instances")
        if inst:
            row("instances", f"{inst['boxes']} 2-D boxes of {inst['objects']} object rows "
                             f"(classes {', '.join(inst['classes']) or 'none'})")
        elif s.get("schema_version", SCHEMA_VERSION) >= 2:
            row("instances", "none (render with --instances for instance labels and boxes)")
        for note in s.get("notes", []):
            row("note", note)
        if self.valid:
            lines.append("valid: every schema check passed")
        else:
            lines.append(f"INVALID: {len(self.problems)} problem(s):")
            lines += [str(p) for p in self.problems]
        return "\n".join(lines)


def _versions() -> str:
    return " and ".join(map(str, READABLE_VERSIONS))


# ---------------------------------------------------------------------------------------------
# One shard


class _ShardChecker:
    """Checks one shard, adding problems and statistics to a report.

    Args:
        path: the shard.
        report: where problems go.
        expect: what dataset.json says (``frames``, ``sha256``, ``shard_index``,
            ``first_frame``, and the SHARED_KEYS); empty for a lone shard.
    """

    def __init__(self, path: Path, report: Report, expect: dict[str, Any]) -> None:
        self.path, self.report, self.expect = path, report, expect
        self.name = str(path)
        self.attrs: dict[str, Any] = {}
        self.frames: int | None = None
        self.class_counts = np.zeros(256, dtype=np.int64)
        self.corruption_counts: dict[int, int] = {}
        self.severity_counts: dict[int, int] = {}
        self.instances = False
        self.objects = self.boxes = 0
        self.instance_classes: dict[str, bool] = {}

    def problem(self, field_name: str, message: str) -> None:
        self.report.problems.append(Problem(self.name, field_name, message))

    def run(self) -> None:
        expected_sha = self.expect.get("sha256")
        if expected_sha is not None:
            actual = sha256_file(self.path)
            if actual != expected_sha:
                self.problem("sha256", f"{actual[:16]}... differs from dataset.json's "
                                       f"{str(expected_sha)[:16]}... (the file was changed "
                                       "after it was written)")
        if not h5py.is_hdf5(self.path):
            self.problem("file", "not an HDF5 file (truncated or overwritten?)")
            return
        try:
            f = h5py.File(self.path, "r")
        except OSError as e:
            self.problem("file", f"cannot be opened ({e}); truncated? render it again")
            return
        with f:
            # Nothing is read from a shard whose structure reaches outside it or whose sizes
            # its file cannot back (simgen.core.checks.rules).
            unsafe = structure_problems(f, self.path.stat().st_size)
            for name, what in unsafe:
                self.problem(name, what)
            if unsafe:
                return
            self.check_attrs(f)
            dims = self.check_datasets(f)
            if dims is not None:
                self.check_contents(f, *dims)

    # -- attributes, datasets, values: the rules every reader's gate runs -----------------------

    def check_attrs(self, f: h5py.File) -> None:
        try:
            self.attrs = attrs = read_attrs(f)
        except (OSError, RuntimeError, UnicodeDecodeError) as e:
            self.problem("attrs", f"cannot be read ({e})")
            return
        for key in SHARED_KEYS:
            if key in self.expect and key in attrs and attrs[key] != self.expect[key]:
                self.problem(f"attr {key}",
                             f"{attrs[key]!r} but dataset.json says {self.expect[key]!r}")

    def check_datasets(self, f: h5py.File) -> tuple[int, int, int, int] | None:
        """Dtypes and shapes (:func:`~simgen.core.checks.rules.shape_problems`); returns
        (F, N, H, W) when the contents can be checked."""
        a = self.attrs
        n, h, w = a.get("num_cameras"), a.get("height"), a.get("width")
        frames = None
        for name in ("frame", "time", "pose", "rgb"):
            if name in f and isinstance(f[name], h5py.Dataset) and f[name].ndim >= 1:
                frames = int(f[name].shape[0])
                break
        if frames is None:
            self.problem("frames", "no dataset tells the number of frames")
            return None
        self.frames = frames
        if "frames" in self.expect and frames != self.expect["frames"]:
            self.problem("frames", f"{frames} but dataset.json says {self.expect['frames']}")
        self.instances = bool(a.get("instances")) or any(k in f for k in INSTANCE_DATASETS)
        if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0
                   for v in (n, h, w)):
            return None
        problems = shape_problems(f, frames, n, h, w, a)
        for name, what in problems:
            self.problem(name, what)
        return None if problems else (frames, n, h, w)

    def _read(self, f: h5py.File, name: str, index: Any = ()) -> np.ndarray | None:
        try:
            return f[name][index]
        except (OSError, RuntimeError, ValueError) as e:
            where = f" at {index}" if index != () else ""
            self.problem(name, f"cannot be read{where} ({e}); the file is damaged")
            return None

    def check_contents(self, f: h5py.File, frames: int, n: int, h: int, w: int) -> None:
        view = ShardView(f, self.attrs, frames, n, h, w, self.expect)
        for name, what in value_problems(view):
            self.problem(name, what)
        self.check_images(f, frames)
        if "noisy" in f:
            self.count_corruption(f)
        if self.instances and "object_id" in f and "box_id" in f:
            self.objects, self.boxes = int(f["object_id"].shape[0]), int(f["box_id"].shape[0])

    def check_images(self, f: h5py.File, frames: int) -> None:
        """The pixels tier (:func:`~simgen.core.checks.rules.pixel_counts`) on every frame,
        counted over the shard, and every image chunk read."""
        names = list(self.attrs.get("class_names") or CLASS_NAMES)
        lut = object_classes(f) if self.instances else None
        counts: dict[tuple[str, str], int] = {}
        readable = {name: True for name in ("rgb", "rgb_clean", "depth", "seg", "instance")
                    if name in f}
        for k in range(frames):
            for name in ("rgb", "rgb_clean"):
                if readable.get(name) and self._read(f, name, k) is None:
                    readable[name] = False
            got = {}
            for name in ("depth", "seg", "instance"):
                got[name] = self._read(f, name, k) if readable.get(name) else None
                readable[name] = readable.get(name, False) and got[name] is not None
            seg, inst = got["seg"], got["instance"]
            if seg is not None:
                self.class_counts += np.bincount(seg.ravel(), minlength=256)
            if inst is not None and lut is not None:
                cls = lut[inst[inst > 0]]
                for c in np.unique(cls[cls >= 0]).tolist():
                    self.instance_classes[names[c] if c < len(names) else str(c)] = True
            for name, count, what in pixel_counts(seg, got["depth"], len(names), inst, lut):
                counts[name, what] = counts.get((name, what), 0) + count
        for (name, what), count in counts.items():
            self._count(name, count, what)

    def _count(self, name: str, count: int, what: str) -> None:
        if count:
            self.problem(name, f"{count} {what}")

    def count_corruption(self, f: h5py.File) -> None:
        """The summary's perturbed camera-frames per corruption and severity (their checks
        are the values rules')."""
        noisy, kind, sev = (self._read(f, k) for k in CORRUPTION_DATASETS)
        if noisy is None or kind is None or sev is None:
            return
        for k, count in zip(*np.unique(kind[noisy], return_counts=True), strict=True):
            self.corruption_counts[int(k)] = self.corruption_counts.get(int(k), 0) + int(count)
        for s, count in zip(*np.unique(sev[noisy], return_counts=True), strict=True):
            self.severity_counts[int(s)] = self.severity_counts.get(int(s), 0) + int(count)


# ---------------------------------------------------------------------------------------------
# A dataset


def _dataset_json(directory: Path, report: Report) -> dict | None:
    """dataset.json's contents, or None (with a problem) when it is unusable.

    Raises:
        DatasetError: when ``directory`` has no dataset.json at all (not a dataset).
    """
    path = directory / DATASET_JSON
    if not path.is_file():
        read_dataset_json(directory)  # raises with the standard message and hint
    name = str(path)
    try:
        meta = load_manifest_text(path)
    except OSError as e:
        raise DatasetError(f"{path}: cannot be read ({e.strerror})") from None
    except ValueError as e:
        report.problems.append(Problem(name, "file", str(e)))
        return None
    problems = manifest_problems(directory, meta)
    report.problems += [Problem(name, key, what) for key, what in problems]
    if not isinstance(meta, dict):
        return None
    bad = {key for key, _ in problems}
    if "shards" in bad or "shards" not in meta or any(k.startswith("shards[") for k in bad):
        return None  # the shards are not named safely: none is opened
    return meta


def inspect(path: str | os.PathLike) -> Report:
    """Summarise and validate a dataset directory or one shard.

    Args:
        path: a dataset directory (with dataset.json) or a ``shard-*.h5`` file.

    Returns:
        The :class:`Report`; ``report.valid`` tells whether the schema holds.

    Raises:
        DatasetError: ``path`` is not a dataset or shard at all.
    """
    path = Path(path)
    report = Report(path)
    if path.is_file():
        if not h5py.is_hdf5(path):
            raise DatasetError(f"{path}: not an HDF5 shard (expected a shard-*.h5 file or a "
                               "dataset directory)")
        meta, entries = None, [{"file": path.name}]
        directory = path.parent
        report.summary["kind"] = "simgen shard"
    elif path.is_dir():
        meta = _dataset_json(path, report)
        directory = path
        if meta is None:  # unusable dataset.json: check whatever shards are there
            entries = [{"file": p.name} for p in sorted(path.glob(SHARD_GLOB))
                       if entry_problem(path, p.name) is None]
        else:
            entries = meta["shards"]
        report.summary["kind"] = "simgen dataset"
    else:
        raise DatasetError(f"{path}: no such dataset directory or shard file")

    checkers: list[_ShardChecker] = []
    first_frame = 0
    for index, entry in enumerate(entries):
        shard = directory / entry["file"]
        expect: dict[str, Any] = {}
        if meta is not None:
            expect = {k: meta[k] for k in SHARED_KEYS if k in meta}
            expect.update(frames=int(entry["frames"]), sha256=entry["sha256"],
                          shard_index=index, first_frame=first_frame)
            first_frame += int(entry["frames"])
        if not shard.is_file():
            report.problems.append(Problem(str(shard), "file", "listed in dataset.json but "
                                                               "missing"))
            continue
        checker = _ShardChecker(shard, report, expect)
        checker.run()
        checkers.append(checker)
        if checker.frames is not None:  # a dataset is labelled throughout or not at all
            first = next(c for c in checkers if c.frames is not None)
            why = labels_problem((first.path.name, first.instances), shard.name,
                                 checker.instances)
            if why is not None:
                checker.problem("instances", why)
    if meta is not None:
        listed = {e["file"] for e in entries}
        extra = sorted(p.name for p in directory.glob(SHARD_GLOB) if p.name not in listed)
        if extra:
            report.summary["notes"] = [f"shard(s) not listed in dataset.json, ignored by "
                                       f"readers: {', '.join(extra)}"]
    _summarise(report, meta, checkers, [directory / e["file"] for e in entries])
    return report


def _lens_summary(attrs: dict, files: list[Path]) -> str:
    """``pinhole``, or the model and its coefficients as OpenCV takes them
    (``brown-conrady k1 k2 p1 p2 k3 = -0.105 0.065 0.0004 -0.0003 -0.015``), from the first
    shard (its problems are the lens rule's, :mod:`simgen.core.checks.rules`)."""
    from simgen.core.lens import COEFFICIENT_NAMES

    model = attrs.get("lens", "pinhole")
    if model == "pinhole" or model not in COEFFICIENT_NAMES or not files:
        return str(model)
    try:
        with h5py.File(files[0], "r") as f:
            row = np.asarray(f["distortion"][0], np.float64)
    except (OSError, KeyError, TypeError, ValueError, IndexError):
        return f"{model} (coefficients unreadable)"
    names = COEFFICIENT_NAMES[model].replace("[", "").replace("]", "")
    return f"{model} {names} = {' '.join(f'{c:.6g}' for c in row)}"


def _summarise(report: Report, meta: dict | None, checkers: list[_ShardChecker],
               files: list[Path]) -> None:
    """Fill ``report.summary`` from dataset.json (if any) and the shards' attrs and counts."""
    attrs = next((c.attrs for c in checkers if c.attrs), {})
    source = meta if meta is not None else attrs
    s = report.summary
    for key in ("schema_version", "formation", "seed", "num_cameras", "height", "width"):
        s[key] = source.get(key, attrs.get(key))
    s["fovy_deg"] = attrs.get("fovy_deg")
    s["lens"] = _lens_summary(attrs, files)
    s["shards"] = len(files)
    s["frames_per_shard"] = [c.frames for c in checkers]
    s["frames"] = (meta.get("frames") if meta is not None
                   else sum(c.frames or 0 for c in checkers))
    s["bytes"] = sum(p.stat().st_size for p in files if p.is_file())
    counts = sum((c.class_counts for c in checkers), np.zeros(256, dtype=np.int64))
    names = list(attrs.get("class_names") or CLASS_NAMES)
    total = counts.sum()
    if total:
        s["class_shares"] = {(names[k] if k < len(names) else f"class {k}"):
                             float(counts[k] / total) for k in np.flatnonzero(counts)}
    if any(c.instances for c in checkers):
        classes: dict[str, bool] = {}
        for c in checkers:
            classes.update(c.instance_classes)
        s["instances"] = {"objects": sum(c.objects for c in checkers),
                          "boxes": sum(c.boxes for c in checkers), "classes": sorted(classes)}
    if "noisy_cameras" in source or "corruption_names" in attrs:
        corruption_names = attrs.get("corruption_names") or []
        per_kind: dict[str, int] = {}
        per_severity: dict[int, int] = {}
        for c in checkers:
            for k, count in c.corruption_counts.items():
                name = corruption_names[k] if k < len(corruption_names) else f"corruption {k}"
                per_kind[name] = per_kind.get(name, 0) + count
            for sev, count in c.severity_counts.items():
                per_severity[sev] = per_severity.get(sev, 0) + count
        s["corruption"] = {
            "noisy_cameras": source.get("noisy_cameras", attrs.get("noisy_cameras")),
            "corruption_mode": source.get("corruption_mode", attrs.get("corruption_mode")),
            "source": source.get("source", attrs.get("source")),
            "camera_frames": dict(sorted(per_kind.items())),
            "severity": dict(sorted(per_severity.items())),
        }


# ---------------------------------------------------------------------------------------------
# Two datasets array by array (``simgen info --compare A B``)

#: Datasets whose PSNR (peak 255) a comparison reports.
PSNR_ARRAYS: tuple[str, ...] = ("rgb", "rgb_clean")


@dataclass
class ArrayDifference:
    """How one dataset name differs between two datasets, over the shards both hold.

    Attributes:
        name: the dataset (``rgb``, ``depth``, ...).
        shards: shards compared that hold it on both sides.
        differing_shards: of those, shards whose bytes differ (sha256 of the C-order bytes).
        values: values compared (only shards whose hashes differ are read).
        differing: values that differ (NaN equals NaN).
        max_abs: the largest absolute difference (None: not numeric, or nothing differs).
        squared: sum of squared differences (for the PSNR).
        total_values: values of the shards compared, read or not (the share's denominator).
        note: why values could not be compared (only on one side, another shape).
    """

    name: str
    shards: int = 0
    differing_shards: int = 0
    values: int = 0
    differing: int = 0
    max_abs: float | None = None
    squared: float = 0.0
    total_values: int = 0
    note: str | None = None

    @property
    def same(self) -> bool:
        return self.differing_shards == 0 and self.note is None

    @property
    def share(self) -> float:
        """Share of all the compared values that differ."""
        return self.differing / self.total_values if self.total_values else 0.0

    @property
    def psnr(self) -> float | None:
        """PSNR in dB with peak 255 over every compared value (``rgb`` only; inf: same)."""
        if self.name not in PSNR_ARRAYS or not self.total_values:
            return None
        mse = self.squared / self.total_values
        return float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))

    def to_json(self) -> dict[str, Any]:
        psnr = self.psnr
        return {"same": self.same, "shards": self.shards,
                "differing_shards": self.differing_shards, "differing_values": self.differing,
                "share": self.share, "max_abs_difference": self.max_abs,
                "psnr_db": None if psnr is None or psnr == float("inf") else psnr,
                "note": self.note}


@dataclass
class Comparison:
    """What :func:`compare` found: per dataset name, how ``a`` and ``b`` differ."""

    a: Path
    b: Path
    arrays: dict[str, ArrayDifference] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def same(self) -> bool:
        """True when every array of every shard both hold has the same bytes."""
        return all(d.same for d in self.arrays.values()) and not self.notes

    def to_json(self) -> dict[str, Any]:
        return {"a": str(self.a), "b": str(self.b), "same": self.same,
                "arrays": {k: d.to_json() for k, d in self.arrays.items()},
                "notes": self.notes}

    def format(self) -> str:
        lines = [f"A {self.a}", f"B {self.b}",
                 f"  {'array':<15}{'shards':>9}  {'differing values':>22}  {'max |A-B|':>10}"
                 f"  {'PSNR':>8}"]
        for d in self.arrays.values():
            if d.note is not None:
                lines.append(f"  {d.name:<15}{'':>9}  {d.note}")
                continue
            shards = f"{d.differing_shards}/{d.shards}"
            if d.same:
                lines.append(f"  {d.name:<15}{shards:>9}  {'same bytes':>22}")
                continue
            values = f"{d.differing} ({100 * d.share:.4g}%)"
            big = "-" if d.max_abs is None else f"{d.max_abs:.4g}"
            psnr = d.psnr
            db = "" if psnr is None else f"{psnr:.2f} dB"
            lines.append(f"  {d.name:<15}{shards:>9}  {values:>22}  {big:>10}  {db:>8}")
        lines += [f"  note: {n}" for n in self.notes]
        differ = [d.name for d in self.arrays.values() if not d.same]
        lines.append("same: every array has the same bytes" if self.same else
                     f"DIFFERENT: {', '.join(differ) or 'see the notes'}")
        return "\n".join(lines)


def _shards_of(path: Path) -> tuple[list[Path], dict[str, dict[str, str]]]:
    """A dataset's (or one shard's) shard files, and the ``arrays`` its dataset.json records."""
    if path.is_file():
        return [path], {}
    meta = read_dataset_json(path)
    paths = shard_paths(path)
    return paths, {e["file"]: e["arrays"] for e in meta["shards"]
                   if isinstance(e.get("arrays"), dict)}


def _accumulate(d: ArrayDifference, x: np.ndarray, y: np.ndarray) -> None:
    if x.dtype.kind in "biuf" and y.dtype.kind in "biuf":
        xf, yf = x.astype(np.float64), y.astype(np.float64)
        both_nan = np.isnan(xf) & np.isnan(yf)
        diff = np.where(both_nan, 0.0, np.abs(xf - yf))
        diff = np.where(np.isnan(diff), np.inf, diff)
        n = int(np.count_nonzero(diff))
        if n:
            d.max_abs = max(d.max_abs or 0.0, float(diff.max()))
        d.differing += n
        d.squared += float(np.square(diff[np.isfinite(diff)]).sum())
    else:
        d.differing += int(np.count_nonzero(x != y))


def compare(a: str | os.PathLike, b: str | os.PathLike) -> Comparison:
    """Compare two datasets (or two shards) array by array.

    Shards are paired by file name. Each shard's datasets are compared by the sha256 of their
    C-order bytes (``dataset.json``'s ``arrays``, computed from the file where it is absent);
    only the datasets whose hashes differ are read, a frame at a time, to count the differing
    values, the largest absolute difference and (``rgb``) the PSNR.

    Raises:
        DatasetError: ``a`` or ``b`` is not a dataset or shard.
    """
    out = Comparison(Path(a), Path(b))
    (pa, ha), (pb, hb) = _shards_of(out.a), _shards_of(out.b)
    if out.a.is_file() and out.b.is_file():
        pairs = [(pa[0], pb[0])]
    else:
        by_name = {p.name: p for p in pb}
        pairs = [(p, by_name[p.name]) for p in pa if p.name in by_name]
        only_a = [p.name for p in pa if p.name not in by_name]
        only_b = sorted(set(by_name) - {p.name for p in pa})
        if only_a:
            out.notes.append(f"shard(s) only in A: {', '.join(only_a)}")
        if only_b:
            out.notes.append(f"shard(s) only in B: {', '.join(only_b)}")
    for sa, sb in pairs:
        hash_a = ha.get(sa.name) or shard_array_sha256s(sa)
        hash_b = hb.get(sb.name) or shard_array_sha256s(sb)
        with h5py.File(sa, "r") as fa, h5py.File(sb, "r") as fb:
            for name in sorted(set(hash_a) | set(hash_b)):
                d = out.arrays.setdefault(name, ArrayDifference(name))
                if name not in hash_a or name not in hash_b:
                    d.note = f"only in {'A' if name in hash_a else 'B'} ({sa.name})"
                    continue
                xa, xb = fa[name], fb[name]
                if xa.shape != xb.shape:
                    d.note = f"shape {xa.shape} in A, {xb.shape} in B ({sa.name})"
                    continue
                d.shards += 1
                d.total_values += int(np.prod(xa.shape))
                if hash_a[name] == hash_b[name]:
                    continue
                d.differing_shards += 1
                d.values += int(np.prod(xa.shape))
                if xa.ndim == 0 or xa.size == 0:
                    _accumulate(d, np.asarray(xa[()]), np.asarray(xb[()]))
                else:
                    for i in range(xa.shape[0]):
                        _accumulate(d, xa[i], xb[i])
    order = {f: i for i, f in enumerate(FIELD)}
    out.arrays = dict(sorted(out.arrays.items(), key=lambda kv: order.get(kv[0], len(order))))
    return out
