"""simgen view: the .rrd read back with Rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from simgen import cli
from simgen.core.shards import BoxTable, read_dataset_json

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """entity path (no leading /) -> its rows (column -> value), static rows first, then by
    frame."""
    out: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).stream():
        table = chunk.to_record_batch().to_pydict()
        names = list(table)
        for r in range(chunk.num_rows):
            out.setdefault(chunk.entity_path.lstrip("/"), []).append(
                {n: table[n][r] for n in names})
    for rows in out.values():
        rows.sort(key=lambda row: row.get("frame", -1) if row.get("frame") is not None else -1)
    return out


def by_frame(rows: list[dict], column: str) -> dict[int, object]:
    """frame -> the value of ``column`` in the rows that have it."""
    return {row["frame"]: row[column] for row in rows
            if row.get(column) is not None and row.get("frame") is not None}


def image(value: list, fmt: list, dtype) -> np.ndarray:
    """A logged image buffer back as an (H, W[, C]) array."""
    f = fmt[0]
    a = np.frombuffer(bytes(value[0]), dtype=dtype)
    return a.reshape(f["height"], f["width"], -1).squeeze(-1) if a.size != f["height"] * \
        f["width"] * 3 else a.reshape(f["height"], f["width"], 3)


def shard_arrays(directory: Path) -> dict[str, np.ndarray]:
    """Every per-frame dataset of a dataset, concatenated over its shards, and K."""
    out: dict[str, list] = {}
    K = None
    for s in read_dataset_json(directory)["shards"]:
        with h5py.File(directory / s["file"], "r") as f:
            K = f["K"][()]
            for name in ("rgb", "depth", "seg", "pose", "frame", "time", "noisy", "severity"):
                if name in f:
                    out.setdefault(name, []).append(f[name][()])
    arrays = {k: np.concatenate(v) for k, v in out.items()}
    arrays["K"] = K
    return arrays


def test_recording_holds_every_camera_with_its_K_pose_and_depth(synthetic_dataset, tmp_path):
    noisy = synthetic_dataset("noisy", frames=4, frames_per_shard=2, noisy_cameras=2)
    clean = synthetic_dataset("clean", frames=4, frames_per_shard=2)
    out = tmp_path / "noisy.rrd"
    assert cli.main(["view", str(noisy), "--compare", str(clean), "--out", str(out),
                     "--no-progress", "--quiet"]) == 0
    rec, ds, ref = read_rrd(out), shard_arrays(noisy), shard_arrays(clean)
    assert ds["K"].shape[0] == 5
    for c in range(5):
        base = f"world/cam{c}/image"
        for name in ("rgb", "depth", "seg", "compare"):
            assert f"{base}/{name}" in rec, f"{base}/{name} missing"
        K = np.array(rec[base][0]["Pinhole:image_from_camera"][0], np.float32).reshape(3, 3).T
        np.testing.assert_array_equal(K, ds["K"][c].astype(np.float32))  # column-major in Rerun
        depth = by_frame(rec[f"{base}/depth"], "DepthImage:buffer")
        fmt = by_frame(rec[f"{base}/depth"], "DepthImage:format")
        assert sorted(depth) == ds["frame"].tolist()
        for k, frame in enumerate(ds["frame"]):
            np.testing.assert_array_equal(image(depth[frame], fmt[frame], np.float32),
                                          ds["depth"][k, c])
            seg = rec[f"{base}/seg"][k]
            np.testing.assert_array_equal(
                image(seg["SegmentationImage:buffer"], seg["SegmentationImage:format"], np.uint8),
                ds["seg"][k, c])
            compare = rec[f"{base}/compare"][k]
            np.testing.assert_array_equal(
                image(compare["Image:buffer"], compare["Image:format"], np.uint8), ref["rgb"][k, c])
        pose = rec[f"world/cam{c}"]
        for k in range(len(ds["frame"])):
            t = np.array(pose[k]["Transform3D:translation"][0], np.float32)
            R = np.array(pose[k]["Transform3D:mat3x3"][0], np.float32).reshape(3, 3).T
            np.testing.assert_array_equal(t, ds["pose"][k, c, :3, 3].astype(np.float32))
            np.testing.assert_array_equal(R, ds["pose"][k, c, :3, :3].astype(np.float32))
        noisy_flag = by_frame(rec[f"status/cam{c}/noisy"], "Scalars:scalars")
        assert [noisy_flag[f][0] for f in ds["frame"]] == [float(x) for x in ds["noisy"][:, c]]
    times = [row["time"] for row in rec["world/cam0/image/depth"]]
    assert [t.total_seconds() for t in times] == pytest.approx(ds["time"].tolist())
    from simgen.core.conventions import CLASS_NAMES
    from simgen.core.palette import PALETTE

    context = next(row["AnnotationContext:context"][0] for row in rec["world"]
                   if row.get("AnnotationContext:context") is not None)
    infos = [c["class_description"]["info"] for c in context]
    assert [i["label"] for i in infos] == list(CLASS_NAMES)
    rgba = [int.from_bytes(bytes([*PALETTE[k], 255]), "big") for k in range(len(CLASS_NAMES))]
    assert [i["color"] for i in infos] == rgba  # the preview's colours


def test_instances_boxes_and_3d_objects(instance_render, tmp_path):
    out = tmp_path / "inst.rrd"
    assert cli.main(["view", str(instance_render), "--out", str(out), "--cameras", "1,3",
                     "--frames", "1:2", "--no-progress", "--quiet"]) == 0
    rec = read_rrd(out)
    assert not any(p.startswith(("world/cam0", "world/cam2", "world/cam4")) for p in rec)
    shard = instance_render / read_dataset_json(instance_render)["shards"][0]["file"]
    with h5py.File(shard, "r") as f:
        table, instance = BoxTable.read(f), f["instance"][1]
        object_box = f["object_box"][1]
    for c in (1, 3):
        rows = rec[f"world/cam{c}/image/instance"]
        logged = [r for r in rows if r.get("SegmentationImage:buffer") is not None]
        assert len(logged) == 1 and logged[0]["frame"] == 1
        np.testing.assert_array_equal(
            image(logged[0]["SegmentationImage:buffer"], logged[0]["SegmentationImage:format"],
                  np.uint16), instance[c])
        boxes = rec[f"world/cam{c}/image/boxes"][0]
        assert len(boxes["Boxes2D:centers"] or []) == len(table.rows(1, c)) > 0
    centres = np.array(rec["world/objects"][0]["Boxes3D:centers"], np.float32)
    np.testing.assert_array_equal(centres, object_box[:, :3])


def test_refusals_write_nothing(synthetic_dataset, tmp_path, capsys, monkeypatch):
    clean = synthetic_dataset("clean", frames=4, frames_per_shard=2)
    small = synthetic_dataset("small", frames=4, height=12, width=16)
    out = tmp_path / "x.rrd"
    out.write_text("mine")
    cases = [
        ([str(clean), "--out", str(out)], "already holds a file; add --force"),
        ([str(clean), "--out", str(tmp_path / "a.rrd"), "--frames", "9:"], "selects no frame"),
        ([str(clean), "--out", str(tmp_path / "a.rrd"), "--frames", "x"], "expected A:B"),
        ([str(clean), "--out", str(tmp_path / "a.rrd"), "--cameras", "7"], "cameras are 0..4"),
        ([str(clean), "--out", str(tmp_path / "a.rrd"), "--compare", str(small)], "height 12"),
        ([str(tmp_path / "none"), "--out", str(tmp_path / "a.rrd")], "no such dataset"),
    ]
    for argv, message in cases:
        assert cli.main(["view", *argv, "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
    assert out.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clean", "small", "x.rrd"]
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed
    assert cli.main(["view", str(clean), "--out", str(tmp_path / "a.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert "pip install 'simgen[view]'" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "a.rrd").exists()


def test_force_replaces_and_default_out(synthetic_dataset, tmp_path, monkeypatch, capsys):
    clean = synthetic_dataset("clean", frames=2, frames_per_shard=2)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["view", str(clean), "--no-progress", "--json"]) == 0
    assert '"out": "clean.rrd"' in capsys.readouterr().out
    assert cli.main(["view", str(clean), "--no-progress", "--force"]) == 0
    assert "world/cam4/image/rgb" in read_rrd(tmp_path / "clean.rrd")
    assert not list(tmp_path.glob(".*partial*"))


def test_spawn_without_a_display_says_how_to_open_it(synthetic_dataset, tmp_path, capsys,
                                                     monkeypatch):
    clean = synthetic_dataset("clean", frames=2, frames_per_shard=2)
    out = tmp_path / "v.rrd"
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("simgen.view.viewer", lambda: "/usr/bin/true")
    assert cli.main(["view", str(clean), "--out", str(out), "--spawn", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no display" in err and f"rerun {out}" in err and len(err.splitlines()) == 1
    assert "world/cam0/image/rgb" in read_rrd(out)  # the recording is written all the same
    monkeypatch.setattr("simgen.view.viewer", lambda: None)
    assert cli.main(["view", str(clean), "--out", str(tmp_path / "w.rrd"), "--spawn"]) == 2
    assert "pip install 'simgen[view]'" in capsys.readouterr().err
    assert not (tmp_path / "w.rrd").exists()


def test_a_lens_rides_beside_the_pinhole(synthetic_dataset, tmp_path):
    """Rerun's Pinhole takes the shard's K as it is (it has no distortion model); the lens,
    its coefficients and a note that the images are distorted sit on the same entity and in
    a text document under it. A pinhole shard has neither."""
    from simgen.core.lens import Lens

    lens = Lens("fisheye", (0.05, -0.01, 0.002, 0.0))
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, lens=lens)
    out = tmp_path / "lens.rrd"
    assert cli.main(["view", str(lensed), "--out", str(out), "--no-progress", "--quiet"]) == 0
    rec, ds = read_rrd(out), shard_arrays(lensed)
    for c in range(5):
        base = f"world/cam{c}/image"
        row = rec[base][0]
        K = np.array(row["Pinhole:image_from_camera"][0], np.float32).reshape(3, 3).T
        np.testing.assert_array_equal(K, ds["K"][c].astype(np.float32))
        values = {name.split(":")[-1]: value for name, value in row.items()
                  if name.split(":")[-1] in ("lens", "distortion", "note")}
        assert values["lens"] == ["fisheye"]
        assert values["distortion"] == pytest.approx(list(lens.distortion))
        assert "images are distorted: a fisheye lens (k1 = 0.05, k2 = -0.01" in values["note"][0]
        text = rec[f"{base}/lens"][0]["TextDocument:text"][0]
        assert text == values["note"][0]
    plain = synthetic_dataset("pinhole", frames=2, frames_per_shard=2)
    assert cli.main(["view", str(plain), "--out", str(tmp_path / "p.rrd"), "--no-progress",
                     "--quiet"]) == 0
    rec = read_rrd(tmp_path / "p.rrd")
    assert "world/cam0/image/lens" not in rec
    assert not any(name.endswith((":lens", ":note")) for name in rec["world/cam0/image"][0])
