"""``simgen corrupt``: perturb cameras of a dataset into a new dataset (labels untouched).

The paper's Industrial datasets degrade the first N (0..2) of five cameras with corruptions of
Hendrycks & Dietterich (ICLR 2019) through the ``imagecorruptions`` package; its Airsim-MAP
dataset (from When2com) blurs and adds noise to random cameras. Both are here:

- ``first-n`` (default): cameras 0..N-1 perturbed in every frame; each (frame, camera) draws one
  corruption from ``corruptions`` and a severity (uniform 1..5 unless fixed).
- ``airsim-map``: each camera perturbed with probability ``p`` (at least one per frame) by a
  Gaussian blur with a random odd kernel of 1..99 pixels plus Gaussian noise (OpenCV).

Output (docs/schema.md): a new dataset whose shards are the clean shards with ``rgb``
replaced, ``noisy``/``corruption``/``severity`` (F, N) added, the attrs ``corruption_names``,
``noisy_cameras``, ``corruption_mode``, ``source`` and ``corruption_settings`` added, and
``rgb_clean`` with ``keep_clean``. Every other dataset and attr is copied unchanged (HDF5 object
copy: the same compressed bytes). The input is only ever opened read-only.

Seeding: the corruption of (frame, camera) draws only from
``SeedSequence([seed, shard_index, frame, camera])``, so the output is the same for any number
of workers. imagecorruptions draws from numpy's global random state; the compatibility layer
(:mod:`simgen._imagecorruptions_compat`) gives it the call's own RandomState instead.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import numpy as np
from tqdm import tqdm

from simgen import __version__
from simgen import _imagecorruptions_compat as compat
from simgen.errors import DatasetError, UsageError, WorkerError
from simgen.files import PARTIAL_SUFFIX, partial_path
from simgen.parallel import process_pool
from simgen.schema import ADDED_DATASETS, CLEAN_DATASETS
from simgen.shards import (
    DATASET_JSON,
    SHARD_GLOB,
    encode_chunk,
    has_standard_image_layout,
    latest_dataset,
    read_dataset_json,
    sha256_file,
    shard_paths,
    write_attrs,
    write_dataset_json,
)

# ---------------------------------------------------------------------------------------------
# Names and constants

#: The 19 corruptions of imagecorruptions 1.1.2, in its order (15 common + 4 validation).
LIBRARY_CORRUPTIONS: tuple[str, ...] = (
    "gaussian_noise", "shot_noise", "impulse_noise", "defocus_blur", "glass_blur",
    "motion_blur", "zoom_blur", "snow", "frost", "fog", "brightness", "contrast",
    "elastic_transform", "pixelate", "jpeg_compression", "speckle_noise", "gaussian_blur",
    "spatter", "saturate",
)
#: The paper's six (Industrial datasets): the default of ``--corruptions``.
PAPER_CORRUPTIONS: tuple[str, ...] = (
    "motion_blur", "gaussian_noise", "shot_noise", "impulse_noise", "snow", "jpeg_compression",
)
AIRSIM_CORRUPTION = "airsim_blur_noise"
#: Codes of the ``corruption`` dataset: index into this list (attr ``corruption_names``).
#: Fixed across datasets, so codes from different corrupted datasets compare directly.
CORRUPTION_NAMES: tuple[str, ...] = ("none", *LIBRARY_CORRUPTIONS, AIRSIM_CORRUPTION)
CORRUPTION_CODE: dict[str, int] = {name: i for i, name in enumerate(CORRUPTION_NAMES)}

MODES: tuple[str, ...] = ("first-n", "airsim-map")
SEVERITIES = range(1, 6)
#: imagecorruptions refuses images smaller than this on either side.
MIN_IMAGE_SIDE = 32
#: Airsim-MAP: "each camera has over 50% probability of being corrupted" (When2com).
AIRSIM_P = 0.6
#: Airsim-MAP: Gaussian blur "with random kernel size from 1 to 100"; OpenCV needs odd sizes.
AIRSIM_KERNEL_SIZES: tuple[int, ...] = tuple(range(1, 100, 2))
#: Airsim-MAP's Gaussian noise: When2com gives no sigma; 5..25 grey levels (2..10 % of full
#: scale), drawn uniformly per image, is plainly visible yet leaves the scene's structure.
AIRSIM_NOISE_STD = (5.0, 25.0)
#: SeedSequence word in the camera slot for draws that concern the whole frame (airsim-map's
#: choice of cameras); camera indices never reach it.
_WHOLE_FRAME = 0xFFFFFFFF

#: What ``--list`` adds after a name.
LIST_NOTES: dict[str, str] = {
    "glass_blur": (
        "slow in imagecorruptions 1.1.2: its per-pixel Python loop takes about 1-2 s per "
        "240x320 image; simgen runs a vectorised equivalent with identical output "
        "(same random draws), about 20 ms"
    ),
    "zoom_blur": "the slowest of the rest: about 0.1 s per 240x320 image",
}


# ---------------------------------------------------------------------------------------------
# Settings


@dataclass(frozen=True)
class CorruptSettings:
    """How a dataset is corrupted; stored in every output shard (attr ``corruption_settings``).

    Args:
        noisy: first-n: cameras 0..noisy-1 are perturbed in every frame (required);
            airsim-map: only cameras 0..noisy-1 may be perturbed (None: all cameras).
        corruptions: first-n: names each image's corruption is drawn from (uniformly).
        severity: first-n: fixed severity 1..5, or None for uniform 1..5 per image.
        mode: ``first-n`` or ``airsim-map``.
        p: airsim-map: probability that a camera is perturbed in a frame.
        seed: corruption seed, 0 <= seed < 2**32 (independent of the render seed).
        keep_clean: also store the clean images as ``rgb_clean``.
    """

    noisy: int | None = None
    corruptions: tuple[str, ...] = PAPER_CORRUPTIONS
    severity: int | None = None
    mode: str = "first-n"
    p: float = AIRSIM_P
    seed: int = 0
    keep_clean: bool = False
    imagecorruptions_version: str = field(default=compat.LIBRARY_VERSION, init=False)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise UsageError(f"--mode {self.mode!r}: unknown; valid: {', '.join(MODES)}")
        object.__setattr__(self, "corruptions", tuple(dict.fromkeys(self.corruptions)))
        if not self.corruptions:
            raise UsageError("--corruptions: empty; name at least one (simgen corrupt --list)")
        unknown = [name for name in self.corruptions if name not in LIBRARY_CORRUPTIONS]
        if unknown:
            raise UsageError(
                f"--corruptions: unknown corruption {', '.join(map(repr, unknown))}; valid: "
                f"{', '.join(LIBRARY_CORRUPTIONS)} (simgen corrupt --list describes them)"
            )
        if self.severity is not None and self.severity not in SEVERITIES:
            raise UsageError(f"--severity {self.severity}: must be 1..5 or 'random'")
        if not 0.0 < self.p <= 1.0:
            raise UsageError(f"--p {self.p}: must be in (0, 1]")
        if not 0 <= self.seed < 2**32:
            raise UsageError(f"--seed {self.seed}: must be in 0..{2**32 - 1}")
        if self.mode == "first-n" and self.noisy is None:
            raise UsageError("--noisy N is required in first-n mode (cameras 0..N-1 perturbed)")
        low = 1 if self.mode == "airsim-map" else 0
        if self.noisy is not None and self.noisy < low:
            why = " in airsim-map mode (every frame has a noisy camera)" if low else ""
            raise UsageError(f"--noisy {self.noisy}: must be at least {low}{why}")

    def noisy_cameras(self, num_cameras: int) -> int:
        """Cameras that may be perturbed (0..n-1), checked against the dataset's camera count.

        Raises:
            UsageError: if ``noisy`` exceeds ``num_cameras``.
        """
        if self.noisy is None:
            return num_cameras
        if self.noisy > num_cameras:
            low = 1 if self.mode == "airsim-map" else 0
            raise UsageError(
                f"--noisy {self.noisy}: must be {low}..{num_cameras} "
                f"(the dataset has {num_cameras} cameras)"
            )
        return self.noisy

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-able dict (with the simgen version that applied them)."""
        return {**asdict(self), "corruptions": list(self.corruptions),
                "simgen_version": __version__}


# ---------------------------------------------------------------------------------------------
# One image

#: uint32 words that seed an image's noise (MT19937 ``init_by_array``): 128 bits.
NOISE_SEED_WORDS = 4
_SCRATCH = threading.local()


def _legacy_state(words: np.ndarray) -> np.random.RandomState:
    """This thread's scratch RandomState, reseeded from ``words``.

    ``RandomState(words)`` would give the same stream but costs about 0.1 ms (it first seeds
    itself from OS entropy), as much as a whole pixelate or JPEG corruption; reseeding an
    existing one costs about 8 us. ``np.random.seed(words)`` gives the same stream.
    """
    state = getattr(_SCRATCH, "state", None)
    if state is None:
        state = _SCRATCH.state = np.random.RandomState(0)
    state.seed(words)
    return state



def corrupt_image(
    image: np.ndarray,
    name: str,
    severity: int,
    rng: np.random.Generator | np.random.RandomState,
) -> np.ndarray:
    """Apply one imagecorruptions corruption, drawing only from ``rng``.

    Args:
        image: (H, W, 3) uint8 RGB, H and W >= 32.
        name: one of :data:`LIBRARY_CORRUPTIONS`.
        severity: 1..5.
        rng: a Generator (a RandomState is seeded from it), or a RandomState the library draws
            from directly: ``np.random.RandomState(s)`` gives what ``np.random.seed(s)``
            followed by ``imagecorruptions.corrupt`` gave on its original stack. Not used
            (nor drawn from) by the corruptions that draw nothing
            (:data:`~simgen._imagecorruptions_compat.DRAWS_NOTHING`, e.g. pixelate).

    Returns:
        (H, W, 3) uint8, the corrupted image. numpy's global random state is not touched.
    """
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {image.dtype} {image.shape}")
    if min(image.shape[:2]) < MIN_IMAGE_SIDE:
        raise ValueError(
            f"image: {image.shape[0]}x{image.shape[1]}; imagecorruptions needs at least "
            f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}"
        )
    if name not in LIBRARY_CORRUPTIONS:
        raise ValueError(f"unknown corruption {name!r}; valid: {', '.join(LIBRARY_CORRUPTIONS)}")
    if severity not in SEVERITIES:
        raise ValueError(f"severity {severity}: must be 1..5")
    if name in compat.DRAWS_NOTHING:  # nothing to seed (and ``rng`` is not drawn from)
        state = compat.NO_RANDOMNESS
    elif isinstance(rng, np.random.RandomState):
        state = rng
    else:
        state = _legacy_state(rng.integers(0, 2**32, size=NOISE_SEED_WORDS, dtype=np.uint32))
    if name == "glass_blur":
        return compat.glass_blur(image, severity, state)
    return compat.corrupt(image, name, severity, state)


def airsim_map_corruption(image: np.ndarray, kernel: int, rng: np.random.Generator) -> np.ndarray:
    """Airsim-MAP's sensor noise: Gaussian blur with a ``kernel``-pixel kernel, Gaussian noise.

    The blur's sigma is OpenCV's for the kernel size (``0.3 * ((k - 1) / 2 - 1) + 0.8``); the
    noise's standard deviation is drawn uniformly from :data:`AIRSIM_NOISE_STD` grey levels.

    Args:
        image: (H, W, 3) uint8 RGB.
        kernel: odd kernel size, 1 = no blur.
        rng: noise draws.

    Returns:
        (H, W, 3) uint8.
    """
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"kernel {kernel}: must be odd and >= 1")
    x = np.asarray(image, dtype=np.float32)  # (H, W, 3), grey levels
    if kernel > 1:
        import cv2

        x = cv2.GaussianBlur(x, (kernel, kernel), 0)
    std = rng.uniform(*AIRSIM_NOISE_STD)
    x = x + rng.normal(0.0, std, size=x.shape)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def airsim_severity(kernel: int) -> int:
    """Severity code 1..5 of an airsim-map image: the quintile of its kernel size 1..99."""
    return 1 + (kernel - 1) // 20


# ---------------------------------------------------------------------------------------------
# What happens to each camera of a frame


class CameraPlan(NamedTuple):
    """The corruption of one (frame, camera).

    Attributes:
        code: index into :data:`CORRUPTION_NAMES`, 0 = untouched.
        severity: 1..5, 0 = untouched.
        kernel: airsim-map blur kernel size (0 otherwise).
        noise: (NOISE_SEED_WORDS,) uint32 seed of the corruption's own random draws.
    """

    code: int
    severity: int
    kernel: int
    noise: np.ndarray | None


_UNTOUCHED = CameraPlan(0, 0, 0, None)


def plan_frame(
    settings: CorruptSettings, shard_index: int, frame: int, num_cameras: int
) -> list[CameraPlan]:
    """Which cameras of a frame are perturbed, how, and with which random draws.

    Depends only on the settings, the shard index, the frame and the camera (each camera's
    draws come from ``SeedSequence([seed, shard_index, frame, camera])``), never on the order
    or process in which frames are handled.

    Args:
        settings: the corruption settings.
        shard_index: the clean shard's ``shard_index`` attr.
        frame: global frame index (the shard's ``frame`` dataset).
        num_cameras: N.

    Returns:
        One :class:`CameraPlan` per camera.
    """
    eligible = settings.noisy_cameras(num_cameras)
    if settings.mode == "first-n":
        perturbed = np.arange(num_cameras) < eligible
    else:
        frame_rng = np.random.default_rng(
            np.random.SeedSequence([settings.seed, shard_index, frame, _WHOLE_FRAME])
        )
        perturbed = np.zeros(num_cameras, dtype=bool)
        perturbed[:eligible] = frame_rng.random(eligible) < settings.p
        if not perturbed.any():  # Airsim-MAP: at least one noisy camera per frame
            perturbed[frame_rng.integers(eligible)] = True
    plans = []
    for camera in range(num_cameras):
        if not perturbed[camera]:
            plans.append(_UNTOUCHED)
            continue
        rng = np.random.default_rng([settings.seed, shard_index, frame, camera])
        noise = rng.integers(0, 2**32, size=NOISE_SEED_WORDS, dtype=np.uint32)
        if settings.mode == "first-n":
            name = settings.corruptions[rng.integers(len(settings.corruptions))]
            severity = settings.severity or int(rng.integers(1, 6))
            plans.append(CameraPlan(CORRUPTION_CODE[name], severity, 0, noise))
        else:
            kernel = AIRSIM_KERNEL_SIZES[rng.integers(len(AIRSIM_KERNEL_SIZES))]
            plans.append(CameraPlan(CORRUPTION_CODE[AIRSIM_CORRUPTION], airsim_severity(kernel),
                                    kernel, noise))
    return plans


def apply_plan(image: np.ndarray, plan: CameraPlan) -> np.ndarray:
    """The image of one camera after its :class:`CameraPlan` ((H, W, 3) uint8 both)."""
    if plan.code == 0:
        return image
    if plan.code == CORRUPTION_CODE[AIRSIM_CORRUPTION]:
        return airsim_map_corruption(image, plan.kernel, np.random.default_rng(plan.noise))
    name = CORRUPTION_NAMES[plan.code]
    state = compat.NO_RANDOMNESS if name in compat.DRAWS_NOTHING else _legacy_state(plan.noise)
    return corrupt_image(image, name, plan.severity, state)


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


def _corrupt_frame(task: _FrameTask) -> _FrameResult:
    """Plan one frame and corrupt its perturbed cameras (reads the clean shard)."""
    plans = plan_frame(task.settings, task.shard_index, task.frame, task.num_cameras)
    rgb = _open_input(task.path)["rgb"]
    encode = encode_chunk if has_standard_image_layout(rgb) else (lambda image: image)
    images = {
        camera: encode(apply_plan(rgb[task.local_frame, camera], plan))
        for camera, plan in enumerate(plans)
        if plan.code
    }
    return _FrameResult(
        np.array([p.code for p in plans], dtype=np.uint8),
        np.array([p.severity for p in plans], dtype=np.uint8),
        images,
    )


def _init_worker() -> None:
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
    with process_pool(min(workers, len(tasks)), _init_worker) as pool:
        # Several frames per message: fewer round trips between the processes.
        chunk = max(1, min(IMAP_CHUNK, len(tasks) // (4 * workers)))
        try:
            yield pool.map(_corrupt_frame, tasks, chunksize=chunk)
        except BrokenProcessPool:
            raise WorkerError("a corrupt worker died (killed, or out of memory); the shard it "
                              "was writing was removed; run the same command again") from None
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


# ---------------------------------------------------------------------------------------------
# One output shard


def _create_like(group: h5py.Group, name: str, like: h5py.Dataset) -> h5py.Dataset:
    """An empty dataset with the creation properties (chunks, filters, fill) of ``like``.

    Without timestamps, so that the same input and settings give the same bytes.
    """
    space = h5py.h5s.create_simple(like.shape)
    dcpl = like.id.get_create_plist()
    dcpl.set_obj_track_times(False)
    dsid = h5py.h5d.create(group.id, name.encode(), like.id.get_type(), space, dcpl=dcpl)
    dataset = h5py.Dataset(dsid)
    for key, value in like.attrs.items():
        dataset.attrs[key] = value
    return dataset


class _CorruptedShardWriter:
    """The corrupted copy of one clean shard, written under its partial name.

    Everything but ``rgb`` is copied from the clean shard as HDF5 objects (the same compressed
    bytes); ``rgb`` gets the clean shard's layout, the clean cameras' chunks copied raw and the
    perturbed cameras' images written. Complete on :meth:`finalize`, removed on :meth:`abort`.
    """

    def __init__(self, source: Path, path: Path, attrs: dict[str, Any], keep_clean: bool) -> None:
        self.path = path
        self.tmp_path = partial_path(path)
        self._src: h5py.File | None = h5py.File(source, "r")
        self._dst: h5py.File | None = None
        self._dst = h5py.File(self.tmp_path, "w")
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
        self._written = np.zeros(frames, dtype=bool)
        self._raw_chunks = src["rgb"].chunks == (1, 1, *src["rgb"].shape[2:])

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
        self._written[frame] = True

    def finalize(self) -> str:
        """Close, move to the final name and return the shard's sha256."""
        if not self._written.all():
            missing = np.flatnonzero(~self._written)
            raise RuntimeError(f"{self.path.name}: frames {missing.tolist()} not written")
        for name, values in (("noisy", self._codes > 0), ("corruption", self._codes),
                             ("severity", self._severity)):
            self._dst.create_dataset(name, data=values, track_times=False)  # no timestamps
        self._close()
        os.replace(self.tmp_path, self.path)
        return sha256_file(self.path)

    def _close(self) -> None:
        for name in ("_dst", "_src"):
            handle = getattr(self, name)
            if handle is not None:
                setattr(self, name, None)
                handle.close()

    def abort(self) -> None:
        """Close and delete the partial file (safe to call twice, and after finalize)."""
        try:
            self._close()
        finally:
            self.tmp_path.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------
# A whole dataset


class _ShardInfo(NamedTuple):
    path: Path
    frames: np.ndarray  # (F,) int64 global frame indices
    shard_index: int
    sha256: str


def default_output(source: Path, settings: CorruptSettings) -> Path:
    """``<DIR>-noisy<N>`` (first-n) or ``<DIR>-airsim-map`` beside the input dataset."""
    source = Path(source)
    if source.name in ("", ".", ".."):
        source = source.resolve()
    suffix = f"-noisy{settings.noisy}" if settings.mode == "first-n" else "-airsim-map"
    return source.with_name(source.name + suffix)


def _check_input(source: Path, settings: CorruptSettings) -> tuple[dict, list[_ShardInfo]]:
    """Read and validate the clean dataset (read-only); nothing is written.

    Raises:
        DatasetError: naming what is missing or inconsistent.
        UsageError: for settings the dataset cannot take.
    """
    meta = read_dataset_json(source)
    if "noisy_cameras" in meta:
        raise UsageError(
            f"{source} is already a corrupted dataset (noisy_cameras={meta['noisy_cameras']}); "
            f"corrupt its clean source {meta.get('source', '(see its dataset.json)')} instead"
        )
    num_cameras = int(meta["num_cameras"])
    eligible = settings.noisy_cameras(num_cameras)
    listed = {entry["file"]: entry for entry in meta["shards"]}
    infos = []
    for path in shard_paths(source):
        with h5py.File(path, "r") as f:
            missing = [name for name in CLEAN_DATASETS if name not in f]
            if missing:
                raise DatasetError(f"{path}: not a simgen shard: missing {', '.join(missing)}")
            present = [name for name in ADDED_DATASETS if name in f]
            if present:
                raise UsageError(f"{path} is already corrupted (it has {', '.join(present)})")
            rgb = f["rgb"]
            if rgb.dtype != np.uint8 or rgb.ndim != 5 or rgb.shape[1] != num_cameras \
                    or rgb.shape[4] != 3:
                raise DatasetError(
                    f"{path}: rgb is {rgb.dtype} {rgb.shape}, expected uint8 "
                    f"(F, {num_cameras}, H, W, 3)"
                )
            height, width = rgb.shape[2:4]
            if settings.mode == "first-n" and eligible > 0 \
                    and min(height, width) < MIN_IMAGE_SIDE:
                raise UsageError(
                    f"{source}: images are {height}x{width}; imagecorruptions needs at least "
                    f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE} (render with --height/--width >= 32)"
                )
            frames = f["frame"][:]
            shard_index = int(f.attrs.get("shard_index", len(infos)))
        sha = sha256_file(path)
        expected = listed[path.name].get("sha256")
        if expected and expected != sha:
            raise DatasetError(
                f"{path}: sha256 {sha[:12]}... differs from dataset.json's {expected[:12]}...: "
                "the shard changed after it was written; render it again"
            )
        infos.append(_ShardInfo(path, frames, shard_index, sha))
    return meta, infos


def _check_output(source: Path, out: Path, force: bool) -> list[Path]:
    """Refuse an output that is the input or exists (without ``force``); nothing is written.

    Returns:
        The files of an existing dataset at ``out`` that ``force`` will replace.
    """
    if out.resolve() == source.resolve():
        raise UsageError(
            f"output {out} is the input dataset; corrupt writes a new dataset "
            "(choose another --out)"
        )
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory; choose another --out")
    existing = sorted(out.iterdir()) if out.is_dir() else []
    if existing and not force:
        raise UsageError(
            f"output {out} exists; pass --force to overwrite it, or choose another --out"
        )
    ours = [p for p in existing if p.name == DATASET_JSON or p.match(SHARD_GLOB)
            or p.name.endswith(PARTIAL_SUFFIX)]
    foreign = [p.name for p in existing if p not in ours]
    if foreign:
        raise UsageError(
            f"output {out} holds files that are not a simgen dataset "
            f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); "
            "refusing to overwrite it: choose another --out"
        )
    return ours


def _topmost_missing(path: Path) -> Path | None:
    """The outermost directory of ``path`` that does not exist yet (None if it exists)."""
    path = path.absolute()
    missing = None
    while not path.exists():
        missing, path = path, path.parent
    return missing


def corrupt_dataset(
    source: str | os.PathLike,
    out: str | os.PathLike | None,
    settings: CorruptSettings,
    *,
    workers: int = 1,
    force: bool = False,
    progress: bool | None = False,
) -> dict:
    """Write the corrupted copy of a clean dataset.

    All input is checked before anything is written. Shards are written under partial names
    and renamed when complete, ``dataset.json`` last; on any error or Ctrl-C the partial files
    (and the output directory, if this call created it) are removed.

    Args:
        source: the clean dataset directory (opened read-only).
        out: the output directory; None: :func:`default_output`.
        settings: how to corrupt.
        workers: processes (spawned) that corrupt frames; 1 = this process.
        force: replace an existing output dataset.
        progress: show a progress bar (None: only on a terminal).

    Returns:
        The written ``dataset.json`` object.

    Raises:
        UsageError: bad settings for this dataset, not a dataset, output exists or is the input.
    """
    source = Path(source)
    out = default_output(source, settings) if out is None else Path(out)
    if workers < 1:
        raise UsageError(f"--workers {workers}: must be at least 1")
    meta, infos = _check_input(source, settings)
    stale = _check_output(source, out, force)
    num_cameras = int(meta["num_cameras"])
    noisy_cameras = settings.noisy_cameras(num_cameras)
    if settings.mode == "first-n" and noisy_cameras:
        try:  # whoever corrupts imports it on first use; here only whether it is there
            compat.check_installed()
        except compat.LibraryMissingError as e:
            raise UsageError(str(e)) from None

    tasks = [
        _FrameTask(str(info.path), info.shard_index, local, int(frame), num_cameras, settings)
        for info in infos
        for local, frame in enumerate(info.frames)
    ]
    shard_attrs = {
        "corruption_names": list(CORRUPTION_NAMES),
        "noisy_cameras": noisy_cameras,
        "corruption_mode": settings.mode,
        "corruption_settings": settings.to_json(),
    }
    created = _topmost_missing(out)
    writer: _CorruptedShardWriter | None = None
    entries = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / DATASET_JSON).unlink(missing_ok=True)  # --force: no longer a complete dataset
        with _frame_results(tasks, workers) as results, tqdm(
            total=len(tasks), unit="frame", desc=f"corrupt {out.name}", disable=(
                None if progress is None else not progress), file=sys.stderr,
        ) as bar:
            for info in infos:
                attrs = {**shard_attrs, "source": {"file": info.path.name, "sha256": info.sha256}}
                writer = _CorruptedShardWriter(info.path, out / info.path.name, attrs,
                                               settings.keep_clean)
                for local in range(len(info.frames)):
                    writer.write_frame(local, next(results))
                    bar.update(1)
                sha = writer.finalize()
                writer = None
                entries.append({"file": info.path.name, "frames": len(info.frames), "sha256": sha})
        written = {entry["file"] for entry in entries}
        for path in stale:
            if path.name != DATASET_JSON and path.name not in written:
                path.unlink(missing_ok=True)
        out_meta = {k: v for k, v in meta.items()
                    if k not in ("schema_version", "frames", "shards")}
        out_meta.update(
            noisy_cameras=noisy_cameras,
            corruption_mode=settings.mode,
            source=os.fspath(source),
            corruption=settings.to_json(),
        )
        return write_dataset_json(out, out_meta, entries)
    except BaseException:
        if writer is not None:
            writer.abort()
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simgen corrupt``."""
    parser.add_argument("dir", nargs="?", metavar="DIR",
                        help="clean dataset; None: the one most recently written under data/")
    parser.add_argument("--noisy", type=int, metavar="N",
                        help="first-n: perturb cameras 0..N-1 in every frame (required); "
                             "airsim-map: only cameras 0..N-1 may be perturbed (None: all)")
    parser.add_argument("--out", metavar="DIR2", help="output dataset; None: DIR-noisyN "
                        "(first-n) or DIR-airsim-map")
    parser.add_argument("--corruptions", default=",".join(PAPER_CORRUPTIONS), metavar="A,B,...",
                        help="first-n: corruptions to draw from per image, or 'all' (--list)")
    parser.add_argument("--severity", default="random", metavar="1..5|random",
                        help="first-n: fixed severity, or uniform 1..5 per image")
    parser.add_argument("--mode", default="first-n", choices=MODES,
                        help="first-n: the paper's Industrial noise; airsim-map: When2com's")
    parser.add_argument("--p", type=float, metavar="P",
                        help=f"airsim-map: chance a camera is perturbed; None: {AIRSIM_P}")
    parser.add_argument("--seed", type=int, default=0, help="corruption seed")
    parser.add_argument("--workers", type=int, default=1, metavar="K",
                        help="processes that corrupt frames")
    parser.add_argument("--keep-clean", action="store_true",
                        help="also store the clean images as rgb_clean")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument("--list", action="store_true",
                        help="list the corruptions and exit")


def list_text() -> str:
    """What ``simgen corrupt --list`` prints."""
    width = max(map(len, LIBRARY_CORRUPTIONS)) + 2
    lines = [f"imagecorruptions {compat.LIBRARY_VERSION} corruptions, severity 1..5 "
             "(* = default: the paper's six):"]
    for name in LIBRARY_CORRUPTIONS:
        mark = "*" if name in PAPER_CORRUPTIONS else " "
        note = LIST_NOTES.get(name, "")
        lines.append(f"  {mark} {name:<{width}}{note}".rstrip())
    lines.append(
        f"--mode airsim-map: {AIRSIM_CORRUPTION}: Gaussian blur (random odd kernel 1..99 px) "
        f"+ Gaussian noise (sigma {AIRSIM_NOISE_STD[0]:g}..{AIRSIM_NOISE_STD[1]:g} grey levels)"
    )
    return "\n".join(lines)


def settings_from_args(args: argparse.Namespace) -> CorruptSettings:
    """:class:`CorruptSettings` from parsed arguments (raises UsageError on bad values)."""
    names = [n.strip() for n in args.corruptions.split(",") if n.strip()]
    if names == ["all"]:
        names = list(LIBRARY_CORRUPTIONS)
    if args.severity == "random":
        severity = None
    else:
        try:
            severity = int(args.severity)
        except ValueError:
            raise UsageError(f"--severity {args.severity!r}: must be 1..5 or 'random'") from None
    if args.p is not None and args.mode != "airsim-map":
        raise UsageError(f"--p {args.p}: applies to --mode airsim-map only")
    return CorruptSettings(
        noisy=args.noisy, corruptions=tuple(names), severity=severity, mode=args.mode,
        p=AIRSIM_P if args.p is None else args.p, seed=args.seed, keep_clean=args.keep_clean,
    )


def main(args: argparse.Namespace) -> int:
    """Run ``simgen corrupt``; returns the exit status."""
    if args.list:
        print(list_text())
        return 0
    settings = settings_from_args(args)
    if args.dir is None:
        source = latest_dataset("data")
        if source is None:
            raise UsageError(
                "no clean dataset under data/ (looked for data/*/dataset.json); make one with: "
                "simgen render --formation circle (or name one: simgen corrupt DIR --noisy 2)"
            )
        print(f"simgen corrupt: using {source} "
              "(the clean dataset most recently written under data/)")
    else:
        source = Path(args.dir)
    obj = corrupt_dataset(source, args.out, settings, workers=args.workers, force=args.force,
                          progress=None)
    out = default_output(source, settings) if args.out is None else Path(args.out)
    n = obj["noisy_cameras"]
    what = (f"cameras 0..{n - 1} perturbed in every frame" if settings.mode == "first-n" and n
            else "no camera perturbed" if settings.mode == "first-n"
            else f"cameras 0..{n - 1} perturbed with p={settings.p}")
    print(f"simgen corrupt: wrote {out}: {len(obj['shards'])} shard(s), {obj['frames']} frames, "
          f"{what}")
    return 0


__all__: Sequence[str] = (
    "CORRUPTION_NAMES", "LIBRARY_CORRUPTIONS", "PAPER_CORRUPTIONS", "CorruptSettings",
    "airsim_map_corruption", "apply_plan", "corrupt_dataset", "corrupt_image", "plan_frame",
)
