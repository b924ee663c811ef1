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

Files are opened lazily, in the process that reads (a DataLoader worker), and at most
:data:`MAX_OPEN_FILES` at a time, so neither pickling to workers nor a larger dataset costs
memory. Splits are by shard (a shard is a contiguous trajectory segment), never by frame:
neighbouring frames are near-duplicates and would leak across a random split.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from simgen.errors import DatasetError, UsageError
from simgen.shards import read_dataset_json
from simgen.verify import check_dataset, remake_command

#: torchvision's ImageNet statistics: ``--encoder-weights`` expects inputs normalised by them.
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)

#: Open shard files kept per process; each holds a small chunk cache, so this bounds memory.
MAX_OPEN_FILES = 8
#: Chunk cache per open file: one sample reads each chunk once, so a big cache buys nothing.
CHUNK_CACHE_BYTES = 1 << 20

SPLITS: tuple[str, ...] = ("train", "val", "test", "all")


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
    """The one-line error of a sample that cannot be read: the shard, frame and camera (found
    by reading the cameras one at a time), and the remedy."""
    path = Path(path)
    try:
        where = f"frame {int(f['frame'][i])}{_damaged_camera(f, i)}"
    except (OSError, RuntimeError, KeyError):
        where = f"frame {i} of the shard"
    reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return DatasetError(f"{path}: {where} cannot be read, damaged ({reason}); replace the shard "
                        f"(remake it with: {remake_command(path.parent, _meta(path.parent))}), "
                        "then run the same command with --resume")


def _damaged_camera(f, i: int) -> str:
    """``", camera 2 (rgb)"``: the first image of frame ``i`` that cannot be read."""
    for name in ("rgb", "depth", "seg"):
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


def open_datasets(directories: list[str] | tuple[str, ...],
                  verify: bool = False) -> list[DatasetSpec]:
    """Check (:func:`simgen.verify.check_dataset`) and cross-check every dataset directory.

    Args:
        directories: the datasets.
        verify: also compare every shard's sha256 with its ``dataset.json``.

    Raises:
        UsageError: a directory that is not a dataset, a damaged or foreign shard (the message
            names it and the command that remakes it), or datasets whose class tables or
            camera counts differ (they cannot share a model).
    """
    specs = []
    for d in directories:
        paths, meta = check_dataset(d, verify)
        if not paths:
            raise DatasetError(f"{d}: dataset.json lists no shards")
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


def split_shards(
    num_shards: int, val_fraction: float, test_fraction: float
) -> dict[str, list[int]]:
    """Assign shard indices to train / val / test, deterministically.

    The test shards are the last ``S * test_fraction`` (rounded half up), validation the
    ``max(1, S * val_fraction)`` before them (when ``val_fraction > 0``); training gets
    the rest, at least one. Splitting by index means the same trajectory segment lands in the
    same split in a clean dataset and in its corrupted copies (same shard count), so training
    on 0, 1 and 2 noisy cameras together never validates on frames it trained on.

    Raises:
        UsageError: with fewer shards than the split needs.
    """
    def half_up(x: float) -> int:  # not round(): banker's rounding makes round(2.5) == 2
        return int(x + 0.5)

    n_test = half_up(num_shards * test_fraction)
    n_val = max(1, half_up(num_shards * val_fraction)) if val_fraction > 0 else 0
    if num_shards - n_test - n_val < 1:
        n_test = max(0, num_shards - n_val - 1)
    if num_shards - n_val < 1:
        raise UsageError(
            f"{num_shards} shard(s) cannot be split into train and validation: render more "
            "frames (or smaller --frames-per-shard), or pass --val-fraction 0"
        )
    train = list(range(num_shards - n_test - n_val))
    val = list(range(len(train), len(train) + n_val))
    test = list(range(len(train) + n_val, num_shards))
    return {"train": train, "val": val, "test": test, "all": list(range(num_shards))}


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


class FrameDataset(Dataset):
    """Frames of one or more datasets, restricted to one split.

    Args:
        specs: from :func:`open_datasets`.
        split: ``train | val | test | all``.
        val_fraction, test_fraction: see :func:`split_shards` (per dataset).
        size: (H, W) to resize to; None = native (all datasets must agree).
        comm_range: metres for :func:`adjacency`, None = fully connected.
    """

    def __init__(
        self,
        specs: list[DatasetSpec],
        split: str = "all",
        val_fraction: float = 0.2,
        test_fraction: float = 0.2,
        size: tuple[int, int] | None = None,
        comm_range: float | None = None,
    ) -> None:
        if split not in SPLITS:
            raise UsageError(f"split {split!r} is not one of: {', '.join(SPLITS)}")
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
        self._files: OrderedDict[str, h5py.File] = OrderedDict()
        self._pid = os.getpid()
        self._mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        self._std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)

    def __len__(self) -> int:
        return len(self.index)

    def __getstate__(self) -> dict:
        # An open h5py file does not survive pickling: workers reopen what they read.
        state = self.__dict__.copy()
        state["_files"] = OrderedDict()
        return state

    def close(self) -> None:
        """Close the files this process opened."""
        while self._files:
            self._files.popitem()[1].close()

    def _file(self, path: str) -> h5py.File:
        if os.getpid() != self._pid:  # forked after opening: the handles belong to the parent
            self._files = OrderedDict()
            self._pid = os.getpid()
        f = self._files.get(path)
        if f is None:
            if len(self._files) >= MAX_OPEN_FILES:
                self._files.popitem(last=False)[1].close()
            f = h5py.File(path, "r", rdcc_nbytes=CHUNK_CACHE_BYTES)
            self._files[path] = f
        else:
            self._files.move_to_end(path)
        return f

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        path, i = self.index[k]
        f = self._file(path)
        try:
            arrays = {name: f[name][i] for name in ("rgb", "depth", "seg", "pose")}
        except (OSError, RuntimeError) as e:  # a damaged compressed chunk
            raise damaged_sample(path, f, i, e) from None
        rgb = torch.from_numpy(arrays["rgb"])  # (N, H, W, 3) uint8
        depth = torch.from_numpy(arrays["depth"])  # (N, H, W) float32 metres
        seg = torch.from_numpy(arrays["seg"].astype(np.int64))  # (N, H, W)
        pose = arrays["pose"]  # (N, 4, 4) float64
        n = pose.shape[0]
        noisy = f["noisy"][i] if "noisy" in f else np.zeros(n, dtype=bool)
        codes = f["corruption"][i] if "corruption" in f else np.zeros(n, dtype=np.uint8)
        available = f["available"][i] if "available" in f else np.ones(n, dtype=bool)
        image = rgb.permute(0, 3, 1, 2).float() / 255.0  # (N, 3, H, W) in [0, 1]
        if tuple(image.shape[-2:]) != self.size:
            image = F.interpolate(image, size=self.size, mode="bilinear", align_corners=False,
                                  antialias=True)
            # Nearest for labels and depth: blending would invent classes and mix valid depth
            # with the 0 of invalid pixels.
            depth = F.interpolate(depth[:, None], size=self.size, mode="nearest")[:, 0]
            seg = F.interpolate(seg[:, None].float(), size=self.size, mode="nearest")[:, 0].long()
        image = (image - self._mean) / self._std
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
        }


def denormalize(image: torch.Tensor) -> torch.Tensor:
    """Undo the ImageNet normalisation: (..., 3, H, W) back to RGB in [0, 1]."""
    mean = image.new_tensor(IMAGENET_MEAN).view(3, 1, 1)
    std = image.new_tensor(IMAGENET_STD).view(3, 1, 1)
    return image * std + mean
