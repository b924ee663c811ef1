"""``simgen overlap`` on shards with a lens: depth back-projected along the lens's rays, points
projected into the other cameras through it, footprints bounded by the curved image edges."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from shapely.geometry import Point

from simgen import cli
from simgen.core.conventions import backproject
from simgen.core.lens import Lens
from simgen.overlap import (
    DEFAULT_MAX_RANGE,
    covisibility,
    depth_overlap_of_dataset,
    ground_footprint,
    overlap_of_dataset,
)

H, W = 48, 64
#: Barrel distortion of a wide lens: the image corner at fovy 90 sees 26 deg wider than the
#: pinhole of its K.
BARREL = Lens("brown-conrady", (-0.2, 0.04, 0.0005, -0.0004, 0.0))
FISHEYE = Lens("fisheye", (0.05, -0.01, 0.002, 0.0))


def _frame(path, frame: int = 1):
    with h5py.File(path / "shard-00000.h5") as f:
        return f["depth"][frame], f["K"][()], f["pose"][frame]


def _pinhole_pixel(lens: Lens, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) int pixel (v, u) of the pinhole image of ``K`` that sees the ray each pixel of
    the lens image sees (-1 outside the pinhole image)."""
    rays = lens.rays(K, H, W)  # (H, W, 2)
    u = np.rint(K[0, 0] * rays[..., 0] + K[0, 2]).astype(int)
    v = np.rint(K[1, 1] * rays[..., 1] + K[1, 2]).astype(int)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    return np.where(inside, v, -1), np.where(inside, u, -1)


@pytest.mark.parametrize("lens", [BARREL, FISHEYE], ids=["brown-conrady", "fisheye"])
def test_back_projection_follows_the_lens_rays(synthetic_dataset, lens):
    """A pixel of the lens image sees the scene point that the pinhole pixel on the same ray
    sees, so against the same camera j its co-visibility is that pinhole pixel's (the same
    poses, exact ground depth). Read as if it were a pinhole (its K alone) the same depth
    lands elsewhere, and the depth test throws much of it out."""
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=H, width=W,
                               lens=lens)
    plain = synthetic_dataset("pinhole", frames=2, frames_per_shard=2, height=H, width=W)
    depth_l, K, pose = _frame(lensed)
    depth_p, _, _ = _frame(plain)
    v, u = _pinhole_pixel(lens, K[0])
    common = v >= 0
    agree_ignored = []
    for i, j in ((0, 1), (1, 0), (0, 2), (3, 4)):
        _, with_lens = covisibility(depth_l[i], K[i], pose[i], depth_p[j], K[j], pose[j],
                                    lens_i=lens)
        _, ignored = covisibility(depth_l[i], K[i], pose[i], depth_p[j], K[j], pose[j])
        _, pinhole = covisibility(depth_p[i], K[i], pose[i], depth_p[j], K[j], pose[j])
        ref = pinhole[v[common], u[common]]  # the pinhole pixel on (nearest) the same ray
        assert np.mean(with_lens[common] == ref) > 0.97, (i, j)
        agree_ignored.append(np.mean(ignored[common] == ref))
    assert np.mean(agree_ignored) < 0.9, agree_ignored  # so the test can fail


@pytest.mark.parametrize("lens", [BARREL, FISHEYE], ids=["brown-conrady", "fisheye"])
def test_projection_into_a_lens_is_the_share_inside_its_footprint(synthetic_dataset, lens):
    """On open ground, co-visibility is the share of i's ground points inside j's footprint,
    here bounded by the lens's curved image edges (found the other way, from j's border
    pixels through the lens's inverse). The depth test is loosened to 20 %: the 5 % default
    drops a few far pixels, where a fisheye's squeezed edge changes depth between
    neighbours by more, and only the geometry is tested here."""
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=H, width=W,
                               lens=lens)
    depth, K, pose = _frame(lensed)
    off = []
    for i, j in ((0, 1), (1, 0), (0, 2), (3, 4)):
        share, _ = covisibility(depth[i], K[i], pose[i], depth[j], K[j], pose[j], 0.2,
                                lens_i=lens, lens_j=lens)
        ignored, _ = covisibility(depth[i], K[i], pose[i], depth[j], K[j], pose[j], 0.2,
                                  lens_i=lens)
        foot = ground_footprint(pose[j], K[j], H, W, lens=lens)
        world = backproject(depth[i], K[i], pose[i], lens.rays(K[i], H, W))[depth[i] > 0]
        inside = np.mean([foot.contains(Point(x, y)) for x, y in world[:, :2]])
        assert share == pytest.approx(inside, abs=0.015), (i, j)
        off.append(abs(ignored - inside))
    assert np.mean(off) > 0.1, off  # projected with K alone: so the test can fail


@pytest.mark.parametrize("lens", [BARREL, FISHEYE], ids=["brown-conrady", "fisheye"])
def test_a_lens_dataset_agrees_with_the_pinhole_dataset_of_its_poses(synthetic_dataset, lens):
    """The same poses through a lens and through the pinhole of its K: the same co-visibility
    within the few per cent their different fields of view change it (up to 6 % for the
    fisheye); read without its lens the lens dataset is off by far more."""
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=H, width=W,
                               lens=lens)
    plain = synthetic_dataset("pinhole", frames=2, frames_per_shard=2, height=H, width=W)
    with_lens, pinhole = depth_overlap_of_dataset(lensed), depth_overlap_of_dataset(plain)
    assert with_lens.lens == lens and pinhole.lens == Lens()
    np.testing.assert_allclose(with_lens.covis, pinhole.covis, atol=0.08)
    depth, K, pose = _frame(lensed)
    ignored = np.array([[covisibility(depth[i], K[i], pose[i], depth[j], K[j], pose[j])[0]
                         for j in range(5)] for i in range(5)])
    off = ~np.eye(5, dtype=bool)
    assert np.abs(ignored - pinhole.per_frame[1])[off].mean() > 0.2


def test_a_pinhole_or_a_brown_conrady_of_zero_coefficients_changes_nothing(synthetic_dataset):
    """(A fisheye of zero coefficients is the equidistant lens, not the pinhole.)"""
    d = synthetic_dataset(frames=2, frames_per_shard=2, height=H, width=W)
    depth, K, pose = _frame(d)
    share, mask = covisibility(depth[0], K[0], pose[0], depth[1], K[1], pose[1])
    for lens in (Lens(), Lens("brown-conrady", (0.0,) * 5)):
        s, m = covisibility(depth[0], K[0], pose[0], depth[1], K[1], pose[1], lens_i=lens,
                            lens_j=lens)
        assert s == share
        np.testing.assert_array_equal(m, mask)
    fp = ground_footprint(pose[0], K[0], H, W)
    assert ground_footprint(pose[0], K[0], H, W, lens=Lens()).equals_exact(fp, 0.0)


def test_cli_names_the_lens(synthetic_dataset, capsys):
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=H, width=W,
                               lens=BARREL)
    plain = synthetic_dataset("pinhole", frames=2, frames_per_shard=2, height=H, width=W)
    assert cli.main(["overlap", str(lensed), "--method", "depth", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["lens"] == obj["depth"]["lens"] == {"model": "brown-conrady",
                                                    "distortion": list(BARREL.distortion)}
    assert cli.main(["overlap", str(plain), "--method", "depth", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert "lens" not in obj and "lens" not in obj["depth"]
    assert cli.main(["overlap", str(lensed), "--method", "depth"]) == 0
    out = capsys.readouterr().out
    assert out.count("through its brown-conrady lens (k1 k2 p1 p2 k3 = -0.2 0.04") == 2


@pytest.mark.parametrize("lens", [BARREL, FISHEYE], ids=["brown-conrady", "fisheye"])
def test_footprint_is_the_ground_the_lens_sees(synthetic_dataset, lens):
    """Every ground point of the lens image lies in its footprint, which is not the
    pinhole's of the same K (a wider field: barrel and fisheye squeeze more into the
    image)."""
    d = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=H, width=W, lens=lens)
    depth, K, pose = _frame(d)
    for i in range(3):
        rays = lens.rays(K[i], H, W)
        world = backproject(depth[i], K[i], pose[i], rays)[depth[i] > 0]  # (P, 3)
        near = np.hypot(*(world[:, :2] - pose[i][:2, 3]).T) < 0.99 * DEFAULT_MAX_RANGE
        world = world[near]  # the footprint ends at --max-range
        curved = ground_footprint(pose[i], K[i], H, W, lens=lens)
        flat = ground_footprint(pose[i], K[i], H, W)
        inside = np.mean([curved.buffer(0.05).contains(Point(x, y)) for x, y in world[:, :2]])
        assert inside == 1.0, i
        assert curved.area > 1.05 * flat.area, i
    result = overlap_of_dataset(d)
    assert result.lens == lens
    assert result.footprints(1)[0].equals_exact(ground_footprint(pose[0], K[0], H, W, lens=lens),
                                                1e-9)


#: A small real render, the same poses with and without the lens.
RENDER = ["render", "--formation", "circle", "--frames", "2", "--frames-per-shard", "2",
          "--height", "96", "--width", "128", "--renderer", "classic", "--no-progress"]


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """(lens render, pinhole render) of the same poses, 96 x 128, 2 frames."""
    root = tmp_path_factory.mktemp("lens-render")
    coefficients = [f"{c:g}" for c in BARREL.distortion]
    assert cli.main([*RENDER, "--lens", "brown-conrady", "--distortion", *coefficients,
                     "--out", str(root / "lens")]) == 0
    assert cli.main([*RENDER, "--out", str(root / "pinhole")]) == 0
    return root / "lens", root / "pinhole"


def test_a_lens_render_agrees_with_the_pinhole_render_of_its_poses(renders):
    """On a real render (containers, cranes, occlusion): a lens pixel's co-visibility against
    a pinhole camera is the one of the pinhole pixel on the same ray, and the whole figures
    agree within what the wider field changes; the same depth read as a pinhole's does
    not."""
    lensed, plain = renders
    with_lens, pinhole = depth_overlap_of_dataset(lensed), depth_overlap_of_dataset(plain)
    assert with_lens.lens == BARREL
    off = ~np.eye(5, dtype=bool)
    assert np.abs(with_lens.covis - pinhole.covis)[off].max() < 0.1
    assert np.abs(with_lens.covis - pinhole.covis)[off].mean() < 0.06
    depth_l, K, pose = _frame(lensed)
    depth_p, K_p, pose_p = _frame(plain)
    np.testing.assert_array_equal(K, K_p)
    np.testing.assert_array_equal(pose, pose_p)
    h, w = depth_l.shape[1:]
    rays = BARREL.rays(K[0], h, w)
    u = np.rint(K[0, 0, 0] * rays[..., 0] + K[0, 0, 2]).astype(int)
    v = np.rint(K[0, 1, 1] * rays[..., 1] + K[0, 1, 2]).astype(int)
    common = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ignored = np.zeros((5, 5))
    for i in range(5):
        for j in range(5):
            if i == j:
                continue
            ref = covisibility(depth_p[i], K[i], pose[i], depth_p[j], K[j], pose[j])[1]
            ref = ref[v[common], u[common]]  # the pinhole pixel on (nearest) the same ray
            seen = covisibility(depth_l[i], K[i], pose[i], depth_p[j], K[j], pose[j],
                                lens_i=BARREL)[1]
            assert np.mean(seen[common] == ref) > 0.95, (i, j)
            as_pinhole = covisibility(depth_l[i], K[i], pose[i], depth_p[j], K[j], pose[j])[1]
            ignored[i, j] = np.mean(as_pinhole[common] == ref)
    assert ignored[off].mean() < 0.9  # so the test can fail
