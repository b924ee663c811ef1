"""Data: sample layout, relative poses per docs/schema.md, splits by shard, lazy files, errors."""

from __future__ import annotations

import pickle

import h5py
import numpy as np
import pytest
import torch

from simgen.core.errors import UsageError
from train.data import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    FrameDataset,
    adjacency,
    denormalize,
    open_datasets,
    relative_poses,
    split_shards,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_sample_layout(synthetic_dataset):
    ds = synthetic_dataset(frames=4, frames_per_shard=2, cameras=3, height=24, width=32)
    data = FrameDataset(open_datasets([str(ds)]), "all")
    assert len(data) == 4
    s = data[3]
    assert s["image"].shape == (3, 3, 24, 32) and s["image"].dtype == torch.float32
    assert s["depth"].shape == (3, 24, 32) and s["depth"].dtype == torch.float32
    assert s["seg"].shape == (3, 24, 32) and s["seg"].dtype == torch.int64
    assert s["pose"].shape == (3, 4, 4) and s["pose"].dtype == torch.float64
    assert s["p_ij"].shape == (3, 3, 9) and s["p_ij"].dtype == torch.float32
    assert s["adjacency"].tolist() == [[False, True, True], [True, False, True],
                                       [True, True, False]]
    assert s["noisy"].tolist() == [False] * 3  # a clean dataset: every camera clean
    with h5py.File(ds / "shard-00001.h5") as f:
        rgb, depth, seg = f["rgb"][1], f["depth"][1], f["seg"][1]
    assert torch.equal(s["depth"], torch.from_numpy(depth))
    assert torch.equal(s["seg"], torch.from_numpy(seg).long())
    # normalised with the ImageNet statistics, and denormalize inverts it
    expected = (rgb[0, 0, 0] / 255.0 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)
    np.testing.assert_allclose(s["image"][0, :, 0, 0].numpy(), expected, rtol=1e-5)
    torch.testing.assert_close(denormalize(s["image"])[0].permute(1, 2, 0) * 255,
                               torch.from_numpy(rgb[0]).float(), atol=1e-3, rtol=0)


def test_relative_pose_follows_design():
    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(4), (3, 1, 1))
    for i in range(3):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        poses[i, :3, :3] = q * np.sign(np.linalg.det(q))
        poses[i, :3, 3] = rng.normal(size=3)
    p = relative_poses(poses)
    i, j = 0, 2
    T = np.linalg.inv(poses[j]) @ poses[i]  # camera i's frame -> camera j's frame
    np.testing.assert_allclose(p[i, j], np.r_[T[:3, 3], T[:3, 0], T[:3, 1]], atol=1e-12)
    point_i = np.array([0.3, -0.2, 4.0, 1.0])  # a point in camera i's frame
    world = poses[i] @ point_i
    np.testing.assert_allclose(T @ point_i, np.linalg.inv(poses[j]) @ world, atol=1e-12)
    np.testing.assert_allclose(p[1, 1], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-12)


def test_comm_range_adjacency():
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 0, 3] = [0.0, 3.0, 10.0]
    assert adjacency(poses, None).sum() == 6
    adj = adjacency(poses, 5.0)
    assert adj.tolist() == [[False, True, False], [True, False, False], [False, False, False]]


def test_split_by_shard():
    s = split_shards(10, 0.2, 0.2)
    assert s["train"] == list(range(6)) and s["val"] == [6, 7] and s["test"] == [8, 9]
    assert split_shards(2, 0.2, 0.2) == {"train": [0], "val": [1], "test": [], "all": [0, 1]}
    assert split_shards(1, 0.0, 0.0)["train"] == [0]
    with pytest.raises(UsageError, match="--val-fraction 0"):
        split_shards(1, 0.2, 0.0)


def test_splits_are_disjoint_and_aligned_across_noisy_copies(synthetic_dataset):
    clean = synthetic_dataset("clean", frames=10, frames_per_shard=2)
    noisy = synthetic_dataset("noisy", frames=10, frames_per_shard=2, noisy_cameras=2)
    specs = open_datasets([str(clean), str(noisy)])
    frames = {}
    for split in ("train", "val", "test"):
        data = FrameDataset(specs, split)
        frames[split] = {(p.split("/")[-1], f) for p, f in data.index}
        assert data.shards[str(clean)] == data.shards[str(noisy)]
    assert not (frames["train"] & frames["val"]) and not (frames["train"] & frames["test"])
    assert len(FrameDataset(specs, "train")) == 2 * 6  # 3 of 5 shards, both copies


def test_noisy_flags_and_resize(synthetic_dataset):
    ds = synthetic_dataset(frames=2, cameras=3, noisy_cameras=1, height=24, width=32)
    data = FrameDataset(open_datasets([str(ds)]), "all", size=(12, 16))
    s = data[0]
    assert s["noisy"].tolist() == [True, False, False]
    assert s["image"].shape == (3, 3, 12, 16)
    assert s["depth"].shape == s["seg"].shape == (3, 12, 16)
    assert set(s["seg"].unique().tolist()) <= {0, 2, 4}  # nearest: no invented classes


def test_files_open_lazily_and_survive_pickling(synthetic_dataset):
    ds = synthetic_dataset(frames=4, frames_per_shard=2)
    data = FrameDataset(open_datasets([str(ds)]), "all")
    assert not data._files  # nothing opened on construction
    first = data[0]["depth"]
    assert len(data._files) == 1
    clone = pickle.loads(pickle.dumps(data))  # what DataLoader workers get
    assert not clone._files
    assert torch.equal(clone[0]["depth"], first)
    loader = torch.utils.data.DataLoader(data, batch_size=2, num_workers=2)
    batches = list(loader)
    assert len(batches) == 2 and batches[0]["image"].shape[:2] == (2, 5)
    data.close()
    assert not data._files


def test_bad_datasets(synthetic_dataset, tmp_path):
    a = synthetic_dataset("a")
    with pytest.raises(UsageError, match="not a simgen dataset"):
        open_datasets([str(tmp_path)])
    four = synthetic_dataset("four", cameras=4)
    with pytest.raises(UsageError, match="has 4 cameras, .* has 5"):
        open_datasets([str(a), str(four)])
    small = synthetic_dataset("small", height=16, width=16)
    with pytest.raises(UsageError, match="--resize"):
        FrameDataset(open_datasets([str(a), str(small)]), "all")
    other = synthetic_dataset("other", seed=1)  # a consistent dataset of another class table
    meta = (other / "dataset.json").read_text().replace('"clutter"', '"tree"')
    (other / "dataset.json").write_text(meta)
    for shard in other.glob("shard-*.h5"):
        with h5py.File(shard, "r+") as f:
            f.attrs["class_names"] = f.attrs["class_names"].replace('"clutter"', '"tree"')
    with pytest.raises(UsageError, match="class table"):
        open_datasets([str(a), str(other)])
