"""``tables.md`` of ``simgen experiment paper``: Tables I and II in the paper's layout with the
unseen-harbour column and the stride-oracle ceiling, the seed spread, the decoder ablation,
camera failures, overlap, our rows beside the paper's, and the claims with their verdicts."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from lab.claims import claims, verdicts
from lab.overlap_figures import overlap_table
from lab.paper import PAPER_OVERLAP_RATIO, TABLE_I, TABLE_II, paper_value, table_rows
from lab.result import RunResult
from lab.scale import RunSpec
from lab.stats import HostSpread
from lab.tables import markdown_table, results_value

Value = Callable[[str, str, int, str], "float | None"]

NOTE = ("\nBest in **bold**, second <u>underlined</u> (per dataset and column); [k] = number "
        "of noisy cameras on the test flight, [unseen] = the clean test flight over a harbour "
        "no model trained on; RMSE in metres, Sq Rel in metres.\n\n")


def side_by_side(table: Sequence[tuple[str, Sequence[str]]], ours: Value) -> str:
    """Our row and the paper's, one under the other; each source ranked on its own."""
    rows = [(d, f"{m} ({src})") for d, m in table_rows(table) for src in ("ours", "paper")]

    def value(dataset: str, label: str, noisy: int, key: str) -> float | None:
        method, src = label.rsplit(" (", 1)
        return (ours if src == "ours)" else paper_value)(dataset, method, noisy, key)

    return markdown_table(rows, value, rank_groups=lambda d, label: d + label.rsplit(" ", 1)[1])


def tables_markdown(results: Mapping[RunSpec, RunResult], overlap: Mapping[str, dict],
                    header: str, ceilings: Mapping[str, str], columns: Sequence[int | str],
                    host: HostSpread, extra: Sequence[tuple[str, str]] = ()) -> str:
    """The whole ``tables.md``.

    Args:
        results: the runs of Tables I and II (one per row).
        overlap: :func:`lab.overlap_figures.overlap_figures`.
        header: the command, date, machine and scale lines.
        ceilings: per formation, its :func:`lab.oracle.ceiling_line`.
        columns: the column groups of the tables (noise levels, then ``unseen``).
        host: the host-to-host spread a claim's cell must beat.
        extra: (section title, Markdown) placed after the tables (spread, ablation,
            failures).
    """
    ours = results_value(results)
    spread = ", ".join(f"{k} {v:.4f}" for k, v in host.values.items())
    ratio = {f: o["overlap_ratio"] for f, o in overlap.items()}
    table_i = "".join(ceilings.get(f, "") for f, _ in TABLE_I)
    table_ii = "".join(ceilings.get(f, "") for f, _ in TABLE_II)
    parts = [
        "# The paper's Tables I and II on simgen data\n\n", header,
        "\n## Table I: effects of spatial encoding and cross attention (Industrial-pose)\n",
        NOTE, markdown_table(table_rows(TABLE_I), ours, noise_levels=columns),
        "\n" + table_i if table_i else "",
        "\n## Table II: effect of the overlap between the robots' views\n",
        NOTE, markdown_table(table_rows(TABLE_II), ours, noise_levels=columns),
        "\n" + table_ii if table_ii else "",
        *(f"\n## {title}\n\n{text}" for title, text in extra),
        "\n## Overlap of the formations (footprints on the ground plane)\n\n",
        overlap_table(overlap),
        "\n## Side by side with the paper (Flightmare data; each source ranked on its own)\n",
        "\n### Table I\n\n", side_by_side(TABLE_I, ours),
        "\n### Table II\n\n", side_by_side(TABLE_II, ours),
        "\n## The paper's claims, counted\n",
        "\nOn our numbers (each table cell is one training seed; a cell counts only by a "
        f"margin beyond the host-to-host spread, {spread}):\n\n",
        "\n".join(claims(ours, ratio, host.values, single_seed=True)) + "\n",
        "\nOn the paper's numbers:\n\n", "\n".join(claims(paper_value, PAPER_OVERLAP_RATIO)) + "\n",
        "\n## Where these numbers agree with the paper, and where not\n\n",
        "Counted from the numbers above (agrees: our count reaches 75 % of the paper's on "
        "every dataset; half agrees: above 25 %):\n\n",
        "\n".join(verdicts(ours, paper_value, ratio, PAPER_OVERLAP_RATIO, host.values,
                           single_seed=True)) + "\n",
    ]
    return "".join(parts)


__all__ = ["side_by_side", "tables_markdown"]
