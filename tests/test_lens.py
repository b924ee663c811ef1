"""Lenses on real renders, both renderers: what OpenCV reads of a distorted shard is true.

Each renderer draws one pose as a pinhole, through the drone preset's mild barrel, a strong
barrel and a fisheye (96 x 128, two frames, two cameras, ``--instances``), and the shards are
checked with OpenCV alone: its projection of known objects lands on their instance ids, its
undistorted ground pixels back-project onto z = 0, its undistortion of a distorted render is
the pinhole render, and zero coefficients are the pinhole's bytes. Bad lenses are refused
by ``simgen render`` in one line before anything is written.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.checks.gate import check_dataset
from simgen.core.conventions import CLASS_INDEX, backproject
from simgen.core.errors import DatasetError, UsageError
from simgen.core.lens import DRONE_LENS, read_lens
from simgen.formations import FormationConfig, formation_config_from_args
from simgen.render import RenderPlan, render_dataset
from simgen.render.instances import InstanceLabeler
from simgen.render.shard import render_command

H, W, FOVY = 96, 128, 70.0
LENSES = {
    "pinhole": {},
    "drone": {"lens": DRONE_LENS[0], "distortion": DRONE_LENS[1]},
    "barrel": {"lens": "brown-conrady", "distortion": (-0.3, 0.09, 0.0, 0.0, 0.0)},
    "fisheye": {"lens": "fisheye", "distortion": (0.02, -0.01, 0.0, 0.0)},
}
DISTORTED = ("drone", "barrel", "fisheye")
#: The pinhole's own tolerance of a ground pixel's back-projection (tests/test_render.py).
GROUND_TOL = 0.02
#: OpenCV's iterative undistortion run to convergence (its default stops after 5 steps).
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
INTERIOR = (slice(12, H - 12), slice(16, W - 16))


def plan(out: Path, renderer: str, **lens) -> RenderPlan:
    form = FormationConfig(frames=2, cameras=2, height=H, width=W, fovy_deg=FOVY)
    return RenderPlan(form, 2, out, renderer=renderer, instances=True, **lens)


def read(directory: Path) -> dict:
    with h5py.File(directory / "shard-00000.h5") as f:
        out = {k: f[k][()] for k in ("rgb", "depth", "seg", "instance", "pose", "K")}
        out["lens"] = read_lens(f)
        out["attrs"] = dict(f.attrs)
    return out


@pytest.fixture(scope="module", params=["classic", "filament"])
def renders(request, tmp_path_factory) -> dict:
    """renderer's renders of one pose through each lens of :data:`LENSES`."""
    root = tmp_path_factory.mktemp(f"lens-{request.param}")
    out = {}
    for name, lens in LENSES.items():
        render_dataset(plan(root / name, request.param, **lens), progress=False)
        out[name] = read(root / name)
    out["renderer"], out["root"] = request.param, root
    return out


def opencv_rays(d: dict) -> np.ndarray:
    """(H, W, 2) every pixel's undistorted ray, by OpenCV."""
    lens, K = d["lens"], d["K"][0]
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([u, v], -1).reshape(-1, 1, 2)
    if lens.model == "fisheye":
        rays = cv2.fisheye.undistortPoints(pts, K, lens.opencv(), criteria=CRITERIA)
    else:
        rays = cv2.undistortPoints(pts, K, lens.opencv(), criteria=CRITERIA)
    return rays.reshape(H, W, 2)


def uniform(image: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood holds one value."""
    x = image.astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    return cv2.dilate(x, k) == cv2.erode(x, k)


def test_a_distorted_shard_records_its_lens_as_opencv_reads_it(renders):
    for name in DISTORTED:
        d = renders[name]
        assert d["attrs"]["lens"] == LENSES[name]["lens"]
        assert d["attrs"]["schema_version"] == 3
        want = np.array(LENSES[name]["distortion"], np.float64)
        assert np.array_equal(d["lens"].opencv(), want)
        with h5py.File(renders["root"] / name / "shard-00000.h5") as f:
            assert f["distortion"].shape == (2, len(want))
        check_dataset(renders["root"] / name)
    assert renders["pinhole"]["attrs"]["lens"] == "pinhole"
    assert renders["pinhole"]["attrs"]["schema_version"] == 2


@pytest.mark.parametrize("name", DISTORTED)
def test_projected_objects_land_on_their_instance_ids(renders, name):
    """Each container's top-face centre, projected by cv2.projectPoints (cv2.fisheye's), lands
    on a pixel whose instance id names it, wherever that pixel is well inside one object and
    sees the point (its depth is the point's)."""
    d = renders[name]
    lens, K, dist = d["lens"], d["K"][0], d["lens"].opencv()
    objects = InstanceLabeler(plan(Path("x"), "classic").scene_config(), 2).objects
    points = np.array([o.center + (0.0, 0.0, o.size[2] / 2) for o in objects])
    ids = np.array([o.id for o in objects])
    hits = seen = 0
    for t in range(2):
        for c in range(2):
            w2c = np.linalg.inv(d["pose"][t, c])
            cam = points @ w2c[:3, :3].T + w2c[:3, 3]
            front = cam[:, 2] > 0.5
            rvec, _ = cv2.Rodrigues(w2c[:3, :3])
            if lens.model == "fisheye":
                uv, _ = cv2.fisheye.projectPoints(points[front].reshape(-1, 1, 3), rvec,
                                                  w2c[:3, 3], K, dist)
            else:
                uv, _ = cv2.projectPoints(points[front], rvec, w2c[:3, 3], K, dist)
            inst, depth = d["instance"][t, c], d["depth"][t, c]
            inside = uniform(inst) & (inst > 0)
            for (u, v), oid, z in zip(uv.reshape(-1, 2), ids[front], cam[front, 2], strict=True):
                iu, iv = round(u), round(v)
                if not (0 <= iu < W and 0 <= iv < H) or not inside[iv, iu]:
                    continue
                if abs(depth[iv, iu] - z) > 0.02 * z:  # hidden behind another object
                    continue
                seen += 1
                hits += int(inst[iv, iu] == oid)
    assert seen >= 40, seen
    assert hits / seen >= 0.95, (hits, seen)


@pytest.mark.parametrize("name", DISTORTED)
def test_undistorted_ground_pixels_backproject_onto_z0(renders, name):
    """cv2.undistortPoints of every ground pixel, back-projected with its depth through the
    pose: on z = 0 within the pinhole's tolerance, but for one-pixel slivers of ground whose
    depth is their nearest source pixel's (within 1 % of the depth)."""
    d = renders[name]
    rays = opencv_rays(d)
    assert np.abs(rays - d["lens"].rays(d["K"][0], H, W)).max() < 1e-9
    errors, depths = [], []
    for t in range(2):
        for c in range(2):
            ground = d["seg"][t, c] == CLASS_INDEX["ground"]
            world = backproject(d["depth"][t, c], d["K"][c], d["pose"][t, c], rays)
            errors.append(np.abs(world[ground][:, 2]))
            depths.append(d["depth"][t, c][ground])
    errors, depths = np.concatenate(errors), np.concatenate(depths)
    assert len(errors) > 1000
    assert np.mean(errors < GROUND_TOL) >= 0.98, np.mean(errors < GROUND_TOL)
    assert np.all(errors < GROUND_TOL + 0.01 * depths), errors.max()


@pytest.mark.parametrize("name", DISTORTED)
def test_undistorting_a_distorted_render_gives_the_pinhole_render(renders, name):
    """cv2.initUndistortRectifyMap + cv2.remap of the distorted render, against the pinhole
    render of the same pose: RGB close in the interior, labels equal away from edges."""
    d, pin = renders[name], renders["pinhole"]
    lens, K = d["lens"], d["K"][0]
    init = cv2.fisheye.initUndistortRectifyMap if lens.model == "fisheye" \
        else cv2.initUndistortRectifyMap
    mx, my = init(K, lens.opencv(), np.eye(3), K, (W, H), cv2.CV_32FC1)
    for t in range(2):
        for c in range(2):
            rgb = cv2.remap(d["rgb"][t, c], mx, my, cv2.INTER_LINEAR)
            mse = np.mean((rgb[INTERIOR].astype(float)
                           - pin["rgb"][t, c][INTERIOR].astype(float)) ** 2)
            assert 10 * np.log10(255.0 ** 2 / mse) >= 25.0
            inst = cv2.remap(d["instance"][t, c], mx, my, cv2.INTER_NEAREST)
            seg = cv2.remap(d["seg"][t, c], mx, my, cv2.INTER_NEAREST)
            away = uniform(pin["instance"][t, c]) & uniform(pin["seg"][t, c])
            away[:12], away[-12:], away[:, :16], away[:, -16:] = False, False, False, False
            same = (inst == pin["instance"][t, c]) & (seg == pin["seg"][t, c])
            assert same[away].mean() >= 0.97


def test_zero_coefficients_give_the_pinhole_bytes(renders, tmp_path):
    out = tmp_path / "zero"
    render_dataset(plan(out, renders["renderer"], lens="brown-conrady",
                        distortion=(0.0, 0.0, 0.0, 0.0)), progress=False)
    zero, pin = read(out), renders["pinhole"]
    for name in ("rgb", "depth", "seg", "instance", "K"):
        assert np.array_equal(zero[name], pin[name]), name
    with h5py.File(out / "shard-00000.h5") as f:
        assert f.attrs["lens"] == "brown-conrady" and not f["distortion"][()].any()


def test_a_tampered_lens_is_refused_by_the_gate_with_the_file_named(renders, tmp_path):
    import shutil

    for edit, says in ((lambda f: f.__delitem__("distortion"), "distortion: missing dataset"),
                       (lambda f: f["distortion"].__setitem__((0, 0), np.nan), "NaN"),
                       (lambda f: f.attrs.__setitem__("lens", "fisheye"), "expected float64"),
                       (lambda f: f.attrs.__setitem__("lens", "pinhole"), "attr lens is pinhole"),
                       (lambda f: f.attrs.__setitem__("lens", "zoom"), "attr lens")):
        copy = tmp_path / "copy"
        shutil.rmtree(copy, ignore_errors=True)
        shutil.copytree(renders["root"] / "drone", copy)
        with h5py.File(copy / "shard-00000.h5", "r+") as f:
            edit(f)
        with pytest.raises(DatasetError) as e:
            check_dataset(copy)
        message = str(e.value)
        assert "shard-00000.h5" in message and says in message, message
        assert "remake it with: simgen render" in message and "\n" not in message


@pytest.mark.parametrize("flags, message", [
    (["--lens", "fisheye", "--distortion", "0", "0", "0", "0", "--fovy", "90"],
     "deg off the axis, wider than the 75 deg"),
    (["--lens", "brown-conrady", "--distortion", "-0.5", "0", "0", "0", "--fovy", "90"],
     "mapping folds back"),
    (["--lens", "brown-conrady", "--distortion", "-0.1"], "takes k1 k2 p1 p2 [k3]"),
    (["--lens", "fisheye", "--distortion", "0.1", "0", "0", "0", "0"], "takes k1 k2 k3 k4"),
    (["--lens", "brown-conrady", "--distortion", "nan", "0", "0", "0"], "finite number"),
    (["--distortion", "0.1", "0", "0", "0"], "give the lens it belongs to"),
    (["--lens", "pinhole", "--distortion", "0.1"], "a pinhole has none"),
    (["--lens", "zoom"], "--lens 'zoom' is not one of"),
])
def test_bad_lenses_exit_2_in_one_line_and_write_nothing(tmp_path, capsys, flags, message):
    out = tmp_path / "out"
    code = cli.main(["render", "--renderer", "classic", "--frames", "2", "--height", "24",
                     "--width", "32", "--out", str(out), "--no-progress", *flags])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and err.count("\n") == 0, err
    assert not out.exists()


@pytest.mark.parametrize("camera, lens", [
    ("paper", {"lens": "fisheye", "distortion": (0.02, -0.01, 0.0, 0.0)}),
    ("drone", {}), ("drone", {"lens": "pinhole"}), ("paper", {})])
def test_the_remake_command_makes_the_same_lens(tmp_path, camera, lens):
    from simgen.render.cli import add_arguments

    form = FormationConfig(frames=2, height=H, width=W,
                           fovy_deg=FOVY if camera == "paper" else 90.0)
    made = RenderPlan(form, 2, tmp_path / "d", renderer="classic", camera=camera, **lens)
    command = render_command(made.to_json(), made.out)
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(shlex.split(command)[2:])
    again = RenderPlan(formation=formation_config_from_args(args), frames_per_shard=2,
                       out=args.out, renderer="classic", camera=args.camera, lens=args.lens,
                       distortion=args.distortion)
    assert again.to_json() == made.to_json()
    assert (made.lens, made.distortion) == (again.lens, again.distortion)
    assert ("lens" in made.to_json()) == (camera != "paper" or "lens" in lens)


def test_the_camera_chooses_the_lens_and_the_plan_refuses_a_bad_one():
    drone = RenderPlan(FormationConfig(frames=2, height=H, width=W), camera="drone")
    assert (drone.lens, drone.distortion) == DRONE_LENS
    paper = RenderPlan(FormationConfig(frames=2, height=H, width=W))
    assert paper.lens == "pinhole" and "lens" not in paper.to_json()
    with pytest.raises(UsageError, match="folds back"):
        RenderPlan(FormationConfig(frames=2, height=H, width=W), lens="brown-conrady",
                   distortion=(-0.5, 0.0, 0.0, 0.0))


def test_simgen_info_prints_the_lens_and_finds_the_shard_valid(renders):
    from simgen.core.checks.audit import inspect

    report = inspect(renders["root"] / "drone")
    assert report.valid, report.problems
    assert "lens        brown-conrady k1 k2 p1 p2 k3 = -0.105 0.065 0.0004 -0.0003 -0.015" \
        in report.format()
    assert "lens        pinhole" in inspect(renders["root"] / "pinhole").format()


def test_a_lens_shard_drawn_ahead_has_the_bytes_of_one_drawn_alone(tmp_path):
    """Filament's next-shard renderer, opened and drawn ahead in its thread (short shards),
    goes through the same lens map: shard 1 of a 2-shard run equals shard 1 drawn alone."""
    from simgen.render import FrameSource, render_shard

    lens = LENSES["fisheye"]
    form = FormationConfig(frames=4, cameras=2, height=H, width=W, fovy_deg=FOVY)
    run = RenderPlan(form, 2, tmp_path / "run", renderer="filament", **lens)
    render_dataset(run, progress=False)
    alone = RenderPlan(form, 2, tmp_path / "alone", renderer="filament", **lens)
    alone.out.mkdir()
    source = FrameSource(alone)
    try:
        render_shard(source, 1)
    finally:
        source.close()
    with h5py.File(run.out / "shard-00001.h5") as a, h5py.File(alone.out / "shard-00001.h5") as b:
        for name in ("rgb", "depth", "seg"):
            assert np.array_equal(a[name][()], b[name][()]), name


@pytest.mark.parametrize("name", DISTORTED)
def test_box_corners_are_opencvs_projection(renders, name):
    """box_corners of every 2-D box: cv2.projectPoints (cv2.fisheye's) of its 3-D box's
    corners, wherever those lie within the image's field of view (far outside it, where a
    lens's polynomial folds back, OpenCV's projection turns back inward and the corners
    continue outward instead: simgen.core.lens)."""
    from simgen.render.instances import box_corners

    lens, K = renders[name]["lens"], renders[name]["K"][0]
    field = np.hypot(*lens.rays(K, H, W).reshape(-1, 2).T).max()  # the widest ray, x/z
    with h5py.File(renders["root"] / name / "shard-00000.h5") as f:
        t, c, ids = f["box_frame"][()], f["box_camera"][()], f["box_id"][()]
        corners, boxes, pose = f["box_corners"][()], f["object_box"][()], f["pose"][()]
        row = {int(i): k for k, i in enumerate(f["object_id"][()])}
    checked = 0
    for m in range(len(ids)):
        w2c = np.linalg.inv(pose[t[m], c[m]])
        world = box_corners(boxes[t[m], row[int(ids[m])]].astype(np.float64))
        cam = world @ w2c[:3, :3].T + w2c[:3, 3]
        rvec, _ = cv2.Rodrigues(w2c[:3, :3])
        if lens.model == "fisheye":
            uv, _ = cv2.fisheye.projectPoints(world.reshape(-1, 1, 3), rvec, w2c[:3, 3], K,
                                              lens.opencv())
        else:
            uv, _ = cv2.projectPoints(world, rvec, w2c[:3, 3], K, lens.opencv())
        uv = uv.reshape(-1, 2)
        front = cam[:, 2] > 0.5
        near = front & (np.hypot(cam[:, 0], cam[:, 1]) <= field * np.where(front, cam[:, 2], 0))
        np.testing.assert_allclose(corners[m][near], uv[near], atol=2e-3)
        checked += int(near.sum())
    assert checked > 50, checked
