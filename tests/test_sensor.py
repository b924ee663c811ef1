"""The camera's sensor stage (simgen/render/sensor.py): noise of the stated sigma, blur of the
stated MTF, JPEG at its quality, seeded bytes, labels untouched, recorded, bad values refused."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.errors import UsageError
from simgen.corrupt.light import to_linear
from simgen.formations import FormationConfig
from simgen.render import FrameSource, RenderPlan, render_dataset
from simgen.render.backend import filament_problem
from simgen.render.sensor import (
    FULL_WELL_ELECTRONS,
    POISSON_EXACT_BELOW,
    READ_NOISE_ELECTRONS,
    SensorConfig,
    SensorStage,
    add_noise,
    blur,
    camera_rng,
    flat_output_stats,
    jpeg,
    noise_sigma_levels,
    psf_kernel,
    sensor_image,
)

H, W = 48, 64
RENDERER = "filament" if filament_problem() is None else "classic"


def _srgb_slope(x: np.ndarray) -> np.ndarray:
    """d(sRGB level) / d(linear) of the IEC 61966-2-1 curve, 8-bit levels per unit."""
    return 255.0 * np.where(x <= 0.0031308, 12.92, 1.055 / 2.4 * np.maximum(x, 1e-9)
                            ** (1 / 2.4 - 1))


def _linearised_sigma(x: np.ndarray, gain: float) -> np.ndarray:
    """The model's noise sigma in 8-bit levels at linear ``x``, to first order (no rounding)."""
    full = FULL_WELL_ELECTRONS / gain
    return _srgb_slope(x) * np.sqrt(x * full + READ_NOISE_ELECTRONS ** 2) / full


# -- noise --------------------------------------------------------------------------------------

@pytest.mark.parametrize("level", [30, 118, 200])
@pytest.mark.parametrize("gain", [1.0, 8.0])
def test_a_flat_patch_has_the_models_noise_sigma(level, gain):
    image = np.full((256, 256, 3), level, np.uint8)
    out = sensor_image(image, SensorConfig(sensor_noise=gain), camera_rng(0, 0, 0))
    residual = out.astype(np.float64) - level
    mean, want = flat_output_stats(level, gain)
    assert residual.mean() == pytest.approx(mean - level, abs=0.05)  # Jensen: a bit below
    assert residual.std() == pytest.approx(want, rel=0.03)
    # the figure itself: the model's sigma, plus 1/12 level^2 of rounding (Sheppard)
    x = float(to_linear(np.array([[[level] * 3]], np.uint8))[0, 0, 0])
    first_order = math.sqrt(float(_linearised_sigma(np.array(x), gain)) ** 2 + 1 / 12)
    assert want == pytest.approx(first_order, rel=0.05)  # the curve bends under 4 levels


def test_mid_grey_noise_is_a_base_iso_one_inch_sensors():
    """About a level in mid-tones, more in shadows (TERMINAL-FACTS: 0.5-1.5 levels)."""
    assert 0.5 < noise_sigma_levels(118) < 1.5
    assert noise_sigma_levels(30) > noise_sigma_levels(118) > noise_sigma_levels(220)


@pytest.mark.parametrize("electrons", [10.0, 40.0, 200.0, 5000.0])
def test_electrons_are_poisson_plus_read_noise(electrons):
    gain = 1.0
    x = np.full((200, 200, 3), electrons / FULL_WELL_ELECTRONS, np.float32)
    e = add_noise(x, gain, np.random.default_rng(1)).astype(np.float64) * FULL_WELL_ELECTRONS
    assert e.mean() == pytest.approx(electrons, abs=3 * math.sqrt(electrons / e.size) + 0.05)
    assert e.var() == pytest.approx(electrons + READ_NOISE_ELECTRONS ** 2, rel=0.03)
    if electrons < POISSON_EXACT_BELOW:  # drawn from the Poisson law: its skewness shows
        skew = float(((e - e.mean()) ** 3).mean() / e.std() ** 3)
        want = electrons / (electrons + READ_NOISE_ELECTRONS ** 2) ** 1.5
        assert skew == pytest.approx(want, abs=0.03)


def test_no_noise_and_no_blur_keep_the_pixels():
    image = np.random.default_rng(2).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    config = SensorConfig(sensor_noise=0.0, sensor_blur=0.0)
    np.testing.assert_array_equal(sensor_image(image, config, camera_rng(0, 0, 0)), image)


# -- blur -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("sigma", [0.6, 1.5])
def test_the_edge_spread_has_the_stated_blur_sigma(sigma):
    """A dark-to-bright step between two columns: the line spread (the derivative of the edge
    spread, in linear light) is the PSF, whose second moment is the stated sigma."""
    image = np.full((32, 40, 3), 20, np.uint8)
    image[:, 20:] = 220
    out = sensor_image(image, SensorConfig(sensor_noise=0.0, sensor_blur=sigma),
                       camera_rng(0, 0, 0))
    esf = to_linear(out)[16, :, 1].astype(np.float64)
    esf = (esf - esf[0]) / (esf[-1] - esf[0])                   # 0 .. 1 across the edge
    lsf = np.diff(esf)                                          # (39,), peak between 19 and 20
    x = np.arange(lsf.size) - 19.0
    centre = float(lsf @ x / lsf.sum())
    spread = math.sqrt(float(lsf @ (x - centre) ** 2 / lsf.sum()))
    assert centre == pytest.approx(0.0, abs=0.02)
    assert spread == pytest.approx(sigma, rel=0.04)  # 8-bit rounding and the sampled kernel
    # MTF50 of the stated Gaussian: 0.1874 / sigma cycles per pixel
    f50 = math.sqrt(math.log(2) / 2) / (math.pi * sigma)
    assert f50 == pytest.approx(0.1874 / sigma, rel=1e-3)


def test_the_kernel_is_a_normalised_sampled_gaussian():
    k = psf_kernel(0.6)
    assert k.size == 5 and k.sum() == pytest.approx(1.0) and np.allclose(k, k[::-1])
    assert psf_kernel(0.0).tolist() == [1.0]


# -- JPEG ------------------------------------------------------------------------------------------

def test_jpeg_is_applied_at_its_quality():
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:96, 0:128]
    image = np.stack([(xx * 2) % 256, (yy * 2) % 256, (xx + yy) % 256], -1).astype(np.uint8)
    image[rng.random(image.shape[:2]) < 0.02] = 255  # some detail for the quantiser
    plain = sensor_image(image, SensorConfig(), camera_rng(0, 0, 0))
    errors = {}
    for q in (30, 95):
        got = sensor_image(image, SensorConfig(jpeg_quality=q), camera_rng(0, 0, 0))
        np.testing.assert_array_equal(got, jpeg(plain, q))  # the same draws, then the JPEG
        errors[q] = float(np.abs(got.astype(int) - plain).mean())
    assert 0 < errors[95] < errors[30] / 2


# -- seeds ---------------------------------------------------------------------------------------

def test_same_seed_same_bytes_other_seed_frame_or_camera_other_noise():
    rgb = np.full((3, 24, 32, 3), 128, np.uint8)
    stage = SensorStage(SensorConfig(), seed=7)
    a, b = stage(rgb, frame=5), SensorStage(SensorConfig(), seed=7)(rgb, frame=5)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, SensorStage(SensorConfig(), seed=8)(rgb, frame=5))
    assert not np.array_equal(a, stage(rgb, frame=6))
    assert not np.array_equal(a[0], a[1])  # each camera its own draws


# -- settings --------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"jpeg_quality": 0}, r"--jpeg-quality 0: must be an integer in 1\.\.100"),
    ({"sensor_noise": -0.5}, r"--sensor-noise -0.5: must be a finite number in 0\.\.64"),
    ({"sensor_blur": float("nan")}, r"--sensor-blur nan: must be a finite number"),
    ({"sensor": "maybe"}, r"--sensor 'maybe' is not one of: on, off"),
])
def test_bad_values_are_refused(kwargs, message):
    with pytest.raises(UsageError, match=message):
        SensorConfig(**kwargs)


@pytest.mark.parametrize("flags", [["--jpeg-quality", "0"], ["--sensor-noise", "-1"],
                                   ["--sensor-blur", "nan"]])
def test_bad_flags_exit_2_in_one_line_and_write_nothing(tmp_path, capsys, flags):
    out = tmp_path / "d"
    assert cli.main(["render", "--frames", "1", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flags[0] in err, err
    assert not out.exists()


def test_on_for_filament_off_for_classic_and_recorded_in_the_settings():
    form = FormationConfig(frames=1, height=H, width=W)
    filament = RenderPlan(form, 1, "x")
    classic = RenderPlan(form, 1, "x", renderer="classic")
    assert filament.sensor_stage() is not None and classic.sensor_stage() is None
    assert filament.to_json()["sensor"]["sensor_blur"] == 0.6 and "sensor" not in classic.to_json()
    on = RenderPlan(form, 1, "x", renderer="classic", sensor=SensorConfig(sensor="on"))
    assert on.sensor_stage() is not None and on.to_json()["sensor"]["sensor"] == "on"
    off = RenderPlan(form, 1, "x", sensor=SensorConfig(sensor="off"))
    assert off.sensor_stage() is None and "sensor" not in off.to_json()


# -- a real render ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A small dataset with the stage on (JPEG 90, gain 4) and the same with it off, and the
    renderer's own frame 0."""
    root = tmp_path_factory.mktemp("sensor")
    form = FormationConfig(formation="pose", frames=2, height=H, width=W)
    config = SensorConfig(sensor="on", sensor_noise=4.0, jpeg_quality=90)
    on = RenderPlan(form, 1, root / "on", renderer=RENDERER, sensor=config)
    off = RenderPlan(form, 1, root / "off", renderer=RENDERER, sensor=SensorConfig(sensor="off"))
    for plan in (on, off):
        render_dataset(plan, workers=1, progress=False)
    source = FrameSource(off)
    try:
        source.set_frame(0)
        frame0, _, _ = source.renderer.render(source.data)
    finally:
        source.close()
    return {"on": root / "on", "off": root / "off", "frame0": frame0, "config": config}


def test_a_rendered_frames_noise_has_the_stated_sigma(rendered):
    """The stage's noise on a rendered frame against the same frame blurred alone, each
    pixel's residual scaled by the model's sigma at its own (blurred) signal level."""
    image = rendered["frame0"][0]
    gain = 4.0
    config = SensorConfig(sensor="on", sensor_noise=gain)
    noisy = sensor_image(image, config, camera_rng(0, 0, 0)).astype(np.float64)
    clean = blur(to_linear(image), psf_kernel(config.sensor_blur)).astype(np.float64)
    level = 255.0 * np.where(clean <= 0.0031308, 12.92 * clean,
                             1.055 * np.maximum(clean, 0) ** (1 / 2.4) - 0.055)
    inside = (level > 8) & (level < 247)
    want = _linearised_sigma(clean, gain) ** 2 + 1 / 12     # model + output rounding
    ratio = float(((noisy - level) ** 2)[inside].sum() / want[inside].sum())
    assert inside.mean() > 0.9 and ratio == pytest.approx(1.0, abs=0.06)


def test_a_rendered_frames_mtf_is_the_stated_gaussians(rendered):
    """The spectrum of the rendered frame through the stage (no noise) over the renderer's
    (Hann-windowed, so the image's wrap-around edges add nothing): the stated Gaussian's MTF
    exp(-2 pi^2 sigma^2 f^2), weighted by the frame's own spectrum in each ring, out to a
    quarter cycle per pixel."""
    image = rendered["frame0"][0]
    sigma = 0.6
    out = sensor_image(image, SensorConfig(sensor_noise=0.0, sensor_blur=sigma),
                       camera_rng(0, 0, 0))
    grey = [to_linear(im).astype(np.float64).mean(-1) for im in (image, out)]
    window = np.outer(np.hanning(H), np.hanning(W))
    before, after = (np.abs(np.fft.fft2((g - g.mean()) * window)) for g in grey)
    fy, fx = np.meshgrid(np.fft.fftfreq(H), np.fft.fftfreq(W), indexing="ij")
    f = np.hypot(fx, fy)
    mtf = np.exp(-2 * math.pi ** 2 * sigma ** 2 * f ** 2)
    for lo, hi in ((0.05, 0.1), (0.1, 0.17), (0.17, 0.25)):
        ring = (f >= lo) & (f < hi)
        measured = float(after[ring].sum() / before[ring].sum())
        want = float((before * mtf)[ring].sum() / before[ring].sum())
        assert measured == pytest.approx(want, abs=0.025), (lo, hi, measured, want)


def test_labels_are_untouched_and_the_shard_records_the_stage(rendered):
    with h5py.File(rendered["on"] / "shard-00000.h5") as on, \
            h5py.File(rendered["off"] / "shard-00000.h5") as off:
        for name in ("depth", "seg", "pose", "K"):
            np.testing.assert_array_equal(on[name][()], off[name][()])
        assert not np.array_equal(on["rgb"][()], off["rgb"][()])
        recorded = json.loads(on.attrs["sensor"])
        assert recorded == rendered["config"].to_json()
        assert json.loads(on.attrs["render"])["sensor"] == recorded
        assert json.loads(off.attrs["sensor"]) is None
        remake_on, remake_off = on.attrs["remake"], off.attrs["remake"]
    assert "--sensor-noise 4.0" in remake_on and "--jpeg-quality 90" in remake_on
    assert ("--sensor on" in remake_on) == (RENDERER == "classic")
    assert ("--sensor off" in remake_off) == (RENDERER == "filament")


def test_a_frame_has_the_same_bytes_in_any_slice(rendered, tmp_path):
    """Shard 1 rendered alone (a slice of its own) equals shard 1 of the whole run."""
    form = FormationConfig(formation="pose", frames=2, height=H, width=W)
    plan = RenderPlan(form, 1, tmp_path / "slice", renderer=RENDERER, sensor=rendered["config"])
    render_dataset(plan, workers=1, shard_index=1, num_shards=2, progress=False)
    with h5py.File(tmp_path / "slice" / "shard-00001.h5") as a, \
            h5py.File(rendered["on"] / "shard-00001.h5") as b:
        assert a["rgb"][()].tobytes() == b["rgb"][()].tobytes()


def test_corrupt_works_on_the_stages_output(rendered, tmp_path):
    out = tmp_path / "noisy"
    assert cli.main(["corrupt", str(rendered["on"]), "--noisy", "1", "--out", str(out),
                     "--no-progress"]) == 0
    with h5py.File(out / "shard-00000.h5") as c, h5py.File(rendered["on"] / "shard-00000.h5") as s:
        np.testing.assert_array_equal(c["depth"][()], s["depth"][()])
        np.testing.assert_array_equal(c["rgb"][:, 1:], s["rgb"][:, 1:])


def test_resume_refuses_a_dataset_of_the_other_stage(rendered):
    """``--resume`` compares ``render``, which holds the stage: no shard of other bytes."""
    form = FormationConfig(formation="pose", frames=2, height=H, width=W)
    off = RenderPlan(form, 1, rendered["on"], renderer=RENDERER, sensor=SensorConfig(sensor="off"))
    with pytest.raises(UsageError, match="made with other settings"):
        render_dataset(off, resume=True, progress=False)
