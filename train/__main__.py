"""``python -m train ...`` = ``simgen train ...``; ``python -m train evaluate ...`` =
``simgen evaluate ...``. Also the entry point for ``torchrun --nproc_per_node K -m train ...``.
"""

from __future__ import annotations

import sys

from simgen.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    command = "evaluate" if argv[:1] == ["evaluate"] else "train"
    if argv[:1] in (["train"], ["evaluate"]):
        argv = argv[1:]
    sys.exit(main([command, *argv]))
