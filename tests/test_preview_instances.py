"""Preview of instance labels: the instance panel and the 2-D boxes, on a real tiny render."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from PIL import Image

from simgen.cli import main as cli_main
from simgen.core.palette import class_colour, instance_colours
from simgen.preview import (
    INSTANCE_DIM,
    PreviewFigure,
    colorize_instances,
    min_box_pixels,
    preview_frame,
    preview_size,
    read_frame,
)

H, W = 48, 64
CAMERAS = 5
FRAME = 1


@pytest.fixture(scope="module")
def rendered(instance_render) -> Path:
    """2 frames x 5 cameras of 48 x 64 in one shard, rendered with ``--instances``."""
    return instance_render


def png(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PNG"
        return np.asarray(im.convert("RGB"))


def to_png_pixel(ax, x: float, y: float, png_height: int) -> tuple[int, int]:
    """(row, column) of the picture's pixel at data point (x, y) of a panel's axes."""
    dx, dy = ax.transData.transform((x, y))  # display: origin bottom left, pixels
    return int(png_height - dy), int(dx)


def figure_of(view, boxes: bool = True) -> PreviewFigure:
    fig = PreviewFigure(CAMERAS, H, W, view.clean is not None, (1.0, 100.0),
                        with_instances=True, boxes=boxes)
    fig.update(view)
    fig.fig.canvas.draw()  # places the panels (equal aspect), so transData is the picture's
    return fig


@pytest.fixture(scope="module")
def view(rendered):
    shard = rendered / "shard-00000.h5"
    with h5py.File(shard, "r") as f:
        return read_frame(f, shard, FRAME, None)


def test_instance_colours_are_stable_distinct_and_zero_is_black():
    ids = np.arange(1, 501)
    colours = instance_colours(ids)
    assert colours.shape == (500, 3) and colours.dtype == np.uint8
    assert len({tuple(c) for c in colours}) == 500  # distinct
    assert (colours.max(axis=1) >= 0.7 * 255 - 1).all()  # vivid: none near black
    np.testing.assert_array_equal(instance_colours(np.array([[0, 7], [7, 0]], np.uint16)),
                                  [[[0, 0, 0], colours[6]], [colours[6], [0, 0, 0]]])
    # pinned: a colour changes only when someone means it to (pictures of old runs compare)
    np.testing.assert_array_equal(instance_colours(np.array([3, 412])),
                                  [[247, 204, 114], [105, 63, 195]])


def test_read_frame_has_the_shard_instances_and_boxes(rendered, view):
    with h5py.File(rendered / "shard-00000.h5", "r") as f:
        np.testing.assert_array_equal(view.instance, f["instance"][FRAME])
        classes = dict(zip(f["object_id"][()].tolist(), f["object_class"][()].tolist(),
                           strict=True))
        mine = f["box_frame"][()] == FRAME
        camera, xyxy, ids = f["box_camera"][()][mine], f["box_xyxy"][()][mine], \
            f["box_id"][()][mine]
    assert sum(len(b.ids) for b in view.boxes) == int(mine.sum()) > 0
    for c, b in enumerate(view.boxes):
        np.testing.assert_array_equal(b.xyxy, xyxy[camera == c])
        np.testing.assert_array_equal(b.ids, ids[camera == c])
        assert b.cls.tolist() == [classes[i] for i in b.ids.tolist()]


def test_preview_of_instances_has_the_panel_and_boxes_on_the_objects(rendered, view, tmp_path):
    shard = rendered / "shard-00000.h5"
    with_boxes = png(preview_frame(shard, FRAME, tmp_path / "boxes.png"))
    without = png(preview_frame(shard, FRAME, tmp_path / "plain.png", boxes=False))
    px_w, px_h = preview_size(CAMERAS, H, W, with_clean=False, with_instances=True)
    assert with_boxes.shape == without.shape == (px_h, px_w, 3)
    fig = figure_of(view)  # the same layout, for the panels' coordinates

    diff = (with_boxes != without).any(axis=-1)
    assert diff.any()
    # Every changed pixel of an RGB panel lies on a drawn box (outline or label, 3 px slack);
    # outside the RGB panels only their titles ("cam 0 rgb, 3 boxes") and the legend's title
    # ("... and box colours") change.
    near_box = np.zeros_like(diff)
    in_panels = np.zeros_like(diff)
    drawn = 0
    for c, b in enumerate(view.boxes):
        ax = fig.images[c]["rgb"].axes
        r1, c0 = to_png_pixel(ax, -0.5, H - 0.5, px_h)
        r0, c1 = to_png_pixel(ax, W - 0.5, -0.5, px_h)
        in_panels[r0:r1 + 1, c0:c1 + 1] = True
        for (x0, y0, x1, y1), pixels in zip(b.xyxy, b.pixels, strict=True):
            if pixels < min_box_pixels(H, W):
                continue
            drawn += 1
            top, left = to_png_pixel(ax, x0 - 0.5, y0 - 0.5, px_h)
            bottom, right = to_png_pixel(ax, x1 - 0.5, y1 - 0.5, px_h)
            near_box[max(top - 3, 0):bottom + 4, max(left - 3, 0):right + 4] = True
    assert drawn > 0
    assert not (diff & in_panels & ~near_box).any()
    right_of_rgb = max(to_png_pixel(fig.images[c]["rgb"].axes, W - 0.5, 0, px_h)[1]
                       for c in range(CAMERAS)) + 4
    rows = np.flatnonzero(in_panels.any(axis=1))
    assert not diff[rows[0]:rows[-1] + 1, right_of_rgb:].any()  # depth, seg, instance panels

    # The box drawn last in each camera (the smallest) is on top: the middle of its bottom
    # edge is in its class colour (the class label sits at the top, inside the box).
    checked = 0
    for c, b in enumerate(view.boxes):
        shown = np.flatnonzero(b.pixels >= min_box_pixels(H, W))
        if not len(shown):
            continue
        k = shown[np.argsort(-b.pixels[shown], kind="stable")][-1]
        x0, y0, x1, y1 = b.xyxy[k]
        row, col = to_png_pixel(fig.images[c]["rgb"].axes, (x0 + x1) / 2 - 0.5, y1 - 0.5, px_h)
        around = with_boxes[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3)
        assert (around == class_colour(int(b.cls[k]))).all(axis=1).any(), (c, k)
        checked += 1
    assert checked > 0


def test_instance_panel_shows_each_object_in_its_colour_over_dimmed_rgb(view):
    fig = figure_of(view, boxes=False)
    picture = fig.to_array()
    px_h = picture.shape[0]
    for c in range(CAMERAS):
        ids, rgb = view.instance[c], view.rgb[c]
        np.testing.assert_array_equal(fig.images[c]["instance"].get_array(),
                                      colorize_instances(ids, rgb))
        ax = fig.images[c]["instance"].axes
        # a pixel whose 3 x 3 neighbourhood is one id reads the same in the picture
        for want_object in (True, False):
            same = np.ones((H - 2, W - 2), bool)
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    same &= ids[1 + dy:H - 1 + dy, 1 + dx:W - 1 + dx] == ids[1:-1, 1:-1]
            same &= (ids[1:-1, 1:-1] > 0) == want_object
            if not same.any():
                continue
            v, u = (int(a[0]) + 1 for a in np.nonzero(same))
            row, col = to_png_pixel(ax, u, v, px_h)
            expected = (instance_colours(ids[v, u]) if want_object
                        else (rgb[v, u].astype(np.float32) * INSTANCE_DIM).astype(np.uint8))
            np.testing.assert_array_equal(picture[row, col], expected)


def test_gif_frames_carry_only_their_own_boxes(rendered):
    """Updating the figure frame by frame (the GIF) removes the previous frame's boxes."""
    shard = rendered / "shard-00000.h5"
    with h5py.File(shard, "r") as f:
        first, second = (read_frame(f, shard, k, None) for k in (0, 1))
    reused = figure_of(first)
    reused.update(second)
    np.testing.assert_array_equal(reused.to_array(), figure_of(second).to_array())


def test_cli_no_boxes_and_gif_of_instances(rendered, tmp_path, capsys):
    out = tmp_path / "p.png"
    assert cli_main(["preview", str(rendered), "--frame", "1", "--no-boxes",
                     "--out", str(out)]) == 0
    assert png(out).shape[1::-1] == preview_size(CAMERAS, H, W, False, True)
    gif = tmp_path / "p.gif"
    assert cli_main(["preview", str(rendered), "--gif", "--out", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 2 and im.size == preview_size(CAMERAS, H, W, False, True)


def test_without_instances_the_preview_is_unchanged(synthetic_dataset, tmp_path):
    data = synthetic_dataset(height=24, width=32)
    shard = data / "shard-00000.h5"
    with h5py.File(shard, "r") as f:
        view = read_frame(f, shard, 0, None)
    assert view.instance is None and view.boxes is None
    out = preview_frame(shard, 0, tmp_path / "p.png")
    with Image.open(out) as im:
        assert im.size == preview_size(5, 24, 32, with_clean=False)
    # --no-boxes is harmless where there is nothing to leave off
    assert (png(preview_frame(shard, 0, tmp_path / "q.png", boxes=False)) == png(out)).all()


def test_corrupted_copy_keeps_boxes_and_dims_the_clean_image(rendered, tmp_path):
    noisy = tmp_path / "noisy2"
    assert cli_main(["corrupt", str(rendered), "--noisy", "2", "--out", str(noisy)]) == 0
    shard = noisy / "shard-00000.h5"
    with h5py.File(shard, "r") as f, h5py.File(rendered / "shard-00000.h5", "r") as clean:
        view = read_frame(f, shard, FRAME, clean)
    assert view.clean is not None and view.boxes is not None
    fig = figure_of(view)
    for c in range(CAMERAS):  # the labels belong to the clean scene, so it lies under them
        np.testing.assert_array_equal(fig.images[c]["instance"].get_array(),
                                      colorize_instances(view.instance[c], view.clean[c]))
    out = png(preview_frame(shard, FRAME, tmp_path / "p.png"))
    assert out.shape[1::-1] == preview_size(CAMERAS, H, W, with_clean=True, with_instances=True)
