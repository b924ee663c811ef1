"""Shard writer/reader contract: schema, round trip, atomicity."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from simgen.core.conventions import backproject
from simgen.core.errors import DatasetError
from simgen.core.files import partial_path
from simgen.core.shards import (
    ShardWriter,
    latest_dataset,
    read_dataset_json,
    sha256_file,
    shard_paths,
)


def test_synthetic_dataset_roundtrip(synthetic_dataset):
    d = synthetic_dataset(frames=5, frames_per_shard=2)
    meta = read_dataset_json(d)
    assert meta["frames"] == 5 and [s["frames"] for s in meta["shards"]] == [2, 2, 1]
    for s, path in zip(meta["shards"], shard_paths(d), strict=True):
        assert sha256_file(path) == s["sha256"]
        with h5py.File(path, "r") as f:
            assert f["rgb"].dtype == np.uint8 and f["rgb"].shape[1:] == (5, 24, 32, 3)
            assert f["rgb"].chunks == (1, 1, 24, 32, 3)
            assert f["depth"].dtype == np.float32 and f["depth"].compression == "gzip"
            assert json.loads(f.attrs["class_names"])[0] == "sky"
            # Ground pixels back-project onto z = 0.
            world = backproject(f["depth"][0, 1], f["K"][1], f["pose"][0, 1])
            assert np.nanmax(np.abs(world[..., 2])) < 1e-3


def test_interrupted_writer_leaves_no_shard(tmp_path):
    path = tmp_path / "shard-00000.h5"
    K = np.eye(3)[None].repeat(2, 0)
    with pytest.raises(KeyboardInterrupt):
        with ShardWriter(path, 3, K, 4, 4, {"formation": "circle"}) as w:
            w.add_frame(np.zeros((2, 4, 4, 3), np.uint8), np.zeros((2, 4, 4), np.float32),
                        np.zeros((2, 4, 4), np.uint8), np.eye(4)[None].repeat(2, 0), 0.0, 0)
            raise KeyboardInterrupt
    assert not path.exists() and not partial_path(path).exists()


def test_finalize_refuses_incomplete_shard(tmp_path):
    path = tmp_path / "shard-00000.h5"
    with ShardWriter(path, 2, np.eye(3)[None], 4, 4, {}) as w:
        with pytest.raises(ValueError, match="0 of 2 frames"):
            w.finalize()
    assert not path.exists()


def test_not_a_dataset_names_what_is_missing(tmp_path):
    with pytest.raises(DatasetError, match="missing dataset.json"):
        read_dataset_json(tmp_path)
    assert latest_dataset(tmp_path / "nothing") is None


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_background_compressed_chunks_equal_hdf5s_own_filters(tmp_path, dtype):
    """ShardWriter compresses chunks itself; they must be the bytes HDF5's filters make."""
    from simgen.core.shards import COMPRESSION, encode_chunk

    rng = np.random.default_rng(0)
    image = (rng.random((24, 32, 3)) * 200).astype(dtype)
    with h5py.File(tmp_path / "x.h5", "w") as f:
        d = f.create_dataset("x", (2, 24, 32, 3), dtype, chunks=(1, 24, 32, 3), **COMPRESSION)
        d[0] = image
        d.id.write_direct_chunk((1, 0, 0, 0), encode_chunk(image))
        assert d.id.read_direct_chunk((0, 0, 0, 0))[1] == d.id.read_direct_chunk((1, 0, 0, 0))[1]
        np.testing.assert_array_equal(d[1], image)


def _image_file(path, dtype, **filters):
    """A (3 frames, 2 cameras, 24, 32[, 3]) image dataset with the given filters, frame 2's
    second camera never written; returns the arrays written."""
    rng = np.random.default_rng(1)
    shape = (3, 2, 24, 32, 3) if dtype == np.uint8 else (3, 2, 24, 32)
    values = (rng.random(shape) * 200).astype(dtype)
    with h5py.File(path, "w") as f:
        chunks = filters.pop("chunks", (1, 1, *shape[2:]))
        d = f.create_dataset("x", shape, dtype, chunks=chunks, fillvalue=7, **filters)
        d[:2] = values[:2]
        d[2, 0] = values[2, 0]
    values[2, 1] = 7
    return values


@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.uint16])
@pytest.mark.parametrize("filters", [
    {"compression": "gzip", "compression_opts": 1, "shuffle": True},  # simgen's own
    {"compression": "gzip", "compression_opts": 6},  # another writer's level, no shuffle
    {"compression": "lzf"},  # another filter: read through h5py
    {"compression": "gzip", "shuffle": True, "fletcher32": True},  # a checksum: h5py
    {"compression": "gzip", "chunks": (1, 2, 24, 32)},  # two cameras a chunk: h5py
    {},  # contiguous
], ids=["simgen", "gzip6", "lzf", "fletcher32", "two-cameras", "contiguous"])
def test_read_images_returns_what_h5py_reads(tmp_path, dtype, filters):
    """The fast reader decodes raw chunks itself: every layout, filter set and unwritten
    chunk gives h5py's array, byte for byte."""
    from simgen.core.shards import read_images

    filters = dict(filters)
    if filters.get("chunks") and dtype == np.uint8:
        filters["chunks"] = (1, 2, 24, 32, 3)
    if not filters:
        filters = {"chunks": None}
    values = _image_file(tmp_path / "x.h5", dtype, **filters)
    with h5py.File(tmp_path / "x.h5", "r") as f:
        for frame in range(3):
            got = read_images(f["x"], frame)
            assert got.dtype == values.dtype and got.flags.writeable
            np.testing.assert_array_equal(got, values[frame])
            np.testing.assert_array_equal(got, f["x"][frame])


def test_read_images_damaged_chunk_raises_oserror_as_h5py_does(tmp_path):
    """A chunk whose bytes are damaged fails the read with OSError (the trainer's damaged-
    sample message catches it), never a wrong image."""
    from simgen.core.shards import COMPRESSION, read_images

    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        d = f.create_dataset("x", (1, 2, 24, 32), np.float32, chunks=(1, 1, 24, 32),
                             **COMPRESSION)
        d[0] = np.random.default_rng(0).random((2, 24, 32))
        raw = d.id.read_direct_chunk((0, 1, 0, 0))[1]
        d.id.write_direct_chunk((0, 1, 0, 0), raw[: len(raw) // 2])  # truncated
    with h5py.File(path, "r") as f:
        with pytest.raises(OSError):
            f["x"][0]
        with pytest.raises(OSError, match="chunk"):
            read_images(f["x"], 0)
