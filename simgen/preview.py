"""A picture of one frame of a dataset (``simgen preview``).

One PNG a person can read at a glance: a row per camera with

- the RGB image; for a corrupted shard (datasets ``noisy``, ``corruption``, ``severity``) its
  title names the corruption and severity, and the clean image stands beside it, taken from
  the shard's ``rgb_clean`` when it has one, else from the clean source shard (attr ``source``
  and the ``source`` directory of ``dataset.json``);
- depth in a colour map with a scale in metres (one range for all cameras of the picture,
  invalid pixels, 0 = sky or beyond the far plane, in black);
- segmentation in the fixed palette :data:`PALETTE`, with a legend of the class names;
- for a shard rendered with ``--instances`` (root attr ``instances``), an instance panel (each
  object id in its own stable colour, :func:`instance_colours`, over the dimmed RGB, the clean
  one for a corrupted shard) and the 2-D boxes (``box_xyxy``) drawn on the RGB panel in the
  colour of their class, with the class name where the box has room; boxes of fewer visible
  pixels than :func:`min_box_pixels` (0.2 % of the image, at least 16) are left out.
  ``--no-boxes`` keeps the instance panel and leaves the boxes off.

The picture's title names the shard, frame, time and formation, and for a shard drawn through
a lens (attr ``lens``) the lens and its coefficients: its panels are the distorted images as
stored, and the boxes drawn on them are the stored pixel boxes of those images (nothing is
projected through ``K``).

``--gif`` writes every frame of a shard the same way, as an animated GIF (depth scaled over the
whole shard so colours do not flicker).

Output files: ``--out`` (default ``preview.png``, or ``preview.gif`` with ``--gif``). A
preview is a throwaway picture, so running the command again replaces a file that an earlier
``simgen preview`` wrote (recognised by its ``Software``/``comment`` tag); any other existing
file is refused unless ``--force`` is given, as everywhere in simgen.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from PIL import Image

from simgen.core.checks.gate import check_dataset, check_frame, check_shard, reading
from simgen.core.checks.rules import entry_problem, source_problem
from simgen.core.conventions import CLASS_NAMES
from simgen.core.errors import DatasetError, UsageError
from simgen.core.files import check_output, dataset_files, output_file
from simgen.core.flags import add_shared_argument
from simgen.core.lens import COEFFICIENT_NAMES, Lens, read_lens
from simgen.core.limits import MAX_FPS
from simgen.core.palette import PALETTE, class_colour, colorize_seg, instance_colours
from simgen.core.shards import BoxTable, read_attrs, read_dataset_json, sha256_file

#: Tag written into every preview, so a rerun may replace its own earlier output.
SOFTWARE_TAG = "simgen preview"
#: Layout, in pixels at :data:`DPI`: one image panel is PANEL_WIDTH wide.
DPI = 100
PANEL_WIDTH = 256
ROW_TITLE = 26  # room for each panel's title
COLORBAR = 70  # the depth scale beside the depth panel
TOP, BOTTOM = 44, 64  # figure title; class legend

#: Boxes of fewer visible pixels (``box_pixels``) than :func:`min_box_pixels` are not drawn:
#: a 240 x 320 view of the yard holds 150-600 boxes, most of a few pixels (distant containers,
#: a median of ~20 pixels); all of them would hide the image. At least MIN_BOX_PIXELS (a 4 x 4
#: patch), and at least MIN_BOX_SHARE of the image (0.2 %: ~40 boxes per 240 x 320 view).
MIN_BOX_PIXELS = 16
MIN_BOX_SHARE = 0.002
#: Box outline width, points (~1 px); drawn without antialiasing, so its pixels are the class
#: colour.
BOX_LINEWIDTH = 0.75
#: Class names written in boxes, points; only where the box is wider and taller than the label.
LABEL_FONTSIZE = 5
#: Brightness of the RGB under the instance panel's background (id 0), so objects stand out.
INSTANCE_DIM = 0.35


def min_box_pixels(height: int, width: int) -> int:
    """The fewest visible pixels of a box the preview draws, for H x W images
    (:data:`MIN_BOX_PIXELS`, :data:`MIN_BOX_SHARE`)."""
    return max(MIN_BOX_PIXELS, round(MIN_BOX_SHARE * height * width))


def colorize_instances(instance: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """The instance panel: each object in :func:`instance_colours`, elsewhere the RGB dimmed
    to :data:`INSTANCE_DIM`.

    Args:
        instance: (H, W) integer object ids, 0 = none.
        rgb: (H, W, 3) uint8 image under it.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    out = (rgb.astype(np.float32) * INSTANCE_DIM).astype(np.uint8)
    objects = instance > 0
    out[objects] = instance_colours(instance[objects])
    return out


# ---------------------------------------------------------------------------------------------
# Reading a frame


@dataclass
class CameraBoxes:
    """The 2-D boxes of one camera image, in the shard's row order.

    Attributes:
        xyxy: (B, 4) float32 x0, y0, x1, y1 in pixel edges (x1 = last column + 1).
        cls: (B,) int64 class index (of ``object_class``), -1 where the id is not in the
            shard's object table.
        ids: (B,) int64 object ids.
        pixels: (B,) int64 visible pixels.
    """

    xyxy: np.ndarray
    cls: np.ndarray
    ids: np.ndarray
    pixels: np.ndarray


@dataclass
class FrameView:
    """What one picture shows: every camera of one frame.

    Attributes:
        rgb: (N, H, W, 3) uint8, as stored (perturbed in a corrupted shard).
        clean: (N, H, W, 3) uint8 clean images, or None for a clean shard.
        depth: (N, H, W) float32 z-depth in metres, 0 = invalid.
        seg: (N, H, W) uint8 class indices.
        labels: N titles of the RGB panels (corruption and severity where perturbed).
        title: the picture's title (shard, frame, time, formation).
        instance: (N, H, W) uint16 object ids, 0 = none, or None for a shard without
            instance labels.
        boxes: N :class:`CameraBoxes`, or None for a shard without instance labels.
        class_names: the shard's class table (attr ``class_names``), for box labels.
    """

    rgb: np.ndarray
    clean: np.ndarray | None
    depth: np.ndarray
    seg: np.ndarray
    labels: list[str]
    title: str
    instance: np.ndarray | None = None
    boxes: list[CameraBoxes] | None = None
    class_names: tuple[str, ...] = CLASS_NAMES


def _is_corrupted(f: h5py.File) -> bool:
    return "noisy" in f or "rgb_clean" in f


def _clean_source(shard: Path, f: h5py.File) -> Path | None:
    """The clean shard a corrupted shard was made from, if it can be found.

    Its name is the ``file`` of attr ``source`` (else the same name); its directory is the
    ``source`` of the corrupted dataset's ``dataset.json``, as written or beside the dataset.
    """
    source = read_attrs(f).get("source")
    name = source.get("file") if isinstance(source, dict) else None
    try:
        clean_dir = read_dataset_json(shard.parent).get("source")
    except DatasetError:
        return None
    if not isinstance(clean_dir, str):
        return None
    name = name or shard.name
    if entry_problem(Path(clean_dir), name) is not None:  # only a plain shard name is followed
        return None
    candidates = [Path(clean_dir) / name, shard.parent.parent / Path(clean_dir).name / name]
    return next((c for c in candidates if c.is_file() and c.resolve() != shard.resolve()), None)


def _labels(f: h5py.File, frame: int, num_cameras: int) -> list[str]:
    """Titles of the RGB panels: ``cam 2: gaussian_noise s3`` for a perturbed camera (a
    failure too: ``cam 0: frozen s4``), ``cam 1: dropout s2, sent nothing`` where the shard's
    ``available`` is False."""
    if "noisy" not in f:
        return [f"cam {i} rgb" for i in range(num_cameras)]
    names = read_attrs(f).get("corruption_names", [])
    noisy = f["noisy"][frame]
    kind = f["corruption"][frame] if "corruption" in f else np.zeros(num_cameras, int)
    severity = f["severity"][frame] if "severity" in f else np.zeros(num_cameras, int)
    available = f["available"][frame] if "available" in f else np.ones(num_cameras, bool)
    labels = []
    for i in range(num_cameras):
        if noisy[i]:
            k = int(kind[i])
            name = names[k] if 0 <= k < len(names) else f"corruption {k}"
            gone = "" if available[i] else ", sent nothing"
            labels.append(f"cam {i}: {name} s{int(severity[i])}{gone}")
        else:
            labels.append(f"cam {i} rgb (not perturbed)")
    return labels


def lens_words(lens: Lens) -> str:
    """The title's second line under a lens, ``"\\nfisheye lens k1 k2 k3 k4 = 0.05 -0.01
    0.002 0 (distorted images)"``; empty for a pinhole."""
    if lens.model == "pinhole":
        return ""
    names = COEFFICIENT_NAMES[lens.model].replace("[", "").replace("]", "").split()
    return (f"\n{lens.model} lens {' '.join(names[:len(lens.distortion)])} = "
            f"{' '.join(f'{c:g}' for c in lens.distortion)} (distorted images)")


def has_instances(f: h5py.File) -> bool:
    """Whether a shard holds instance labels (``simgen render --instances``)."""
    return bool(read_attrs(f).get("instances", False)) and "instance" in f


def read_boxes(f: h5py.File, frame: int, num_cameras: int) -> list[CameraBoxes]:
    """The 2-D boxes of frame ``frame`` (index within the shard), one :class:`CameraBoxes` per
    camera; a box's class is the ``object_class`` of the row of ``object_id`` equal to its
    ``box_id``."""
    table = BoxTable.read(f)
    out = []
    for c in range(num_cameras):
        rows = table.rows(frame, c)
        out.append(CameraBoxes(table.xyxy[rows], table.box_class[rows], table.ids[rows],
                               table.pixels[rows]))
    return out


def read_frame(f: h5py.File, shard: Path, frame: int, clean_file: h5py.File | None) -> FrameView:
    """The :class:`FrameView` of frame ``frame`` (index within the shard) of an open shard
    (with its instance labels where the shard has them)."""
    rgb = f["rgb"][frame]
    n = rgb.shape[0]
    clean = None
    if "rgb_clean" in f:
        clean = f["rgb_clean"][frame]
    elif clean_file is not None:
        clean = clean_file["rgb"][frame]
    elif _is_corrupted(f):
        clean = np.zeros_like(rgb)  # corrupted, clean source not found: drawn black
    attrs = read_attrs(f)
    time = float(f["time"][frame]) if "time" in f else float("nan")
    global_frame = int(f["frame"][frame]) if "frame" in f else frame
    title = (f"{shard.name}  frame {frame} (dataset frame {global_frame}), t = {time:.2f} s, "
             f"formation {attrs.get('formation', '?')}{lens_words(read_lens(f))}")
    view = FrameView(rgb, clean, f["depth"][frame], f["seg"][frame], _labels(f, frame, n), title)
    if has_instances(f):
        view.instance = f["instance"][frame]
    check_frame(shard, f, frame, seg=view.seg, depth=view.depth, instance=view.instance)
    if has_instances(f):
        view.boxes = read_boxes(f, frame, n)
        view.class_names = tuple(attrs.get("class_names", CLASS_NAMES))
    return view


# ---------------------------------------------------------------------------------------------
# Drawing


def preview_size(num_cameras: int, height: int, width: int, with_clean: bool,
                 with_instances: bool = False) -> tuple[int, int]:
    """(width, height) in pixels of a preview picture."""
    columns = 3 + int(with_clean) + int(with_instances)
    panel_h = round(PANEL_WIDTH * height / width)
    return (columns * PANEL_WIDTH + COLORBAR + 40,
            TOP + num_cameras * (panel_h + ROW_TITLE) + BOTTOM)


class PreviewFigure:
    """The matplotlib figure of a preview, built once and updated frame by frame (for GIFs).

    Args:
        num_cameras, height, width: what each frame holds.
        with_clean: draw the clean-image column.
        depth_range: (min, max) metres of the depth colour map.
        with_instances: draw the instance column.
        boxes: with instances, draw the 2-D boxes on the RGB panels.
    """

    def __init__(self, num_cameras: int, height: int, width: int, with_clean: bool,
                 depth_range: tuple[float, float], with_instances: bool = False,
                 boxes: bool = True) -> None:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import LogNorm
        from matplotlib.figure import Figure
        from matplotlib.patches import Patch

        self.with_clean = with_clean
        self.with_instances = with_instances
        self.boxes = with_instances and boxes
        #: image pixels -> panel pixels
        self.scale = (PANEL_WIDTH - 6) / width
        self.min_box_pixels = min_box_pixels(height, width)
        self._box_artists: list[object] = []
        px_w, px_h = preview_size(num_cameras, height, width, with_clean, with_instances)
        self.fig = Figure(figsize=(px_w / DPI, px_h / DPI), dpi=DPI)
        FigureCanvasAgg(self.fig)  # off-screen, no pyplot state
        panel_h = round(PANEL_WIDTH * height / width)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="black")
        blank_rgb = np.zeros((height, width, 3), np.uint8)
        blank = np.zeros((height, width), np.float32)
        self.images: list[dict] = []
        self.titles: list[object] = []
        self.instance_titles: list[object] = []
        columns = (["rgb"] + (["clean"] if with_clean else []) + ["depth", "seg"]
                   + (["instance"] if with_instances else []))
        for i in range(num_cameras):
            y0 = TOP + i * (panel_h + ROW_TITLE) + ROW_TITLE  # top of the row's panels, px
            row = {}
            for c, name in enumerate(columns):
                x0 = 20 + c * PANEL_WIDTH + (COLORBAR if name in ("seg", "instance") else 0)
                ax = self.fig.add_axes([x0 / px_w, 1 - (y0 + panel_h) / px_h,
                                        (PANEL_WIDTH - 6) / px_w, panel_h / px_h])
                ax.set_axis_off()
                if name == "depth":
                    # Log scale: a perspective view spans ~20 m below to ~1 km at the horizon;
                    # a linear map would paint everything near in one colour.
                    norm = LogNorm(vmin=max(depth_range[0], 0.1),
                                   vmax=max(depth_range[1], depth_range[0] * 1.01, 0.2))
                    im = ax.imshow(np.ma.masked_equal(blank, 0), cmap=cmap, norm=norm,
                                   interpolation="nearest")
                    cax = self.fig.add_axes([(x0 + PANEL_WIDTH) / px_w,
                                             1 - (y0 + panel_h) / px_h,
                                             12 / px_w, panel_h / px_h])
                    self.fig.colorbar(im, cax=cax).set_label("depth (m)", fontsize=7)
                    cax.tick_params(labelsize=7)
                else:
                    im = ax.imshow(blank_rgb, interpolation="nearest")
                if name == "rgb" and self.boxes:
                    # Fixed limits: boxes along the border must not widen the view.
                    ax.set_xlim(-0.5, width - 0.5)
                    ax.set_ylim(height - 0.5, -0.5)
                    ax.set_autoscale_on(False)
                title = {"rgb": "", "clean": f"cam {i} clean", "depth": f"cam {i} depth",
                         "seg": f"cam {i} segmentation", "instance": ""}[name]
                text = ax.set_title(title, fontsize=8)
                if name == "rgb":
                    self.titles.append(text)
                if name == "instance":
                    self.instance_titles.append(text)
                row[name] = im
            self.images.append(row)
        self.suptitle = self.fig.suptitle("", fontsize=9, y=1 - 14 / px_h)
        handles = [Patch(color=PALETTE[k] / 255.0, label=f"{k} {name}")
                   for k, name in enumerate(CLASS_NAMES)]
        legend = "segmentation classes" + (" and box colours" if self.boxes else "")
        self.fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=7, frameon=False,
                        title=legend, title_fontsize=7)

    def update(self, view: FrameView) -> None:
        """Show the images of one frame."""
        for artist in self._box_artists:  # the previous frame's boxes (GIF)
            artist.remove()
        self._box_artists = []
        for i, row in enumerate(self.images):
            row["rgb"].set_data(view.rgb[i])
            self.titles[i].set_text(view.labels[i])
            if self.with_clean and view.clean is not None:
                row["clean"].set_data(view.clean[i])
            row["depth"].set_data(np.ma.masked_less_equal(view.depth[i], 0))
            row["seg"].set_data(colorize_seg(view.seg[i]))
            if self.with_instances and view.instance is not None:
                under = view.clean[i] if view.clean is not None else view.rgb[i]  # the labels'
                row["instance"].set_data(colorize_instances(view.instance[i], under))
                objects = np.unique(view.instance[i])
                self.instance_titles[i].set_text(
                    f"cam {i} instances ({int((objects > 0).sum())} objects)")
            if self.boxes and view.boxes is not None:
                drawn = self._draw_boxes(row["rgb"].axes, view.boxes[i], view.class_names)
                self.titles[i].set_text(f"{view.labels[i]}, {drawn} boxes")
        self.suptitle.set_text(view.title)

    def _draw_boxes(self, ax, boxes: CameraBoxes, class_names: tuple[str, ...]) -> int:
        """Outline the boxes of one camera on its RGB panel; returns how many were drawn.

        Larger boxes are drawn first, so a small object's box stays on top. A box spans pixel
        edges x0..x1, and pixel column u covers u - 0.5 .. u + 0.5 in the panel's data
        coordinates, hence the half-pixel shift.
        """
        from matplotlib.patches import Rectangle

        label_h = LABEL_FONTSIZE * DPI / 72 * 1.5  # panel px, with the label's padding
        drawn = 0
        for k in np.argsort(-boxes.pixels, kind="stable"):
            if boxes.pixels[k] < self.min_box_pixels:
                continue
            x0, y0, x1, y1 = (float(v) for v in boxes.xyxy[k])
            cls = int(boxes.cls[k])
            colour = class_colour(cls) / 255.0
            # each box and its label above every larger box and label (matplotlib otherwise
            # draws all texts after all patches: a big box's label could hide a small box)
            rect = Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False,
                             edgecolor=colour, linewidth=BOX_LINEWIDTH, antialiased=False,
                             zorder=2 + 2 * drawn)
            self._box_artists.append(ax.add_patch(rect))
            drawn += 1
            name = class_names[cls] if 0 <= cls < len(class_names) else "?"
            label_w = len(name) * LABEL_FONTSIZE * 0.6 * DPI / 72 + 4  # panel px, roughly
            if (x1 - x0) * self.scale >= label_w and (y1 - y0) * self.scale >= 2 * label_h:
                self._box_artists.append(ax.text(
                    x0 - 0.5, y0 - 0.5, name, fontsize=LABEL_FONTSIZE, ha="left", va="top",
                    color="black", clip_on=True, zorder=3 + 2 * (drawn - 1),
                    bbox={"boxstyle": "square,pad=0.15", "facecolor": colour,
                          "edgecolor": "none"}))
        return drawn

    def to_array(self) -> np.ndarray:
        """The drawn figure as (H, W, 3) uint8."""
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def save_png(self, path: Path) -> None:
        """Write the figure as a PNG tagged with :data:`SOFTWARE_TAG`."""
        self.fig.savefig(path, format="png", metadata={"Software": SOFTWARE_TAG})


def _depth_range(depth: np.ndarray) -> tuple[float, float]:
    """(min, max) of the valid depths, metres (a unit range when none is valid)."""
    valid = depth[depth > 0]
    if valid.size == 0:
        return 0.0, 1.0
    lo, hi = float(valid.min()), float(valid.max())
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


# ---------------------------------------------------------------------------------------------
# Output files


def _check_overwrite(out: Path, force: bool, shard: Path | None = None) -> None:
    """Refuse an output in the way (:func:`simgen.core.files.check_output`: a directory, a missing
    folder, a file the preview reads), and a file that is not an earlier preview unless
    ``force``."""
    inputs = [shard, *dataset_files(shard.parent)] if shard is not None else []
    check_output(out, "--out", force=force, inputs=inputs, replaceable=True)
    if not out.exists() or force:
        return
    try:
        with Image.open(out) as im:
            tag = im.info.get("Software") or im.info.get("comment")
    except (OSError, ValueError):
        tag = None
    if isinstance(tag, bytes):
        tag = tag.decode(errors="replace")
    if tag != SOFTWARE_TAG:
        raise UsageError(f"{out} exists and was not written by simgen preview; "
                         "choose another --out or pass --force to replace it")


def _open_clean(shard: Path, f: h5py.File) -> h5py.File | None:
    if "rgb_clean" in f or not _is_corrupted(f):
        return None
    source = _clean_source(shard, f)
    if source is None:
        return None
    check_shard(source)
    problem = source_problem(read_attrs(f), source, sha256_file(source))
    if problem is not None:
        raise DatasetError(f"{shard}: its clean source {problem}; preview the corrupted copy "
                           "of the dataset it came from, or make the copy again from this one "
                           "with simgen corrupt")
    return h5py.File(source, "r")


def _frames_of(f: h5py.File) -> int:
    return int(f["rgb"].shape[0])


def preview_frame(shard_path: str | os.PathLike, frame: int, out_png: str | os.PathLike,
                  force: bool = True, boxes: bool = True) -> Path:
    """Write the preview PNG of one frame of a shard.

    Args:
        shard_path: a ``shard-*.h5`` file.
        frame: frame index within the shard.
        out_png: file to write (through a temporary name).
        force: replace an existing file even if it is not an earlier preview.
        boxes: for a shard with instance labels, draw the 2-D boxes on the RGB panels.

    Returns:
        The written path.

    Raises:
        UsageError: frame out of range, or ``out_png`` exists and may not be replaced.
    """
    shard, out = Path(shard_path), Path(out_png)
    _check_overwrite(out, force, shard)
    with h5py.File(shard, "r") as f:
        frames = _frames_of(f)
        if not 0 <= frame < frames:
            raise UsageError(f"--frame {frame} is outside 0..{frames - 1} of {shard.name}")
        clean_file = _open_clean(shard, f)
        try:
            with reading(shard, f"frame {frame}"):
                view = read_frame(f, shard, frame, clean_file)
        finally:
            if clean_file is not None:
                clean_file.close()
    n, h, w = view.depth.shape
    fig = PreviewFigure(n, h, w, view.clean is not None, _depth_range(view.depth),
                        view.instance is not None, boxes)
    fig.update(view)
    with output_file(out) as tmp:
        fig.save_png(tmp)
    return out


def _views(shard: Path) -> Iterator[tuple[FrameView, tuple[float, float]]]:
    """Every frame of a shard, with the depth range over the whole shard."""
    with h5py.File(shard, "r") as f:
        clean_file = _open_clean(shard, f)
        try:
            frames = _frames_of(f)
            lo, hi = np.inf, -np.inf
            for k in range(frames):  # depth range over the whole shard, one image at a time
                with reading(shard, f"frame {k}"):
                    d = f["depth"][k]
                if (d > 0).any():
                    lo, hi = min(lo, float(d[d > 0].min())), max(hi, float(d.max()))
            depth_range = (lo, hi) if hi > lo else (0.0, 1.0)
            for k in range(frames):
                with reading(shard, f"frame {k}"):
                    view = read_frame(f, shard, k, clean_file)
                yield view, depth_range
        finally:
            if clean_file is not None:
                clean_file.close()


def preview_gif(shard_path: str | os.PathLike, out_gif: str | os.PathLike, fps: float = 5.0,
                force: bool = True, boxes: bool = True) -> Path:
    """Write every frame of a shard as an animated GIF of preview pictures.

    Args:
        shard_path: a ``shard-*.h5`` file.
        out_gif: file to write.
        fps: frames per second of the animation.
        force: replace an existing file even if it is not an earlier preview.
        boxes: for a shard with instance labels, draw the 2-D boxes on the RGB panels.
    """
    shard, out = Path(shard_path), Path(out_gif)
    _check_overwrite(out, force, shard)
    fig = None
    pictures = []
    for view, depth_range in _views(shard):
        if fig is None:
            n, h, w = view.depth.shape
            fig = PreviewFigure(n, h, w, view.clean is not None, depth_range,
                                view.instance is not None, boxes)
        fig.update(view)
        pictures.append(Image.fromarray(fig.to_array()).quantize(256))
    with output_file(out) as tmp:
        pictures[0].save(tmp, format="GIF", save_all=True, append_images=pictures[1:],
                         duration=round(1000 / fps), loop=0, comment=SOFTWARE_TAG)
    return out


def locate_frame(path: str | os.PathLike, frame: int,
                 verify: bool = False) -> tuple[Path, int]:
    """The shard and in-shard index of ``frame``, after checking the dataset
    (:func:`simgen.core.checks.gate.check_dataset`; ``verify`` adds the sha256s).

    For a dataset directory ``frame`` counts over the whole dataset (0 .. frames - 1); for a
    shard file it counts within the shard.
    """
    shards, meta = check_dataset(path, verify)
    if meta is None:
        return shards[0], frame
    counts = [int(s["frames"]) for s in meta["shards"]]
    total = sum(counts)
    if not 0 <= frame < total:
        raise UsageError(f"--frame {frame} is outside 0..{total - 1} of {path}")
    for shard, count in zip(shards, counts, strict=True):
        if frame < count:
            return shard, frame
        frame -= count
    raise AssertionError("unreachable")


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen preview``."""
    parser.add_argument("path", metavar="DIR|SHARD", help="a dataset directory or one shard")
    parser.add_argument("--frame", type=int, default=0,
                        help="frame to show: over the whole dataset for a DIR, within the shard "
                        "for a SHARD (with --gif: any frame of the shard to animate)")
    parser.add_argument("--out", default=None,
                        help="picture to write (default preview.png, or preview.gif with --gif); "
                        "an earlier preview there is replaced")
    parser.add_argument("--gif", action="store_true",
                        help="write every frame of the shard as an animated GIF")
    parser.add_argument("--fps", type=float, default=5.0, help="frames per second of the GIF")
    add_shared_argument(parser, "force", help="replace --out even if it is not an earlier preview")
    add_shared_argument(parser, "verify")
    parser.add_argument("--no-boxes", dest="boxes", action="store_false",
                        help="for a dataset rendered with --instances: leave the 2-D boxes off "
                        "the RGB panels (the instance panel stays)")


def main(args: argparse.Namespace) -> int:
    """Run ``simgen preview``; returns the exit status."""
    if not 0 < args.fps <= MAX_FPS:  # also refuses nan
        raise UsageError(f"--fps {args.fps}: must be in (0, {MAX_FPS}] frames per second")
    shard, frame = locate_frame(args.path, args.frame, args.verify)
    if args.gif:
        out = Path(args.out or "preview.gif")
        preview_gif(shard, out, fps=args.fps, force=args.force, boxes=args.boxes)
        print(f"wrote {out}: every frame of {shard}")
    else:
        out = Path(args.out or "preview.png")
        preview_frame(shard, frame, out, force=args.force, boxes=args.boxes)
        print(f"wrote {out}: frame {frame} of {shard}")
    return 0
