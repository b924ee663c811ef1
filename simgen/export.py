"""A dataset's instance labels in other tools' formats (``simgen export coco``).

COCO (the ``instances_*.json`` of the COCO detection challenge, read by
``pycocotools.coco.COCO``, detectron2, mmdetection, torchvision's references) from a dataset
rendered with ``simgen render --instances`` (schema version 2):

- ``images``: one per (shard, frame, camera), ids 1, 2, ... in that order, with ``width``,
  ``height``, ``file_name`` and simgen's keys ``shard`` (file name), ``frame`` (index within
  the shard), ``global_frame`` (the shard's ``frame`` dataset) and ``camera``. ``file_name``
  is ``shard-00003.h5#frame=4&camera=2`` (the shard, then the sample as a URL fragment; the
  image is ``rgb[4, 2]`` of that shard), or, with ``images_dir``, the PNG written there,
  relative to it: ``shard-00003/f0004_c2.png``. An image of a shard drawn through a lens
  (attr ``lens`` other than ``pinhole``) also has ``lens``: ``{"model", "distortion", "K"}``,
  the model, its coefficients in OpenCV's order (``distCoeffs``: ``k1 k2 p1 p2 k3`` or
  ``k1 k2 k3 k4``) and the camera's 3 x 3 ``K``, float64 as stored, so ``cv2.undistort``
  (``cv2.fisheye.undistortImage``) takes them as they are; its pixels, masks and boxes are
  the distorted image's. An image without ``lens`` is a pinhole's.
- ``categories``: the shards' ``thing_classes``, each with the id of its index in
  ``class_names`` (so ``category_id`` equals the ``seg`` value of the object's pixels).
- ``annotations``: one per row of a shard's 2-D box table with ``box_pixels > 0``, ids 1, 2,
  ...: ``image_id``, ``category_id``, ``bbox`` ``[x, y, w, h]`` in pixel edges (COCO's and
  simgen's convention: the box ``[x0, x1) x [y0, y1)`` of whole pixels), ``area`` (the
  mask's pixel count), ``iscrowd`` 0, ``segmentation`` (compressed RLE of ``instance ==
  object_id``, ``counts`` as text), and simgen's keys ``object_id``, ``object_name``,
  ``truncation``, ``visibility``, ``box3d`` (``[cx, cy, cz, sx, sy, sz, yaw]`` of
  ``object_box`` in that frame: metres, radians, world frame) and ``corners`` (the 3-D box's
  8 corners projected to pixels ``[u, v]``, ``null`` for a corner behind the camera).
- ``info`` (simgen's version, the dataset, the date) and ``licenses`` ``[]``.

Floats are written with float32's shortest exact digits (the lens's with float64's). Every
output goes through a hidden temporary name and a rename (:mod:`simgen.core.files`): an
interrupted or failed export leaves neither the JSON nor any PNG it had written.
"""

from __future__ import annotations

import argparse
import datetime
import errno
import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from PIL import Image
from pycocotools import mask as mask_utils

from simgen import __version__
from simgen.core.checks.gate import check_dataset, check_frame, reading
from simgen.core.errors import DatasetError, DiskFullError, ResourceError, UsageError
from simgen.core.files import (
    atomic_path,
    check_output,
    check_outside,
    dataset_files,
    free_bytes,
    megabytes,
    os_error_message,
    write_text_atomic,
)
from simgen.core.flags import add_shared_argument
from simgen.core.lens import read_lens
from simgen.core.output import add_output_flags, report
from simgen.core.schema import INSTANCE_DATASETS
from simgen.core.shards import read_attrs

#: COCO's ``supercategory`` of each thing class (a class not listed gets :data:`OTHER`).
SUPERCATEGORY: Mapping[str, str] = {
    "container": "cargo",
    "building": "structure",
    "crane": "structure",
    "ship": "vehicle",
    "vehicle": "vehicle",
    "drone": "vehicle",
}
OTHER = "object"
#: Errors of a write that the disk, not the data, made fail.
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def sample_name(shard: str, frame: int, camera: int) -> str:
    """``file_name`` of an image kept in its shard: ``shard-00003.h5#frame=4&camera=2``."""
    return f"{shard}#frame={frame}&camera={camera}"


def png_name(shard: str, frame: int, camera: int) -> str:
    """``file_name`` of an image written with ``--images``: ``shard-00003/f0004_c2.png``."""
    return f"{Path(shard).stem}/f{frame:04d}_c{camera}.png"


def _floats(a: np.ndarray) -> Any:
    """A float32 array as nested lists of Python floats with float32's shortest digits
    (``12.3``, not ``12.300000190734863``); NaN becomes None (JSON ``null``)."""
    a = np.asarray(a, dtype=np.float32)
    if a.ndim:
        return [_floats(x) for x in a]
    return None if np.isnan(a) else float(str(a))


# ---------------------------------------------------------------------------------------------
# What the dataset holds


def _instances_command(directory: Path, meta: Mapping[str, Any]) -> str:
    """The ``simgen render --instances`` command that renders ``directory``'s data again,
    with instance labels, into ``DIRECTORY-instances``."""
    settings = meta.get("render")
    out = f"{directory}-instances"
    if not isinstance(settings, Mapping):
        return f"simgen render --instances ... --out {out} (with the flags that made it)"
    from simgen.render.shard import render_command

    try:
        command = render_command({**settings, "instances": True}, out)
    except Exception:  # noqa: BLE001 - settings from a file anyone may have written
        return f"simgen render --instances ... --out {out} (with the flags that made it)"
    if "--instances" not in command.split():
        command = command.replace("simgen render", "simgen render --instances", 1)
    return command


def _thing_classes(shards: list[Path], directory: Path,
                   meta: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """(class_names, thing_classes) of the dataset, after checking every shard holds the
    instance datasets.

    Raises:
        UsageError: a shard was rendered without ``--instances`` (the remedy is named).
        DatasetError: a shard claims instances but lacks some of them, or the shards
            disagree on their thing classes.
    """
    found: tuple[list[str], list[str]] | None = None
    for shard in shards:
        with h5py.File(shard, "r") as f:
            attrs = read_attrs(f)
            if not attrs.get("instances"):
                raise UsageError(f"{directory}: has no instance labels (rendered without "
                                 "--instances); re-render it with: "
                                 f"{_instances_command(directory, meta)}")
            missing = [n for n in INSTANCE_DATASETS if n not in f]
            if missing:
                raise DatasetError(f"{shard}: attr instances is true but it lacks "
                                   f"{', '.join(missing)}; re-render it with: "
                                   f"{_instances_command(directory, meta)}")
            names, things = attrs.get("class_names"), attrs.get("thing_classes")
            if not (isinstance(names, list) and isinstance(things, list)
                    and all(isinstance(c, str) and c in names for c in things)):
                raise DatasetError(f"{shard}: attr thing_classes {str(things)[:60]!r} is not a "
                                   "list of its class_names; re-render it with: "
                                   f"{_instances_command(directory, meta)}")
            classes = (list(names), list(things))
        if found is not None and classes != found:
            raise DatasetError(f"{shard}: thing_classes {classes[1]} but {shards[0].name} has "
                               f"{found[1]}: a shard of another dataset")
        found = classes
    assert found is not None, "check_dataset lists at least one shard"
    return found


def categories(class_names: list[str], thing_classes: list[str]) -> list[dict]:
    """COCO ``categories``: the thing classes, id = index in ``class_names``."""
    unknown = [c for c in thing_classes if c not in class_names]
    if unknown:
        raise DatasetError(f"thing_classes {unknown} are not in class_names {class_names}")
    return [{"id": class_names.index(c), "name": c, "supercategory": SUPERCATEGORY.get(c, OTHER)}
            for c in thing_classes]


# ---------------------------------------------------------------------------------------------
# One shard


def _annotations(instance: np.ndarray, rows: np.ndarray, boxes: Mapping[str, np.ndarray],
                 objects: Mapping[str, np.ndarray], row_of: Mapping[int, int],
                 frame: int) -> Iterator[dict]:
    """The COCO annotations (without ``id`` and ``image_id``) of one image.

    Args:
        instance: (H, W) uint16 object id per pixel, 0 = none.
        rows: indices into the shard's box table of this image's boxes.
        boxes: the shard's ``box_*`` datasets, (M, ...).
        objects: the shard's ``object_*`` datasets, (K, ...) (``object_box`` (F, K, 7)).
        row_of: object id -> row of the object table.
        frame: frame index within the shard.
    """
    rows = rows[boxes["box_pixels"][rows] > 0]
    if rows.size == 0:
        return
    ids = boxes["box_id"][rows]  # (B,)
    masks = instance[:, :, None] == ids[None, None, :]  # (H, W, B) bool
    rles = mask_utils.encode(np.asfortranarray(masks.astype(np.uint8)))  # COCO's layout
    areas = masks.sum(axis=(0, 1))  # (B,) pixels
    for m, object_id, rle, area in zip(rows, ids, rles, areas, strict=True):
        k = row_of[int(object_id)]
        x0, y0, x1, y1 = boxes["box_xyxy"][m]  # pixel edges: x1 = last column + 1
        yield {
            "category_id": int(objects["object_class"][k]),
            "bbox": _floats(np.array([x0, y0, x1 - x0, y1 - y0])),
            "area": int(area),
            "iscrowd": 0,
            "segmentation": {"size": [int(s) for s in rle["size"]],
                             "counts": rle["counts"].decode("ascii")},
            "object_id": int(object_id),
            "object_name": objects["object_name"][k].decode("ascii"),
            "truncation": _floats(boxes["box_truncation"][m]),
            "visibility": _floats(boxes["box_visibility"][m]),
            "box3d": _floats(objects["object_box"][frame, k]),
            "corners": _floats(boxes["box_corners"][m]),
        }


class _PngWriter:
    """The PNGs of one export under ``root``, each written through a temporary name.

    Used as a context manager: when the block raises, every PNG it wrote and every folder it
    made (``root`` included) is removed again.
    """

    def __init__(self, root: Path) -> None:
        self.root = root
        self.files: list[Path] = []
        self.dirs: list[Path] = []

    def __enter__(self) -> _PngWriter:
        with _disk(self.root):
            self._mkdirs(self.root)
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if kind is None:
            return
        for path in self.files:
            path.unlink(missing_ok=True)
        for folder in reversed(self.dirs):
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()

    def _mkdirs(self, folder: Path) -> None:
        missing = [d for d in (folder, *folder.parents) if not d.exists()]
        for d in reversed(missing):
            d.mkdir()
            self.dirs.append(d)

    def write(self, name: str, rgb: np.ndarray) -> None:
        """Write ``rgb`` ((H, W, 3) uint8) as the PNG ``root/name``."""
        path = self.root / name
        with _disk(path):
            self._mkdirs(path.parent)
        with _disk(path), atomic_path(path) as tmp:
            Image.fromarray(rgb).save(tmp, format="PNG")
        self.files.append(path)


@contextmanager
def _disk(path: Path) -> Iterator[None]:
    """Turn a full disk while writing ``path`` into :class:`DiskFullError`, and any other OS
    error (a read-only file system, permission denied) into one line."""
    try:
        yield
    except OSError as e:
        if e.errno not in DISK_FULL_ERRNOS:
            raise ResourceError(os_error_message(e, path)) from None
        raise DiskFullError(f"no space left writing {path} ({megabytes(free_bytes(path))} "
                            "free); free space and run the export again") from None


def _lenses(f: h5py.File) -> list[dict]:
    """Per camera, the ``lens`` key of its images (module docstring); ``{}`` for a pinhole."""
    lens = read_lens(f)
    cameras = f["K"].shape[0]
    if lens.model == "pinhole":
        return [{} for _ in range(cameras)]
    return [{"lens": {"model": lens.model, "distortion": [float(c) for c in row],
                      "K": np.asarray(k, np.float64).tolist()}}
            for row, k in zip(f["distortion"][()], f["K"][()], strict=True)]


def _export_shard(shard: Path, first_image: int, first_annotation: int,
                  writer: _PngWriter | None, tick) -> tuple[list[dict], list[dict]]:
    """(images, annotations) of one shard, ids counted on from the given ones."""
    images: list[dict] = []
    annotations: list[dict] = []
    with h5py.File(shard, "r") as f:
        with reading(shard, "the object and box tables"):
            boxes = {n: f[n][()] for n in INSTANCE_DATASETS if n.startswith("box_")}
            objects = {n: f[n][()] for n in INSTANCE_DATASETS if n.startswith("object_")}
            global_frames = f["frame"][()]
            lenses = _lenses(f)
        frames, cameras, height, width = f["instance"].shape
        row_of = {int(i): k for k, i in enumerate(objects["object_id"])}
        image_rows: dict[tuple[int, int], list[int]] = {}
        for m, key in enumerate(zip(boxes["box_frame"].tolist(), boxes["box_camera"].tolist(),
                                    strict=True)):
            image_rows.setdefault(key, []).append(m)
        for frame in range(frames):
            with reading(shard, f"frame {frame}"):
                instance = f["instance"][frame]  # (N, H, W)
                rgb = f["rgb"][frame] if writer is not None else None  # (N, H, W, 3)
                seg, depth = f["seg"][frame], f["depth"][frame]
            check_frame(shard, f, frame, seg=seg, depth=depth, instance=instance)
            for camera in range(cameras):
                image_id = first_image + len(images)
                name = (sample_name(shard.name, frame, camera) if writer is None
                        else png_name(shard.name, frame, camera))
                if writer is not None:
                    writer.write(name, rgb[camera])
                images.append({"id": image_id, "width": int(width), "height": int(height),
                               "file_name": name, "shard": shard.name, "frame": frame,
                               "global_frame": int(global_frames[frame]), "camera": camera,
                               **lenses[camera]})
                rows = np.array(image_rows.get((frame, camera), []), dtype=np.int64)
                for ann in _annotations(instance[camera], rows, boxes, objects, row_of, frame):
                    annotations.append({"id": first_annotation + len(annotations),
                                        "image_id": image_id, **ann})
            tick(1)
    return images, annotations


# ---------------------------------------------------------------------------------------------
# The dataset


def _open(path: str | os.PathLike, verify: bool) -> tuple[Path, list[Path], dict, list[dict]]:
    """(directory, shards, dataset.json, categories) of a dataset checked for export."""
    directory = Path(path)
    if not directory.is_dir():
        raise UsageError(f"{directory}: not a dataset directory (export reads a directory of "
                         "shards and dataset.json, as simgen render --instances writes it)")
    shards, meta = check_dataset(directory, verify)
    assert meta is not None, "a directory has a dataset.json"
    class_names, thing_classes = _thing_classes(shards, directory, meta)
    return directory, shards, meta, categories(class_names, thing_classes)


@contextmanager
def _png_writer(images_dir: str | os.PathLike | None, shards: list[Path],
                force: bool) -> Iterator[_PngWriter | None]:
    """The PNG writer of ``--images`` (None without), after refusing folders in the way."""
    if images_dir is None:
        yield None
        return
    root = Path(images_dir)
    if root.exists() and not root.is_dir():
        raise UsageError(f"--images {root} exists and is not a directory")
    check_outside(root, "--images", shards)
    if not root.parent.is_dir():
        raise UsageError(f"--images {root}: there is no folder {root.parent}; create it or "
                         "choose another --images")
    for shard in shards:
        folder = root / Path(png_name(shard.name, 0, 0)).parent
        if folder.exists() and not force:
            raise UsageError(f"{folder} already holds images of {shard.name}; add --force to "
                             "overwrite them, or choose another --images")
    with _PngWriter(root) as writer:
        yield writer


def _coco(directory: Path, shards: list[Path], meta: Mapping[str, Any], cats: list[dict],
          writer: _PngWriter | None, progress: bool) -> dict:
    """The COCO dict of a checked dataset (PNGs through ``writer`` where given)."""
    from tqdm import tqdm

    images: list[dict] = []
    annotations: list[dict] = []
    total = sum(int(s["frames"]) for s in meta["shards"])
    with tqdm(total=total, unit="frame", desc=f"export {directory}", disable=not progress,
              dynamic_ncols=True) as bar:
        for shard in shards:
            more_images, more_annotations = _export_shard(
                shard, len(images) + 1, len(annotations) + 1, writer, bar.update)
            images += more_images
            annotations += more_annotations
    now = datetime.datetime.now(datetime.timezone.utc)
    return {
        "info": {
            "description": f"simgen instance labels of {directory}",
            "version": __version__,
            "simgen_version": __version__,
            "dataset": str(directory),
            "year": now.year,
            "date_created": now.isoformat(timespec="seconds"),
        },
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": cats,
    }


def coco_of_dataset(path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                    force: bool = False, verify: bool = False, progress: bool = False) -> dict:
    """The COCO instances dict of a dataset rendered with ``--instances``.

    Args:
        path: the dataset directory.
        images_dir: write every RGB image there as ``shard-00003/f0004_c2.png`` and name it
            so in ``file_name``; None: ``file_name`` names the sample in its shard.
        force: write into ``images_dir`` folders that already hold a shard's images.
        verify: check every shard's sha256 against ``dataset.json`` first.
        progress: show a progress bar (on stderr), one tick per frame.

    Returns:
        ``{"info", "licenses", "images", "annotations", "categories"}``, JSON-ready.

    Raises:
        UsageError: not a dataset directory, no instance labels (the message names the
            ``simgen render --instances`` command), or image folders in the way.
        DatasetError: a damaged or foreign shard.
        DiskFullError: the disk filled while writing PNGs.

    A failure leaves none of the PNGs it wrote.
    """
    directory, shards, meta, cats = _open(path, verify)
    with _png_writer(images_dir, shards, force) as writer:
        return _coco(directory, shards, meta, cats, writer, progress)


def export_coco(path: str | os.PathLike, out: str | os.PathLike,
                images_dir: str | os.PathLike | None = None, force: bool = False,
                verify: bool = False, progress: bool = False) -> dict:
    """Write the COCO instances JSON of a dataset (see :func:`coco_of_dataset`).

    Args:
        path: the dataset directory (rendered with ``--instances``).
        out: the JSON file to write (through a temporary name).
        images_dir: also write the RGB images there as PNGs.
        force: replace an existing ``out`` and existing image folders' PNGs.
        verify: check every shard's sha256 first.
        progress: show a progress bar.

    Returns:
        The COCO dict written.

    Raises:
        UsageError: ``out`` exists (without ``force``) or its folder does not, and as
            :func:`coco_of_dataset`. A failure leaves neither the JSON nor a PNG.
    """
    out = check_output(out, "--out", force=force, inputs=dataset_files(path))
    directory, shards, meta, cats = _open(path, verify)
    with _png_writer(images_dir, shards, force) as writer:
        coco = _coco(directory, shards, meta, cats, writer, progress)
        with _disk(out):
            write_text_atomic(out, json.dumps(coco, allow_nan=False))
    return coco


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen export``: one subcommand per format."""
    formats = parser.add_subparsers(dest="format", metavar="FORMAT", required=True)
    coco = formats.add_parser(
        "coco", formatter_class=parser.formatter_class,
        help="COCO instances JSON (boxes, RLE masks) of a dataset rendered with --instances",
        description="COCO instances JSON of a dataset rendered with simgen render --instances: "
        "an image per (shard, frame, camera), an annotation per visible object with box, RLE "
        "mask, class and simgen's 3-D box, truncation and visibility")
    coco.add_argument("dir", metavar="DIR", help="dataset directory (simgen render --instances)")
    coco.add_argument("--out", required=True, metavar="FILE.json", help="the JSON to write")
    coco.add_argument("--images", metavar="IMAGES_DIR",
                      help="also write every RGB image as IMAGES_DIR/shard-00003/f0004_c2.png "
                      "(file_name relative to it); without: file_name is "
                      "shard-00003.h5#frame=4&camera=2")
    add_shared_argument(coco, "force", help="replace an existing --out and existing PNGs")
    add_shared_argument(coco, "verify")
    add_shared_argument(coco, "no_progress")
    add_output_flags(coco)
    from simgen import export_hf

    export_hf.add_parser(formats, parser.formatter_class)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen export``; returns the exit status."""
    if args.format == "hf":
        from simgen import export_hf

        return export_hf.main(args)
    coco = export_coco(args.dir, args.out, images_dir=args.images, force=args.force,
                       verify=args.verify, progress=not args.no_progress)
    where = f", PNGs in {args.images}" if args.images else ""
    report(args, f"wrote {args.out}: {len(coco['images'])} images, {len(coco['annotations'])} "
           f"annotations of {len(coco['categories'])} categories{where}",
           {"out": str(args.out), "images": len(coco["images"]),
            "annotations": len(coco["annotations"]), "categories": len(coco["categories"]),
            "images_dir": args.images})
    return 0
