"""Tests of simgen.corrupt.failures: blackout, frozen, occlusion, dropout and ``available``."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.checks.audit import inspect as inspect_dataset
from simgen.corrupt import (
    CORRUPTION_CODE,
    FAILURES,
    CorruptSettings,
    corrupt_dataset,
    corrupt_image,
    failures,
)

H, W = 64, 80


def _image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(60, 200, size=(H, W, 3), dtype=np.uint8)


def test_blackout_is_black_at_every_severity():
    for severity in range(1, 6):
        out = corrupt_image(_image(), "blackout", severity, np.random.default_rng(0))
        assert out.dtype == np.uint8 and out.shape == (H, W, 3) and not out.any()


def test_frozen_source_frames():
    assert [failures.frozen_source(20, s) for s in range(1, 6)] == [19, 18, 16, 12, 4]
    assert failures.frozen_source(3, 3) == 0 and failures.frozen_source(0, 1) == 0


def test_frozen_needs_the_past_image():
    with pytest.raises(ValueError, match="frozen needs the past image"):
        corrupt_image(_image(), "frozen", 2, np.random.default_rng(0))


@pytest.mark.parametrize("kind", failures.OCCLUDERS)
def test_occlusion_covers_about_its_share(kind, monkeypatch):
    image = _image(1)
    shares = []
    for severity in range(1, 6):
        rng = np.random.default_rng(severity)
        monkeypatch.setattr(failures, "OCCLUDERS", (kind,))
        out = failures.occlusion(image, severity, rng)
        changed = (np.abs(out.astype(int) - image).max(axis=-1) > 12).mean()
        target = failures.OCCLUDED_SHARE[severity - 1]
        assert 0.4 * target < changed < 1.8 * target + 0.02, (kind, severity, changed)
        shares.append(changed)
    assert shares[-1] > shares[0]


def test_occlusion_is_seeded():
    a = corrupt_image(_image(), "occlusion", 4, np.random.default_rng(5))
    b = corrupt_image(_image(), "occlusion", 4, np.random.default_rng(5))
    c = corrupt_image(_image(), "occlusion", 4, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_failures_on_a_dataset(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=8, frames_per_shard=4, height=48, width=64)
    settings = CorruptSettings(noisy=2, seed=3, corruptions=FAILURES)
    meta = corrupt_dataset(clean, tmp_path / "out", settings)
    seen = set()
    for entry in meta["shards"]:
        with h5py.File(tmp_path / "out" / entry["file"]) as f, \
                h5py.File(clean / entry["file"]) as g:
            codes, severity, available = f["corruption"][:], f["severity"][:], f["available"][:]
            rgb, rgb0 = f["rgb"][:], g["rgb"][:]
            assert available.dtype == bool and available.shape == codes.shape
            assert available[:, 2:].all()
            for local in range(codes.shape[0]):
                for camera in range(2):
                    name = [n for n, c in CORRUPTION_CODE.items() if c == codes[local, camera]][0]
                    seen.add(name)
                    out = rgb[local, camera]
                    assert available[local, camera] == (name != "dropout")
                    if name in ("blackout", "dropout"):
                        assert not out.any()
                    elif name == "frozen":
                        src = failures.frozen_source(local, int(severity[local, camera]))
                        np.testing.assert_array_equal(out, rgb0[src, camera])
    assert seen == set(FAILURES)
    # simgen info accepts the shards, available included
    report = inspect_dataset(tmp_path / "out")
    assert not report.problems, report.problems


def test_info_flags_an_inconsistent_available(synthetic_dataset, tmp_path):
    clean = synthetic_dataset(frames=4, frames_per_shard=4, height=48, width=64)
    out = tmp_path / "out"
    meta = corrupt_dataset(clean, out, CorruptSettings(noisy=1, corruptions=("blackout",)))
    path = out / meta["shards"][0]["file"]
    with h5py.File(path, "r+") as f:
        a = f["available"][:]
        a[:, 3] = False  # a clean camera marked unavailable
        f["available"][...] = a
    from simgen.core.shards import sha256_file

    meta["shards"][0]["sha256"] = sha256_file(path)
    (out / "dataset.json").write_text(json.dumps(meta))
    problems = "\n".join(map(str, inspect_dataset(out).problems))
    assert "available" in problems and "not flagged noisy" in problems


def test_cli_family_words_and_list(synthetic_dataset, tmp_path, capsys):
    clean = synthetic_dataset(frames=2, frames_per_shard=2, height=48, width=64)
    assert cli.main(["corrupt", str(clean), "--noisy", "1", "--corruptions", "failures,3d",
                     "--out", str(tmp_path / "o")]) == 0
    capsys.readouterr()
    settings = json.loads((tmp_path / "o/dataset.json").read_text())["corruption"]
    assert settings["corruptions"][:4] == list(FAILURES)
    assert cli.main(["corrupt", "--list"]) == 0
    out = capsys.readouterr().out
    for word in ("camera failures", "depth-aware", "sensor", "dropout", "fog_3d", "iso_noise"):
        assert word in out
    assert cli.main(["corrupt", str(clean), "--noisy", "1", "--corruptions", "fog3d",
                     "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown corruption 'fog3d'; valid:" in err and "fog_3d" in err


def test_preview_labels_name_failures(synthetic_dataset, tmp_path):
    from simgen.preview import _labels

    clean = synthetic_dataset(frames=4, frames_per_shard=4, height=48, width=64)
    corrupt_dataset(clean, tmp_path / "out", CorruptSettings(noisy=1, corruptions=("dropout",),
                                                             severity=2))
    with h5py.File(tmp_path / "out/shard-00000.h5") as f:
        labels = _labels(f, 0, 5)
    assert labels[0] == "cam 0: dropout s2, sent nothing"
    assert labels[1] == "cam 1 rgb (not perturbed)"
