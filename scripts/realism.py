"""docs/realism.png: the same frames through the classic and the Filament renderer, the three
formations, then weathers and times of day; prints each panel's luminance statistics as one
JSON object on its last line (mean and 5th/50th/95th percentiles of Rec. 709 luma, 0..1, and
the share of clipped pixels), so a look can be judged neither washed out nor crushed.

Usage: ``python scripts/realism.py [--frame 40] [--height 480 --width 640]
[--out docs/realism.png]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from simgen.render.backend import select_gl_backend

select_gl_backend()  # before anything imports mujoco

import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from simgen.formations import FormationConfig  # noqa: E402
from simgen.harbour.look import LookConfig, sun_from_hour  # noqa: E402
from simgen.render import FrameSource, RenderPlan  # noqa: E402

#: (row label, formation, renderer, look, time of day) of every panel, a row of three.
ROWS = (
    ("circle", [("classic", "circle", "classic", None, None),
                ("filament, clear", "circle", "filament", LookConfig(), None),
                ("filament, haze", "circle", "filament", LookConfig(weather="haze"), None)]),
    ("rotation", [("classic", "rotation", "classic", None, None),
                  ("filament, clear", "rotation", "filament", LookConfig(), None),
                  ("filament, overcast", "rotation", "filament", LookConfig(weather="overcast"),
                   None)]),
    ("pose", [("classic", "pose", "classic", None, None),
              ("filament, clear", "pose", "filament", LookConfig(), None),
              ("filament, 07:00", "pose", "filament", LookConfig(), 7.0)]),
)
CAMERA = 0


def luma_stats(rgb: np.ndarray) -> dict:
    """Mean and percentiles of Rec. 709 luma (of the sRGB values, 0..1); clipped shares."""
    y = (rgb.astype(np.float64) / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
    p5, p50, p95 = np.percentile(y, [5, 50, 95])
    return {"mean": round(float(y.mean()), 3), "p5": round(float(p5), 3),
            "p50": round(float(p50), 3), "p95": round(float(p95), 3),
            "clip_hi": round(float(np.mean(rgb.max(axis=-1) >= 254)), 4),
            "clip_lo": round(float(np.mean(rgb.max(axis=-1) <= 1)), 4)}


def render_panel(formation: str, renderer: str, look: LookConfig | None, hour: float | None,
                 frame: int, height: int, width: int, tmp: Path) -> np.ndarray:
    scene = {}
    if hour is not None:
        elevation, azimuth = sun_from_hour(hour)
        scene = {"sun_elevation_deg": elevation, "sun_azimuth_deg": azimuth}
    plan = RenderPlan(FormationConfig(formation=formation, frames=frame + 1, height=height,
                                      width=width), frame + 1, tmp, scene_params=scene,
                      renderer=renderer, look=look)
    source = FrameSource(plan)
    try:
        source.set_frame(frame)
        rgb, _, _ = source.renderer.render(source.data)
    finally:
        source.close()
    return rgb[CAMERA]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", type=int, default=40)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--out", type=Path, default=Path("docs/realism.png"))
    args = parser.parse_args()
    h, w, label_h = args.height, args.width, 28
    sheet = Image.new("RGB", (3 * w, len(ROWS) * (h + label_h)), "white")
    draw = ImageDraw.Draw(sheet)
    stats = {}
    for r, (row, panels) in enumerate(ROWS):
        for c, (label, formation, renderer, look, hour) in enumerate(panels):
            rgb = render_panel(formation, renderer, look, hour, args.frame, h, w,
                               Path("/tmp/simgen-realism"))
            x, y = c * w, r * (h + label_h)
            sheet.paste(Image.fromarray(rgb), (x, y + label_h))
            key = f"{row}: {label}"
            stats[key] = luma_stats(rgb)
            s = stats[key]
            draw.text((x + 6, y + 6), f"{key}   luma mean {s['mean']:.2f}, p5 {s['p5']:.2f}, "
                      f"p95 {s['p95']:.2f}", fill="black")
            print(key, json.dumps(s), file=sys.stderr, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out, optimize=True)
    print(json.dumps({"out": str(args.out), "frame": args.frame, "camera": CAMERA,
                      "size": [h, w], "luma": stats}))


if __name__ == "__main__":
    main()
