"""The lens models (simgen.core.lens) are OpenCV's: projection, undistortion and refusals."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from simgen.core.conventions import backproject, camera_fovy, intrinsics
from simgen.core.errors import UsageError
from simgen.core.lens import DRONE_LENS, MAX_SOURCE_HALF_ANGLE_DEG, Lens

H, W = 120, 160
K = intrinsics(camera_fovy("drone", H, W), H, W)
LENSES = {
    "drone": Lens(*DRONE_LENS),
    "strong-barrel": Lens("brown-conrady", (-0.3, 0.1, 0.001, -0.002)),
    "four": Lens("brown-conrady", (-0.2, 0.05, 0.0, 0.0)),
    "fisheye": Lens("fisheye", (0.02, -0.01, 0.003, -0.001)),
}


def _opencv_project(lens: Lens, points: np.ndarray) -> np.ndarray:
    zero = np.zeros(3)
    if lens.model == "fisheye":
        uv, _ = cv2.fisheye.projectPoints(points[:, None], zero, zero, K, lens.opencv())
    else:
        uv, _ = cv2.projectPoints(points, zero, zero, K, lens.opencv())
    return uv.reshape(-1, 2)


def _opencv_undistort(lens: Lens, uv: np.ndarray) -> np.ndarray:
    pts = uv.reshape(-1, 1, 2)
    if lens.model == "fisheye":
        out = cv2.fisheye.undistortPoints(pts, K, lens.opencv())
    else:
        stop = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        out = cv2.undistortPoints(pts, K, lens.opencv(), criteria=stop)
    return out.reshape(uv.shape)


@pytest.mark.parametrize("name", sorted(LENSES))
def test_projection_is_opencvs(name):
    lens = LENSES[name]
    lens.check(K, H, W)
    rng = np.random.default_rng(1)
    points = rng.uniform([-1, -0.8, 1], [1, 0.8, 1], (500, 3)) * rng.uniform(1, 80, (500, 1))
    ours, theirs = lens.project(points, K), _opencv_project(lens, points)
    np.testing.assert_allclose(ours, theirs, atol=1e-8)


@pytest.mark.parametrize("name", sorted(LENSES))
def test_rays_are_opencvs_undistortion_and_invert_the_projection(name):
    lens = LENSES[name]
    rays = lens.rays(K, H, W)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    np.testing.assert_allclose(rays, _opencv_undistort(lens, np.stack([u, v], -1)), atol=1e-9)
    back = lens.project(np.concatenate([rays * 7.0, np.full((H, W, 1), 7.0)], -1), K)
    np.testing.assert_allclose(back, np.stack([u, v], -1), atol=1e-8)


def test_backproject_through_the_lens_reaches_the_ground():
    """A camera 30 m up looking 60 deg down: every pixel's ray, scaled to the z-depth at which
    it meets z = 0, back-projects onto z = 0 through the lens's rays."""
    lens = LENSES["strong-barrel"]
    pitch = np.deg2rad(60.0)
    R = np.array([[1, 0, 0], [0, -np.sin(pitch), -np.cos(pitch)],
                  [0, np.cos(pitch), -np.sin(pitch)]]).T  # camera-to-world, OpenCV axes
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, (0.0, 0.0, 30.0)
    rays = lens.rays(K, H, W)
    dirs = np.concatenate([rays, np.ones((H, W, 1))], -1) @ R.T
    depth = (-30.0 / dirs[..., 2]).astype(np.float64)  # z-depth of the ray's ground point
    world = backproject(depth, K, pose, rays=rays)
    assert np.abs(world[..., 2]).max() < 1e-9
    pinhole = backproject(depth, K, pose)
    assert np.abs(pinhole[..., 2]).max() > 0.5  # the pinhole's rays miss: the test can fail


def test_zero_coefficients_are_the_pinhole():
    lens = Lens("brown-conrady", (0.0, 0.0, 0.0, 0.0, 0.0))
    assert lens.is_pinhole
    assert lens.source(K, H, W)[1:] == (H, W)
    pts = np.array([[1.0, 2.0, 10.0]])
    np.testing.assert_array_equal(lens.project(pts, K), Lens().project(pts, K))


def test_points_past_the_fold_stay_outside_the_image():
    lens = Lens("brown-conrady", (-0.15, 0.0, 0.0, 0.0, 0.0))  # folds at r = 1.49
    lens.check(K, H, W)
    far = np.array([[2.5, 0.0, 1.0], [0.0, 2.5, 1.0], [1.8, 1.7, 1.0]])
    uv = lens.project(far, K)
    outside = (uv[:, 0] < 0) | (uv[:, 0] > W - 1) | (uv[:, 1] < 0) | (uv[:, 1] > H - 1)
    assert outside.all()
    # OpenCV's polynomial itself folds those points back
    cv = _opencv_project(lens, far)
    assert ((cv[:, 0] >= 0) & (cv[:, 0] <= W - 1) & (cv[:, 1] >= 0) & (cv[:, 1] <= H - 1)).all()


@pytest.mark.parametrize(("model", "coeffs", "message"), [
    ("brown-conrady", (-0.9, 0.0, 0.0, 0.0), "folds back"),
    ("brown-conrady", (0.1,), "takes k1 k2 p1 p2 \\[k3\\]"),
    ("fisheye", (0.1, 0.0, 0.0), "takes k1 k2 k3 k4"),
    ("fisheye", (float("nan"), 0.0, 0.0, 0.0), "finite"),
    ("pinhole", (0.1, 0.0, 0.0, 0.0), "a pinhole has none"),
    ("cubic", (), "is not one of"),
])
def test_bad_lenses_are_refused_in_one_line(model, coeffs, message):
    with pytest.raises(UsageError, match=message) as err:
        Lens(model, coeffs).check(K, H, W)
    assert "\n" not in str(err.value)


def test_a_field_wider_than_the_source_render_is_refused():
    wide = intrinsics(120.0, H, W)
    with pytest.raises(UsageError, match=f"wider than the {MAX_SOURCE_HALF_ANGLE_DEG:g} deg"):
        Lens("fisheye", (0.0, 0.0, 0.0, 0.0001)).check(wide, H, W)


def test_source_render_covers_every_ray():
    for lens in LENSES.values():
        fovy, h, w = lens.source(K, H, W)
        K_src = intrinsics(fovy, h, w)
        assert abs(K_src[0, 0] - K[0, 0]) < 1e-6  # the same focal length
        rays = lens.rays(K, H, W)
        src = rays * K_src[0, 0] + K_src[:2, 2]
        assert src.min() >= 1.0 and src[..., 0].max() <= w - 2 and src[..., 1].max() <= h - 2
