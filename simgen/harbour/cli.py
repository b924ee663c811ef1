"""``simgen scene``: write the harbour as MJCF with its textures; the layout flags.

The layout flags are shared with ``simgen render`` (:func:`add_layout_arguments`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from simgen.errors import UsageError
from simgen.files import refuse_existing
from simgen.harbour.build import build_spec, write_mjcf
from simgen.harbour.config import SceneConfig

_FLAGS = {  # flag -> (field, type, help)
    "--yard-length": ("yard_length", float, "terminal length along the quay, metres"),
    "--block-rows": ("block_rows", int, "container blocks across the yard"),
    "--block-columns": ("block_columns", int, "container blocks along the quay"),
    "--max-tier": ("max_tier", int, "highest container stack"),
    "--fill": ("fill", float, "share of the yard's bays in use (the empty ones gather at "
              "each block's working face)"),
    "--sts-cranes": ("sts_cranes", int, "ship-to-shore cranes on the quay"),
    "--rtg-cranes": ("rtg_cranes", int, "yard gantry cranes over the blocks"),
    "--ships": ("ships", int, "moored container ships"),
    "--trucks": ("trucks", int, "trucks on the roads"),
    "--sun-elevation": ("sun_elevation_deg", float, "sun elevation, degrees"),
    "--sun-azimuth": ("sun_azimuth_deg", float, "direction to the sun, degrees from +x"),
    "--shadow-size": ("shadow_size", int, "shadow map size, pixels"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen scene``."""
    defaults = SceneConfig()
    parser.add_argument("--seed", type=int, default=defaults.seed, help="layout seed")
    parser.add_argument("--out", default="harbour.xml",
                        help="MJCF file to write; textures go to <stem>_textures/ beside it")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    add_layout_arguments(parser)


def add_layout_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The layout flags of :class:`SceneConfig` other than the seed (scene and render)."""
    defaults = SceneConfig()
    for flag, (name, typ, text) in _FLAGS.items():
        parser.add_argument(flag, dest=name, type=typ, default=getattr(defaults, name), help=text)


def layout_flags() -> dict[str, str]:
    """SceneConfig field -> its flag, for the layout fields that have one."""
    return {name: flag for flag, (name, *_) in _FLAGS.items()}


def layout_from_args(args: argparse.Namespace) -> dict:
    """Keyword arguments of :class:`SceneConfig` (besides the seed) from parsed layout flags."""
    return {name: getattr(args, name) for name, *_ in _FLAGS.values()}


def config_from_args(args: argparse.Namespace) -> SceneConfig:
    """The :class:`SceneConfig` of parsed ``simgen scene`` flags (raises SceneConfigError)."""
    return SceneConfig(seed=args.seed, **layout_from_args(args))


def main(args: argparse.Namespace) -> int:
    """``simgen scene``: build the harbour and write it for MuJoCo's viewer."""
    config = config_from_args(args)
    out = Path(args.out)
    if out.suffix.lower() != ".xml":
        raise UsageError(f"--out {str(out)!r} must name an .xml file, e.g. --out harbour.xml")
    if out.exists() and not args.force:
        refuse_existing(out, "a file")
    if not out.parent.is_dir():
        raise UsageError(f"--out {str(out)!r}: folder {str(out.parent)!r} does not exist; "
                         "create it first")
    spec = build_spec(config)
    spec.compile()  # validate before writing anything
    written = write_mjcf(spec, out)
    print(f"wrote {out} and {len(written) - 1} textures in {out.stem}_textures/; view with: "
          f"python -m mujoco.viewer --mjcf={out}")
    return 0
