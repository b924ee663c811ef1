"""A dataset as a Rerun recording (``simgen view DIR|SHARD``): the flight in 3-D.

Writes a ``.rrd`` file that the Rerun viewer (``pip install 'simgen[view]'``, then
``rerun FILE.rrd``) opens with a time slider over the dataset's ``frame`` and ``time``:

- ``world``: the world frame, z up, metres (``ViewCoordinates.RIGHT_HAND_Z_UP``) and the class
  table as an ``AnnotationContext`` (class names, the preview's colours);
- ``world/cam{i}``: camera i's pose per frame (``Transform3D``, camera-to-world);
- ``world/cam{i}/image``: its pinhole (``Pinhole``: the shard's ``K``, width, height, OpenCV
  axes ``RDF``), under which the viewer draws the frustum; for a shard drawn through a lens
  (attr ``lens``) the same entity also holds ``lens``, ``distortion`` and ``note``
  (``AnyValues``: the model, its coefficients in OpenCV's order, and a sentence saying the
  images are distorted), and ``world/cam{i}/image/lens`` (``TextDocument``) says it in the
  viewer. Rerun's pinhole has no distortion model: it projects 3-D entities into the image
  through ``K`` alone, so a point drawn there lands off the pixel that sees it by as much as
  the lens bends that ray;
- ``world/cam{i}/image/rgb`` (``Image``), ``.../depth`` (``DepthImage``, metres, 0 =
  invalid; the 3-D view back-projects it into a point cloud), ``.../seg``
  (``SegmentationImage`` of the class index);
- with instance labels (``simgen render --instances``): ``.../instance``
  (``SegmentationImage`` of the object id, with its own ``AnnotationContext``: object names,
  the preview's instance colours), ``.../boxes`` (``Boxes2D`` of the 2-D box table, by class)
  and ``world/objects`` (``Boxes3D`` of ``object_box``, per frame: the drones move);
- for a corrupted dataset: ``status/cam{i}/noisy``, ``.../severity``, ``.../available``
  (``Scalars``, 1/0 and 0..5) and ``.../corruption`` (``TextLog``: the corruption's name,
  logged where it changes);
- with ``--compare DIR2`` (e.g. a corrupted dataset beside its clean source):
  ``world/cam{i}/image/compare`` (``Image``), DIR2's RGB of the same frame.

The file is written through a hidden temporary name and renamed when complete
(:mod:`simgen.core.files`); an existing ``--out`` needs ``--force``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import h5py
import numpy as np

from simgen.core.checks.gate import check_dataset, check_frame, reading
from simgen.core.conventions import CLASS_NAMES
from simgen.core.errors import DiskFullError, ResourceError, UsageError
from simgen.core.files import (
    atomic_path,
    check_output,
    dataset_files,
    free_bytes,
    megabytes,
    os_error_message,
    require_space,
)
from simgen.core.flags import add_shared_argument
from simgen.core.lens import COEFFICIENT_NAMES, Lens, read_lens
from simgen.core.output import add_output_flags, report
from simgen.core.selection import ShardFrames, parse_cameras, parse_frames, plan_frames
from simgen.core.shards import BoxTable, read_attrs

#: The application id the viewer groups recordings under.
APPLICATION_ID = "simgen"
#: Length of the drawn frustums, metres: visible at the harbour's scale (drones fly ~35 m up).
FRUSTUM_M = 8.0
#: Where the 3-D view's eye opens, from the ground point under the formation (metres).
EYE_OFFSET_M = np.array([-110.0, -110.0, 100.0])
#: What to install when rerun-sdk is missing.
INSTALL_HINT = "pip install 'simgen[view]' (rerun-sdk)"


def camera_path(camera: int) -> str:
    """Entity path of camera ``camera``'s pose: ``world/cam2``."""
    return f"world/cam{camera}"


def image_path(camera: int) -> str:
    """Entity path of camera ``camera``'s pinhole, parent of its images."""
    return f"{camera_path(camera)}/image"


def lens_note(lens: Lens) -> str:
    """The sentence a distorted camera's pinhole carries: its model, coefficients, and what
    Rerun does with them (nothing)."""
    names = COEFFICIENT_NAMES[lens.model].replace("[", "").replace("]", "").split()
    coeffs = ", ".join(f"{n} = {c:g}" for n, c in zip(names, lens.distortion, strict=False))
    return (f"The images are distorted: a {lens.model} lens ({coeffs}; OpenCV's distCoeffs "
            "in its order, beside K). Rerun's Pinhole holds K alone and has no distortion "
            "model, so what it projects into the image lands off the pixel that sees it by as "
            "much as the lens bends that ray; cv2.undistort with K and these coefficients "
            "gives the pinhole image.")


def status_path(camera: int) -> str:
    """Entity path of camera ``camera``'s corruption status (scalars and text)."""
    return f"status/cam{camera}"


#: Bytes a frame's images take per pixel and camera in a recording: RGB 3, depth 4, seg 1
#: (instances add 2, ``--compare`` 3); Rerun stores them raw, LZ4 adds ~10 % of framing
#: (:data:`RECORDING_OVERHEAD`), and the blueprint and static entities fit in
#: :data:`STATIC_BYTES`. Measured: 6 frames x 3 cameras of 32 x 40, 184 KB of pixels, 212 KB.
BYTES_PER_PIXEL = 3 + 4 + 1
RECORDING_OVERHEAD = 1.1
STATIC_BYTES = 1 << 20


def require_rerun() -> ModuleType:
    """The ``rerun`` module.

    Raises:
        UsageError: rerun-sdk is not installed (the message says how to install it).
    """
    # Rerun's own log lines (its file sink's errors among them) would break the one-line
    # message of a failure this module reports itself; RUST_LOG set by the user wins.
    os.environ.setdefault("RUST_LOG", "off")
    try:
        import rerun
    except ModuleNotFoundError:
        raise UsageError(f"rerun-sdk is not installed; install it with: {INSTALL_HINT}") from None
    return rerun


def _palette() -> np.ndarray:
    from simgen.core.palette import PALETTE

    return PALETTE


def class_context(rr: ModuleType, class_names: list[str]) -> Any:
    """``AnnotationContext`` of the class table: id = class index, the preview's colours."""
    palette = _palette()
    infos = [rr.AnnotationInfo(id=k, label=name,
                               color=tuple(int(c) for c in palette[k]) if k < len(palette)
                               else (60, 0, 60))
             for k, name in enumerate(class_names)]
    return rr.AnnotationContext(infos)


def instance_context(rr: ModuleType, ids: np.ndarray, names: list[str]) -> Any:
    """``AnnotationContext`` of the objects: id = object id, its name, the preview's colour."""
    from simgen.core.palette import instance_colours

    colours = instance_colours(ids)  # (K, 3) uint8
    infos = [rr.AnnotationInfo(id=int(i), label=name, color=tuple(int(c) for c in colour))
             for i, name, colour in zip(ids, names, colours, strict=True)]
    return rr.AnnotationContext([rr.AnnotationInfo(id=0, label="none", color=(0, 0, 0)), *infos])


def _objects(shards: list[Path]) -> tuple[np.ndarray, list[str]]:
    """(ids, names) of every object in the shards' object tables (ids are the same in every
    shard of a scene), sorted by id; empty without instance labels."""
    table: dict[int, str] = {}
    for shard in shards:
        with h5py.File(shard, "r") as f:
            if not read_attrs(f).get("instances") or "object_id" not in f:
                continue
            for i, name in zip(f["object_id"][()], f["object_name"][()], strict=True):
                table[int(i)] = name.decode("ascii")
    ids = np.array(sorted(table), dtype=np.int64)
    return ids, [table[int(i)] for i in ids]


def eye(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, look target) of the 3-D view's opening eye, in metres: the ground point
    under the formation, seen obliquely from :data:`EYE_OFFSET_M` away, so the drones, their
    frustums and what they see are all in view.

    Args:
        pose: (N, 4, 4) camera-to-world poses of one frame.
    """
    centre = pose[:, :3, 3].mean(axis=0)  # (3,) the formation's centre
    target = np.array([centre[0], centre[1], 0.0])
    return target + EYE_OFFSET_M, target


def blueprint(cameras: list[int], instances: bool, compare: bool,
              eye_at: tuple[np.ndarray, np.ndarray] | None = None) -> Any:
    """The default layout: the 3-D world beside a row per image kind (RGB, seg, instances
    with their 2-D boxes, ``--compare``'s RGB), a view per camera."""
    import rerun.blueprint as rrb

    def row(what: str, extra: tuple[str, ...] = ()) -> Any:
        return rrb.Horizontal(*[
            rrb.Spatial2DView(origin=image_path(c), name=f"cam {c} {what}",
                              contents=[f"$origin/{what}", *(f"$origin/{e}" for e in extra)])
            for c in cameras])

    rows = [row("rgb"), row("seg")]
    if instances:
        rows.append(row("instance", ("boxes",)))
    if compare:
        rows.append(row("compare"))
    controls = None if eye_at is None else rrb.EyeControls3D(
        position=eye_at[0], look_target=eye_at[1], eye_up=(0.0, 0.0, 1.0))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="world (z up)", eye_controls=controls),
            rrb.Vertical(*rows),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


class _Logger:
    """Logs the frames of one dataset into an open recording."""

    def __init__(self, rr: ModuleType, rec: Any, cameras: list[int]) -> None:
        self.rr, self.rec, self.cameras = rr, rec, cameras
        self.last_corruption: dict[int, str] = {}

    def static(self, f: h5py.File, class_names: list[str], objects: tuple[np.ndarray, list[str]],
               height: int, width: int) -> None:
        """World axes, class table, pinholes and the instance annotation context."""
        rr, rec = self.rr, self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world", class_context(rr, class_names), static=True)
        K = f["K"][()]  # (N, 3, 3) float64
        lens = read_lens(f)
        for c in self.cameras:
            pinhole = rr.Pinhole(image_from_camera=K[c], width=width, height=height,
                                 camera_xyz=rr.ViewCoordinates.RDF,
                                 image_plane_distance=FRUSTUM_M)
            if lens.model == "pinhole":
                rec.log(image_path(c), pinhole, static=True)
            else:  # Rerun draws K alone: the lens rides beside it, said in words too
                note = lens_note(lens)
                rec.log(image_path(c), pinhole,
                        rr.AnyValues(lens=lens.model, distortion=list(lens.distortion),
                                     note=note), static=True)
                rec.log(f"{image_path(c)}/lens", rr.TextDocument(note), static=True)
            if len(objects[0]):
                rec.log(f"{image_path(c)}/instance", instance_context(rr, *objects), static=True)

    def frame(self, f: h5py.File, boxes: BoxTable | None, local: int) -> None:
        """Every entity of frame ``local`` (in-shard index) of the open shard ``f``."""
        rr, rec = self.rr, self.rec
        rgb, depth, seg = f["rgb"][local], f["depth"][local], f["seg"][local]  # (N, H, W[, 3])
        pose = f["pose"][local]  # (N, 4, 4) camera-to-world
        instance = f["instance"][local] if boxes is not None else None  # (N, H, W) uint16
        check_frame(f.filename, f, local, seg=seg, depth=depth, instance=instance)
        for c in self.cameras:
            rec.log(camera_path(c), rr.Transform3D(translation=pose[c, :3, 3],
                                                    mat3x3=pose[c, :3, :3]))
            rec.log(f"{image_path(c)}/rgb", rr.Image(rgb[c]))
            rec.log(f"{image_path(c)}/depth", rr.DepthImage(depth[c], meter=1.0))
            rec.log(f"{image_path(c)}/seg", rr.SegmentationImage(seg[c]))
            if boxes is not None:
                rec.log(f"{image_path(c)}/instance", rr.SegmentationImage(instance[c]))
                rows = boxes.rows(local, c)
                rec.log(f"{image_path(c)}/boxes",
                        rr.Boxes2D(array=boxes.xyxy[rows], array_format=rr.Box2DFormat.XYXY,
                                   class_ids=np.maximum(boxes.box_class[rows], 0)))
        if boxes is not None:
            self._objects3d(f, local)
        if "noisy" in f:
            self._status(f, local)

    def _objects3d(self, f: h5py.File, local: int) -> None:
        rr = self.rr
        box = f["object_box"][local]  # (K, 7): centre (3), size (3) in metres, yaw (rad)
        yaw = box[:, 6].astype(np.float64)
        quaternions = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2),
                                np.cos(yaw / 2)], axis=1)  # (K, 4) xyzw about world z
        names = [n.decode("ascii") for n in f["object_name"][()]]
        self.rec.log("world/objects", rr.Boxes3D(
            centers=box[:, :3], sizes=box[:, 3:6], quaternions=quaternions,
            class_ids=f["object_class"][()], labels=names, show_labels=False))

    def _status(self, f: h5py.File, local: int) -> None:
        rr = self.rr
        names = read_attrs(f).get("corruption_names", [])
        noisy = f["noisy"][local]  # (N,) bool
        code = f["corruption"][local] if "corruption" in f else np.zeros_like(noisy, np.uint8)
        severity = f["severity"][local] if "severity" in f else np.zeros_like(noisy, np.uint8)
        available = f["available"][local] if "available" in f else np.ones_like(noisy)
        for c in self.cameras:
            self.rec.log(f"{status_path(c)}/noisy", rr.Scalars(float(noisy[c])))
            self.rec.log(f"{status_path(c)}/severity", rr.Scalars(float(severity[c])))
            self.rec.log(f"{status_path(c)}/available", rr.Scalars(float(available[c])))
            k = int(code[c])
            name = names[k] if 0 <= k < len(names) else f"corruption {k}"
            if self.last_corruption.get(c) != name:
                level = f" s{int(severity[c])}" if k else ""
                self.rec.log(f"{status_path(c)}/corruption", rr.TextLog(f"cam {c}: {name}{level}"))
                self.last_corruption[c] = name


def _open(path: str | os.PathLike, verify: bool,
          frames: slice) -> tuple[list[ShardFrames], dict | None, dict]:
    """(frame plan, dataset.json or None, first shard's attrs) of a checked dataset."""
    shards, meta = check_dataset(path, verify)
    counts = None
    if meta is None:
        with h5py.File(shards[0], "r") as f:
            counts = [f["frame"].shape[0]]
    with h5py.File(shards[0], "r") as f:
        attrs = read_attrs(f)
        attrs.setdefault("num_cameras", f["K"].shape[0])
        attrs.setdefault("height", f["rgb"].shape[2])
        attrs.setdefault("width", f["rgb"].shape[3])
    return plan_frames(shards, meta, frames, counts), meta, attrs


def _check_compare(attrs: Mapping[str, Any], other: Mapping[str, Any], compare: Path) -> None:
    for key in ("num_cameras", "height", "width"):
        if attrs.get(key) != other.get(key):
            raise UsageError(f"--compare {compare}: {key} {other.get(key)} but the dataset shown "
                             f"has {attrs.get(key)}; compare a dataset with its own corrupted "
                             "copy or clean source")


def record(path: str | os.PathLike, out: str | os.PathLike, frames: slice = slice(None),
           cameras: str | None = None, compare: str | os.PathLike | None = None,
           force: bool = False, verify: bool = False, progress: bool = False) -> dict:
    """Write the Rerun recording of a dataset (or one shard) to ``out``.

    Args:
        path: a dataset directory or one shard.
        out: the ``.rrd`` file to write (through a temporary name).
        frames: the frames to log (over the whole dataset for a directory).
        cameras: ``--cameras`` text (``"0,2"``), None for every camera.
        compare: a dataset of the same cameras and frames whose RGB is logged beside
            (``world/cam{i}/image/compare``), e.g. the clean source of a corrupted dataset.
        force: replace an existing ``out``.
        verify: check every shard's sha256 against ``dataset.json`` first.
        progress: show a progress bar (stderr), one tick per frame.

    Returns:
        ``{"out", "frames", "cameras", "instances", "compare", "bytes"}``.

    Raises:
        UsageError: rerun-sdk missing, ``out`` exists (without ``force``) or its folder does
            not, a bad selection, or a ``compare`` dataset of another size or frame count.
        DatasetError: a damaged or foreign shard (the remake command is named).
    """
    rr = require_rerun()
    from tqdm import tqdm

    out = check_output(out, "--out", force=force, what="a file",
                       inputs=[*dataset_files(path), *(dataset_files(compare) if compare else [])])
    plan, meta, attrs = _open(path, verify, frames)
    chosen = parse_cameras(cameras, int(attrs["num_cameras"]))
    total = sum(len(p.local) for p in plan)
    other_plan = None
    if compare is not None:
        other_plan, _, other_attrs = _open(compare, verify, frames)
        _check_compare(attrs, other_attrs, Path(compare))
        if sum(len(p.local) for p in other_plan) != total:
            raise UsageError(f"--compare {compare}: holds another number of frames than {path}")
    shards = [p.shard for p in plan]
    objects = _objects(shards)
    class_names = list(attrs.get("class_names", CLASS_NAMES))
    instances = bool(len(objects[0]))
    with h5py.File(plan[0].shard, "r") as f:
        first_pose = f["pose"][plan[0].local[0]][chosen]  # (n, 4, 4)
    bp = blueprint(chosen, instances, compare is not None, eye(first_pose))
    # Rerun's file sink blocks for good when a write fails (a full disk), so the space is
    # checked here, before a byte is written, and again before every frame.
    frame_bytes = len(chosen) * int(attrs["height"]) * int(attrs["width"]) * (
        BYTES_PER_PIXEL + 2 * instances + 3 * (compare is not None))
    require_space(out.parent, int(RECORDING_OVERHEAD * frame_bytes * total) + STATIC_BYTES,
                  f"the recording of {total} frames")
    with _recording_file(out) as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"simgen-view-{Path(path).name}")
        rec.save(tmp, default_blueprint=bp)
        try:
            rr.set_log_time_enabled(False, recording=rec)
            logger = _Logger(rr, rec, chosen)
            compare_frames = _compare_frames(other_plan) if other_plan else None
            with tqdm(total=total, unit="frame", desc=f"view {path}", disable=not progress,
                      dynamic_ncols=True) as bar:
                for n, part in enumerate(plan):
                    with h5py.File(part.shard, "r") as f:
                        if n == 0:
                            logger.static(f, class_names, objects, int(attrs["height"]),
                                          int(attrs["width"]))
                        has_boxes = bool(read_attrs(f).get("instances")) and "instance" in f
                        boxes = BoxTable.read(f) if has_boxes else None
                        global_frames, times = f["frame"][()], f["time"][()]
                        for local in part.local:
                            require_space(out.parent, 2 * frame_bytes + STATIC_BYTES,
                                          "the rest of the recording")
                            rec.set_time("frame", sequence=int(global_frames[local]))
                            rec.set_time("time", duration=float(times[local]))
                            with reading(part.shard, f"frame {local}"):
                                logger.frame(f, boxes, local)
                            if compare_frames is not None:
                                rgb = next(compare_frames)  # (N, H, W, 3)
                                for c in chosen:
                                    rec.log(f"{image_path(c)}/compare", rr.Image(rgb[c]))
                            bar.update(1)
            rec.flush()
        finally:
            rec.disconnect()
    return {"out": str(out), "frames": total, "cameras": chosen, "instances": instances,
            "compare": None if compare is None else str(compare), "bytes": out.stat().st_size}


@contextlib.contextmanager
def _recording_file(out: Path) -> Iterator[Path]:
    """The recording's temporary file, renamed onto ``out`` when complete. Rerun's file sink
    writes in a thread of its own and reports a full disk only as its flush failing
    (RuntimeError "File-writer thread shut down prematurely"): that, and any OS error,
    become one line and leave nothing under either name.

    Raises:
        DiskFullError: no space left (the free space named); ResourceError: another OS error.
    """
    try:
        with atomic_path(out, suffix=".rrd") as tmp:
            yield tmp
    except RuntimeError as e:
        if "File-writer" not in str(e) and "No space" not in str(e):
            raise
        raise DiskFullError(f"--out {out}: the recording could not be written (no space left: "
                            f"{megabytes(free_bytes(out.parent))} free in {out.parent}); free "
                            "space or choose another --out, then run the same command") from None
    except OSError as e:
        raise ResourceError(os_error_message(e, out)) from None


def _compare_frames(plan: list[ShardFrames]):
    """The RGB (N, H, W, 3) uint8 of each planned frame of the ``--compare`` dataset."""
    for part in plan:
        with h5py.File(part.shard, "r") as f:
            for local in part.local:
                with reading(part.shard, f"frame {local}"):
                    yield f["rgb"][local]


def viewer() -> str | None:
    """The Rerun viewer executable (``rerun``, installed with rerun-sdk), or None."""
    return shutil.which("rerun")


def spawn_viewer(rrd: Path) -> None:
    """Open ``rrd`` in the Rerun viewer, detached from this process.

    Raises:
        UsageError: no viewer, or no display to show it on (the message says what to run).
    """
    exe = viewer()
    if exe is None:
        raise UsageError(f"--spawn: no Rerun viewer on PATH; install it with {INSTALL_HINT}, "
                         f"then open the recording with: rerun {rrd}")
    if os.name == "posix" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError(f"--spawn: no display here (DISPLAY is unset); {rrd} is written: open "
                         f"it where you have one with: rerun {rrd}, or in a browser with: "
                         f"rerun --web-viewer {rrd}")
    subprocess.Popen([exe, str(rrd)], start_new_session=True,  # noqa: S603 - our own viewer
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def default_out(path: str | os.PathLike) -> Path:
    """``--out`` by default: ``circle.rrd`` for ``data/circle``, ``shard-00000.rrd`` for a
    shard, in the current folder."""
    p = Path(path)
    return Path((p.stem if p.is_file() else p.resolve().name) + ".rrd")


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen view``."""
    parser.add_argument("path", metavar="DIR|SHARD", help="a dataset directory or one shard")
    add_shared_argument(parser, "frames", help="frames to log, B excluded (over the dataset for "
                        "a DIR, within the shard for a SHARD); default all")
    parser.add_argument("--cameras", default=None, metavar="I,J,...",
                        help="cameras to log, e.g. 0,2; default all")
    parser.add_argument("--out", default=None, metavar="FILE.rrd",
                        help="recording to write (default: the dataset's name.rrd here)")
    parser.add_argument("--compare", default=None, metavar="DIR2",
                        help="log DIR2's RGB beside (world/cam{i}/image/compare): a corrupted "
                        "dataset's clean source, or the other way round")
    parser.add_argument("--spawn", action="store_true",
                        help="also open the recording in the Rerun viewer (needs a display)")
    add_shared_argument(parser, "force", help="replace an existing --out")
    add_shared_argument(parser, "verify")
    add_shared_argument(parser, "no_progress")
    add_output_flags(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen view``; returns the exit status."""
    require_rerun()
    frames = parse_frames(args.frames)
    out = Path(args.out) if args.out else default_out(args.path)
    if args.spawn and viewer() is None:
        raise UsageError(f"--spawn: no Rerun viewer on PATH; install it with {INSTALL_HINT}")
    result = record(args.path, out, frames, args.cameras, args.compare, force=args.force,
                    verify=args.verify, progress=not args.no_progress)
    what = f"{result['frames']} frames x {len(result['cameras'])} cameras"
    report(args, f"wrote {out}: {what} ({result['bytes'] / 1e6:.1f} MB); open it with: rerun "
           f"{out}", result)
    if args.spawn:
        spawn_viewer(out)
    return 0
