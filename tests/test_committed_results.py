"""The committed results recompute from their own ``results.json``: every figure of Tables I
and II and of the 2 x 2 control in ``results/*/tables.md`` is the number its run recorded."""

from __future__ import annotations

import json
import re
import statistics
from pathlib import Path

import pytest

from lab.stats import HOST_SPREADS, measure_host_spread

ROOT = Path(__file__).resolve().parents[1]
RESULTS = sorted(p.parent for p in (ROOT / "results").glob("paper-*/tables.md")
                 if (p.parent / "results.json").is_file())
COLUMNS = ("0", "1", "2", "unseen")
METRICS = ("abs_rel", "sq_rel", "rmse", "miou")


def _rows(section: str) -> dict[tuple[str, str], list[float]]:
    """(dataset, method) -> the row's numbers, read from a Markdown table."""
    out, dataset = {}, ""
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not re.fullmatch(r"[*<u>/0-9.]+", cells[2]):
            continue
        dataset = cells[0] or dataset
        out[dataset, cells[1]] = [float(re.sub(r"[*</u>]", "", c)) for c in cells[2:]]
    return out


def _section(text: str, title: str) -> str:
    start = text.index(title)
    end = text.find("\n## ", start + len(title))
    return text[start:end if end > 0 else None]


def _table_runs(runs: list[dict]) -> list[dict]:
    """The runs of Tables I and II: seed 0, the scale's decoder, the paper's training data."""
    return [r for r in runs if r["seed_offset"] == 0 and r["decoder_override"] is None
            and r["trained_on_noise_levels"] == ([0] if r["model"] == "baseline" else [0, 1, 2])]


@pytest.mark.parametrize("folder", RESULTS, ids=lambda p: p.name)
def test_tables_recompute_from_results_json(folder: Path) -> None:
    text = (folder / "tables.md").read_text()
    runs = json.loads((folder / "results.json").read_text())["runs"]
    rows = _rows(_section(text, "## Table I:")) | _rows(_section(text, "## Table II:"))
    table = _table_runs(runs)
    assert table and len(rows) == len(table)
    for r in table:
        want = [round(r["metrics"][c][m], 4) for c in COLUMNS if c in r["metrics"]
                for m in METRICS]
        assert rows[r["dataset"], r["model"]] == pytest.approx(want, abs=5e-5), r["directory"]


@pytest.mark.parametrize("folder", [f for f in RESULTS
                                    if "2 x 2 control" in (f / "tables.md").read_text()],
                         ids=lambda p: p.name)
def test_control_table_recomputes_from_results_json(folder: Path) -> None:
    text = _section((folder / "tables.md").read_text(), "(the 2 x 2 control)")
    runs = json.loads((folder / "results.json").read_text())["runs"]
    head = next(line for line in text.splitlines() if line.startswith("| trained on"))
    labels = [c.strip() for c in head.strip("|").split("|")][3:]
    keys = {"mIoU↑": "miou", "Abs Rel↓": "abs_rel"}
    lines = [line for line in text.splitlines() if line.startswith("| clean")]
    assert len(lines) == 4 and labels
    for line in lines:
        trained, model, seeds, *cells = [c.strip() for c in line.strip("|").split("|")]
        noise = [0] if trained == "clean" else [0, 1, 2]
        cell = [r for r in runs if r["formation"] == "pose" and r["model"] == model
                and r["decoder_override"] is None and r["trained_on_noise_levels"] == noise]
        assert len(cell) == int(seeds) == 3
        for label, shown in zip(labels, cells, strict=True):
            metric, column = label.rsplit(" ", 1)
            values = [r["metrics"][column.strip("[]")][keys[metric]] for r in cell]
            mean, std = (float(x) for x in shown.split(" ± "))
            assert mean == pytest.approx(statistics.fmean(values), abs=5e-5)
            assert std == pytest.approx(statistics.stdev(values), abs=5e-5)


@pytest.mark.parametrize("scale", sorted(HOST_SPREADS))
def test_each_host_spread_is_measured_from_its_committed_files(scale: str) -> None:
    spread = HOST_SPREADS[scale]
    a, b = (json.loads((ROOT / f).read_text()) for f in spread.files)
    measured = measure_host_spread(a, b)
    assert {m: round(s["rms"], 4) for m, s in measured.items()} == dict(spread.values)
    assert a["scale"]["name"] == scale


@pytest.mark.parametrize("folder", RESULTS, ids=lambda p: p.name)
def test_tables_are_what_report_writes_from_results_json(folder: Path, tmp_path: Path) -> None:
    """Every committed tables.md is what ``simgen experiment paper --report`` writes from its
    results.json with this simgen's rules (after a change to them: rerun ``--report``)."""
    from simgen.cli import main

    (tmp_path / "results.json").write_bytes((folder / "results.json").read_bytes())
    assert main(["experiment", "paper", "--report", "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "tables.md").read_text() == (folder / "tables.md").read_text()
