"""``simgen info``: the summary and full audit of a dataset or shard
(:mod:`simgen.core.checks.audit`), or, with ``--compare A B``, which arrays of two datasets
differ and by how much (:func:`simgen.core.checks.audit.compare`).

Each problem is one line, ``FILE: FIELD: what is wrong``. The command exits 0 when there is none,
1 when there are some, and 2 when the path is not a dataset or shard at all. ``--compare``
exits 0 when every array of every shard has the same bytes, 1 when some differ.
"""

from __future__ import annotations

import argparse
import json

from simgen.core.checks.audit import compare, inspect
from simgen.core.errors import UsageError

# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen info``."""
    parser.add_argument("path", metavar="DIR|SHARD", nargs="?", default=None,
                        help="a dataset directory or one shard")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), default=None,
                        help="compare two datasets (or shards) array by array instead: which "
                        "arrays differ, in how many values, the largest difference, PSNR for "
                        "rgb (docs/determinism.md)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object: summary and problems")


def main(args: argparse.Namespace) -> int:
    """Run ``simgen info``: 0 when valid, 1 with one line per problem, 2 for a non-dataset;
    with ``--compare``, 0 when the two hold the same bytes, 1 when some array differs."""
    if args.compare is not None:
        if args.path is not None:
            raise UsageError("give either DIR|SHARD or --compare A B, not both")
        result = compare(*args.compare)
        print(json.dumps(result.to_json(), indent=2) if args.json else result.format())
        return 0 if result.same else 1
    if args.path is None:
        raise UsageError("give a dataset directory or shard (or --compare A B)")
    report = inspect(args.path)
    if args.json:
        out = {"path": str(report.path), "valid": report.valid, **report.summary,
               "problems": [str(p) for p in report.problems]}
        print(json.dumps(out, indent=2, default=str))
    else:
        print(report.format())
    return 0 if report.valid else 1
