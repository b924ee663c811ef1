"""A picture of one frame of a dataset (``simgen preview``).

One PNG a person can read at a glance: a row per camera with

- the RGB image; for a corrupted shard (datasets ``noisy``, ``corruption``, ``severity``) its
  title names the corruption and severity, and the clean image stands beside it, taken from
  the shard's ``rgb_clean`` when it has one, else from the clean source shard (attr ``source``
  and the ``source`` directory of ``dataset.json``);
- depth in a colour map with a scale in metres (one range for all cameras of the picture,
  invalid pixels, 0 = sky or beyond the far plane, in black);
- segmentation in the fixed palette :data:`PALETTE`, with a legend of the class names.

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

from simgen.conventions import CLASS_NAMES
from simgen.errors import DatasetError, UsageError
from simgen.files import atomic_path
from simgen.shards import read_attrs, read_dataset_json
from simgen.verify import check_dataset, reading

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

#: Tag written into every preview, so a rerun may replace its own earlier output.
SOFTWARE_TAG = "simgen preview"
#: Layout, in pixels at :data:`DPI`: one image panel is PANEL_WIDTH wide.
DPI = 100
PANEL_WIDTH = 256
ROW_TITLE = 26  # room for each panel's title
COLORBAR = 70  # the depth scale beside the depth panel
TOP, BOTTOM = 44, 64  # figure title; class legend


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


# ---------------------------------------------------------------------------------------------
# Reading a frame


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
    """

    rgb: np.ndarray
    clean: np.ndarray | None
    depth: np.ndarray
    seg: np.ndarray
    labels: list[str]
    title: str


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


def read_frame(f: h5py.File, shard: Path, frame: int, clean_file: h5py.File | None) -> FrameView:
    """The :class:`FrameView` of frame ``frame`` (index within the shard) of an open shard."""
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
             f"formation {attrs.get('formation', '?')}")
    return FrameView(rgb, clean, f["depth"][frame], f["seg"][frame], _labels(f, frame, n), title)


# ---------------------------------------------------------------------------------------------
# Drawing


def preview_size(num_cameras: int, height: int, width: int, with_clean: bool) -> tuple[int, int]:
    """(width, height) in pixels of a preview picture."""
    columns = 4 if with_clean else 3
    panel_h = round(PANEL_WIDTH * height / width)
    return (columns * PANEL_WIDTH + COLORBAR + 40,
            TOP + num_cameras * (panel_h + ROW_TITLE) + BOTTOM)


class PreviewFigure:
    """The matplotlib figure of a preview, built once and updated frame by frame (for GIFs).

    Args:
        num_cameras, height, width: what each frame holds.
        with_clean: draw the clean-image column.
        depth_range: (min, max) metres of the depth colour map.
    """

    def __init__(self, num_cameras: int, height: int, width: int, with_clean: bool,
                 depth_range: tuple[float, float]) -> None:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import LogNorm
        from matplotlib.figure import Figure
        from matplotlib.patches import Patch

        self.with_clean = with_clean
        px_w, px_h = preview_size(num_cameras, height, width, with_clean)
        self.fig = Figure(figsize=(px_w / DPI, px_h / DPI), dpi=DPI)
        FigureCanvasAgg(self.fig)  # off-screen, no pyplot state
        panel_h = round(PANEL_WIDTH * height / width)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="black")
        blank_rgb = np.zeros((height, width, 3), np.uint8)
        blank = np.zeros((height, width), np.float32)
        self.images: list[dict] = []
        self.titles: list[object] = []
        columns = ["rgb", "clean", "depth", "seg"] if with_clean else ["rgb", "depth", "seg"]
        for i in range(num_cameras):
            y0 = TOP + i * (panel_h + ROW_TITLE) + ROW_TITLE  # top of the row's panels, px
            row = {}
            for c, name in enumerate(columns):
                x0 = 20 + c * PANEL_WIDTH + (COLORBAR if name == "seg" else 0)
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
                title = {"rgb": "", "clean": f"cam {i} clean", "depth": f"cam {i} depth",
                         "seg": f"cam {i} segmentation"}[name]
                text = ax.set_title(title, fontsize=8)
                if name == "rgb":
                    self.titles.append(text)
                row[name] = im
            self.images.append(row)
        self.suptitle = self.fig.suptitle("", fontsize=9, y=1 - 14 / px_h)
        handles = [Patch(color=PALETTE[k] / 255.0, label=f"{k} {name}")
                   for k, name in enumerate(CLASS_NAMES)]
        self.fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=7, frameon=False,
                        title="segmentation classes", title_fontsize=7)

    def update(self, view: FrameView) -> None:
        """Show the images of one frame."""
        for i, row in enumerate(self.images):
            row["rgb"].set_data(view.rgb[i])
            self.titles[i].set_text(view.labels[i])
            if self.with_clean and view.clean is not None:
                row["clean"].set_data(view.clean[i])
            row["depth"].set_data(np.ma.masked_less_equal(view.depth[i], 0))
            row["seg"].set_data(colorize_seg(view.seg[i]))
        self.suptitle.set_text(view.title)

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


def _check_overwrite(out: Path, force: bool) -> None:
    """Refuse to replace a file that is not an earlier preview, unless ``force``."""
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
    return h5py.File(source, "r") if source is not None else None


def _frames_of(f: h5py.File) -> int:
    return int(f["rgb"].shape[0])


def preview_frame(shard_path: str | os.PathLike, frame: int, out_png: str | os.PathLike,
                  force: bool = True) -> Path:
    """Write the preview PNG of one frame of a shard.

    Args:
        shard_path: a ``shard-*.h5`` file.
        frame: frame index within the shard.
        out_png: file to write (through a temporary name).
        force: replace an existing file even if it is not an earlier preview.

    Returns:
        The written path.

    Raises:
        UsageError: frame out of range, or ``out_png`` exists and may not be replaced.
    """
    shard, out = Path(shard_path), Path(out_png)
    _check_overwrite(out, force)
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
    fig = PreviewFigure(n, h, w, view.clean is not None, _depth_range(view.depth))
    fig.update(view)
    with atomic_path(out) as tmp:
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
                force: bool = True) -> Path:
    """Write every frame of a shard as an animated GIF of preview pictures.

    Args:
        shard_path: a ``shard-*.h5`` file.
        out_gif: file to write.
        fps: frames per second of the animation.
        force: replace an existing file even if it is not an earlier preview.
    """
    shard, out = Path(shard_path), Path(out_gif)
    _check_overwrite(out, force)
    fig = None
    pictures = []
    for view, depth_range in _views(shard):
        if fig is None:
            n, h, w = view.depth.shape
            fig = PreviewFigure(n, h, w, view.clean is not None, depth_range)
        fig.update(view)
        pictures.append(Image.fromarray(fig.to_array()).quantize(256))
    with atomic_path(out) as tmp:
        pictures[0].save(tmp, format="GIF", save_all=True, append_images=pictures[1:],
                         duration=round(1000 / fps), loop=0, comment=SOFTWARE_TAG)
    return out


def locate_frame(path: str | os.PathLike, frame: int,
                 verify: bool = False) -> tuple[Path, int]:
    """The shard and in-shard index of ``frame``, after checking the dataset
    (:func:`simgen.verify.check_dataset`; ``verify`` adds the sha256s).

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
    parser.add_argument("--force", action="store_true",
                        help="replace --out even if it is not an earlier preview")
    parser.add_argument("--verify", action="store_true",
                        help="check every shard's sha256 against dataset.json first")


def main(args: argparse.Namespace) -> int:
    """Run ``simgen preview``; returns the exit status."""
    if args.fps <= 0:
        raise UsageError(f"--fps must be > 0, got {args.fps}")
    shard, frame = locate_frame(args.path, args.frame, args.verify)
    if args.gif:
        out = Path(args.out or "preview.gif")
        preview_gif(shard, out, fps=args.fps, force=args.force)
        print(f"wrote {out}: every frame of {shard}")
    else:
        out = Path(args.out or "preview.png")
        preview_frame(shard, frame, out, force=args.force)
        print(f"wrote {out}: frame {frame} of {shard}")
    return 0
