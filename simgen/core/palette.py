"""The class palette: one fixed colour per class and per object id, so that pictures of
different runs, commands and tools compare (``simgen preview``, ``simgen view``, the lab's
figures)."""

from __future__ import annotations

import numpy as np

from simgen.core.conventions import CLASS_NAMES

#: One colour per entry of CLASS_NAMES, fixed so pictures of different runs compare; classes
#: added later must get a colour here too (unknown indices are drawn magenta-black).
PALETTE = np.array(
    [
        (135, 206, 235),  # 0 sky: light blue
        (20, 60, 140),  # 1 water: dark blue
        (170, 160, 140),  # 2 ground: pale concrete
        (70, 70, 75),  # 3 road: asphalt grey
        (230, 120, 30),  # 4 container: orange
        (170, 60, 50),  # 5 building: brick red
        (250, 210, 0),  # 6 crane: yellow
        (140, 80, 200),  # 7 ship: purple
        (220, 20, 60),  # 8 vehicle: crimson
        (255, 0, 255),  # 9 drone: magenta
        (60, 180, 75),  # 10 clutter: green
    ],
    dtype=np.uint8,
)
assert len(PALETTE) == len(CLASS_NAMES), "one palette colour per class"
UNKNOWN_CLASS_COLOUR = np.array((60, 0, 60), dtype=np.uint8)


def colorize_seg(seg: np.ndarray) -> np.ndarray:
    """Segmentation in :data:`PALETTE`.

    Args:
        seg: (..., H, W) uint8 class indices.

    Returns:
        (..., H, W, 3) uint8 RGB.
    """
    table = np.tile(UNKNOWN_CLASS_COLOUR, (256, 1))
    table[: len(PALETTE)] = PALETTE
    return table[np.asarray(seg, dtype=np.uint8)]


def class_colour(cls: int) -> np.ndarray:
    """(3,) uint8: the :data:`PALETTE` colour of a class index (unknown ones as in
    :func:`colorize_seg`)."""
    return PALETTE[cls] if 0 <= cls < len(PALETTE) else UNKNOWN_CLASS_COLOUR


def instance_colours(ids: np.ndarray) -> np.ndarray:
    """A stable colour per object id, the same in every picture and shard.

    The id is hashed (SplitMix64's finaliser, whose every output bit depends on every input
    bit), so neighbouring ids, such as the containers of one stack, get unrelated colours; the
    hash picks a hue, a saturation in 0.5..1 and a value in 0.7..1, so every object is vivid
    and none near black, the colour of id 0.

    Args:
        ids: (...) integer object ids, 0 = no object.

    Returns:
        (..., 3) uint8 RGB, black where the id is 0.
    """
    from matplotlib.colors import hsv_to_rgb

    ids = np.asarray(ids)
    flat = np.atleast_1d(ids).ravel()
    z = flat.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)  # uint64 wraps, as intended
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    hue = (z >> np.uint64(48)).astype(np.float64) / 65536.0
    saturation = 0.5 + 0.5 * ((z >> np.uint64(40)) & np.uint64(0xFF)) / 255.0
    value = 0.7 + 0.3 * ((z >> np.uint64(32)) & np.uint64(0xFF)) / 255.0
    rgb = np.round(hsv_to_rgb(np.stack([hue, saturation, value], axis=-1)) * 255)
    rgb = rgb.astype(np.uint8)  # (P, 3)
    rgb[flat == 0] = 0
    return rgb.reshape(ids.shape + (3,))
