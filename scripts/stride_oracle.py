"""The stride oracle of datasets: the mIoU ceiling of a perfect map at output strides 32/16/8.

For each dataset (and for all of them pooled, when several are given) it prints the mIoU of
the oracle that knows the true class shares of every s x s cell, upsampled and argmaxed
(:mod:`train.oracle`), on the split a training run would test on. The last line is one JSON
object. Usage::

    python scripts/stride_oracle.py data/pose data/circle [--split test] [--resize H W]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

# Run as a script, scripts/ is sys.path[0]: put the checkout's root first so that its simgen
# and train are the ones imported.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from simgen.core.errors import DatasetError  # noqa: E402
from train.oracle import ORACLE_STRIDES, dataset_oracle  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", help="dataset directories")
    parser.add_argument("--split", default="test", choices=("train", "val", "test", "all"))
    parser.add_argument("--val-fraction", type=float, default=0.2)
    parser.add_argument("--test-fraction", type=float, default=0.2)
    parser.add_argument("--strides", type=int, nargs="+", default=list(ORACLE_STRIDES))
    parser.add_argument("--resize", type=int, nargs=2, default=None, metavar=("H", "W"))
    args = parser.parse_args(argv)
    bad = [s for s in args.strides if s < 1]
    if bad:
        parser.exit(2, f"stride_oracle.py: --strides {bad[0]}: must be a positive integer\n")
    report: dict[str, dict] = {}
    groups = [[d] for d in args.data] + ([args.data] if len(args.data) > 1 else [])
    for group in groups:
        name = group[0] if len(group) == 1 else "pooled"
        try:
            res = dataset_oracle(group, args.split, args.val_fraction, args.test_fraction,
                                 args.strides, args.resize)
        except (DatasetError, OSError, KeyError) as e:
            parser.exit(2, f"stride_oracle.py: {name}: {e}\n")
        report[name] = {"frames": res["frames"],
                        **{f"stride_{s}": r["miou"] for s, r in res["strides"].items()}}
        shown = "  ".join(f"stride {s}: {r['miou']:.3f}" if r["miou"] is not None else
                          f"stride {s}: n/a" for s, r in res["strides"].items())
        print(f"{name} ({args.split}, {res['frames']} frames): {shown}", file=sys.stderr)
    print(json.dumps({"split": args.split, "oracle_miou": report}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
