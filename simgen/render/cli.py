"""``simgen render``: flags -> :class:`RenderPlan` -> :func:`render_dataset`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from simgen.formations import add_formation_arguments, formation_config_from_args
from simgen.render.backend import RenderError, select_gl_backend
from simgen.render.dataset import render_dataset
from simgen.render.shard import RenderPlan


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from simgen.harbour.cli import add_layout_arguments

    add_formation_arguments(parser)
    add_layout_arguments(parser.add_argument_group("harbour layout (seeded by --seed)"))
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


def main(args: argparse.Namespace) -> int:
    formation = formation_config_from_args(args)
    out = args.out if args.out is not None else Path("data") / formation.formation
    from simgen.harbour import SceneConfig
    from simgen.harbour.cli import layout_from_args

    scene_params = layout_from_args(args)
    SceneConfig(seed=formation.seed, **scene_params)  # validate before anything is written
    plan = RenderPlan(formation=formation, frames_per_shard=args.frames_per_shard, out=out,
                      scene_params=scene_params)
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
    defaults = SceneConfig().to_json()
    flags = layout_flags()
    for name, value in settings.get("scene", {}).items():
        if name in flags and value != defaults.get(name):
            parts.append(f"{flags[name]} {value}")
    parts += [f"--out {out}", "--resume"]
    return " ".join(parts)
