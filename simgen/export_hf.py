"""A dataset as a Hugging Face dataset (``simgen export hf DIR --out DIR2``).

DIR2 holds Parquet shards that ``datasets`` writes (:class:`datasets.arrow_writer.ParquetWriter`,
typed :class:`datasets.Features` in the Parquet schema) and a dataset card::

    DIR2/README.md                                the card: YAML configs + features, then text
    DIR2/data/train-00000-of-00003.parquet        one Parquet file per simgen shard and split
    DIR2/data/validation-00000-of-00001.parquet
    DIR2/data/test-00000-of-00001.parquet

``datasets.load_dataset("parquet", data_dir="DIR2/data")`` and ``datasets.load_dataset("DIR2")``
(through the card's ``configs``) both open it.

Rows (``--frames-as``):

- ``cameras`` (one row per frame and camera): ``rgb`` ``Image`` (PNG, lossless), ``depth``
  ``Array2D((H, W), float32)`` metres (0 = invalid), ``seg`` ``Array2D((H, W), uint8)`` class
  index, ``seg_classes`` ``List(ClassLabel)`` (the classes in ``seg``, with their names),
  ``pose`` ``Array2D((4, 4), float64)`` camera-to-world, ``K`` ``Array2D((3, 3), float64)``,
  ``time`` (s), ``frame`` (global index), ``camera``, ``shard`` and ``index`` (in-shard frame);
  a dataset drawn through a lens (attr ``lens`` other than ``pinhole``) adds ``lens`` (the
  model's name) and ``distortion`` ``List(float64, length=D)`` beside ``K`` (OpenCV's
  ``distCoeffs``: D = 5 ``k1 k2 p1 p2 k3`` or 4 ``k1 k2 k3 k4``), and the card names them;
  a corrupted dataset adds ``noisy``, ``corruption`` (``ClassLabel`` of ``corruption_names``),
  ``severity`` and ``available`` (and ``rgb_clean`` where kept); one rendered with
  ``--instances`` adds ``instance`` ``Array2D((H, W), uint16)`` and ``objects`` (a list of the
  image's 2-D boxes: ``object_id``, ``category`` ``ClassLabel``, ``bbox`` x0, y0, x1, y1 in
  pixel edges, ``pixels``, ``truncation``, ``visibility``).
- ``rows`` (the default, one row per frame, as the trainer reads it): the same columns with
  every per-camera one over the cameras: ``rgb`` ``List(Image)``, ``depth``
  ``Array3D((N, H, W))``, ``pose`` ``Array3D((N, 4, 4))``, ``noisy`` ``List(bool)``, ...

Splits follow the trainer's and the lab's split by shard (``train.data.split_shards``: the
last 20 % of shards test, the 20 % before them validation; HF names ``train``,
``validation``, ``test``), or ``--split NAME`` puts every frame in split NAME.

Writing streams: one frame is read from its shard at a time and a row group holds
:data:`ROWS_PER_GROUP` frames, so memory stays flat however large the dataset. Everything is
written under a hidden ``.DIR2.partial`` folder renamed onto DIR2 when complete; a failure
or Ctrl-C leaves nothing.

Slices (``--shard-index I --num-shards S``, for a batch scheduler): a slice writes the Parquet
files of the simgen shards ``i % S == I`` into the shared ``.DIR2.partial`` folder, each with
its row and byte counts beside it; the slice that finds every file there writes the card and
renames the folder onto DIR2. Each file comes from one simgen shard alone, so any slicing
gives the bytes of one whole export. A whole export beside unfinished slices is refused.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from simgen import __version__
from simgen.core.checks.gate import check_dataset, check_frame, reading, remake_command
from simgen.core.conventions import CLASS_NAMES
from simgen.core.errors import DatasetError, UsageError
from simgen.core.files import (
    atomic_path,
    partial_path,
    refuse_existing,
    write_json_atomic,
    write_text_atomic,
)
from simgen.core.flags import add_shared_argument
from simgen.core.job import FolderLock
from simgen.core.lens import COEFFICIENT_NAMES, COEFFICIENTS, read_lens
from simgen.core.limits import MAX_SHARDS
from simgen.core.output import add_output_flags, report
from simgen.core.selection import ShardFrames, parse_frames, plan_frames, split_shards
from simgen.core.shards import BoxTable, read_attrs

FRAMES_AS = ("rows", "cameras")
#: Frames per Parquet row group: a few MB at 240 x 320, so a reader streams it in pieces.
ROWS_PER_GROUP = 8
#: The trainer's default split fractions (train.config.TrainConfig val/test_fraction).
VAL_FRACTION = 0.2
TEST_FRACTION = 0.2
#: simgen's split names -> Hugging Face's.
HF_SPLIT = {"train": "train", "val": "validation", "test": "test"}
#: What to install when datasets is missing.
INSTALL_HINT = "pip install 'simgen[hf]' (datasets)"
#: Line of every card after its YAML: recognises an earlier export that --force may replace.
CARD_TAG = "<!-- written by simgen export hf -->"


def require_datasets():
    """The ``datasets`` module.

    Raises:
        UsageError: datasets is not installed (the message says how to install it).
    """
    try:
        import datasets
    except ModuleNotFoundError:
        raise UsageError(f"datasets is not installed; install it with: {INSTALL_HINT}") from None
    return datasets


# ---------------------------------------------------------------------------------------------
# Features


def _content(f: h5py.File) -> dict[str, Any]:
    """Which optional parts a shard holds (``lens``: the model other than the pinhole it is
    drawn through, or None)."""
    model = read_lens(f).model
    return {"corrupted": "noisy" in f, "available": "available" in f,
            "clean": "rgb_clean" in f,
            "instances": bool(read_attrs(f).get("instances")) and "instance" in f,
            "lens": None if model == "pinhole" else model}


def camera_features(content: Mapping[str, Any], class_names: list[str],
                    corruption_names: list[str], height: int, width: int) -> dict[str, Any]:
    """The per-camera columns (``--frames-as cameras``), as ``datasets`` feature types."""
    from datasets import Array2D, ClassLabel, Image, List, Value

    classes = ClassLabel(names=class_names)
    cols: dict[str, Any] = {
        "rgb": Image(),
        "depth": Array2D((height, width), "float32"),
        "seg": Array2D((height, width), "uint8"),
        "seg_classes": List(classes),
        "pose": Array2D((4, 4), "float64"),
        "K": Array2D((3, 3), "float64"),
    }
    if content.get("lens"):
        cols["lens"] = Value("string")
        cols["distortion"] = List(Value("float64"), length=max(COEFFICIENTS[content["lens"]]))
    if content["corrupted"]:
        cols["noisy"] = Value("bool")
        cols["corruption"] = ClassLabel(names=corruption_names)
        cols["severity"] = Value("uint8")
    if content["available"]:
        cols["available"] = Value("bool")
    if content["clean"]:
        cols["rgb_clean"] = Image()
    if content["instances"]:
        cols["instance"] = Array2D((height, width), "uint16")
        cols["objects"] = List({
            "object_id": Value("uint16"), "category": classes,
            "bbox": List(Value("float32"), length=4), "pixels": Value("int32"),
            "truncation": Value("float32"), "visibility": Value("float32")})
    return cols


def features(content: Mapping[str, Any], class_names: list[str], corruption_names: list[str],
             cameras: int, height: int, width: int, frames_as: str):
    """The :class:`datasets.Features` of an export.

    Args:
        content: which optional parts the shards hold (:func:`_content`).
        class_names: the shards' class table.
        corruption_names: the shards' ``corruption_names`` (empty when clean).
        cameras: N.
        height: H, pixels.
        width: W, pixels.
        frames_as: ``rows`` (a row per frame) or ``cameras`` (a row per frame and camera).
    """
    from datasets import Array2D, Array3D, Features, List, Value

    per_camera = camera_features(content, class_names, corruption_names, height, width)
    head = {"frame": Value("int64"), "time": Value("float64"), "shard": Value("string"),
            "index": Value("int32")}
    if frames_as == "cameras":
        return Features({**head, "camera": Value("int32"), **per_camera})
    over: dict[str, Any] = {}
    for name, feature in per_camera.items():
        if isinstance(feature, Array2D):
            over[name] = Array3D((cameras, *feature.shape), feature.dtype)
        else:
            over[name] = List(feature, length=cameras)
    return Features({**head, **over})


# ---------------------------------------------------------------------------------------------
# Rows


def _objects(boxes: BoxTable, extra: Mapping[str, np.ndarray], local: int,
             camera: int) -> list[dict]:
    rows = boxes.rows(local, camera)
    return [{"object_id": int(boxes.ids[m]), "category": int(max(boxes.box_class[m], 0)),
             "bbox": boxes.xyxy[m], "pixels": int(boxes.pixels[m]),
             "truncation": float(extra["truncation"][m]),
             "visibility": float(extra["visibility"][m])} for m in rows]


def _frame_examples(f: h5py.File, part: ShardFrames, local: int, content: Mapping[str, Any],
                    boxes: tuple[BoxTable, dict] | None, frames_as: str) -> Iterator[dict]:
    """The example(s) of one frame: one (``rows``) or one per camera (``cameras``)."""
    arrays = {"rgb": f["rgb"][local], "depth": f["depth"][local],  # (N, H, W[, 3])
              "seg": f["seg"][local], "pose": f["pose"][local], "K": f["K"][()]}
    if content.get("lens"):
        arrays["lens"] = np.array([content["lens"]] * len(arrays["K"]))  # (N,)
        arrays["distortion"] = f["distortion"][()]  # (N, D) float64
    if content["corrupted"]:
        for name in ("noisy", "corruption", "severity"):
            arrays[name] = f[name][local]  # (N,)
    if content["available"]:
        arrays["available"] = f["available"][local]
    if content["clean"]:
        arrays["rgb_clean"] = f["rgb_clean"][local]
    if content["instances"]:
        arrays["instance"] = f["instance"][local]
    check_frame(part.shard, f, local, seg=arrays["seg"], depth=arrays["depth"],
                instance=arrays.get("instance"))
    head = {"frame": int(f["frame"][local]), "time": float(f["time"][local]),
            "shard": part.shard.name, "index": int(local)}
    n = arrays["rgb"].shape[0]
    from datasets import Image

    png = Image()  # encoded here: datasets leaves arrays inside a List(Image) unencoded

    def camera(c: int) -> dict:
        ex = {name: a[c] for name, a in arrays.items()}
        for name in ("rgb", "rgb_clean"):
            if name in ex:
                ex[name] = png.encode_example(ex[name])  # lossless PNG bytes
        for name in ("noisy", "available"):
            if name in ex:
                ex[name] = bool(ex[name])
        for name in ("corruption", "severity"):
            if name in ex:
                ex[name] = int(ex[name])
        if "lens" in ex:
            ex["lens"] = str(ex["lens"])
        ex["seg_classes"] = np.unique(ex["seg"]).tolist()
        if boxes is not None:
            ex["objects"] = _objects(boxes[0], boxes[1], local, c)
        return ex

    if frames_as == "cameras":
        for c in range(n):
            yield {**head, "camera": c, **camera(c)}
        return
    per = [camera(c) for c in range(n)]
    row = {name: [p[name] for p in per] for name in per[0]}
    for name, a in arrays.items():
        if a.ndim >= 3 and name not in ("rgb", "rgb_clean"):
            row[name] = a  # (N, ...) as one Array3D
    yield {**head, **row}


# ---------------------------------------------------------------------------------------------
# The dataset


def _splits(plan: list[ShardFrames], shard_index: Mapping[Path, int], num_shards: int,
            split: str, val_fraction: float, test_fraction: float) -> dict[str, list]:
    """HF split name -> the planned shards in it, in order."""
    if split != "lab":
        return {split: plan}
    by_index = split_shards(num_shards, val_fraction, test_fraction)
    out: dict[str, list] = {}
    for name in ("train", "val", "test"):
        parts = [p for p in plan if shard_index[p.shard] in set(by_index[name])]
        if parts:
            out[HF_SPLIT[name]] = parts
    return out


def _check_out(out: Path, source: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; name the folder to write the dataset to")
    if not out.absolute().parent.is_dir():
        raise UsageError(f"--out {out}: there is no folder {out.absolute().parent}; create it "
                         "or choose another --out")
    src, dst = source.resolve(), out.resolve()
    if dst == src or src in dst.parents or dst in src.parents:
        raise UsageError(f"--out {out} overlaps the dataset {source}; choose a folder outside it")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            refuse_existing(out, "files")
        card = out / "README.md"
        ours = card.is_file() and CARD_TAG in card.read_text(errors="replace")
        if not ours:
            raise UsageError(f"--out {out} holds files that are not a simgen export hf; --force "
                             "replaces only an earlier export: choose another --out")


def _versions(attrs: Mapping[str, Any], meta: Mapping[str, Any] | None) -> dict[str, str]:
    render = (meta or {}).get("render") or attrs.get("render") or {}
    return {"simgen (that rendered it)": str(attrs.get("simgen_version", "?")),
            "simgen (that exported it)": __version__,
            "MuJoCo": str(attrs.get("mujoco_version", "?")),
            "render driver": str(attrs.get("render_driver", "?")),
            "renderer": str(render.get("renderer", "?") if isinstance(render, Mapping) else "?")}


def card(directory: Path, out: Path, meta: Mapping[str, Any] | None, attrs: Mapping[str, Any],
         feats, splits: Mapping[str, tuple[int, int]], frames_as: str) -> str:
    """The dataset card (``README.md``) of ``directory`` exported to ``out``: YAML header
    (configs, features, splits), then the text."""
    import yaml

    header = {
        "configs": [{"config_name": "default", "data_files": [
            {"split": name, "path": f"data/{name}-*.parquet"} for name in splits]}],
        "dataset_info": {"features": feats._to_yaml_list(),
                         "splits": [{"name": k, "num_bytes": v[1], "num_examples": v[0]}
                                    for k, v in splits.items()]},
        "tags": ["simgen", "multi-robot", "collaborative-perception", "depth-estimation",
                 "semantic-segmentation", "synthetic"],
    }
    meta = meta or {}
    render = meta.get("render") or attrs.get("render")
    source = meta.get("source") if "corruption" in meta else None
    render_cmd = ("(not recorded)" if not isinstance(render, Mapping) else
                  _render_command(render, source or directory))
    lines = ["---", yaml.safe_dump(header, sort_keys=False).rstrip(), "---", CARD_TAG, "",
             f"# simgen dataset `{directory.name}`", "",
             "Multi-drone views of a procedural container harbour rendered with "
             "simgen on MuJoCo: RGB, z-depth, semantic "
             "segmentation and camera poses of every drone per frame.", "",
             "## Load it", "", "```python", "from datasets import load_dataset",
             f'ds = load_dataset("{out}")  # this folder',
             f'row = ds["{next(iter(splits))}"][0]  # rgb (PIL), depth (metres), seg, pose, K',
             "```", "",
             "Values come back exactly as simgen wrote them (depth float32 metres, pose float64)."
             " `.with_format(\"numpy\")` casts floats to float32 and integers to int64.", "",
             "## How it was made", "",
             f"- formation: {attrs.get('formation', '?')}, {attrs.get('num_cameras', '?')} "
             f"cameras of {attrs.get('height', '?')} x {attrs.get('width', '?')} pixels, "
             f"vertical field of view {attrs.get('fovy_deg', '?')} deg",
             f"- seed: {attrs.get('seed', '?')} (same seed, same flags: the same bytes)",
             f"- render: `{render_cmd}`"]
    if "lens" in feats and meta.get("shards"):
        lines.append(_card_lens(directory / meta["shards"][0]["file"]))
    if "corruption" in meta:
        lines.append(f"- corrupt: `{remake_command(directory, meta)}`")
    elif "noisy_cameras" in meta:
        lines.append("- corrupt: (a corrupted dataset whose settings were not recorded)")
    lines += [f"- {k}: {v}" for k, v in _versions(attrs, meta).items()]
    lines += [f"- rows: {'one per frame' if frames_as == 'rows' else 'one per frame and camera'}"
              f" (`simgen export hf --frames-as {frames_as}`); splits: "
              + ", ".join(f"{k} {v[0]}" for k, v in splits.items()), "",
              "## Classes", "", "| index | class |", "|---|---|"]
    lines += [f"| {k} | {name} |" for k, name in enumerate(attrs.get("class_names", CLASS_NAMES))]
    lines += ["", "## Features", "", "| column | type |", "|---|---|"]
    lines += [f"| `{name}` | `{feature!r}` |".replace("|`", "| `") for name, feature in
              feats.items()]
    lines += ["", "Conventions (world z up, OpenCV camera axes, `pose` camera-to-world, `K` "
              "pixel-centre intrinsics, depth along the optical axis, 0 = invalid) are those "
              "of simgen's docs/schema.md.", ""]
    return "\n".join(lines)


def _card_lens(shard: Path) -> str:
    """The card's line of a dataset drawn through a lens: model and coefficients."""
    with h5py.File(shard, "r") as f:
        lens = read_lens(f)
    names = COEFFICIENT_NAMES[lens.model].replace("[", "").replace("]", "").split()
    coeffs = ", ".join(f"{n} = {c!r}" for n, c in zip(names, lens.opencv().tolist(),
                                                      strict=False))
    return (f"- lens: {lens.model} ({coeffs}; OpenCV's `distCoeffs` in its order, the "
            "columns `lens` and `distortion` beside `K`): the images and labels are the "
            "distorted camera's, `depth` the z-depth of the point each pixel sees along its "
            "undistorted ray")


def _render_command(render: Mapping[str, Any], out: str | Path) -> str:
    from simgen.render.shard import render_command

    return render_command(dict(render), out).removesuffix(" --resume")


def export_hf(path: str | os.PathLike, out: str | os.PathLike, frames_as: str = "rows",
              split: str = "lab", frames: slice = slice(None), force: bool = False,
              verify: bool = False, progress: bool = False,
              val_fraction: float = VAL_FRACTION, test_fraction: float = TEST_FRACTION,
              shard_index: int = 0, num_shards: int = 1) -> dict | None:
    """Write a dataset (directory) as a Hugging Face dataset folder (or one slice of it).

    Args:
        path: the simgen dataset directory.
        out: the folder to write (through ``.NAME.partial``, renamed when complete).
        frames_as: ``rows`` (a row per frame) or ``cameras`` (a row per frame and camera).
        split: ``lab`` (train / validation / test by shard, as the trainer splits) or a
            split name for every frame.
        frames: the frames to export (over the dataset).
        force: replace an earlier export at ``out``.
        verify: check every shard's sha256 against ``dataset.json`` first.
        progress: show a progress bar (stderr), one tick per frame.
        val_fraction: share of shards for validation with ``split="lab"``.
        test_fraction: share of shards for test with ``split="lab"``.
        shard_index, num_shards: write only the files of the simgen shards
            ``i % num_shards == shard_index``; the last slice to finish writes the card.

    Returns:
        ``{"out", "rows", "frames", "splits": {name: rows}, "files", "frames_as"}``; None for
        a slice that finished while others' files are still missing.

    Raises:
        UsageError: datasets missing, a bad flag, ``out`` in the way, or a dataset the
            split cannot divide. DatasetError: a damaged or foreign shard (the check of
            :func:`simgen.core.checks.gate.check_dataset`, before anything is written).
    """
    require_datasets()
    from datasets.arrow_writer import ParquetWriter
    from tqdm import tqdm

    if frames_as not in FRAMES_AS:
        raise UsageError(f"--frames-as {frames_as!r}: choose one of {', '.join(FRAMES_AS)}")
    if split != "lab" and not re.fullmatch(r"\w+(\.\w+)*", split):
        raise UsageError(f"--split {split!r}: a split name is letters, digits and _ (e.g. "
                         "train or test), or lab for the trainer's train/validation/test")
    for value, flag, low, high in ((num_shards, "--num-shards", 1, MAX_SHARDS),
                                   (shard_index, "--shard-index", 0, num_shards - 1)):
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise UsageError(f"{flag} {value!r} must lie in {low}..{high}")
    directory, out = Path(path), Path(out)
    if not directory.is_dir():
        raise UsageError(f"{directory}: not a dataset directory (export reads a directory of "
                         "shards and dataset.json, as simgen render writes it)")
    _check_out(out, directory, force)
    shards, meta = check_dataset(directory, verify)
    plan = plan_frames(shards, meta, frames)
    with h5py.File(shards[0], "r") as f:
        attrs = read_attrs(f)
        content = _content(f)
    for part in plan[1:]:  # one schema for every Parquet file
        with h5py.File(part.shard, "r") as f:
            if _content(f) != content:
                raise DatasetError(f"{part.shard}: holds {_content(f)} but {shards[0].name} "
                                   f"{content}: a shard of another dataset; remake it with: "
                                   f"{remake_command(directory, meta)}")
    index = {s: k for k, s in enumerate(shards)}
    splits = _splits(plan, index, len(shards), split, val_fraction, test_fraction)
    class_names = list(attrs.get("class_names", CLASS_NAMES))
    feats = features(content, class_names, list(attrs.get("corruption_names", [])),
                     int(meta["num_cameras"]), int(meta["height"]), int(meta["width"]), frames_as)
    per_frame = int(meta["num_cameras"]) if frames_as == "cameras" else 1
    # (split, file, the planned frames of one simgen shard) of every Parquet file, in order
    planned = [(name, f"data/{name}-{k:05d}-of-{len(parts):05d}.parquet", part)
               for name, parts in splits.items() for k, part in enumerate(parts)]
    tmp = partial_path(out)
    recipe = {"source": str(directory), "frames_as": frames_as, "split": split,
              "frames": [frames.start, frames.stop], "num_shards": num_shards,
              "files": [file for _, file, _ in planned]}
    if num_shards > 1:
        mine = [(file, part) for _, file, part in planned if index[part.shard] % num_shards
                == shard_index]
        return _export_slice(tmp, out, recipe, mine, planned, (shard_index, num_shards), force,
                             lambda file, part, tick: _write_part(
                                 ParquetWriter, feats, file, part, content, frames_as,
                                 per_frame, tick),
                             lambda counts: card(directory, out, meta, attrs, feats, counts,
                                                 frames_as),
                             progress, directory)
    if tmp.exists():
        if (tmp / SLICES_RECIPE).exists() and not force:
            raise UsageError(f"--out {out}: slices of an export are unfinished in {tmp}; run "
                             "the remaining --shard-index slices, or --force to start over")
        shutil.rmtree(tmp)  # what an interrupted export left
    (tmp / "data").mkdir(parents=True)
    done: dict[str, tuple[int, int]] = {}  # file -> (rows, bytes of Arrow data)
    total = sum(len(p.local) for p in plan)
    try:
        with tqdm(total=total, unit="frame", desc=f"export {directory}", disable=not progress,
                  dynamic_ncols=True) as bar:
            for _, file, part in planned:
                done[file] = _write_part(ParquetWriter, feats, tmp / file, part, content,
                                         frames_as, per_frame, bar.update)
        counts = _tally(planned, done)
        write_text_atomic(tmp / "README.md", card(directory, out, meta, attrs, feats, counts,
                                                  frames_as))
        if out.exists():
            shutil.rmtree(out)  # an earlier export, checked by _check_out
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return _summary(out, planned, counts, frames_as)


#: In ``.DIR2.partial``, what the slices of one export agree on (a slice of other settings is
#: refused); each Parquet file's counts are beside it as ``FILE.counts.json``.
SLICES_RECIPE = ".slices.json"
FINISH_LOCK = ".finish.lock"


def _tally(planned: list, done: Mapping[str, tuple[int, int]]) -> dict[str, list[int]]:
    """split -> [rows, bytes of Arrow data] of the planned files, in the splits' order."""
    counts: dict[str, list[int]] = {}
    for name, file, _ in planned:
        split_counts = counts.setdefault(name, [0, 0])
        split_counts[0] += done[file][0]
        split_counts[1] += done[file][1]
    return counts


def _summary(out: Path, planned: list, counts: Mapping[str, list[int]], frames_as: str) -> dict:
    """What :func:`export_hf` returns for a complete export."""
    rows = {name: n for name, (n, _) in counts.items()}
    return {"out": str(out), "rows": sum(rows.values()),
            "frames": sum(len(p.local) for _, _, p in planned), "splits": rows,
            "files": [file for _, file, _ in planned], "frames_as": frames_as}


def _export_slice(tmp: Path, out: Path, recipe: dict, mine: list, planned: list,
                  part: tuple[int, int], force: bool, write, make_card, progress: bool,
                  directory: Path) -> dict | None:
    """One slice's files into ``tmp``; the card and the rename when every file is there."""
    import fcntl

    from tqdm import tqdm

    (tmp / "data").mkdir(parents=True, exist_ok=True)
    lock = FolderLock(tmp, part)
    lock.acquire()
    try:
        recorded = tmp / SLICES_RECIPE
        if recorded.exists():
            try:
                theirs = json.loads(recorded.read_text())
            except (OSError, ValueError):
                theirs = None
            if theirs != recipe:
                raise UsageError(f"--out {out}: {tmp} holds slices of another export (other "
                                 "flags or slicing); finish those, or delete the folder")
        else:
            write_json_atomic(recorded, recipe)
        total = sum(len(p.local) for _, p in mine)
        with tqdm(total=total, unit="frame", desc=f"export {directory} slice {part[0]}",
                  disable=not progress, dynamic_ncols=True) as bar:
            for file, shard in mine:
                with atomic_path(tmp / file) as work:
                    rows, size = write(work, shard, bar.update)
                write_json_atomic(tmp / f"{file}.counts.json", {"rows": rows, "bytes": size})
    finally:
        lock.release()
    if not all((tmp / f"{file}.counts.json").exists() for _, file, _ in planned):
        return None
    fd = os.open(tmp / FINISH_LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return None  # another slice is finishing
        if not tmp.exists() or not (tmp / SLICES_RECIPE).exists():
            return None  # finished by another slice meanwhile
        done = {}
        for _, file, _ in planned:
            record = json.loads((tmp / f"{file}.counts.json").read_text())
            done[file] = (record["rows"], record["bytes"])
        counts = _tally(planned, done)
        write_text_atomic(tmp / "README.md", make_card(counts))
        for _, file, _ in planned:
            (tmp / f"{file}.counts.json").unlink()
        (tmp / SLICES_RECIPE).unlink()
        for stale in tmp.glob(".simgen*.lock"):
            stale.unlink(missing_ok=True)
        (tmp / FINISH_LOCK).unlink()
        if out.exists():
            if not force:
                raise UsageError(f"--out {out} was written meanwhile; --force replaces it")
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        os.close(fd)
    return _summary(out, planned, counts, recipe["frames_as"])


def _write_part(writer_class, feats, file: Path, part: ShardFrames, content: Mapping[str, Any],
                frames_as: str, per_frame: int, tick) -> tuple[int, int]:
    """One Parquet file: the planned frames of one shard, a frame read at a time.

    Returns:
        (rows, bytes of Arrow data) written.
    """
    writer = writer_class(features=feats, path=str(file),
                          writer_batch_size=ROWS_PER_GROUP * per_frame)
    try:
        with h5py.File(part.shard, "r") as f:
            boxes = None
            if content["instances"]:
                with reading(part.shard, "the box table"):
                    boxes = (BoxTable.read(f), _box_extra(f))
            for local in part.local:
                with reading(part.shard, f"frame {local}"):
                    for ex in _frame_examples(f, part, local, content, boxes, frames_as):
                        writer.write(feats.encode_example(ex))
                tick(1)
    finally:
        done = writer.finalize()
    return int(done[0]), int(done[1])


def _box_extra(f: h5py.File) -> dict[str, np.ndarray]:
    """``box_truncation`` and ``box_visibility`` in :class:`BoxTable`'s row order."""
    keys = f["box_frame"][()].astype(np.int64) * 256 + f["box_camera"][()].astype(np.int64)
    order = np.argsort(keys, kind="stable")  # as BoxTable.read sorts
    return {"truncation": f["box_truncation"][()][order],
            "visibility": f["box_visibility"][()][order]}


# ---------------------------------------------------------------------------------------------
# Command line


def add_parser(formats: argparse._SubParsersAction, formatter_class) -> None:
    """``simgen export hf``: its subparser of ``simgen export``."""
    hf = formats.add_parser(
        "hf", formatter_class=formatter_class,
        help="a Hugging Face dataset folder: Parquet shards and a dataset card",
        description="a Hugging Face dataset (datasets' Parquet with typed features, and a "
        "README.md card with the classes, seeds and the commands that remake it) that "
        "datasets.load_dataset(DIR2) opens")
    hf.add_argument("dir", metavar="DIR", help="dataset directory")
    hf.add_argument("--out", required=True, metavar="DIR2", help="the folder to write")
    hf.add_argument("--frames-as", default="rows", choices=FRAMES_AS,
                    help="rows: a row per frame (cameras as lists); cameras: a row per frame "
                    "and camera")
    hf.add_argument("--split", default="lab", metavar="lab|NAME",
                    help="lab: train/validation/test by shard, as the trainer splits; NAME: "
                    "every frame in split NAME")
    add_shared_argument(hf, "frames",
                        help="frames to export (over the dataset, B excluded); default all")
    add_shared_argument(hf, "shard_index")
    add_shared_argument(hf, "num_shards")
    add_shared_argument(hf, "force", help="replace an earlier export at --out")
    add_shared_argument(hf, "verify")
    add_shared_argument(hf, "no_progress")
    add_output_flags(hf)


def main(args: argparse.Namespace) -> int:
    """Run ``simgen export hf``; returns the exit status."""
    result = export_hf(args.dir, args.out, frames_as=args.frames_as, split=args.split,
                       frames=parse_frames(args.frames), force=args.force, verify=args.verify,
                       progress=not args.no_progress, shard_index=args.shard_index,
                       num_shards=args.num_shards)
    if result is None:
        report(args, f"wrote slice {args.shard_index} of {args.num_shards} into {args.out}; the "
               "last slice to finish writes the card", {"out": str(args.out), "slice":
                                                         args.shard_index, "complete": False})
        return 0
    splits = ", ".join(f"{k} {v}" for k, v in result["splits"].items())
    report(args, f"wrote {args.out}: {result['rows']} rows ({splits}) in "
           f"{len(result['files'])} Parquet files; load it with: "
           f"datasets.load_dataset({str(args.out)!r})", result)
    return 0
