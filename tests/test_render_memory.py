"""Memory of a render stays flat over its shards (both renderers), bench/soak.py runs, and
the worker processes that replace each other keep the bytes. No wall clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import simgen.render.filament as filament
from simgen.formations import FormationConfig
from simgen.render import RenderPlan, render_dataset

ROOT = Path(__file__).resolve().parent.parent
SOAK = ROOT / "bench" / "soak.py"


def soak(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SOAK), "--plot", str(tmp_path / "soak.png"),
                           *args], capture_output=True, text=True, cwd=ROOT, timeout=900)


def test_soak_smoke_prints_figures_and_writes_the_plot(tmp_path):
    done = soak(tmp_path, "--frames", "2", "--shards", "2", "--size", "16x24",
                "--renderers", "classic", "--workers", "1")
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.splitlines()[-1])
    run = figures["runs"]["classic --workers 1"]
    assert len(run["rss_mb"]) == 2 and all(r > 0 for r in run["rss_mb"])
    assert run["peak_mb"] >= max(run["rss_mb"]) and run["peak_process_mb"] > 0
    assert isinstance(run["growth_mb_per_shard"], float)
    assert (tmp_path / "soak.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_soak_refuses_a_bad_size_in_one_line(tmp_path):
    done = soak(tmp_path, "--size", "big")
    assert done.returncode == 2
    assert "--size 'big' is not HEIGHTxWIDTH" in done.stderr
    assert not (tmp_path / "soak.png").exists()


@pytest.mark.parametrize("renderer", ["filament", "classic"])
def test_rss_after_6_shards_within_100_mb_of_rss_after_2(tmp_path, renderer):
    """One process renders 6 shards: what each shard's renderer took is given back."""
    done = soak(tmp_path, "--frames", "6", "--shards", "6", "--size", "32x48",
                "--renderers", renderer, "--workers", "1")
    assert done.returncode == 0, done.stderr
    rss = json.loads(done.stdout.splitlines()[-1])["runs"][f"{renderer} --workers 1"]["rss_mb"]
    assert len(rss) == 6
    assert rss[5] - rss[1] <= 100, f"RSS after each shard (MB): {rss}"


def test_replaced_worker_processes_write_the_same_bytes(tmp_path, monkeypatch):
    """Filament renders beyond SHARDS_PER_PROCESS shards go to worker processes that are
    replaced in turn; every shard's bytes are those of the one-process render."""
    config = FormationConfig(frames=3, height=24, width=32)
    one = render_dataset(RenderPlan(config, 1, tmp_path / "one"), workers=1, progress=False)
    monkeypatch.setattr(filament, "SHARDS_PER_PROCESS", 1)  # a fresh process every shard
    replaced = render_dataset(RenderPlan(config, 1, tmp_path / "replaced"), workers=1,
                              progress=False)
    assert [s["sha256"] for s in replaced["shards"]] == [s["sha256"] for s in one["shards"]]
