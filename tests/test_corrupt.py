"""Tests of simgen.corrupt and its imagecorruptions compatibility layer.

The reference for "the same output as imagecorruptions 1.1.2 on its original stack" is the
library's own ``corruptions.py`` executed afresh and unadapted (``pristine``), fed only what the
original stack had and this one lacks (scikit-image 0.18's ``gaussian`` with ``multichannel``,
``np.float_``, scikit-image 0.18's salt-and-pepper draws from the global state), seeded with
``np.random.seed``.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import subprocess
import sys
import textwrap
import types
from collections.abc import Iterable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.ndimage as ndi
import skimage
from PIL import Image

from simgen import _imagecorruptions_compat as compat
from simgen import cli
from simgen.core.errors import UsageError
from simgen.corrupt import (
    AIRSIM_CORRUPTION,
    ALL_CORRUPTIONS,
    CORRUPTION_CODE,
    CORRUPTION_NAMES,
    LIBRARY_CORRUPTIONS,
    OWN_CORRUPTIONS,
    PAPER_CORRUPTIONS,
    CorruptSettings,
    airsim_map_corruption,
    airsim_severity,
    corrupt_dataset,
    corrupt_image,
    plan_frame,
)

SMALL = (64, 80)
FULL = (240, 320)
#: corruptions whose 1.1.2 code runs unadapted on this stack
UNTRANSLATED = [n for n in LIBRARY_CORRUPTIONS
                if n not in ("gaussian_blur", "glass_blur", "fog", "impulse_noise")]


def _image(shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    """A textured RGB test image: smooth gradients plus noise, (H, W, 3) uint8."""
    rng = np.random.default_rng(seed)
    h, w = shape
    v, u = np.mgrid[0:h, 0:w]
    base = np.stack([u * 255 / w, v * 255 / h, (u + v) * 127 / (h + w) + 64], axis=-1)
    return np.clip(base + rng.normal(0, 20, (h, w, 3)), 0, 255).astype(np.uint8)


def _digest(directory: Path) -> dict[str, tuple[str, int]]:
    """sha256 and mtime of every file under a directory."""
    return {
        str(p.relative_to(directory)): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                        p.stat().st_mtime_ns)
        for p in sorted(directory.rglob("*")) if p.is_file()
    }


@pytest.fixture
def global_random_state():
    """Restore numpy's global random state after a test that seeds it (the references)."""
    state = np.random.get_state()
    yield
    np.random.set_state(state)


# ---------------------------------------------------------------------------------------------
# The unadapted library, and what the original stack had


def _gaussian_skimage_018(image, sigma=1, output=None, mode="nearest", cval=0,
                          multichannel=None, preserve_range=False, truncate=4.0):
    """scikit-image 0.18's ``filters.gaussian`` (float input, as imagecorruptions passes)."""
    if multichannel is None:
        multichannel = image.ndim == 3 and image.shape[-1] == 3
    if multichannel:
        if not isinstance(sigma, Iterable):
            sigma = [sigma] * (image.ndim - 1)
        if len(sigma) != image.ndim:
            sigma = np.concatenate((np.asarray(sigma), [0]))
    image = skimage.img_as_float(image)
    return ndi.gaussian_filter(image, sigma, output=output, mode=mode, cval=cval,
                               truncate=truncate)


def _random_noise_skimage_018(image, mode="gaussian", seed=None, clip=True, **kwargs):
    """scikit-image 0.18's ``util.random_noise``, salt-and-pepper branch, global random state."""
    assert mode == "s&p" and seed is None
    low_clip = -1.0 if image.min() < 0 else 0.0
    image = skimage.img_as_float(image)
    p, q = kwargs.get("amount", 0.05), kwargs.get("salt_vs_pepper", 0.5)
    out = image.copy()
    flipped = np.random.choice([True, False], size=image.shape, p=[p, 1 - p])
    salted = np.random.choice([True, False], size=image.shape, p=[q, 1 - q])
    peppered = ~salted
    out[flipped & salted] = 1
    out[flipped & peppered] = low_clip
    return np.clip(out, low_clip, 1.0) if clip else out


@pytest.fixture(scope="module")
def pristine() -> types.ModuleType:
    """imagecorruptions 1.1.2's ``corruptions.py`` executed afresh, not adapted at all.

    Only its import of ``pkg_resources`` (gone from this stack) is met, by the layer's scoped
    stand-in; frost's six images are found next to the file as pkg_resources would.
    """
    origin = Path(importlib.util.find_spec("imagecorruptions").origin)
    path = origin.parent / "corruptions.py"
    spec = importlib.util.spec_from_file_location("_pristine_imagecorruptions", path)
    module = importlib.util.module_from_spec(spec)
    with compat._import_shims():
        spec.loader.exec_module(module)
    module.resource_filename = lambda _package, resource: str(path.parent / resource)
    return module


def _reference(pristine: types.ModuleType, image: np.ndarray, name: str, severity: int,
               seed: int) -> np.ndarray:
    """What ``imagecorruptions.corrupt`` returns after ``np.random.seed(seed)``."""
    np.random.seed(seed)
    return np.uint8(getattr(pristine, name)(Image.fromarray(image), severity))


@pytest.mark.parametrize("name", UNTRANSLATED)
def test_same_output_as_the_unadapted_library(pristine, global_random_state, name):
    image = _image(SMALL, seed=1)
    for severity in (1, 3, 5):
        seed = 10 * severity
        expected = _reference(pristine, image, name, severity, seed)
        got = corrupt_image(image, name, severity, np.random.RandomState(seed))
        np.testing.assert_array_equal(got, expected, err_msg=f"{name} severity {severity}")


def test_translated_corruptions_fail_unadapted(pristine, global_random_state):
    """Why the layer exists: what 1.1.2 does on this stack without it."""
    image = Image.fromarray(_image(SMALL))
    for name in ("gaussian_blur", "glass_blur"):
        with pytest.raises(TypeError, match="multichannel"):
            getattr(pristine, name)(image, 1)
    with pytest.raises(AttributeError, match="float_"):
        pristine.fog(image, 1)
    # impulse_noise runs but ignores numpy's random state (scikit-image >= 0.19).
    np.random.seed(0)
    a = pristine.impulse_noise(image, 3)
    np.random.seed(0)
    b = pristine.impulse_noise(image, 3)
    assert not np.array_equal(a, b)


@pytest.mark.parametrize("name", ["gaussian_blur", "glass_blur", "fog", "impulse_noise"])
def test_translated_corruptions_match_the_original_stack(pristine, global_random_state,
                                                         monkeypatch, name):
    """With the original stack's gaussian / np.float_ / random_noise, 1.1.2 agrees with us."""
    monkeypatch.setattr(pristine, "gaussian", _gaussian_skimage_018)
    monkeypatch.setattr(np, "float_", np.float64, raising=False)
    monkeypatch.setattr(pristine, "sk", types.SimpleNamespace(
        util=types.SimpleNamespace(random_noise=_random_noise_skimage_018), color=skimage.color))
    image = _image(SMALL, seed=2)
    for severity in range(1, 6):
        expected = _reference(pristine, image, name, severity, severity)
        got = corrupt_image(image, name, severity, np.random.RandomState(severity))
        np.testing.assert_array_equal(got, expected, err_msg=f"{name} severity {severity}")


def test_channel_axis_is_what_multichannel_meant():
    """skimage >= 0.20 ``channel_axis=-1`` == 0.18 ``multichannel=True``: sigma 0 on colour."""
    from skimage.filters import gaussian

    x = _image(SMALL) / 255.0
    for sigma in (0.7, 1, 3, 6):
        modern = gaussian(x, sigma=sigma, channel_axis=-1)
        np.testing.assert_array_equal(modern, _gaussian_skimage_018(x, sigma, multichannel=True))
        per_channel = np.stack([gaussian(x[..., c], sigma=sigma) for c in range(3)], axis=-1)
        np.testing.assert_allclose(modern, per_channel, rtol=0, atol=1e-12)
        # Merely dropping the argument would blur across the colour channels too.
        assert not np.allclose(gaussian(x, sigma=sigma), modern)
    translated = compat._gaussian_accepting_multichannel(gaussian)
    np.testing.assert_array_equal(translated(x, sigma=2, multichannel=True),
                                  gaussian(x, sigma=2, channel_axis=-1))


def test_float_alias_is_float64():
    assert compat._NumpyForLibrary().float_ is np.float64
    assert not hasattr(np, "float_") or np.float_ is np.float64


def test_library_names_and_order():
    assert compat.corruption_names() == list(LIBRARY_CORRUPTIONS)
    # Codes are fixed across datasets: the first 21 never move, new names come after them.
    assert CORRUPTION_NAMES[:21] == ("none", *LIBRARY_CORRUPTIONS, AIRSIM_CORRUPTION)
    assert CORRUPTION_NAMES[21:] == OWN_CORRUPTIONS
    assert set(PAPER_CORRUPTIONS) <= set(LIBRARY_CORRUPTIONS)


@pytest.mark.parametrize("shape", [SMALL, FULL], ids=["64x80", "240x320"])
@pytest.mark.parametrize("name", LIBRARY_CORRUPTIONS)
def test_every_corruption_runs(name, shape):
    image = _image(shape)
    for severity in ((1, 3, 5) if shape == SMALL else (5,)):
        out = corrupt_image(image, name, severity, np.random.default_rng(severity))
        assert out.dtype == np.uint8 and out.shape == (*shape, 3)


@pytest.mark.parametrize("severity", range(1, 6))
def test_vectorised_glass_blur_equals_the_library_loop(severity):
    image = _image(SMALL, seed=severity)
    loop = compat.corrupt(image, "glass_blur", severity, np.random.RandomState(severity))
    fast = compat.glass_blur(image, severity, np.random.RandomState(severity))
    np.testing.assert_array_equal(fast, loop)


def test_glass_blur_shuffle_by_hand():
    """One pass at d = 1 on 3x3: only (2, 2) is visited; it takes pixel (2 + dy, 2 + dx)."""
    x = np.arange(9).reshape(3, 3, 1)
    state = np.random.RandomState(3)
    dx, dy = np.random.RandomState(3).randint(-1, 1, size=2)
    compat._shuffle_pass(x, 1, state)
    expected = np.arange(9).reshape(3, 3, 1)
    expected[2, 2] = expected[2 + dy, 2 + dx]
    np.testing.assert_array_equal(x, expected)


def test_calls_are_seeded_and_leave_global_state_alone():
    image = _image(SMALL)
    before = np.random.get_state()
    for name in LIBRARY_CORRUPTIONS:
        a = corrupt_image(image, name, 3, np.random.default_rng(7))
        b = corrupt_image(image, name, 3, np.random.default_rng(7))
        np.testing.assert_array_equal(a, b, err_msg=name)
    after = np.random.get_state()
    assert before[0] == after[0] and np.array_equal(before[1], after[1])
    assert before[2:] == after[2:]
    noisy = [corrupt_image(image, "gaussian_noise", 3, np.random.default_rng(s)) for s in (1, 2)]
    assert not np.array_equal(*noisy)


def test_layer_leaves_numpy_skimage_and_sys_modules_as_they_were():
    """In a fresh interpreter: import the stack, then the layer, run all 19, compare."""
    script = textwrap.dedent("""
        import sys, warnings
        import numpy as np, scipy.ndimage, cv2, PIL.Image
        import skimage, skimage.filters, skimage.util, skimage.color
        modules = dict(sys.modules)
        filters = list(warnings.filters)
        state = np.random.get_state()
        had_float_ = hasattr(np, "float_")
        gaussian, random_noise = skimage.filters.gaussian, skimage.util.random_noise
        from simgen import _imagecorruptions_compat as compat
        image = np.random.default_rng(0).integers(0, 256, (64, 80, 3), dtype=np.uint8)
        for name in compat.corruption_names():
            compat.corrupt(image, name, 2, np.random.RandomState(0))
        changed = [k for k, m in modules.items() if sys.modules.get(k) is not m]
        assert not changed, changed
        added = [k for k in sys.modules if k not in modules]
        assert "pkg_resources" not in added, added
        stand_ins = [k for k in added if "simgen stand-in" in (sys.modules[k].__doc__ or "")]
        assert not stand_ins, stand_ins
        assert all(getattr(sys.modules[k], "__file__", None) or k in sys.builtin_module_names
                   for k in added if sys.modules[k] is not None), added
        assert hasattr(np, "float_") == had_float_
        assert skimage.filters.gaussian is gaussian
        assert skimage.util.random_noise is random_noise
        assert sys.modules["numpy"] is np and sys.modules["skimage"] is skimage
        new = np.random.get_state()
        assert new[0] == state[0] and np.array_equal(new[1], state[1]) and new[2:] == state[2:]
        assert warnings.filters == filters
        print("ok", len(added))
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok")


def test_impulse_noise_statistics():
    """The 0.18-style draws give scikit-image's salt-and-pepper: amount flipped, half salt."""
    x = np.full((200, 300, 3), 0.5)
    for amount in (0.03, 0.27):
        with compat_state(np.random.RandomState(0)):
            out = compat._random_noise_legacy(x, mode="s&p", amount=amount)
        flipped = out != 0.5
        assert set(np.unique(out)) <= {0.0, 0.5, 1.0}
        assert abs(flipped.mean() - amount) < 0.01
        assert abs((out[flipped] == 1).mean() - 0.5) < 0.03


@contextlib.contextmanager
def compat_state(state: np.random.RandomState) -> Iterator[None]:
    """Make ``state`` the library's random state inside a ``with`` block."""
    token = compat._STATE.set(state)
    try:
        yield
    finally:
        compat._STATE.reset(token)


def test_image_validation_messages():
    with pytest.raises(ValueError, match="unknown corruption 'fuzz'; valid: gaussian_noise"):
        corrupt_image(_image(SMALL), "fuzz", 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="severity 6: must be 1..5"):
        corrupt_image(_image(SMALL), "snow", 6, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 32x32"):
        corrupt_image(_image((24, 32)), "snow", 1, np.random.default_rng(0))


# ---------------------------------------------------------------------------------------------
# airsim-map


def test_airsim_severity_is_the_kernel_quintile():
    assert [airsim_severity(k) for k in (1, 19, 21, 39, 41, 79, 81, 99)] == [1, 1, 2, 2, 3, 4, 5, 5]


def test_airsim_corruption_blurs_and_adds_noise():
    image = _image(SMALL)
    out = airsim_map_corruption(image, 1, np.random.default_rng(0))
    assert out.dtype == np.uint8 and out.shape == image.shape
    residual = out.astype(float) - image
    assert 3 < residual.std() < 30  # noise of 5..25 grey levels (clipped at 0 and 255)
    blurred = airsim_map_corruption(image, 99, np.random.default_rng(0))
    # A 99-pixel kernel removes the fine texture: neighbouring columns nearly agree.
    assert np.abs(np.diff(blurred.astype(float), axis=1)).mean() < \
        np.abs(np.diff(image.astype(float), axis=1)).mean()


@pytest.mark.parametrize("p", [0.6, 0.3])
def test_airsim_plan_rate_and_at_least_one(p):
    settings = CorruptSettings(mode="airsim-map", p=p, seed=3)
    noisy = np.array([[plan.code > 0 for plan in plan_frame(settings, 0, f, 5)]
                      for f in range(3000)])
    assert noisy.any(axis=1).all()
    # Each camera with probability p, plus one forced where none was drawn: p + (1-p)^5 / 5.
    assert abs(noisy.mean() - (p + (1 - p) ** 5 / 5)) < 0.02
    assert abs(noisy.mean(axis=0) - noisy.mean()).max() < 0.05  # no camera favoured


def test_airsim_mode_end_to_end(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=8, frames_per_shard=4)
    out = tmp_path / "airsim"
    meta = corrupt_dataset(clean, out, CorruptSettings(mode="airsim-map", seed=1))
    assert meta["corruption_mode"] == "airsim-map" and meta["noisy_cameras"] == 5
    for entry in meta["shards"]:
        with h5py.File(out / entry["file"]) as f, h5py.File(clean / entry["file"]) as g:
            noisy, codes, severity = f["noisy"][:], f["corruption"][:], f["severity"][:]
            assert noisy.any(axis=1).all()
            assert (codes[noisy] == CORRUPTION_CODE[AIRSIM_CORRUPTION]).all()
            assert (codes[~noisy] == 0).all() and (severity[~noisy] == 0).all()
            assert ((severity[noisy] >= 1) & (severity[noisy] <= 5)).all()
            changed = (f["rgb"][:] != g["rgb"][:]).any(axis=(2, 3, 4))
            np.testing.assert_array_equal(changed, noisy)


# ---------------------------------------------------------------------------------------------
# Datasets


def test_first_n_perturbs_exactly_the_first_cameras(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=6, frames_per_shard=4, height=64, width=80)
    before = _digest(clean)
    out = tmp_path / "noisy"
    meta = corrupt_dataset(clean, out, CorruptSettings(noisy=2, seed=5))
    assert _digest(clean) == before  # the input's bytes (and mtimes) are unchanged
    clean_meta = json.loads((clean / "dataset.json").read_text())
    assert meta == json.loads((out / "dataset.json").read_text())
    assert meta["noisy_cameras"] == 2 and meta["corruption_mode"] == "first-n"
    assert meta["source"] == str(clean) and meta["frames"] == 6
    for key in ("formation", "seed", "num_cameras", "height", "width", "class_names"):
        assert meta[key] == clean_meta[key]
    assert sorted(p.name for p in out.iterdir()) == ["dataset.json", "shard-00000.h5",
                                                     "shard-00001.h5"]
    for entry, clean_entry in zip(meta["shards"], clean_meta["shards"], strict=True):
        with h5py.File(out / entry["file"]) as f, h5py.File(clean / entry["file"]) as g:
            for name in ("depth", "seg", "pose", "K", "time", "frame"):
                np.testing.assert_array_equal(f[name][:], g[name][:], err_msg=name)
                assert f[name].dtype == g[name].dtype and f[name].chunks == g[name].chunks
            rgb, rgb0 = f["rgb"][:], g["rgb"][:]
            assert f["rgb"].chunks == g["rgb"].chunks and f["rgb"].compression == "gzip"
            assert (rgb[:, :2] != rgb0[:, :2]).any(axis=(2, 3, 4)).all()  # every frame
            np.testing.assert_array_equal(rgb[:, 2:], rgb0[:, 2:])
            noisy = f["noisy"][:]
            assert noisy.dtype == bool and noisy.shape == (entry["frames"], 5)
            np.testing.assert_array_equal(noisy, np.broadcast_to(np.arange(5) < 2, noisy.shape))
            codes, severity = f["corruption"][:], f["severity"][:]
            assert codes.dtype == severity.dtype == np.uint8
            names = json.loads(f.attrs["corruption_names"])
            assert names == list(CORRUPTION_NAMES)
            assert {names[c] for c in codes[:, :2].ravel()} <= set(PAPER_CORRUPTIONS)
            assert (codes[:, 2:] == 0).all() and (severity[:, 2:] == 0).all()
            assert ((severity[:, :2] >= 1) & (severity[:, :2] <= 5)).all()
            assert json.loads(f.attrs["source"]) == {"file": entry["file"],
                                                     "sha256": clean_entry["sha256"]}
            assert f.attrs["noisy_cameras"] == 2 and f.attrs["corruption_mode"] == "first-n"
            assert json.loads(f.attrs["corruption_settings"])["seed"] == 5
            for key, value in g.attrs.items():
                assert f.attrs[key] == value, key
            assert "rgb_clean" not in f
            assert entry["sha256"] == hashlib.sha256((out / entry["file"]).read_bytes()).hexdigest()


def test_keep_clean_fixed_severity_and_names(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=3, frames_per_shard=3, height=64, width=80)
    settings = CorruptSettings(noisy=5, corruptions=("snow", "fog"), severity=4, keep_clean=True)
    corrupt_dataset(clean, tmp_path / "out", settings)
    with h5py.File(tmp_path / "out/shard-00000.h5") as f, \
            h5py.File(clean / "shard-00000.h5") as g:
        np.testing.assert_array_equal(f["rgb_clean"][:], g["rgb"][:])
        assert (f["severity"][:] == 4).all()
        assert set(f["corruption"][:].ravel()) <= {CORRUPTION_CODE["snow"], CORRUPTION_CODE["fog"]}
        assert f["noisy"][:].all()


def test_recorded_array_hashes_are_the_copys_bytes(synthetic_dataset, tmp_path, instance_render):
    """dataset.json's ``arrays`` of a corrupted copy (the kept datasets' hashed while the
    input checks read them, the rest read back) are what a full re-read of each shard gives."""
    from simgen.core.shards import shard_array_sha256s

    synthetic = synthetic_dataset(frames=4, frames_per_shard=2, height=64, width=80)
    for clean, keep in ((synthetic, True), (instance_render, False)):
        out = tmp_path / f"copy-{keep}"
        corrupt_dataset(clean, out, CorruptSettings(noisy=2, keep_clean=keep))
        meta = json.loads((out / "dataset.json").read_text())
        for entry in meta["shards"]:
            assert entry["arrays"] == shard_array_sha256s(out / entry["file"])
        assert "seg" in entry["arrays"] and ("rgb_clean" in entry["arrays"]) == keep


def test_noisy_zero_copies_the_images(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=2, frames_per_shard=2)
    corrupt_dataset(clean, tmp_path / "zero", CorruptSettings(noisy=0))
    with h5py.File(tmp_path / "zero/shard-00000.h5") as f, \
            h5py.File(clean / "shard-00000.h5") as g:
        np.testing.assert_array_equal(f["rgb"][:], g["rgb"][:])
        assert not f["noisy"][:].any() and not f["corruption"][:].any()


def test_same_seed_same_output_for_one_and_two_workers(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=6, frames_per_shard=3, height=64, width=80)
    # every corruption: the library's, and simgen's own (depth-aware, sensor, failures)
    settings = CorruptSettings(noisy=2, seed=11, corruptions=ALL_CORRUPTIONS)
    one = corrupt_dataset(clean, tmp_path / "one", settings, workers=1)
    two = corrupt_dataset(clean, tmp_path / "two", settings, workers=2)
    other = corrupt_dataset(clean, tmp_path / "other", CorruptSettings(
        noisy=2, seed=12, corruptions=ALL_CORRUPTIONS))
    for a, b, c in zip(one["shards"], two["shards"], other["shards"], strict=True):
        with h5py.File(tmp_path / "one" / a["file"]) as f, \
                h5py.File(tmp_path / "two" / b["file"]) as g, \
                h5py.File(tmp_path / "other" / c["file"]) as h:
            for name in ("rgb", "noisy", "corruption", "severity", "available"):
                np.testing.assert_array_equal(f[name][:], g[name][:], err_msg=name)
            assert not np.array_equal(f["rgb"][:], h["rgb"][:])
        assert a["sha256"] == b["sha256"]  # bit-identical shards


def test_interrupt_removes_partial_output(synthetic_dataset, tmp_path, monkeypatch):
    import simgen.corrupt.dataset as corrupt_module

    clean = synthetic_dataset(frames=4, frames_per_shard=2, height=64, width=80)
    calls = []

    def interrupted(image, plan):
        calls.append(plan)
        if len(calls) > 4:  # inside the second shard, the first already renamed
            raise KeyboardInterrupt
        return image

    monkeypatch.setattr(corrupt_module, "apply_plan", interrupted)
    before = _digest(clean)
    with pytest.raises(KeyboardInterrupt):
        corrupt_dataset(clean, tmp_path / "new/out", CorruptSettings(noisy=2))
    # the finished first shard stays (for --resume), the partial second one is gone
    assert [p.name for p in (tmp_path / "new/out").iterdir()] == ["shard-00000.h5"]
    existing = tmp_path / "existing"
    existing.mkdir()
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        corrupt_dataset(clean, existing, CorruptSettings(noisy=2))
    assert [p.name for p in existing.iterdir()] == ["shard-00000.h5"]  # no partials, no json
    assert _digest(clean) == before


def test_force_replaces_an_existing_output(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=4, frames_per_shard=2, height=64, width=80)
    out = tmp_path / "out"
    corrupt_dataset(clean, out, CorruptSettings(noisy=1, seed=0))
    (out / "shard-00007.h5").write_bytes(b"stale")
    with pytest.raises(UsageError, match="already holds a dataset; add --force to overwrite it"):
        corrupt_dataset(clean, out, CorruptSettings(noisy=2, seed=0))
    meta = corrupt_dataset(clean, out, CorruptSettings(noisy=2, seed=0), force=True)
    assert meta["noisy_cameras"] == 2
    assert sorted(p.name for p in out.iterdir()) == ["dataset.json", "shard-00000.h5",
                                                     "shard-00001.h5"]


# ---------------------------------------------------------------------------------------------
# Command line


def test_cli_default_input_and_output(synthetic_dataset, tmp_path, monkeypatch, capsys):
    synthetic_dataset("data/circle", frames=2, frames_per_shard=2, height=64, width=80)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["corrupt", "--noisy", "2"]) == 0
    out = capsys.readouterr().out
    assert "using data/circle" in out and "wrote data/circle-noisy2" in out
    assert json.loads(Path("data/circle-noisy2/dataset.json").read_text())["noisy_cameras"] == 2
    # The corrupted dataset is not a candidate for the default input.
    assert cli.main(["corrupt", "--noisy", "1"]) == 0
    assert "using data/circle " in capsys.readouterr().out


def test_cli_list(capsys):
    assert cli.main(["corrupt", "--list"]) == 0
    out = capsys.readouterr().out
    for name in LIBRARY_CORRUPTIONS:
        assert name in out
    assert "glass_blur" in out and "s per" in out and "identical output" in out


def _bad(args: list[str], capsys, match: str) -> None:
    assert cli.main(["corrupt", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("simgen corrupt: error: "), err
    assert match in err, err


def test_cli_bad_input(synthetic_dataset, tmp_path, monkeypatch, capsys):
    clean = synthetic_dataset(frames=2, frames_per_shard=2, height=64, width=80)
    small = synthetic_dataset("small", frames=2, frames_per_shard=2)
    before = _digest(tmp_path)
    d = str(clean)
    cases = [
        (["--noisy", "-1"], "--noisy -1: must be at least 0"),
        (["--noisy", "6"], "--noisy 6: must be 0..5 (the dataset has 5 cameras)"),
        (["--noisy", "2", "--corruptions", "snow,fuzz"], "unknown corruption 'fuzz'; valid: "
         "gaussian_noise, shot_noise"),
        (["--noisy", "2", "--severity", "0"], "--severity 0: must be 1..5 or 'random'"),
        (["--noisy", "2", "--severity", "6"], "--severity 6: must be 1..5"),
        (["--noisy", "2", "--severity", "high"], "--severity 'high': must be 1..5"),
        (["--noisy", "2", "--out", d], "is the input dataset"),
        (["--noisy", "2", "--p", "0.5"], "--p 0.5: applies to --mode airsim-map only"),
        (["--mode", "airsim-map", "--noisy", "0"], "must be at least 1 in airsim-map mode"),
        (["--mode", "airsim-map", "--p", "1.5"], "--p 1.5: must be in (0, 1]"),
        ([], "--noisy N is required"),
        (["--noisy", "2", "--workers", "0"], "--workers 0: must be an integer in 1..256"),
        (["--noisy", "2", "--workers", "1000000000"], "--workers 1000000000: must be"),
        (["--noisy", "1000000000"], "--noisy 1000000000: must be an integer in 0..64"),
        (["--noisy", "2", "--seed", "4294967296"], "--seed 4294967296: must be an integer"),
        (["--mode", "airsim-map", "--p", "nan"], "--p nan: must be in (0, 1]"),
        (["--mode", "airsim-map", "--p", "inf"], "--p inf: must be in (0, 1]"),
    ]
    for args, match in cases:
        _bad([d, *args, "--out", str(tmp_path / "x")] if "--out" not in args else [d, *args],
             capsys, match)
    _bad([str(small), "--noisy", "1"], capsys, "images are 24x32; imagecorruptions needs")
    _bad([str(tmp_path / "nowhere"), "--noisy", "1"], capsys, "no such dataset directory")
    (tmp_path / "empty").mkdir()
    _bad([str(tmp_path / "empty"), "--noisy", "1"], capsys, "missing dataset.json")
    assert _digest(tmp_path) == before  # nothing written, inputs untouched
    assert not (tmp_path / "x").exists() and not (tmp_path / "clean-noisy2").exists()
    # An existing output without --force.
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken/dataset.json").write_text("{}")
    _bad([d, "--noisy", "2", "--out", str(tmp_path / "taken")], capsys,
         "already holds a dataset; add --force to overwrite it")
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["dataset.json"]
    # No DIR and nothing under ./data.
    monkeypatch.chdir(tmp_path / "empty")
    _bad(["--noisy", "2"], capsys, "make one with: simgen render --formation circle")
    assert not (tmp_path / "empty/data").exists()


def test_cli_rejects_a_shard_missing_datasets(synthetic_dataset, tmp_path, capsys):
    clean = synthetic_dataset(frames=2, frames_per_shard=2, height=64, width=80)
    broken = tmp_path / "broken"
    broken.mkdir()
    with h5py.File(clean / "shard-00000.h5") as g, h5py.File(broken / "shard-00000.h5", "w") as f:
        for name in ("rgb", "pose", "K", "time", "frame"):
            g.copy(g[name], f, name)
    meta = json.loads((clean / "dataset.json").read_text())
    meta["shards"][0]["sha256"] = hashlib.sha256(
        (broken / "shard-00000.h5").read_bytes()).hexdigest()
    (broken / "dataset.json").write_text(json.dumps(meta))
    _bad([str(broken), "--noisy", "1"], capsys, "not a simgen shard: missing depth, seg")
    assert not (tmp_path / "broken-noisy1").exists()


@pytest.mark.parametrize("name", compat.corruption_names())
def test_draws_nothing_is_exactly_the_corruptions_without_randomness(name):
    # A corruption listed as drawing nothing runs without any random state and gives what it
    # gives with a seeded one; every other corruption fails without one, so the list is exact.
    image = _image((64, 80))
    if name in compat.DRAWS_NOTHING:
        out = compat.corrupt(image, name, 3, compat.NO_RANDOMNESS)
        np.testing.assert_array_equal(out, compat.corrupt(image, name, 3,
                                                          np.random.RandomState(7)))
        a = corrupt_image(image, name, 3, np.random.default_rng(1))
        np.testing.assert_array_equal(a, corrupt_image(image, name, 3, np.random.default_rng(2)))
        np.testing.assert_array_equal(a, out)
    else:
        call = compat.glass_blur if name == "glass_blur" else \
            (lambda *a: compat.corrupt(image, name, *a[1:]))
        with pytest.raises(RuntimeError, match="drew np.random"):
            call(image, 3, compat.NO_RANDOMNESS)


def test_the_remake_command_makes_the_same_settings():
    """``corrupt_command`` (what verify prints for a corrupted dataset) parses back, through
    ``simgen corrupt``'s own flags, into the settings it was made from."""
    import argparse
    import shlex

    from simgen.corrupt.cli import add_arguments, settings_from_args
    from simgen.corrupt.settings import corrupt_command

    for settings in (CorruptSettings(noisy=2, corruptions=("snow", "fog_3d"), severity=3,
                                     seed=7, keep_clean=True),
                     CorruptSettings(mode="airsim-map", noisy=3, p=0.4, seed=1)):
        command = corrupt_command(settings.to_json(), "data/circle", "data/out")
        parser = argparse.ArgumentParser()
        add_arguments(parser)
        args = parser.parse_args(shlex.split(command)[2:])
        assert args.dir == "data/circle" and args.out == "data/out" and args.force
        assert settings_from_args(args) == settings
