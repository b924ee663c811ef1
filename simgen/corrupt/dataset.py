"""How a corrupted dataset's shards are made: work units in worker processes, one output
shard, the input checks. The output folder is a :class:`simgen.core.job.DatasetJob`'s.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import numpy as np
from tqdm import tqdm

from simgen import _imagecorruptions_compat as compat
from simgen.core.checks.gate import check_dataset, reading, remake_command
from simgen.core.checks.rules import check_labels, object_classes
from simgen.core.errors import DatasetError, UsageError, WorkerError
from simgen.core.files import PartialFile
from simgen.core.job import DatasetJob, PlannedShard, complete_dataset
from simgen.core.lens import read_lens
from simgen.core.limits import check_workers
from simgen.core.parallel import death_of, process_pool
from simgen.core.schema import ADDED_DATASETS, REMAKE_OUT, REMAKE_SOURCE
from simgen.core.shards import (
    DATASET_JSON,
    encode_chunk,
    has_standard_image_layout,
    read_dataset_json,
    sha256_file,
    shard_array_sha256s,
    write_attrs,
)
from simgen.corrupt.depth import CameraContext
from simgen.corrupt.failures import frozen_source
from simgen.corrupt.image import NEEDS_CONTEXT, UNAVAILABLE, CameraPlan, apply_plan, plan_frame
from simgen.corrupt.settings import (
    CORRUPTION_NAMES,
    LIBRARY_CORRUPTIONS,
    MIN_IMAGE_SIDE,
    CorruptSettings,
    corrupt_command,
)

# ---------------------------------------------------------------------------------------------
# Work units (run in worker processes or in this one)


class _FrameTask(NamedTuple):
    path: str
    shard_index: int
    local_frame: int
    frame: int
    num_cameras: int
    settings: CorruptSettings


class _FrameResult(NamedTuple):
    codes: np.ndarray  # (N,) uint8
    severities: np.ndarray  # (N,) uint8
    available: np.ndarray  # (N,) bool: False where the robot sends nothing (dropout)
    # camera -> corrupted image: (H, W, 3) uint8, or its chunk already compressed as the
    # shard's filters would (workers compress, so the writing process only copies bytes)
    images: dict[int, np.ndarray | bytes]


#: Most frames handed to a worker per message (fewer messages: less work in every process;
#: 16 measured best at 240x320, see bench/corrupt.py); small runs get smaller batches so that
#: each worker still gets several.
IMAP_CHUNK = 16
#: Clean shards opened read-only by this process, by path.
_INPUTS: dict[str, h5py.File] = {}


def _open_input(path: str) -> h5py.File:
    if path not in _INPUTS:
        _INPUTS[path] = h5py.File(path, "r")
    return _INPUTS[path]


def _close_inputs() -> None:
    while _INPUTS:
        _INPUTS.popitem()[1].close()


def camera_motion(pose: h5py.Dataset | np.ndarray, local_frame: int, camera: int) -> np.ndarray:
    """(4, 4) this frame's camera frame -> the previous frame's: ``inv(pose[f-1]) @ pose[f]``.

    A shard's frame 0 has no previous frame in the shard; the motion is taken as constant and
    the next step's is used (``inv(pose[0]) @ pose[1]``); a one-frame shard gets the identity.
    """
    frames = pose.shape[0]
    if local_frame > 0:
        before, after = local_frame - 1, local_frame
    elif frames > 1:
        before, after = 0, 1
    else:
        return np.eye(4)
    return np.linalg.inv(pose[before, camera]) @ pose[after, camera]


def _context(f: h5py.File, local_frame: int, camera: int, plan: CameraPlan) -> CameraContext:
    """What a :data:`NEEDS_CONTEXT` corruption of (frame, camera) reads from the clean shard."""
    past = None
    if CORRUPTION_NAMES[plan.code] == "frozen":
        past = f["rgb"][frozen_source(local_frame, plan.severity), camera]
        return CameraContext(np.zeros(0, np.float32), np.eye(3), np.eye(4), past)
    return CameraContext(f["depth"][local_frame, camera], f["K"][camera],
                         camera_motion(f["pose"], local_frame, camera), past, read_lens(f))


def _corrupt_frame(task: _FrameTask) -> _FrameResult:
    """Plan one frame and corrupt its perturbed cameras (reads the clean shard)."""
    plans = plan_frame(task.settings, task.shard_index, task.frame, task.num_cameras)
    f = _open_input(task.path)
    rgb = f["rgb"]
    encode = encode_chunk if has_standard_image_layout(rgb) else (lambda image: image)
    images = {}
    for camera, plan in enumerate(plans):
        if not plan.code:
            continue
        image = rgb[task.local_frame, camera]
        if CORRUPTION_NAMES[plan.code] in NEEDS_CONTEXT:
            out = apply_plan(image, plan, _context(f, task.local_frame, camera, plan))
        else:
            out = apply_plan(image, plan)
        images[camera] = encode(out)
    return _FrameResult(
        np.array([p.code for p in plans], dtype=np.uint8),
        np.array([p.severity for p in plans], dtype=np.uint8),
        np.array([CORRUPTION_NAMES[p.code] not in UNAVAILABLE for p in plans], dtype=bool),
        images,
    )


def init_worker() -> None:
    """Worker start: Ctrl-C is the parent's to handle; one OpenCV thread per process.

    The library is imported by the first task, not here: an error there reaches the parent as
    the task's exception (an initializer that raises makes the pool start workers forever).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import cv2

    cv2.setNumThreads(1)


@contextlib.contextmanager
def _frame_results(tasks: list[_FrameTask], workers: int) -> Iterator[Iterator[_FrameResult]]:
    """Results of ``tasks`` in order, from ``workers`` spawned processes (1: this process)."""
    if workers == 1 or len(tasks) <= 1:
        try:
            yield map(_corrupt_frame, tasks)
        finally:
            _close_inputs()
        return
    with process_pool(min(workers, len(tasks)), init_worker) as pool:
        # Several frames per message: fewer round trips between the processes.
        chunk = max(1, min(IMAP_CHUNK, len(tasks) // (4 * workers)))
        try:
            yield pool.map(_corrupt_frame, tasks, chunksize=chunk)
        except BrokenProcessPool:
            raise WorkerError(f"a corrupt worker {death_of(pool)}; the shard being written was "
                              "removed; run the same command with --resume to finish it "
                              "(finished shards are kept)") from None
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


# ---------------------------------------------------------------------------------------------
# One output shard


def _create_like(group: h5py.Group, name: str, like: h5py.Dataset) -> h5py.Dataset:
    """An empty dataset with the chunks and filters of ``like``, and fresh properties otherwise.

    Only the chunk shape and the filter pipeline are taken from ``like``: copying its whole
    creation property list would also copy external storage (the data written to a raw file
    anywhere on disk) or a virtual layout. Without timestamps, so that the same input and
    settings give the same bytes.
    """
    space = h5py.h5s.create_simple(like.shape)
    src = like.id.get_create_plist()
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    if like.chunks is not None:
        dcpl.set_chunk(like.chunks)
        for i in range(src.get_nfilters()):
            code, flags, values, _ = src.get_filter(i)
            dcpl.set_filter(code, flags, values)
    dcpl.set_obj_track_times(False)
    dsid = h5py.h5d.create(group.id, name.encode(), like.id.get_type(), space, dcpl=dcpl)
    dataset = h5py.Dataset(dsid)
    for key, value in like.attrs.items():
        dataset.attrs[key] = value
    return dataset


class _CorruptedShardWriter(PartialFile):
    """The corrupted copy of one clean shard, written under its partial name.

    Everything but ``rgb`` is copied from the clean shard as HDF5 objects (the same compressed
    bytes); ``rgb`` gets the clean shard's layout, the clean cameras' chunks copied raw and the
    perturbed cameras' images written. Complete on :meth:`finalize`, removed on :meth:`abort`.
    """

    def __init__(self, source: Path, path: Path, attrs: dict[str, Any], keep_clean: bool) -> None:
        self._dst: h5py.File | None = None
        self._src: h5py.File | None = h5py.File(source, "r")
        try:
            super().__init__(path)
        except BaseException:
            self._src.close()
            raise
        try:
            self._dst = h5py.File(self.guard, "w")
            self._copy(source, attrs, keep_clean)
        except BaseException:  # Ctrl-C or a signal here too: no HDF5 file left open at exit
            self.abort()
            raise

    def _copy(self, source: Path, attrs: dict[str, Any], keep_clean: bool) -> None:
        """Everything of the clean shard but the perturbed images, before the first frame."""
        self._expected = source.stat().st_size * (2 if keep_clean else 1)
        src, dst = self._src, self._dst
        for name in src:
            if name == "rgb":
                self._rgb = _create_like(dst, "rgb", src["rgb"])
            else:
                src.copy(src[name], dst, name)
        if keep_clean:
            src.copy(src["rgb"], dst, "rgb_clean")
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        write_attrs(dst, attrs)
        frames, cameras = src["rgb"].shape[:2]
        # (F, N) codes and severities, kept here and written once on finalize
        self._codes = np.zeros((frames, cameras), dtype=np.uint8)
        self._severity = np.zeros((frames, cameras), dtype=np.uint8)
        self._available = np.ones((frames, cameras), dtype=bool)
        self._written = np.zeros(frames, dtype=bool)
        self._raw_chunks = src["rgb"].chunks == (1, 1, *src["rgb"].shape[2:])

    def expected_bytes(self) -> int:
        return self._expected

    def write_frame(self, frame: int, result: _FrameResult) -> None:
        """Store local frame ``frame``: perturbed images, clean chunks, masks and codes."""
        src_rgb = self._src["rgb"]
        for camera in range(src_rgb.shape[1]):
            image = result.images.get(camera)
            if isinstance(image, bytes):  # compressed by the worker, as the filters would
                self._rgb.id.write_direct_chunk((frame, camera, 0, 0, 0), image)
            elif image is not None:
                self._rgb[frame, camera] = image
            elif self._raw_chunks:
                # The clean camera's compressed chunk, byte for byte.
                offset = (frame, camera, 0, 0, 0)
                mask, chunk = src_rgb.id.read_direct_chunk(offset)
                self._rgb.id.write_direct_chunk(offset, chunk, mask)
            else:
                self._rgb[frame, camera] = src_rgb[frame, camera]
        self._codes[frame] = result.codes
        self._severity[frame] = result.severities
        self._available[frame] = result.available
        self._written[frame] = True
        self.check_space()

    def _complete(self) -> None:
        if not self._written.all():
            missing = np.flatnonzero(~self._written)
            raise RuntimeError(f"{self.path.name}: frames {missing.tolist()} not written")
        for name, values in (("noisy", self._codes > 0), ("corruption", self._codes),
                             ("severity", self._severity), ("available", self._available)):
            self._dst.create_dataset(name, data=values, track_times=False)  # no timestamps
        self._release()

    def _release(self) -> None:
        for name in ("_dst", "_src"):
            handle = getattr(self, name)
            if handle is not None:
                setattr(self, name, None)
                handle.close()


# ---------------------------------------------------------------------------------------------
# A whole dataset


#: The label images the input checks read frame by frame (and hash on the way).
LABEL_IMAGES = ("seg", "depth", "instance")


class _ShardInfo(NamedTuple):
    path: Path
    frames: np.ndarray  # (F,) int64 global frame indices
    shard_index: int
    sha256: str
    #: sha256 of the datasets its corrupted copy keeps as they are (all but ``rgb``), from
    #: the bytes the input checks read (:func:`simgen.core.shards.shard_array_sha256s`'s)
    arrays: dict[str, str]


def default_output(source: Path, settings: CorruptSettings) -> Path:
    """``<DIR>-noisy<N>`` (first-n) or ``<DIR>-airsim-map`` beside the input dataset."""
    source = Path(source)
    if source.name in ("", ".", ".."):
        source = source.resolve()
    suffix = f"-noisy{settings.noisy}" if settings.mode == "first-n" else "-airsim-map"
    return source.with_name(source.name + suffix)


def _check_input(source: Path, settings: CorruptSettings) -> tuple[dict, list[_ShardInfo]]:
    """Read and validate the clean dataset (read-only); nothing is written.

    The gate every reader runs (:func:`simgen.core.checks.gate.check_dataset`) with each shard's
    sha256, the pixels tier of every frame (the labels the copy carries on:
    :func:`simgen.core.checks.rules.check_labels`), then what corrupting needs besides: a clean
    dataset, images large enough.

    Raises:
        DatasetError: naming what is missing or inconsistent.
        UsageError: for settings the dataset cannot take.
    """
    paths, meta = check_dataset(source)
    if meta is None:
        raise UsageError(f"{source} is one shard; corrupt reads a dataset directory (the "
                         "folder holding dataset.json)")
    if "noisy_cameras" in meta:
        raise UsageError(
            f"{source} is already a corrupted dataset (noisy_cameras={meta['noisy_cameras']}); "
            f"corrupt its clean source {meta.get('source', '(see its dataset.json)')} instead"
        )
    eligible = settings.noisy_cameras(meta["num_cameras"])
    height, width = meta["height"], meta["width"]
    if settings.mode == "first-n" and eligible > 0 and min(height, width) < MIN_IMAGE_SIDE:
        raise UsageError(
            f"{source}: images are {height}x{width}; imagecorruptions needs at least "
            f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE} (render with --height/--width >= 32)"
        )
    infos = []
    for path, entry in zip(paths, meta["shards"], strict=True):
        with h5py.File(path, "r") as f:
            present = [name for name in ADDED_DATASETS if name in f]
            if present:
                raise UsageError(f"{path} is already corrupted (it has {', '.join(present)})")
            frames = f["frame"][:]
            shard_index = int(f.attrs.get("shard_index", len(infos)))
            lut = object_classes(f)
            # the label images are read here anyway: hashed on the way (the copy keeps them)
            digests = {name: hashlib.sha256() for name in LABEL_IMAGES if name in f}
            for k in range(len(frames)):
                with reading(path, f"frame {k}"):
                    images = {name: f[name][k] for name in digests}
                    instance = images.get("instance") if lut is not None else None
                    problem = check_labels(images["seg"], images["depth"],
                                           len(meta["class_names"]), instance, lut)
                for name, image in images.items():
                    digests[name].update(np.ascontiguousarray(image).reshape(-1).view(np.uint8))
                if problem is not None:
                    raise DatasetError(f"{path}: frame {k}: {problem}; the labels are damaged: "
                                       f"remake the dataset with: {remake_command(source, meta)}")
        sha = sha256_file(path)
        if entry["sha256"] != sha:
            raise DatasetError(
                f"{path}: sha256 {sha[:12]}... differs from dataset.json's "
                f"{entry['sha256'][:12]}...: the shard changed after it was written; delete it, "
                f"then remake it with: {remake_command(source, meta)}"
            )
        arrays = {name: d.hexdigest() for name, d in digests.items()}
        arrays.update(shard_array_sha256s(path, skip=("rgb", *arrays)))
        infos.append(_ShardInfo(path, frames, shard_index, sha, arrays))
    return meta, infos


def planned_shards(infos: Sequence[tuple[str, int, str]],
                   settings: CorruptSettings) -> list[PlannedShard]:
    """The output shards for clean shards ``(file name, frames, sha256)``, each with what a
    finished copy records: the settings and the clean shard it was made from."""
    settings_json = settings.to_json()
    return [PlannedShard(name, frames, {"corruption_settings": settings_json,
                                        "source": {"file": name, "sha256": sha}})
            for name, frames, sha in infos]


def corrupted(source: str | os.PathLike, out: str | os.PathLike | None,
              settings: CorruptSettings) -> dict | None:
    """The ``dataset.json`` of ``out`` if it already is the complete copy of ``source`` made
    with ``settings`` (every shard from the clean shard ``source``'s dataset.json lists, by
    sha256), else None. Cheap: no image is read, no shard hashed (the lab asks this first)."""
    source = Path(source)
    out = default_output(source, settings) if out is None else Path(out)
    try:
        clean = read_dataset_json(source)
        infos = [(s["file"], int(s["frames"]), s["sha256"]) for s in clean["shards"]]
        meta = json.loads((out / DATASET_JSON).read_text())
        same_source = Path(meta["source"]).resolve() == source.resolve()
    except (DatasetError, OSError, ValueError, KeyError, TypeError):
        return None
    if not same_source:
        return None
    return complete_dataset(out, planned_shards(infos, settings))


def corrupt_dataset(
    source: str | os.PathLike,
    out: str | os.PathLike | None,
    settings: CorruptSettings,
    *,
    workers: int = 1,
    force: bool = False,
    resume: bool = False,
    shard_index: int = 0,
    num_shards: int = 1,
    progress: bool | None = False,
) -> dict | None:
    """Write the corrupted copy of a clean dataset (or the slice ``shard_index`` of
    ``num_shards``: the shards i with ``i % num_shards == shard_index``).

    All input is checked before anything is written. Shards are written under partial names
    and renamed when complete, ``dataset.json`` last; on any error or Ctrl-C the partial files
    are removed (finished shards stay, for ``resume``; the output directory too, if this call
    created it and finished nothing).

    Args:
        source: the clean dataset directory (opened read-only).
        out: the output directory; None: :func:`default_output`.
        settings: how to corrupt.
        workers: processes (spawned) that corrupt frames; 1 = this process.
        force: replace an existing output dataset.
        resume: keep the output shards an interrupted run of the same settings finished (same
            clean shard, by sha256) and write the rest.
        shard_index, num_shards: the slice of shards for this process (batch schedulers);
            each clean shard's corrupted copy is the same bytes in any slicing.
        progress: show a progress bar (None: only on a terminal).

    Returns:
        The written ``dataset.json`` object; None for a slice that finished while other
        slices' shards are still missing (the last slice to finish writes it).

    Raises:
        UsageError: bad settings for this dataset, not a dataset, output exists or is the input.
    """
    source = Path(source)
    out = default_output(source, settings) if out is None else Path(out)
    check_workers(workers)
    if resume and force:
        raise UsageError("--resume and --force contradict each other; pick one")
    if resume and (done := corrupted(source, out, settings)) is not None:
        return done  # already complete: nothing to read or write
    meta, infos = _check_input(source, settings)
    planned = planned_shards([(i.path.name, len(i.frames), i.sha256) for i in infos], settings)
    num_cameras = int(meta["num_cameras"])
    noisy_cameras = settings.noisy_cameras(num_cameras)
    if settings.mode == "first-n" and noisy_cameras \
            and any(name in LIBRARY_CORRUPTIONS for name in settings.corruptions):
        try:  # whoever corrupts imports it on first use; here only whether it is there
            compat.check_installed()
        except compat.LibraryMissingError as e:
            raise UsageError(str(e)) from None
    shard_attrs = {
        "corruption_names": list(CORRUPTION_NAMES),
        "noisy_cameras": noisy_cameras,
        "corruption_mode": settings.mode,
        "corruption_settings": settings.to_json(),
        "remake": corrupt_command(settings.to_json(), REMAKE_SOURCE, REMAKE_OUT),
    }
    out_meta = {k: v for k, v in meta.items() if k not in ("schema_version", "frames", "shards")}
    out_meta.update(
        schema_version=meta["schema_version"],  # a copy is of its source's version
        noisy_cameras=noisy_cameras,
        corruption_mode=settings.mode,
        source=os.fspath(source),
        corruption=settings.to_json(),
        remake=shard_attrs["remake"],
    )
    with DatasetJob(out, planned, force=force, resume=resume, inputs=[source],
                    part=(shard_index, num_shards)) as job:
        names = {shard.name for shard in job.todo}
        todo = [info for info in infos if info.path.name in names]
        scale = 2 if settings.keep_clean else 1
        job.require_space(int(0.9 * scale * sum(i.path.stat().st_size for i in todo)),
                          f"the corrupted copy of {len(todo)} shard(s)")
        tasks = [
            _FrameTask(str(info.path), info.shard_index, local, int(frame), num_cameras, settings)
            for info in todo
            for local, frame in enumerate(info.frames)
        ]
        with _frame_results(tasks, workers) as results, tqdm(
            total=len(tasks), unit="frame", desc=f"corrupt {out.name}", disable=(
                None if progress is None else not progress), file=sys.stderr,
        ) as bar:
            for info in todo:
                attrs = {**shard_attrs, "source": {"file": info.path.name, "sha256": info.sha256}}
                with _CorruptedShardWriter(info.path, out / info.path.name, attrs,
                                           settings.keep_clean) as writer:
                    for local in range(len(info.frames)):
                        writer.write_frame(local, next(results))
                        bar.update(1)
                    sha = writer.finalize()
                    # what the copy kept has the clean shard's hashes; the rest is read back
                    kept = {k: v for k, v in info.arrays.items() if k not in ADDED_DATASETS}
                    job.finished(info.path.name, sha, {
                        **kept, **shard_array_sha256s(out / info.path.name, skip=kept)})
        return job.finish(out_meta)
