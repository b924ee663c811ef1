"""``simgen render``: flags -> :class:`RenderPlan` -> :func:`render_dataset`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from simgen.core.errors import UsageError
from simgen.core.flags import (
    add_setting_argument,
    add_setting_arguments,
    add_shared_argument,
    values_from_args,
)
from simgen.formations import add_formation_arguments, formation_config_from_args, wrap_warning
from simgen.harbour.look import LOOK_GROUP, LookConfig, LookError, sun_from_hour
from simgen.render.backend import choose_renderer
from simgen.render.dataset import render_dataset
from simgen.render.sensor import SensorConfig
from simgen.render.shard import OUTPUT_GROUP, RenderPlan


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from simgen.harbour.cli import add_layout_arguments

    add_formation_arguments(parser)
    add_layout_arguments(parser.add_argument_group("harbour layout (seeded by --seed)"))
    add_look_arguments(parser)
    add_setting_arguments(parser, SensorConfig)
    groups: dict = {}
    g = groups[OUTPUT_GROUP] = parser.add_argument_group(OUTPUT_GROUP)
    add_setting_argument(g, RenderPlan, "frames_per_shard")
    g.add_argument("--out", type=Path, default=None, help="dataset directory (default: "
                   "data/<formation>)")
    add_shared_argument(g, "workers", help="render processes, each with its own GL context")
    add_shared_argument(g, "shard_index")
    add_shared_argument(g, "num_shards")
    add_shared_argument(g, "resume", help="keep complete shards of the same settings, redo the "
                        "rest; a dataset already complete with these settings is left as it is")
    add_shared_argument(g, "force", help="overwrite an existing dataset")
    add_shared_argument(g, "no_progress")
    # --camera and --instances; --renderer and --randomize are the look's (add_look_arguments)
    groups["camera"] = parser.add_argument_group("camera")
    add_setting_arguments(parser, RenderPlan, skip=("frames_per_shard", "renderer", "randomize"),
                          groups=groups)


def add_look_arguments(parser: argparse.ArgumentParser) -> None:
    """``--renderer`` and the look flags (``simgen render``, ``demo``, ``experiment``)."""
    groups: dict = {}
    add_setting_arguments(parser, LookConfig, groups=groups)
    g = groups[LOOK_GROUP]
    add_shared_argument(g, "renderer")
    g.add_argument("--time-of-day", type=float, default=None, metavar="HOURS",
                   help="local solar time; sets the sun's elevation and azimuth (a North Sea "
                   "port at midsummer), instead of --sun-elevation/--sun-azimuth")
    add_setting_argument(g, RenderPlan, "randomize")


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
    wants_look = args.weather != LookConfig.weather or args.exposure is not None \
        or args.haze is not None or args.randomize
    if wants_look and renderer == "classic":
        raise UsageError("--weather, --exposure, --haze and --randomize set the Filament look; "
                         "the classic renderer has one look (drop them or use --renderer "
                         "filament)")
    try:
        look = LookConfig(**values_from_args(LookConfig, args)) \
            if renderer == "filament" else None
        scene = {}
        if args.time_of_day is not None:
            elevation, azimuth = sun_from_hour(args.time_of_day)
            scene = {"sun_elevation_deg": round(elevation, 3), "sun_azimuth_deg": round(azimuth, 3)}
    except LookError as e:
        raise UsageError(f"--{e.field.replace('_', '-')}: {e}") from None
    return renderer, look, scene


def main(args: argparse.Namespace) -> int:
    sensor = SensorConfig(**values_from_args(SensorConfig, args))  # refused before any work
    formation = formation_config_from_args(args)
    out = args.out if args.out is not None else Path("data") / formation.formation
    # the camera's lens, refused before the renderer is probed (simgen.core.lens.Lens.check)
    RenderPlan(formation, camera=args.camera, lens=args.lens, distortion=args.distortion)
    from simgen.harbour import SceneConfig, flight_area
    from simgen.harbour.cli import layout_from_args

    renderer, look, sun = look_from_args(args)
    scene_params = {**layout_from_args(args), **sun}
    SceneConfig(seed=formation.seed, **scene_params)  # validate before anything is written
    plan = RenderPlan(**{**values_from_args(RenderPlan, args), "renderer": renderer},
                      formation=formation, out=out, scene_params=scene_params, look=look,
                      sensor=sensor)
    if warning := wrap_warning(formation, flight_area(plan.scene_config())):
        print(f"simgen render: warning: {warning}", file=sys.stderr)
    t0 = time.perf_counter()
    meta = render_dataset(plan, workers=args.workers, shard_index=args.shard_index,
                          num_shards=args.num_shards, resume=args.resume, force=args.force,
                          progress=not args.no_progress)
    seconds = time.perf_counter() - t0
    if meta is None:
        print(f"rendered slice {args.shard_index} of {args.num_shards} into {out} in "
              f"{seconds:.1f} s; dataset.json follows when every slice is done")
    else:
        print(f"wrote {out}: {meta['frames']} frames x {formation.cameras} cameras in "
              f"{len(meta['shards'])} shard(s), {seconds:.1f} s")
    return 0
