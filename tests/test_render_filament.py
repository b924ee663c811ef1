"""The Filament renderer: labels exact and aligned with its RGB, the look recorded, bytes
independent of the worker count, the renderer choice and the look flags."""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.conventions import CLASS_INDEX, backproject, intrinsics
from simgen.core.shards import read_attrs, sha256_file
from simgen.formations import FormationConfig
from simgen.harbour.look import LookConfig, LookError, sun_from_hour
from simgen.render import FrameSource, RenderPlan, render_dataset
from simgen.render import backend as render_backend
from simgen.render.backend import render_driver
from simgen.render.vulkan import vulkan_driver

H, W = 60, 80


def plan(out: Path, renderer: str = "filament", frames: int = 2, per_shard: int = 1,
         **kwargs) -> RenderPlan:
    return RenderPlan(FormationConfig(frames=frames, height=H, width=W), per_shard, out,
                      renderer=renderer, **kwargs)


@pytest.fixture(scope="module")
def both(tmp_path_factory) -> dict[str, dict[str, np.ndarray]]:
    """Frame 0 of the same poses through both renderers."""
    out = {}
    for renderer in ("filament", "classic"):
        source = FrameSource(plan(tmp_path_factory.mktemp(renderer), renderer))
        pose = source.set_frame(0)
        rgb, depth, seg = source.renderer.render(source.data)
        source.close()
        out[renderer] = {"rgb": rgb, "depth": depth, "seg": seg, "pose": pose}
    return out


def test_depth_and_segmentation_agree_with_the_classic_renderer(both):
    f, c = both["filament"], both["classic"]
    np.testing.assert_array_equal(f["pose"], c["pose"])
    valid = (f["depth"] > 0) & (c["depth"] > 0)
    assert valid.mean() > 0.9
    assert np.array_equal(f["depth"] > 0, c["depth"] > 0) or \
        np.mean((f["depth"] > 0) != (c["depth"] > 0)) < 1e-3
    rel = np.abs(f["depth"][valid] - c["depth"][valid]) / c["depth"][valid]
    assert np.mean(rel < 0.01) > 0.99, np.percentile(rel, [50, 99])
    assert np.mean(f["seg"] == c["seg"]) > 0.99


def test_ground_pixels_back_project_onto_the_quay_plane(both):
    f = both["filament"]
    K = intrinsics(90.0, H, W)
    for i in range(f["depth"].shape[0]):
        ground = f["seg"][i] == CLASS_INDEX["ground"]
        if ground.sum() < 20:
            continue
        pts = backproject(f["depth"][i], K, f["pose"][i])[ground]
        assert np.median(np.abs(pts[:, 2])) < 0.05, i


def _edge_profile(rgb: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Mean RGB gradient at segmentation boundaries shifted by -2..2 pixels (columns)."""
    lum = rgb.astype(np.float64).mean(axis=-1)
    grad = np.abs(np.diff(lum, axis=1))                   # between columns x and x + 1
    boundary = seg[:, 1:] != seg[:, :-1]
    profile = []
    for shift in range(-2, 3):
        b = np.roll(boundary, shift, axis=1)
        b[:, :2] = b[:, -2:] = False
        profile.append(grad[b].mean())
    return np.array(profile)


def test_segmentation_boundaries_fall_on_rgb_edges(both):
    f = both["filament"]
    profiles = np.stack([_edge_profile(f["rgb"][i], f["seg"][i]) for i in range(len(f["rgb"]))])
    mean = profiles.mean(axis=0)
    assert int(np.argmax(mean)) == 2, mean          # strongest RGB edge at shift 0
    assert mean[2] > 1.5 * max(mean[0], mean[4]), mean


def test_same_bytes_whatever_the_number_of_workers(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    render_dataset(plan(one, frames=2), workers=1, progress=False)
    render_dataset(plan(two, frames=2), workers=2, progress=False)
    for name in ("shard-00000.h5", "shard-00001.h5"):
        assert sha256_file(one / name) == sha256_file(two / name)


def test_a_next_shard_opened_ahead_in_its_thread_writes_the_same_bytes(tmp_path, monkeypatch):
    """One process of short shards opens each next shard's renderer in a thread of its own and
    draws its first frame there meanwhile; the shards are those of renderers opened in turn."""
    import simgen.render.filament as filament
    from simgen.render import shard as shard_module

    opened = []

    class Spy(filament.ThreadedRenderer):
        def __init__(self, *args):
            opened.append(self)
            super().__init__(*args)

    monkeypatch.setattr(filament, "ThreadedRenderer", Spy)
    ahead, in_turn = tmp_path / "ahead", tmp_path / "in_turn"
    render_dataset(plan(ahead, frames=6, per_shard=2), workers=1, progress=False)
    assert len(opened) == 2  # shards 1 and 2 were opened ahead
    monkeypatch.setattr(shard_module, "PREFETCH_FRAMES", 0)
    render_dataset(plan(in_turn, frames=6, per_shard=2), workers=1, progress=False)
    assert len(opened) == 2
    for name in ("shard-00000.h5", "shard-00001.h5", "shard-00002.h5"):
        assert sha256_file(ahead / name) == sha256_file(in_turn / name)
    assert not [t for t in threading.enumerate() if t.name.startswith("filament")]


def test_a_renderer_opened_ahead_is_freed_with_its_source(tmp_path):
    """Closing a source while the next shard's renderer still draws its first frame ends
    that thread too; a source told the shard it already renders opens nothing."""
    source = FrameSource(plan(tmp_path, frames=4, per_shard=2))
    source.start_shard(0, then=1)
    assert [t for t in threading.enumerate() if t.name.startswith("filament")]
    source.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("filament")]
    source.start_shard(1, then=1)
    assert not [t for t in threading.enumerate() if t.name.startswith("filament")]
    source.close()


def test_a_failed_start_of_a_threaded_renderer_is_raised_by_its_first_frame(monkeypatch):
    """A renderer whose Vulkan fails in its own thread says so to the caller, with the remedy."""
    import mujoco
    from mujoco import mjrf

    import simgen.render.filament as filament

    def no_vulkan(config):
        raise RuntimeError("no Vulkan device")

    monkeypatch.setattr(mjrf, "Context", no_vulkan)
    renderer = filament.ThreadedRenderer(mujoco.MjModel.from_xml_string("<mujoco/>"), H, W,
                                         np.zeros(1, np.uint8))
    with pytest.raises(render_backend.RenderError, match=r"no Vulkan device.*--renderer classic"):
        renderer.render(None)
    renderer.close()
    renderer.close()  # safe twice
    with pytest.raises(RuntimeError, match="closed"):
        renderer.render(None)


def test_the_renderer_and_look_are_recorded(tmp_path):
    out = tmp_path / "haze"
    render_dataset(plan(out, frames=1, look=LookConfig(weather="haze")), progress=False)
    with h5py.File(out / "shard-00000.h5") as f:
        attrs = read_attrs(f)
    assert attrs["renderer"] == "filament" and "filament" in attrs["renderer_version"]
    assert attrs["render_driver"] == render_driver("filament") == vulkan_driver()
    assert attrs["look"]["weather"] == "haze" and attrs["look"]["resolved"]["fog"] > 0
    assert attrs["render"]["renderer"] == "filament"


def test_randomize_draws_a_look_per_shard_from_the_seed(tmp_path):
    looks = {}
    for name in ("a", "b"):
        render_dataset(plan(tmp_path / name, frames=2, randomize=True), progress=False)
        looks[name] = []
        for i in range(2):
            with h5py.File(tmp_path / name / f"shard-0000{i}.h5") as f:
                a = read_attrs(f)
            looks[name].append((a["look"], a["scene"]["sun_azimuth_deg"]))
    assert looks["a"] == looks["b"]                     # same seed: same looks
    assert looks["a"][0] != looks["a"][1]               # two shards: two looks


def test_sun_from_hour_follows_the_sky():
    el_noon, az_noon = sun_from_hour(12.0)
    assert el_noon == pytest.approx(90 - 51.9 + 23.44, abs=0.1)
    assert az_noon == pytest.approx(270.0, abs=0.5)     # due south: -y in the harbour
    el_am, az_am = sun_from_hour(8.0)
    el_pm, az_pm = sun_from_hour(16.0)
    assert el_am == pytest.approx(el_pm, abs=1e-6) and el_am < el_noon
    assert math.cos(math.radians(az_am)) > 0 > math.cos(math.radians(az_pm))  # east, west
    with pytest.raises(LookError, match=r"needs >= 10 deg"):
        sun_from_hour(2.0)


def test_the_default_falls_back_to_classic_with_a_notice(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(render_backend, "filament_problem", lambda: "no Vulkan here")
    out = tmp_path / "fallback"
    args = ["render", "--frames", "1", "--height", "32", "--width", "40", "--out", str(out),
            "--no-progress"]
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert "notice: the Filament renderer cannot start (no Vulkan here)" in err
    assert "apt-get install mesa-vulkan-drivers libvulkan1" in err
    assert json.loads((out / "dataset.json").read_text())["render"]["renderer"] == "classic"
    assert cli.main([*args[:-3], "--out", str(tmp_path / "x"), "--renderer", "filament"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass --renderer classic" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("flags, message", [
    (["--renderer", "raytracer"], "--renderer 'raytracer' is not one of: filament, classic"),
    (["--weather", "foggy"], "weather 'foggy' is not one of: clear, haze, overcast"),
    (["--time-of-day", "2"], "--time-of-day: time of day 2 h puts the sun"),
    (["--haze", "1.5"], "--haze: haze 1.5 is outside 0..0.02 per metre"),
    (["--renderer", "classic", "--weather", "haze"], "set the Filament look"),
])
def test_bad_look_flags_exit_2_and_write_nothing(tmp_path, capsys, flags, message):
    out = tmp_path / "bad"
    assert cli.main(["render", "--frames", "1", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("simgen render: error: "), err
    assert message in err, err
    assert not out.exists()
