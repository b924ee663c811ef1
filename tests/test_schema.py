"""The schema declared once: the document, the writer and the checker agree with it."""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np

from simgen.core import schema  # noqa: E402
from simgen.core.shards import ShardWriter  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "schema.md"


def test_docs_schema_holds_the_declared_table():
    text = DOC.read_text()
    table = re.search(r"<!-- schema-table[^>]*-->\n(.*?)<!-- /schema-table -->", text, re.S)
    assert table, "docs/schema.md lost its schema-table markers"
    assert table.group(1) == schema.markdown_table()


def test_every_required_attribute_is_documented():
    text = DOC.read_text()
    for name in [*schema.REQUIRED_ATTRS, *schema.CORRUPTION_ATTRS, *schema.DATASET_JSON_KEYS,
                 *schema.RECORDED_ATTRS, *schema.LENS_ATTRS]:
        assert f"`{name}`" in text, name


def test_writer_creates_exactly_the_declared_clean_datasets(tmp_path):
    n, h, w, frames = 2, 6, 8, 1
    K = np.repeat(np.eye(3)[None], n, 0)
    path = tmp_path / "shard-00000.h5"
    with ShardWriter(path, frames, K, h, w, {"formation": "circle"}) as writer:
        writer.add_frame(np.zeros((n, h, w, 3), np.uint8), np.zeros((n, h, w), np.float32),
                         np.zeros((n, h, w), np.uint8), np.repeat(np.eye(4)[None], n, 0),
                         time=0.0, frame=0)
        writer.finalize()
    with h5py.File(path) as f:
        assert sorted(f) == sorted(schema.CLEAN_DATASETS)
        for name, (dtype, shape) in schema.expected_shapes(frames, n, h, w, False).items():
            assert f[name].dtype == dtype and f[name].shape == shape, name
        assert f.attrs["schema_version"] == schema.SCHEMA_VERSION


def test_corrupted_shapes_add_the_corruption_fields():
    clean = schema.expected_shapes(3, 5, 4, 4, corrupted=False)
    noisy = schema.expected_shapes(3, 5, 4, 4, corrupted=True)
    assert set(noisy) - set(clean) == set(schema.CORRUPTION_DATASETS)
    assert noisy["noisy"] == (np.dtype(bool), (3, 5)) and noisy["rgb"][1] == (3, 5, 4, 4, 3)
