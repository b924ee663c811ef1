"""docs/lens.png: one pose through the pinhole, Brown-Conrady and fisheye lenses, with labels.

One row per lens (the pinhole; the ``--camera drone`` preset's Brown-Conrady; a strong
barrel; a fisheye), all on the same camera (``K`` of ``--fovy``) and pose; columns: RGB, the
classes (``seg``) and the instances, as ``simgen render --instances`` writes them (every
channel drawn through the lens by one map, :mod:`simgen.render.distort`). Prints each row's
source render size as one JSON object on its last line.

Usage: ``python scripts/lens_figure.py [--renderer filament] [--height 240 --width 320]
[--fovy 70] [--frame 0] [--out docs/lens.png]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from simgen.render.backend import select_gl_backend

select_gl_backend()  # before anything imports mujoco

import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from simgen.core.lens import DRONE_LENS  # noqa: E402

#: (row label, lens, coefficients) of every row.
ROWS = (("pinhole", "pinhole", ()),
        ("brown-conrady, drone preset", *DRONE_LENS),
        ("brown-conrady -0.3 0.09 0 0 0", "brown-conrady", (-0.3, 0.09, 0.0, 0.0, 0.0)),
        ("fisheye 0.02 -0.01 0 0", "fisheye", (0.02, -0.01, 0.0, 0.0)))
COLUMNS = ("rgb", "seg", "instances")
CAMERA = 0
LABEL_H = 14


def render_row(renderer: str, lens: str, coeffs: tuple, frame: int, height: int, width: int,
               fovy: float, tmp: Path) -> tuple[list[np.ndarray], tuple[int, int]]:
    """Camera CAMERA's RGB, seg and instance map of ``frame`` through one lens (the sensor
    stage after the lens, as in a shard); and the source render's size."""
    from simgen.core.palette import colorize_seg, instance_colours
    from simgen.formations import FormationConfig, drone_bodies
    from simgen.render import FrameSource, RenderPlan

    plan = RenderPlan(FormationConfig(frames=frame + 1, height=height, width=width,
                                      fovy_deg=fovy), frame + 1, tmp, renderer=renderer,
                      instances=True, lens=lens, distortion=coeffs)
    source = FrameSource(plan)
    try:
        pose, rgb, depth, seg = source.render(frame)
        body, yaw = drone_bodies(pose)
        labels = source.labeler.label(depth, seg, pose, source.K, body, yaw, lens=source.lens)
    finally:
        source.close()
    ids = labels.instance[CAMERA]
    inst = instance_colours(ids)
    inst[ids == 0] = 0
    return [rgb[CAMERA], colorize_seg(seg[CAMERA]), inst], source.render_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--renderer", default="filament", choices=("filament", "classic"))
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--fovy", type=float, default=70.0)
    parser.add_argument("--frame", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/lens.png"))
    args = parser.parse_args()
    h, w = args.height, args.width
    sheet = Image.new("RGB", (len(COLUMNS) * w, len(ROWS) * (h + LABEL_H)), "white")
    draw = ImageDraw.Draw(sheet)
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r, (label, lens, coeffs) in enumerate(ROWS):
            panels, size = render_row(args.renderer, lens, coeffs, args.frame, h, w,
                                      args.fovy, Path(tmp) / str(r))
            sizes[label] = f"{size[0]}x{size[1]}"
            top = r * (h + LABEL_H)
            for c, (name, panel) in enumerate(zip(COLUMNS, panels, strict=True)):
                sheet.paste(Image.fromarray(np.ascontiguousarray(panel)), (c * w, top + LABEL_H))
                draw.text((c * w + 3, top + 1), f"{label}: {name}", fill="black")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out, optimize=True)
    print(json.dumps({"out": str(args.out), "source_sizes": sizes}))


if __name__ == "__main__":
    main()
