"""Torch dataset over simgen shards: one sample = one frame of all N robots.

A sample (see :meth:`FrameDataset.__getitem__`) holds, for N robots:

==========  =======  ============  =========================================================
key         dtype    shape         meaning
==========  =======  ============  =========================================================
image       float32  N, 3, H, W    RGB in [0, 1], then ``(x - IMAGENET_MEAN) / IMAGENET_STD``
depth       float32  N, H, W       z-depth in metres, 0 = invalid
seg         int64    N, H, W       class index
pose        float64  N, 4, 4       camera-to-world, OpenCV axes
p_ij        float32  N, N, 9       relative pose of the edge i -> j (docs/schema.md, eq. 2)
adjacency   bool     N, N          ``adjacency[i, j]``: robot i sends to robot j
noisy       bool     N             camera perturbed in this frame (False in clean datasets)
corruption  int64    N             code into ``simgen.corrupt.CORRUPTION_NAMES``, 0 = none
available   bool     N             robot sent data (False: ``dropout``; True when absent)
==========  =======  ============  =========================================================

An unavailable robot sends nothing: its outgoing edges are removed from ``adjacency`` (so no
model receives a message from it), and the loop leaves it out of the loss and the metrics.

With ``rays=True`` a sample also holds each pixel's viewing ray, the geometry a model that
encodes where a pixel looks needs besides ``pose``:

==========  =======  ============  =========================================================
key         dtype    shape         meaning
==========  =======  ============  =========================================================
rays        float32  N, 2, H, W    undistorted ray ``(x, y)`` (z = 1, camera frame) of each
                                   pixel centre of the (resized) image: a world point is
                                   ``pose @ (d x, d y, d, 1)`` for z-depth d
==========  =======  ============  =========================================================

The rays come from the shard's ``K`` and its lens (attr ``lens``, dataset ``distortion``;
:meth:`simgen.core.lens.Lens.pixels_to_rays`): through a Brown-Conrady or fisheye lens they
are the true rays of the distorted pixels, not ``K^-1 [u, v, 1]``. A resized pixel centre
``u'`` sits at ``(u' + 0.5) W / W' - 0.5`` of the stored image (the bilinear resize's
convention), and its ray is that point's, exactly (not interpolated). They are computed once
per shard and process.

With ``instances=True`` (shards rendered with ``simgen render --instances``) a sample also
holds the instance map and the 2-D boxes, padded to ``max_boxes`` B per robot so that the
default collate stacks samples:

==========  =======  ============  =========================================================
key         dtype    shape         meaning
==========  =======  ============  =========================================================
instance    int64    N, H, W       object id, 0 = no object (resized nearest, like ``seg``)
boxes       float32  N, B, 4       x0, y0, x1, y1 in pixel edges of the (resized) image
box_class   int64    N, B          class index (as in ``seg``), -1 in padding
box_id      int64    N, B          object id (as in ``instance``), 0 in padding
box_valid   bool     N, B          a real box; padding rows are False (and boxes 0)
==========  =======  ============  =========================================================

Boxes keep the shard's row order. A camera with more than B boxes keeps its B largest by
visible pixels (``box_pixels``), with one warning per dataset object and process. After a
resize the boxes are the stored ones scaled by the size ratio (exact for pixel edges), not
recomputed from the resized instance map.

Files are opened lazily, in the process that reads (a DataLoader worker), and at most
:data:`MAX_OPEN_FILES` at a time, so neither pickling to workers nor a larger dataset costs
memory beyond the frames a dataset keeps (``cache_bytes``, the trainer's ``--cache-mb``):
up to that budget each frame is kept as read, in the process that read it, and later
epochs take it from memory instead of reading and inflating it again.

Splits are by shard (a shard is a contiguous trajectory segment), never by frame:
neighbouring frames are near-duplicates and would leak across a random split.
"""

from __future__ import annotations

import os
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from simgen.core import selection
from simgen.core.checks.gate import check_dataset, damaged, remake_command
from simgen.core.checks.rules import check_labels, object_classes
from simgen.core.errors import DatasetError, UsageError
from simgen.core.lens import Lens, read_lens
from simgen.core.schema import INSTANCE_DATASETS
from simgen.core.shards import BoxTable, FrameReader, read_attrs, read_dataset_json

#: torchvision's ImageNet statistics: ``--encoder-weights`` expects inputs normalised by them.
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)

#: Open shard files kept per process; each holds a small chunk cache, so this bounds memory.
MAX_OPEN_FILES = 8
#: Chunk cache per open file: one sample reads each chunk once, so a big cache buys nothing.
CHUNK_CACHE_BYTES = 1 << 20

SPLITS: tuple[str, ...] = ("train", "val", "test", "all")
#: Per-frame datasets of a shard that a sample may read.
SAMPLE_DATASETS: tuple[str, ...] = ("rgb", "depth", "seg", "pose", "instance", "noisy",
                                    "corruption", "available")

#: Boxes per robot a sample is padded to: the default collate needs one size. A 240 x 320
#: view of the yard holds 150-600 boxes (every visible container, most of a few pixels);
#: 1024 keeps them all, for ~33 KB per robot against 0.9 MB of image.
MAX_BOXES = 1024


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset directory, as its ``dataset.json`` describes it.

    Attributes:
        directory: the dataset directory.
        shards: shard files in order.
        frames: frames per shard.
        num_cameras: robots N.
        height, width: native image size.
        class_names: segmentation class table.
    """

    directory: Path
    shards: tuple[Path, ...]
    frames: tuple[int, ...]
    num_cameras: int
    height: int
    width: int
    class_names: tuple[str, ...]


def damaged_sample(path: Path, f, i: int, error: BaseException) -> DatasetError:
    """The one-line error of a sample that cannot be read
    (:func:`simgen.core.checks.gate.damaged`): the shard, frame and camera (found by reading
    the cameras one at a time), and the remedy."""
    try:
        where = f"frame {int(f['frame'][i])}{_damaged_camera(f, i)}"
    except (OSError, RuntimeError, KeyError):
        where = f"frame {i} of the shard"
    return damaged(path, where, error)


def bad_labels(path: Path, f, i: int, what: str) -> DatasetError:
    """The one-line error of a sample whose labels no model can learn from (a class beyond
    ``class_names``, NaN depth): damaged data, named with its shard, frame and remedy."""
    path = Path(path)
    try:
        frame = int(f["frame"][i])
    except (OSError, RuntimeError, KeyError):
        frame = i
    return DatasetError(f"{path}: frame {frame}: {what}: damaged data, not a training problem; "
                        f"check it with `simgen info {path.parent}` and remake it with: "
                        f"{remake_command(path.parent, _meta(path.parent))}")


def _damaged_camera(f, i: int) -> str:
    """``", camera 2 (rgb)"``: the first image of frame ``i`` that cannot be read."""
    for name in ("rgb", "depth", "seg", "instance"):
        if name not in f:
            continue
        for camera in range(f[name].shape[1]):
            try:
                f[name][i, camera]
            except (OSError, RuntimeError):
                return f", camera {camera} ({name})"
    return ""


def _meta(directory: Path) -> dict | None:
    try:
        return read_dataset_json(directory)
    except DatasetError:
        return None


def loader_error(error: BaseException) -> DatasetError | None:
    """The DatasetError a DataLoader worker raised, as one line (the loader wraps it with the
    worker's traceback), or None if ``error`` is something else."""
    if isinstance(error, DatasetError):
        return error
    lines = str(error).strip().splitlines()
    marker = "DatasetError: "
    found = [ln.split(marker, 1)[1] for ln in lines if marker in ln]
    return DatasetError(found[-1]) if found else None


def check_instances(shard: str | os.PathLike) -> None:
    """Raise unless a shard holds instance labels (root attr ``instances`` true and every
    instance dataset of the schema).

    Raises:
        DatasetError: naming the shard and the remedy, ``simgen render --instances``.
    """
    shard = Path(shard)
    with h5py.File(shard, "r") as f:
        flagged = bool(read_attrs(f).get("instances", False))
        missing = [n for n in INSTANCE_DATASETS if n not in f]
    if not flagged:
        raise DatasetError(
            f"{shard}: no instance labels (rendered without --instances), but instances=True "
            "asks for them; render the dataset again with `simgen render --instances` (the "
            "same flags otherwise, then `simgen corrupt` again for a corrupted copy)")
    if missing:
        raise DatasetError(
            f"{shard}: says it holds instance labels but lacks {', '.join(missing)}; render it "
            "again with `simgen render --instances`")


def open_datasets(directories: list[str] | tuple[str, ...],
                  verify: bool = False, instances: bool = False) -> list[DatasetSpec]:
    """Check (:func:`simgen.core.checks.gate.check_dataset`) and cross-check every dataset
    directory.

    Args:
        directories: the datasets.
        verify: also compare every shard's sha256 with its ``dataset.json``.
        instances: also require instance labels in every shard (:func:`check_instances`).

    Raises:
        UsageError: a directory that is not a dataset, a damaged or foreign shard (the message
            names it and the command that remakes it), datasets whose class tables or
            camera counts differ (they cannot share a model), or with ``instances`` a shard
            rendered without ``--instances``.
    """
    specs = []
    seen: dict[Path, str] = {}  # resolved folder -> as given
    shard_of: dict[str, tuple[str, str]] = {}  # sha256 -> (dataset, shard)
    for d in directories:
        where = Path(d).resolve()
        if where in seen:
            raise UsageError(f"--data {d} is the dataset {seen[where]} again (the same folder); "
                             "give each dataset once")
        seen[where] = str(d)
        paths, meta = check_dataset(d, verify)
        for entry in meta["shards"] if meta else ():
            if entry["sha256"] in shard_of and shard_of[entry["sha256"]][0] != str(d):
                other, name = shard_of[entry["sha256"]]
                raise UsageError(f"--data {d}: its {entry['file']} is {other}'s {name} (the "
                                 "same sha256): the same data twice would be counted twice; "
                                 "give each dataset once")
            shard_of[entry["sha256"]] = (str(d), entry["file"])
        if not paths:
            raise DatasetError(f"{d}: dataset.json lists no shards")
        if instances:
            for path in paths:
                check_instances(path)
        specs.append(DatasetSpec(
            directory=Path(d), shards=tuple(paths),
            frames=tuple(int(s["frames"]) for s in meta["shards"]),
            num_cameras=int(meta["num_cameras"]), height=int(meta["height"]),
            width=int(meta["width"]), class_names=tuple(meta["class_names"]),
        ))
    first = specs[0]
    for s in specs[1:]:
        if s.class_names != first.class_names:
            raise UsageError(
                f"{s.directory} has class table {list(s.class_names)}, {first.directory} has "
                f"{list(first.class_names)}: train on datasets of one class table"
            )
        if s.num_cameras != first.num_cameras:
            raise UsageError(
                f"{s.directory} has {s.num_cameras} cameras, {first.directory} has "
                f"{first.num_cameras}: train on datasets with one camera count"
            )
    return specs


def native_size(specs: list[DatasetSpec]) -> tuple[int, int]:
    """The (H, W) all datasets share.

    Raises:
        UsageError: when they differ (pass ``--resize H W``).
    """
    sizes = {(s.height, s.width) for s in specs}
    if len(sizes) > 1:
        listed = ", ".join(f"{h}x{w}" for h, w in sorted(sizes))
        raise UsageError(f"datasets have different image sizes ({listed}): pass --resize H W")
    return sizes.pop()


def split_shards(num_shards: int, val_fraction: float, test_fraction: float
                 ) -> dict[str, list[int]]:
    """Assign shard indices to train / val / test: :func:`simgen.core.selection.split_shards`
    (one rule for the trainer, the lab and ``export hf``), with the trainer's remedy.

    Raises:
        UsageError: with fewer shards than the split needs.
    """
    return selection.split_shards(
        num_shards, val_fraction, test_fraction,
        remedy="render more frames (or smaller --frames-per-shard), or pass --val-fraction 0")


def relative_poses(pose: np.ndarray) -> np.ndarray:
    """``p_ij`` of every ordered pair (docs/schema.md "Conventions", the paper's eq. 2).

    ``T_ij = inv(pose_j) @ pose_i`` maps points of camera i's frame into camera j's frame;
    ``p_ij = [t_ij, R_ij[:, 0], R_ij[:, 1]]`` (translation in metres, then the continuous 6D
    rotation of Zhou et al. 2019).

    Args:
        pose: (N, 4, 4) float64 camera-to-world.

    Returns:
        (N, N, 9) float64; the diagonal is ``[0, 0, 0, 1, 0, 0, 0, 1, 0]``.
    """
    inv = np.linalg.inv(pose)  # (N, 4, 4) world-to-camera
    T = inv[None, :] @ pose[:, None]  # (N_i, N_j, 4, 4): T[i, j] = inv(pose_j) @ pose_i
    return np.concatenate([T[..., :3, 3], T[..., :3, 0], T[..., :3, 1]], axis=-1)


def pixel_rays(K: np.ndarray, lens: Lens, native: tuple[int, int],
               size: tuple[int, int] | None = None) -> np.ndarray:
    """Each pixel centre's undistorted ray, for every camera (the ``rays`` of a sample).

    A pixel centre ``(u', v')`` of the image resized from ``native`` (H, W) to ``size``
    (H', W') lies at ``u = (u' + 0.5) W / W' - 0.5`` (and likewise ``v``) of the stored
    image; its ray is :meth:`simgen.core.lens.Lens.pixels_to_rays` of that point.

    Args:
        K: (N, 3, 3) float64 intrinsics of the stored (distorted) images.
        lens: the shard's lens (:func:`simgen.core.lens.read_lens`).
        native: (H, W) of the stored images.
        size: (H', W') of the sample; None: ``native``.

    Returns:
        (N, 2, H', W') float32 ``(x, y)`` with z = 1, camera frame (OpenCV axes).
    """
    (h, w), (hs, ws) = native, size or native
    u = (np.arange(ws, dtype=np.float64) + 0.5) * (w / ws) - 0.5  # (W',) stored pixels
    v = (np.arange(hs, dtype=np.float64) + 0.5) * (h / hs) - 0.5  # (H',)
    uv = np.stack(np.meshgrid(u, v), axis=-1)  # (H', W', 2)
    rays = np.stack([lens.pixels_to_rays(uv, k) for k in np.asarray(K, np.float64)])
    return np.ascontiguousarray(rays.transpose(0, 3, 1, 2), dtype=np.float32)  # (N, 2, H', W')


def adjacency(pose: np.ndarray, comm_range: float | None,
              available: np.ndarray | None = None) -> np.ndarray:
    """Communication graph: every pair of distinct robots, or those within ``comm_range``;
    a robot that is not ``available`` sends nothing.

    Args:
        pose: (N, 4, 4) camera-to-world; the distance is between camera centres.
        comm_range: metres, None = fully connected.
        available: (N,) bool, None = all available.

    Returns:
        (N, N) bool, ``adj[i, j]`` = robot i sends to robot j; no self-loops; symmetric when
        every robot is available, else the rows of the unavailable robots are False.
    """
    n = pose.shape[0]
    adj = ~np.eye(n, dtype=bool)
    if comm_range is not None:
        centres = pose[:, :3, 3]
        dist = np.linalg.norm(centres[:, None] - centres[None, :], axis=-1)  # (N, N) metres
        adj &= dist < comm_range
    if available is not None:
        adj &= np.asarray(available, dtype=bool)[:, None]  # rows: senders
    return adj


def split_datasets(config, specs: list[DatasetSpec]) -> dict[str, FrameDataset | None]:
    """The train, val and test sets of a run (:class:`~train.config.TrainConfig`).

    With ``config.val_data`` / ``config.test_data`` (an explicit split) every frame of
    ``specs`` (the training datasets) trains and the other splits are those datasets whole;
    else each dataset is split by shard fraction (:func:`split_shards`).

    Returns:
        ``{"train", "val", "test"}`` -> a dataset, None for a split with nothing in it.
    """
    kw = dict(size=config.image_size, comm_range=config.comm_range)
    # the splits read every epoch keep their frames; the test split is read once
    kept = {"train": config.cache_mb << 20, "val": config.cache_mb << 20, "test": 0}
    if config.explicit_split:
        sets = {"train": FrameDataset(specs, "all", cache_bytes=kept["train"], **kw)}
        for split, dirs in (("val", config.val_data), ("test", config.test_data)):
            # Opened beside the training datasets: the same class table and camera count.
            opened = open_datasets([*config.data, *dirs], config.verify)[len(config.data):]
            sets[split] = (FrameDataset(opened, "all", cache_bytes=kept[split], **kw) if dirs
                           else None)
        return sets
    kw.update(val_fraction=config.val_fraction, test_fraction=config.test_fraction)
    return {split: FrameDataset(specs, split, cache_bytes=kept[split], **kw)
            if split != "val" or config.val_fraction > 0 else None
            for split in ("train", "val", "test")}


class FrameDataset(Dataset):
    """Frames of one or more datasets, restricted to one split.

    Args:
        specs: from :func:`open_datasets`.
        split: ``train | val | test | all``.
        val_fraction, test_fraction: see :func:`split_shards` (per dataset).
        size: (H, W) to resize to; None = native (all datasets must agree).
        comm_range: metres for :func:`adjacency`, None = fully connected.
        instances: also return the instance map and the padded 2-D boxes (module docstring);
            every shard of the split must hold them (:func:`check_instances`).
        max_boxes: B, boxes per robot a sample is padded to (with ``instances``).
        rays: also return each pixel's undistorted ray (``rays``, module docstring), through
            the shard's lens.
        cache_bytes: how many bytes of frames, as read from the shards (checked, before any
            resize), this dataset keeps in memory in the process that reads them; a kept frame
            is not read again. Frames are kept in the order they are first read until the
            next would pass the budget (0 = none kept; each DataLoader worker keeps its own).

    Raises:
        UsageError: an unknown split or a ``max_boxes`` below 1.
        DatasetError: with ``instances``, a shard without instance labels.
    """

    def __init__(
        self,
        specs: list[DatasetSpec],
        split: str = "all",
        val_fraction: float = 0.2,
        test_fraction: float = 0.2,
        size: tuple[int, int] | None = None,
        comm_range: float | None = None,
        instances: bool = False,
        max_boxes: int = MAX_BOXES,
        rays: bool = False,
        cache_bytes: int = 0,
    ) -> None:
        if split not in SPLITS:
            raise UsageError(f"split {split!r} is not one of: {', '.join(SPLITS)}")
        if instances and (not isinstance(max_boxes, int) or max_boxes < 1):
            raise UsageError(f"max_boxes must be a positive integer, got {max_boxes!r}")
        self.instances = instances
        self.rays = rays
        self.max_boxes = max_boxes
        self._warned_boxes = False
        self.specs = specs
        self.split = split
        self.size = tuple(size) if size is not None else native_size(specs)
        self.comm_range = comm_range
        self.num_cameras = specs[0].num_cameras
        self.class_names = specs[0].class_names
        #: (shard path, frame within the shard) of every sample, in order.
        self.index: list[tuple[str, int]] = []
        #: shard file names per dataset in this split (recorded in the run folder).
        self.shards: dict[str, list[str]] = {}
        for spec in specs:
            if split == "all":
                chosen = list(range(len(spec.shards)))
            else:
                chosen = split_shards(len(spec.shards), val_fraction, test_fraction)[split]
            self.shards[str(spec.directory)] = [spec.shards[i].name for i in chosen]
            for i in chosen:
                self.index += [(str(spec.shards[i]), f) for f in range(spec.frames[i])]
                if instances:
                    check_instances(spec.shards[i])
        self._files: OrderedDict[str, h5py.File] = OrderedDict()
        #: per open file, its box table (:class:`simgen.core.shards.BoxTable`), read once
        self._box_tables: dict[str, BoxTable] = {}
        #: (N, 2, H, W) pixel rays at ``size`` (``rays=True``) per (K, lens, native size),
        #: which the shards of one dataset share, and the key of each shard read
        self._rays: dict[tuple, torch.Tensor] = {}
        self._ray_key: dict[str, tuple] = {}
        #: per open file, a reader of each of its datasets by name (looking one up by name
        #: costs more than the read of a small one)
        self._handles: dict[str, dict[str, FrameReader]] = {}
        self._pid = os.getpid()
        #: sample index -> the arrays read for it (``cache_bytes``), and their bytes in all
        self.cache_bytes = max(int(cache_bytes), 0)
        self._cache: dict[int, dict[str, np.ndarray]] = {}
        self._cached_bytes = 0
        self._mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        self._std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)

    def __len__(self) -> int:
        return len(self.index)

    def __getstate__(self) -> dict:
        # An open h5py file does not survive pickling: workers reopen what they read.
        state = self.__dict__.copy()
        state["_files"] = OrderedDict()
        state["_box_tables"] = {}
        state["_handles"] = {}
        state["_cache"], state["_cached_bytes"] = {}, 0  # each process keeps what it reads
        return state

    def close(self) -> None:
        """Close the files this process opened."""
        while self._files:
            self._files.popitem()[1].close()
        self._box_tables = {}
        self._handles = {}

    def _file(self, path: str) -> h5py.File:
        if os.getpid() != self._pid:  # forked after opening: the handles belong to the parent
            self._files = OrderedDict()
            self._box_tables = {}
            self._handles = {}
            self._pid = os.getpid()
        f = self._files.get(path)
        if f is None:
            if len(self._files) >= MAX_OPEN_FILES:
                evicted, old = self._files.popitem(last=False)
                old.close()
                self._box_tables.pop(evicted, None)
                self._handles.pop(evicted, None)
            f = h5py.File(path, "r", rdcc_nbytes=CHUNK_CACHE_BYTES)
            self._files[path] = f
        else:
            self._files.move_to_end(path)
        return f

    def _read(self, path: str, i: int) -> dict[str, np.ndarray]:
        """Frame ``i`` of the shard ``path`` as stored, its labels checked."""
        f = self._file(path)
        handles = self._handles.get(path)
        if handles is None:
            handles = self._handles[path] = {n: FrameReader(f[n]) for n in SAMPLE_DATASETS
                                             if n in f}
        names = ("rgb", "depth", "seg", "pose") + (("instance",) if self.instances else ())
        try:
            arrays = {name: handles[name][i] for name in names}
            arrays.update({name: handles[name][i] for name in ("noisy", "corruption",
                                                                "available") if name in handles})
        except (OSError, RuntimeError) as e:  # a damaged compressed chunk
            raise damaged_sample(path, f, i, e) from None
        instance = arrays.get("instance")
        problem = check_labels(arrays["seg"], arrays["depth"], len(self.class_names), instance,
                               None if instance is None else object_classes(f))
        if problem is not None:
            raise bad_labels(path, f, i, problem)
        return arrays

    def _arrays(self, k: int) -> dict[str, np.ndarray]:
        """Sample ``k``'s arrays: kept ones copied (a caller may write into what it gets),
        others read and, within ``cache_bytes``, kept."""
        kept = self._cache.get(k)
        if kept is not None:
            return {name: a.copy() for name, a in kept.items()}
        arrays = self._read(*self.index[k])
        size = sum(a.nbytes for a in arrays.values())
        if self._cached_bytes + size <= self.cache_bytes:
            self._cache[k] = {name: a.copy() for name, a in arrays.items()}
            self._cached_bytes += size
        return arrays

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        path, i = self.index[k]
        arrays = self._arrays(k)
        rgb = torch.from_numpy(arrays["rgb"])  # (N, H, W, 3) uint8
        depth = torch.from_numpy(arrays["depth"])  # (N, H, W) float32 metres
        seg = torch.from_numpy(arrays["seg"].astype(np.int64))  # (N, H, W)
        pose = arrays["pose"]  # (N, 4, 4) float64
        n = pose.shape[0]
        noisy = arrays.get("noisy", np.zeros(n, dtype=bool))
        codes = arrays.get("corruption", np.zeros(n, dtype=np.uint8))
        available = arrays.get("available", np.ones(n, dtype=bool))
        # (N, 3, H, W) in [0, 1]: transposed while still bytes, then scaled in place (the
        # same values as scaling the permuted view, in a tenth of the time)
        image = rgb.permute(0, 3, 1, 2).contiguous().float().div_(255.0)
        if tuple(image.shape[-2:]) != self.size:
            image = F.interpolate(image, size=self.size, mode="bilinear", align_corners=False,
                                  antialias=True)
            # Nearest for labels and depth: blending would invent classes and mix valid depth
            # with the 0 of invalid pixels.
            depth = F.interpolate(depth[:, None], size=self.size, mode="nearest")[:, 0]
            seg = F.interpolate(seg[:, None].float(), size=self.size, mode="nearest")[:, 0].long()
        image = image.sub_(self._mean).div_(self._std)
        extra = (self._instances(path, self._file(path), i, arrays["instance"])
                 if self.instances else {})
        if self.rays:
            extra["rays"] = self._shard_rays(path, self._file(path),
                                             tuple(arrays["depth"].shape[-2:]))
        return {
            "image": image.contiguous(),
            "depth": depth.contiguous(),
            "seg": seg.contiguous(),
            "pose": torch.from_numpy(pose),
            "p_ij": torch.from_numpy(relative_poses(pose).astype(np.float32)),
            "adjacency": torch.from_numpy(adjacency(pose, self.comm_range, available)),
            "noisy": torch.from_numpy(np.asarray(noisy, dtype=bool)),
            "corruption": torch.from_numpy(np.asarray(codes, dtype=np.int64)),
            "available": torch.from_numpy(np.asarray(available, dtype=bool)),
            **extra,
        }

    def _shard_rays(self, path: str, f: h5py.File, native: tuple[int, int]) -> torch.Tensor:
        """The shard's (N, 2, H, W) pixel rays at ``size`` (:func:`pixel_rays`), computed
        once for all shards of the same K, lens and size."""
        key = self._ray_key.get(path)
        if key is None:
            try:
                K, lens = f["K"][()], read_lens(f)
            except (OSError, RuntimeError, ValueError) as e:
                raise damaged(Path(path), "its K or lens", e) from None
            key = self._ray_key[path] = (K.tobytes(), K.shape, lens, native)
            if key not in self._rays:
                self._rays[key] = torch.from_numpy(pixel_rays(K, lens, native, self.size))
        return self._rays[key]

    def _instances(self, path: str, f: h5py.File, i: int,
                   instance: np.ndarray) -> dict[str, torch.Tensor]:
        """The instance keys of frame ``i`` (module docstring) from its stored (N, H, W)
        uint16 instance map."""
        n, h, w = instance.shape
        table = self._box_tables.get(path)
        if table is None:
            table = self._box_tables[path] = read_box_table(path, f)
        b = self.max_boxes
        boxes = np.zeros((n, b, 4), np.float32)
        box_class = np.full((n, b), -1, np.int64)
        box_id = np.zeros((n, b), np.int64)
        valid = np.zeros((n, b), bool)
        for camera in range(n):
            rows = table.rows(i, camera)
            if len(rows) > b:
                if not self._warned_boxes:
                    self._warned_boxes = True
                    warnings.warn(f"{path}: frame {i} camera {camera} has {len(rows)} boxes, "
                                  f"more than max_boxes = {b}: kept the {b} largest by pixels "
                                  "(shown once; raise max_boxes to keep all)", stacklevel=3)
                keep = np.argsort(-table.pixels[rows], kind="stable")[:b]
                rows = rows[np.sort(keep)]  # the largest b, in the shard's order
            k = len(rows)
            boxes[camera, :k] = table.xyxy[rows]
            box_class[camera, :k] = table.box_class[rows]
            box_id[camera, :k] = table.ids[rows]
            valid[camera, :k] = True
        ids = torch.from_numpy(instance.astype(np.int64))  # (N, H, W)
        if (h, w) != self.size:
            # Nearest, as seg: ids are labels (every id < 2**16 is exact in float32).
            ids = F.interpolate(ids[:, None].float(), size=self.size, mode="nearest")[:, 0].long()
            scale = np.array([self.size[1] / w, self.size[0] / h] * 2, np.float32)
            boxes *= scale  # pixel edges scale exactly; padding stays 0
        return {
            "instance": ids.contiguous(),
            "boxes": torch.from_numpy(boxes),
            "box_class": torch.from_numpy(box_class),
            "box_id": torch.from_numpy(box_id),
            "box_valid": torch.from_numpy(valid),
        }


def read_box_table(path: str, f: h5py.File) -> BoxTable:
    """The shard's 2-D boxes (:class:`simgen.core.shards.BoxTable`), every id in its object table.

    Raises:
        DatasetError: the table cannot be read, or a box's id is not in the object table.
    """
    try:
        table = BoxTable.read(f)
    except (OSError, RuntimeError) as e:
        raise DatasetError(f"{path}: its box table cannot be read ({e}); render the shard "
                           "again with `simgen render --instances`") from None
    unknown = table.box_class < 0
    if unknown.any():
        bad = int(table.ids[unknown][0])
        raise DatasetError(f"{path}: box id {bad} is not in its object_id table, a "
                           "damaged shard; render it again with `simgen render --instances`")
    return table


def class_pixel_counts(dataset: FrameDataset) -> torch.Tensor:
    """Pixels of each class over every camera of every frame of ``dataset``, at the shards'
    native size (only ``seg`` is read; :data:`~train.losses.IGNORE_INDEX` is not counted).

    Shapes:
        -> (K,) int64, K = ``len(dataset.class_names)``.
    """
    k = len(dataset.class_names)
    counts = np.zeros(256, dtype=np.int64)
    for path, i in dataset.index:
        counts += np.bincount(dataset._file(path)["seg"][i].ravel(), minlength=256)
    return torch.from_numpy(counts[:k].copy())


def denormalize(image: torch.Tensor) -> torch.Tensor:
    """Undo the ImageNet normalisation: (..., 3, H, W) back to RGB in [0, 1]."""
    mean = image.new_tensor(IMAGENET_MEAN).view(3, 1, 1)
    std = image.new_tensor(IMAGENET_STD).view(3, 1, 1)
    return image * std + mean
