"""HDF5 shards and ``dataset.json``: the on-disk contract between simgen and its readers.

Schema version 1: the datasets and attributes are declared in :mod:`simgen.core.schema` and
described in ``docs/schema.md``. A dataset is a directory holding ``shard-00000.h5``,
``shard-00001.h5``, ... and ``dataset.json``.

Image datasets are chunked one camera image per chunk, gzip level 1 with shuffle, so a reader
gets one sample without loading the shard.

Writing follows create -> add_frame -> finalize: :class:`ShardWriter` writes under a hidden
temporary name (``.shard-00000.h5.partial``) and renames it only when every frame is in, so an
interrupted run never leaves a file that looks complete. ``dataset.json`` is written last, also
through a temporary name.
"""

from __future__ import annotations

import hashlib
import json
import os
import zlib
from collections.abc import Iterable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from isal import isal_zlib

from simgen.core.checks.rules import load_manifest_text, manifest_problems
from simgen.core.errors import DatasetError
from simgen.core.files import PartialFile, write_json_atomic
from simgen.core.files import sha256_file as sha256_file  # where readers have always found it
from simgen.core.lens import Lens
from simgen.core.schema import (
    FIELD,
    IMAGE_DATASETS,
    LENS_SCHEMA_VERSION,
    READABLE_VERSIONS,
    SCHEMA_VERSION,
    expected_shapes,
)

DATASET_JSON = "dataset.json"
SHARD_GLOB = "shard-*.h5"

#: gzip level 1 + shuffle: depth compresses about 2x, seg about 20x, at little CPU cost.
GZIP_LEVEL = 1
COMPRESSION = {"compression": "gzip", "compression_opts": GZIP_LEVEL, "shuffle": True}
#: Threads that compress image chunks while the caller renders the next camera (zlib releases
#: the GIL, so they run beside MuJoCo's render calls, which hold it).
COMPRESS_THREADS = 2
#: No modification times in the file, so a shard's bytes depend only on its content.
NO_TIMES = {"track_times": False}


def array_sha256(array: np.ndarray) -> str:
    """sha256 of an array's bytes in C order (what ``dataset.json``'s shard ``arrays`` hold):
    the uncompressed values, so chunking and compression settings do not change it."""
    return hashlib.sha256(_c_bytes(array)).hexdigest()


def _c_bytes(array: Any) -> np.ndarray:
    """An array's bytes in C order as a uint8 view, without a copy where it already is
    contiguous (hashlib reads the buffer; ``tobytes`` would copy every image of every frame
    once more)."""
    return np.ascontiguousarray(array).reshape(-1).view(np.uint8)


def shard_array_sha256s(path: str | os.PathLike,
                        skip: Iterable[str] = ()) -> dict[str, str]:
    """name -> sha256 (:func:`array_sha256`) of every dataset of one shard but ``skip``, read
    one frame (first index) at a time (image chunks through :class:`FrameReader`), in name
    order."""
    out: dict[str, str] = {}
    skip = set(skip)
    with h5py.File(path, "r") as f:
        for name in sorted(f):
            dset = f[name]
            if not isinstance(dset, h5py.Dataset) or name in skip:
                continue
            digest = hashlib.sha256()
            if dset.ndim == 0 or dset.size == 0:
                digest.update(_c_bytes(dset[()]))
            else:
                reader = FrameReader(dset)
                for i in range(dset.shape[0]):
                    digest.update(_c_bytes(reader[i]))
            out[name] = digest.hexdigest()
    return out


def shard_name(index: int) -> str:
    """File name of shard ``index``: ``shard-00000.h5``."""
    return f"shard-{index:05d}.h5"


def create_image_dataset(
    f: h5py.File, name: str, num_frames: int, num_cameras: int, height: int, width: int
) -> h5py.Dataset:
    """Create one of the image datasets (``rgb``, ``depth``, ``seg`` or ``rgb_clean``).

    Chunked one camera image per chunk and compressed per :data:`COMPRESSION`.
    """
    field = FIELD[name]
    shape = field.shape(num_frames, num_cameras, height, width)
    chunks = (1, 1, *shape[2:])
    return f.create_dataset(name, shape=shape, dtype=field.dtype, chunks=chunks, **COMPRESSION,
                            **NO_TIMES)


def encode_chunk(array: np.ndarray) -> bytes:
    """One chunk as HDF5's shuffle and deflate filters store it, for ``write_direct_chunk``.

    Shuffle groups the k-th byte of every element together (HDF5's H5Z_FILTER_SHUFFLE: output
    byte ``j * n + i`` is byte ``j`` of element ``i``); deflate is zlib's ``compress2`` at
    :data:`GZIP_LEVEL` with zlib's defaults, as in HDF5's H5Z_FILTER_DEFLATE. A reader decodes
    it with the dataset's ordinary filter pipeline.
    """
    a = np.ascontiguousarray(array)
    raw = a.view(np.uint8).reshape(-1, a.itemsize).T.tobytes() if a.itemsize > 1 else a.tobytes()
    return zlib.compress(raw, GZIP_LEVEL)


def has_standard_image_layout(dset: h5py.Dataset) -> bool:
    """True if ``dset`` is chunked one image per chunk with exactly :data:`COMPRESSION`'s
    filters, so :func:`encode_chunk` output can be written to it raw."""
    return (
        dset.chunks == (1, 1, *dset.shape[2:])
        and dset.compression == "gzip"
        and dset.compression_opts == GZIP_LEVEL
        and bool(dset.shuffle)
        and not dset.fletcher32
        and dset.scaleoffset is None
    )


def _chunk_filters(dset: h5py.Dataset) -> tuple[int, ...] | None:
    """The filter pipeline of an image dataset chunked one camera image per chunk, in the
    order HDF5 applies it on writing, when :class:`FrameReader` can undo it (deflate, after an
    optional shuffle); None otherwise."""
    if dset.chunks != (1, 1, *dset.shape[2:]):
        return None
    plist = dset.id.get_create_plist()
    pipeline = tuple(plist.get_filter(k)[0] for k in range(plist.get_nfilters()))
    known = ((h5py.h5z.FILTER_DEFLATE,), (h5py.h5z.FILTER_SHUFFLE, h5py.h5z.FILTER_DEFLATE))
    return pipeline if pipeline in known else None


def decode_chunk(raw: bytes, dtype: np.dtype, shape: tuple[int, ...], shuffled: bool,
                 out: np.ndarray | None = None) -> np.ndarray:
    """The array of one stored chunk: :func:`encode_chunk` undone (inflate, then unshuffle),
    written into ``out`` (a C-contiguous array of ``shape`` and ``dtype``) when given.

    Inflates with ISA-L (``isal``), 1.5x zlib's speed on image chunks, the same bytes.

    Raises:
        OSError: the chunk does not inflate to ``shape`` (a damaged file), as h5py's own read
            of it raises.
    """
    try:
        data = isal_zlib.decompress(raw)
    except isal_zlib.error as e:
        raise OSError(f"chunk does not inflate: {e}") from None
    dtype = np.dtype(dtype)
    count = int(np.prod(shape))
    if len(data) != count * dtype.itemsize:
        raise OSError(f"chunk inflates to {len(data)} bytes, not {count * dtype.itemsize}")
    src = np.frombuffer(data, np.uint8)
    if out is None:
        out = np.empty(shape, dtype)
    dst = out.reshape(-1).view(np.uint8)
    if shuffled and dtype.itemsize > 1:
        for k in range(dtype.itemsize):  # strided writes: 4.5x a transposed copy's speed
            dst[k::dtype.itemsize] = src[k * count:(k + 1) * count]
    else:
        dst[:] = src
    return out


class FrameReader:
    """``reader[frame]`` is ``dset[frame]``; for an image dataset (every camera of one frame)
    its chunks are read raw and inflated by :func:`decode_chunk`, releasing the GIL while they
    inflate (h5py holds it through a whole read): the same array as h5py's read, in 0.7x its
    time (3.8 -> 2.7 ms a frame of rgb, depth and seg at 128 x 160 x 5 cameras). The filters
    are looked up once, when the reader is made. A dataset of another layout or filters, or a
    chunk stored with a filter skipped or never written, is read through h5py.
    """

    def __init__(self, dset: h5py.Dataset) -> None:
        self.dset = dset
        pipeline = _chunk_filters(dset)
        self._shuffled = None if pipeline is None else h5py.h5z.FILTER_SHUFFLE in pipeline

    def __getitem__(self, frame: int) -> np.ndarray:
        """Raises: OSError: a damaged chunk (as h5py's read raises)."""
        dset = self.dset
        if self._shuffled is None:
            return dset[frame]
        image = dset.shape[2:]
        out = np.empty(dset.shape[1:], dset.dtype)
        for camera in range(dset.shape[1]):
            try:
                mask, raw = dset.id.read_direct_chunk((frame, camera, *(0,) * len(image)))
            except (KeyError, RuntimeError, OSError):  # not written: h5py gives the fill value
                mask, raw = None, None
            if mask != 0:
                out[camera] = dset[frame, camera]
            else:
                decode_chunk(raw, dset.dtype, image, self._shuffled, out=out[camera])
        return out


def read_images(dset: h5py.Dataset, frame: int) -> np.ndarray:
    """``dset[frame]`` through a :class:`FrameReader` (one read; a reader of many frames
    keeps one)."""
    return FrameReader(dset)[frame]


def _attr_value(value: Any) -> Any:
    """HDF5 attributes hold scalars and strings; lists, dicts and None are stored as JSON."""
    if value is None or isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def write_attrs(target: h5py.File | h5py.Dataset, attrs: Mapping[str, Any]) -> None:
    """Write root attributes, JSON-encoding lists and dicts."""
    for key, value in attrs.items():
        target.attrs[key] = _attr_value(value)


def read_attrs(f: h5py.File) -> dict[str, Any]:
    """Root attributes as Python values (JSON strings decoded where they are JSON)."""
    out: dict[str, Any] = {}
    for key, value in f.attrs.items():
        if isinstance(value, bytes):
            value = value.decode(errors="replace")  # a foreign shard's bytes: compared, refused
        if isinstance(value, str) and value[:1] in "[{":
            try:
                value = json.loads(value)
            except (json.JSONDecodeError, RecursionError):
                pass
        elif isinstance(value, np.generic):
            value = value.item()
        out[key] = value
    return out


class ShardWriter(PartialFile):
    """Writes one shard frame by frame; complete on :meth:`finalize`, removed on error.

    Use as a context manager::

        with ShardWriter(path, num_frames=F, K=K, attrs=attrs) as w:
            for f in range(F):
                w.add_frame(rgb, depth, seg, pose, time=t, frame=g)
            w.finalize()

    Leaving the block without :meth:`finalize` (an exception, Ctrl-C) deletes the temporary
    file; the final name only ever holds a complete shard. After :meth:`finalize`,
    :attr:`arrays` holds the sha256 of every dataset's bytes in C order (hashed as the frames
    come in, the same as :func:`shard_array_sha256s` of the file).

    Args:
        path: final shard path (``.../shard-00003.h5``).
        num_frames: F, frames the shard will hold.
        K: (N, 3, 3) intrinsics, float64.
        height, width: image size.
        attrs: root attributes (see :data:`REQUIRED_ATTRS`); lists/dicts are stored as JSON.
        instances: also write the ``instance`` image dataset (``simgen render --instances``;
            each frame's map goes to :meth:`add_frame`, the tables to :meth:`add_tables`).
        lens: the cameras' lens (None: the pinhole): attr ``lens``, and where it is not the
            pinhole the ``distortion`` dataset (N, 5 or 4), one row of OpenCV's
            ``distCoeffs`` per camera, and schema version :data:`LENS_SCHEMA_VERSION`.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        num_frames: int,
        K: np.ndarray,
        height: int,
        width: int,
        attrs: Mapping[str, Any],
        instances: bool = False,
        lens: Lens | None = None,
    ) -> None:
        self.num_frames = int(num_frames)
        self.count = 0
        self._file: h5py.File | None = None
        K = np.asarray(K, dtype=np.float64)
        n = K.shape[0]
        self.num_cameras, self.height, self.width = n, int(height), int(width)
        self._pool: ThreadPoolExecutor | None = None
        self._pending: list[tuple[h5py.Dataset, tuple[int, ...], Future]] = []
        self._digests: dict[str, Any] = {}
        #: name -> sha256 of each dataset's C-order bytes, filled by :meth:`finalize`.
        self.arrays: dict[str, str] = {}
        super().__init__(path)
        try:
            self._file = h5py.File(self.guard, "w")
            self._create(K, attrs, instances, lens)
        except BaseException:  # Ctrl-C or a signal here too: no HDF5 file left open at exit
            self.abort()
            raise

    def _create(self, K: np.ndarray, attrs: Mapping[str, Any], instances: bool,
                lens: Lens | None) -> None:
        """The shard's datasets and attributes, before the first frame."""
        f, n = self._file, self.num_cameras
        self._images = {
            name: create_image_dataset(f, name, self.num_frames, n, self.height, self.width)
            for name in IMAGE_DATASETS + (("instance",) if instances else ())
        }
        shapes = expected_shapes(self.num_frames, n, self.height, self.width, corrupted=False)
        self._pose, self._time, self._frame = (
            f.create_dataset(name, shapes[name][1], shapes[name][0], **NO_TIMES)
            for name in ("pose", "time", "frame"))
        f.create_dataset("K", data=K.astype(FIELD["K"].dtype), **NO_TIMES)
        lens = lens or Lens()
        version = SCHEMA_VERSION if lens.model == "pinhole" else LENS_SCHEMA_VERSION
        write_attrs(f, {"schema_version": version, **attrs, "lens": lens.model})
        self._digests = {name: hashlib.sha256() for name in (*self._images, "pose", "time",
                                                              "frame")}
        self._digests["K"] = hashlib.sha256(_c_bytes(K.astype(FIELD["K"].dtype)))
        if lens.model != "pinhole":
            rows = np.repeat(lens.opencv()[None], n, axis=0).astype(FIELD["distortion"].dtype)
            f.create_dataset("distortion", data=rows, **NO_TIMES)
            self._digests["distortion"] = hashlib.sha256(_c_bytes(rows))

    def add_frame(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        seg: np.ndarray,
        pose: np.ndarray,
        time: float,
        frame: int,
        instance: np.ndarray | None = None,
    ) -> None:
        """Append one frame of all cameras.

        Args:
            rgb: (N, H, W, 3) uint8.
            depth: (N, H, W) float32, metres, z-depth, 0 = invalid.
            seg: (N, H, W) uint8 class index.
            pose: (N, 4, 4) float64 camera-to-world.
            time: seconds since the trajectory's start.
            frame: global frame index in the dataset.
            instance: (N, H, W) uint16 object ids, with ``instances`` (else None).
        """
        if self._file is None:
            raise RuntimeError(f"{self.path.name}: writer is closed")
        if self.count >= self.num_frames:
            raise ValueError(f"{self.path.name}: already holds all {self.num_frames} frames")
        i = self.count
        images = (("rgb", rgb), ("depth", depth), ("seg", seg))
        if ("instance" in self._images) != (instance is not None):
            raise ValueError(f"{self.path.name}: instance maps are given exactly when the "
                             "writer was made with instances=True")
        if instance is not None:
            images += (("instance", instance),)
        for name, array in images:
            dset = self._images[name]
            expected = dset.shape[1:]
            if array.shape != expected or array.dtype != dset.dtype:
                raise ValueError(
                    f"{name}: got {array.dtype} {array.shape}, expected {dset.dtype} {expected}"
                )
        # The previous frame's chunks go to disk first, in a fixed order, so the file's bytes
        # do not depend on thread timing; this frame's are compressed in the background.
        self._flush_chunks()
        self._check_space()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(COMPRESS_THREADS, thread_name_prefix="shard-zlib")
        for name, array in images:
            dset = self._images[name]
            for cam in range(self.num_cameras):
                offset = (i, cam) + (0,) * (dset.ndim - 2)
                chunk = np.array(array[cam], copy=True)  # the caller may reuse its buffers
                self._pending.append((dset, offset, self._pool.submit(encode_chunk, chunk)))
        self._pose[i] = pose
        self._time[i] = time
        self._frame[i] = frame
        for name, array in images:
            self._digests[name].update(_c_bytes(array))
        for name, value in (("pose", pose), ("time", time), ("frame", frame)):
            self._digests[name].update(_c_bytes(np.asarray(value, dtype=FIELD[name].dtype)))
        self.count += 1

    def add_tables(self, tables: Mapping[str, np.ndarray]) -> None:
        """Write whole datasets that are not images (the object table and the 2-D boxes),
        gzip-compressed, each checked against the schema's dtype."""
        if self._file is None:
            raise RuntimeError(f"{self.path.name}: writer is closed")
        for name, array in tables.items():
            field = FIELD[name]
            array = np.asarray(array)
            if array.dtype != field.dtype or array.ndim != len(field.dims):
                raise ValueError(f"{name}: got {array.dtype} {array.shape}, expected "
                                 f"{field.dtype} with dims {field.dims}")
            kw = dict(compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True) \
                if array.size else {}
            self._file.create_dataset(name, data=array, **kw, **NO_TIMES)
            self._digests[name] = hashlib.sha256(_c_bytes(array))

    def _complete(self) -> None:
        if self._file is None:
            raise RuntimeError(f"{self.path.name}: writer is closed")
        if self.count != self.num_frames:
            raise ValueError(
                f"{self.path.name}: {self.count} of {self.num_frames} frames written"
            )
        self._flush_chunks()
        self._stop_pool()
        self._file.close()
        self._file = None
        self.arrays = {name: d.hexdigest() for name, d in sorted(self._digests.items())}

    def _flush_chunks(self) -> None:
        """Write every compressed chunk still pending, in submission order."""
        for dset, offset, future in self._pending:
            dset.id.write_direct_chunk(offset, future.result())
        self._pending.clear()

    def expected_bytes(self) -> int:
        return self.guard.tell() * self.num_frames // max(1, self.count)

    def _check_space(self) -> None:
        """Raise DiskFullError if a write failed (the caller's ``with`` block removes the file)."""
        self.check_space()

    def _stop_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _release(self) -> None:
        self._pending.clear()
        self._stop_pool()
        if self._file is not None:
            try:
                self._file.close()
            finally:
                self._file = None


@dataclass(frozen=True)
class BoxTable:
    """A shard's 2-D boxes (``simgen render --instances``), sorted by (frame, camera), for
    the rows of one image at a time; within an image, rows keep the shard's order.

    Attributes:
        keys: (M,) int64 ``frame * 256 + camera`` (cameras are uint8), sorted.
        xyxy: (M, 4) float32 pixel edges.
        box_class: (M,) int64 class of each box: ``object_class`` of the row of ``object_id``
            equal to its ``box_id``; -1 where the id is not in the object table.
        ids: (M,) int64 object ids.
        pixels: (M,) int64 visible pixels.
    """

    keys: np.ndarray
    xyxy: np.ndarray
    box_class: np.ndarray
    ids: np.ndarray
    pixels: np.ndarray

    @classmethod
    def read(cls, f: h5py.File) -> BoxTable:
        """Read the box datasets of an open shard (a few bytes per box)."""
        frame = f["box_frame"][()].astype(np.int64)
        camera = f["box_camera"][()].astype(np.int64)
        ids = f["box_id"][()].astype(np.int64)
        lookup = np.full(1 << 16, -1, np.int64)  # object id (uint16) -> class
        lookup[f["object_id"][()]] = f["object_class"][()]
        xyxy, pixels = f["box_xyxy"][()], f["box_pixels"][()].astype(np.int64)
        keys = frame * 256 + camera
        order = np.argsort(keys, kind="stable")
        return cls(keys[order], xyxy[order], lookup[ids][order], ids[order], pixels[order])

    def rows(self, frame: int, camera: int) -> np.ndarray:
        """(k,) int64 indices of the boxes of one image, in the shard's order."""
        key = frame * 256 + camera
        lo, hi = np.searchsorted(self.keys, [key, key + 1])
        return np.arange(lo, hi)


# ---------------------------------------------------------------------------------------------
# dataset.json


def write_dataset_json(directory: Path, meta: Mapping[str, Any], shards: list[dict]) -> dict:
    """Write ``dataset.json`` (last, once every shard is complete).

    Args:
        directory: the dataset directory.
        meta: ``formation``, ``seed``, ``num_cameras``, ``height``, ``width``, ``class_names``
            and, for corrupted datasets, ``noisy_cameras``, ``corruption_mode``, ``source``.
        shards: ``[{"file", "frames", "sha256", "arrays"}, ...]`` in shard order (``arrays``:
            name -> :func:`array_sha256` of each of the shard's datasets).

    Returns:
        The written object.
    """
    obj = {
        "schema_version": SCHEMA_VERSION,  # a corrupted copy keeps its source's (in meta)
        **meta,
        "frames": int(sum(s["frames"] for s in shards)),
        "shards": shards,
    }
    write_json_atomic(Path(directory) / DATASET_JSON, obj)
    return obj


def read_dataset_json(directory: str | os.PathLike) -> dict:
    """Load ``dataset.json`` of a dataset directory.

    Raises:
        DatasetError: naming what is missing when ``directory`` is not a simgen dataset.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise DatasetError(f"{directory}: no such dataset directory")
    path = directory / DATASET_JSON
    if not path.is_file():
        found = sorted(p.name for p in directory.glob(SHARD_GLOB))
        hint = (
            f"it has {len(found)} shard(s) but no {DATASET_JSON}: the render was interrupted; "
            "rerun it with --resume"
            if found
            else "no shard-*.h5 files either; make one with: simgen render --formation circle"
        )
        raise DatasetError(f"{directory} is not a simgen dataset: missing {DATASET_JSON} ({hint})")
    try:
        meta = load_manifest_text(path)
    except OSError as e:
        raise DatasetError(f"{path}: cannot be read ({e.strerror})") from None
    except ValueError as e:
        raise DatasetError(f"{path}: {e}") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: a JSON {type(meta).__name__}, expected an object "
                           "(not a simgen dataset.json)")
    missing = [k for k in ("schema_version", "shards", "num_cameras") if k not in meta]
    if missing:
        raise DatasetError(f"{path}: missing key(s) {', '.join(missing)}")
    if meta["schema_version"] not in READABLE_VERSIONS or isinstance(meta["schema_version"],
                                                                     bool):
        raise DatasetError(
            f"{path}: schema_version {meta['schema_version']!r}, this simgen reads "
            f"{', '.join(map(str, READABLE_VERSIONS))}: update simgen (pip install -U simgen)"
        )
    return meta


def shard_paths(directory: str | os.PathLike) -> list[Path]:
    """Shard files of a dataset in order, as listed in its ``dataset.json``."""
    directory = Path(directory)
    meta = read_dataset_json(directory)
    problems = manifest_problems(directory, meta)
    if problems:
        key, what = problems[0]
        raise DatasetError(f"{directory / DATASET_JSON}: {key}: {what}")
    paths = [directory / s["file"] for s in meta["shards"]]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise DatasetError(
            f"{directory}: dataset.json lists missing shard(s) {', '.join(missing)}"
        )
    return paths


def latest_dataset(root: str | os.PathLike = "data", clean: bool = True) -> Path | None:
    """The dataset most recently written under ``root`` (by its dataset.json's mtime).

    Args:
        root: directory whose immediate subdirectories are datasets.
        clean: only datasets that are not themselves corrupted.
    """
    root = Path(root)
    if not root.is_dir():
        return None
    candidates = []
    for meta_path in root.glob(f"*/{DATASET_JSON}"):
        try:
            meta = load_manifest_text(meta_path)
        except (OSError, ValueError):
            continue
        if not isinstance(meta, dict):
            continue
        if clean and "noisy_cameras" in meta:
            continue
        candidates.append((meta_path.stat().st_mtime, meta_path.parent))
    return max(candidates)[1] if candidates else None
