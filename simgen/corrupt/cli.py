"""``simgen corrupt``: flags -> :class:`CorruptSettings` -> :func:`corrupt_dataset`."""

from __future__ import annotations

import argparse
from pathlib import Path

from simgen import _imagecorruptions_compat as compat
from simgen.core.errors import UsageError
from simgen.core.flags import add_setting_arguments, add_shared_argument
from simgen.core.shards import latest_dataset
from simgen.corrupt.dataset import corrupt_dataset, default_output
from simgen.corrupt.settings import (
    AIRSIM_CORRUPTION,
    AIRSIM_NOISE_STD,
    AIRSIM_P,
    DEPTH_CORRUPTIONS,
    FAILURES,
    FAMILIES,
    LIBRARY_CORRUPTIONS,
    LIST_NOTES,
    PAPER_CORRUPTIONS,
    SENSOR_CORRUPTIONS,
    CorruptSettings,
)

#: Words ``--corruptions`` expands to a family (``all`` stays imagecorruptions' 19, as before).
FAMILY_WORDS: dict[str, tuple[str, ...]] = {
    "all": LIBRARY_CORRUPTIONS,
    "3d": DEPTH_CORRUPTIONS,
    "sensor": SENSOR_CORRUPTIONS,
    "failures": FAILURES,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simgen corrupt``: DIR, one flag per :class:`CorruptSettings` field, the
    output and how to run."""
    parser.add_argument("dir", nargs="?", metavar="DIR",
                        help="clean dataset; None: the one most recently written under data/")
    add_setting_arguments(parser, CorruptSettings)
    # As typed on the command line: a comma list, "random", and no --p unless given.
    parser.set_defaults(corruptions=",".join(PAPER_CORRUPTIONS), severity="random", p=None)
    parser.add_argument("--out", metavar="DIR2", help="output dataset; None: DIR-noisyN "
                        "(first-n) or DIR-airsim-map")
    add_shared_argument(parser, "workers", metavar="K", help="processes that corrupt frames")
    add_shared_argument(parser, "shard_index")
    add_shared_argument(parser, "num_shards")
    add_shared_argument(parser, "force")
    add_shared_argument(parser, "resume")
    parser.add_argument("--list", action="store_true",
                        help="list the corruptions and exit")
    add_shared_argument(parser, "no_progress",
                        help="no progress bar (default: a bar on a terminal)")


def list_text() -> str:
    """What ``simgen corrupt --list`` prints: each family, then airsim-map's."""
    width = max(len(name) for _, names in FAMILIES for name in names) + 2
    words = {names: word for word, names in FAMILY_WORDS.items()}
    lines = [f"corruptions, severity 1..5 (* = default: the paper's six; imagecorruptions "
             f"{compat.LIBRARY_VERSION}):"]
    for family, names in FAMILIES:
        lines.append(f"{family} (--corruptions {words[names]}):")
        for name in names:
            mark = "*" if name in PAPER_CORRUPTIONS else " "
            note = LIST_NOTES.get(name, "")
            lines.append(f"  {mark} {name:<{width}}{note}".rstrip())
    lines.append(
        f"--mode airsim-map: {AIRSIM_CORRUPTION}: Gaussian blur (random odd kernel 1..99 px) "
        f"+ Gaussian noise (sigma {AIRSIM_NOISE_STD[0]:g}..{AIRSIM_NOISE_STD[1]:g} grey levels)"
    )
    return "\n".join(lines)


def settings_from_args(args: argparse.Namespace) -> CorruptSettings:
    """:class:`CorruptSettings` from parsed arguments (raises UsageError on bad values)."""
    names = [n.strip() for n in args.corruptions.split(",") if n.strip()]
    names = [m for n in names for m in FAMILY_WORDS.get(n, (n,))]
    if args.severity == "random":
        severity = None
    else:
        try:
            severity = int(args.severity)
        except ValueError:
            raise UsageError(f"--severity {args.severity!r}: must be 1..5 or 'random'") from None
    if args.p is not None and args.mode != "airsim-map":
        raise UsageError(f"--p {args.p}: applies to --mode airsim-map only")
    return CorruptSettings(
        noisy=args.noisy, corruptions=tuple(names), severity=severity, mode=args.mode,
        p=AIRSIM_P if args.p is None else args.p, seed=args.seed, keep_clean=args.keep_clean,
    )


def main(args: argparse.Namespace) -> int:
    """Run ``simgen corrupt``; returns the exit status."""
    if args.list:
        print(list_text())
        return 0
    settings = settings_from_args(args)
    if args.dir is None:
        source = latest_dataset("data")
        if source is None:
            raise UsageError(
                "no clean dataset under data/ (looked for data/*/dataset.json); make one with: "
                "simgen render --formation circle (or name one: simgen corrupt DIR --noisy 2)"
            )
        print(f"simgen corrupt: using {source} "
              "(the clean dataset most recently written under data/)")
    else:
        source = Path(args.dir)
    obj = corrupt_dataset(source, args.out, settings, workers=args.workers, force=args.force,
                          resume=args.resume, shard_index=args.shard_index,
                          num_shards=args.num_shards,
                          progress=False if args.no_progress else None)
    out = default_output(source, settings) if args.out is None else Path(args.out)
    if obj is None:  # a slice, others still to come
        print(f"simgen corrupt: wrote slice {args.shard_index} of {args.num_shards} into {out}; "
              "the last slice to finish writes dataset.json")
        return 0
    n = obj["noisy_cameras"]
    what = (f"cameras 0..{n - 1} perturbed in every frame" if settings.mode == "first-n" and n
            else "no camera perturbed" if settings.mode == "first-n"
            else f"cameras 0..{n - 1} perturbed with p={settings.p}")
    print(f"simgen corrupt: wrote {out}: {len(obj['shards'])} shard(s), {obj['frames']} frames, "
          f"{what}")
    return 0
