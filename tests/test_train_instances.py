"""The dataset's instance labels (``instances=True``) against a real tiny ``--instances`` render:
the instance map and padded boxes per frame, resizing, truncation, collate and errors."""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from simgen.core.errors import DatasetError, UsageError
from train.data import MAX_BOXES, FrameDataset, open_datasets

pytestmark = pytest.mark.usefixtures("one_torch_thread")

H, W = 48, 64
CAMERAS = 5
INSTANCE_KEYS = ("instance", "boxes", "box_class", "box_id", "box_valid")


@pytest.fixture(scope="module")
def rendered(instance_render) -> Path:
    """2 frames x 5 cameras of 48 x 64 in one shard, rendered with ``--instances``."""
    return instance_render


def shard_boxes(directory: Path, frame: int, camera: int) -> dict[str, np.ndarray]:
    """The rows of the shard's box table for one image, in the shard's order, with classes."""
    with h5py.File(directory / "shard-00000.h5", "r") as f:
        rows = (f["box_frame"][()] == frame) & (f["box_camera"][()] == camera)
        classes = dict(zip(f["object_id"][()].tolist(), f["object_class"][()].tolist(),
                           strict=True))
        ids = f["box_id"][()][rows]
        return {"xyxy": f["box_xyxy"][()][rows], "id": ids, "pixels": f["box_pixels"][()][rows],
                "class": np.array([classes[i] for i in ids.tolist()], np.int64)}


def test_sample_holds_the_shard_instances_and_boxes(rendered):
    data = FrameDataset(open_datasets([str(rendered)], instances=True), "all", instances=True)
    assert len(data) == 2
    total = 0
    for frame in range(2):
        s = data[frame]
        assert s["instance"].shape == (CAMERAS, H, W) and s["instance"].dtype == torch.int64
        assert s["boxes"].shape == (CAMERAS, MAX_BOXES, 4) and s["boxes"].dtype == torch.float32
        for key in ("box_class", "box_id"):
            assert s[key].shape == (CAMERAS, MAX_BOXES) and s[key].dtype == torch.int64
        assert s["box_valid"].shape == (CAMERAS, MAX_BOXES) and s["box_valid"].dtype == torch.bool
        with h5py.File(rendered / "shard-00000.h5", "r") as f:
            np.testing.assert_array_equal(s["instance"].numpy(), f["instance"][frame])
        for camera in range(CAMERAS):
            want = shard_boxes(rendered, frame, camera)
            k = len(want["id"])
            total += k
            np.testing.assert_array_equal(s["boxes"][camera, :k].numpy(), want["xyxy"])
            np.testing.assert_array_equal(s["box_id"][camera, :k].numpy(), want["id"])
            np.testing.assert_array_equal(s["box_class"][camera, :k].numpy(), want["class"])
            assert s["box_valid"][camera, :k].all() and not s["box_valid"][camera, k:].any()
            # padding: zero boxes, class -1, id 0 (the instance map's "no object")
            assert (s["boxes"][camera, k:] == 0).all()
            assert (s["box_class"][camera, k:] == -1).all() and (s["box_id"][camera, k:] == 0).all()
            # every box's object is in the instance map of its camera
            assert set(want["id"].tolist()) <= set(s["instance"][camera].unique().tolist())
    assert total > 0, "the render holds no boxes: the test checks nothing"


def test_resize_scales_boxes_and_keeps_ids_nearest(rendered):
    specs = open_datasets([str(rendered)], instances=True)
    native = FrameDataset(specs, "all", instances=True)[1]
    half = FrameDataset(specs, "all", size=(H // 2, W // 2), instances=True)[1]
    assert half["instance"].shape == half["seg"].shape == (CAMERAS, H // 2, W // 2)
    # nearest at a factor of 2 takes every other pixel: ids kept, none invented
    torch.testing.assert_close(half["instance"], native["instance"][:, ::2, ::2])
    torch.testing.assert_close(half["boxes"], native["boxes"] * 0.5)
    for key in ("box_class", "box_id", "box_valid"):
        assert torch.equal(half[key], native[key])
    # a size that is not a multiple: only ids of the native map appear
    odd = FrameDataset(specs, "all", size=(37, 50), instances=True)[1]
    assert set(odd["instance"].unique().tolist()) <= set(native["instance"].unique().tolist())
    scale = torch.tensor([50 / W, 37 / H, 50 / W, 37 / H])
    torch.testing.assert_close(odd["boxes"], native["boxes"] * scale)


def test_more_boxes_than_max_keeps_the_largest_and_warns_once(rendered):
    counts = [len(shard_boxes(rendered, 0, c)["id"]) for c in range(CAMERAS)]
    if max(counts) < 2:
        pytest.skip("no camera of the tiny render sees two objects")
    first = next(c for c in range(CAMERAS) if counts[c] > 1)  # the one the warning names
    data = FrameDataset(open_datasets([str(rendered)], instances=True), "all", instances=True,
                        max_boxes=1)
    with pytest.warns(UserWarning, match=rf"frame 0 camera {first} has {counts[first]} boxes, "
                                         "more than max_boxes = 1: kept the 1 largest"):
        s = data[0]
    assert s["boxes"].shape == (CAMERAS, 1, 4)
    for camera in range(CAMERAS):
        want = shard_boxes(rendered, 0, camera)
        if not len(want["id"]):
            assert not s["box_valid"][camera, 0]
            continue
        largest = int(np.argmax(want["pixels"]))  # the first of the largest, as kept
        assert bool(s["box_valid"][camera, 0])
        np.testing.assert_array_equal(s["boxes"][camera, 0].numpy(), want["xyxy"][largest])
        assert int(s["box_id"][camera, 0]) == int(want["id"][largest])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second warning would raise here
        data[0]
        data[1]
    with pytest.raises(UsageError, match="max_boxes must be a positive integer, got 0"):
        FrameDataset(open_datasets([str(rendered)]), "all", instances=True, max_boxes=0)


def test_default_collate_batches_and_workers_get_a_clean_copy(rendered):
    data = FrameDataset(open_datasets([str(rendered)], instances=True), "all", instances=True)
    first = data[0]
    clone = pickle.loads(pickle.dumps(data))  # what DataLoader workers get
    assert not clone._files and not clone._box_tables
    assert torch.equal(clone[0]["boxes"], first["boxes"])
    batch = next(iter(torch.utils.data.DataLoader(data, batch_size=2)))
    assert batch["instance"].shape == (2, CAMERAS, H, W)
    assert batch["boxes"].shape == (2, CAMERAS, MAX_BOXES, 4)
    assert batch["box_valid"].shape == batch["box_class"].shape == (2, CAMERAS, MAX_BOXES)
    assert torch.equal(batch["box_id"][0], first["box_id"])
    data.close()
    assert not data._box_tables


def test_instances_are_opt_in(rendered):
    s = FrameDataset(open_datasets([str(rendered)]), "all")[0]
    assert not set(INSTANCE_KEYS) & set(s)


def test_instances_on_a_dataset_without_them_names_shard_and_remedy(synthetic_dataset):
    plain = synthetic_dataset("plain", frames=2)
    shard = plain / "shard-00000.h5"
    message = rf"{shard}: no instance labels .*simgen render --instances"
    with pytest.raises(DatasetError, match=message):
        open_datasets([str(plain)], instances=True)
    with pytest.raises(DatasetError, match=message):
        FrameDataset(open_datasets([str(plain)]), "all", instances=True)
