"""``python -m train ...`` = ``simgen train ...``; ``python -m train evaluate ...`` =
``simgen evaluate ...``. Also the entry point for ``torchrun --nproc_per_node K -m train ...``.
"""

from __future__ import annotations

import argparse
import sys

from simgen.core.dispatch import pin_numpy_dispatch

pin_numpy_dispatch()  # as the simgen command does, before numpy is imported

from simgen.cli import exit_status  # noqa: E402
from train.cli import (  # noqa: E402
    add_evaluate_arguments,
    add_train_arguments,
    evaluate_main,
    train_main,
)


def main(argv: list[str]) -> int:
    command = "evaluate" if argv[:1] == ["evaluate"] else "train"
    if argv[:1] in (["train"], ["evaluate"]):
        argv = argv[1:]
    parser = argparse.ArgumentParser(prog=f"python -m train {command}",
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    (add_evaluate_arguments if command == "evaluate" else add_train_arguments)(parser)
    args = parser.parse_args(argv)
    return exit_status(f"python -m train {command}",
                       evaluate_main if command == "evaluate" else train_main, args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
