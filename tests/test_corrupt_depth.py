"""Tests of simgen.corrupt.depth and simgen.corrupt.sensor: the physical property of each
depth-aware corruption, the sensor corruptions' statistics, and whole datasets."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from simgen.core.conventions import intrinsics
from simgen.corrupt import (
    CORRUPTION_CODE,
    DEPTH_CORRUPTIONS,
    OWN_CORRUPTIONS,
    SENSOR_CORRUPTIONS,
    CameraContext,
    CorruptSettings,
    corrupt_dataset,
    corrupt_image,
    sensor,
)
from simgen.corrupt import depth as depth_aware
from simgen.corrupt.dataset import camera_motion
from simgen.corrupt.light import to_linear, to_srgb

H, W = 64, 80
K = intrinsics(90.0, H, W)


def _texture(seed: int = 0, shape: tuple[int, int] = (H, W)) -> np.ndarray:
    """Fine random texture with mid-grey mean, (H, W, 3) uint8."""
    rng = np.random.default_rng(seed)
    return rng.integers(40, 216, size=(*shape, 3), dtype=np.uint8)


def _strips(depths: list[float], shape: tuple[int, int] = (H, W)) -> np.ndarray:
    """(H, W) depth in vertical strips, one depth per strip, left to right."""
    h, w = shape
    edges = np.linspace(0, w, len(depths) + 1).astype(int)
    depth = np.zeros(shape, np.float32)
    for d, a, b in zip(depths, edges[:-1], edges[1:], strict=True):
        depth[:, a:b] = d
    return depth, edges


def _context(depth: np.ndarray, motion: np.ndarray | None = None) -> CameraContext:
    return CameraContext(depth, K, np.eye(4) if motion is None else motion)


def test_srgb_round_trip_is_exact():
    x = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(to_srgb(to_linear(x)), x)


# ---------------------------------------------------------------------------------------------
# fog


def test_fog_farther_pixels_lose_more_contrast():
    depths = [10.0, 40.0, 100.0, 250.0, 0.0]  # 0 = sky, infinitely far
    depth, edges = _strips(depths)
    image = _texture()
    for severity in range(1, 6):
        out = corrupt_image(image, "fog_3d", severity, np.random.default_rng(0),
                            _context(depth))
        contrast = [to_linear(out[:, a + 1:b - 1]).std() / to_linear(image[:, a + 1:b - 1]).std()
                    for a, b in zip(edges[:-1], edges[1:], strict=True)]
        # strictly less contrast with distance, until the fog leaves none (severity 5, 250 m)
        assert all(x > y or x < 0.005 for x, y in zip(contrast, contrast[1:], strict=False)), \
            contrast
        assert contrast[0] > 0.5 and contrast[-1] < 0.02  # sky: pure airlight (up to rounding)


def test_fog_follows_koschmieder():
    """In linear light the texture is scaled by t = exp(-beta r), r the ray distance."""
    depth = np.full((H, W), 40.0, np.float32)
    image = _texture(1)
    out = corrupt_image(image, "fog_3d", 3, np.random.default_rng(0), _context(depth))
    t = depth_aware.fog_transmission(depth, K, 3)
    beta = depth_aware.KOSCHMIEDER / depth_aware.FOG_VISIBILITY_M[2]
    ray = np.linalg.norm(np.linalg.inv(K) @ [W // 2, H // 2, 1.0])
    assert t[H // 2, W // 2] == pytest.approx(np.exp(-beta * 40.0 * ray), rel=1e-5)
    assert t[0, 0] < t[H // 2, W // 2]  # a corner ray is longer at the same z-depth
    lin_in, lin_out = to_linear(image), to_linear(out)
    slope = np.polyfit(lin_in[H // 2].ravel(), lin_out[H // 2].ravel(), 1)[0]
    assert slope == pytest.approx(t[H // 2].mean(), rel=0.05)


def test_fog_severity_order():
    depth = np.full((H, W), 45.0, np.float32)
    image = _texture(2)
    stds = [to_linear(corrupt_image(image, "fog_3d", s, np.random.default_rng(0),
                                    _context(depth))).std() for s in range(1, 6)]
    assert all(a > b for a, b in zip(stds, stds[1:], strict=False))


# ---------------------------------------------------------------------------------------------
# focus


def _sharpness(image: np.ndarray) -> float:
    """Mean absolute horizontal gradient of linear light."""
    return float(np.abs(np.diff(to_linear(image), axis=1)).mean())


def test_focus_radius_is_the_thin_lens_circle_of_confusion():
    depth = np.array([[10.0, 20.0, 40.0, 0.0]], np.float32)
    r = depth_aware.focus_radius(depth, 20.0, 1.0, 100.0)
    np.testing.assert_allclose(r, [[0.5 * 100 * abs(1 / 10 - 1 / 20), 0.0,
                                    0.5 * 100 * abs(1 / 40 - 1 / 20), 0.5 * 100 / 20]],
                               rtol=1e-6)


def test_blur_radius_follows_distance_from_the_focal_plane():
    """Strips farther from the focal plane (either side) are blurred more; the focal plane's
    strip keeps its texture."""
    depths = [20.0, 30.0, 60.0, 200.0]
    depth, edges = _strips(depths, (H, 160))
    image = _texture(3, (H, 160))
    focal = float(K[1, 1])
    for aperture in (4.0, 8.0):  # metres: blur radii of 1..6 px at this image's f of 32 px
        radius = depth_aware.focus_radius(depth, 20.0, aperture, focal)
        out = depth_aware.variable_blur(to_linear(image), radius)
        out = to_srgb(out)
        # away from the strip borders, where neighbouring strips bleed in
        sharp = [_sharpness(out[:, a + 12:b - 12]) / _sharpness(image[:, a + 12:b - 12])
                 for a, b in zip(edges[:-1], edges[1:], strict=True)]
        assert sharp[0] == pytest.approx(1.0, abs=0.01)  # in focus: unchanged
        assert all(x > y for x, y in zip(sharp, sharp[1:], strict=False)), sharp
    # near the lens, in front of the focal plane: more blur the closer
    depth, edges = _strips([200.0, 60.0, 30.0], (H, 120))
    radius = depth_aware.focus_radius(depth, 200.0, 8.0, focal)
    out = to_srgb(depth_aware.variable_blur(to_linear(_texture(4, (H, 120))), radius))
    sharp = [_sharpness(out[:, a + 12:b - 12]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    assert sharp[0] > sharp[1] > sharp[2]


def test_variable_blur_at_one_radius_is_a_disk_blur():
    import cv2

    x = to_linear(_texture(5))
    for r in (0.0, 1.5, 2.2, 5.0):
        got = depth_aware.variable_blur(x, np.full((H, W), r, np.float32))
        if r in depth_aware.RADIUS_LADDER:
            want = x if r == 0 else cv2.filter2D(x, -1, depth_aware.disk_kernel(r),
                                                 borderType=cv2.BORDER_REFLECT)
            np.testing.assert_allclose(got, want, atol=1e-6)
        else:  # between two ladder radii: between their blurs
            lo = cv2.filter2D(x, -1, depth_aware.disk_kernel(2.0), borderType=cv2.BORDER_REFLECT)
            hi = cv2.filter2D(x, -1, depth_aware.disk_kernel(2.5), borderType=cv2.BORDER_REFLECT)
            np.testing.assert_allclose(got, 0.6 * lo + 0.4 * hi, atol=1e-5)


def test_near_and_far_focus_blur_opposite_ends():
    """Near focus sharpens the near strip and blurs the far one; far focus the reverse."""
    depth, edges = _strips([15.0, 300.0], (H, 160))
    image = _texture(6, (H, 160))
    near, far = (corrupt_image(image, name, 5, np.random.default_rng(0), _context(depth))
                 for name in ("near_focus", "far_focus"))
    a, b = slice(10, 70), slice(90, 150)
    assert _sharpness(near[:, a]) > _sharpness(near[:, b])
    assert _sharpness(far[:, b]) > _sharpness(far[:, a])


# ---------------------------------------------------------------------------------------------
# camera motion


def _ground(height: float = 30.0, shape: tuple[int, int] = (H, W)) -> np.ndarray:
    """z-depth of a camera looking straight down from ``height`` at a plane: constant."""
    return np.full(shape, height, np.float32)


def test_zero_motion_gives_the_identity():
    image = _texture(7)
    depth = _ground()
    depth[:10] = 0.0  # sky too
    for severity in range(1, 6):
        out = corrupt_image(image, "motion_blur_3d", severity, np.random.default_rng(0),
                            _context(depth, np.eye(4)))
        np.testing.assert_array_equal(out, image)


def test_displacement_of_a_sideways_step_is_f_t_over_z():
    motion = np.eye(4)
    motion[0, 3] = 0.5  # the previous camera frame is 0.5 m along +x of this one
    depth = _ground(25.0)
    d = depth_aware.motion_displacement(depth, K, motion, 1.0)
    # the point moves to x + 0.5 in the other frame: u shifts by f * 0.5 / z
    np.testing.assert_allclose(d[..., 0], K[0, 0] * 0.5 / 25.0, rtol=1e-5)
    np.testing.assert_allclose(d[..., 1], 0.0, atol=1e-5)
    sky = np.zeros_like(depth)  # infinitely far: a translation does not move it
    np.testing.assert_allclose(depth_aware.motion_displacement(sky, K, motion, 1.0), 0.0,
                               atol=1e-9)


def test_motion_blur_streaks_along_the_motion_and_more_with_parallax():
    """A sideways step blurs along u (not v), and near points more than far ones."""
    motion = np.eye(4)
    motion[0, 3] = 0.6
    image = _texture(8, (H, 160))
    depth, edges = _strips([10.0, 200.0], (H, 160))
    out = corrupt_image(image, "motion_blur_3d", 5, np.random.default_rng(0),
                        _context(depth, motion))
    near, far = slice(20, 60), slice(100, 140)
    du = lambda x: np.abs(np.diff(to_linear(x), axis=1)).mean()  # noqa: E731
    dv = lambda x: np.abs(np.diff(to_linear(x), axis=0)).mean()  # noqa: E731
    assert du(out[:, near]) < 0.5 * dv(out[:, near])  # streaks along u
    assert du(out[:, near]) < du(out[:, far])  # parallax: the near strip moves more


def test_camera_motion_of_a_shard():
    pose = np.repeat(np.eye(4)[None, None], 3, axis=0)  # (3, 1, 4, 4)
    pose[1, 0, 0, 3], pose[2, 0, 0, 3] = 1.0, 3.0
    np.testing.assert_allclose(camera_motion(pose, 2, 0)[:3, 3], [2.0, 0, 0])
    # frame 0: the next step's motion, taken as constant
    np.testing.assert_allclose(camera_motion(pose, 0, 0)[:3, 3], [1.0, 0, 0])
    np.testing.assert_allclose(camera_motion(pose[:1], 0, 0), np.eye(4))


# ---------------------------------------------------------------------------------------------
# sensor


def test_low_light_darkens_with_severity_and_adds_noise():
    image = np.full((H, W, 3), 180, np.uint8)
    means, noise = [], []
    for severity in range(1, 6):
        out = sensor.low_light(image, severity, np.random.default_rng(severity))
        lin = to_linear(out)
        means.append(lin.mean())
        noise.append(lin.std() / lin.mean())
    assert all(a > b for a, b in zip(means, means[1:], strict=False))
    assert all(a < b for a, b in zip(noise, noise[1:], strict=False))  # SNR falls
    expected = to_linear(image).mean() * np.array(sensor.LOW_LIGHT_EXPOSURE)
    np.testing.assert_allclose(means, expected, rtol=0.1)


def test_iso_noise_keeps_brightness_and_grows():
    image = np.full((H, W, 3), 128, np.uint8)
    stds = []
    for severity in range(1, 6):
        out = sensor.iso_noise(image, severity, np.random.default_rng(severity))
        assert abs(to_linear(out).mean() - to_linear(image).mean()) < 0.02
        stds.append(to_linear(out).std())
    assert all(a < b for a, b in zip(stds, stds[1:], strict=False))


def test_color_quant_levels():
    image = np.arange(256, dtype=np.uint8).repeat(3).reshape(16, 16, 3)
    for severity, bits in enumerate(sensor.QUANT_BITS, start=1):
        out = sensor.color_quant(image, severity)
        assert len(np.unique(out)) == 2**bits
        assert np.abs(out.astype(int) - image).max() <= 2 ** (8 - bits) // 2


# ---------------------------------------------------------------------------------------------
# every own corruption, seeding, datasets


@pytest.mark.parametrize("name", [*DEPTH_CORRUPTIONS, *SENSOR_CORRUPTIONS])
def test_runs_seeded_and_leaves_global_state_alone(name):
    # 240 x 320 (f = 120 px): the focus blur of severity 1 is sub-pixel at 64 x 80
    shape = (240, 320)
    image = _texture(9, shape)
    depth = np.linspace(10, 200, shape[0] * shape[1], dtype=np.float32).reshape(shape)
    motion = np.eye(4)
    motion[:3, 3] = [0.3, 0.1, 0.4]
    context = CameraContext(depth, intrinsics(90.0, *shape), motion)
    before = np.random.get_state()
    for severity in range(1, 6):
        a = corrupt_image(image, name, severity, np.random.default_rng(3), context)
        b = corrupt_image(image, name, severity, np.random.default_rng(3), context)
        assert a.dtype == np.uint8 and a.shape == image.shape
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, image)
    after = np.random.get_state()
    assert before[0] == after[0] and np.array_equal(before[1], after[1])


def test_depth_corruptions_need_a_context():
    for name in DEPTH_CORRUPTIONS:
        with pytest.raises(ValueError, match=f"{name} needs depth, K and motion"):
            corrupt_image(_texture(), name, 3, np.random.default_rng(0))


def test_own_corruptions_on_a_dataset_same_for_one_and_two_workers(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=6, frames_per_shard=3, height=48, width=64)
    settings = CorruptSettings(noisy=3, seed=4, corruptions=OWN_CORRUPTIONS)
    one = corrupt_dataset(clean, tmp_path / "one", settings, workers=1)
    two = corrupt_dataset(clean, tmp_path / "two", settings, workers=2)
    assert [s["sha256"] for s in one["shards"]] == [s["sha256"] for s in two["shards"]]
    with h5py.File(tmp_path / "one/shard-00000.h5") as f, \
            h5py.File(clean / "shard-00000.h5") as g:
        codes = f["corruption"][:]
        assert set(codes[:, :3].ravel()) <= {CORRUPTION_CODE[n] for n in OWN_CORRUPTIONS}
        assert (codes[:, 3:] == 0).all()
        available = f["available"][:]
        np.testing.assert_array_equal(~available, codes == CORRUPTION_CODE["dropout"])
        np.testing.assert_array_equal(f["rgb"][:, 3:], g["rgb"][:, 3:])


def test_each_depth_corruption_through_a_dataset_uses_the_shard_geometry(synthetic_dataset,
                                                                         tmp_path):
    """The dataset path feeds the clean shard's depth, K and motion: its output equals a
    direct call with the same context and the plan's generator."""
    from simgen.corrupt.image import plan_frame

    clean = synthetic_dataset(frames=3, frames_per_shard=3, height=48, width=64)
    for name in DEPTH_CORRUPTIONS:
        settings = CorruptSettings(noisy=1, seed=2, corruptions=(name,), severity=4)
        out = tmp_path / name
        corrupt_dataset(clean, out, settings)
        with h5py.File(out / "shard-00000.h5") as f, h5py.File(clean / "shard-00000.h5") as g:
            for local in range(3):
                plan = plan_frame(settings, 0, int(g["frame"][local]), 5)[0]
                context = CameraContext(g["depth"][local, 0], g["K"][0],
                                        camera_motion(g["pose"], local, 0))
                want = corrupt_image(g["rgb"][local, 0], name, 4,
                                     np.random.default_rng(plan.noise), context)
                np.testing.assert_array_equal(f["rgb"][local, 0], want, err_msg=name)


def test_through_a_lens_fog_and_motion_follow_its_rays(synthetic_dataset):
    """A shard drawn through a lens: fog's distance is the one along each pixel's true ray
    (the camera's distance to the ground point it sees) and motion reprojects the moved
    points as cv2.projectPoints does with the shard's K and coefficients. With the lens
    ignored (K alone) both come out wrong, so the test can fail."""
    import cv2

    from simgen.core.conventions import backproject
    from simgen.core.lens import Lens

    lens = Lens("brown-conrady", (-0.2, 0.04, 0.0005, -0.0004, 0.0))
    data = synthetic_dataset("lens", frames=2, frames_per_shard=2, height=48, width=64,
                             lens=lens)
    with h5py.File(data / "shard-00000.h5") as f:
        depth, k, poses = f["depth"][1, 0], f["K"][0], f["pose"][()]
    pose = poses[:, 0]  # (F, 4, 4) camera 0
    valid = depth > 0
    world = backproject(depth, k, pose[1], lens.rays(k, 48, 64))  # (H, W, 3) on the ground
    distance = np.linalg.norm(world - pose[1][:3, 3], axis=-1)[valid]  # metres
    beta = depth_aware.KOSCHMIEDER / depth_aware.FOG_VISIBILITY_M[2]
    t = depth_aware.fog_transmission(depth, k, 3, lens)[valid]
    np.testing.assert_allclose(t, np.exp(-beta * distance), rtol=1e-5)
    ignored = depth_aware.fog_transmission(depth, k, 3)[valid]
    assert np.abs(ignored - np.exp(-beta * distance)).max() > 0.05

    motion = camera_motion(poses, 1, 0)  # this frame's camera frame -> the previous frame's
    d = depth_aware.motion_displacement(depth, k, motion, 1.0, lens)[valid]  # (P, 2)
    previous = np.linalg.inv(pose[0]) @ np.concatenate([world[valid], np.ones((valid.sum(),
                                                        1))], axis=-1).T  # (4, P)
    uv, _ = cv2.projectPoints(previous[:3].T, np.zeros(3), np.zeros(3), k, lens.opencv())
    v, u = np.nonzero(valid)
    np.testing.assert_allclose(d, uv[:, 0] - np.stack([u, v], axis=-1), atol=1e-3)
    ignored = depth_aware.motion_displacement(depth, k, motion, 1.0)[valid]
    assert np.abs(ignored - d).max() > 1.0  # pixels
    context = CameraContext(depth, k, motion, lens=lens)
    image = _texture(shape=(48, 64))
    assert not np.array_equal(depth_aware.fog_3d(image, 3, np.random.default_rng(0), context),
                              depth_aware.fog_3d(image, 3, np.random.default_rng(0),
                                                 context._replace(lens=None)))


def test_a_lens_shard_is_corrupted_through_its_lens(synthetic_dataset, tmp_path):
    """The dataset path hands the shard's lens to the depth-aware corruptions."""
    from simgen.core.lens import Lens
    from simgen.corrupt.image import plan_frame

    lens = Lens("fisheye", (0.05, -0.01, 0.002, 0.0))
    clean = synthetic_dataset(frames=2, frames_per_shard=2, height=48, width=64, lens=lens)
    for name in ("fog_3d", "motion_blur_3d"):
        settings = CorruptSettings(noisy=1, seed=2, corruptions=(name,), severity=4)
        out = tmp_path / name
        corrupt_dataset(clean, out, settings)
        with h5py.File(out / "shard-00000.h5") as f, h5py.File(clean / "shard-00000.h5") as g:
            assert f.attrs["lens"] == "fisheye" and np.array_equal(f["distortion"],
                                                                   g["distortion"])
            plan = plan_frame(settings, 0, int(g["frame"][1]), 5)[0]
            context = CameraContext(g["depth"][1, 0], g["K"][0], camera_motion(g["pose"], 1, 0),
                                    lens=lens)
            want = corrupt_image(g["rgb"][1, 0], name, 4, np.random.default_rng(plan.noise),
                                 context)
            np.testing.assert_array_equal(f["rgb"][1, 0], want, err_msg=name)
            pinhole = corrupt_image(g["rgb"][1, 0], name, 4, np.random.default_rng(plan.noise),
                                    context._replace(lens=None))
            assert not np.array_equal(f["rgb"][1, 0], pinhole), name
