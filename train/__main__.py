"""``python -m train ...`` = ``simgen train ...``; ``python -m train evaluate ...`` =
``simgen evaluate ...``. Also the entry point for ``torchrun --nproc_per_node K -m train ...``.
"""

from __future__ import annotations

import argparse
import sys

from simgen.errors import ResourceError, UsageError
from simgen.files import os_error_message
from train.cli import add_evaluate_arguments, add_train_arguments, evaluate_main, train_main


def main(argv: list[str]) -> int:
    command = "evaluate" if argv[:1] == ["evaluate"] else "train"
    if argv[:1] in (["train"], ["evaluate"]):
        argv = argv[1:]
    parser = argparse.ArgumentParser(prog=f"python -m train {command}",
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    (add_evaluate_arguments if command == "evaluate" else add_train_arguments)(parser)
    args = parser.parse_args(argv)
    try:
        return int((evaluate_main if command == "evaluate" else train_main)(args) or 0)
    except UsageError as e:
        print(f"python -m train {command}: error: {e}", file=sys.stderr)
        return 2
    except ResourceError as e:
        print(f"python -m train {command}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # read-only file system, permission denied, ...: one line
        print(f"python -m train {command}: error: {os_error_message(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
