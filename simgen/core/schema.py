"""The shard schema, declared once as data: datasets, dtypes, dimensions, attributes, keys.

The writer (:class:`simgen.core.shards.ShardWriter`), ``simgen corrupt``, ``simgen info`` and the
trainer's reader all take the schema from here; ``docs/schema.md`` is the contract in words and
holds :func:`markdown_table` verbatim (a test checks that it does).

Dimensions are named: ``F`` frames in the shard, ``N`` cameras, ``H`` x ``W`` pixels, ``K``
objects in the shard's object table, ``M`` 2-D boxes in the shard, ``D`` a lens model's
coefficients; numbers are fixed sizes.

Version 2 only adds datasets (the instance labels of ``simgen render --instances``) and keeps
every version-1 dataset as it was, so a version-1 reader reads version-2 shards. Version 3 is
a shard drawn through a lens other than the pinhole (attr ``lens``, dataset ``distortion``);
every other shard stays version 2. This simgen reads all three (:data:`READABLE_VERSIONS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

SCHEMA_VERSION = 2
#: The version of a shard whose lens is not the pinhole (attr ``lens``, dataset
#: ``distortion``): a version-2 reader would take its distorted pixels for a pinhole's, so
#: such a shard says 3 and older readers refuse it; a pinhole shard stays version 2.
LENS_SCHEMA_VERSION = 3
#: Schema versions this simgen reads.
READABLE_VERSIONS: tuple[int, ...] = (1, 2, 3)


@dataclass(frozen=True)
class Field:
    """One HDF5 dataset of a shard.

    Attributes:
        name: the dataset's name in the file.
        dtype: its numpy dtype.
        dims: its shape as dimension names (``"F"``, ``"N"``, ``"H"``, ``"W"``) or sizes.
        meaning: one line for the documentation.
        writer: ``"render"`` (every shard), ``"instances"`` (``simgen render --instances``;
            version 2) or ``"corrupt"`` (corrupted shards only).
        required: whether a shard of that writer always holds it.
    """

    name: str
    dtype: np.dtype
    dims: tuple[str | int, ...]
    meaning: str
    writer: str = "render"
    required: bool = True

    @property
    def image(self) -> bool:
        """Per-pixel data, chunked one camera image per chunk and compressed."""
        return self.dims[:4] == ("F", "N", "H", "W")

    def shape(self, frames: int, cameras: int, height: int, width: int,
              objects: int | None = None, boxes: int | None = None) -> tuple[int, ...]:
        """The concrete shape in a shard of ``frames`` x ``cameras`` images of H x W (with
        ``objects`` rows in its object table and ``boxes`` 2-D boxes; None: any)."""
        sizes = {"F": frames, "N": cameras, "H": height, "W": width, "K": objects, "M": boxes,
                 "D": None}
        return tuple(sizes[d] if isinstance(d, str) else d for d in self.dims)


def _f(name: str, dtype: type, dims: tuple[str | int, ...], meaning: str, **kw) -> Field:
    return Field(name, np.dtype(dtype), dims, meaning, **kw)


#: Every dataset a shard may hold, in the order the documentation lists them.
FIELDS: tuple[Field, ...] = (
    _f("rgb", np.uint8, ("F", "N", "H", "W", 3),
       "RGB (not BGR); after `simgen corrupt`, the perturbed image"),
    _f("depth", np.float32, ("F", "N", "H", "W"),
       "z-depth along the optical axis in metres (not ray length), 0 = invalid"),
    _f("seg", np.uint8, ("F", "N", "H", "W"), "semantic class index, table in attr `class_names`"),
    _f("pose", np.float64, ("F", "N", 4, 4), "camera-to-world, OpenCV camera axes"),
    _f("K", np.float64, ("N", 3, 3), "intrinsics (of the distorted camera under a lens), "
       "OpenCV pixel-centre convention"),
    _f("distortion", np.float64, ("N", "D"),
       "OpenCV's `distCoeffs` per camera, where attr `lens` is not `pinhole`: D = 5 "
       "(`brown-conrady`: k1 k2 p1 p2 k3) or 4 (`fisheye`: k1 k2 k3 k4); schema version 3",
       required=False),
    _f("time", np.float64, ("F",), "seconds since the trajectory's start"),
    _f("frame", np.int64, ("F",), "global frame index in the dataset"),
    _f("noisy", np.bool_, ("F", "N"), "camera perturbed in this frame", writer="corrupt"),
    _f("corruption", np.uint8, ("F", "N"),
       "index into attr `corruption_names`, 0 = \"none\"", writer="corrupt"),
    _f("severity", np.uint8, ("F", "N"), "1..5, 0 = none", writer="corrupt"),
    _f("rgb_clean", np.uint8, ("F", "N", "H", "W", 3),
       "the clean image (`simgen corrupt --keep-clean` only)", writer="corrupt", required=False),
    _f("available", np.bool_, ("F", "N"),
       "the robot sent data this frame (False: `dropout`, its rgb stored black)",
       writer="corrupt", required=False),
    # ---- simgen render --instances (schema version 2)
    _f("instance", np.uint16, ("F", "N", "H", "W"),
       "object id (a row of `object_id`), 0 = no object (sky, water, ground, road, clutter)",
       writer="instances"),
    _f("object_id", np.uint16, ("K",),
       "the objects seen in this shard: id, the same in every shard of the scene",
       writer="instances"),
    _f("object_class", np.uint8, ("K",), "class index of each object (as in `seg`)",
       writer="instances"),
    _f("object_name", np.dtype("S64"), ("K",),
       "e.g. `container/00412`, `crane/sts-1`, `drone/2` (ASCII)", writer="instances"),
    _f("object_box", np.float32, ("F", "K", 7),
       "3-D box in world coordinates per frame: centre x, y, z, size along the box's x, y, z "
       "(metres), yaw about z (radians)", writer="instances"),
    _f("box_frame", np.uint16, ("M",), "2-D boxes: frame index within the shard",
       writer="instances"),
    _f("box_camera", np.uint8, ("M",), "2-D boxes: camera", writer="instances"),
    _f("box_id", np.uint16, ("M",), "2-D boxes: object id", writer="instances"),
    _f("box_xyxy", np.float32, ("M", 4),
       "tight box of the visible pixels, x0, y0, x1, y1 in pixel edges (x1 = last column + 1)",
       writer="instances"),
    _f("box_pixels", np.int32, ("M",), "visible pixels of the object", writer="instances"),
    _f("box_truncation", np.float32, ("M",),
       "share of the object's unoccluded silhouette outside the image (0: none)",
       writer="instances"),
    _f("box_visibility", np.float32, ("M",),
       "occlusion ratio: visible pixels / unoccluded silhouette pixels inside the image "
       "(1: nothing in front)", writer="instances"),
    _f("box_corners", np.float32, ("M", 8, 2),
       "the 3-D box's corners projected to pixels (u, v), in the order of the box-frame "
       "signs (-,-,-), (-,-,+), (-,+,-), ... (+,+,+); NaN behind the camera",
       writer="instances"),
)
FIELD: Mapping[str, Field] = {f.name: f for f in FIELDS}

#: Datasets every shard holds, clean or corrupted.
CLEAN_DATASETS: tuple[str, ...] = tuple(f.name for f in FIELDS
                                        if f.writer == "render" and f.required)
#: Per-pixel datasets ``simgen render`` writes (chunked one camera image per chunk).
IMAGE_DATASETS: tuple[str, ...] = tuple(f.name for f in FIELDS
                                        if f.writer == "render" and f.image)
#: Datasets ``simgen render --instances`` adds (all or none; ``simgen corrupt`` copies them).
INSTANCE_DATASETS: tuple[str, ...] = tuple(f.name for f in FIELDS if f.writer == "instances")
#: Of those, the object table (K rows) and the 2-D boxes (M rows).
OBJECT_DATASETS: tuple[str, ...] = ("object_id", "object_class", "object_name", "object_box")
BOX_DATASETS: tuple[str, ...] = tuple(n for n in INSTANCE_DATASETS if n.startswith("box_"))
#: Datasets ``simgen corrupt`` adds (``rgb_clean`` only with ``--keep-clean``; ``available``
#: in every shard this simgen corrupts, absent from older ones: a reader takes all True).
CORRUPTION_DATASETS: tuple[str, ...] = tuple(f.name for f in FIELDS
                                             if f.writer == "corrupt" and f.required)
ADDED_DATASETS: tuple[str, ...] = tuple(f.name for f in FIELDS if f.writer == "corrupt")

#: Root attributes every shard carries -> meaning (lists and dicts are stored as JSON text).
REQUIRED_ATTRS: Mapping[str, str] = {
    "schema_version": "this schema's version",
    "formation": "circle, rotation or pose",
    "num_cameras": "N",
    "height": "H, pixels",
    "width": "W, pixels",
    "fovy_deg": "vertical field of view, degrees",
    "seed": "the run's seed",
    "shard_index": "this shard's index in the dataset",
    "class_names": "JSON list: class index -> name",
    "scene": "JSON: the harbour's layout parameters",
    "simgen_version": "the simgen that wrote it",
    "mujoco_version": "the MuJoCo that rendered it",
}
#: Root attributes of every shard a render makes -> meaning (absent from older shards: the
#: pinhole).
LENS_ATTRS: Mapping[str, str] = {
    "lens": "pinhole, brown-conrady or fisheye: the model of `distortion` (docs/lens.md)",
}
#: Where a recorded ``remake`` command names the dataset's own folder, and a corrupted one its
#: clean source (``dataset.json``'s ``source``): folders may move, and a shard's bytes must not
#: depend on where it was written or read from.
REMAKE_OUT = "{out}"
REMAKE_SOURCE = "{source}"
#: Root attributes (and ``dataset.json`` keys) a writer records beside the required ones ->
#: meaning; absent from data of simgen 0.2.0 and older, whose readers name a generic remedy.
RECORDED_ATTRS: Mapping[str, str] = {
    "remake": "the command that makes this data again, with ``{out}`` for its folder (and "
              "``{source}`` for a corrupted one's clean dataset)",
}
#: Root attributes of a shard rendered with ``--instances`` -> meaning.
INSTANCE_ATTRS: Mapping[str, str] = {
    "instances": "true: the shard holds the instance datasets",
    "thing_classes": "JSON list: the classes that have instances",
}
#: Root attributes a corrupted shard adds -> meaning.
CORRUPTION_ATTRS: Mapping[str, str] = {
    "corruption_names": "JSON list: corruption code -> name",
    "noisy_cameras": "the number of cameras perturbed (first-n mode)",
    "corruption_mode": "first-n or airsim-map",
    "source": "JSON: the clean shard's file name and sha256",
}

# ---- The corruption code table: the ``corruption`` dataset's codes and attr
# ``corruption_names`` (readers such as the trainer's metrics need only these names).

#: The 19 corruptions of imagecorruptions 1.1.2, in its order (15 common + 4 validation).
LIBRARY_CORRUPTIONS: tuple[str, ...] = (
    "gaussian_noise", "shot_noise", "impulse_noise", "defocus_blur", "glass_blur",
    "motion_blur", "zoom_blur", "snow", "frost", "fog", "brightness", "contrast",
    "elastic_transform", "pixelate", "jpeg_compression", "speckle_noise", "gaussian_blur",
    "spatter", "saturate",
)
AIRSIM_CORRUPTION = "airsim_blur_noise"
#: Depth-aware corruptions (after 3D Common Corruptions, Kar et al., CVPR 2022): they read the
#: clean shard's depth, K and poses (``simgen.corrupt.depth``).
DEPTH_CORRUPTIONS: tuple[str, ...] = ("fog_3d", "near_focus", "far_focus", "motion_blur_3d")
#: 3DCC's 2-D sensor corruptions (``simgen.corrupt.sensor``).
SENSOR_CORRUPTIONS: tuple[str, ...] = ("low_light", "iso_noise", "color_quant")
#: Camera failures (``simgen.corrupt.failures``); ``dropout`` also clears ``available``.
FAILURES: tuple[str, ...] = ("blackout", "frozen", "occlusion", "dropout")
#: Corruptions simgen implements itself (no imagecorruptions needed).
OWN_CORRUPTIONS: tuple[str, ...] = DEPTH_CORRUPTIONS + SENSOR_CORRUPTIONS + FAILURES
#: Codes of the ``corruption`` dataset: index into this list (attr ``corruption_names``).
#: Fixed across datasets, so codes from different corrupted datasets compare directly; new
#: names are only ever added at the end.
CORRUPTION_NAMES: tuple[str, ...] = ("none", *LIBRARY_CORRUPTIONS, AIRSIM_CORRUPTION,
                                     *OWN_CORRUPTIONS)
CORRUPTION_CODE: dict[str, int] = {name: i for i, name in enumerate(CORRUPTION_NAMES)}


#: Keys every ``dataset.json`` has (a corrupted dataset adds :data:`CORRUPTED_JSON_KEYS`).
DATASET_JSON_KEYS: tuple[str, ...] = ("schema_version", "formation", "seed", "num_cameras",
                                      "height", "width", "class_names", "frames", "shards")
CORRUPTED_JSON_KEYS: tuple[str, ...] = ("noisy_cameras", "corruption_mode", "source")
#: Keys of each entry of ``dataset.json``'s ``shards`` -> meaning (``arrays`` is absent from
#: datasets written before it; :func:`simgen.core.shards.shard_array_sha256s` computes it).
SHARD_ENTRY_KEYS: Mapping[str, str] = {
    "file": "the shard's file name in the dataset folder",
    "frames": "the frames it holds",
    "sha256": "sha256 of the file",
    "arrays": "dataset name -> sha256 of that dataset's uncompressed bytes in C order "
              "(compression and chunking do not change it; `simgen info --compare` reads it)",
}
#: ``dataset.json`` keys that must equal the same-named attribute of every shard.
SHARED_KEYS: tuple[str, ...] = ("formation", "seed", "num_cameras", "height", "width",
                                "class_names")


def expected_shapes(frames: int, cameras: int, height: int, width: int,
                    corrupted: bool, instances: bool = False,
                    objects: int | None = None, boxes: int | None = None,
                    ) -> dict[str, tuple[np.dtype, tuple[int | None, ...]]]:
    """name -> (dtype, shape) of every dataset a shard of this size must hold (with
    ``instances``, the instance datasets too; None in a shape: any size)."""
    names = (CLEAN_DATASETS + (CORRUPTION_DATASETS if corrupted else ())
             + (INSTANCE_DATASETS if instances else ()))
    return {n: (FIELD[n].dtype, FIELD[n].shape(frames, cameras, height, width, objects, boxes))
            for n in names}


def markdown_table() -> str:
    """The datasets as the Markdown table of ``docs/schema.md``."""
    lines = ["| dataset | dtype | shape | written by | meaning |", "|---|---|---|---|---|"]
    for f in FIELDS:
        dims = ", ".join(str(d) for d in f.dims)
        by = f.writer if f.required else f"{f.writer} (optional)"
        dtype = f"ascii ({f.dtype.str[1:]})" if f.dtype.kind == "S" else f.dtype.name
        lines.append(f"| `{f.name}` | {dtype} | {dims} | {by} | {f.meaning} |")
    return "\n".join(lines) + "\n"
