"""``simgen render``: flags -> :class:`RenderPlan` -> :func:`render_dataset`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from simgen.conventions import CAMERAS
from simgen.errors import UsageError
from simgen.formations import add_formation_arguments, formation_config_from_args
from simgen.harbour.look import WEATHERS, LookConfig, LookError, sun_from_hour
from simgen.render.backend import RENDERERS, RenderError, choose_renderer, select_gl_backend
from simgen.render.dataset import render_dataset
from simgen.render.shard import RenderPlan


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from simgen.harbour.cli import add_layout_arguments

    add_formation_arguments(parser)
    add_layout_arguments(parser.add_argument_group("harbour layout (seeded by --seed)"))
    add_look_arguments(parser)
    g = parser.add_argument_group("output and scale")
    g.add_argument("--frames-per-shard", type=int, default=50, help="frames per shard file")
    g.add_argument("--out", type=Path, default=None, help="dataset directory (default: "
                   "data/<formation>)")
    g.add_argument("--workers", type=int, default=1,
                   help="render processes, each with its own GL context")
    g.add_argument("--shard-index", type=int, default=0,
                   help="render only shards i with i %% num-shards == shard-index")
    g.add_argument("--num-shards", type=int, default=1,
                   help="number of slices the shards are split into (batch schedulers)")
    g.add_argument("--resume", action="store_true",
                   help="keep complete shards of the same settings, redo the rest")
    g.add_argument("--force", action="store_true", help="overwrite an existing dataset")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = parser.add_argument_group("camera")
    g.add_argument("--camera", default="paper", metavar="|".join(CAMERAS),
                   help="paper: the formation's --fovy (90, as the paper); drone: a mapping "
                   "drone's 84 deg diagonal field of view (fovy 56.7 at 4:3), in K and the "
                   "shard (default: paper)")
    g = parser.add_argument_group("annotations")
    g.add_argument("--instances", action="store_true",
                   help="also label every container, vehicle, ship, crane, building and drone: "
                        "instance maps, 3-D boxes and 2-D boxes (docs/schema.md; "
                        "export them with simgen export coco)")


def add_look_arguments(parser: argparse.ArgumentParser) -> None:
    """``--renderer`` and the look flags (``simgen render``, ``demo``, ``experiment``)."""
    g = parser.add_argument_group("renderer and look")
    g.add_argument("--renderer", default=None, metavar="|".join(RENDERERS),
                   help="filament: physically based (Vulkan); classic: MuJoCo's OpenGL "
                   "(default: filament where it starts, else classic with a notice)")
    g.add_argument("--weather", default=None, metavar="|".join(WEATHERS),
                   help="sky, sun and haze of the Filament look (default clear)")
    g.add_argument("--time-of-day", type=float, default=None, metavar="HOURS",
                   help="local solar time; sets the sun's elevation and azimuth (a North Sea "
                   "port at midsummer), instead of --sun-elevation/--sun-azimuth")
    g.add_argument("--exposure", type=float, default=None, metavar="EV",
                   help="exposure compensation of the Filament look, stops (default: the "
                   "weather's)")
    g.add_argument("--haze", type=float, default=None, metavar="PER_M",
                   help="fog extinction per metre (default: the weather's, 0.0012 clear)")
    g.add_argument("--randomize", action="store_true",
                   help="domain randomisation: each shard draws its sun, weather, haze, "
                   "exposure and container palette from --seed and its index")


def look_from_args(args: argparse.Namespace) -> tuple[str, LookConfig | None, dict]:
    """(renderer, look, scene overrides) from the flags of :func:`add_look_arguments`.

    The renderer is chosen here: Filament where it starts, unless ``--renderer classic``;
    a notice on stderr says when the default falls back to classic.

    Raises:
        UsageError: a bad value; RenderError: ``--renderer filament`` cannot start.
    """
    renderer, notice = choose_renderer(args.renderer)
    if notice:
        print(f"simgen: notice: {notice}", file=sys.stderr)
    wants_look = args.weather is not None or args.exposure is not None \
        or args.haze is not None or args.randomize
    if wants_look and renderer == "classic":
        raise UsageError("--weather, --exposure, --haze and --randomize set the Filament look; "
                         "the classic renderer has one look (drop them or use --renderer "
                         "filament)")
    try:
        look = LookConfig(weather=args.weather or "clear", exposure=args.exposure,
                          haze=args.haze) if renderer == "filament" else None
        scene = {}
        if args.time_of_day is not None:
            elevation, azimuth = sun_from_hour(args.time_of_day)
            scene = {"sun_elevation_deg": round(elevation, 3), "sun_azimuth_deg": round(azimuth, 3)}
    except LookError as e:
        raise UsageError(f"--{e.field.replace('_', '-')}: {e}") from None
    return renderer, look, scene



def main(args: argparse.Namespace) -> int:
    formation = formation_config_from_args(args)
    out = args.out if args.out is not None else Path("data") / formation.formation
    from simgen.harbour import SceneConfig
    from simgen.harbour.cli import layout_from_args

    try:
        renderer, look, sun = look_from_args(args)
    except RenderError as e:
        print(f"simgen render: error: {e}", file=sys.stderr)
        return 1
    scene_params = {**layout_from_args(args), **sun}
    SceneConfig(seed=formation.seed, **scene_params)  # validate before anything is written
    plan = RenderPlan(formation=formation, frames_per_shard=args.frames_per_shard, out=out,
                      scene_params=scene_params, renderer=renderer, look=look,
                      randomize=args.randomize, instances=args.instances, camera=args.camera)
    try:
        select_gl_backend()  # a no-op after the CLI's choice; kept for callers of main()
        t0 = time.perf_counter()
        meta = render_dataset(plan, workers=args.workers, shard_index=args.shard_index,
                              num_shards=args.num_shards, resume=args.resume, force=args.force,
                              progress=not args.no_progress)
    except RenderError as e:
        print(f"simgen render: error: {e}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - t0
    if meta is None:
        print(f"rendered slice {args.shard_index} of {args.num_shards} into {out} in "
              f"{seconds:.1f} s; dataset.json follows when every slice is done")
    else:
        print(f"wrote {out}: {meta['frames']} frames x {formation.cameras} cameras in "
              f"{len(meta['shards'])} shard(s), {seconds:.1f} s")
    return 0


#: FormationConfig field -> its flag (the rest are spelled as the field with dashes).
_FORMATION_FLAGS = {"fovy_deg": "--fovy", "pitch_deg": "--pitch"}


def render_command(settings: dict, out: str | Path) -> str:
    """The ``simgen render`` command that remakes a dataset from its ``render`` settings
    (a shard's attr or ``dataset.json``): every formation flag, the layout flags that differ
    from the defaults, ``--out`` and ``--resume`` (complete shards are kept)."""
    from simgen.harbour import SceneConfig
    from simgen.harbour.cli import layout_flags

    parts = ["simgen render"]
    for name, value in settings.get("formation", {}).items():
        if value is not None:
            parts.append(f"{_FORMATION_FLAGS.get(name, '--' + name.replace('_', '-'))} {value}")
    parts.append(f"--frames-per-shard {settings.get('frames_per_shard', 50)}")
    parts.append(f"--renderer {settings.get('renderer', 'classic')}")
    for key, flag in (("weather", "--weather"), ("exposure", "--exposure"), ("haze", "--haze")):
        value = (settings.get("look") or {}).get(key)
        if value is not None and not (key == "weather" and value == "clear"):
            parts.append(f"{flag} {value}")
    if settings.get("randomize"):
        parts.append("--randomize")
    if settings.get("instances"):
        parts.append("--instances")
    if settings.get("camera"):
        parts.append(f"--camera {settings['camera']}")
    defaults = SceneConfig().to_json()
    flags = layout_flags()
    for name, value in settings.get("scene", {}).items():
        if name in flags and value != defaults.get(name):
            parts.append(f"{flags[name]} {value}")
    parts += [f"--out {out}", "--resume"]
    return " ".join(parts)
