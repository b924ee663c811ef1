"""Every limit simgen enforces, each with its reason, declared once.

A command refuses a setting past these before any work starts; a reader refuses a dataset that
declares more (:mod:`simgen.core.checks.rules`), so a hostile or damaged file cannot make it
allocate without bound. The bounds of each setting's flag (``setting(..., high=MAX_FRAMES)``)
name these constants.
"""

from __future__ import annotations

from simgen.core.errors import UsageError

# ---------------------------------------------------------------------------------------------
# What a command makes

#: Frames of one trajectory: a million is 55 hours of flight at 5 fps (about 1.5 TB at 240x320).
MAX_FRAMES = 1_000_000
#: Drones (one camera each) of a formation, and cameras ``--noisy`` may name.
MAX_CAMERAS = 64
#: Pixels a side of an image: the offscreen framebuffer of llvmpipe (and most GPUs) holds 8192.
MAX_IMAGE_SIDE = 8192
#: Seeds are 32-bit words of numpy's SeedSequence.
MAX_SEED = 2**32 - 1
#: Shards of a dataset: shard names have five digits (``shard-00000.h5``).
MAX_SHARDS = 100_000
#: Worker processes of ``--workers``: each holds a GL context and a compiled harbour (~1 GB).
MAX_WORKERS = 256
#: GIF frame times are whole hundredths of a second: 100 fps is the fastest a GIF holds.
MAX_FPS = 100.0
#: Metres of ``--max-range``: 100 km, far past any harbour (the footprint disk's polygon is
#: built at this radius, so an unbounded one only loses precision).
MAX_RANGE_LIMIT = 1e5

# ---------------------------------------------------------------------------------------------
# What a dataset may declare (far beyond any render, small enough to hold)

#: A ``dataset.json`` larger than this is not one simgen wrote (100 000 shards take ~12 MB).
MAX_MANIFEST_BYTES = 16 << 20
#: Frames a dataset may declare: a thousand trajectories of the longest simgen renders.
MAX_DECLARED_FRAMES = 10**9
#: Segmentation classes: a class id is one uint8 pixel.
MAX_CLASSES = 256
#: Pixels of one frame of all cameras (N x H x W): a reader holds a frame's rgb, depth, seg and
#: instance at once, 10 bytes a pixel, so 2**25 pixels keep that under ~340 MB.
MAX_FRAME_PIXELS = 1 << 25
#: Pixels of one training batch (B x N x H x W after --resize): its rgb, depth and seg alone
#: take 10 bytes a pixel on the host and more as float tensors; 2**27 (64 frames of 5 cameras
#: at 640 x 640) keeps them near a GB, before the network's activations.
MAX_BATCH_PIXELS = 1 << 27
#: A dataset that is read whole (pose, the object and box tables) may declare at most this.
MAX_TABLE_BYTES = 256 << 20
#: A chunk is decompressed whole; no chunk may declare more than this.
MAX_CHUNK_BYTES = 256 << 20
#: Deflate expands at most ~1032:1; with room for small chunks and HDF5's own headers.
MAX_EXPANSION = 1100
EXPANSION_SLACK = 1 << 16
#: A root attribute (JSON settings, class names) larger than this is not simgen's.
MAX_ATTR_BYTES = 4 << 20
#: Objects (datasets, groups, links) in a shard: simgen writes about 25.
MAX_OBJECTS = 256


def check_workers(workers: object) -> None:
    """Refuse a ``--workers`` that is not an integer in 1..:data:`MAX_WORKERS`.

    Raises:
        UsageError: ``--workers 0: must be an integer in 1..256``.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise UsageError(f"--workers {workers!r}: must be an integer in 1..{MAX_WORKERS}")


def check_frame_pixels(cameras: int, height: int, width: int, *, batch: int | None = None,
                       flags: str = "--cameras {cameras} x --height {height} x --width {width}",
                       ) -> None:
    """Refuse sizes whose product nothing holds, before any work (each flag is bounded alone).

    A frame of ``cameras`` images of ``height x width`` may hold :data:`MAX_FRAME_PIXELS`
    pixels (what a render allocates a frame, and what the gate lets a reader hold); a training
    batch of ``batch`` such frames :data:`MAX_BATCH_PIXELS`.

    Args:
        cameras, height, width: the sizes.
        batch: frames of one training step, None for a single frame.
        flags: the flags as the message names them (``str.format`` of the sizes).

    Raises:
        UsageError: ``--cameras 64 x --height 8192 x --width 8192 is 4294967296 pixels a
            frame, more than 33554432 ...``.
    """
    pixels = cameras * height * width * (batch or 1)
    limit, what = (MAX_FRAME_PIXELS, "a frame") if batch is None else (MAX_BATCH_PIXELS,
                                                                        "a batch")
    if pixels > limit:
        named = flags.format(cameras=cameras, height=height, width=width, batch=batch)
        raise UsageError(f"{named} is {pixels} pixels {what}, more than the {limit} "
                         f"simgen holds ({limit * 10 >> 20} MB at 10 bytes a pixel); lower them")
