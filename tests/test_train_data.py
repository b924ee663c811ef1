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


def test_rays_are_the_lens_rays_and_put_depth_on_the_ground(synthetic_dataset):
    """``rays=True``: each pixel's undistorted ray through the shard's lens. On the synthetic
    ground views, depth along those rays lands every valid pixel on z = 0; the pinhole rays
    of the same K (the lens ignored) do not. A sample without ``rays`` has no such key."""
    from simgen.core.lens import Lens

    lens = Lens("brown-conrady", (-0.2, 0.04, 0.0005, -0.0004, 0.0))
    lensed = synthetic_dataset("lens", frames=2, frames_per_shard=2, lens=lens)
    plain = synthetic_dataset("plain", frames=2, frames_per_shard=2)
    s = FrameDataset(open_datasets([str(lensed)]), "all", rays=True)[1]
    p = FrameDataset(open_datasets([str(plain)]), "all", rays=True)[1]
    with h5py.File(lensed / "shard-00000.h5") as f:
        K = f["K"][()]
    assert s["rays"].shape == (5, 2, 24, 32) and s["rays"].dtype == torch.float32
    for c in range(5):
        expected = lens.rays(K[c], 24, 32).transpose(2, 0, 1).astype(np.float32)
        assert torch.equal(s["rays"][c], torch.from_numpy(expected))
        v, u = np.mgrid[0:24, 0:32].astype(np.float64)
        pinhole = (np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K[c]).T)[..., :2]
        np.testing.assert_allclose(p["rays"][c].numpy(), pinhole.transpose(2, 0, 1),
                                   atol=1e-6)
        assert (s["rays"][c] - p["rays"][c]).abs().max() > 0.1  # the lens bends them
    for sample in (s, p):
        d = sample["depth"].double()  # (N, H, W)
        x = torch.cat([sample["rays"].double() * d[:, None], d[:, None]], dim=1)  # (N, 3, H, W)
        world = torch.einsum("nij,njhw->nihw", sample["pose"][:, :3, :3], x) \
            + sample["pose"][:, :3, 3, None, None]
        assert world[:, 2][d > 0].abs().max() < 1e-3  # metres: on the ground
    ignored = torch.cat([p["rays"].double() * s["depth"].double()[:, None],
                         s["depth"].double()[:, None]], dim=1)
    world = torch.einsum("nij,njhw->nihw", s["pose"][:, :3, :3], ignored) \
        + s["pose"][:, :3, 3, None, None]
    assert world[:, 2][s["depth"] > 0].abs().max() > 1.0  # so the test can fail
    assert "rays" not in FrameDataset(open_datasets([str(lensed)]), "all")[1]


def test_rays_of_a_resized_sample_are_those_of_its_pixel_centres(synthetic_dataset):
    """At ``size`` (H', W') the pinhole's rays are those of K scaled to the new size
    (``f' = f W'/W``, ``c' = (c + 0.5) W'/W - 0.5``), and a lens's those of the stored
    image's points under each resized pixel centre."""
    from simgen.core.lens import Lens
    from train.data import pixel_rays

    plain = synthetic_dataset("plain", frames=2, frames_per_shard=2)
    s = FrameDataset(open_datasets([str(plain)]), "all", size=(12, 16), rays=True)[0]
    with h5py.File(plain / "shard-00000.h5") as f:
        K = f["K"][()]
    scaled = K[0].copy()
    scaled[0] *= 16 / 32
    scaled[1] *= 12 / 24
    scaled[0, 2] = (K[0, 0, 2] + 0.5) * 16 / 32 - 0.5
    scaled[1, 2] = (K[0, 1, 2] + 0.5) * 12 / 24 - 0.5
    v, u = np.mgrid[0:12, 0:16].astype(np.float64)
    expected = (np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(scaled).T)[..., :2]
    np.testing.assert_allclose(s["rays"][0].numpy(), expected.transpose(2, 0, 1), atol=1e-6)
    lens = Lens("fisheye", (0.05, -0.01, 0.002, 0.0))
    rays = pixel_rays(K, lens, (24, 32), (12, 16))  # (N, 2, 12, 16)
    centre = np.array([(3 + 0.5) * 2 - 0.5, (5 + 0.5) * 2 - 0.5])  # pixel (v 5, u 3)
    np.testing.assert_allclose(rays[0, :, 5, 3], lens.pixels_to_rays(centre, K[0]), atol=1e-6)


def _samples(data: FrameDataset) -> list[dict[str, torch.Tensor]]:
    return [data[k] for k in range(len(data))]


def test_kept_frames_are_not_read_again_and_give_the_same_samples(synthetic_dataset, tmp_path):
    ds = synthetic_dataset(frames=4, frames_per_shard=2, noisy_cameras=1, height=24, width=32)
    read = _samples(FrameDataset(open_datasets([str(ds)]), "all", size=(12, 16)))
    data = FrameDataset(open_datasets([str(ds)]), "all", size=(12, 16), cache_bytes=1 << 30)
    first = _samples(data)
    data.close()
    ds.rename(tmp_path / "gone")  # the shards are no longer there: kept frames still are
    again = _samples(data)
    for a, b, c in zip(read, first, again, strict=True):
        assert a.keys() == b.keys() == c.keys()
        for key in a:
            assert torch.equal(a[key], b[key]) and torch.equal(a[key], c[key]), key
    again[0]["depth"].fill_(-1.0)  # what a caller gets is its own
    assert torch.equal(data[0]["depth"], first[0]["depth"])


def test_frames_are_kept_in_the_order_read_until_the_budget(synthetic_dataset, tmp_path):
    ds = synthetic_dataset(frames=4, frames_per_shard=2, height=24, width=32)
    one = sum(a.nbytes for a in FrameDataset(open_datasets([str(ds)]), "all")._read(
        str(ds / "shard-00000.h5"), 0).values())
    data = FrameDataset(open_datasets([str(ds)]), "all", cache_bytes=2 * one + one // 2)
    _samples(data)
    data.close()
    ds.rename(tmp_path / "gone")
    assert data[0]["depth"].shape == data[1]["depth"].shape == (5, 24, 32)
    with pytest.raises(FileNotFoundError):
        data[2]  # not kept: read from its shard, which is gone
    off = FrameDataset(open_datasets([str(tmp_path / "gone")]), "all", cache_bytes=0)
    _samples(off)
    off.close()
    (tmp_path / "gone").rename(tmp_path / "gone-too")
    with pytest.raises(FileNotFoundError):
        off[0]


def test_a_worker_keeps_its_own_frames(synthetic_dataset):
    ds = synthetic_dataset(frames=2)
    data = FrameDataset(open_datasets([str(ds)]), "all", cache_bytes=1 << 30)
    first = data[0]
    clone = pickle.loads(pickle.dumps(data))  # what a DataLoader worker gets: nothing kept
    assert len(pickle.dumps(clone)) < 100_000  # a frame of 5 cameras is about 1.1 MB
    assert torch.equal(clone[0]["image"], first["image"])


def test_the_splits_read_every_epoch_keep_frames_the_test_split_none(synthetic_dataset):
    from train.config import TrainConfig
    from train.data import split_datasets

    ds = synthetic_dataset(frames=10, frames_per_shard=2)
    config = TrainConfig(data=(str(ds),), cache_mb=3)
    sets = split_datasets(config, open_datasets([str(ds)]))
    assert [sets[s].cache_bytes for s in ("train", "val", "test")] == [3 << 20, 3 << 20, 0]
    assert split_datasets(config.replace(cache_mb=0), open_datasets([str(ds)]))["train"] \
        .cache_bytes == 0
