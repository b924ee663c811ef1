"""Hostile datasets and careless commands (issue 21): every case against every command that
reads datasets. Each refusal asserts the exit status (1 or 2), a single line on stderr, and that
no byte changed anywhere under the test's folder (the dataset, files outside it that a hostile
shard points to, a sentinel, the checkpoint) and nothing was written.

The datasets are synthetic (tests/conftest.py), with the instance labels of ``simgen render
--instances`` added by hand, so every case runs in a fraction of a second; each command is first
shown to succeed on the pristine dataset, so a refusal is the gate's and not an accident.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import write_synthetic_dataset

from simgen import cli
from simgen.core.conventions import CLASS_INDEX
from simgen.core.schema import FIELD
from simgen.core.shards import COMPRESSION, sha256_file

SIZE = {"frames": 6, "frames_per_shard": 2, "height": 32, "width": 40, "cameras": 3}
TRAIN = ["--model", "baseline", "--task", "both", "--width-mult", "0.35",
         "--decoder-channels", "16,8,8,8,8", "--epochs", "1", "--steps-per-epoch", "1",
         "--batch-size", "1", "--no-progress", "--val-fraction", "0.34", "--test-fraction", "0"]


# ---------------------------------------------------------------------------------------------
# A synthetic dataset with instance labels


def _add_instances(directory: Path) -> None:
    """Give every shard the instance datasets: one object, the container square."""
    container = CLASS_INDEX["container"]
    for shard in sorted(directory.glob("shard-*.h5")):
        with h5py.File(shard, "r+") as f:
            seg = f["seg"][()]  # (F, N, H, W)
            frames, cameras, h, w = seg.shape
            instance = (seg == container).astype(np.uint16) * 7
            f.create_dataset("instance", data=instance, chunks=(1, 1, h, w), **COMPRESSION)
            tables = {"object_id": np.array([7], np.uint16),
                      "object_class": np.array([container], np.uint8),
                      "object_name": np.array([b"container/00007"], "S64"),
                      "object_box": np.tile(np.array([0, 0, 1.3, 4, 4, 2.6, 0], np.float32),
                                            (frames, 1, 1))}
            rows = []
            for k in range(frames):
                for c in range(cameras):
                    v, u = np.nonzero(instance[k, c])
                    if len(u):
                        rows.append((k, c, [u.min(), v.min(), u.max() + 1, v.max() + 1],
                                     len(u)))
            m = len(rows)
            tables.update(
                box_frame=np.array([r[0] for r in rows], np.uint16),
                box_camera=np.array([r[1] for r in rows], np.uint8),
                box_id=np.full(m, 7, np.uint16),
                box_xyxy=np.array([r[2] for r in rows], np.float32).reshape(m, 4),
                box_pixels=np.array([r[3] for r in rows], np.int32),
                box_truncation=np.zeros(m, np.float32),
                box_visibility=np.ones(m, np.float32),
                box_corners=np.zeros((m, 8, 2), np.float32))
            for name, array in tables.items():
                f.create_dataset(name, data=array.astype(FIELD[name].dtype))
            f.attrs["instances"] = True
            f.attrs["thing_classes"] = json.dumps(["container"])
    restamp(directory)


def restamp(directory: Path) -> None:
    """Write the shards' current sha256s into dataset.json: a hostile dataset is consistent."""
    meta = json.loads((directory / "dataset.json").read_text())
    for entry in meta["shards"]:
        path = directory / entry["file"]
        if path.is_file():
            entry["sha256"] = sha256_file(path)
    (directory / "dataset.json").write_text(json.dumps(meta))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    out = write_synthetic_dataset(tmp_path_factory.mktemp("hostile") / "clean", **SIZE)
    _add_instances(out)
    return out


@pytest.fixture(scope="module")
def checkpoint(pristine, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("hostile-run") / "run"
    assert cli.main(["train", "--data", str(pristine), *TRAIN, "--out", str(run)]) == 0
    return run / "best.pt"


@pytest.fixture
def data(pristine, tmp_path) -> Path:
    """A fresh copy of the pristine dataset, the sentinel beside it, an empty output folder."""
    d = tmp_path / "data"
    shutil.copytree(pristine, d)
    (tmp_path / "sentinel.txt").write_text("nothing may change me\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "outside").mkdir()
    return d


def tree_hash(*roots: Path) -> str:
    """sha256 over every name, file content and link target under ``roots`` (no link is
    followed)."""
    digest = hashlib.sha256()
    for root in roots:
        paths = [root] if root.is_file() else sorted(root.rglob("*"))
        for p in paths:
            digest.update(str(p).encode())
            if p.is_symlink():
                digest.update(os.readlink(p).encode())
            elif p.is_file():
                digest.update(p.read_bytes())
    return digest.hexdigest()


# ---------------------------------------------------------------------------------------------
# The commands that read datasets


def _commands(out: Path, ckpt: Path) -> dict[str, Callable[[Path], list[str]]]:
    return {
        "info": lambda d: ["info", str(d)],
        "corrupt": lambda d: ["corrupt", str(d), "--noisy", "1", "--corruptions",
                              "gaussian_noise", "--out", str(out / "noisy")],
        "overlap": lambda d: ["overlap", str(d), "--json", "--plot", str(out / "plot.png")],
        "preview": lambda d: ["preview", str(d), "--out", str(out / "preview.png")],
        "export": lambda d: ["export", "coco", str(d), "--out", str(out / "coco.json"),
                             "--images", str(out / "images"), "--no-progress"],
        "train": lambda d: ["train", "--data", str(d), *TRAIN, "--out", str(out / "run")],
        "evaluate": lambda d: ["evaluate", "--checkpoint", str(ckpt), "--data", str(d),
                               "--json", str(out / "metrics.json"), "--no-progress"],
        "view": lambda d: ["view", str(d), "--out", str(out / "v.rrd"), "--no-progress"],
        "export-hf": lambda d: ["export", "hf", str(d), "--out", str(out / "hf"),
                                "--no-progress", "--quiet"],
    }


READERS = ("info", "corrupt", "overlap", "preview", "export", "train", "evaluate", "view",
           "export-hf")


def run(capsys, argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    status = cli.main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def assert_refused(capsys, tmp_path: Path, ckpt: Path, argv: list[str], *needles: str,
                   info: bool = False) -> str:
    """Run ``argv``: exit 1 or 2, one line on stderr naming ``needles`` (for ``simgen info``:
    an INVALID report or that one line), nothing changed or written."""
    before = tree_hash(tmp_path, ckpt)
    status, out, err = run(capsys, argv)
    assert status in (1, 2), (status, out, err)
    if info and not err:
        assert "INVALID" in out and "valid: every schema check passed" not in out, out
        text = out
    else:
        assert err.endswith("\n") and err.count("\n") == 1, err
        text = err
    for needle in needles:
        assert needle in text, text
    assert "Traceback" not in out + err
    run_folder = tmp_path / "out" / "run"
    if argv[0] == "train" and run_folder.is_dir():
        # Labels are checked as samples are read: a run stopped there keeps its named folder
        # with config.json and run.json, but no checkpoint or metrics.
        assert sorted(p.name for p in run_folder.iterdir()) == ["config.json", "run.json"]
        shutil.rmtree(run_folder)
    assert tree_hash(tmp_path, ckpt) == before, f"bytes changed by {argv}: {err}"
    assert not any((tmp_path / "out").iterdir()), list((tmp_path / "out").iterdir())
    return text


@pytest.mark.parametrize("command", READERS)
def test_every_reader_reads_the_pristine_dataset(data, tmp_path, checkpoint, capsys, command):
    argv = _commands(tmp_path / "out", checkpoint)[command](data)
    status, out, err = run(capsys, argv)
    assert status == 0, err


# ---------------------------------------------------------------------------------------------
# Hostile datasets: mutation(data, outside folder) -> the words the refusal names


def _meta(d: Path) -> dict:
    return json.loads((d / "dataset.json").read_text())


def _write_meta(d: Path, meta) -> None:
    (d / "dataset.json").write_text(json.dumps(meta))


def _edit(**changes):
    def mutate(d: Path, outside: Path) -> None:
        meta = _meta(d)
        meta.update(changes)
        _write_meta(d, meta)
    return mutate


def _entry(i: int, **changes):
    def mutate(d: Path, outside: Path) -> None:
        meta = _meta(d)
        meta["shards"][i].update(changes)
        _write_meta(d, meta)
    return mutate


def _raw(text: str):
    def mutate(d: Path, outside: Path) -> None:
        (d / "dataset.json").write_text(text)
    return mutate


def _bytes(raw: bytes):
    def mutate(d: Path, outside: Path) -> None:
        (d / "dataset.json").write_bytes(raw)
    return mutate


def _dotdot(d: Path, outside: Path) -> None:
    shutil.move(d / "shard-00000.h5", d.parent / "x.h5")
    _entry(0, file="../x.h5")(d, outside)


def _absolute(d: Path, outside: Path) -> None:
    target = outside / "shard-00000.h5"
    shutil.move(d / "shard-00000.h5", target)
    _entry(0, file=str(target))(d, outside)


def _subfolder(d: Path, outside: Path) -> None:
    (d / "a").mkdir()
    shutil.move(d / "shard-00000.h5", d / "a" / "shard-00000.h5")
    _entry(0, file="a/shard-00000.h5")(d, outside)


def _twice(d: Path, outside: Path) -> None:
    meta = _meta(d)
    meta["shards"].append(dict(meta["shards"][0]))
    meta["frames"] += meta["shards"][0]["frames"]
    _write_meta(d, meta)


def _copy_under_two_names(d: Path, outside: Path) -> None:
    """Shard 1 replaced by a copy of shard 0 (dataset.json lists the copy's true sha256)."""
    shutil.copy(d / "shard-00000.h5", d / "shard-00001.h5")
    _entry(1, sha256=_meta(d)["shards"][0]["sha256"])(d, outside)


def _hard_link(d: Path, outside: Path) -> None:
    """Shard 1 a hard link to shard 0, with dataset.json's entries untouched."""
    (d / "shard-00001.h5").unlink()
    os.link(d / "shard-00000.h5", d / "shard-00001.h5")


def _symlink_out(d: Path, outside: Path) -> None:
    target = outside / "shard-00000.h5"
    shutil.move(d / "shard-00000.h5", target)
    (d / "shard-00000.h5").symlink_to(target)


def _deep(d: Path, outside: Path) -> None:
    (d / "dataset.json").write_text("[" * 100_000 + "]" * 100_000)


def _shard(mutate_file: Callable[[h5py.File, Path], None], index: int = 0):
    """Change shard ``index`` in place, then restamp dataset.json's sha256s."""
    def mutate(d: Path, outside: Path) -> None:
        with h5py.File(d / f"shard-{index:05d}.h5", "r+") as f:
            mutate_file(f, outside)
        restamp(d)
    return mutate


def _external_rgb(f: h5py.File, outside: Path) -> None:
    rgb = f["rgb"][()]
    raw = outside / "raw.bin"
    raw.write_bytes(rgb.tobytes())
    del f["rgb"]
    f.create_dataset("rgb", shape=rgb.shape, dtype=rgb.dtype,
                     external=[(str(raw), 0, rgb.nbytes)])


def _virtual_depth(f: h5py.File, outside: Path) -> None:
    depth = f["depth"][()]
    with h5py.File(outside / "depth.h5", "w") as g:
        g.create_dataset("depth", data=depth)
    layout = h5py.VirtualLayout(shape=depth.shape, dtype=depth.dtype)
    layout[...] = h5py.VirtualSource(str(outside / "depth.h5"), "depth", shape=depth.shape)
    del f["depth"]
    f.create_virtual_dataset("depth", layout)


def _external_link(f: h5py.File, outside: Path) -> None:
    K = f["K"][()]
    with h5py.File(outside / "k.h5", "w") as g:
        g.create_dataset("K", data=K)
    del f["K"]
    f["K"] = h5py.ExternalLink(str(outside / "k.h5"), "K")


def _soft_link(f: h5py.File, outside: Path) -> None:
    K = f["K"][()]
    f.create_dataset("K_data", data=K)
    del f["K"]
    f["K"] = h5py.SoftLink("/K_data")


def _billion_boxes(f: h5py.File, outside: Path) -> None:
    for name in ("box_frame", "box_camera", "box_id", "box_xyxy", "box_pixels",
                 "box_truncation", "box_visibility", "box_corners"):
        field = FIELD[name]
        del f[name]
        shape = (10**9, *field.dims[1:])
        f.create_dataset(name, shape=shape, dtype=field.dtype,
                         chunks=(1 << 16, *field.dims[1:]), **COMPRESSION)


def _unallocated_frames(d: Path, outside: Path) -> None:
    """Shard 0 rewritten as 10^8 frames of which nothing is stored."""
    path = d / "shard-00000.h5"
    frames = 10**8
    with h5py.File(path, "r") as src:
        attrs = dict(src.attrs)
        shapes = {n: (src[n].dtype, src[n].shape) for n in src}
    path.unlink()
    with h5py.File(path, "w") as f:
        for name, (dtype, shape) in shapes.items():
            dims = FIELD[name].dims
            new = tuple(frames if dim == "F" else s for dim, s in zip(dims, shape, strict=True))
            chunks = (1, 1, *new[2:]) if FIELD[name].image else None
            kw = {"chunks": chunks, **COMPRESSION} if chunks else {}
            f.create_dataset(name, shape=new, dtype=dtype, **kw)
        f.attrs.update(attrs)
    meta = _meta(d)
    meta["shards"][0]["frames"] = frames
    meta["frames"] = sum(s["frames"] for s in meta["shards"])
    _write_meta(d, meta)
    restamp(d)


def _set(name: str, index, value):
    def change(f: h5py.File, outside: Path) -> None:
        array = f[name][()]
        array[index] = value
        f[name][...] = array
    return change


def _deep_attr(f: h5py.File, outside: Path) -> None:
    f.attrs["class_names"] = "[" * 100_000 + "]" * 100_000


def _object_name(f: h5py.File, outside: Path) -> None:
    f["object_name"][0] = "conteneur/é".encode()


def _every_image(name: str, change: Callable[[np.ndarray], None]):
    """Rewrite image dataset ``name`` of every shard through ``change`` (in place)."""
    def mutate(d: Path, outside: Path) -> None:
        for shard in sorted(d.glob("shard-*.h5")):
            with h5py.File(shard, "r+") as f:
                array = f[name][()]
                change(array)
                del f[name]
                f.create_dataset(name, data=array, chunks=(1, 1, *array.shape[2:]),
                                 **COMPRESSION)
        restamp(d)
    return mutate


def _corner(value):
    def change(array: np.ndarray) -> None:
        array[:, :, :4, :4] = value
    return change


_seg_class_200 = _every_image("seg", _corner(200))
_nan_depth = _every_image("depth", _corner(np.nan))
_negative_depth = _every_image("depth", _corner(-3.0))
_unknown_instance = _every_image("instance", _corner(99))


def _sky_depth(d: Path, outside: Path) -> None:
    """Depth 5 m on every sky pixel (sky is 0 = invalid)."""
    for shard in sorted(d.glob("shard-*.h5")):
        with h5py.File(shard, "r+") as f:
            depth, seg = f["depth"][()], f["seg"][()]
            depth[seg == CLASS_INDEX["sky"]] = 5.0
            seg[:, :, :2, :2] = CLASS_INDEX["sky"]
            depth[:, :, :2, :2] = 5.0
            for name, array in (("depth", depth), ("seg", seg)):
                del f[name]
                f.create_dataset(name, data=array, chunks=(1, 1, *array.shape[2:]),
                                 **COMPRESSION)
    restamp(d)


def _frames_shifted(f: h5py.File, outside: Path) -> None:
    f["frame"][...] = f["frame"][()] + 10


def _unlabelled(f: h5py.File, outside: Path) -> None:
    """Shard 1 without its instance labels: the dataset mixes labelled and unlabelled."""
    for name in [n for n in f if FIELD[n].writer == "instances"]:
        del f[name]
    del f.attrs["instances"]
    del f.attrs["thing_classes"]


def _pose_last_row(f: h5py.File, outside: Path) -> None:
    pose = f["pose"][()]
    pose[0, 0, 3] = (0.0, 0.0, 1.0, 1.0)
    f["pose"][...] = pose


ALL = READERS
#: The readers of the images: each checks the pixels of every frame as it reads them
#: (corrupt checks every frame's labels before it copies them; overlap reads only poses and K).
PIXEL_READERS = ("info", "train", "evaluate", "preview", "export", "view", "export-hf",
                 "corrupt")
INSTANCE_READERS = ("info", "preview", "export", "view", "export-hf", "corrupt")
#: case -> (mutation, the readers that must refuse it, words the refusal names)
CASES: dict[str, tuple[Callable[[Path, Path], None], tuple[str, ...], tuple[str, ...]]] = {
    # dataset.json: types and ranges
    "frames-string": (_edit(frames="abc"), ALL, ("frames",)),
    "frames-null": (_edit(frames=None), ALL, ("frames",)),
    "frames-nan": (_raw('{"schema_version": 2, "frames": NaN, "shards": [], "num_cameras": 3}'),
                   ALL, ("NaN",)),
    "file-number": (_entry(0, file=12), ALL, ("file 12",)),
    "bare-number": (_raw("42"), ALL, ("dataset.json",)),
    "a-list": (_raw("[1, 2]"), ALL, ("dataset.json",)),
    "empty-shards": (_edit(shards=[], frames=0), ALL, ("shards", "frames")),
    "deep-nesting": (_deep, ALL, ("nested too deeply",)),
    "no-class-names": (_edit(class_names=None), ALL, ("class_names",)),
    "cameras-huge": (_edit(num_cameras=10**9), ALL, ("num_cameras",)),
    "height-zero": (_edit(height=0), ALL, ("height",)),
    "seed-bool": (_edit(seed=True), ALL, ("seed",)),
    "version-string": (_edit(schema_version="2"), ALL, ("schema_version",)),
    "sha-not-hex": (_entry(0, sha256="zz"), ALL, ("sha256",)),
    "not-utf8": (_bytes(b"\xff\xfe{}"), ALL, ("dataset.json",)),
    # shard entries
    "dotdot": (_dotdot, ALL, ("../x.h5",)),
    "absolute": (_absolute, ALL, ("absolute",)),
    "subfolder": (_subfolder, ALL, ("a/shard-00000.h5",)),
    "listed-twice": (_twice, ALL, ("listed twice",)),
    "copy-under-two-names": (_copy_under_two_names, ALL, ("one shard listed twice",)),
    "hard-link": (_hard_link, tuple(r for r in ALL if r != "info"), ("one shard listed twice",)),
    "symlink-out": (_symlink_out, ALL, ("symlink out of the dataset folder",)),
    # HDF5 features that reach outside the shard
    "external-storage": (_shard(_external_rgb), ALL, ("external file",)),
    "virtual-dataset": (_shard(_virtual_depth), ALL, ("virtual dataset",)),
    "external-link": (_shard(_external_link), ALL, ("external link",)),
    "soft-link": (_shard(_soft_link), ALL, ("soft link",)),
    # sizes the file cannot back
    "billion-boxes": (_shard(_billion_boxes), ALL, ("box_",)),
    "unallocated-frames": (_unallocated_frames, ALL, ("stored",)),
    # values readers rely on
    "zero-focal": (_shard(_set("K", (0, 0, 0), 0.0)), ALL, ("focal length",)),
    "nan-pose": (_shard(_set("pose", (1, 2, 0, 3), np.nan)), ALL, ("pose",)),
    "box-id-unknown": (_shard(_set("box_id", 0, 99)), ALL, ("box_id",)),
    "box-nan": (_shard(_set("box_xyxy", (0, 1), np.nan)), ALL, ("box_xyxy",)),
    "box-3d-inf": (_shard(_set("object_box", (1, 0, 2), np.inf)), ALL, ("object_box",)),
    "object-name-non-ascii": (_shard(_object_name), ALL, ("object_name",)),
    "attr-deep-json": (_shard(_deep_attr), ALL, ("class_names",)),
    "attr-not-utf8": (_shard(lambda f, o: f.attrs.__setitem__("formation", np.bytes_(b"\xff"))),
                      ALL, ("formation",)),
    # the 2-D boxes and the object table (export coco would drop or misplace a box)
    "box-inverted": (_shard(_set("box_xyxy", 0, (30, 20, 10, 5))), ALL, ("empty box",)),
    "box-empty": (_shard(_set("box_xyxy", 0, (3, 3, 3, 9))), ALL, ("empty box",)),
    "box-outside-image": (_shard(_set("box_xyxy", 0, (0, 0, 400, 9))), ALL, ("outside the",)),
    "box-negative": (_shard(_set("box_xyxy", 0, (-5, 0, 4, 9))), ALL, ("outside the",)),
    "box-pixels-zero": (_shard(_set("box_pixels", 0, 0)), ALL, ("box_pixels",)),
    "box-pixels-negative": (_shard(_set("box_pixels", 0, -4)), ALL, ("box_pixels",)),
    "visibility-above-1": (_shard(_set("box_visibility", 0, 1.5)), ALL, ("box_visibility",)),
    "visibility-negative": (_shard(_set("box_visibility", 0, -0.1)), ALL, ("box_visibility",)),
    "visibility-nan": (_shard(_set("box_visibility", 0, np.nan)), ALL, ("box_visibility",)),
    "truncation-inf": (_shard(_set("box_truncation", 0, np.inf)), ALL, ("box_truncation",)),
    "box-camera-out-of-range": (_shard(_set("box_camera", 0, 9)), ALL, ("box_camera",)),
    "box-frame-out-of-range": (_shard(_set("box_frame", 0, 40)), ALL, ("box_frame",)),
    "object-id-zero": (_shard(_set("object_id", 0, 0)), ALL, ("object_id", "box_id")),
    "object-box-size-zero": (_shard(_set("object_box", (0, 0, 3), 0.0)), ALL, ("object_box",)),
    "object-class-not-a-thing": (_shard(_set("object_class", 0, CLASS_INDEX["ground"])), ALL,
                                 ("thing_classes", "differs from seg")),
    # poses, intrinsics, times and frame indices
    "pose-last-row": (_shard(_pose_last_row), ALL, ("last row",)),
    "K-not-the-pinhole": (_shard(_set("K", (1, 0, 2), 3.0)), ALL, ("pinhole",)),
    "time-decreasing": (_shard(_set("time", 1, -5.0)), ALL, ("time",)),
    "time-nan": (_shard(_set("time", 0, np.nan)), ALL, ("time",)),
    "frames-not-consecutive": (_shard(_frames_shifted, 1), ALL, ("consecutive",)),
    "shard-index-wrong": (_shard(lambda f, o: f.attrs.__setitem__("shard_index", 2), 1), ALL,
                          ("shard_index",)),
    "attr-fovy-missing": (_shard(lambda f, o: f.attrs.__delitem__("fovy_deg")), ALL,
                          ("fovy_deg",)),
    "mixed-labelled-and-unlabelled": (_shard(_unlabelled, 1), ALL, ("mixes labelled",)),
    # pixels: each reader checks every frame it reads
    "seg-class-200": (_seg_class_200, PIXEL_READERS, ("200",)),
    "nan-depth": (_nan_depth, PIXEL_READERS, ("NaN",)),
    "negative-depth": (_negative_depth, PIXEL_READERS, ("negative",)),
    "sky-with-depth": (_sky_depth, PIXEL_READERS, ("sky",)),
    # (the trainer reads instance images only to learn from them: --instances runs)
    "instance-id-unknown": (_unknown_instance, INSTANCE_READERS, ("not in object_id",)),
}


@pytest.mark.parametrize("command", READERS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_dataset_is_refused(data, tmp_path, checkpoint, capsys, case, command):
    mutate, readers, needles = CASES[case]
    if command not in readers:
        pytest.skip(f"{command} does not read what {case} damages")
    mutate(data, tmp_path / "outside")
    argv = _commands(tmp_path / "out", checkpoint)[command](data)
    text = assert_refused(capsys, tmp_path, checkpoint, argv, info=command == "info")
    assert any(n in text for n in needles), text
    if command != "info" and readers not in (PIXEL_READERS, INSTANCE_READERS):
        assert "lower --lr" not in text


def test_nan_depth_is_damaged_data_not_a_learning_rate(data, tmp_path, checkpoint, capsys):
    _nan_depth(data, tmp_path / "outside")
    argv = _commands(tmp_path / "out", checkpoint)["train"](data)
    text = assert_refused(capsys, tmp_path, checkpoint, argv, "damaged data", "NaN")
    assert "--lr" not in text


def test_corrupt_never_writes_into_external_storage(data, tmp_path, capsys, checkpoint):
    _shard(_external_rgb)(data, tmp_path / "outside")
    raw = (tmp_path / "outside" / "raw.bin").read_bytes()
    argv = _commands(tmp_path / "out", checkpoint)["corrupt"](data)
    assert_refused(capsys, tmp_path, checkpoint, argv, "raw.bin")
    assert (tmp_path / "outside" / "raw.bin").read_bytes() == raw


def test_corrupted_output_has_no_external_storage(data, tmp_path, capsys):
    """corrupt creates its rgb with fresh properties: chunks and filters only."""
    out = tmp_path / "out" / "noisy"
    assert cli.main(["corrupt", str(data), "--noisy", "1", "--corruptions", "gaussian_noise",
                     "--out", str(out)]) == 0
    for shard in sorted(out.glob("shard-*.h5")):
        with h5py.File(shard, "r") as f:
            for name in f:
                assert f[name].external is None and not f[name].is_virtual, name
            assert f["rgb"].chunks == (1, 1, *f["rgb"].shape[2:])
            assert f["rgb"].compression == "gzip" and f["rgb"].shuffle


def test_preview_refuses_a_clean_source_made_again(data, tmp_path, capsys, checkpoint):
    noisy = tmp_path / "noisy"
    assert cli.main(["corrupt", str(data), "--noisy", "1", "--corruptions", "gaussian_noise",
                     "--out", str(noisy)]) == 0
    assert cli.main(["preview", str(noisy), "--out", str(tmp_path / "ok.png")]) == 0
    (tmp_path / "ok.png").unlink()
    shutil.rmtree(data)  # the clean dataset is made again, with other pixels
    write_synthetic_dataset(data, **{**SIZE, "seed": 0}, formation="rotation")
    _add_instances(data)
    argv = ["preview", str(noisy), "--out", str(tmp_path / "out" / "p.png")]
    assert_refused(capsys, tmp_path, checkpoint, argv, "not the shard it was made from",
                   "sha256")


# ---------------------------------------------------------------------------------------------
# Outputs: never an input, never an existing file without --force, never half-written


def _output_cases(d: Path, out: Path, ckpt: Path) -> dict[str, tuple[list[str], str]]:
    """case -> (argv, words of the refusal)."""
    existing = out.parent / "existing.txt"
    return {
        "evaluate-json-is-checkpoint": (["evaluate", "--checkpoint", str(ckpt), "--data",
                                         str(d), "--json", str(ckpt), "--force"],
                                        "which this command reads"),
        "overlap-plot-is-manifest": (["overlap", str(d), "--plot", str(d / "dataset.json"),
                                      "--force"], "which this command reads"),
        "export-out-is-manifest": (["export", "coco", str(d), "--force", "--out",
                                    str(d / "dataset.json")], "which this command reads"),
        "preview-out-is-shard": (["preview", str(d), "--force", "--out",
                                  str(d / "shard-00000.h5")], "which this command reads"),
        "preview-out-is-directory": (["preview", str(d), "--out", str(out)], "is a directory"),
        "export-missing-folder": (["export", "coco", str(d), "--out",
                                   str(out / "no" / "c.json")], "there is no folder"),
        "overlap-plot-missing-folder": (["overlap", str(d), "--plot",
                                         str(out / "no" / "p.png")], "there is no folder"),
        "evaluate-json-existing": (["evaluate", "--checkpoint", str(ckpt), "--data", str(d),
                                    "--json", str(existing)], "--force"),
        "overlap-plot-existing": (["overlap", str(d), "--plot", str(existing)], "--force"),
        "export-out-existing": (["export", "coco", str(d), "--out", str(existing)], "--force"),
        "preview-out-existing": (["preview", str(d), "--out", str(existing)], "--force"),
        "scene-out-existing": (["scene", "--out", str(out.parent / "existing.xml")], "--force"),
        "scene-out-directory": (["scene", "--out", str(out.parent / "folder.xml")],
                                "is a directory"),
        "view-out-is-manifest": (["view", str(d), "--force", "--out", str(d / "dataset.json")],
                                 "which this command reads"),
        "view-out-is-shard": (["view", str(d), "--force", "--out", str(d / "shard-00000.h5")],
                              "which this command reads"),
        "view-out-inside-dataset": (["view", str(d), "--out", str(d / "v.rrd")],
                                    "is inside the dataset folder"),
        "preview-out-inside-dataset": (["preview", str(d), "--out", str(d / "p.png")],
                                       "is inside the dataset folder"),
        "export-images-inside-dataset": (["export", "coco", str(d), "--out", str(out / "c.json"),
                                          "--images", str(d / "images")],
                                         "is inside the dataset folder"),
        "export-images-is-dataset": (["export", "coco", str(d), "--out", str(out / "c.json"),
                                      "--images", str(d), "--force"], "is the dataset folder"),
        "export-hf-out-inside-dataset": (["export", "hf", str(d), "--out", str(d / "hf")],
                                         "overlaps the dataset"),
        "train-out-is-dataset": (["train", "--data", str(d), *TRAIN, "--out", str(d)],
                                 "is the dataset folder"),
        "train-out-inside-dataset": (["train", "--data", str(d), *TRAIN, "--out",
                                      str(d / "run")], "is inside the dataset folder"),
        "corrupt-out-inside-dataset": (["corrupt", str(d), "--noisy", "1", "--out",
                                        str(d / "noisy")], "is inside the dataset folder"),
        "overlap-plot-inside-dataset": (["overlap", str(d), "--plot", str(d / "p.png")],
                                        "is inside the dataset folder"),
        "evaluate-json-inside-dataset": (["evaluate", "--checkpoint", str(ckpt), "--data",
                                          str(d), "--json", str(d / "m.json")],
                                         "is inside the dataset folder"),
    }


OUTPUT_CASES = sorted(_output_cases(Path("d"), Path("o"), Path("c")))


@pytest.mark.parametrize("case", OUTPUT_CASES)
def test_output_in_the_way_is_refused(data, tmp_path, checkpoint, capsys, case):
    (tmp_path / "existing.txt").write_text("mine\n")
    (tmp_path / "existing.xml").write_text("<mujoco/>\n")
    (tmp_path / "folder.xml").mkdir()
    argv, needle = _output_cases(data, tmp_path / "out", checkpoint)[case]
    assert_refused(capsys, tmp_path, checkpoint, argv, needle)


@pytest.fixture
def small_fs(tmp_path):
    """A 256 KB tmpfs at tmp_path/fs (root only, as in CI): yields (mount, remount-read-only)."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs",
                                            str(mnt)], capture_output=True).returncode != 0:
        pytest.skip("mounting a tmpfs needs root")

    def read_only() -> None:
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)

    try:
        yield mnt, read_only
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def _writers(d: Path, fs: Path, ckpt: Path) -> dict[str, list[str]]:
    return {
        "preview": ["preview", str(d), "--out", str(fs / "p.png")],
        "export": ["export", "coco", str(d), "--out", str(fs / "c.json"), "--images",
                   str(fs / "images"), "--no-progress"],
        "overlap": ["overlap", str(d), "--plot", str(fs / "p.png")],
        "evaluate": ["evaluate", "--checkpoint", str(ckpt), "--data", str(d), "--json",
                     str(fs / "m.json"), "--no-progress"],
        "scene": ["scene", "--out", str(fs / "h.xml")],
        "corrupt": ["corrupt", str(d), "--noisy", "1", "--corruptions", "gaussian_noise",
                    "--out", str(fs / "noisy")],
        "view": ["view", str(d), "--out", str(fs / "v.rrd"), "--no-progress"],
        "train": ["train", "--data", str(d), *TRAIN, "--out", str(fs / "run")],
    }


@pytest.mark.parametrize("command", ["preview", "export", "overlap", "evaluate", "scene",
                                     "corrupt"])
def test_read_only_file_system_is_one_line(data, tmp_path, checkpoint, capsys, small_fs,
                                           command):
    fs, read_only = small_fs
    read_only()
    before = tree_hash(data, checkpoint)
    status, out, err = run(capsys, _writers(data, fs, checkpoint)[command])
    assert status == 1, err
    assert err.count("\n") == 1 and "read-only" in err.lower(), err
    assert tree_hash(data, checkpoint) == before
    assert not list(fs.iterdir())


@pytest.mark.parametrize("command", ["scene", "export", "view", "train"])
@pytest.mark.parametrize("free", [8192, 64 << 10])
def test_full_disk_leaves_nothing_under_a_final_name(data, tmp_path, checkpoint, capsys,
                                                     small_fs, command, free):
    """A real full tmpfs: one line, exit 1, no partial file and no file that looks finished
    (a run folder keeps at most its config.json and run.json, for --resume)."""
    fs, _ = small_fs
    filler = fs / "filler"
    with open(filler, "wb") as f:  # leave a little: room to start, not to finish
        f.write(b"\0" * (shutil.disk_usage(fs).free - free))
    before = tree_hash(data, checkpoint)
    status, out, err = run(capsys, _writers(data, fs, checkpoint)[command])
    assert status == 1, err
    assert err.count("\n") == 1 and ("space" in err or "No space" in err), err
    assert "Traceback" not in out + err
    left = sorted(str(p.relative_to(fs)) for p in fs.rglob("*"))
    if command == "train" and "run" in left:
        assert set(left) <= {"filler", "run", "run/config.json", "run/run.json"}, left
    else:
        assert left == ["filler"], left
    assert tree_hash(data, checkpoint) == before


# ---------------------------------------------------------------------------------------------
# Numeric flags: finite and bounded before work starts


def _flag_cases(d: Path, out: Path, ckpt: Path) -> dict[str, list[str]]:
    train = ["train", "--data", str(d), *TRAIN, "--out", str(out / "run")]
    evaluate = ["evaluate", "--checkpoint", str(ckpt), "--data", str(d)]
    cases = {
        "bare-simgen": [],
        "unknown-command": ["frobnicate"],
        "bad-int": ["preview", str(d), "--frame", "one"],
        "preview-frame-huge": ["preview", str(d), "--frame", str(10**12), "--out",
                               str(out / "p.png")],
        "preview-frame-negative": ["preview", str(d), "--frame", "-1", "--out",
                                   str(out / "p.png")],
        "evaluate-batch-zero": [*evaluate, "--batch-size", "0"],
        "evaluate-batch-huge": [*evaluate, "--batch-size", str(10**12)],
        "evaluate-workers-negative": [*evaluate, "--workers", "-1"],
        "evaluate-no-checkpoint": ["evaluate", "--checkpoint", str(out / "none.pt"), "--data",
                                   str(d)],
    }
    for value in ("inf", "nan", "-1", "0", "1e300"):
        cases[f"overlap-max-range-{value}"] = ["overlap", str(d), "--max-range", value]
    for value in ("nan", "0", "inf", "-5"):
        cases[f"preview-fps-{value}"] = ["preview", str(d), "--gif", "--fps", value, "--out",
                                         str(out / "p.gif")]
    for flag, value in (("--lr", "nan"), ("--lr", "inf"), ("--lr", "1e300"),
                        ("--epochs", str(10**12)), ("--batch-size", str(10**12)),
                        ("--workers", str(10**6)), ("--weight-decay", "nan"),
                        ("--depth-scale", "inf"), ("--smooth-weight", "nan"),
                        ("--comm-range", "nan"), ("--max-depth", "inf"),
                        ("--warmup-steps", str(10**15)), ("--width-mult", "nan")):
        cases[f"train{flag}-{value}"] = [*train, flag, value]
    cases["train--resize-huge"] = [*train, "--resize", str(10**6), str(10**6)]
    return cases


FLAG_CASES = sorted(_flag_cases(Path("d"), Path("o"), Path("c")))


@pytest.mark.parametrize("case", FLAG_CASES)
def test_numeric_flag_out_of_range_is_one_line(data, tmp_path, checkpoint, capsys, case):
    argv = _flag_cases(data, tmp_path / "out", checkpoint)[case]
    before = tree_hash(tmp_path, checkpoint)
    try:
        status, out, err = run(capsys, argv)
    except SystemExit as e:  # argparse exits itself
        status, err = e.code, capsys.readouterr().err
    assert status == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert tree_hash(tmp_path, checkpoint) == before
    assert not any((tmp_path / "out").iterdir())


def test_corrupt_without_dir_skips_hostile_manifests(tmp_path, monkeypatch, capsys):
    """``simgen corrupt --noisy 1`` looks for the latest clean dataset under ./data: a
    dataset.json there that is a number, deep nesting or not UTF-8 is passed over, not a
    traceback."""
    monkeypatch.chdir(tmp_path)
    for name, raw in (("a", b"42"), ("b", b"[" * 100_000), ("c", b"\xff\xfe")):
        (tmp_path / "data" / name).mkdir(parents=True)
        (tmp_path / "data" / name / "dataset.json").write_bytes(raw)
    before = tree_hash(tmp_path)
    status, out, err = run(capsys, ["corrupt", "--noisy", "1"])
    assert status == 2 and err.count("\n") == 1, err
    assert tree_hash(tmp_path) == before


def test_the_trainer_reads_corruption_names_from_the_schema_alone():
    """The code table lives in simgen.core.schema: the trainer's metrics load no simgen.corrupt."""
    code = ("import sys, train.metrics; "
            "print(sorted(m for m in sys.modules if m.startswith('simgen.corrupt')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


# ---------------------------------------------------------------------------------------------
# Checkpoints are data too


def _forged(ckpt: Path, folder: Path, change: Callable[[dict], None]) -> Path:
    import torch

    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    change(state)
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(state, folder / "last.pt")
    return folder / "last.pt"


def _nan_weight(state: dict) -> None:
    name = next(k for k, v in state["model"].items() if v.is_floating_point())
    state["model"][name] = state["model"][name].clone().fill_(float("nan"))


CHECKPOINT_CASES: dict[str, tuple[Callable[[dict], None], str]] = {
    "no config": (lambda s: s.pop("config"), "no 'config' in the checkpoint"),
    "no model": (lambda s: s.pop("model"), "no 'model' in the checkpoint"),
    "string config": (lambda s: s.update(config="lr=1"), "its 'config' is a str, not a dict"),
    "config of another shape": (lambda s: s.update(config={"model": 3}), "its config does not"),
    "a weight that is no tensor": (lambda s: s["model"].update(bogus=[1, 2]), "not a tensor"),
    "NaN weights": (_nan_weight, "holds NaN or infinity: the run diverged"),
}


@pytest.mark.parametrize("case", sorted(CHECKPOINT_CASES))
@pytest.mark.parametrize("command", ["evaluate", "resume"])
def test_a_damaged_checkpoint_is_refused_in_one_line(data, tmp_path, checkpoint, capsys, case,
                                                     command):
    change, needle = CHECKPOINT_CASES[case]
    forged = _forged(checkpoint, tmp_path / "forged", change)
    if command == "evaluate":
        argv = ["evaluate", "--checkpoint", str(forged), "--data", str(data), "--json",
                str(tmp_path / "out" / "metrics.json"), "--no-progress"]
    else:
        argv = ["train", "--data", str(data), *TRAIN, "--out", str(forged.parent), "--resume"]
    before = tree_hash(tmp_path, checkpoint)
    status, out, err = run(capsys, argv)
    assert status == 2, (status, out, err)
    assert err.count("\n") == 1 and needle in err and str(forged) in err, err
    assert "Traceback" not in out + err
    assert tree_hash(tmp_path, checkpoint) == before


# ---------------------------------------------------------------------------------------------
# The same data twice


def _same_data_cases(d: Path, tmp: Path) -> dict[str, tuple[list[str], str]]:
    return {
        "same-folder-twice": ([str(d), str(d)], "again (the same folder)"),
        "folder-and-its-symlink": ([str(d), str(tmp / "link")], "again (the same folder)"),
        "folder-and-a-copy": ([str(d), str(tmp / "copy")], "the same data twice"),
        "spelled-two-ways": ([str(d), str(d) + "/."], "again (the same folder)"),
    }


@pytest.mark.parametrize("case", sorted(_same_data_cases(Path("d"), Path("t"))))
def test_the_same_data_twice_is_refused(data, tmp_path, checkpoint, capsys, case):
    (tmp_path / "link").symlink_to(data)
    shutil.copytree(data, tmp_path / "copy")
    dirs, needle = _same_data_cases(data, tmp_path)[case]
    argv = ["train", *[a for d in dirs for a in ("--data", d)], *TRAIN,
            "--out", str(tmp_path / "out" / "run")]
    assert_refused(capsys, tmp_path, checkpoint, argv, needle)
    evaluate = ["evaluate", "--checkpoint", str(checkpoint),
                *[a for d in dirs for a in ("--data", d)], "--no-progress"]
    assert_refused(capsys, tmp_path, checkpoint, evaluate, needle)


# ---------------------------------------------------------------------------------------------
# Every output flag of every command is checked against the command's inputs

#: An output flag: an option that takes a value and whose dest is one of these, or whose help
#: says it names what the command writes ("file to write", "writes a ...").
OUTPUT_DESTS = ("out", "json", "plot", "images")
_WRITES = re.compile(r"\bto write\b|\bwrites? (a|the|every)\b", re.IGNORECASE)

#: (command, flag) -> why it is not pointed at an input: the command reads no dataset.
OUTPUT_EXCEPTIONS = {
    ("render", "--out"): "reads no dataset (its inputs are its flags); an existing dataset "
                         "there is replaced only with --force or finished with --resume",
    ("scene", "--out"): "reads no dataset: it writes the harbour of its flags",
    ("demo", "--out"): "the lab's workspace: the command makes its own datasets inside it",
    ("experiment", "--out"): "the lab's workspace: the command makes its own datasets inside it",
}

#: (command, flag) -> (the rest of the argv around the flag, "file" or "folder").
OUTPUT_FLAGS: dict[tuple[str, str], tuple[Callable[[Path, Path, Path], list[str]], str]] = {
    ("corrupt", "--out"): (lambda d, o, c: ["corrupt", str(d), "--noisy", "1"], "folder"),
    ("overlap", "--plot"): (lambda d, o, c: ["overlap", str(d)], "file"),
    ("preview", "--out"): (lambda d, o, c: ["preview", str(d)], "file"),
    ("export coco", "--out"): (lambda d, o, c: ["export", "coco", str(d), "--no-progress"],
                               "file"),
    ("export coco", "--images"): (lambda d, o, c: ["export", "coco", str(d), "--out",
                                                   str(o / "c.json"), "--no-progress"],
                                  "folder"),
    ("export hf", "--out"): (lambda d, o, c: ["export", "hf", str(d), "--no-progress"],
                             "folder"),
    ("view", "--out"): (lambda d, o, c: ["view", str(d), "--no-progress"], "file"),
    ("train", "--out"): (lambda d, o, c: ["train", "--data", str(d), *TRAIN], "folder"),
    ("evaluate", "--json"): (lambda d, o, c: ["evaluate", "--checkpoint", str(c), "--data",
                                              str(d), "--no-progress"], "file"),
}


def _parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every command's parser, and each subcommand's (``export coco``, ``export hf``)."""
    def walk(name: str, parser: argparse.ArgumentParser):
        yield name, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, p in action.choices.items():
                    yield from walk(f"{name} {sub}", p)
    for name in cli.COMMANDS:
        yield from walk(name, cli.command_parser(name)[0])


def _output_flags() -> dict[tuple[str, str], bool]:
    """(command, flag) -> whether the command takes --force, for every output flag."""
    found = {}
    for name, parser in _parsers():
        force = "--force" in parser._option_string_actions
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0:
                continue
            if action.dest in OUTPUT_DESTS or _WRITES.search(action.help or ""):
                found[name, max(action.option_strings, key=len)] = force
    return found


def test_every_output_flag_is_covered():
    """A new command or output flag fails here until it is in OUTPUT_FLAGS (and checked
    against its inputs) or in OUTPUT_EXCEPTIONS with a reason."""
    found = set(_output_flags())
    assert found, "no output flag found: the walk of the parsers is broken"
    assert found - set(OUTPUT_FLAGS) - set(OUTPUT_EXCEPTIONS) == set(), "not covered"
    assert set(OUTPUT_FLAGS) <= found, "covered flags that no longer exist"
    assert set(OUTPUT_EXCEPTIONS) <= found, "exceptions that no longer exist"


@pytest.mark.parametrize("command, flag", sorted(OUTPUT_FLAGS))
def test_every_output_flag_refuses_its_input(data, tmp_path, checkpoint, capsys, command,
                                             flag):
    """Pointed at the input dataset's dataset.json (a file output) or at the dataset folder
    itself (a folder output), with --force: one line, nothing changed."""
    build, kind = OUTPUT_FLAGS[command, flag]
    target = data / "dataset.json" if kind == "file" else data
    force = ["--force"] if _output_flags()[command, flag] else []
    argv = [*build(data, tmp_path / "out", checkpoint), flag, str(target), *force]
    assert_refused(capsys, tmp_path, checkpoint, argv)
    if kind == "file":  # and a shard, through another spelling of the folder
        argv = [*build(data, tmp_path / "out", checkpoint), flag,
                str(data / ".." / data.name / "shard-00001.h5"), *force]
        assert_refused(capsys, tmp_path, checkpoint, argv)


# ---------------------------------------------------------------------------------------------
# Output names up to NAME_MAX: the temporary name beside them fits too

LONG = "x" * 245  # + ".png" / ".rrd" / ".json": 249 or 250 bytes, a legal file name


def _long_name_cases(d: Path, out: Path, ckpt: Path) -> dict[str, tuple[list[str], Path]]:
    return {
        "preview": (["preview", str(d), "--out", str(out / f"{LONG}.png")], out / f"{LONG}.png"),
        "export": (["export", "coco", str(d), "--no-progress", "--out",
                    str(out / f"{LONG}.json")], out / f"{LONG}.json"),
        "view": (["view", str(d), "--no-progress", "--out", str(out / f"{LONG}.rrd")],
                 out / f"{LONG}.rrd"),
        "evaluate": (["evaluate", "--checkpoint", str(ckpt), "--data", str(d), "--no-progress",
                      "--json", str(out / f"{LONG}.json")], out / f"{LONG}.json"),
    }


@pytest.mark.parametrize("command", ["preview", "export", "view", "evaluate"])
def test_a_250_byte_output_name_is_written(data, tmp_path, checkpoint, capsys, command):
    argv, path = _long_name_cases(data, tmp_path / "out", checkpoint)[command]
    assert len(path.name.encode()) >= 249
    status, out, err = run(capsys, argv)
    assert status == 0, err
    assert [p.name for p in (tmp_path / "out").iterdir()] == [path.name]


def test_temporary_names_fit_name_max():
    from simgen.core.files import NAME_MAX, partial_path

    for name in ("a", "x" * 240, "x" * 250, "x" * 255, "é" * 127):
        for suffix in ("", ".png"):
            tmp = partial_path(Path("/d") / name, suffix)
            assert len(tmp.name.encode()) <= NAME_MAX and tmp.name.startswith("."), tmp.name
            assert tmp.name.endswith(".partial" + suffix)
    assert partial_path(Path("x" * 250)) != partial_path(Path("x" * 249 + "y"))


# ---------------------------------------------------------------------------------------------
# Sizes bounded by their product, and the environment


def test_render_sizes_are_bounded_by_their_product(tmp_path, capsys):
    before = tree_hash(tmp_path)
    status, out, err = run(capsys, ["render", "--height", "8192", "--width", "8192",
                                    "--cameras", "64", "--frames", "1",
                                    "--out", str(tmp_path / "r")])
    assert status == 2 and err.count("\n") == 1, err
    assert "--cameras 64 x --height 8192 x --width 8192" in err and "33554432" in err, err
    assert tree_hash(tmp_path) == before and not (tmp_path / "r").exists()


def test_train_batch_is_bounded_by_its_product(data, tmp_path, checkpoint, capsys):
    argv = ["train", "--data", str(data), *TRAIN, "--out", str(tmp_path / "out" / "run"),
            "--batch-size", "4096", "--resize", "4096", "4096"]
    assert_refused(capsys, tmp_path, checkpoint, argv, "--batch-size 4096", "pixels a batch")


def test_a_bogus_mujoco_gl_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    status, out, err = run(capsys, ["render", "--frames", "1", "--out", str(tmp_path / "r")])
    assert status == 2 and err.count("\n") == 1, err
    assert "MUJOCO_GL='bogus'" in err and "egl" in err and "osmesa" in err, err
    assert not (tmp_path / "r").exists()
