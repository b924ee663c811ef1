"""What a command prints: its result line, ``--quiet`` and ``--json`` (the shared flags).

Every command that prints results takes ``--quiet`` (print nothing but errors, which go to
stderr) and, where its result is data, ``--json`` (print the result as one JSON object on
stdout instead of the sentence). The CLI (:mod:`simgen.cli`) adds ``--quiet`` to the commands
that do not define it and applies it; a command with ``--json`` returns its result as a dict
from ``main`` and lets :func:`report` print it.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from typing import Any


def add_output_flags(parser: argparse.ArgumentParser, json_help: str = "") -> None:
    """Add ``--quiet`` and ``--json`` to a command's parser."""
    parser.add_argument("--quiet", action="store_true",
                        help="print nothing but errors (which go to stderr)")
    parser.add_argument("--json", action="store_true",
                        help=json_help or "print the result as one JSON object")


def report(args: argparse.Namespace, line: str, result: Mapping[str, Any]) -> None:
    """Print a command's result: ``line`` by default, ``result`` as JSON with ``--json``,
    nothing with ``--quiet``."""
    if getattr(args, "json", False):
        print(json.dumps(result, sort_keys=True))
    elif not getattr(args, "quiet", False):
        print(line)
