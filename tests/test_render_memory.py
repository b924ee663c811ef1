"""Memory of a render stays flat over its shards (both renderers), bench/soak.py runs, and
the worker processes that replace each other keep the bytes. No wall clock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import simgen.render.filament as filament
from simgen.formations import FormationConfig
from simgen.render import RenderError, RenderPlan, render_dataset
from simgen.render.backend import render_driver

ROOT = Path(__file__).resolve().parent.parent
SOAK = ROOT / "bench" / "soak.py"


def soak(tmp_path: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SOAK), "--plot", str(tmp_path / "soak.png"),
                           *args], capture_output=True, text=True, cwd=ROOT, timeout=900,
                          env=env)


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


def test_classic_rss_after_6_shards_within_100_mb_of_rss_after_2(tmp_path):
    """One process renders 6 shards with one renderer: nothing accumulates."""
    done = soak(tmp_path, "--frames", "30", "--shards", "6", "--size", "48x64",
                "--renderers", "classic", "--workers", "1")
    assert done.returncode == 0, done.stderr
    rss = json.loads(done.stdout.splitlines()[-1])["runs"]["classic --workers 1"]["rss_mb"]
    assert len(rss) == 6
    assert rss[5] - rss[1] <= 100, f"RSS after each shard (MB): {rss}"


def test_filament_rss_after_6_shards_within_100_mb_of_rss_after_2(tmp_path):
    """6 shards of 5 frames: each shard's renderer hands its memory back, with the next
    shard's open ahead (short shards: simgen.render.shard.prefetches). On Mesa 25's lavapipe
    nothing else stays; an older lavapipe's per-view shaders go with the process that is
    replaced every 20 frames. Before both, one process grew 158 MB from shard 2 to shard 6 at
    this size."""
    env = {k: v for k, v in os.environ.items() if k != filament.FRAMES_PER_PROCESS_ENV}
    done = soak(tmp_path, "--frames", "30", "--shards", "6", "--size", "48x64",
                "--renderers", "filament", "--workers", "1", env=env)
    assert done.returncode == 0, done.stderr
    run = json.loads(done.stdout.splitlines()[-1])["runs"]["filament --workers 1"]
    # A shard's peak, not RSS at the moment its file appears: that lands at a random phase of
    # the shard's fresh renderer (open: ~+300 MB at this size, or just closed). The highest of
    # shards 3-6 against the higher of shards 1-2 (one shard's peak moves by ~100 MB with the
    # phase at which the next renderer opens: 1544, 1454, then at most 1624 in a CI run under
    # load); the last one peaks lower, with no next shard's renderer opened ahead.
    peaks = run["shard_peak_mb"]
    assert len(peaks) == 6
    assert max(peaks[2:]) - max(peaks[:2]) <= 100, f"peak RSS of each shard: {peaks}"


@pytest.mark.slow
def test_filament_6_shards_peak_within_150_mb_of_2_shards(tmp_path):
    """The issue's check at the default bound, on small images (what lavapipe leaks per lit
    view does not depend on the size): a render of 10-frame shards peaks within 150 MB of a
    2-shard one however many shards it has, because no process renders more frames than the
    2-shard render does. With the earlier bound of 100 frames, 10 shards peaked 429 MB above
    2 at 96 x 128."""
    env = {k: v for k, v in os.environ.items() if k != filament.FRAMES_PER_PROCESS_ENV}
    peaks = {}
    for shards in (2, 6):
        done = soak(tmp_path, "--frames", str(10 * shards), "--shards", str(shards), "--size",
                    "32x48", "--renderers", "filament", "--workers", "1", env=env)
        assert done.returncode == 0, done.stderr
        peaks[shards] = json.loads(done.stdout.splitlines()[-1])["runs"]["filament --workers 1"]
    assert len(peaks[6]["rss_mb"]) == 6
    if filament.frames_per_process() is not None:  # a leaking lavapipe: processes replaced
        assert peaks[6]["processes"] > peaks[2]["processes"]
    assert peaks[6]["peak_mb"] - peaks[2]["peak_mb"] <= 150, \
        f"peak RSS (MB): 2 shards {peaks[2]['peak_mb']}, 6 shards {peaks[6]['peak_mb']}"


#: One Filament renderer, RSS growth per frame (MB) with the look's ambient occlusion on, then
#: off: run in a fresh interpreter so nothing else moves its RSS.
GROWTH_PROBE = """
import json, mujoco
from simgen.formations import FormationConfig
from simgen.render import RenderPlan
from simgen.render.backend import release_freed_memory
from simgen.render.filament import FilamentRenderer
from simgen.render.shard import FrameSource

def rss_mb():
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) / 1024 for ln in f if ln.startswith("VmRSS"))

def growth(renderer, frames=8, warmup=3):
    # warm-up: a new context compiles its pipelines over its first frames (~30 MB each)
    for k in range(warmup + frames):
        source.set_frame(k)
        renderer.render(source.data)
        if k == warmup - 1:
            release_freed_memory()
            start = rss_mb()
    release_freed_memory()
    return (rss_mb() - start) / frames

source = FrameSource(RenderPlan(FormationConfig(frames=11, height=32, width=48), 11, "unused"))
out = {"ao_on": growth(source.renderer)}
source.close()
source.model.numeric("filament.ao.enabled").data[:] = 0.0
with FilamentRenderer(source.model, 32, 48, source.geom_class) as renderer:
    out["ao_off"] = growth(renderer)
print(json.dumps(out))
"""


@pytest.mark.slow
def test_what_a_filament_process_keeps_comes_from_the_ambient_occlusion_pass():
    """simgen.render.filament's Memory note: lavapipe compiles (and never frees) a shader each
    time the ambient-occlusion pass is bound, once per lit view; without that pass a frame
    leaves next to nothing. If lavapipe stops keeping it, the bound can rise."""
    done = subprocess.run([sys.executable, "-c", GROWTH_PROBE], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    mb = json.loads(done.stdout.splitlines()[-1])
    driver = render_driver("filament")
    # A leaking lavapipe keeps ~7.5 MB a frame (1.5 per lit view); Mesa 25's ~0.7 is the
    # allocator's noise, which CI has seen reach 2.2 over 4 frames. The line between: 4 MB.
    if filament.driver_frames_per_process(driver) is None:
        # No bound on this driver (Mesa 25 lavapipe): it must keep no shader per lit view.
        assert mb["ao_on"] < 4.0, f"{driver} keeps {mb} MB a frame: it needs a bound"
    else:
        assert mb["ao_on"] > 4.0 and mb["ao_off"] < 4.0, f"RSS growth per frame (MB): {mb}"


def test_frames_per_process_refuses_a_bad_value(monkeypatch):
    monkeypatch.setenv(filament.FRAMES_PER_PROCESS_ENV, "0")
    with pytest.raises(RenderError, match=r"SIMGEN_FILAMENT_FRAMES_PER_PROCESS='0' is not a "
                                          r"positive integer; unset it"):
        filament.frames_per_process()
    monkeypatch.delenv(filament.FRAMES_PER_PROCESS_ENV)
    assert filament.frames_per_process() == filament.driver_frames_per_process(
        render_driver("filament"))


@pytest.mark.parametrize("driver, frames", [
    ("llvmpipe (LLVM 15.0.6, 256 bits); Mesa 22.3.6 (LLVM 15.0.6)", filament.FRAMES_PER_PROCESS),
    ("llvmpipe (LLVM 15.0.6, 256 bits); Mesa 24.2.8-1 (LLVM 19.1.7)", filament.FRAMES_PER_PROCESS),
    ("llvmpipe (LLVM 15.0.6, 256 bits); Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)", None),
    ("llvmpipe (LLVM 19.1.7, 256 bits); Mesa 26.1.0 (LLVM 19.1.7)", None),
    ("unknown", filament.FRAMES_PER_PROCESS),
    ("NVIDIA H100 80GB HBM3; 550.54.15", None),
])
def test_only_a_lavapipe_that_keeps_shaders_gets_a_bound(driver, frames):
    assert filament.driver_frames_per_process(driver) == frames


def test_replaced_worker_processes_write_the_same_bytes(tmp_path, monkeypatch):
    """Filament renders beyond frames_per_process() frames go to worker processes that are
    replaced in turn; every shard's bytes are those of the one-process render."""
    config = FormationConfig(frames=3, height=24, width=32)
    one = render_dataset(RenderPlan(config, 1, tmp_path / "one"), workers=1, progress=False)
    monkeypatch.setenv(filament.FRAMES_PER_PROCESS_ENV, "1")  # a fresh process every shard
    replaced = render_dataset(RenderPlan(config, 1, tmp_path / "replaced"), workers=1,
                              progress=False)
    assert [s["sha256"] for s in replaced["shards"]] == [s["sha256"] for s in one["shards"]]


def test_a_lavapipe_that_keeps_shaders_is_named_with_the_remedy(monkeypatch):
    from simgen.render.backend import choose_renderer

    monkeypatch.setenv("SIMGEN_FILAMENT_OK", "1")
    monkeypatch.setenv("SIMGEN_FILAMENT_DRIVER",
                       "llvmpipe (LLVM 15.0.6, 256 bits); Mesa 22.3.6 (LLVM 15.0.6)")
    renderer, notice = choose_renderer(None)
    assert renderer == "filament" and "Mesa 22.3.6" in notice
    assert "every 20 frames" in notice and "bookworm-backports mesa-vulkan-drivers" in notice
    monkeypatch.setenv("SIMGEN_FILAMENT_DRIVER",
                       "llvmpipe (LLVM 15.0.6, 256 bits); Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)")
    assert choose_renderer("filament") == ("filament", None)
