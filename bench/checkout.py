"""Another checkout of simgen, for the tools that compare two versions side by side
(``bench/render.py --baseline``, ``scripts/realism.py --before``)."""

from __future__ import annotations

from pathlib import Path


def checkout_problem(tree: Path, flag: str) -> str | None:
    """None if ``tree`` is a simgen checkout this venv can run, else why not, in one line.

    Older checkouts keep the harbour data in ``scenes/`` at the root, which only their own
    editable install maps to ``simgen.scenes``: run with this venv, they would read this
    checkout's palettes and materials without a word.
    """
    tree = Path(tree)
    if not (tree / "simgen" / "__init__.py").exists():
        return f"{flag} {tree}: no simgen/ there; pass a checkout, e.g. git worktree add " \
               "../simgen-main main"
    if not (tree / "simgen" / "scenes").is_dir():
        return (f"{flag} {tree}: its harbour data is in scenes/, not simgen/scenes/ (a "
                f"checkout older than the move); copy it there first: cp -r {tree / 'scenes'} "
                f"{tree / 'simgen' / 'scenes'}")
    return None
