"""Preview pictures: size and content for clean and corrupted shards, GIFs, overwriting."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from PIL import Image

from simgen.cli import main as cli_main
from simgen.core.conventions import CLASS_NAMES
from simgen.core.files import write_json_atomic
from simgen.core.palette import PALETTE, colorize_seg
from simgen.core.shards import read_dataset_json, sha256_file, write_attrs
from simgen.preview import (
    _clean_source,
    locate_frame,
    preview_frame,
    preview_size,
    read_frame,
)

H, W = 24, 32
NAMES = ["none", "gaussian_noise", "motion_blur"]


def corrupt_copy(clean, out, keep_clean: bool):
    """A stand-in for ``simgen corrupt``: cameras 0 and 1 perturbed, in a new directory."""
    shutil.copytree(clean, out)
    meta = read_dataset_json(out)
    for s in meta["shards"]:
        path = out / s["file"]
        with h5py.File(path, "a") as f:
            frames, n = f["pose"].shape[:2]
            noisy = np.zeros((frames, n), bool)
            noisy[:, :2] = True
            if keep_clean:
                f.create_dataset("rgb_clean", data=f["rgb"][()])
            f["rgb"][:, :2] = 255 - f["rgb"][:, :2]
            f.create_dataset("noisy", data=noisy)
            kind = np.where(noisy, [1, 2, 0, 0, 0][:n], 0).astype(np.uint8)
            f.create_dataset("corruption", data=kind)
            f.create_dataset("severity", data=np.where(noisy, 3, 0).astype(np.uint8))
            write_attrs(f, {"corruption_names": NAMES, "noisy_cameras": 2,
                            "corruption_mode": "first-n",
                            "source": {"file": s["file"], "sha256": s["sha256"]}})
        s["sha256"] = sha256_file(path)
    meta.update(noisy_cameras=2, corruption_mode="first-n", source=str(clean))
    write_json_atomic(out / "dataset.json", meta)
    return out


def test_palette_has_one_colour_per_class():
    assert PALETTE.shape == (len(CLASS_NAMES), 3) and PALETTE.dtype == np.uint8
    assert len({tuple(c) for c in PALETTE}) == len(CLASS_NAMES)  # all distinct
    seg = np.array([[0, 4], [10, 200]], np.uint8)
    rgb = colorize_seg(seg)
    assert rgb.shape == (2, 2, 3) and (rgb[0, 1] == PALETTE[4]).all()


def test_preview_of_clean_shard_has_expected_size(synthetic_dataset, tmp_path):
    data = synthetic_dataset(height=H, width=W)
    out = preview_frame(data / "shard-00000.h5", 1, tmp_path / "p.png")
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == preview_size(5, H, W, with_clean=False)


@pytest.mark.parametrize("keep_clean", [True, False])
def test_preview_of_corrupted_shard_shows_clean_beside(synthetic_dataset, tmp_path, keep_clean):
    clean = synthetic_dataset(height=H, width=W)
    noisy = corrupt_copy(clean, tmp_path / "noisy2", keep_clean)
    shard = noisy / "shard-00000.h5"
    with h5py.File(shard, "r") as f:
        clean_file = None if keep_clean else h5py.File(_clean_source(shard, f), "r")
        view = read_frame(f, shard, 0, clean_file)
    with h5py.File(clean / "shard-00000.h5", "r") as f:
        np.testing.assert_array_equal(view.clean, f["rgb"][0])
    assert view.labels[0] == "cam 0: gaussian_noise s3"
    assert view.labels[1] == "cam 1: motion_blur s3"
    assert "not perturbed" in view.labels[2]
    out = preview_frame(shard, 0, tmp_path / "p.png")
    with Image.open(out) as im:
        assert im.size == preview_size(5, H, W, with_clean=True)
    assert preview_size(5, H, W, True)[0] > preview_size(5, H, W, False)[0]


def test_cli_frame_counts_over_the_dataset(synthetic_dataset, tmp_path, capsys):
    data = synthetic_dataset(frames=4, frames_per_shard=2)
    assert locate_frame(data, 3) == (data / "shard-00001.h5", 1)
    assert locate_frame(data / "shard-00001.h5", 1) == (data / "shard-00001.h5", 1)
    out = tmp_path / "p.png"
    assert cli_main(["preview", str(data), "--frame", "3", "--out", str(out)]) == 0
    assert "shard-00001.h5" in capsys.readouterr().out and out.is_file()
    assert cli_main(["preview", str(data), "--frame", "4", "--out", str(out)]) == 2
    assert "--frame 4 is outside 0..3" in capsys.readouterr().err


def test_gif_has_every_frame_of_the_shard(synthetic_dataset, tmp_path):
    data = synthetic_dataset(frames=3, frames_per_shard=3)
    out = tmp_path / "p.gif"
    assert cli_main(["preview", str(data), "--gif", "--out", str(out)]) == 0
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 3
        assert im.size == preview_size(5, 24, 32, with_clean=False)


def test_rerun_replaces_own_preview_but_not_other_files(synthetic_dataset, tmp_path, capsys):
    data = synthetic_dataset()
    out = tmp_path / "preview.png"
    argv = ["preview", str(data), "--out", str(out)]
    assert cli_main(argv) == 0 and cli_main(argv) == 0  # its own earlier output
    other = tmp_path / "photo.png"
    Image.new("RGB", (4, 4)).save(other)
    assert cli_main(["preview", str(data), "--out", str(other)]) == 2
    err = capsys.readouterr().err
    assert "was not written by simgen preview" in err and "--force" in err
    assert Image.open(other).size == (4, 4)
    assert cli_main(["preview", str(data), "--out", str(other), "--force"]) == 0
    assert Image.open(other).size != (4, 4)
    assert not list(tmp_path.glob(".*.partial"))


def test_not_a_dataset_is_exit_2(tmp_path, capsys):
    assert cli_main(["preview", str(tmp_path)]) == 2
    assert "not a simgen dataset" in capsys.readouterr().err


def test_the_title_names_a_shards_lens(synthetic_dataset, tmp_path):
    """A shard drawn through a lens says so in the picture's title, with its coefficients;
    a pinhole shard's title names none."""
    import h5py

    from simgen.core.lens import Lens
    from simgen.preview import read_frame

    lens = Lens("brown-conrady", (-0.2, 0.04, 0.0005, -0.0004, 0.0))
    lensed = synthetic_dataset("lens", height=H, width=W, lens=lens)
    plain = synthetic_dataset("plain", height=H, width=W)
    with h5py.File(lensed / "shard-00000.h5") as f:
        title = read_frame(f, lensed / "shard-00000.h5", 1, None).title
    assert title.endswith("formation circle\nbrown-conrady lens k1 k2 p1 p2 k3 = -0.2 0.04 "
                          "0.0005 -0.0004 0 (distorted images)")
    with h5py.File(plain / "shard-00000.h5") as f:
        assert read_frame(f, plain / "shard-00000.h5", 1, None).title.endswith(
            "formation circle")
    out = preview_frame(lensed / "shard-00000.h5", 1, tmp_path / "lens.png")
    with Image.open(out) as im:
        assert im.size == preview_size(5, H, W, with_clean=False)
