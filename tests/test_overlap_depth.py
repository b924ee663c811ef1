"""Tests of ``simgen overlap --method depth``: co-visibility in 3-D from depth, poses and K."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from shapely.geometry import Point

from simgen import cli
from simgen.core.conventions import backproject, intrinsics
from simgen.overlap import covisibility, depth_overlap_of_dataset, ground_footprint

H, W = 24, 32


def _frame(path, frame: int = 1):
    with h5py.File(path / "shard-00000.h5") as f:
        return f["depth"][frame], f["K"][()], f["pose"][frame]


def test_a_camera_sees_all_of_itself_and_nothing_behind_it(synthetic_dataset):
    d = synthetic_dataset(frames=2, frames_per_shard=2)
    depth, K, pose = _frame(d)
    share, mask = covisibility(depth[0], K[0], pose[0], depth[0], K[0], pose[0])
    assert share == 1.0 and mask[depth[0] > 0].all()
    behind = pose[0].copy()
    behind[:3, :3] = pose[0][:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned around
    assert covisibility(depth[0], K[0], pose[0], depth[0], K[0], behind)[0] == 0.0
    assert np.isnan(covisibility(np.zeros((H, W), np.float32), K[0], pose[0], depth[0], K[0],
                                 pose[0])[0])


def test_on_open_ground_it_is_the_share_inside_the_other_footprint(synthetic_dataset):
    """Without anything standing on the ground (exact ground-plane depth), co-visibility
    is the share of i's ground pixels whose ground point lies in j's footprint."""
    d = synthetic_dataset(frames=2, frames_per_shard=2, height=48, width=64)
    depth, K, pose = _frame(d)
    for i, j in ((0, 1), (1, 0), (0, 2), (3, 4)):
        share, _ = covisibility(depth[i], K[i], pose[i], depth[j], K[j], pose[j])
        foot = ground_footprint(pose[j], K[j], 48, 64)
        v, u = np.nonzero(depth[i] > 0)
        world = backproject(depth[i], K[i], pose[i])[v, u]  # (P, 3)
        inside = np.mean([foot.contains(Point(x, y)) for x, y in world[:, :2]])
        assert share == pytest.approx(inside, abs=0.04), (i, j)


def test_depth_test_rejects_an_occluded_point(synthetic_dataset):
    d = synthetic_dataset(frames=2, frames_per_shard=2)
    depth, K, pose = _frame(d)
    share, _ = covisibility(depth[0], K[0], pose[0], depth[1], K[1], pose[1])
    assert share > 0
    blocked = depth[1] * 0.5  # something stands in front of everything camera 1 sees
    assert covisibility(depth[0], K[0], pose[0], blocked, K[1], pose[1])[0] == 0.0
    sky = np.zeros_like(depth[1])  # camera 1 sees only sky: it confirms nothing
    assert covisibility(depth[0], K[0], pose[0], sky, K[1], pose[1])[0] == 0.0


def test_identical_cameras_see_each_other_fully():
    K = intrinsics(90.0, H, W)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    pose[2, 3] = 20.0
    depth = np.full((H, W), 20.0, np.float32)
    assert covisibility(depth, K, pose, depth, K, pose)[0] == 1.0


def test_dataset_figures_and_cli(synthetic_dataset, capsys):
    d = synthetic_dataset(frames=4, frames_per_shard=2)
    result = depth_overlap_of_dataset(d)
    assert result.frames == 4 and result.covis.shape == (5, 5)
    np.testing.assert_array_equal(np.diag(result.covis), 1.0)
    assert 0.0 < result.mean_pairwise < 1.0
    assert cli.main(["overlap", str(d), "--method", "depth"]) == 0
    out = capsys.readouterr().out
    assert "union / sum" in out and "co-visibility in 3-D" in out  # both, side by side
    assert cli.main(["overlap", str(d), "--method", "depth", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["depth"]["mean_pairwise_covisibility"] == pytest.approx(result.mean_pairwise,
                                                                      abs=1e-6)
    assert "overlap_ratio" in obj


def test_cli_errors(synthetic_dataset, capsys):
    d = synthetic_dataset(frames=2, frames_per_shard=2)
    for args, match in (
        (["--formation", "circle", "--method", "depth"], "--method depth needs a rendered"),
        ([str(d), "--method", "depth", "--depth-tolerance", "2"], "--depth-tolerance 2.0: must"),
    ):
        assert cli.main(["overlap", *args]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and match in err, err
