"""simgen export hf: the folder loaded back with datasets.load_dataset, bit for bit."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.selection import split_shards
from simgen.core.shards import BoxTable, read_dataset_json

datasets = pytest.importorskip("datasets")

#: The per-frame datasets the export carries, and the per-dataset K.
PER_FRAME = ("rgb", "depth", "seg", "pose", "time", "frame", "noisy", "corruption", "severity",
             "instance")


def shard_arrays(directory: Path) -> dict[str, dict[str, np.ndarray]]:
    """shard file -> its datasets (those the export carries) and K."""
    out = {}
    for s in read_dataset_json(directory)["shards"]:
        with h5py.File(directory / s["file"], "r") as f:
            out[s["file"]] = {n: f[n][()] for n in (*PER_FRAME, "K") if n in f}
    return out


def export(*argv: str) -> int:
    return cli.main(["export", "hf", *argv, "--no-progress", "--quiet"])


def exact(a, b) -> None:
    """Equal values and dtype (b's), bit for bit."""
    b = np.asarray(b)
    a = np.asarray(a, dtype=b.dtype)
    assert a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def test_rows_round_trip_is_exact_through_both_loaders(synthetic_dataset, tmp_path):
    clean = synthetic_dataset("clean", frames=10, frames_per_shard=2, height=32, width=40)
    src = tmp_path / "noisy"
    assert cli.main(["corrupt", str(clean), "--noisy", "2", "--out", str(src),
                     "--corruptions", "gaussian_noise,fog", "--no-progress"]) == 0
    out = tmp_path / "noisy-hf"
    assert export(str(src), "--out", str(out)) == 0
    shards = shard_arrays(src)
    split = split_shards(5, 0.2, 0.2)  # the trainer's default fractions
    names = sorted(shards)
    expected = {"train": [names[i] for i in split["train"]],
                "validation": [names[i] for i in split["val"]],
                "test": [names[i] for i in split["test"]]}
    by_dir = datasets.load_dataset("parquet", data_dir=str(out / "data"))
    by_card = datasets.load_dataset(str(out))
    for loaded in (by_dir, by_card):
        assert set(loaded) == set(expected)
        for hf_split, files in expected.items():
            ds = loaded[hf_split]
            assert ds.num_rows == 2 * len(files)
            assert ds.features["seg_classes"].feature.feature.names[4] == "container"
            assert "gaussian_noise" in ds.features["corruption"].feature.names
            for row in ds:
                a = shards[row["shard"]]
                k = row["index"]
                for c in range(5):
                    exact(row["rgb"][c], a["rgb"][k, c])  # PIL image back to uint8
                exact(row["depth"], a["depth"][k])
                exact(row["seg"], a["seg"][k])
                exact(row["pose"], a["pose"][k])
                exact(row["K"], a["K"])
                exact(row["time"], a["time"][k])
                exact(row["frame"], a["frame"][k])
                exact(row["noisy"], a["noisy"][k])
                exact(row["corruption"], a["corruption"][k])
                exact(row["severity"], a["severity"][k])
                assert row["seg_classes"][0] == np.unique(a["seg"][k, 0]).tolist()
    card = (out / "README.md").read_text()
    assert card.startswith("---\nconfigs:")
    for text in ("formation: circle", "seed: 0", "| 4 | container |", "simgen corrupt",
                 "load_dataset", "MuJoCo"):
        assert text in card, text


def test_cameras_rows_with_instances_and_boxes(instance_render, tmp_path):
    out = tmp_path / "inst-hf"
    assert export(str(instance_render), "--out", str(out), "--frames-as", "cameras",
                  "--split", "train") == 0
    ds = datasets.load_dataset(str(out), split="train")
    shard = instance_render / read_dataset_json(instance_render)["shards"][0]["file"]
    with h5py.File(shard, "r") as f:
        table, instance, rgb, depth = BoxTable.read(f), f["instance"][()], f["rgb"][()], \
            f["depth"][()]
        classes = f["object_class"][()]
    assert ds.num_rows == 2 * 5
    assert ds.features["objects"].feature["category"].names[6] == "crane"
    for row in ds:
        k, c = row["index"], row["camera"]
        exact(row["rgb"], rgb[k, c])
        exact(row["depth"], depth[k, c])
        exact(row["instance"], instance[k, c])
        rows = table.rows(k, c)
        assert [o["object_id"] for o in row["objects"]] == table.ids[rows].tolist()
        exact([o["bbox"] for o in row["objects"]], table.xyxy[rows])
        assert {o["category"] for o in row["objects"]} <= set(classes.tolist())
    assert ds.features["depth"].dtype == "float32"


def test_refusals_leave_nothing(synthetic_dataset, tmp_path, capsys, monkeypatch):
    src = synthetic_dataset("clean", frames=4, frames_per_shard=2)
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "notes.txt").write_text("mine")
    one = synthetic_dataset("one", frames=2, frames_per_shard=2)
    bad = synthetic_dataset("bad", frames=4, frames_per_shard=2)
    shard = bad / "shard-00001.h5"
    shard.write_bytes(shard.read_bytes()[:4096])  # truncated
    cases = [
        ([str(src), "--out", str(taken)], "already holds files; add --force"),
        ([str(src), "--out", str(taken), "--force"], "not a simgen export hf"),
        ([str(src), "--out", str(src / "hf")], "overlaps the dataset"),
        ([str(src), "--out", str(tmp_path / "a"), "--split", "a b"], "--split 'a b'"),
        ([str(one), "--out", str(tmp_path / "a")], "cannot be split"),
        ([str(bad), "--out", str(tmp_path / "a")], "shard-00001.h5"),
        ([str(tmp_path / "none"), "--out", str(tmp_path / "a")], "not a dataset directory"),
    ]
    for argv, message in cases:
        assert export(*argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
    assert (taken / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "clean", "one", "taken"]

    import simgen.export_hf as hf

    real = hf._frame_examples
    seen = []

    def ctrl_c_late(*args, **kwargs):  # Ctrl-C after a frame is written
        seen.append(1)
        if len(seen) > 1:
            raise KeyboardInterrupt
        yield from real(*args, **kwargs)

    monkeypatch.setattr(hf, "_frame_examples", ctrl_c_late)
    assert export(str(src), "--out", str(tmp_path / "half"), "--split", "train") == 130
    assert "partial files were removed" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "clean", "one", "taken"]
    monkeypatch.undo()

    monkeypatch.setitem(sys.modules, "datasets", None)  # as if datasets were not installed
    assert export(str(src), "--out", str(tmp_path / "a")) == 2
    err = capsys.readouterr().err.strip()
    assert "pip install 'simgen[hf]'" in err and len(err.splitlines()) == 1


def test_force_replaces_an_earlier_export(synthetic_dataset, tmp_path, capsys):
    src = synthetic_dataset("clean", frames=4, frames_per_shard=2)
    out = tmp_path / "hf"
    assert export(str(src), "--out", str(out), "--split", "train", "--frames", "0:2") == 0
    assert cli.main(["export", "hf", str(src), "--out", str(out), "--split", "test", "--force",
                     "--json", "--no-progress"]) == 0
    assert '"splits": {"test": 4}' in capsys.readouterr().out
    assert sorted(p.name for p in (out / "data").iterdir()) == [
        "test-00000-of-00002.parquet", "test-00001-of-00002.parquet"]
    assert datasets.load_dataset(str(out), split="test").num_rows == 4


def test_split_rule_is_the_trainers():
    data = pytest.importorskip("train.data")
    for shards in range(2, 12):
        for val, test in ((0.2, 0.2), (0.1, 0.3), (0.0, 0.25)):
            assert split_shards(shards, val, test) == data.split_shards(shards, val, test)


@pytest.mark.parametrize("frames_as", ["rows", "cameras"])
def test_a_lens_dataset_carries_its_lens_beside_K(synthetic_dataset, tmp_path, frames_as):
    """Columns ``lens`` and ``distortion`` (OpenCV's distCoeffs, float64 exactly) beside K,
    and a card line naming them; a pinhole dataset has neither column."""
    from simgen.core.lens import Lens

    lens = Lens("fisheye", (0.05, -0.01, 0.002, 0.0))
    src = synthetic_dataset("lens", frames=2, frames_per_shard=2, lens=lens)
    out = tmp_path / "lens-hf"
    assert export(str(src), "--out", str(out), "--split", "train", "--frames-as",
                  frames_as) == 0
    ds = datasets.load_dataset(str(out), split="train")
    with h5py.File(src / "shard-00000.h5", "r") as f:
        distortion, K = f["distortion"][()], f["K"][()]
    per_camera = ds.features["distortion"]
    if frames_as == "rows":  # a list over the cameras of each camera's list
        per_camera = per_camera.feature
    assert per_camera.length == 4 and per_camera.feature.dtype == "float64"
    for row in ds:
        if frames_as == "rows":
            assert row["lens"] == ["fisheye"] * 5
            exact(row["distortion"], distortion)
            exact(row["K"], K)
        else:
            assert row["lens"] == "fisheye"
            exact(row["distortion"], distortion[row["camera"]])
            exact(row["K"], K[row["camera"]])
    card = (out / "README.md").read_text()
    assert "- lens: fisheye (k1 = 0.05, k2 = -0.01, k3 = 0.002, k4 = 0.0;" in card
    plain = synthetic_dataset("plain", frames=2, frames_per_shard=2)
    assert export(str(plain), "--out", str(tmp_path / "plain-hf"), "--split", "train") == 0
    ds = datasets.load_dataset(str(tmp_path / "plain-hf"), split="train")
    assert "lens" not in ds.features and "distortion" not in ds.features
    assert "- lens:" not in (tmp_path / "plain-hf" / "README.md").read_text()
