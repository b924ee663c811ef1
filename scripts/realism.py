"""docs/realism.png: the look before and after, side by side on the same frames.

One row per view (the three formations with Filament, then the classic renderer); columns:
``before`` (the simgen checked out at ``--before TREE``, e.g. ``git worktree add
../simgen-main main``; rendered by this script in a subprocess with that tree first on the
path), ``after`` (this tree), and a variant of this tree (another weather, the drone camera, a
time of day). Below them, crops at 2x of what gives a render away: roofs, empty bays, the
horizon, vehicles, a crane and water, each from the plain panel and camera that shows most of it
(a window found from the after panel's segmentation; the before crop is the same window of the
same frame). Prints each panel's luminance statistics as one JSON object on its last line
(mean and 5th/50th/95th percentiles of Rec. 709 luma, 0..1, and the share of clipped pixels),
so a look can be judged neither washed out nor crushed.

Usage: ``python scripts/realism.py [--before TREE] [--frame 40] [--height 480 --width 640]
[--out docs/realism.png]`` (without ``--before`` the before column is left out).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from simgen.render.backend import select_gl_backend

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from checkout import checkout_problem  # noqa: E402  (bench/checkout.py)

select_gl_backend()  # before anything imports mujoco

import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

#: (row label, formation, renderer) of every row; a panel spec adds weather, hour, camera.
ROWS = (("circle", "circle", "filament"), ("rotation", "rotation", "filament"),
        ("pose", "pose", "filament"), ("classic, circle", "circle", "classic"))
#: The third column of each row: (label, weather, time of day, camera).
VARIANTS = (("overcast", "overcast", None, "paper"), ("haze", "haze", None, "paper"),
            ("07:00, drone camera", "clear", 7.0, "drone"), ("drone camera", None, None,
                                                            "drone"))
CAMERA = 0


def luma_stats(rgb: np.ndarray) -> dict:
    """Mean and percentiles of Rec. 709 luma (of the sRGB values, 0..1); clipped shares."""
    y = (rgb.astype(np.float64) / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
    p5, p50, p95 = np.percentile(y, [5, 50, 95])
    return {"mean": round(float(y.mean()), 3), "p5": round(float(p5), 3),
            "p50": round(float(p50), 3), "p95": round(float(p95), 3),
            "clip_hi": round(float(np.mean(rgb.max(axis=-1) >= 254)), 4),
            "clip_lo": round(float(np.mean(rgb.max(axis=-1) <= 1)), 4)}


#: The crops: (label, class names the window should hold most of, where it may sit). "top":
#: the top of the frame with most sky (the horizon); "yard": ground next to containers (empty
#: bays); "asphalt": vehicles in a window mostly road (trucks, cars, a car park where seen).
CROPS = (("roofs", ("container",), None), ("empty bays", ("ground",), "yard"),
         ("horizon", None, "top"), ("vehicles", ("vehicle",), "asphalt"),
         ("crane", ("crane",), None), ("water", ("water",), None))
#: A crop's window is this share of the frame's height and width, shown at twice its size.
CROP_SHARE = 0.25


def render_panel(spec: dict, frame: int, height: int, width: int, tmp: Path,
                 every_camera: bool = False):
    """Camera CAMERA's RGB of ``frame`` for a panel spec (formation, renderer, weather, hour,
    camera), with whatever simgen is on the path; with ``every_camera`` every camera's RGB
    and seg, (N, H, W, 3) and (N, H, W)."""
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig, sun_from_hour
    from simgen.render import FrameSource, RenderPlan

    scene = {}
    if spec["hour"] is not None:
        elevation, azimuth = sun_from_hour(spec["hour"])
        scene = {"sun_elevation_deg": elevation, "sun_azimuth_deg": azimuth}
    look = None
    if spec["renderer"] == "filament":
        look = LookConfig(weather=spec["weather"] or "clear")
    extra = {} if spec["camera"] == "paper" else {"camera": spec["camera"]}
    plan = RenderPlan(FormationConfig(formation=spec["formation"], frames=frame + 1,
                                      height=height, width=width), frame + 1, tmp,
                      scene_params=scene, renderer=spec["renderer"], look=look, **extra)
    source = FrameSource(plan)
    try:
        if hasattr(source, "lens_map"):  # the lens (the drone camera's), then the sensor
            _, rgb, _, seg = source.render(frame)
        else:  # a simgen of --before that predates lenses
            source.set_frame(frame)
            rgb, _, seg = source.renderer.render(source.data)
            if getattr(source, "sensor", None) is not None:  # the camera's sensor stage
                rgb = source.sensor(rgb, frame)
    finally:
        source.close()
    return (rgb, seg) if every_camera else rgb[CAMERA]


def _box_sum(mask: np.ndarray, ch: int, cw: int) -> np.ndarray:
    """Sum of ``mask`` over every ch x cw window (top-left corners)."""
    c = np.pad(mask.astype(np.int64), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    return c[ch:, cw:] - c[:-ch, cw:] - c[ch:, :-cw] + c[:-ch, :-cw]


def crop_windows(segs: list[np.ndarray]) -> list[tuple[int, int, int, int]]:
    """(panel, camera, top row, left column) of each of :data:`CROPS`: the window that holds
    most of its classes among every camera of the panels ``segs`` ((N, H, W) each; ties:
    the first)."""
    from simgen.core.conventions import CLASS_INDEX

    h, w = segs[0].shape[1:]
    segs = [(p, cam, seg) for p, cams in enumerate(segs) for cam, seg in enumerate(cams)]
    ch, cw = max(2, int(h * CROP_SHARE)), max(2, int(w * CROP_SHARE))
    out = []
    for _, classes, where in CROPS:
        best = (-1.0, 0, 0, 0, 0)
        for p, cam, seg in segs:
            if classes is None:  # the horizon: the middle of the top of the frame with most sky
                score = np.zeros((h - ch + 1, w - cw + 1))
                top = seg[:ch, (w - cw) // 2:(w - cw) // 2 + cw]
                score[0, (w - cw) // 2] = 1.0 + float((top == CLASS_INDEX["sky"]).sum())
            else:
                mask = np.isin(seg, [CLASS_INDEX[c] for c in classes])
                score = _box_sum(mask, ch, cw).astype(np.float64)
                if where == "asphalt":  # cars on asphalt: windows mostly road
                    road = _box_sum(seg == CLASS_INDEX["road"], ch, cw)
                    score = np.where(road > 0.3 * ch * cw, score, 0.0)
                if where == "yard":  # ground beside boxes: windows with some containers
                    boxes = _box_sum(seg == CLASS_INDEX["container"], ch, cw)
                    score = np.where(boxes > 0.1 * ch * cw, score, 0.0)
            r, c = np.unravel_index(int(score.argmax()), score.shape)
            if score[r, c] > best[0]:
                best = (float(score[r, c]), p, cam, int(r), int(c))
        out.append(best[1:])
    return out


def _specs() -> tuple[list[dict], list[dict]]:
    """(the after and before panels of the plain columns, the variant panels)."""
    plain = [{"formation": f, "renderer": r, "weather": None, "hour": None, "camera": "paper"}
             for _, f, r in ROWS]
    variants = [{"formation": f, "renderer": r,
                 "weather": weather if r == "filament" else None,
                 "hour": hour, "camera": camera}
                for (_, f, r), (_, weather, hour, camera) in zip(ROWS, VARIANTS, strict=True)]
    return plain, variants


def render_before(tree: Path, specs: list[dict], frame: int, height: int, width: int
                  ) -> list[np.ndarray]:
    """The panels as the simgen in ``tree`` renders them (this script, in a subprocess)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "before.npz"
        env = {**os.environ, "PYTHONPATH": str(tree)}
        subprocess.run([sys.executable, __file__, "--emit", str(out), "--specs",
                        json.dumps(specs), "--frame", str(frame), "--height", str(height),
                        "--width", str(width)], check=True, env=env, cwd=tree)
        with np.load(out) as z:
            return [z[f"p{i}"] for i in range(len(specs))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, default=None,
                        help="a checkout of the version to compare with (the before column)")
    parser.add_argument("--frame", type=int, default=40)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--out", type=Path, default=Path("docs/realism.png"))
    parser.add_argument("--emit", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--specs", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    h, w = args.height, args.width
    tmp = Path(tempfile.mkdtemp(prefix="simgen-realism-"))
    if args.emit is not None:  # the before tree's half of the work
        panels = [render_panel(s, args.frame, h, w, tmp, every_camera=True)[0]
                  for s in json.loads(args.specs)]
        np.savez(args.emit, **{f"p{i}": p for i, p in enumerate(panels)})
        return
    if args.before is not None and (problem := checkout_problem(args.before, "--before")):
        parser.error(problem)
    plain, variants = _specs()
    after = [render_panel(s, args.frame, h, w, tmp, every_camera=True) for s in plain]
    columns = [("after", [rgb for rgb, _ in after]),
               ("", [render_panel(s, args.frame, h, w, tmp) for s in variants])]
    if args.before is not None:
        columns.insert(0, ("before", render_before(args.before.resolve(), plain, args.frame,
                                                   h, w)))
    label_h = 28
    # the crops: from the Filament rows' plain panels, after (and before) side by side
    lit = [k for k, (_, _, r) in enumerate(ROWS) if r == "filament"]
    windows = crop_windows([after[k][1] for k in lit])
    ch, cw = max(2, int(h * CROP_SHARE)), max(2, int(w * CROP_SHARE))
    sides = [c for c in columns if c[0] in ("before", "after")]
    tiles = []
    for (label, _, _), (p, cam, r0, c0) in zip(CROPS, windows, strict=True):
        for side, panels in sides:
            crop = panels[lit[p]][cam, r0:r0 + ch, c0:c0 + cw]
            tiles.append((f"{label}, {side} ({ROWS[lit[p]][0]}, camera {cam})",
                          Image.fromarray(crop).resize((2 * cw, 2 * ch), Image.NEAREST)))
    per_row = max(1, (len(columns) * w) // (2 * cw))
    crop_rows = -(-len(tiles) // per_row)
    grid_h = len(ROWS) * (h + label_h)
    sheet = Image.new("RGB", (len(columns) * w, grid_h + crop_rows * (2 * ch + label_h)),
                      "white")
    draw = ImageDraw.Draw(sheet)
    stats = {}
    for c, (column, panels) in enumerate(columns):
        for r, rgb in enumerate(panels):
            rgb = rgb[CAMERA] if rgb.ndim == 4 else rgb  # a plain panel holds every camera
            label = column or VARIANTS[r][0]
            key = f"{ROWS[r][0]}: {label}"
            x, y = c * w, r * (h + label_h)
            sheet.paste(Image.fromarray(rgb), (x, y + label_h))
            stats[key] = s = luma_stats(rgb)
            draw.text((x + 6, y + 6), f"{key}   luma mean {s['mean']:.2f}, p5 {s['p5']:.2f}, "
                      f"p95 {s['p95']:.2f}", fill="black")
            print(key, json.dumps(s), file=sys.stderr, flush=True)
    for k, (label, tile) in enumerate(tiles):
        x = (k % per_row) * 2 * cw
        y = grid_h + (k // per_row) * (2 * ch + label_h)
        sheet.paste(tile, (x, y + label_h))
        draw.text((x + 6, y + 6), f"{label}, 2x", fill="black")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out, optimize=True)
    print(json.dumps({"out": str(args.out), "frame": args.frame, "camera": CAMERA,
                      "size": [h, w], "luma": stats}))


if __name__ == "__main__":
    main()
