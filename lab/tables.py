"""Markdown tables in the paper's layout: best **bold**, second <u>underlined</u>."""

from __future__ import annotations

from typing import TYPE_CHECKING

from lab.scale import DATASET_LABELS, NOISE_LEVELS

if TYPE_CHECKING:
    from lab.result import RunResult
    from lab.scale import RunSpec

from collections.abc import Callable, Mapping, Sequence

#: Table columns per noise level: (evaluate() key, heading, higher is better).
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("abs_rel", "Abs Rel↓", False),
    ("sq_rel", "Sq Rel↓", False),
    ("rmse", "RMSE↓", False),
    ("miou", "mIoU↑", True),
)


def fmt(value: float | None) -> str:
    """Four decimals, as the paper prints; ``n/a`` for a missing number."""
    return "n/a" if value is None else f"{value:.4f}"


def _ranks(values: Sequence[float | None], higher_is_better: bool) -> list[int | None]:
    """1 for the best value, 2 for the second-best distinct value, None otherwise (ties share
    a rank)."""
    distinct = sorted({v for v in values if v is not None}, reverse=higher_is_better)
    order = {v: i + 1 for i, v in enumerate(distinct[:2])}
    return [order.get(v) if v is not None else None for v in values]


def markdown_table(
    rows: Sequence[tuple[str, str]],
    value: Callable[[str, str, int, str], float | None],
    noise_levels: Sequence[int] = NOISE_LEVELS,
    rank_groups: Callable[[str, str], str] | None = None,
) -> str:
    """A table in the paper's layout: one row per (dataset, method), per noise level the
    columns Abs Rel, Sq Rel, RMSE and mIoU; per dataset and column the best value **bold**
    and the second <u>underlined</u>.

    Args:
        rows: (dataset label, method label) in display order.
        value: ``value(dataset, method, noisy, metric key)`` -> number or None.
        noise_levels: the column groups.
        rank_groups: rows with the same ``rank_groups(dataset, method)`` are ranked together
            (default: the dataset).

    Returns:
        Markdown, header and rows.
    """
    group_of = rank_groups or (lambda d, m: d)
    # Markdown has no column spans: the paper's "# noisy cameras" header row becomes the
    # number in brackets after each metric.
    head = ["dataset", "method"] + [f"{label} [{k}]" for k in noise_levels
                                    for _, label, _ in METRICS]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join([":--", ":--"] + ["--:"] * (len(head) - 2)) + "|",
    ]
    cells = {r: [fmt(value(*r, k, key)) for k in noise_levels for key, _, _ in METRICS]
             for r in rows}
    for col, (k, (key, _, higher)) in enumerate(
            (k, m) for k in noise_levels for m in METRICS):
        groups: dict[str, list[tuple[str, str]]] = {}
        for r in rows:
            groups.setdefault(group_of(*r), []).append(r)
        for members in groups.values():
            ranks = _ranks([value(*r, k, key) for r in members], higher)
            for r, rank in zip(members, ranks, strict=True):
                if rank == 1:
                    cells[r][col] = f"**{cells[r][col]}**"
                elif rank == 2 and len(members) > 2:
                    cells[r][col] = f"<u>{cells[r][col]}</u>"
    previous = None
    for r in rows:
        shown = r[0] if r[0] != previous else ""
        previous = r[0]
        lines.append("| " + " | ".join([shown, r[1], *cells[r]]) + " |")
    return "\n".join(lines) + "\n"


def results_value(results: Mapping[RunSpec, RunResult]) -> Callable[..., float | None]:
    """``value(dataset label, model, noisy, key)`` over finished runs (for
    :func:`markdown_table`)."""
    by_label = {(DATASET_LABELS.get(s.formation, s.formation), s.model): r
                for s, r in results.items()}

    def value(dataset: str, method: str, noisy: int, key: str) -> float | None:
        r = by_label.get((dataset, method))
        return None if r is None else r.value(noisy, key)

    return value

