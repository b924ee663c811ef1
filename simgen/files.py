"""Files that never look finished before they are: atomic writes and output checks.

Every output of simgen (shards, ``dataset.json``, previews, reports, checkpoints) is written
under a hidden temporary name beside its final path (:func:`partial_path`) and renamed onto
it when complete, so a crash, Ctrl-C or a killed process never leaves a file that looks
finished. A rename within one directory is atomic on POSIX file systems.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from simgen.errors import UsageError

#: Suffix of the hidden temporary file a final file is written under.
PARTIAL_SUFFIX = ".partial"


def partial_path(path: str | os.PathLike) -> Path:
    """The hidden temporary name ``path`` is written under: ``dir/.name.partial``."""
    path = Path(path)
    return path.with_name("." + path.name + PARTIAL_SUFFIX)


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to; rename it onto ``path`` when
    the block succeeds, delete it when the block raises.

    Args:
        path: the final file.
        suffix: added to the temporary name, for writers that choose the format from the
            extension (``".png"`` for matplotlib).
    """
    path = Path(path)
    tmp = partial_path(path)
    if suffix:
        tmp = tmp.with_name(tmp.name + suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write a text file through a temporary name and a rename."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON through a temporary name and a rename."""
    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def refuse_existing(path: str | os.PathLike, what: str, remedy: str) -> None:
    """Raise :class:`UsageError` if ``path`` exists: ``"<path> already holds <what>; <remedy>"``.

    The one wording of "an existing output is never overwritten without --force".

    Args:
        path: the output.
        what: what is there, e.g. ``"a dataset"``.
        remedy: the fix, e.g. ``"add --force to overwrite it or --resume to finish it"``.
    """
    if Path(path).exists():
        raise UsageError(f"{path} already holds {what}; {remedy}")
