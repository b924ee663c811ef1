"""``simgen scene``: write the harbour as MJCF with its textures; the layout flags.

The layout flags are shared with ``simgen render`` (:func:`add_layout_arguments`).
"""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path

from simgen.core.errors import ResourceError, UsageError
from simgen.core.files import check_output, os_error_message, partial_path
from simgen.core.flags import add_setting_arguments, add_shared_argument, values_from_args
from simgen.harbour.config import SceneConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen scene``."""
    defaults = SceneConfig()
    parser.add_argument("--seed", type=int, default=defaults.seed, help="layout seed")
    parser.add_argument("--out", default="harbour.xml",
                        help="MJCF file to write; textures go to <stem>_textures/ beside it")
    add_shared_argument(parser, "force", help="overwrite an existing --out")
    add_layout_arguments(parser)


def add_layout_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The layout flags of :class:`SceneConfig` other than the seed (scene and render)."""
    add_setting_arguments(parser, SceneConfig)


def layout_from_args(args: argparse.Namespace) -> dict:
    """Keyword arguments of :class:`SceneConfig` (besides the seed) from parsed layout flags."""
    return values_from_args(SceneConfig, args)


def config_from_args(args: argparse.Namespace) -> SceneConfig:
    """The :class:`SceneConfig` of parsed ``simgen scene`` flags (raises SceneConfigError)."""
    return SceneConfig(seed=args.seed, **layout_from_args(args))


def main(args: argparse.Namespace) -> int:
    """``simgen scene``: build the harbour and write it for MuJoCo's viewer."""
    config = config_from_args(args)
    out = Path(args.out)
    if out.suffix.lower() != ".xml":
        raise UsageError(f"--out {str(out)!r} must name an .xml file, e.g. --out harbour.xml")
    check_output(out, "--out", force=args.force)
    textures = out.parent / f"{out.stem}_textures"
    if textures.exists() and not textures.is_dir():
        raise UsageError(f"--out {out}: {textures} is in the way of its texture folder and is "
                         "not a folder; move it or choose another --out")
    from simgen.harbour.build import build_spec  # imports mujoco: after the GL choice

    spec = build_spec(config)
    spec.compile()  # validate before writing anything
    written = write_scene(spec, out)
    print(f"wrote {out} and {len(written) - 1} textures in {out.stem}_textures/; view with: "
          f"python -m mujoco.viewer --mjcf={out}")
    return 0


def write_scene(spec, out: Path) -> list[Path]:
    """:func:`write_mjcf` through a hidden staging folder beside ``out``: the textures are
    moved into place first, the XML last, so a full disk, a read-only folder or Ctrl-C
    leaves neither a truncated XML nor a half texture folder under the final names.

    Returns:
        The paths written, XML first.

    Raises:
        ResourceError: an OS error while writing, as one line.
    """
    staging = partial_path(out.parent / f"{out.stem}_scene")
    textures = out.parent / f"{out.stem}_textures"
    try:
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        from simgen.harbour.build import write_mjcf

        staged = write_mjcf(spec, staging / out.name)
        if textures.exists():
            shutil.rmtree(textures)
        os.replace(staging / textures.name, textures)
        os.replace(staging / out.name, out)
    except OSError as e:
        raise ResourceError(os_error_message(e, out)) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out.parent / p.relative_to(staging) for p in staged]
