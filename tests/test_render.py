"""simgen render: real renders of the harbour, checked against geometry and the shard schema."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from simgen import cli  # noqa: E402
from simgen.core.conventions import CLASS_INDEX, CLASS_NAMES, backproject, intrinsics  # noqa: E402
from simgen.core.files import partial_path  # noqa: E402
from simgen.core.schema import REQUIRED_ATTRS  # noqa: E402
from simgen.core.shards import read_dataset_json, sha256_file  # noqa: E402
from simgen.formations import FormationConfig, formation_config_from_args, trajectory  # noqa: E402
from simgen.harbour import flight_area  # noqa: E402
from simgen.render import RenderPlan, render_dataset  # noqa: E402
from simgen.render.backend import render_driver  # noqa: E402

H, W = 60, 80


def small_plan(out: Path, formation: str = "circle", frames: int = 4, per_shard: int = 2,
               seed: int = 0, **kwargs) -> RenderPlan:
    config = FormationConfig(formation=formation, frames=frames, height=H, width=W, seed=seed,
                             **kwargs)
    return RenderPlan(formation=config, frames_per_shard=per_shard, out=out)


@pytest.fixture(scope="module")
def circle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("render") / "circle"
    render_dataset(small_plan(out), progress=False)
    return out


def load(directory: Path, name: str) -> np.ndarray:
    meta = read_dataset_json(directory)
    parts = []
    for s in meta["shards"]:
        with h5py.File(directory / s["file"], "r") as f:
            parts.append(f[name][()])
    return np.concatenate(parts)


def test_schema_of_a_small_render(circle):
    meta = read_dataset_json(circle)
    assert meta["frames"] == 4 and len(meta["shards"]) == 2
    assert meta["class_names"] == list(CLASS_NAMES)
    for s in meta["shards"]:
        path = circle / s["file"]
        assert sha256_file(path) == s["sha256"]
        with h5py.File(path, "r") as f:
            expected = {
                "rgb": (np.uint8, (2, 5, H, W, 3)), "depth": (np.float32, (2, 5, H, W)),
                "seg": (np.uint8, (2, 5, H, W)), "pose": (np.float64, (2, 5, 4, 4)),
                "K": (np.float64, (5, 3, 3)), "time": (np.float64, (2,)),
                "frame": (np.int64, (2,)),
            }
            for name, (dtype, shape) in expected.items():
                assert f[name].dtype == dtype and f[name].shape == shape, name
            assert f["rgb"].chunks == (1, 1, H, W, 3) and f["depth"].compression == "gzip"
            assert f["seg"].shuffle
            assert set(REQUIRED_ATTRS) <= set(f.attrs)
            assert json.loads(f.attrs["class_names"]) == list(CLASS_NAMES)
            # the driver that drew it: "llvmpipe (...); Mesa 25.0..." (Vulkan) or "...; 4.5 ..."
            renderer = f.attrs["renderer"]
            assert f.attrs["render_driver"] == render_driver(renderer) != "unknown"
            np.testing.assert_allclose(f["K"][0], intrinsics(90.0, H, W))
    np.testing.assert_array_equal(load(circle, "frame"), np.arange(4))
    np.testing.assert_allclose(load(circle, "time"), np.arange(4) / 5.0)


def test_poses_are_the_formation_trajectory(circle):
    plan = small_plan(circle)
    poses, _ = trajectory(plan.formation, flight_area(plan.scene_config()))
    np.testing.assert_allclose(load(circle, "pose"), poses, atol=1e-6)


def test_ground_pixels_backproject_onto_z0(circle):
    depth, seg, pose = load(circle, "depth"), load(circle, "seg"), load(circle, "pose")
    K = intrinsics(90.0, H, W)
    checked = 0
    for f in range(depth.shape[0]):
        for i in range(depth.shape[1]):
            ground = seg[f, i] == CLASS_INDEX["ground"]
            world = backproject(depth[f, i], K, pose[f, i])
            z = world[ground][:, 2]
            checked += z.size
            assert np.all(np.abs(z) < 0.02), np.abs(z).max()
    assert checked > 1000


def test_neighbour_depth_agrees_where_visible(circle):
    depth, pose = load(circle, "depth"), load(circle, "pose")
    K = intrinsics(90.0, H, W)
    agree, see_through = [], []
    for i, j in ((0, 1), (1, 2), (2, 3), (3, 4), (4, 0)):
        pts = backproject(depth[0, i], K, pose[0, i]).reshape(-1, 3)
        pts = pts[~np.isnan(pts[:, 0])]
        cam = (pts - pose[0, j][:3, 3]) @ pose[0, j][:3, :3]  # world -> camera j
        cam = cam[cam[:, 2] > 0.5]
        uv = cam @ K.T
        u, v = uv[:, 0] / uv[:, 2], uv[:, 1] / uv[:, 2]
        inside = (u > -0.5) & (u < W - 0.5) & (v > -0.5) & (v < H - 0.5)
        u, v, z = np.rint(u[inside]).astype(int), np.rint(v[inside]).astype(int), cam[inside, 2]
        dj = depth[0, j][v, u]
        ok = dj > 0
        rel = (dj[ok] - z[ok]) / z[ok]
        assert rel.size > 100
        # A point of camera i is either seen by j at the same depth, or hidden behind
        # something nearer (rel < 0). Seeing *past* it (rel > 0) only happens at pixel edges.
        agree.append(np.mean(np.abs(rel) < 0.03))
        see_through.append(np.mean(rel > 0.05))
    assert np.median(agree) > 0.5, agree
    assert max(see_through) < 0.08, see_through


def test_classes_and_sky(circle):
    seg, depth = load(circle, "seg"), load(circle, "depth")
    present = {CLASS_NAMES[c] for c in np.unique(seg)}
    assert len(present) >= 5, present
    assert np.all(depth[seg == CLASS_INDEX["sky"]] == 0)
    assert np.all(depth >= 0) and not np.isnan(depth).any()
    rgb = load(circle, "rgb")
    assert rgb.std() > 10  # a real picture, not a flat fill


def test_same_seed_same_arrays_for_one_and_two_workers(tmp_path):
    one = tmp_path / "one"
    two = tmp_path / "two"
    render_dataset(small_plan(one, frames=2, per_shard=1), workers=1, progress=False)
    render_dataset(small_plan(two, frames=2, per_shard=1), workers=2, progress=False)
    for name in ("rgb", "depth", "seg", "pose"):
        np.testing.assert_array_equal(load(one, name), load(two, name), err_msg=name)
    other = tmp_path / "other"
    render_dataset(small_plan(other, frames=2, per_shard=1, seed=1), progress=False)
    assert not np.array_equal(load(one, "rgb"), load(other, "rgb"))
    assert not np.array_equal(load(one, "pose"), load(other, "pose"))


def test_slices_make_the_same_dataset(tmp_path, circle):
    out = tmp_path / "sliced"
    assert render_dataset(small_plan(out), shard_index=1, num_shards=2, progress=False) is None
    assert not (out / "dataset.json").exists() and (out / "shard-00001.h5").exists()
    meta = render_dataset(small_plan(out), shard_index=0, num_shards=2, progress=False)
    assert meta is not None and meta["frames"] == 4
    np.testing.assert_array_equal(load(out, "rgb"), load(circle, "rgb"))


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--formation", "square"], "unknown formation 'square'; valid: circle, rotation, pose"),
        (["--frames", "0"], "--frames 0: must be an integer in 1..1000000"),
        (["--height", "-5"], "--height -5: must be an integer in 1..8192"),
        (["--width", "20000"], "--width 20000: must be an integer in 1..8192"),
        (["--frames-per-shard", "0"], "--frames-per-shard 0: must be an integer in 1.."),
        (["--workers", "0"], "--workers 0: must be an integer in 1..256"),
        (["--frames", "1000000000000"], "--frames 1000000000000: must be an integer in 1.."),
        (["--speed", "nan"], "--speed nan: must be a finite number"),
        (["--altitude", "inf"], "--altitude inf: must be a finite number"),
        (["--fps", "nan"], "--fps nan: must be a finite number"),
        (["--seed", "-1"], "--seed -1: must be an integer in 0..4294967295"),
        (["--shard-index", "3", "--num-shards", "2"], "--shard-index 3 must lie in 0..1"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, flags, message):
    out = tmp_path / "out"
    code = cli.main(["render", "--frames", "2", "--out", str(out), "--no-progress", *flags])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and err.count("\n") == 0
    assert not out.exists()


def test_unwritable_and_existing_outputs_are_refused(tmp_path, capsys, circle):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert cli.main(["render", "--frames", "1", "--out", str(blocker / "x"), "--no-progress"]) == 2
    assert "is not a directory" in capsys.readouterr().err
    before = sha256_file(circle / "shard-00000.h5")
    assert cli.main(["render", "--frames", "4", "--frames-per-shard", "2", "--height", str(H),
                     "--width", str(W), "--out", str(circle), "--no-progress"]) == 2
    assert "add --force to overwrite it or --resume" in capsys.readouterr().err
    assert sha256_file(circle / "shard-00000.h5") == before


def test_interrupt_leaves_no_complete_looking_shard_and_resume_finishes(tmp_path, monkeypatch,
                                                                       circle):
    out = tmp_path / "interrupted"
    plan = small_plan(out)
    from simgen.core.shards import ShardWriter

    original = ShardWriter.add_frame
    calls = {"n": 0}

    def add_frame_then_interrupt(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:  # first frame of the second shard
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ShardWriter, "add_frame", add_frame_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        render_dataset(plan, progress=False)
    monkeypatch.setattr(ShardWriter, "add_frame", original)
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.h5"]
    first = sha256_file(out / "shard-00000.h5")
    meta = render_dataset(plan, resume=True, progress=False)
    assert meta["frames"] == 4 and sha256_file(out / "shard-00000.h5") == first
    np.testing.assert_array_equal(load(out, "depth"), load(circle, "depth"))


def test_killed_process_leaves_only_a_hidden_partial(tmp_path):
    out = tmp_path / "killed"
    code = f"""
import os
os.environ.setdefault("MUJOCO_GL", "egl")
from pathlib import Path
from simgen.formations import FormationConfig
from simgen.render import FrameSource, RenderPlan, render_shard
plan = RenderPlan(FormationConfig(frames=2, height={H}, width={W}), 2, Path({str(out)!r}))
plan.out.mkdir(parents=True)
render_shard(FrameSource(plan), 0, tick=lambda n: os._exit(9))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 9, proc.stderr
    assert not (out / "shard-00000.h5").exists()
    assert partial_path(out / "shard-00000.h5").exists()
    meta = render_dataset(small_plan(out, frames=2), resume=True, progress=False)
    assert meta["frames"] == 2 and not partial_path(out / "shard-00000.h5").exists()


def shared_ground_fraction(directory: Path, cell: float = 1.0) -> float:
    """Ground cells seen by two or more cameras / cells seen by any (frame 0)."""
    depth, seg, pose = load(directory, "depth"), load(directory, "seg"), load(directory, "pose")
    K = intrinsics(90.0, H, W)
    seen = []
    for i in range(depth.shape[1]):
        pts = backproject(depth[0, i], K, pose[0, i])[seg[0, i] == CLASS_INDEX["ground"]]
        seen.append({tuple(c) for c in np.floor(pts[:, :2] / cell).astype(int)})
    counts: dict = {}
    for cells in seen:
        for c in cells:
            counts[c] = counts.get(c, 0) + 1
    return sum(1 for n in counts.values() if n >= 2) / max(1, len(counts))


def test_rotation_overlaps_less_than_circle(tmp_path, circle):
    rotation = tmp_path / "rotation"
    render_dataset(small_plan(rotation, formation="rotation", frames=1, per_shard=1),
                   progress=False)
    assert shared_ground_fraction(rotation) < shared_ground_fraction(circle)


def test_backend_error_names_both_backends(monkeypatch):
    import simgen.render.backend as render

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)  # restored afterwards too
    monkeypatch.delitem(sys.modules, "mujoco")  # as in a fresh process (restored afterwards)
    monkeypatch.setattr(render, "_probe_backend", lambda name: f"no {name} here")
    with pytest.raises(render.RenderError, match=r"MUJOCO_GL=egl failed \(no egl here\); "
                                                 r"MUJOCO_GL=osmesa failed \(no osmesa here\)"):
        render.select_gl_backend()
    monkeypatch.setattr(render, "_probe_backend", lambda name: None if name == "osmesa" else "x")
    assert render.select_gl_backend() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"


def test_users_backend_wins(monkeypatch):
    import simgen.render.backend as render

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(render, "_probe_backend", lambda name: pytest.fail("probed"))
    assert render.select_gl_backend() == "egl"


def test_force_on_a_slice_keeps_the_other_slices_shards(tmp_path):
    out = tmp_path / "sliced"
    render_dataset(small_plan(out), shard_index=1, num_shards=2, progress=False)
    other = sha256_file(out / "shard-00001.h5")
    render_dataset(small_plan(out), shard_index=0, num_shards=2, force=True, progress=False)
    assert sha256_file(out / "shard-00001.h5") == other
    assert read_dataset_json(out)["frames"] == 4


def test_the_remake_command_makes_the_same_settings(tmp_path):
    """The command verify prints is derived from the recorded settings' fields: parsed by
    ``simgen render``'s own flags it gives back exactly the settings it came from."""
    import argparse
    import shlex

    from simgen.harbour.cli import layout_from_args
    from simgen.render.cli import add_arguments
    from simgen.render.shard import render_command

    config = FormationConfig(formation="pose", frames=6, height=H, width=W, fovy_deg=80.0,
                             pitch_deg=40.0, speed=2.5, seed=3)
    plan = RenderPlan(formation=config, frames_per_shard=3, out=tmp_path / "d",
                      scene_params={"block_rows": 3, "fill": 0.5}, renderer="classic",
                      instances=True)
    command = render_command(plan.to_json(), plan.out)
    assert "--fovy 80.0" in command and "--pitch 40.0" in command
    assert "--block-rows 3" in command and "--block-columns" not in command  # defaults left out
    assert command.endswith(f"--out {plan.out} --resume")
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(shlex.split(command)[2:])
    again = RenderPlan(formation=formation_config_from_args(args),
                       frames_per_shard=args.frames_per_shard, out=args.out,
                       scene_params=layout_from_args(args), renderer=args.renderer,
                       instances=args.instances)
    assert again.to_json() == plan.to_json()


def test_a_classic_shard_names_its_opengl_driver(tmp_path):
    plan = RenderPlan(FormationConfig(frames=1, height=16, width=24), 1, tmp_path / "c",
                      renderer="classic")
    render_dataset(plan, progress=False)
    with h5py.File(tmp_path / "c" / "shard-00000.h5") as f:
        driver = f.attrs["render_driver"]
    # the OpenGL renderer and version: "llvmpipe (LLVM 15.0.6, 256 bits); 4.5 (...) Mesa 25.0.7"
    assert driver == render_driver("classic") and "; " in driver and driver != "unknown"


def test_the_flights_of_one_harbour_share_one_model_build(tmp_path):
    """A model holds the harbour, the drones and their cameras, not the path: other paths,
    formations and frame counts over one harbour reuse the build (seconds each); other
    cameras or image sizes do not, and a shared model renders what a fresh one does."""
    import simgen.render.shard as shard_module
    from simgen.render.shard import FrameSource, build_model

    def plan(**kw):
        return RenderPlan(FormationConfig(**{"frames": 2, "height": 24, "width": 32, **kw}), 1,
                          tmp_path / "unused", renderer="classic")

    model = build_model(plan())[0]
    assert build_model(plan(path_seed=7, frames=5))[0] is model
    assert build_model(plan(formation="pose"))[0] is model
    other = build_model(plan(fovy_deg=70.0))[0]
    assert other is not model
    assert other.cam_fovy[0] == 70.0 and model.cam_fovy[0] == 90.0
    assert build_model(plan(cameras=3))[0].ncam == 3

    def first_frame(p):
        source = FrameSource(p)
        try:
            source.set_frame(0)
            return source.renderer.render(source.data)
        finally:
            source.close()

    flight = plan(path_seed=7, frames=5)
    shared = first_frame(flight)  # on the model built for another flight
    shard_module._compiled.cache_clear()
    fresh = first_frame(flight)  # on a model built for this one
    for a, b in zip(shared, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
