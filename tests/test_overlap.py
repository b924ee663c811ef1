"""Ground-plane footprints and overlap figures: analytic cases, pixel counts, the CLI."""

from __future__ import annotations

import importlib.util
import json
import math

import h5py
import numpy as np
import pytest
from PIL import Image
from shapely.geometry import Point, Polygon

from simgen.cli import main as cli_main
from simgen.core.conventions import backproject, intrinsics
from simgen.core.shards import shard_paths
from simgen.overlap import (
    frame_overlap,
    ground_footprint,
    overlap_of_dataset,
    overlap_of_poses,
)

H, W = 24, 32


def look(eye, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes, no roll) looking along yaw, pitched down by pitch."""
    yaw, pitch = np.deg2rad(yaw_deg), np.deg2rad(pitch_deg)
    z = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    x = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = eye
    return pose


# ---------------------------------------------------------------------------------------------
# Analytic cases


@pytest.mark.parametrize("fovy, h", [(90.0, 10.0), (60.0, 25.0)])
def test_nadir_camera_sees_exact_rectangle(fovy, h):
    pose = look([3.0, -2.0, h], 0.0, 90.0)
    fp = ground_footprint(pose, intrinsics(fovy, H, W), H, W, max_range=1e4)
    side_v = 2 * h * math.tan(math.radians(fovy) / 2)  # fovy spans the full image height
    side_u = side_v * W / H  # square pixels
    assert fp.area == pytest.approx(side_u * side_v, rel=1e-9)
    minx, miny, maxx, maxy = fp.bounds
    assert sorted([maxx - minx, maxy - miny]) == pytest.approx(sorted([side_u, side_v]))
    assert fp.centroid.x == pytest.approx(3.0) and fp.centroid.y == pytest.approx(-2.0)


def test_identical_cameras_union_is_half_the_sum():
    pose = look([0, 0, 15.0], 30.0, 60.0)
    fp = ground_footprint(pose, intrinsics(90, H, W), H, W)
    fo = frame_overlap([fp, fp])
    assert fo.union_over_sum == pytest.approx(0.5)
    assert fo.overlap_ratio == pytest.approx(0.5)
    np.testing.assert_allclose(fo.pairwise_iou, np.ones((2, 2)))


def test_disjoint_cameras_do_not_overlap():
    K = intrinsics(60, H, W)
    a = ground_footprint(look([0, 0, 10.0], 0.0, 90.0), K, H, W)
    b = ground_footprint(look([100, 0, 10.0], 0.0, 90.0), K, H, W)
    fo = frame_overlap([a, b])
    assert fo.union_over_sum == pytest.approx(1.0) and fo.overlap_ratio == pytest.approx(0.0)
    np.testing.assert_allclose(fo.pairwise_iou, np.eye(2))
    assert fo.sum_m2 == pytest.approx(a.area + b.area)


def test_camera_seeing_the_horizon_is_clipped_at_max_range():
    # Looking level from height h with fovy 90: the lower half of the image sees the ground
    # from the line forward = h out to the horizon, between the rays lateral = +-a forward,
    # a = tan(horizontal half-fov) = W / H.
    h, max_range, a = 10.0, 60.0, W / H
    pose = look([5.0, 7.0, h], 0.0, 0.0)  # optical axis along +x
    fp = ground_footprint(pose, intrinsics(90, H, W), H, W, max_range=max_range)
    far = 10 * max_range
    wedge = Polygon([(5 + h, 7 - a * h), (5 + far, 7 - a * far),
                     (5 + far, 7 + a * far), (5 + h, 7 + a * h)])
    disk = Point(5.0, 7.0).buffer(max_range, quad_segs=256)
    assert fp.area == pytest.approx(wedge.intersection(disk).area, rel=1e-3)
    xs, ys = np.asarray(fp.exterior.coords).T
    distance = np.hypot(xs - 5.0, ys - 7.0)
    assert distance.max() == pytest.approx(max_range, rel=1e-6)
    # A larger range sees more, and the area grows without bound only through the range.
    wider = ground_footprint(pose, intrinsics(90, H, W), H, W, max_range=2 * max_range)
    assert wider.area > 3 * fp.area


def test_top_row_on_the_horizon_is_finite():
    pose = look([0, 0, 20.0], 0.0, 45.0)  # fovy 90, pitch 45: top image edge on the horizon
    fp = ground_footprint(pose, intrinsics(90, H, W), H, W, max_range=100.0)
    assert 0 < fp.area < math.pi * 100.0**2


@pytest.mark.parametrize("pose", [look([0, 0, 10.0], 0.0, -30.0),  # looking up
                                  look([0, 0, -1.0], 0.0, 90.0)])  # below the ground plane
def test_camera_seeing_no_ground_has_empty_footprint(pose):
    fp = ground_footprint(pose, intrinsics(60, H, W), H, W)
    assert fp.is_empty and fp.area == 0.0
    fo = frame_overlap([fp, ground_footprint(look([0, 0, 10.0], 0, 90), intrinsics(60, H, W),
                                             H, W)])
    assert fo.pairwise_iou[0, 1] == 0.0 and fo.union_over_sum == pytest.approx(1.0)


def test_figures_are_means_over_frames():
    K = intrinsics(60, H, W)
    same = np.stack([look([0, 0, 10.0], 0, 90)] * 2)
    apart = np.stack([look([0, 0, 10.0], 0, 90), look([500, 0, 10.0], 0, 90)])
    result = overlap_of_poses(np.stack([same, apart]), K, H, W, formation="test")
    j = result.to_json()
    assert j["frames"] == 2 and j["cameras"] == 2
    assert j["union_over_sum"] == pytest.approx(0.75)
    assert j["overlap_ratio"] == pytest.approx(0.25)
    assert j["pairwise_iou"] == [[1.0, 0.5], [0.5, 1.0]]


# ---------------------------------------------------------------------------------------------
# Agreement with back-projected ground pixels


def pixel_count(shard, frame: int, max_range: float) -> tuple[float, float]:
    """(union, sum) in m^2 from the depth maps, independent of the polygons.

    Each ground pixel of camera i covers ``z^2 / (fx fy |d_z|)`` of ground, ``d = R K^-1 (u,
    v, 1)`` its ray per unit z-depth; the union weights it by 1 / (number of cameras whose image
    rectangle sees that ground point).
    """
    with h5py.File(shard, "r") as f:
        depth, pose, K = f["depth"][frame], f["pose"][frame], f["K"][()]
        height, width = depth.shape[1:]
    n = len(pose)
    union = total = 0.0
    for i in range(n):
        z = depth[i].astype(np.float64)
        world = backproject(depth[i], K[i], pose[i])  # (H, W, 3)
        c = pose[i][:3, 3]
        ground = (z > 0) & (np.abs(world[..., 2]) < 1e-3)
        ground &= np.hypot(world[..., 0] - c[0], world[..., 1] - c[1]) <= max_range
        dz = (world[..., 2] - c[2]) / np.where(z > 0, z, 1.0)
        area = z**2 / (K[i][0, 0] * K[i][1, 1] * np.abs(dz))
        points = world[ground]  # (P, 3)
        seen_by = np.zeros(len(points))
        for j in range(n):
            cam = (points - pose[j][:3, 3]) @ pose[j][:3, :3]  # world -> camera j
            uv = cam @ K[j].T
            u, v = uv[:, 0] / uv[:, 2], uv[:, 1] / uv[:, 2]
            cj = pose[j][:3, 3]
            seen_by += ((cam[:, 2] > 0) & (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5)
                        & (v <= height - 0.5)
                        & (np.hypot(points[:, 0] - cj[0], points[:, 1] - cj[1]) <= max_range))
        total += area[ground].sum()
        union += (area[ground] / seen_by).sum()
    return union, total


def test_polygons_agree_with_back_projected_pixels(synthetic_dataset):
    data = synthetic_dataset(frames=2, frames_per_shard=2, height=48, width=64)
    result = overlap_of_dataset(data)
    union, total = pixel_count(shard_paths(data)[0], 0, result.max_range_m)
    fo = result.per_frame[0]
    assert fo.sum_m2 == pytest.approx(total, rel=0.03)
    assert fo.union_m2 == pytest.approx(union, rel=0.03)
    assert fo.overlap_ratio == pytest.approx(1 - union / total, abs=0.02)
    assert 0.1 < fo.overlap_ratio < 0.9  # the ring of cameras shares a view


# ---------------------------------------------------------------------------------------------
# Command line


def test_cli_json_and_table(synthetic_dataset, capsys, tmp_path):
    data = synthetic_dataset()
    assert cli_main(["overlap", str(data), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    for key in ("formation", "frames", "union_m2", "sum_m2", "union_over_sum", "overlap_ratio",
                "pairwise_iou"):
        assert key in j
    assert j["formation"] == "circle" and j["frames"] == 4
    assert j["overlap_ratio"] == pytest.approx(1 - j["union_over_sum"])
    assert np.allclose(np.diag(j["pairwise_iou"]), 1.0) and len(j["pairwise_iou"]) == 5
    assert j["paper_overlap_ratio"] == 0.244

    out = tmp_path / "feet.png"
    assert cli_main(["overlap", str(data / "shard-00001.h5"), "--plot", str(out)]) == 0
    table = capsys.readouterr().out
    assert "union / sum" in table and "1 - union / sum" in table and "pairwise IoU" in table
    assert Image.open(out).format == "PNG"


@pytest.mark.parametrize("argv, message", [
    (["overlap"], "nothing to measure"),
    (["overlap", "--max-range", "0", "--formation", "circle"], "--max-range"),
    (["overlap", "/no/such/dir"], "no such dataset"),
])
def test_cli_bad_input_is_one_line_exit_2(argv, message, capsys):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


# ---------------------------------------------------------------------------------------------
# Formations (no rendering) and rendered data

needs_formations = pytest.mark.skipif(importlib.util.find_spec("simgen.formations") is None,
                                      reason="simgen.formations is not written yet")
AREA = (-40.0, 40.0, -30.0, 30.0)


@needs_formations
def test_circle_overlaps_more_than_rotation_on_the_trajectory():
    from simgen.formations import FormationConfig
    from simgen.overlap import overlap_of_formation

    ratios = {name: overlap_of_formation(FormationConfig(formation=name, frames=10), AREA)
              .to_json()["overlap_ratio"] for name in ("circle", "rotation")}
    assert ratios["circle"] > ratios["rotation"] >= 0.0


@needs_formations
def test_cli_formation_uses_the_trajectory(monkeypatch, capsys):
    import simgen.overlap

    monkeypatch.setattr(simgen.overlap, "flight_area", lambda config: AREA)
    argv = ["overlap", "--formation", "rotation", "--frames", "3", "--json"]
    assert cli_main(argv) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["formation"] == "rotation" and j["frames"] == 3 and j["source"] == "trajectory"
    assert cli_main(["overlap", "--formation", "circle", "/some/dir"]) == 2


@pytest.mark.slow
def test_circle_overlaps_more_than_rotation_on_rendered_data(tmp_path):
    ratios = {}
    for name in ("circle", "rotation"):
        out = tmp_path / name
        assert cli_main(["render", "--formation", name, "--frames", "2", "--frames-per-shard",
                         "2", "--height", "48", "--width", "64", "--out", str(out)]) == 0
        ratios[name] = overlap_of_dataset(out).to_json()["overlap_ratio"]
    assert ratios["circle"] > ratios["rotation"]
