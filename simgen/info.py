"""``simgen info``: the summary and full audit of a dataset or shard
(:mod:`simgen.core.checks.audit`).

Each problem is one line, ``FILE: FIELD: what is wrong``. The command exits 0 when there is none,
1 when there are some, and 2 when the path is not a dataset or shard at all.
"""

from __future__ import annotations

import argparse
import json

from simgen.core.checks.audit import inspect

# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen info``."""
    parser.add_argument("path", metavar="DIR|SHARD", help="a dataset directory or one shard")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object: summary and problems")


def main(args: argparse.Namespace) -> int:
    """Run ``simgen info``: 0 when valid, 1 with one line per problem, 2 for a non-dataset."""
    report = inspect(args.path)
    if args.json:
        out = {"path": str(report.path), "valid": report.valid, **report.summary,
               "problems": [str(p) for p in report.problems]}
        print(json.dumps(out, indent=2, default=str))
    else:
        print(report.format())
    return 0 if report.valid else 1
