"""``simgen demo --tiny`` end to end (real render, corrupt, train, evaluate, report), reuse of
finished work on a second run, and the workspace's refusals."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from lab.scale import NOISE_LEVELS, TINY  # noqa: E402
from lab.workspace import Workspace  # noqa: E402
from simgen.cli import main  # noqa: E402
from simgen.core.errors import UsageError  # noqa: E402

pytest.importorskip("torch")

NUMBER = re.compile(r"^(\*\*|<u>)?\d+\.\d{4}(\*\*|</u>)?$")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory, one_torch_thread) -> Path:
    out = tmp_path_factory.mktemp("demo") / "demo"
    assert main(["demo", "--tiny", "--out", str(out), "--no-progress"]) == 0
    return out


def table_rows(markdown: str) -> list[list[str]]:
    """Body rows of the Markdown tables in ``markdown`` (cells stripped, header skipped)."""
    rows = []
    for line in markdown.splitlines():
        if line.startswith("| ") and not line.startswith("| dataset"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def test_demo_tiny_writes_report_and_table(demo_dir: Path, capsys) -> None:
    report = demo_dir / "report.png"
    assert report.is_file() and report.stat().st_size > 20_000
    with Image.open(report) as im:
        width, height = im.size
    assert width >= 1000 and height >= 600  # chart row + 3 qualitative rows of 7 panels
    rows = table_rows((demo_dir / "table.md").read_text())
    assert [r[1] for r in rows] == ["baseline", "mp-pose"]
    for r in rows:
        cells = r[2:]
        assert len(cells) == 4 * len(NOISE_LEVELS)
        assert all(NUMBER.match(c) for c in cells), r
    results = json.loads((demo_dir / "results.json").read_text())
    assert [r["model"] for r in results["runs"]] == ["baseline", "mp-pose"]
    assert results["runs"][0]["trained_on_noise_levels"] == [0]
    assert results["runs"][1]["trained_on_noise_levels"] == [0, 1, 2]
    for run in results["runs"]:
        assert set(run["metrics"]) == {"0", "1", "2"}
        assert run["config"]["model"] == run["model"]
        assert run["metrics"]["0"]["split"] == "test"
    for name in ("circle", "circle-noisy1", "circle-noisy2"):
        assert (demo_dir / "data" / name / "dataset.json").is_file()


def test_demo_rerun_reuses_finished_work(demo_dir: Path, capsys) -> None:
    markers = sorted(demo_dir.glob("runs/*/result.json")) + sorted(
        demo_dir.glob("data/*/dataset.json"))
    before = {p: p.stat().st_mtime_ns for p in markers}
    assert main(["demo", "--tiny", "--out", str(demo_dir), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "finished earlier; kept" in out and "already rendered; kept" in out
    assert {p: p.stat().st_mtime_ns for p in markers} == before
    assert (demo_dir / "report.png").is_file()


def test_demo_refuses_foreign_directory(tmp_path: Path, capsys) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["demo", "--tiny", "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "no simgen demo wrote" in err and "notes.txt" in err
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_workspace_of_another_scale_needs_force(tmp_path: Path) -> None:
    ws = Workspace(tmp_path / "w", "demo", TINY, 0, False, ("report.png",))
    ws.open()
    (tmp_path / "w" / "runs").mkdir()
    other = dataclasses.replace(TINY, steps=2)
    with pytest.raises(UsageError, match=r"scale tiny with another scale; pass --force"):
        Workspace(tmp_path / "w", "demo", other, 0, False, ("report.png",))
    Workspace(tmp_path / "w", "demo", other, 0, True, ("report.png",))  # --force clears ours
    assert not (tmp_path / "w" / "runs").exists()


def test_bad_threads_is_a_usage_error(tmp_path: Path, capsys) -> None:
    assert main(["demo", "--tiny", "--out", str(tmp_path / "d"), "--threads", "0"]) == 2
    assert "--threads 0 must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
